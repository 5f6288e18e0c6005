"""One entry point: :func:`simulate` a scenario under one controller, with the NumPy or the compiled engine."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from scipy.integrate import BDF, DOP853, LSODA, RK45, Radau

from ..control.protocol import ControllerFactory, SampledController, SideContext
from .build import build_loop, build_sampled, initial_state
from .channel import channel_of
from .closed_loop import SimulationError
from .cost import record_times
from .meta import sampled_meta, task_meta
from .result import Result
from .sampled import simulate_sampled, stack_records
from .timing import ContinuousTiming, SampledTiming, timing_of

__all__ = ["simulate", "output_times", "mujoco_sampled", "ENGINES"]

#: The engines :func:`simulate` runs: the NumPy reference, or the Numba-compiled sampled loop.
ENGINES = ("numpy", "compiled")


_SOLVERS = {"RK45": RK45, "DOP853": DOP853, "Radau": Radau, "BDF": BDF, "LSODA": LSODA}
#: Integrator steps between two checks of the projected step count.
_BUDGET_CHECK = 200


def output_times(duration: float, every: float) -> np.ndarray:
    """Recording times ``0, every, 2 every, ...`` [s] up to ``duration``, which is always the last one."""
    t = np.arange(record_times(duration, every)) * every
    t[-1] = duration
    return t


def simulate(
    sc,
    controller: str | ControllerFactory,
    *,
    engine: str = "numpy",
    duration: float | None = None,
    progress: Callable[[float], None] | None = None,
) -> Result:
    """Simulate the closed loop of scenario ``sc`` under ``controller``.

    A sampled-time scenario (``timing.policy = "sampled"``) runs the sampled loop of
    :mod:`teleadapt.sim.sampled`, with ``engine="numpy"`` or, the same numerics compiled,
    ``engine="compiled"`` (:func:`teleadapt.fast.engine.simulate_compiled`; ``progress`` is then called
    once, at the end).  A continuous-time one runs on the NumPy engine only: the integrator is the
    ``scipy.integrate`` solver named by the scenario's ``simulation.method`` (default DOP853, an explicit
    8th-order Runge-Kutta method with error control), stepped as ``solve_ivp`` does, with relative
    tolerance ``rtol`` and absolute tolerance ``atol``; signals are recorded every ``output_dt`` seconds
    from the dense output, and at the final time.  A continuous run may take ``simulation.max_steps``
    integrator steps: once the steps it has taken project to more than that by the end, it stops as
    failed, naming the loop's stiffness.  ``duration`` [s] overrides the scenario's (for short test
    runs); ``progress(t)`` is called with the simulated time as it advances.

    Parameters
    ----------
    sc : teleadapt.Scenario
        From ``teleadapt.load_scenario`` or ``teleadapt.parse_scenario``.
    controller : str or callable
        ``"proposed"`` (adapts kinematics), ``"baseline"`` (keeps its kinematic estimates),
        ``"baseline_nominal"`` (also computes ``x`` from its nominal kinematics) or ``"delay_robust"``; or
        a controller of your own: a callable ``factory(side)`` that is given each side's
        :class:`~teleadapt.control.protocol.SideContext` and returns that side's
        :class:`~teleadapt.control.protocol.SampledController` (sampled-time scenarios, NumPy engine; a
        continuous one runs as ``teleadapt.as_sampled(sc)``).
    engine : {"numpy", "compiled"}
        The NumPy reference or the compiled sampled loop (sampled-time scenarios only).  On the MuJoCo
        plant, ``"compiled"`` steps the compiled controllers in the NumPy engine's loop, MuJoCo stepping
        the plants (the compiled loop integrates the analytic plant only).
    duration : float, optional
        Simulated time [s]; default the scenario's ``duration``.
    progress : callable, optional
        ``progress(t)`` with the simulated time ``t`` [s].

    Returns
    -------
    teleadapt.Result
        ``t`` [s] and named signals (positions ``x_m``, ``x_s`` [task unit: m or px], joint angles [rad],
        forces [N], estimates); ``meta`` holds the settings and solver statistics (``wall_s`` [s]).

    Raises
    ------
    SimulationError
        If the loop becomes singular or non-finite, or the integrator fails or runs out of steps; the
        message says when and why, ``exc.time`` is that time [s] and ``exc.result`` the run recorded up to
        it (``meta["status"] = "failed"``, ``meta["failure"]``), None if nothing could be recorded.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    own = not isinstance(controller, str)
    if own:
        _check_own(controller, engine)
    if sc.plant.kind == "mujoco":  # sampled; "compiled": its controllers compiled, MuJoCo stepping the plants
        sc = mujoco_sampled(sc)
    timing = timing_of(sc)
    if own and not isinstance(timing, SampledTiming):
        raise ValueError(
            f"a controller of your own ({_name(controller)}) is a sampled-time controller and {sc.name} is "
            "continuous: run teleadapt.as_sampled(scenario)"
        )
    if engine == "compiled" and not isinstance(timing, SampledTiming):
        raise ValueError(
            f"engine='compiled' runs sampled-time scenarios only ({sc.name} is continuous; allowed for it: "
            "engine='numpy'); teleadapt.fast.as_sampled(scenario) makes a sampled one"
        )
    T = sc.duration if duration is None else float(duration)
    if not (np.isfinite(T) and T > 0.0):
        raise ValueError(f"duration must be a finite number > 0 s, got {duration!r}")
    if own or (engine == "compiled" and sc.plant.kind == "mujoco"):
        assert isinstance(timing, SampledTiming)  # checked above, or mujoco_sampled made it sampled
        return _simulate_sampled(sc, controller, T, timing, progress, compiled=engine == "compiled")
    assert isinstance(controller, str)  # a controller of one's own returned above
    if engine == "compiled":
        result = _compiled_engine()(sc, controller, duration=T)
        if progress is not None:
            progress(T)
        return result
    if isinstance(timing, SampledTiming):
        return _simulate_sampled(sc, controller, T, timing, progress)
    loop, X0 = build_loop(sc, controller)
    sim = sc.simulation
    t_eval = output_times(T, timing.output_dt)

    def rhs(t, X):
        if progress is not None:
            progress(t)
        return loop.rhs(t, X)

    wall = time.perf_counter()
    Y, steps, nfev, failure = _integrate(rhs, loop, X0, T, timing, t_eval)
    wall = time.perf_counter() - wall
    m, s = loop.master.model, loop.slave.model
    meta = {
        "scenario": sc.name,
        "title": sc.title,
        "controller": controller,
        "duration": T,
        "method": sim.method,
        "rtol": sim.rtol,
        "atol": sim.atol,
        "output_dt": sim.output_dt,
        "peer_acceleration": sim.peer_acceleration,
        "nfev": nfev,
        "steps": steps,
        "wall_s": wall,
        "theta_md_names": list(m.theta_d_names),
        "theta_sd_names": list(s.theta_d_names),
        "theta_k_names": list(m.theta_k_names),
        **task_meta(sc),
        "adapt_kinematics": loop.master.controller.adapt_kinematics,
        "timing": "continuous",
    }
    records = []
    for t, X in zip(t_eval, Y, strict=False):
        try:
            records.append(loop.signals(t, X))
        except SimulationError as exc:  # a sample the integrator reached but the loop cannot evaluate
            failure = failure or (float(t), str(exc))
            break
    result = Result(t=t_eval[: len(records)].copy(), signals=stack_records(records), meta=meta)
    if failure is not None:
        _fail(sc, controller, result, *failure)
    return result


