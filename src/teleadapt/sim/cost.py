"""What a run will cost before it starts: closed-loop steps, memory of the recorded signals, time.

A run that cannot finish or cannot fit is refused with the numbers (:class:`CostError`) instead of
starting and growing until the machine gives out.  The time estimate is a *lower* bound built from
per-step costs measured on a 2-core machine (the NumPy sampled loop about 400 µs per closed-loop step of
the two-link pair, the compiled loop about 1 µs; both grow roughly with n² for n joints); the continuous
integrator's step count depends on the stiffness of the loop and is bounded at run time instead (the
step budget of :func:`teleadapt.sim.run.simulate`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

__all__ = [
    "Cost",
    "CostError",
    "available_memory",
    "estimate_cost",
    "check_cost",
    "record_times",
    "DEFAULT_MAX_HOURS",
    "ENGINES",
]

ENGINES = ("numpy", "compiled")
#: Refuse work estimated to need more than this many hours (``--max-hours`` overrides it).
DEFAULT_MAX_HOURS = 24.0
#: Seconds per closed-loop step of a two-joint pair, lower bounds measured on a 2-core machine.
_STEP_SECONDS = {"numpy": 2.0e-4, "compiled": 5.0e-7}
#: Seconds to evaluate and store one recorded sample of the continuous loop (NumPy).
_ROW_SECONDS = 1.0e-4
#: Bytes one recorded sample takes while a NumPy run holds it (measured about 6.5 kB for two joints).
_ROW_BYTES_NUMPY = 7_000


class CostError(ValueError):
    """The work asked for cannot finish in the allowed time or cannot fit in memory."""


@dataclass(frozen=True)
class Cost:
    """The estimated cost of ``runs`` runs of one scenario under one controller each.

    ``steps``: closed-loop samples of a sampled-time run (0 for continuous time, whose integrator steps
    are not known in advance); ``records``: recorded samples per run; ``record_bytes``: memory of the
    recorded signals of one run [B]; ``seconds``: a lower bound of the compute time of all runs [s].
    """

    steps: int
    records: int
    record_bytes: float
    seconds: float
    runs: int
    engine: str

    def describe(self) -> str:
        what = f"{self.steps:,} closed-loop steps" if self.steps else "continuous time"
        recorded = (
            f", {self.records:,} recorded samples each ({_bytes(self.record_bytes)} per run)"
            if self.records
            else ", metrics only"
        )
        return f"{self.runs:,} run(s) of {what}{recorded}, at least {_duration(self.seconds)} of compute"


def _bytes(b: float) -> str:
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("kiB", 2**10)):
        if b >= size:
            return f"{b / size:.3g} {unit}"
    return f"{b:.0f} B"


def _duration(s: float) -> str:
    if s >= 3600.0:
        return f"{s / 3600.0:,.3g} h"
    if s >= 60.0:
        return f"{s / 60.0:.3g} min"
    return f"{s:.3g} s"


def available_memory() -> float:
    """Memory the system can still give this process [B] (``MemAvailable``, else physical memory)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return math.inf


def record_times(duration: float, every: float) -> int:
    """Recorded samples of a run of ``duration`` [s] recorded every ``every`` [s], the end point included."""
    n = math.floor(duration / every * (1.0 + 1e-12))
    return n + 1 + int(duration - n * every > 1e-9 * max(1.0, duration))


def estimate_cost(
    sc, duration: float | None = None, *, engine: str = "numpy", runs: int = 1, record: bool = True
) -> Cost:
    """Steps, recorded memory and a lower bound of the time of ``runs`` runs of scenario ``sc``.

    ``duration`` [s] overrides the scenario's; ``record = False`` for runs that keep metrics only (the
    compiled batch of a sweep).  Sizes come from the robot description (no model is derived).
    """
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")

    T = sc.duration if duration is None else float(duration)
    if not (math.isfinite(T) and T > 0.0):
        raise CostError(f"duration must be a finite number > 0 s, got {duration!r}")
    n, m = sc.master.robot.n, sc.master.robot.m
    scale = max(1.0, (n / 2.0) ** 2)
    sampled = sc.timing.policy == "sampled"
    steps = round(T / sc.timing.dt) if sampled else 0
    records = record_times(T, sc.simulation.output_dt) if record else 0
    width = 2 * (6 * n + 4 * m + 2 * 20) + 4  # joints, task, estimates (generous), forces, V
    row_bytes = 8.0 * width if engine == "compiled" else _ROW_BYTES_NUMPY * scale
    if sampled:
        seconds = runs * steps * _STEP_SECONDS[engine] * scale
    else:
        seconds = runs * records * _ROW_SECONDS * scale
    return Cost(
        steps=steps, records=records, record_bytes=records * row_bytes, seconds=seconds, runs=runs, engine=engine
    )


def check_cost(costs, *, max_hours: float = DEFAULT_MAX_HOURS, memory: float | None = None) -> float:
    """Refuse work that cannot finish within ``max_hours`` or whose recorded signals of one run cannot fit
    in ``memory`` [B] (default: the memory available now); returns the total estimated seconds.

    ``costs``: a :class:`Cost` or an iterable of ``(label, Cost)``.
    """
    if isinstance(costs, Cost):
        costs = [("the run", costs)]
    costs = list(costs)
    memory = available_memory() if memory is None else memory
    for label, c in costs:
        if c.record_bytes > 0.8 * memory:
            raise CostError(
                f"{label}: the recorded signals need {_bytes(c.record_bytes)} but "
                f"{_bytes(memory)} of memory is available ({c.describe()}); shorten the duration or "
                f"record less often (simulation.output_dt)"
            )
    total = sum(c.seconds for _, c in costs)
    if total > max_hours * 3600.0:
        worst = max(costs, key=lambda lc: lc[1].seconds)
        raise CostError(
            f"this needs at least {_duration(total)} of compute, over the limit of {max_hours:g} h "
            f"(largest: {worst[0]}, {worst[1].describe()}); shorten the duration, or raise the limit "
            f"with --max-hours"
        )
    return total
