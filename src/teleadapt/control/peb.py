"""The adaptive position-error-based (PEB) controller of Section 3.3, and the baseline of [6].

Master and slave run the *same* law with "own" and "peer" swapped, so one class serves both sides:

=====================  ==============================================  ===========
paper (master side)    here                                            equation
=====================  ==============================================  ===========
x_dot_mr               ``xd_r = xd_peer - alpha dx``                    (18)
q_dot_mr               ``qd_r = J_hat^-1(q, theta_hat_k) xd_r``         (17)
s_m                    ``s = qd - qd_r``                                (19)
tau_m                  ``Y_d theta_hat_d - J_hat^T K (J_hat qd - xd_peer + alpha dx)``  (24)
theta_hat_md_dot       ``-L_d Y_d^T s``                                 (26)
theta_hat_mk_dot       ``2 L_k Y_k^T K (dxd + alpha dx)``               (28)
=====================  ==============================================  ===========

with ``dx = x - x_peer`` and ``dxd = xd - xd_peer`` from the task-space sensors.  In (24) the velocity
error is the *estimated* one, ``J_hat qd - xd_peer`` (the paper prints ``x_hat_m - x_dot_s``, see
``docs/paper-errata.md``); in (28) it is the *measured* one — this pairing is what makes the Lyapunov
derivative (35) exact.

The reference acceleration ``qdd_r = J_hat^-1 (xdd_peer - alpha dxd - d/dt(J_hat) qd_r)`` needs the
peer's task acceleration ``xdd_peer`` and ``d/dt J_hat = J_dot_k(q, qd, theta_hat_k) + J_k(q,
theta_hat_k_dot)`` (``J`` is linear in ``theta_k``).  The torque is affine in ``xdd_peer``::

    tau = A xdd_peer + tau_0,    A = M_hat J_hat^-1

:meth:`AdaptivePEB.prepare` returns ``A`` and ``tau_0`` so that a simulation can close the algebraic
loop between the two sides exactly, or feed an estimate of ``xdd_peer``; :meth:`AdaptivePEB.finish`
then gives ``tau`` and ``theta_hat_d_dot``.

The baseline ("the scheme in [6]") is the same controller with ``adapt_kinematics=False``: its
kinematic estimates stay at their initial (wrong) values; everything else, including the sensors it
reads, is identical, so that a comparison isolates kinematic adaptation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..models.model import SideModel

__all__ = ["PEBGains", "AdaptivePEB", "Prepared", "CONTROLLERS", "make_controller"]


@dataclass(frozen=True)
class PEBGains:
    """Gains of one side: ``alpha`` [1/s], ``K`` (m, m), ``L_d`` (p_d, p_d), ``L_k`` (w, w)."""

    alpha: float
    K: np.ndarray
    L_d: np.ndarray
    L_k: np.ndarray


@dataclass(frozen=True)
class Prepared:
    """Every term of one side's law that does not need the peer's acceleration."""

    s: np.ndarray  # sliding vector (19)
    qd_r: np.ndarray
    qdd_r0: np.ndarray  # qdd_r = J_hat_inv xdd_peer + qdd_r0
    J_hat_inv: np.ndarray
    A: np.ndarray  # tau = A xdd_peer + tau_0
    tau_0: np.ndarray
    tau_fb: np.ndarray  # - J_hat^T K (dxd_hat + alpha dx)
    theta_hat_k_dot: np.ndarray
    dx: np.ndarray
    dxd: np.ndarray


class AdaptivePEB:
    """One side of the adaptive PEB teleoperation controller (24)-(29).

    Parameters
    ----------
    model
        The side's compiled model; the controller uses only its regressors ``Y_d, Y_M, Y_k`` and the
        Jacobian at the *estimated* kinematic parameters, never the true values.
    gains
        :class:`PEBGains`.
    adapt_kinematics
        ``True``: the proposed scheme.  ``False``: the dynamics-only baseline of [6].
    """

    def __init__(self, model: SideModel, gains: PEBGains, adapt_kinematics: bool = True):
        self.model = model
        self.gains = gains
        self.adapt_kinematics = adapt_kinematics

    def prepare(self, q, qd, x, xd, x_peer, xd_peer, theta_hat_d, theta_hat_k) -> Prepared:
        """Terms of the law from own joint/task measurements and the peer's task position/velocity."""
        mdl, g = self.model, self.gains
        dx = x - x_peer
        dxd = xd - xd_peer
        J_hat = mdl.J_k(q, theta_hat_k)
        J_hat_inv = np.linalg.inv(J_hat)
        if self.adapt_kinematics:
            theta_hat_k_dot = 2.0 * g.L_k @ (mdl.Y_k(q, qd).T @ (g.K @ (dxd + g.alpha * dx)))
        else:
            theta_hat_k_dot = np.zeros_like(theta_hat_k)
        qd_r = J_hat_inv @ (xd_peer - g.alpha * dx)
        J_hat_dot = mdl.J_dot_k(q, qd, theta_hat_k) + mdl.J_k(q, theta_hat_k_dot)
        qdd_r0 = J_hat_inv @ (-g.alpha * dxd - J_hat_dot @ qd_r)
        M_hat = (mdl.Y_M(q) @ theta_hat_d).T
        tau_fb = -J_hat.T @ (g.K @ (J_hat @ qd - xd_peer + g.alpha * dx))
        tau_0 = mdl.Y_d(q, qd, qd_r, qdd_r0) @ theta_hat_d + tau_fb
        return Prepared(
            s=qd - qd_r,
            qd_r=qd_r,
            qdd_r0=qdd_r0,
            J_hat_inv=J_hat_inv,
            A=M_hat @ J_hat_inv,
            tau_0=tau_0,
            tau_fb=tau_fb,
            theta_hat_k_dot=theta_hat_k_dot,
            dx=dx,
            dxd=dxd,
        )

    def finish(self, prep: Prepared, q, qd, xdd_peer, theta_hat_d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(tau, theta_hat_d_dot, qdd_r)`` once the peer's task acceleration is known."""
        qdd_r = prep.J_hat_inv @ xdd_peer + prep.qdd_r0
        Y = self.model.Y_d(q, qd, prep.qd_r, qdd_r)
        tau = Y @ theta_hat_d + prep.tau_fb
        theta_hat_d_dot = -self.gains.L_d @ (Y.T @ prep.s)
        return tau, theta_hat_d_dot, qdd_r


#: Controller names a scenario may use -> whether kinematics are adapted.
CONTROLLERS = {"proposed": True, "baseline": False}


def make_controller(name: str, model: SideModel, gains: PEBGains) -> AdaptivePEB:
    """``"proposed"`` (Section 3.3) or ``"baseline"`` (the dynamics-only scheme of [6])."""
    if name not in CONTROLLERS:
        raise ValueError(f"controller must be one of {sorted(CONTROLLERS)}, got {name!r}")
    return AdaptivePEB(model, gains, adapt_kinematics=CONTROLLERS[name])
