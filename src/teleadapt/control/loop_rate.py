"""The velocity loop's rate, one side: how fast the feedback of (24) makes the sliding variable decay.

``M s_dot = -(J_hat^T K J_hat + k_D I) s + ...``, so its modes decay at ``eig(M^-1 (J_hat^T K J_hat + k_D I))``.
NumPy only, so that the sample-rate rule (:mod:`.tuning`) and the diagnosis of a run that diverged
(:mod:`teleadapt.sim.diagnosis`) share it without importing each other.
"""

from __future__ import annotations

import numpy as np

__all__ = ["velocity_loop_rate"]


def velocity_loop_rate(M, J_hat, K, joint_damping: float = 0.0) -> float:
    """Fastest rate ``max eig(M^-1 (J_hat^T K J_hat + k_D I))`` [1/s] of one side's sliding variable.

    ``M`` (n, n) joint-space inertia [kg m^2], ``J_hat`` (m, n) estimated Jacobian, ``K`` (m, m) or a scalar,
    ``joint_damping = k_D`` [N m s/rad].
    """
    M = np.asarray(M, float)
    J = np.atleast_2d(np.asarray(J_hat, float))
    K = np.asarray(K, float)
    K = K * np.eye(J.shape[0]) if K.ndim == 0 else K
    D = J.T @ K @ J + float(joint_damping) * np.eye(M.shape[0])
    return float(np.max(np.linalg.eigvals(np.linalg.solve(M, D)).real))
