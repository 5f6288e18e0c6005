"""Exogenous forces ``f_h*(t)`` of the operator and ``f_e*(t)`` of the environment, (7)-(8) [N]."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["ForceProfile", "ZeroForce", "ConstantForce", "RaisedCosineForce", "PiecewiseLinearForce", "FORCE_KINDS"]


class ForceProfile:
    """A task-space force as a function of time; ``axes`` are the components that can be non-zero."""

    def __call__(self, t: float) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    @property
    def axes(self) -> tuple[int, ...]:  # pragma: no cover - interface
        raise NotImplementedError


@dataclass(frozen=True)
class ZeroForce(ForceProfile):
    dim: int

    def __call__(self, t: float) -> np.ndarray:
        return np.zeros(self.dim)

    @property
    def axes(self) -> tuple[int, ...]:
        return ()


@dataclass(frozen=True)
class ConstantForce(ForceProfile):
    value: tuple[float, ...]  # [N]

    def __call__(self, t: float) -> np.ndarray:
        return np.array(self.value, dtype=float)

    @property
    def axes(self) -> tuple[int, ...]:
        return tuple(i for i, v in enumerate(self.value) if v != 0.0)


@dataclass(frozen=True)
class RaisedCosineForce(ForceProfile):
    """``f*(t) = amplitude (1 - cos(omega t))``: rises smoothly from zero (Section 5.1.1)."""

    amplitude: tuple[float, ...]  # [N]
    omega: float  # [rad/s]

    def __call__(self, t: float) -> np.ndarray:
        return np.array(self.amplitude, dtype=float) * (1.0 - np.cos(self.omega * t))

    @property
    def axes(self) -> tuple[int, ...]:
        return tuple(i for i, v in enumerate(self.amplitude) if v != 0.0)


@dataclass(frozen=True)
class PiecewiseLinearForce(ForceProfile):
    """``f*(t)`` interpolated linearly between ``values[i]`` at ``times[i]`` [s], held before the first and
    after the last: an operator's push, hold, slide and pull."""

    times: tuple[float, ...]  # [s], increasing
    values: tuple[tuple[float, ...], ...]  # [N], one row per time
    _times: np.ndarray = field(init=False, repr=False, compare=False)
    _columns: tuple[np.ndarray, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self):  # the arrays np.interp reads, made once (it is called at every plant stage)
        v = np.asarray(self.values, dtype=float)
        object.__setattr__(self, "_times", np.asarray(self.times, dtype=float))
        object.__setattr__(self, "_columns", tuple(v[:, a].copy() for a in range(v.shape[1])))

    def __call__(self, t: float) -> np.ndarray:
        return np.array([np.interp(t, self._times, col) for col in self._columns])

    @property
    def axes(self) -> tuple[int, ...]:
        v = np.asarray(self.values, dtype=float)
        return tuple(a for a in range(v.shape[1]) if np.any(v[:, a] != 0.0))


#: Names accepted by the ``force.kind`` field of a scenario.
FORCE_KINDS = ("zero", "constant", "raised_cosine", "piecewise")


@dataclass(frozen=True)
class OffsetForce(ForceProfile):
    """``base(t) + offset``: how a spring anchored at ``x_r`` instead of the origin enters (7)-(8).

    ``f_h = f_h* - K_h (x_m - x_r) = (f_h* + K_h x_r) - K_h x_m`` (operator, offset ``+K_h x_r``) and
    ``f_e = f_e* + K_e (x_s - x_r) = (f_e* - K_e x_r) + K_e x_s`` (environment, offset ``-K_e x_r``).
    """

    base: ForceProfile
    offset: tuple[float, ...]  # [N]

    def __call__(self, t: float) -> np.ndarray:
        return self.base(t) + np.array(self.offset, dtype=float)

    @property
    def axes(self) -> tuple[int, ...]:
        return tuple(sorted(set(self.base.axes) | {i for i, v in enumerate(self.offset) if v != 0.0}))
