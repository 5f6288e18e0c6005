"""Compiled sampled-data simulation: one run (:func:`simulate_compiled`) or a batch (:func:`run_batch`).

The numerics are those of :func:`teleadapt.sim.sampled.simulate_sampled` with
:class:`teleadapt.control.sampled.SampledPEB` — the NumPy reference — executed by Numba kernels generated
for the scenario's two side models (:mod:`teleadapt.fast.codegen`).  Nothing runs in Python per step.

Side buffers
    :func:`side_buffer` fills one side's flat buffer (slots in the side module's ``LAYOUT``) from the same
    objects the reference uses: a :class:`~teleadapt.sim.plant.Plant` (true values, force profile,
    friction, impedance, sensors) and a :class:`~teleadapt.control.sampled.SampledPEB` (its
    :class:`~teleadapt.control.peb.AdaptivePEB`, dt, filter poles, saturation).

Channel
    The compiled loop exchanges the messages as :class:`~teleadapt.sim.channel.OneSampleChannel` does
    (each controller steps with the peer's message of the previous sample) or, for a scenario's
    ``[channel]``, as :class:`~teleadapt.sim.channel.NetworkChannel` does, from the same schedule of
    delivery offsets (:func:`channel_offsets`); a batch (:func:`run_batch`) has the one-sample channel.

Warm-up
    The first use of a pair of side models generates and compiles their modules (seconds to tens of
    seconds); Numba's on-disk cache makes later processes load them in well under a second.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from ..analysis.metrics import settling_threshold
from ..control.peb import AdaptivePEB
from ..control.sampled import SampledPEB
from ..interaction.forces import (
    ConstantForce,
    ForceProfile,
    OffsetForce,
    PiecewiseLinearForce,
    RaisedCosineForce,
    ZeroForce,
)
from ..models.model import SideModel
from ..scenarios.schema import TimingSpec
from ..sim.channel import Channel, NetworkChannel, OneSampleChannel, channel_of
from ..sim.closed_loop import SimulationError
from ..sim.meta import output_every, sampled_meta
from ..sim.plant import Plant
from ..sim.result import Result
from ..sim.signals import signal_key
from .codegen import load_module, loop_module_source, side_module_source
from .layout import BATCH_METRICS
from .layout import slot as layout_slot

__all__ = [
    "BATCH_METRICS",
    "BatchJob",
    "as_sampled",
    "loop_module",
    "prepare_batch",
    "run_batch",
    "side_buffer",
    "side_module",
    "why_not_batched",
    "simulate_compiled",
]

_SIDE_MODULES: dict[int, tuple[SideModel, Any]] = {}


def side_module(model: SideModel):
    """The compiled module of one side model (generated and imported once per process)."""
    key = id(model)
    if key not in _SIDE_MODULES:
        _SIDE_MODULES[key] = (model, load_module("side", side_module_source(model)))
    return _SIDE_MODULES[key][1]


_LOOP_MODULES: dict[tuple[str, str], Any] = {}


def loop_module(master: SideModel, slave: SideModel):
    """The compiled loop of a master and a slave model: ``(loop, master module, slave module)``."""
    sm, ss = side_module(master), side_module(slave)
    key = (sm.__name__, ss.__name__)
    if key not in _LOOP_MODULES:
        _LOOP_MODULES[key] = load_module("loop", loop_module_source(*key))
    return _LOOP_MODULES[key], sm, ss


def _force_terms(force: ForceProfile, m: int) -> tuple[np.ndarray, np.ndarray, float]:
    """``(F_C, F_A, omega)`` with ``f*(t) = F_C + F_A (1 - cos(omega t))``."""
    if isinstance(force, ZeroForce | PiecewiseLinearForce):  # a piecewise force: its knots, _piecewise_terms
        return np.zeros(m), np.zeros(m), 0.0
    if isinstance(force, ConstantForce):
        return np.array(force.value, float), np.zeros(m), 0.0
    if isinstance(force, RaisedCosineForce):
        return np.zeros(m), np.array(force.amplitude, float), float(force.omega)
    if isinstance(force, OffsetForce):
        c, a, w = _force_terms(force.base, m)
        return c + np.array(force.offset, float), a, w
    raise TypeError(
        f"the compiled engine supports zero, constant, raised-cosine and piecewise-linear forces (with an "
        f"offset), not {type(force).__name__}"
    )


def _piecewise_terms(force: ForceProfile, m: int, most: int) -> tuple[int, np.ndarray, np.ndarray]:
    """``(count, times, values)`` of a piecewise-linear force (or one with an offset), padded to ``most``
    knots; ``count = 0`` for any other force."""
    base = force.base if isinstance(force, OffsetForce) else force
    times, values = np.zeros(most), np.zeros((most, m))
    if not isinstance(base, PiecewiseLinearForce):
        return 0, times, values
    n = len(base.times)
    if n > most:
        raise ValueError(f"the compiled engine takes piecewise forces of at most {most} knots, got {n}")
    times[:n] = base.times
    values[:n] = np.asarray(base.values, float)
    return n, times, values


def _put(mod, b: np.ndarray, name: str, value) -> None:
    off, size = mod.LAYOUT[name]
    if size == 1 and isinstance(value, float | int):  # most slots: one number (and packing is per run)
        b[off] = value
        return
    v = np.ravel(np.asarray(value, dtype=float))
    if v.size != size:
        raise ValueError(f"{name}: expected {size} values, got {v.size}")
    b[off : off + size] = v


def _law_slots(mod, b: np.ndarray, law: AdaptivePEB) -> None:
    """The configuration slots of an :class:`AdaptivePEB` (gains, options, projections)."""
    g = law.gains

    def put(name, value):
        _put(mod, b, name, value)

    put("alpha", g.alpha)
    put("null_space_gain", law.null_space_gain)
    put("joint_damping", law.joint_damping)
    put("adapt_kinematics", float(law.adapt_kinematics))
    put("nominal_task", float(law.task_position == "nominal"))
    put("peer_feedforward", float(law.peer_feedforward))
    put("kinematic_prediction", float(law.kinematic_update == "prediction"))
    put("inverse_epsilon", 0.0 if law.inverse is None else law.inverse.epsilon)
    put("inverse_lambda_max", 0.0 if law.inverse is None else law.inverse.lambda_max)
    put("K", g.K)
    put("L_d", g.L_d)
    put("L_k", g.L_k)
    put("L_d_inv", np.linalg.inv(g.L_d))
    put("L_k_inv", np.linalg.inv(g.L_k))
    put("q_null", law.q_null)
    for tag, proj, size in (("d", law.projection_d, mod.PD), ("k", law.projection_k, mod.W)):
        put(f"projection_{tag}", float(proj is not None))
        put(f"theta_{tag}_low", np.zeros(size) if proj is None else proj.low)
        put(f"theta_{tag}_high", np.zeros(size) if proj is None else proj.high)


def side_buffer(mod, plant: Plant, ctrl: SampledPEB, q0, theta_hat_d0, theta_hat_k0) -> np.ndarray:
    """One side's buffer for the compiled loop, from the objects the NumPy reference runs.

    ``q0`` [rad] is the plant's initial joint position (at rest), ``theta_hat_*0`` the initial estimates;
    the sensors are the plant's (:class:`teleadapt.sim.plant.SensorModel`).
    """
    b = np.zeros(mod.SIZE)

    def put(name, value):
        _put(mod, b, name, value)

    law = ctrl.law
    _law_slots(mod, b, law)
    put("a_v", ctrl.a_v)
    put("a_a", ctrl.a_a)
    put("peer_filtered", float(ctrl.peer_acceleration == "filtered"))
    put("dt", ctrl.dt)
    put("saturate", float(ctrl.tau_max is not None))
    put("tau_max", np.zeros(mod.N) if ctrl.tau_max is None else ctrl.tau_max)
    model, sensors = plant.model, plant.sensors
    put("p", plant.p)
    put("force_index", np.array(model.force_index, float))
    f_c, f_a, omega = _force_terms(plant.force, model.m)
    put("force_constant", f_c)
    put("force_amplitude", f_a)
    put("force_omega", omega)
    n_pw, t_pw, v_pw = _piecewise_terms(plant.force, model.m, mod.PW_MAX)
    put("force_pw_count", float(n_pw))
    put("force_pw_times", t_pw)
    put("force_pw_values", v_pw)
    wall = plant.wall
    put("wall_on", float(wall is not None))
    if wall is not None:
        put("wall_axis", float(wall.axis))
        put("wall_side", wall.side)
        put("wall_position", wall.position)
        put("wall_k", wall.k)
        put("wall_b", wall.b)
        put("wall_friction", wall.friction)
        put("wall_v_c", wall.v_c)
    fr = plant.friction
    put("viscous", np.broadcast_to(np.asarray(fr.viscous, float), (mod.N,)))
    put("coulomb", np.broadcast_to(np.asarray(fr.coulomb, float), (mod.N,)))
    put("v_c", fr.v_c)
    put("impedance", plant.impedance)
    put("impedance_axes", np.ones(mod.MT) if plant.impedance_axes is None else plant.impedance_axes)
    put("operator", float(model.kind == "operator"))
    put("encoder_step", 0.0 if sensors.encoder_counts is None else 2.0 * math.pi / sensors.encoder_counts)
    put("joint_noise_std", sensors.joint_noise_std)
    put("task_noise_std", sensors.task_noise_std)
    put("measure_velocity", float(sensors.measure_velocity))
    put("q", q0)
    put("theta_hat_d", theta_hat_d0)
    put("theta_hat_k", theta_hat_k0)
    if law.projection_d is not None:  # as SampledPEB.init
        law.projection_d.check_contains(np.asarray(theta_hat_d0, float), "theta_hat_d0")
    if law.projection_k is not None:
        law.projection_k.check_contains(np.asarray(theta_hat_k0, float), "theta_hat_k0")
    return b


def as_sampled(sc, dt: float = 1e-3, substeps: int = 1, peer_acceleration: str = "filtered"):
    """A continuous-time scenario as a sampled-data one (``dt`` [s]), e.g. the contact motion at 1 kHz.

    The peer's acceleration comes from a filtered difference (there is no exact one in sampled time), the
    plants take ``substeps`` RK4 steps per sample: one 1 ms step is ample for the paper's arms (the 40 s
    contact motion with 1 and with 8 substeps differs by 2.5e-11 m in ``x_m``).  A scenario that is
    already sampled is returned unchanged.
    """
    if sc.timing.policy == "sampled":
        return sc
    timing = TimingSpec(
        policy="sampled",
        dt=dt,
        substeps=substeps,
        velocity_cutoff_hz=sc.timing.velocity_cutoff_hz,
        acceleration_cutoff_hz=sc.timing.acceleration_cutoff_hz,
    )
    every = max(1, round(sc.simulation.output_dt / dt))
    sim = dataclasses.replace(sc.simulation, peer_acceleration=peer_acceleration, output_dt=every * dt)
    return dataclasses.replace(sc, timing=timing, simulation=sim)


def _prepare(sc, controller: str):
    from ..sim.build import build_sampled, initial_state, resolve_scenario

    if sc.timing.policy != "sampled":
        raise ValueError(
            f"{sc.name}: the compiled engine runs sampled-data scenarios (timing.policy = 'sampled'); "
            "use teleadapt.fast.as_sampled(scenario) for a continuous one"
        )
    if sc.plant.kind != "analytic":
        raise ValueError(
            f"{sc.name}: the compiled engine integrates the analytic plant; this scenario runs on the "
            f"{sc.plant.kind} plant (plant.kind = {sc.plant.kind!r}): teleadapt.simulate(sc, controller, "
            "engine='compiled') steps the compiled controllers against it"
        )
    sc = resolve_scenario(sc)  # once: build_sampled and initial_state take it as it is
    master, slave, ctrl_m, ctrl_s = build_sampled(sc, controller)
    loop, sm, ss = loop_module(master.model, slave.model)
    x0 = initial_state(sc)
    plant_m, plant_s = master.plant, slave.plant
    assert isinstance(plant_m, Plant) and isinstance(plant_s, Plant)  # the MuJoCo plant is refused above
    bm = side_buffer(sm, plant_m, ctrl_m, x0["q_m"], x0["theta_hat_md"], x0["theta_hat_mk"])
    bs = side_buffer(ss, plant_s, ctrl_s, x0["q_s"], x0["theta_hat_sd"], x0["theta_hat_sk"])
    return loop, sm, ss, master, slave, bm, bs


def _steps(sc, duration: float | None) -> tuple[float, int]:
    T = sc.duration if duration is None else float(duration)
    steps = round(T / sc.timing.dt)
    if not T > 0.0 or abs(steps * sc.timing.dt - T) > 1e-9 * max(1.0, T):
        raise ValueError(f"duration must be > 0 s and a whole number of samples dt = {sc.timing.dt:g} s, got {T!r}")
    return T, steps


def channel_offsets(channel: Channel, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """The compiled loop's channel: the delivery offsets of the master's and of the slave's messages at
    samples ``0 .. steps`` (empty arrays: the one-sample channel); ValueError for a channel it lacks."""
    if type(channel) is OneSampleChannel:
        none = np.zeros(0, np.int64)
        return none, none
    if isinstance(channel, NetworkChannel):
        return channel.schedule(steps + 1, "m"), channel.schedule(steps + 1, "s")
    raise ValueError(
        "the compiled engine has the one-sample channel (OneSampleChannel) and NetworkChannel, got "
        f"{type(channel).__name__}; run other channels with the NumPy engine (teleadapt.sim.sampled.simulate_sampled)"
    )


def simulate_compiled(sc, controller: str, *, duration: float | None = None, channel: Channel | None = None) -> Result:
    """Run sampled-time scenario ``sc`` under ``controller`` with the compiled loop; same signals as
    :func:`teleadapt.sim.run.simulate`.

    ``channel``: None (the scenario's ``[channel]``), a :class:`~teleadapt.sim.channel.OneSampleChannel` or a
    :class:`~teleadapt.sim.channel.NetworkChannel` (delay, jitter, loss: the same schedule as the NumPy
    engine draws).  Raises :class:`~teleadapt.sim.closed_loop.SimulationError` when the estimated Jacobian
    becomes singular or the state non-finite (the message says when).
    """
    T, steps = _steps(sc, duration)
    if channel is None:
        channel = channel_of(sc.channel, sc.timing.dt)
    ch_dt = getattr(channel, "dt", sc.timing.dt)
    if abs(ch_dt - sc.timing.dt) > 1e-12 * sc.timing.dt:
        raise ValueError(
            f"the channel's period dt = {ch_dt:g} s differs from timing.dt = {sc.timing.dt:g} s of {sc.name}"
        )
    d_m, d_s = channel_offsets(channel, steps)
    loop, sm, ss, master, slave, bm, bs = _prepare(sc, controller)
    every = output_every(sc)
    rows = steps // every + 1 + int(steps % every != 0)
    width = sm.RECORD_WIDTH + ss.RECORD_WIDTH
    rec = np.zeros((rows, width + 3))
    se = sc.sensors
    per = sum(int(std > 0.0) * size for std, size in ((se.joint_noise_std, sm.N), (se.task_noise_std, sm.MT)))
    noise = np.random.default_rng(se.seed).standard_normal((steps + 1) * 2 * per) if per else np.zeros(0)
    metrics = np.zeros(len(BATCH_METRICS))
    wall = time.perf_counter()

    threshold = settling_threshold(sc.task_unit, sc.settling_threshold)
    status, k = loop.run(
        bm, bs, steps, sc.timing.dt, sc.timing.substeps, every, rec, noise, False, 0, threshold, metrics, d_m, d_s
    )
    wall = time.perf_counter() - wall
    meta = sampled_meta(sc, controller, T, master, slave, engine="numba")
    meta["wall_s"] = wall
    t = np.arange(rows) * every * sc.timing.dt
    t[-1] = steps * sc.timing.dt  # the last sample, as the NumPy loop times it (k dt)
    if status != loop.OK:  # keep the samples recorded before the failure at sample k
        t_fail = (k + int(status != loop.SINGULAR)) * sc.timing.dt
        done = -(-k // every) if status == loop.SINGULAR else k // every + 1
        partial = Result(t=t[:done], signals=_signals(rec[:done], sm, ss), meta=meta) if done else None
        if status == loop.SINGULAR:
            why = "the estimated Jacobian became singular"
        else:
            why = _divergence(sc, (master, slave), (sm, ss), (bm, bs), partial, k * sc.timing.dt)
        reason = f"t = {t_fail:.6g} s: {why}"
        meta.update(status="failed", failure={"time_s": t_fail, "reason": reason})
        raise SimulationError(f"{sc.name}/{controller}: {reason}", time=t_fail, result=partial)
    return Result(t=t, signals=_signals(rec, sm, ss), meta=meta)


#: The recorded signals a :class:`~teleadapt.sim.diagnosis.LastSample` takes (the side's tag appended).
_LAST = ("q", "qd", "theta_hat_d", "theta_hat_k", "tau")


def _divergence(sc, sides, modules, buffers, partial, t_last: float) -> str:
    """Why the compiled run's state became non-finite after the sample at ``t_last`` [s]: which signals
    (the buffers' ``q`` and ``qd`` slots), and :func:`~teleadapt.sim.diagnosis.diagnose_divergence` at the
    first and the last finite recorded samples (every ``output_dt``; none recorded: the start alone)."""
    from ..sim.diagnosis import LastSample, diagnose_divergence
    from ..sim.signals import signal_key

    bad = tuple(
        f"{name}_{tag}"
        for mod, b, tag in zip(modules, buffers, "ms", strict=True)
        for name in ("q", "qd")
        if not np.all(np.isfinite(layout_slot(b, mod, name)))
    )
    sig = partial.signals if partial is not None else {}
    rows = [] if partial is None else [0, len(partial.t) - 1]
    keys = [signal_key(nm, tag, mod.KIND) for mod, tag in zip(modules, "ms", strict=True) for nm in _LAST]
    finite = [r for r in rows if all(np.all(np.isfinite(sig[key][r])) for key in keys)]

    def at(row: int) -> list[LastSample]:
        out = []
        for side, mod, tag in zip(sides, modules, "ms", strict=True):
            q, qd, th_d, th_k, tau = (np.asarray(sig[signal_key(nm, tag, mod.KIND)][row], float) for nm in _LAST)
            mine = tuple(b for b in bad if b.endswith(f"_{tag}"))
            out.append(
                LastSample(tag, float(partial.t[row]), side.plant, side.controller, q, qd, th_d, th_k, tau, mine)
            )
        return out

    if not finite:
        return f"{', '.join(bad) or 'the state'} became non-finite after the sample at t = {t_last:.6g} s"
    return diagnose_divergence(at(finite[-1]), sc.timing.dt, sc.timing.substeps, start=at(finite[0]))


def _signals(rec: np.ndarray, sm, ss) -> dict[str, np.ndarray]:
    """The recorded columns under the public signal names (:func:`teleadapt.sim.signals.signal_key`)."""
    out = {"loop_cond": np.full((rec.shape[0], 1), np.nan)}
    col = 0
    for mod, tag in ((sm, "m"), (ss, "s")):
        for name, width in mod.RECORD:
            out[signal_key(name, tag, mod.KIND)] = rec[:, col : col + width].copy()
            col += width
    out["V"] = rec[:, col : col + 1].copy()
    out["received_age_m"] = rec[:, col + 1 : col + 2].copy()
    out["received_age_s"] = rec[:, col + 2 : col + 3].copy()
    return out


#: Runs per block of a vectorised batch (:meth:`BatchJob.run`): long loops for the vector units, and a block's
#: buffers (64 runs x 2 sides x about 5 kB for the 2-DOF arms) fit a core's L2 cache.
LANES = 64


@dataclasses.dataclass
class BatchJob:
    """Packed runs of :func:`prepare_batch`, ready for :meth:`run` (which advances them in place)."""

    loop: Any  # the compiled loop module
    bm_all: np.ndarray  # (runs, master buffer)
    bs_all: np.ndarray  # (runs, slave buffer)
    steps: int
    dt: float
    substeps: int
    seeds: np.ndarray
    threshold: float

    def why_not_vectorised(self) -> str | None:
        """Why :meth:`run` cannot take ``vectorised=True`` for these runs, or None if it can."""
        if self.bm_all.shape[0] == 0:
            return None
        for tag, mod, rows in (("master", self.loop.SM, self.bm_all), ("slave", self.loop.SS, self.bs_all)):
            if not mod.LANES:
                return f"the {tag} model of {mod.ROBOT} is built by recursive Newton-Euler (no kernel records)"
            noise = "has sensor noise (drawn per run in order: the scalar batch keeps each run's stream)"
            checks = [(f"has a {what}", slot) for what, slot in mod.LANES_UNSUPPORTED]
            for what, slot in checks + [(noise, mod.J_NOISE), (noise, mod.T_NOISE)]:
                if np.any(rows[:, slot] != 0.0):
                    return f"the {tag} side of some run {what}"
        return None

    def run(self, threads: int | None = None, *, vectorised: bool = False, lanes: int = LANES) -> np.ndarray:
        """Advance every run; returns the metrics, shape ``(runs, len(BATCH_METRICS))``.

        ``vectorised``: advance the plants of up to ``lanes`` runs at once (structure of arrays, SIMD
        across runs: :mod:`teleadapt.fast.lanes_template`), the controllers run by run; each run's metrics
        are those of the scalar batch to rounding (``sin``/``cos`` differ in the last bit).  For a plant
        without a wall, hand or piecewise-linear force, without sensor noise, and with kernel records
        (:meth:`why_not_vectorised` says which is missing); ``ValueError`` otherwise.
        """
        import numba

        metrics = np.zeros((self.bm_all.shape[0], len(BATCH_METRICS)))
        if metrics.shape[0] == 0:
            return metrics
        if vectorised:
            if isinstance(lanes, bool) or not (isinstance(lanes, int) and 1 <= lanes <= 4096):
                raise ValueError(f"batch: lanes must be an integer in [1, 4096], got {lanes!r}")
            why = self.why_not_vectorised()
            if why is not None:
                raise ValueError(f"batch: vectorised=True needs a plant it covers, but {why}; use vectorised=False")
        previous = numba.get_num_threads()
        if threads is not None:
            # numba.config sets NUMBA_NUM_THREADS at run time (from the environment), so its stub lacks it
            numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
        try:
            if vectorised:
                runs = self.bm_all.shape[0]
                per_block = -(-runs // -(-runs // lanes))  # blocks of equal size, none above lanes
                self.loop.batch_lanes(
                    self.bm_all, self.bs_all, self.steps, self.dt, self.substeps, self.threshold, metrics, per_block
                )
            else:
                self.loop.batch(
                    self.bm_all, self.bs_all, self.steps, self.dt, self.substeps, self.seeds, self.threshold, metrics
                )
        finally:
            numba.set_num_threads(previous)
        return metrics


def why_not_batched(sc) -> str | None:
    """Why the batch loop (:func:`run_batch`) cannot run scenario ``sc``, as a clause naming the scenario's
    fields (None: it can).  The batch loop integrates the analytic plant and passes messages through the
    one-sample channel only: each run is one thread's straight loop, with no queue of messages in flight."""
    if sc.plant.kind != "analytic":
        return (
            f"it runs on the MuJoCo plant (plant.kind = {sc.plant.kind!r}), and the batch engine integrates the "
            "analytic plant"
        )
    if not sc.channel.ideal:
        given = {k: v for k, v in dataclasses.asdict(sc.channel).items() if k in _CHANNEL_TERMS and v}
        shown = ", ".join(f"{k} = {v:g}" for k, v in given.items())
        return (
            f"its [channel] delays, jitters or drops messages ({shown}), and the batch engine has the one-sample "
            "channel only"
        )
    return None


#: The fields of a ``[channel]`` that make it more than the one-sample channel.
_CHANNEL_TERMS = ("delay_ms", "delay_ms_slave_to_master", "variation_ms", "jitter_ms", "loss")


def prepare_batch(scenarios, controller: str, *, duration: float | None = None) -> BatchJob:
    """Pack many runs of one structure for :meth:`BatchJob.run` (see :func:`run_batch`)."""

    scenarios = list(scenarios)
    if not scenarios:
        return BatchJob(None, np.zeros((0, 0)), np.zeros((0, 0)), 0, 1.0, 1, np.zeros(0, np.int64), 1.0)
    first = scenarios[0]
    _, steps = _steps(first, duration)
    loop = None
    rows_m, rows_s = [], []
    for sc in scenarios:
        why = why_not_batched(sc)
        if why is not None:
            raise ValueError(
                f"{sc.name}: a batch cannot run this scenario: {why}; run it alone with teleadapt.simulate"
            )
        if (sc.timing, sc.master.robot, sc.slave.robot, sc.gravity, sc.parameterization) != (
            first.timing,
            first.master.robot,
            first.slave.robot,
            first.gravity,
            first.parameterization,
        ):
            raise ValueError(f"{sc.name}: a batch needs one timing, robot, gravity and parameterization")
        lp, _, _, _, _, bm, bs = _prepare(sc, controller)
        if loop is None:
            loop = lp
        elif lp is not loop:
            raise ValueError(
                f"{sc.name}: a batch needs the same side models in every run "
                "(the same interaction terms and force axes)"
            )
        rows_m.append(bm)
        rows_s.append(bs)
    seeds = np.array([sc.sensors.seed + i for i, sc in enumerate(scenarios)], dtype=np.int64)
    return BatchJob(
        loop,
        np.array(rows_m),
        np.array(rows_s),
        steps,
        first.timing.dt,
        first.timing.substeps,
        seeds,
        settling_threshold(first.task_unit, first.settling_threshold),
    )


def run_batch(
    scenarios, controller: str, *, duration: float | None = None, threads: int | None = None, vectorised: bool = False
) -> np.ndarray:
    """Metrics of many runs advanced together in one compiled, parallel loop: shape ``(runs, 7)``.

    Every scenario must share the two side models (same robot, gravity, interaction terms and
    parameterization) and the timing; values may differ (initial estimates, gains, true parameters,
    forces, sensors).  Columns: :data:`BATCH_METRICS` — settling time [s] to ``||x_m - x_s||`` below 1 mm
    (1 px in image space) and staying there, NaN if never; RMS, final and largest ``||x_m - x_s||`` over the
    samples; the largest ``|tau|`` [N m]; 1.0 if the run diverged (metrics NaN); samples done.  The names
    are those of :func:`teleadapt.summary` (:data:`teleadapt.analysis.metrics.RUN_METRICS`).  Sensor noise is
    drawn per run from Numba's generator seeded with the scenario's ``sensors.seed`` plus its index.
    ``threads``: Numba threads (default: all cores).  ``vectorised``: advance the plants of many runs at
    once (:meth:`BatchJob.run`).
    """
    return prepare_batch(scenarios, controller, duration=duration).run(threads, vectorised=vectorised)
