"""The metrics of a batch of runs: the one place a sweep touches the simulator.

Everything else in :mod:`teleadapt.sweep` uses only :func:`evaluate` and :data:`METRICS`.  The runs are
advanced by the compiled batch engine (:func:`teleadapt.fast.run_batch`): runs that share their side
models (robot, gravity, parameterization, interaction terms, timing and duration) go through one
compiled loop together.  A scenario in continuous time runs as its 1 kHz sampled-data counterpart
(:func:`teleadapt.fast.as_sampled`: ZOH torques, RK4 plants, the peer's acceleration from a filtered
difference), which is what a real controller would do; metrics are taken at every sample.
"""

from __future__ import annotations

import math

from ..fast import BATCH_METRICS, as_sampled, run_batch
from ..scenarios.schema import Scenario

__all__ = ["METRICS", "evaluate", "warm_up"]

#: The metrics of one run, in table order.  Task-space quantities are in the robot's task unit (m; px for
#: an image-space task): ``settling_time_s`` [s], the earliest time after which ``||x_m - x_s||`` stays
#: below 1 mm (1 px); ``rms_position_error``, ``final_position_error`` and ``max_position_error`` of
#: ``||x_m - x_s||``; ``peak_torque_Nm`` [N m], the largest joint torque of either robot; ``diverged``,
#: 1.0 when the simulation failed (singular Jacobian estimate, non-finite state) and 0.0 otherwise.
METRICS = tuple(name for name in BATCH_METRICS if name != "samples")


def _structure(sc: Scenario) -> tuple:
    """What must be equal for runs to share one compiled batch."""
    return (
        sc.master.robot,
        sc.slave.robot,
        sc.gravity,
        sc.parameterization,
        sc.timing,
        sc.duration,
        sc.master.interaction.active,
        sc.slave.interaction.active,
        sc.master.interaction.axes,
        sc.slave.interaction.axes,
        sc.master.force.axes,
        sc.slave.force.axes,
    )


def evaluate(scenarios: list[Scenario], controller: str) -> list[dict[str, float]]:
    """One metrics dict per scenario (same order), keys exactly :data:`METRICS`.

    NaN where a metric is undefined: ``settling_time_s`` when the error never stays below the
    threshold before the end of the run, every metric but ``diverged`` when the run diverged.
    ``diverged`` is 0.0 or 1.0.  Each scenario runs for its own ``duration`` [s].  One thread: a sweep
    runs one worker process per core.
    """
    sampled = [as_sampled(sc) for sc in scenarios]
    groups: dict[tuple, list[int]] = {}
    for i, sc in enumerate(sampled):
        groups.setdefault(_structure(sc), []).append(i)
    out: dict[int, dict[str, float]] = {}
    column = {name: BATCH_METRICS.index(name) for name in METRICS}
    for members in groups.values():
        rows = run_batch([sampled[i] for i in members], controller, threads=1)
        for i, row in zip(members, rows, strict=True):
            metrics = {name: float(row[column[name]]) for name in METRICS}
            if metrics["diverged"]:
                metrics = {**dict.fromkeys(METRICS, math.nan), "diverged": 1.0}
            out[i] = metrics
    return [out[i] for i in range(len(sampled))]  # every run is in one group


def warm_up(scenario: Scenario, controllers) -> None:
    """Compile (or load) the batch loop of ``scenario`` for ``controllers`` in this process, one sample each."""
    sc = as_sampled(scenario)
    for controller in controllers:
        run_batch([sc], controller, duration=sc.timing.dt, threads=1)
