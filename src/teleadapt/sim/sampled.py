"""Sampled-data operation: controllers every ``dt`` with zero-order-hold torques, plants in between.

Timing of one sample ``k`` (``t_k = k dt``), for each side in turn (master first):

1. the sensors read the plant (:meth:`Plant.sense`: encoder quantization, seeded Gaussian noise,
   task-space sensor);
2. the controller steps with its own :class:`~teleadapt.sim.signals.Measurement` and the peer's latest
   :class:`~teleadapt.sim.signals.Message` from the channel, and sends its own message.  With the
   default :class:`~teleadapt.sim.channel.OneSampleChannel` (one sample of transport delay, as in a real
   two-computer set-up) that is the peer's message of the previous sample, before the first sample the
   one it made at initialisation; a :class:`~teleadapt.sim.channel.NetworkChannel` (a scenario's
   ``[channel]``) delays, reorders or drops messages, and each side records the age of the message it
   stepped with (``received_age_m``, ``received_age_s`` [s]);
3. the torques are held constant over ``[t_k, t_k + dt)`` while each plant is integrated by
   :meth:`Plant.step` (classical RK4 on ``substeps`` equal sub-intervals).  Given the torques, master and
   slave are independent, so each plant is integrated on its own.

The plant may have joint friction the controllers know nothing about (:mod:`teleadapt.sim.friction`).
"""

from __future__ import annotations

import numpy as np

from ..control.protocol import Diagnosable, SampledController, TrueSample
from .channel import Channel, OneSampleChannel
from .closed_loop import SimulationError
from .plant import Plant, SensorModel, TruePlant
from .result import Result
from .signals import PEER, Message, SideRecord, record_signals
from .timing import SampledTiming

__all__ = ["SensorModel", "simulate_sampled", "stack_records"]

_TAGS = ("m", "s")