def mujoco_sampled(sc):
    """``sc`` as the MuJoCo plant runs it: a continuous-time scenario becomes its 1 kHz sampled counterpart
    (:func:`teleadapt.fast.as_sampled`), the title saying so; a sampled one is returned unchanged."""
    if sc.timing.policy == "sampled":
        return sc
    import dataclasses

    from ..fast.engine import as_sampled

    return dataclasses.replace(as_sampled(sc), title=f"{sc.title} (its 1 kHz sampled counterpart)")


def _compiled_engine() -> Callable[..., Result]:
    """:func:`teleadapt.fast.engine.simulate_compiled`, imported on first use (it loads Numba)."""
    from ..fast.engine import simulate_compiled

    return simulate_compiled


def _fail(sc, controller: str, result: Result, t: float, reason: str):
    """Mark ``result`` failed at ``t`` [s] and raise the SimulationError that carries it."""
    result.meta.update(status="failed", failure={"time_s": float(t), "reason": reason})
    exc = SimulationError(f"{sc.name}/{controller}: {reason}", time=float(t), result=result if result.t.size else None)
    raise exc


def _integrate(rhs, loop, X0, T: float, timing: ContinuousTiming, t_eval: np.ndarray):
    """Step the solver as ``solve_ivp`` does, keeping the samples reached when it fails.

    Returns ``(Y, steps, nfev, failure)``: the states at the first ``len(Y)`` times of ``t_eval``, the
    steps taken, the right-hand-side evaluations, and ``(t, reason)`` or None.
    """
    solver = _SOLVERS[timing.method](rhs, 0.0, X0, T, rtol=timing.rtol, atol=timing.atol)
    max_steps = timing.max_steps
    Y = np.empty((t_eval.size, X0.size))
    done, steps, failure = 0, 0, None
    while solver.status == "running":
        t_before = solver.t
        try:
            message = solver.step()
        except SimulationError as exc:
            failure = (float(t_before), str(exc))
            break
        steps += 1
        if solver.status == "failed":
            why = loop.diagnose(solver.t, solver.y)
            failure = (
                float(solver.t),
                f"the integrator stopped at t = {solver.t:.6g} s: {str(message).rstrip('.')}"
                + (f"; {why}" if why else ""),
            )
            break
        if not np.all(np.isfinite(solver.y)):
            failure = (float(solver.t), f"t = {solver.t:.6g} s: the state became non-finite")
            break
        upto = int(np.searchsorted(t_eval, solver.t, side="right"))
        if upto > done:
            Y[done:upto] = solver.dense_output()(t_eval[done:upto]).T
            done = upto
        if steps % _BUDGET_CHECK == 0 and solver.status == "running":
            projected = steps * T / max(solver.t, 1e-300)
            if projected > max_steps:
                failure = (float(solver.t), _stiffness_message(loop, solver, steps, projected, max_steps, T))
                break
    return Y[:done], steps, int(solver.nfev), failure


