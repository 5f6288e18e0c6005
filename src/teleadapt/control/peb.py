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
from .robust import BoxProjection, DampedInverse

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
    task_position
        ``"sensor"``: the controller's own task position and velocity come from a task-space sensor (the
        proposed scheme needs this).  ``"nominal"``: it computes them from its kinematic estimate,
        ``x = h(q, theta_hat_k)``, ``xd = J_hat qd`` — how a dynamics-only scheme that "knows" its
        kinematics would run.  The peer still receives whatever this side believes its position is.
    inverse
        ``None``: ``J_hat^-1``; a :class:`~teleadapt.control.robust.DampedInverse`: damped least squares.
    projection_d, projection_k
        Optional :class:`~teleadapt.control.robust.BoxProjection` of the estimates (Remark 1).
    """

    def __init__(self, model: SideModel, gains: PEBGains, adapt_kinematics: bool = True,
                 task_position: str = "sensor", inverse: DampedInverse | None = None,
                 projection_d: BoxProjection | None = None, projection_k: BoxProjection | None = None):
        if task_position not in TASK_POSITION:
            raise ValueError(f"task_position must be one of {TASK_POSITION}, got {task_position!r}")
        self.model = model
        self.gains = gains
        self.adapt_kinematics = adapt_kinematics
        self.task_position = task_position
        self.inverse = inverse
        self.projection_d = projection_d
        self.projection_k = projection_k

    def task_state(self, q, qd, x_sensor, xd_sensor, theta_hat_k):
        """``(x, xd)`` as this controller takes them (sensor, or its nominal kinematics)."""
        if self.task_position == "sensor":
            return x_sensor, xd_sensor
        return self.model.h_k(q, theta_hat_k), self.model.J_k(q, theta_hat_k) @ qd

    def prepare(self, q, qd, x, xd, x_peer, xd_peer, theta_hat_d, theta_hat_k) -> Prepared:
        """Terms of the law from own joint/task measurements and the peer's task position/velocity."""
        mdl, g = self.model, self.gains
        dx = x - x_peer
        dxd = xd - xd_peer
        J_hat = mdl.J_k(q, theta_hat_k)
        J_hat_inv = np.linalg.inv(J_hat) if self.inverse is None else self.inverse(J_hat)
        if self.adapt_kinematics:
            theta_hat_k_dot = 2.0 * g.L_k @ (mdl.Y_k(q, qd).T @ (g.K @ (dxd + g.alpha * dx)))
            if self.projection_k is not None:
                theta_hat_k_dot = self.projection_k.rate(theta_hat_k, theta_hat_k_dot)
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

    def lyapunov(self, prep: Prepared, M_true, theta_d_true, theta_k_true, theta_hat_d, theta_hat_k) -> float:
        """This side's term of (32): (33) for the master, (34) for the slave [J].

        Needs the true combined inertia and true parameters, so it is an analysis quantity, never used
        by the law.  Without kinematic adaptation the kinematic term is left out (``L_k`` is not used).
        """
        g = self.gains
        d_d = theta_d_true - theta_hat_d
        V = 0.5 * prep.s @ M_true @ prep.s + g.alpha * prep.dx @ g.K @ prep.dx
        V += 0.5 * d_d @ np.linalg.solve(g.L_d, d_d)
        if self.adapt_kinematics:
            d_k = theta_k_true - theta_hat_k
            V += 0.5 * d_k @ np.linalg.solve(g.L_k, d_k)
        return float(V)

    def finish(self, prep: Prepared, q, qd, xdd_peer, theta_hat_d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(tau, theta_hat_d_dot, qdd_r)`` once the peer's task acceleration is known."""
        qdd_r = prep.J_hat_inv @ xdd_peer + prep.qdd_r0
        Y = self.model.Y_d(q, qd, prep.qd_r, qdd_r)
        tau = Y @ theta_hat_d + prep.tau_fb
        theta_hat_d_dot = -self.gains.L_d @ (Y.T @ prep.s)
        if self.projection_d is not None:
            theta_hat_d_dot = self.projection_d.rate(theta_hat_d, theta_hat_d_dot)
        return tau, theta_hat_d_dot, qdd_r


TASK_POSITION = ("sensor", "nominal")

#: Controller names a scenario may use -> (adapt kinematics, where the task position comes from).
CONTROLLERS = {
    "proposed": (True, "sensor"),
    "baseline": (False, "sensor"),  # [6] with a task-space position sensor
    "baseline_nominal": (False, "nominal"),  # [6] computing x from its (wrong) nominal kinematics
}


def make_controller(name: str, model: SideModel, gains: PEBGains, **protection) -> AdaptivePEB:
    """``"proposed"`` (Section 3.3), ``"baseline"`` or ``"baseline_nominal"`` (the scheme of [6]).

    ``protection`` passes ``inverse``, ``projection_d`` and ``projection_k`` on to :class:`AdaptivePEB`.
    """
    if name not in CONTROLLERS:
        raise ValueError(f"controller must be one of {sorted(CONTROLLERS)}, got {name!r}")
    adapt, task = CONTROLLERS[name]
    return AdaptivePEB(model, gains, adapt_kinematics=adapt, task_position=task, **protection)