def simulate_sampled(
    plants: tuple[TruePlant, TruePlant],
    controllers: tuple[SampledController, SampledController],
    q0: tuple[np.ndarray, np.ndarray],
    theta_hat0: tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]],
    duration: float,
    timing: SampledTiming,
    *,
    channel: Channel | None = None,
    seed: int = 0,
    progress=None,
    meta: dict | None = None,
) -> Result:
    """Run the sampled loop for ``duration`` [s] (a whole number of samples ``timing.dt``).

    ``plants``, ``controllers``: master's and slave's; ``q0`` [rad]: the plants' initial joint angles (at
    rest); ``theta_hat0``: ``(theta_hat_d0, theta_hat_k0)`` per side; ``channel`` (default: a
    :class:`OneSampleChannel`) carries the messages; ``seed`` seeds the sensor noise.  A controller that is
    :class:`~teleadapt.control.protocol.Diagnosable` gives the recorded ``s``, ``V`` and estimates; for one
    that is not they are NaN and empty.
    """
    steps = timing.steps(duration)
    dt, substeps = timing.dt, timing.substeps
    channel = OneSampleChannel(dt) if channel is None else channel
    ch_dt = getattr(channel, "dt", None)
    if ch_dt is not None and abs(ch_dt - dt) > 1e-12 * dt:
        raise ValueError(
            f"the channel's period dt = {ch_dt:g} s differs from the controllers' timing.dt = {dt:g} s: "
            "it delivers in whole samples of its own dt"
        )
    channel.reset()
    rng = np.random.default_rng(seed)
    q = [np.array(q0[0], float), np.array(q0[1], float)]
    qd = [np.zeros_like(q[0]), np.zeros_like(q[1])]
    states = []
    for i, tag in enumerate(_TAGS):
        x0 = plants[i].task(0.0, q[i], qd[i])[0]
        states.append(controllers[i].init(q[i], x0, theta_hat0[i][0], theta_hat0[i][1]))
        primed = controllers[i].message(states[i])
        _check_message(tag, primed, x0.size)
        channel.prime(tag, primed)
    records: list[dict] = []
    times: list[float] = []
    failure = None
    for k in range(steps + 1):
        t = k * dt
        try:
            with np.errstate(all="ignore"):  # finiteness is checked explicitly
                true = [plants[i].task(t, q[i], qd[i]) for i in range(2)]
                taus, ages = [], []
                for i, tag in enumerate(_TAGS):  # steps 1 and 2 of the timing above
                    meas = plants[i].sense(rng, q[i], qd[i], true[i][0], true[i][1])
                    received = channel.receive(t, tag)
                    if received is None:
                        raise ValueError(f"side '{tag}' has received no message from its peer by t = {t:g} s")
                    ages.append(t - received.t_sent)
                    tau, states[i] = controllers[i].step(t, meas, received, states[i])
                    if k == 0:
                        _check_torque(tag, tau, q[i].size)
                    taus.append(np.array(tau, float))
                    channel.send(t, tag, controllers[i].message(states[i]))
                if k % timing.output_every == 0 or k == steps:
                    times.append(t)
                    records.append(_record(plants, controllers, states, q, qd, true, taus, t, ages))
        except (SimulationError, np.linalg.LinAlgError) as exc:
            failure = (
                t,
                f"t = {t:.6g} s: the estimated Jacobian is singular ({exc})"
                if isinstance(exc, np.linalg.LinAlgError)
                else str(exc),
            )
            break
        if k == steps:
            break
        before = [(q[i], qd[i]) for i in range(2)]
        estimates = [_estimates(st) for st in states] if k == 0 else []
        if k == 0:
            first = (before, taus, estimates)
        bad: list[str] = []
        for i, tag in enumerate(_TAGS):  # step 3
            try:
                with np.errstate(all="ignore"):  # finiteness is checked explicitly below
                    q[i], qd[i] = plants[i].step(t, q[i], qd[i], taus[i], dt, substeps)
            except (ValueError, OverflowError):  # math.cos(inf) in a generated kernel
                q[i] = np.full_like(q[i], np.nan)
            bad += [f"{name}_{tag}" for name, v in (("q", q[i]), ("qd", qd[i])) if not np.all(np.isfinite(v))]
        if bad:
            last = (before, taus, [_estimates(st) for st in states])
            why = _divergence(plants, controllers, last, first, bad, t, timing)
            failure = (t + dt, f"t = {t + dt:.6g} s: {why}")
            break
        if progress is not None:
            progress(t + dt)
    result = Result(t=np.array(times), signals=stack_records(records), meta=dict(meta or {}))
    if failure is not None:
        result.meta.update(status="failed", failure={"time_s": float(failure[0]), "reason": failure[1]})
        raise SimulationError(failure[1], time=float(failure[0]), result=result if records else None)
    return result


def _check_torque(tag: str, tau, n: int) -> None:
    """A controller's first torque has the side's ``n`` joints: a controller of the user's own that gets
    it wrong is told so here, not deep inside the plant."""
    if np.shape(tau) != (n,):
        raise TypeError(
            f"side '{tag}': the controller's step returned a torque of shape {np.shape(tau)}; it must be ({n},)"
        )


def _check_message(tag: str, message, m: int) -> None:
    """A controller's first message is a :class:`Message` with ``x``, ``xd`` of the ``m`` task axes."""
    x, xd = (np.shape(getattr(message, name, ())) for name in ("x", "xd"))
    if not isinstance(message, Message) or (x, xd) != ((m,), (m,)):
        raise TypeError(
            f"side '{tag}': the controller's message must be a Message with x and xd of shape ({m},), "
            f"got {type(message).__name__} with x {x}, xd {xd}"
        )