def _stiffness_message(loop, solver, steps: int, projected: float, max_steps: int, T: float) -> str:
    """Why a run would need too many steps: the fastest mode of the loop's Jacobian at the current state."""
    t, X = solver.t, solver.y
    try:
        f0 = loop.rhs(t, X)
        jac = np.empty((X.size, X.size))
        for j in range(X.size):
            h = 1e-7 * max(1.0, abs(X[j]))
            Xh = X.copy()
            Xh[j] += h
            jac[:, j] = (loop.rhs(t, Xh) - f0) / h
        fastest = float(np.max(np.abs(np.linalg.eigvals(jac))))
        stiff = f"its fastest mode is {fastest:.3g} 1/s (largest |eigenvalue| of the closed loop's Jacobian here)"
    except (SimulationError, np.linalg.LinAlgError, ValueError):
        stiff = "its Jacobian could not be evaluated here"
    return (
        f"t = {t:.6g} s: the integrator's steps average {t / steps:.3g} s, so reaching {T:g} s would take "
        f"about {projected:.3g} steps, over simulation.max_steps = {max_steps}; the loop is stiff: {stiff}. "
        "Lower the gains, use an implicit method (simulation.method = 'Radau' or 'BDF'), or run it sampled "
        "(timing.policy = 'sampled')"
    )


def _name(factory) -> str:
    """How a run under a controller of the user's own is named: its factory's ``__name__``."""
    return getattr(factory, "__name__", type(factory).__name__)


