"""When the engines evaluate things: continuous time (an ODE solver) or fixed-rate samples.

Made from a scenario's ``timing`` and ``simulation`` sections by :func:`timing_of`; the engines take them.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ContinuousTiming", "SampledTiming", "timing_of"]


@dataclass(frozen=True)
class ContinuousTiming:
    """The continuous loop integrated by the ``scipy.integrate`` solver ``method`` (``"DOP853"``, ...) with
    tolerances ``rtol``, ``atol``, signals every ``output_dt`` [s], at most ``max_steps`` solver steps."""

    method: str = "DOP853"
    rtol: float = 1e-8
    atol: float = 1e-10
    output_dt: float = 0.01
    max_steps: int = 1_000_000


@dataclass(frozen=True)
class SampledTiming:
    """Controllers every ``dt`` [s], torques held, plants by RK4 on ``substeps`` sub-intervals per sample;
    signals every ``output_every`` samples (and at the last)."""

    dt: float
    substeps: int = 1
    output_every: int = 1

    def __post_init__(self):
        if not self.dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {self.dt!r}")
        if self.substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {self.substeps!r}")
        if self.output_every < 1:
            raise ValueError(f"output_every must be >= 1, got {self.output_every!r}")

    def steps(self, duration: float) -> int:
        """Samples in ``duration`` [s]; ``ValueError`` unless ``dt`` divides it."""
        steps = round(duration / self.dt)
        if abs(steps * self.dt - duration) > 1e-9 * max(1.0, duration):
            raise ValueError(f"dt must be > 0 and divide the duration {duration:g} s, got {self.dt!r}")
        return steps


def timing_of(sc) -> ContinuousTiming | SampledTiming:
    """The timing of scenario ``sc``: its ``timing.policy`` with the ``simulation`` settings."""
    sim = sc.simulation
    if sc.timing.policy == "sampled":
        dt = sc.timing.dt
        return SampledTiming(dt=dt, substeps=sc.timing.substeps, output_every=max(1, round(sim.output_dt / dt)))
    return ContinuousTiming(
        method=sim.method, rtol=sim.rtol, atol=sim.atol, output_dt=sim.output_dt, max_steps=sim.max_steps
    )