def _divergence(plants, controllers, last, first, bad, t: float, timing) -> str:
    """The diagnosis of a state that became non-finite over the sample from ``t`` [s]
    (:func:`~teleadapt.sim.diagnosis.diagnose_divergence`), from each side's last finite state and its
    first; ``last`` and ``first`` are ``([(q, qd)], [tau], [(theta_hat_d, theta_hat_k)])``, one entry per side."""
    from .diagnosis import LastSample, diagnose_divergence

    if not all(hasattr(c, "law") for c in controllers):  # the diagnosis reads the adaptive law's gains
        return f"{', '.join(bad)} became non-finite after the sample at t = {t:.6g} s"

    def at(sample, when: float) -> list[LastSample]:
        qs, taus, estimates = sample
        return [
            LastSample(
                tag=tag,
                t=when,
                plant=plants[i],
                law=controllers[i].law,  # type: ignore[attr-defined]  # checked above
                q=qs[i][0],
                qd=qs[i][1],
                theta_hat_d=estimates[i][0],
                theta_hat_k=estimates[i][1],
                tau=taus[i],
                bad=tuple(b for b in bad if b.endswith(f"_{tag}")),
                rk4=isinstance(plants[i], Plant),
            )
            for i, tag in enumerate(_TAGS)
        ]

    return diagnose_divergence(at(last, t), timing.dt, timing.substeps, start=at(first, 0.0))


def stack_records(records: list[dict]) -> dict[str, np.ndarray]:
    """Per-sample dicts of signals stacked into ``(T, k)`` arrays (empty when nothing was recorded)."""
    return {key: np.array([r[key] for r in records]) for key in records[0]} if records else {}


def _estimates(state) -> tuple[np.ndarray, np.ndarray]:
    """Copies of a controller state's ``theta_hat_d``, ``theta_hat_k`` (empty where it has none)."""
    return tuple(np.array(getattr(state, name, ()), float) for name in ("theta_hat_d", "theta_hat_k"))  # type: ignore[return-value]


def _record(plants, controllers, states, q, qd, true, taus, t: float, ages) -> dict:
    """The signals of sample ``t``: true plant values, torques, the controllers' diagnostics on the true
    state (``s``, ``V``, estimates; NaN and empty for a controller that has none), and the age
    ``t - t_sent`` [s] of the peer message each side stepped with (``received_age_m``, ``_s``)."""
    sides = []
    for i, tag in enumerate(_TAGS):
        plant, st, ctrl = plants[i], states[i], controllers[i]
        mdl = plant.model
        p = plant.p_at(t)
        x, xd, J = true[i]
        qdd = plant.acceleration(t, q[i], qd[i], taus[i])
        xdd = plant.task_acceleration(t, q[i], qd[i], qdd, J)
        if isinstance(ctrl, Diagnosable):
            x_peer, xd_peer = true[_TAGS.index(PEER[tag])][:2]
            sample = TrueSample(q[i], qd[i], x, xd, x_peer, xd_peer, mdl.M(q[i], p), mdl.theta_d(p), mdl.theta_k(p))
            d = ctrl.diagnostics(sample, st)
            s, V, th_d, th_k = d.s, d.V, d.theta_hat_d, d.theta_hat_k
        else:
            s, V, (th_d, th_k) = np.full(q[i].size, np.nan), np.nan, _estimates(st)
        record = SideRecord(
            f=plant.interaction_force(t, x, xd, xdd),
            q=q[i].copy(),
            qd=qd[i].copy(),
            qdd=qdd,
            x=x,
            xd=xd,
            xdd=xdd,
            tau=taus[i],
            s=s,
            V=np.array([V]),
            theta_hat_d=th_d,
            theta_hat_k=th_k,
            theta_d=mdl.theta_d(p),
        )
        sides.append((tag, mdl.kind, record))
    out = record_signals(sides)
    for tag, age, plant in zip(_TAGS, ages, plants, strict=True):
        out[f"received_age_{tag}"] = np.array([age])
        for key, value in plant.extra_signals().items():  # e.g. a MuJoCo wall's contact state
            out[f"{key}_{tag}"] = value
    return out