def _check_own(factory, engine: str) -> None:
    """A controller of the user's own is a callable factory and runs on the NumPy engine."""
    if not callable(factory):
        raise TypeError(
            f"controller must be the name of a built-in controller or a callable factory(side) -> controller, "
            f"got {type(factory).__name__}"
        )
    if engine != "numpy":
        raise ValueError(
            f"engine={engine!r} runs the built-in controllers only; a controller of your own ({_name(factory)}) "
            "runs on engine='numpy'"
        )


def _own_controllers(sc, factory, sides, x0: dict, dt: float) -> tuple[SampledController, SampledController]:
    """Each side's controller from ``factory(SideContext)``, checked against the protocol."""
    name = _name(factory)
    out = []
    for tag, side, lim in (("m", sides[0], sc.protection.tau_max_m), ("s", sides[1], sc.protection.tau_max_s)):
        law_model = side.controller.model
        ctx = SideContext(
            tag=tag,
            kind=law_model.kind,
            dt=dt,
            n=law_model.n,
            m=law_model.m,
            model=law_model,
            theta_hat_d0=np.array(x0[f"theta_hat_{tag}d"], float),
            theta_hat_k0=np.array(x0[f"theta_hat_{tag}k"], float),
            tau_max=None if lim is None else np.array(lim, float),
        )
        ctrl = factory(ctx)
        if not isinstance(ctrl, SampledController):
            raise TypeError(
                f"{name} returned a {type(ctrl).__name__} for side '{tag}', which is not a SampledController: "
                "it needs dt [s], init(q0, x0, theta_hat_d0, theta_hat_k0), "
                "step(t, measurement, received, state) -> (tau, state) and message(state) -> Message"
            )
        if not abs(float(ctrl.dt) - dt) <= 1e-12 * dt:
            raise ValueError(f"{name}: side '{tag}' has dt = {ctrl.dt!r} s; the scenario samples at dt = {dt:g} s")
        out.append(ctrl)
    return out[0], out[1]


def _simulate_sampled(sc, controller, T: float, timing: SampledTiming, progress, compiled: bool = False) -> Result:
    """Fixed-rate controllers with ZOH torques; plants by RK4 between samples (see sim.sampled).
    ``controller``: a built-in controller's name, or a factory of the user's own (:func:`simulate`);
    ``compiled``: the built-in controllers' compiled twins (:class:`~teleadapt.fast.controller.CompiledSampledPEB`)
    step in this loop, for a plant the compiled loop cannot integrate (MuJoCo)."""
    own = not isinstance(controller, str)
    master, slave, peb_m, peb_s = build_sampled(sc, "proposed" if own else controller)
    x0 = initial_state(sc)
    ctrls: tuple[SampledController, SampledController] = (peb_m, peb_s)
    if own:
        ctrls = _own_controllers(sc, controller, (master, slave), x0, timing.dt)
        controller = _name(controller)
    elif compiled:
        from ..fast.controller import CompiledSampledPEB

        ctrls = (CompiledSampledPEB.from_sampled(peb_m), CompiledSampledPEB.from_sampled(peb_s))
    wall = time.perf_counter()
    meta = sampled_meta(sc, controller, T, master, slave, engine="compiled" if compiled else "numpy")
    if own:
        meta["adapt_kinematics"] = None  # not known of a controller of the user's own
    try:
        r = simulate_sampled(
            (master.plant, slave.plant),
            ctrls,
            (x0["q_m"], x0["q_s"]),
            ((x0["theta_hat_md"], x0["theta_hat_mk"]), (x0["theta_hat_sd"], x0["theta_hat_sk"])),
            T,
            timing,
            channel=channel_of(sc.channel, timing.dt),
            seed=sc.sensors.seed,
            progress=progress,
            meta=meta,
        )
    except SimulationError as exc:
        if exc.result is not None:
            exc.result.meta["wall_s"] = time.perf_counter() - wall
        raise SimulationError(f"{sc.name}/{controller}: {exc}", time=exc.time, result=exc.result) from None
    except ValueError as exc:
        raise SimulationError(f"{sc.name}/{controller}: {exc}") from exc
    r.meta["wall_s"] = time.perf_counter() - wall
    return r
