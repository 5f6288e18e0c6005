"""Remark 1 made concrete: parameter projection and a singularity-robust inverse.

Torque saturation lives in :class:`teleadapt.control.sampled.SampledPEB` (``tau_max``).

Projection (box sets)
    Each estimate is kept in ``[low_j, high_j]``.  In continuous time the update ``theta_dot = y`` is
    replaced by the standard discontinuous projection [Ioannou & Sun, Sec. 4.6]: a component that is
    on its bound and points outward is set to zero.  In sampled time the Euler step is followed by the
    Euclidean projection onto the box (clipping), which is the same operator in the limit ``dt -> 0``.
    Both keep ``(theta_hat - theta)^T L^-1 theta_hat_dot`` no larger than without projection when the
    true ``theta`` lies in the box and ``L`` is diagonal, so the Lyapunov argument survives.

Damped least squares (singularity-robust inverse of J_hat)
    ``J_hat^# = J_hat^T (J_hat J_hat^T + lambda^2 I)^-1`` with the schedule of Nakamura & Hanafusa /
    Chiaverini: ``lambda^2 = lambda_max^2 (1 - (sigma_min / epsilon)^2)`` when the smallest singular
    value ``sigma_min < epsilon``, and 0 otherwise — the exact inverse away from singularities, a
    bounded one near them.  The same formula serves a redundant robot (``J_hat`` of shape (m, n) with
    ``m < n``): with ``lambda = 0`` it is the right pseudo-inverse ``J_hat^T (J_hat J_hat^T)^-1``, and
    ``sigma_min`` is the smallest of its ``m`` singular values.  ``m > n`` is rejected (``J_hat J_hat^T``
    is then singular).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BoxProjection", "DampedInverse"]


@dataclass(frozen=True)
class BoxProjection:
    """Keep an estimate in ``low <= theta_hat <= high`` (element-wise)."""

    low: np.ndarray
    high: np.ndarray

    def __post_init__(self):
        low, high = np.asarray(self.low, float), np.asarray(self.high, float)
        if low.shape != high.shape or np.any(low >= high):
            raise ValueError("projection: need low < high element-wise, with equal lengths")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    def check_contains(self, theta: np.ndarray, field: str) -> None:
        """Raise ``ValueError`` naming ``field`` if ``theta`` is outside the box."""
        bad = np.nonzero((theta < self.low) | (theta > self.high))[0]
        if bad.size:
            j = int(bad[0])
            raise ValueError(
                f"{field}[{j}] = {theta[j]:g} lies outside its projection set [{self.low[j]:g}, {self.high[j]:g}]"
            )

    def rate(self, theta: np.ndarray, theta_dot: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Continuous-time projection of an update ``theta_dot`` (``out`` may be ``theta_dot``)."""
        out = theta_dot.copy() if out is None else out
        if out is not theta_dot:
            out[:] = theta_dot
        for j in range(out.size):
            if (theta[j] >= self.high[j] and out[j] > 0.0) or (theta[j] <= self.low[j] and out[j] < 0.0):
                out[j] = 0.0
        return out

    def clip(self, theta: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Sampled-time projection: nearest point of the box."""
        return np.clip(theta, self.low, self.high, out=out)


@dataclass(frozen=True)
class DampedInverse:
    """Singularity-robust inverse with damping ``lambda_max`` [task units] below ``epsilon``."""

    epsilon: float = 0.02
    lambda_max: float = 0.05

    def __post_init__(self):
        if not self.epsilon > 0.0 or not self.lambda_max >= 0.0:
            raise ValueError("damped inverse: need epsilon > 0 and lambda_max >= 0")

    def damping(self, J: np.ndarray) -> float:
        """``lambda^2`` for this Jacobian (shape (m, n), ``m <= n``)."""
        if J.shape[0] > J.shape[1]:
            raise ValueError(f"damped inverse: J has more rows than columns {J.shape}; need m <= n")
        sigma_min = np.linalg.svd(J, compute_uv=False)[-1]
        if sigma_min >= self.epsilon:
            return 0.0
        return self.lambda_max**2 * (1.0 - (sigma_min / self.epsilon) ** 2)

    def __call__(self, J: np.ndarray) -> np.ndarray:
        """``J^T (J J^T + lambda^2 I)^-1`` (``J^-1`` when square and undamped)."""
        lam2 = self.damping(J)
        if lam2 == 0.0 and J.shape[0] == J.shape[1]:
            return np.linalg.inv(J)
        return J.T @ np.linalg.inv(J @ J.T + lam2 * np.eye(J.shape[0]))
