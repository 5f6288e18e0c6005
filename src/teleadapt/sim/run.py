"""One entry point: :func:`simulate` a scenario under one controller in continuous time."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp

from ..models.model import ROBOTS
from .build import build_loop, build_sampled, initial_state
from .closed_loop import SimulationError
from .result import Result
from .sampled import SensorModel, simulate_sampled

__all__ = ["simulate"]


def simulate(sc, controller: str, *, duration: float | None = None,
             progress: Callable[[float], None] | None = None) -> Result:
    """Integrate the closed loop of scenario ``sc`` under ``controller``.

    The integrator is ``scipy.integrate.solve_ivp`` with the scenario's ``simulation.method`` (default
    DOP853, an explicit 8th-order Runge-Kutta method with error control), relative tolerance ``rtol`` and
    absolute tolerance ``atol``; signals are recorded every ``output_dt`` seconds from the integrator's
    dense output.  ``duration`` [s] overrides the scenario's (for short test runs); ``progress(t)`` is
    called with the simulated time as the integrator advances.

    Raises
    ------
    SimulationError
        If the loop becomes singular or the integrator fails; the message says when and why.
    """
    T = sc.duration if duration is None else float(duration)
    if not T > 0.0:
        raise ValueError(f"duration must be > 0 s, got {duration!r}")
    if sc.timing.policy == "sampled":
        return _simulate_sampled(sc, controller, T, progress)
    loop, X0 = build_loop(sc, controller)
    sim = sc.simulation
    t_eval = np.arange(0.0, T + 0.5 * sim.output_dt, sim.output_dt)
    t_eval = t_eval[t_eval <= T]

    def rhs(t, X):
        if progress is not None:
            progress(t)
        return loop.rhs(t, X)

    wall = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, T), X0, method=sim.method, rtol=sim.rtol, atol=sim.atol, t_eval=t_eval)
    wall = time.perf_counter() - wall
    if sol.status != 0:
        raise SimulationError(f"{sc.name}/{controller}: the integrator stopped at t = {sol.t[-1]:.6g} s: "
                              f"{sol.message}")
    if not np.all(np.isfinite(sol.y)):
        raise SimulationError(f"{sc.name}/{controller}: the state became non-finite")
    records = [loop.signals(t, X) for t, X in zip(sol.t, sol.y.T)]
    signals = {k: np.array([r[k] for r in records]) for k in records[0]}
    m, s = loop.master.model, loop.slave.model
    meta = {
        "scenario": sc.name, "title": sc.title, "controller": controller, "duration": T,
        "method": sim.method, "rtol": sim.rtol, "atol": sim.atol, "output_dt": sim.output_dt,
        "peer_acceleration": sim.peer_acceleration, "nfev": int(sol.nfev), "wall_s": wall,
        "theta_md_names": list(m.theta_d_names), "theta_sd_names": list(s.theta_d_names),
        "theta_k_names": list(m.theta_k_names), **_task_meta(sc),
        "adapt_kinematics": loop.master.controller.adapt_kinematics, "timing": "continuous",
    }
    return Result(t=sol.t.copy(), signals=signals, meta=meta)


def _task_meta(sc) -> dict:
    desc = ROBOTS[sc.robot]
    return {"robot": sc.robot, "task_labels": list(desc.task_labels), "task_unit": desc.task_unit,
            "theta_k_true_m": [float(v) for v in desc.theta_k_values(sc.master.parameters)],
            "theta_k_true_s": [float(v) for v in desc.theta_k_values(sc.slave.parameters)]}


def output_every(sc) -> int:
    """Samples between recorded signals of a sampled-time scenario."""
    return max(1, round(sc.simulation.output_dt / sc.timing.dt))


def sampled_meta(sc, controller: str, T: float, master, slave, engine: str = "numpy") -> dict:
    """``Result.meta`` of a sampled-time run of ``sc`` (``master``, ``slave``: its :class:`Side` objects)."""
    tm = sc.timing
    return {
        "scenario": sc.name, "title": sc.title, "controller": controller, "duration": T,
        "method": f"RK4 x{tm.substeps} per sample, ZOH", "rtol": None, "atol": None,
        "output_dt": output_every(sc) * tm.dt,
        "peer_acceleration": (f"filtered difference {tm.acceleration_cutoff_hz:g} Hz"
                              if sc.simulation.peer_acceleration == "filtered" else "left out (zero)"),
        "nfev": 4 * tm.substeps * round(T / tm.dt), "timing": "sampled", "dt": tm.dt, "engine": engine,
        "theta_md_names": list(master.model.theta_d_names), "theta_sd_names": list(slave.model.theta_d_names),
        "theta_k_names": list(master.model.theta_k_names), **_task_meta(sc),
        "adapt_kinematics": master.controller.adapt_kinematics,
    }


def _simulate_sampled(sc, controller: str, T: float, progress) -> Result:
    """Fixed-rate controllers with ZOH torques; plants by RK4 between samples (see sim.sampled)."""
    master, slave, ctrl_m, ctrl_s = build_sampled(sc, controller)
    x0 = initial_state(sc)
    tm, se = sc.timing, sc.sensors
    sensors = SensorModel(encoder_counts=se.encoder_counts, joint_noise_std=se.joint_noise_std,
                          task_noise_std=se.task_noise_std, measure_velocity=se.measure_velocity, seed=se.seed)
    every = output_every(sc)
    wall = time.perf_counter()
    meta = sampled_meta(sc, controller, T, master, slave)
    try:
        r = simulate_sampled(master, slave, ctrl_m, ctrl_s, x0["q_m"], x0["q_s"], x0, T, tm.dt,
                             substeps=tm.substeps, sensors=sensors, output_every=every, progress=progress,
                             meta=meta)
    except ValueError as exc:
        raise SimulationError(f"{sc.name}/{controller}: {exc}") from exc
    r.meta["wall_s"] = time.perf_counter() - wall
    return r
