"""``Result.meta`` of a run: what a scenario's run records about itself (robot, task, settings).

Shared by the NumPy engines (:mod:`teleadapt.sim.run`) and the compiled one (:mod:`teleadapt.fast.engine`),
in a module of its own so that neither engine imports the other.
"""

from __future__ import annotations

import dataclasses

from .timing import SampledTiming, timing_of

__all__ = ["output_every", "sampled_meta", "task_meta"]


def task_meta(sc) -> dict:
    """The robot and task of ``sc``: names, unit [m or px], settling threshold, true ``theta_k`` per side."""
    return {
        "robot": sc.robot,
        "task_labels": list(sc.task_labels),
        "task_unit": sc.task_unit,
        "settling_threshold": sc.settling_threshold,
        "theta_k_true_m": [float(v) for v in sc.master.robot.theta_k_values(sc.master.parameters)],
        "theta_k_true_s": [float(v) for v in sc.slave.robot.theta_k_values(sc.slave.parameters)],
    }


def output_every(sc) -> int:
    """Samples between recorded signals of a sampled-time scenario."""
    timing = timing_of(sc)
    assert isinstance(timing, SampledTiming), "output_every: a sampled-time scenario"
    return timing.output_every


def sampled_meta(sc, controller: str, T: float, master, slave, engine: str = "numpy") -> dict:
    """``Result.meta`` of a sampled-time run of ``sc`` (``master``, ``slave``: its :class:`Side` objects)."""
    tm = sc.timing
    method = f"RK4 x{tm.substeps} per sample, ZOH"
    if sc.plant.kind == "mujoco":
        method = (
            f"MuJoCo {sc.plant.integrator}, {tm.substeps} step(s) of {tm.dt / tm.substeps * 1e3:g} ms per sample, ZOH"
        )
    return {
        "scenario": sc.name,
        "title": sc.title,
        "controller": controller,
        "duration": T,
        "method": method,
        "rtol": None,
        "atol": None,
        "output_dt": output_every(sc) * tm.dt,
        "peer_acceleration": (
            f"filtered difference {tm.acceleration_cutoff_hz:g} Hz"
            if sc.simulation.peer_acceleration == "filtered"
            else "left out (zero)"
        ),
        "nfev": 4 * tm.substeps * round(T / tm.dt),
        "timing": "sampled",
        "dt": tm.dt,
        "engine": engine,
        "theta_md_names": list(master.model.theta_d_names),
        "theta_sd_names": list(slave.model.theta_d_names),
        "theta_k_names": list(master.model.theta_k_names),
        **task_meta(sc),
        "adapt_kinematics": master.controller.adapt_kinematics,
        "channel": dataclasses.asdict(sc.channel),
        "plant": _plant_meta(sc),
    }


def _plant_meta(sc) -> dict:
    """What simulated the true robots: ``kind``, and for MuJoCo its version, integrator, timestep [s] and
    the wall (or None)."""
    pl = sc.plant
    if pl.kind == "analytic":  # a wall here is a penalty wall
        return {"kind": "analytic"} if pl.wall is None else {"kind": "analytic", "wall": dataclasses.asdict(pl.wall)}
    from .mujoco_plant import mujoco_module

    return {
        "kind": pl.kind,
        "version": mujoco_module().__version__,
        "integrator": pl.integrator,
        "timestep": sc.timing.dt / sc.timing.substeps,
        "substeps": sc.timing.substeps,
        "wall": None if pl.wall is None else dataclasses.asdict(pl.wall),
    }
