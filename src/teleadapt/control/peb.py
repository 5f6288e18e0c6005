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

:meth:`AdaptivePEB.prepare` fills a :class:`Workspace` with ``A`` and ``tau_0`` so that a simulation can
close the algebraic loop between the two sides exactly, or feed an estimate of ``xdd_peer``;
:meth:`AdaptivePEB.finish` then gives ``tau`` and ``theta_hat_d_dot``.  Every operation writes into the
workspace, so a reused workspace makes a step free of NumPy array allocations.

The baseline ("the scheme in [6]") is the same controller with ``adapt_kinematics=False``: its
kinematic estimates stay at their initial (wrong) values; everything else, including the sensors it
reads, is identical, so that a comparison isolates kinematic adaptation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..models.model import SideModel
from .robust import BoxProjection, DampedInverse

__all__ = ["PEBGains", "AdaptivePEB", "Workspace", "CONTROLLERS", "make_controller"]


@dataclass(frozen=True)
class PEBGains:
    """Gains of one side: ``alpha`` [1/s], ``K`` (m, m), ``L_d`` (p_d, p_d), ``L_k`` (w, w)."""

    alpha: float
    K: np.ndarray
    L_d: np.ndarray
    L_k: np.ndarray


class Workspace:
    """Every term of one side's law, in arrays allocated once (``AdaptivePEB.workspace``).

    :meth:`AdaptivePEB.prepare` fills the terms that do not need the peer's acceleration (``s``, ``qd_r``,
    ``qdd_r0``, ``J_hat_inv``, ``A``, ``tau_0``, ``tau_fb``, ``theta_hat_k_dot``, ``dx``, ``dxd``);
    :meth:`AdaptivePEB.finish` fills ``qdd_r``, ``Y_d``, ``tau`` and ``theta_hat_d_dot``.  Reusing one
    workspace per side makes a sampled step free of NumPy array allocations.
    """

    def __init__(self, n: int, m: int, p_d: int, w: int):
        z = np.zeros
        self.dx, self.dxd, self.e, self.xd_r = z(m), z(m), z(m), z(m)
        self.tmp_m, self.tmp_m2 = z(m), z(m)
        self.J_hat, self.J_hat_dot, self.J_tmp = z((m, n)), z((m, n)), z((m, n))
        self.J_hat_inv, self.A = z((n, m)), z((n, m))
        self.inv_work = z((n + 1, 2 * n))
        self.Y_k, self.tmp_w, self.theta_hat_k_dot = z((m, w)), z(w), z(w)
        self.qd_r, self.qdd_r0, self.qdd_r, self.s = z(n), z(n), z(n), z(n)
        self.Y_M, self.M_hat_T = z((n, n, p_d)), z((n, n))
        self.Y_d, self.tau_fb, self.tau_0, self.tau, self.tmp_n = z((n, p_d)), z(n), z(n), z(n), z(n)
        self.tmp_p, self.theta_hat_d_dot = z(p_d), z(p_d)


