"""One entry point: :func:`simulate` a scenario under one controller in continuous time."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp

from .build import build_loop
from .closed_loop import SimulationError
from .result import Result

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
        "theta_k_names": list(m.theta_k_names),
        "adapt_kinematics": loop.master.controller.adapt_kinematics,
    }
    return Result(t=sol.t.copy(), signals=signals, meta=meta)