def _invert_into(A: np.ndarray, out: np.ndarray, work: np.ndarray) -> None:
    """``out = A^-1`` by Gauss-Jordan elimination with partial pivoting.

    ``work`` has shape ``(n + 1, 2 n)``; its last row is scratch.  No array is allocated.
    """
    n = A.shape[0]
    aug, row = work[:n], work[n]
    aug[:, :n] = A
    aug[:, n:] = 0.0
    for i in range(n):
        aug[i, n + i] = 1.0
    for c in range(n):
        piv, best = c, abs(aug[c, c])
        for r in range(c + 1, n):
            if abs(aug[r, c]) > best:
                piv, best = r, abs(aug[r, c])
        if not best > 0.0 or not np.isfinite(best):
            raise np.linalg.LinAlgError("singular matrix")
        if piv != c:
            row[:] = aug[c]
            aug[c] = aug[piv]
            aug[piv] = row
        aug[c] /= aug[c, c]
        for r in range(n):
            if r != c and aug[r, c] != 0.0:
                np.multiply(aug[c], aug[r, c], out=row)
                aug[r] -= row
    out[:] = aug[:, n:]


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

    def task_state(self, q, qd, x_sensor, xd_sensor, theta_hat_k, out=None):
        """``(x, xd)`` as this controller takes them (sensor, or its nominal kinematics).

        ``out = (x, xd, J)`` are preallocated buffers to write into (``J``: scratch for the nominal
        Jacobian); fresh arrays when None.
        """
        mdl = self.model
        if out is None:
            out = (np.empty(mdl.m), np.empty(mdl.m), np.empty((mdl.m, mdl.n)))
        x, xd, J = out
        if self.task_position == "sensor":
            x[:] = x_sensor
            xd[:] = xd_sensor
        else:
            mdl.h_k(q, theta_hat_k, out=x)
            mdl.J_k(q, theta_hat_k, out=J)
            np.matmul(J, qd, out=xd)
        return x, xd

    def workspace(self) -> Workspace:
        """Preallocated arrays for :meth:`prepare` / :meth:`finish`."""
        mdl = self.model
        return Workspace(mdl.n, mdl.m, mdl.p_d, mdl.w)

    def prepare(self, q, qd, x, xd, x_peer, xd_peer, theta_hat_d, theta_hat_k, ws: Workspace | None = None) -> Workspace:
        """Terms of the law from own joint/task measurements and the peer's task position/velocity.

        Writes into ``ws`` (a fresh workspace when None) and returns it.
        """
        mdl, g = self.model, self.gains
        ws = self.workspace() if ws is None else ws
        alpha = g.alpha
        np.subtract(x, x_peer, out=ws.dx)
        np.subtract(xd, xd_peer, out=ws.dxd)
        mdl.J_k(q, theta_hat_k, out=ws.J_hat)
        if self.inverse is None:
            _invert_into(ws.J_hat, ws.J_hat_inv, ws.inv_work)
        else:
            ws.J_hat_inv[:] = self.inverse(ws.J_hat)
        if self.adapt_kinematics:  # (28)-(29): 2 L_k Y_k^T K (dxd + alpha dx)
            np.multiply(ws.dx, alpha, out=ws.e)
            ws.e += ws.dxd
            np.matmul(g.K, ws.e, out=ws.tmp_m)
            mdl.Y_k(q, qd, out=ws.Y_k)
            np.matmul(ws.Y_k.T, ws.tmp_m, out=ws.tmp_w)
            np.matmul(g.L_k, ws.tmp_w, out=ws.theta_hat_k_dot)
            ws.theta_hat_k_dot *= 2.0
            if self.projection_k is not None:
                self.projection_k.rate(theta_hat_k, ws.theta_hat_k_dot, out=ws.theta_hat_k_dot)
        else:
            ws.theta_hat_k_dot[:] = 0.0
        np.multiply(ws.dx, -alpha, out=ws.xd_r)  # (18)
        ws.xd_r += xd_peer
        np.matmul(ws.J_hat_inv, ws.xd_r, out=ws.qd_r)  # (17)
        np.subtract(qd, ws.qd_r, out=ws.s)  # (19)
        mdl.J_dot_k(q, qd, theta_hat_k, out=ws.J_hat_dot)  # d/dt J_hat = J_dot_k + J_k(theta_hat_k_dot)
        mdl.J_k(q, ws.theta_hat_k_dot, out=ws.J_tmp)
        ws.J_hat_dot += ws.J_tmp
        np.matmul(ws.J_hat_dot, ws.qd_r, out=ws.tmp_m)
        np.multiply(ws.dxd, -alpha, out=ws.tmp_m2)
        ws.tmp_m2 -= ws.tmp_m
        np.matmul(ws.J_hat_inv, ws.tmp_m2, out=ws.qdd_r0)
        mdl.Y_M(q, out=ws.Y_M)
        np.matmul(ws.Y_M, theta_hat_d, out=ws.M_hat_T)  # row j: column j of M_hat
        np.matmul(ws.J_hat, qd, out=ws.tmp_m)  # feedback of (24): J_hat qd - xd_peer + alpha dx
        ws.tmp_m -= xd_peer
        np.multiply(ws.dx, alpha, out=ws.tmp_m2)
        ws.tmp_m += ws.tmp_m2
        np.matmul(g.K, ws.tmp_m, out=ws.tmp_m2)
        np.matmul(ws.J_hat.T, ws.tmp_m2, out=ws.tau_fb)
        ws.tau_fb *= -1.0
        mdl.Y_d(q, qd, ws.qd_r, ws.qdd_r0, out=ws.Y_d)
        np.matmul(ws.Y_d, theta_hat_d, out=ws.tau_0)
        ws.tau_0 += ws.tau_fb
        np.matmul(ws.M_hat_T.T, ws.J_hat_inv, out=ws.A)
        return ws

    def lyapunov(self, prep: Workspace, M_true, theta_d_true, theta_k_true, theta_hat_d, theta_hat_k) -> float:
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

    def finish(self, ws: Workspace, q, qd, xdd_peer, theta_hat_d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(tau, theta_hat_d_dot, qdd_r)`` once the peer's task acceleration is known.

        The arrays returned are the workspace's own buffers: copy them to keep them past the next call.
        """
        np.matmul(ws.J_hat_inv, xdd_peer, out=ws.qdd_r)
        ws.qdd_r += ws.qdd_r0
        self.model.Y_d(q, qd, ws.qd_r, ws.qdd_r, out=ws.Y_d)
        np.matmul(ws.Y_d, theta_hat_d, out=ws.tau)  # (24)
        ws.tau += ws.tau_fb
        np.matmul(ws.Y_d.T, ws.s, out=ws.tmp_p)  # (26): -L_d Y_d^T s
        np.matmul(self.gains.L_d, ws.tmp_p, out=ws.theta_hat_d_dot)
        ws.theta_hat_d_dot *= -1.0
        if self.projection_d is not None:
            self.projection_d.rate(theta_hat_d, ws.theta_hat_d_dot, out=ws.theta_hat_d_dot)
        return ws.tau, ws.theta_hat_d_dot, ws.qdd_r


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
