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

with ``dx = x - x_peer`` and ``dxd = xd - xd_peer`` from the task-space sensors (``delay_robust``: no
``xd_peer`` in (18) and (24), and (28) on ``xd - J_hat qd``; see ``peer_feedforward`` and
``kinematic_update`` of :class:`AdaptivePEB`).  In (24) the velocity
error is the *estimated* one, ``J_hat qd - xd_peer`` (the paper prints ``x_hat_m - x_dot_s``, see
``docs/paper-errata.md``); in (28) it is the *measured* one — this pairing is what makes the Lyapunov
derivative (35) exact.

The reference acceleration ``qdd_r = J_hat^-1 (xdd_peer - alpha dxd - d/dt(J_hat) qd_r)`` needs the
peer's task acceleration ``xdd_peer`` and ``d/dt J_hat = J_dot_k(q, qd, theta_hat_k) + dJ_k(q,
theta_hat_k_dot)`` (``dJ_k(q, v) = sum_j v_j dJ/dtheta_kj``: ``J`` is affine in ``theta_k``).  The torque
is affine in ``xdd_peer``::

    tau = A xdd_peer + tau_0,    A = M_hat J_hat^-1

Redundant robots (task dimension ``m < n``)
    ``J_hat^-1`` becomes the right pseudo-inverse ``J^+ = J^T (J J^T)^-1`` (``J = J_hat``, full row rank
    assumed; ``m > n`` is rejected), plus an optional null-space motion::

        qd_r = J^+ xd_r + N z,    N = I - J^+ J,    z = -k_N (q - q_null)

    (``null_space_gain = k_N``; ``q_null`` defaults to 0).  ``J qd_r = xd_r`` still holds, and
    ``qdd_r`` is the exact time derivative of ``qd_r`` — what ``s_dot = qdd - qdd_r`` in the proof
    needs.  With ``Jd = d/dt J_hat``, ``A_m = (J J^T)^-1``, ``d/dt J^+ = N Jd^T A_m - J^+ Jd J^+`` and
    ``d/dt N = -N Jd^T A_m J - J^+ Jd N`` give::

        qdd_r = J^+ (xdd_r - Jd qd_r) + N (Jd^T A_m (xd_r - J z) + z_dot),
        xdd_r = xdd_peer - alpha dxd,    z_dot = -k_N qd.

    The null-space term ``N Jd^T A_m xd_r`` is there even with ``k_N = 0``.  ``qdd_r`` stays affine in
    ``xdd_peer`` (``qdd_r = J^+ xdd_peer + qdd_r0``), so ``A = M_hat J^+`` and the split below are
    unchanged.  With a :class:`~teleadapt.control.robust.DampedInverse`, ``J^+ = J^T (J J^T +
    lambda^2 I)^-1`` and ``A_m = (J J^T + lambda^2 I)^-1``: the formula is then exact only while
    ``lambda`` is constant (the rate of the damping schedule is ignored), and ``J qd_r = xd_r`` holds
    only approximately once ``lambda > 0``.  For ``m == n`` (``N = 0``) the square code path is used
    as is, the null-space arguments have no effect, and a damped inverse keeps the plain
    ``J^# (xdd_r - Jd qd_r)``.

    Stability: the feedback of (24) is ``-J_hat^T K (J_hat qd - xd_r) = -J_hat^T K J_hat s``, which
    damps only the task-space part of ``s``.  The proof of (35) never inverts ``J_hat``: it uses only
    ``J_hat qd_r = xd_r`` and ``qdd_r = d/dt qd_r``, so, as in the square case, ``V`` of (32)-(34)
    satisfies ``V_dot <= -sum (dxd^T K dxd + alpha^2 dx^T K dx + |Y_k theta_tilde_k|_K^2) <= 0`` and
    the task errors ``dx``, ``dxd`` converge (under the same boundedness assumptions, e.g. ``J_hat``
    away from singularities).  What is lost is ``s -> 0``: only ``J_hat s -> 0``.  The null-space part
    of ``s`` is bounded by ``V`` but nothing feeds it back, so ``N z`` is requested only through the
    feed-forward ``Y_d theta_hat_d``: ``q`` need not approach ``q_null``, a persistent null-space ``s``
    keeps ``theta_hat_d`` adapting (inside its ``V`` bound), and the self-motion can grow large.  The
    option ``joint_damping = k_D`` [N m s/rad] adds ``-k_D s`` to ``tau``, which adds ``-k_D |s|^2`` to
    ``V_dot`` and restores ``s -> 0`` (Slotine-Li's ``-K_D s``); it is not in the paper's law, is 0 by
    default, and is what the redundant built-in scenario uses.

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
from typing import Any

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
    ``qdd_r0``, ``J_hat_inv``, ``A``, ``tau_0``, ``tau_fb``, ``theta_hat_k_dot``, ``dx``, ``dxd``; for
    ``m < n`` also ``A_m = (J_hat J_hat^T)^-1``, ``N`` and ``z``, which are None when ``m == n``);
    :meth:`AdaptivePEB.finish` fills ``qdd_r``, ``Y_d``, ``tau`` and ``theta_hat_d_dot``.  Reusing one
    workspace per side makes a sampled step free of NumPy array allocations.
    """

    def __init__(self, n: int, m: int, p_d: int, w: int):
        z = np.zeros
        # redundant robots (m < n) only: J J^T, A_m = (J J^T)^-1 and its scratch, N, z, z_dot and scratch
        self.redundant = m < n
        # arrays when redundant, else None; read only on the redundant path (hence Any, not Optional)
        self.JJt: Any
        self.A_m: Any
        self.inv_work_m: Any
        self.N: Any
        self.eye_n: Any
        self.z: Any
        self.tmp_n2: Any
        if self.redundant:
            self.JJt, self.A_m, self.inv_work_m = z((m, m)), z((m, m)), z((m + 1, 2 * m))
            self.N, self.eye_n = z((n, n)), np.eye(n)
            self.z, self.tmp_n2 = z(n), z(n)
        else:
            self.JJt = self.A_m = self.inv_work_m = self.N = self.eye_n = self.z = self.tmp_n2 = None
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


def _nonnegative(name: str, value, unit: str) -> float:
    """``value`` as a finite float >= 0, or a ``ValueError`` naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number >= 0 [{unit}], got {value!r}") from None
    if not (np.isfinite(v) and v >= 0.0):
        raise ValueError(f"{name} must be a finite number >= 0 [{unit}], got {value!r}")
    return v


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
        ``None``: ``J_hat^-1`` (``m == n``) or the right pseudo-inverse ``J_hat^T (J_hat J_hat^T)^-1``
        (``m < n``); a :class:`~teleadapt.control.robust.DampedInverse`: damped least squares.
    projection_d, projection_k
        Optional :class:`~teleadapt.control.robust.BoxProjection` of the estimates (Remark 1).
    null_space_gain, q_null
        ``k_N >= 0`` [1/s] and ``q_null`` (n,) [rad] of the null-space motion ``z = -k_N (q - q_null)``
        of a redundant robot (see the module docstring); ``q_null`` defaults to zeros.  No effect when
        ``m == n``.
    joint_damping
        ``k_D >= 0`` [N m s/rad]: adds ``-k_D s`` to the torque (see "Stability" in the module docstring).
    peer_feedforward
        ``True``: the paper's reference velocity ``xd_r = xd_peer - alpha dx`` (18).  ``False``: the
        delay-robust reference ``xd_r = -alpha dx`` (``dx = x - x_peer`` with the peer's position as
        received, i.e. late): no peer velocity feed-forward and no peer acceleration; the kinematic update
        and the feedback of (24) then use ``xd + alpha dx`` (this side's measured velocity minus its
        reference) where the paper has ``dxd + alpha dx``.  ``qdd_r`` keeps ``-alpha (xd - xd_peer)``, the
        derivative of ``xd_r`` for a constant delay (the peer's velocity, late, is in its message).  See
        docs/delay.md.
    kinematic_update
        ``"coupled"``: the paper's (28), ``2 L_k Y_k^T K`` times this side's measured velocity minus its
        reference (``dxd + alpha dx``, or ``xd + alpha dx`` without feed-forward).  ``"prediction"``: the
        local task-velocity prediction error, ``2 L_k Y_k^T K (xd - J_hat qd) = 2 L_k Y_k^T K Y_k
        theta_tilde_k`` (Cheah, Liu & Slotine's adaptive Jacobian), which neither the peer's late signals
        nor the common motion of the pair drive: ``|theta_tilde_k|_{L_k^-1}`` is non-increasing whatever
        the rest of the loop does.  ``delay_robust`` uses it (docs/delay.md); it needs a task-velocity
        sensor (with ``task_position="nominal"`` it is identically zero).

    Raises ``ValueError`` when the task dimension exceeds the joint count (``J_hat`` cannot have full
    row rank) or a null-space argument is invalid.
    """

    def __init__(
        self,
        model: SideModel,
        gains: PEBGains,
        adapt_kinematics: bool = True,
        task_position: str = "sensor",
        inverse: DampedInverse | None = None,
        projection_d: BoxProjection | None = None,
        projection_k: BoxProjection | None = None,
        null_space_gain: float = 0.0,
        q_null: np.ndarray | None = None,
        joint_damping: float = 0.0,
        peer_feedforward: bool = True,
        kinematic_update: str = "coupled",
    ):
        if kinematic_update not in KINEMATIC_UPDATES:
            raise ValueError(f"kinematic_update must be one of {KINEMATIC_UPDATES}, got {kinematic_update!r}")
        if task_position not in TASK_POSITION:
            raise ValueError(f"task_position must be one of {TASK_POSITION}, got {task_position!r}")
        n, m = model.n, model.m
        if m > n:
            raise ValueError(
                f"task dimension m={m} exceeds joint count n={n}: the PEB law needs J_hat to have full row rank"
            )
        k_N = _nonnegative("null_space_gain", null_space_gain, "1/s")
        if q_null is None:
            q_n = np.zeros(n)
        else:
            q_n = np.array(q_null, dtype=float)
            if q_n.shape != (n,):
                raise ValueError(f"q_null must have shape ({n},) (one entry per joint), got {q_n.shape}")
            if not np.all(np.isfinite(q_n)):
                raise ValueError("q_null must be finite")
        q_n.flags.writeable = False
        self.redundant = m < n
        if self.redundant and inverse is not None and not hasattr(inverse, "damping"):
            raise TypeError(
                "with m < n the inverse must be a DampedInverse (its damping enters qdd_r), "
                f"got {type(inverse).__name__}"
            )
        self.joint_damping = _nonnegative("joint_damping", joint_damping, "N m s/rad")
        self.null_space_gain = k_N
        self.q_null = q_n
        self.model = model
        self.gains = gains
        self.adapt_kinematics = adapt_kinematics
        self.task_position = task_position
        self.inverse = inverse
        self.projection_d = projection_d
        self.projection_k = projection_k
        self.peer_feedforward = bool(peer_feedforward)
        self.kinematic_update = kinematic_update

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

    def prepare(
        self, q, qd, x, xd, x_peer, xd_peer, theta_hat_d, theta_hat_k, ws: Workspace | None = None
    ) -> Workspace:
        """Terms of the law from own joint/task measurements and the peer's task position/velocity.

        Writes into ``ws`` (a fresh workspace when None) and returns it.
        """
        mdl, g = self.model, self.gains
        ws = self.workspace() if ws is None else ws
        alpha = g.alpha
        np.subtract(x, x_peer, out=ws.dx)
        np.subtract(xd, xd_peer, out=ws.dxd)
        mdl.J_k(q, theta_hat_k, out=ws.J_hat)
        if self.redundant:
            self._right_inverse(ws)
        elif self.inverse is None:
            _invert_into(ws.J_hat, ws.J_hat_inv, ws.inv_work)
        else:
            ws.J_hat_inv[:] = self.inverse(ws.J_hat)
        if self.adapt_kinematics:  # (28)-(29): 2 L_k Y_k^T K (dxd + alpha dx), or (xd + alpha dx) without feed-forward
            if self.kinematic_update == "prediction":  # 2 L_k Y_k^T K (xd - J_hat qd) = 2 L_k Y_k^T K Y_k theta_tilde_k
                np.matmul(ws.J_hat, qd, out=ws.e)
                np.subtract(xd, ws.e, out=ws.e)
            else:
                np.multiply(ws.dx, alpha, out=ws.e)
                ws.e += ws.dxd if self.peer_feedforward else xd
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
        if self.peer_feedforward:
            ws.xd_r += xd_peer
        np.matmul(ws.J_hat_inv, ws.xd_r, out=ws.qd_r)  # (17)
        k_N = self.null_space_gain
        if self.redundant and k_N > 0.0:  # + N z, z = -k_N (q - q_null)
            np.subtract(q, self.q_null, out=ws.z)
            ws.z *= -k_N
            np.matmul(ws.N, ws.z, out=ws.tmp_n)
            ws.qd_r += ws.tmp_n
        np.subtract(qd, ws.qd_r, out=ws.s)  # (19)
        mdl.J_dot_k(q, qd, theta_hat_k, out=ws.J_hat_dot)  # d/dt J_hat = J_dot_k + dJ_k(theta_hat_k_dot)
        mdl.dJ_k(q, ws.theta_hat_k_dot, out=ws.J_tmp)
        ws.J_hat_dot += ws.J_tmp
        np.matmul(ws.J_hat_dot, ws.qd_r, out=ws.tmp_m)
        np.multiply(ws.dxd, -alpha, out=ws.tmp_m2)
        ws.tmp_m2 -= ws.tmp_m
        np.matmul(ws.J_hat_inv, ws.tmp_m2, out=ws.qdd_r0)
        if self.redundant:  # + N (Jd^T A_m (xd_r - J z) + z_dot), z_dot = -k_N qd
            if k_N > 0.0:
                np.matmul(ws.J_hat, ws.z, out=ws.tmp_m)
                np.subtract(ws.xd_r, ws.tmp_m, out=ws.tmp_m)
            else:
                ws.tmp_m[:] = ws.xd_r
            np.matmul(ws.A_m, ws.tmp_m, out=ws.tmp_m2)
            np.matmul(ws.J_hat_dot.T, ws.tmp_m2, out=ws.tmp_n)
            if k_N > 0.0:
                np.multiply(qd, -k_N, out=ws.tmp_n2)
                ws.tmp_n += ws.tmp_n2
            np.matmul(ws.N, ws.tmp_n, out=ws.tmp_n2)
            ws.qdd_r0 += ws.tmp_n2
        mdl.Y_M(q, out=ws.Y_M)
        np.matmul(ws.Y_M, theta_hat_d, out=ws.M_hat_T)  # row j: column j of M_hat
        np.matmul(ws.J_hat, qd, out=ws.tmp_m)  # feedback of (24): J_hat qd - xd_peer + alpha dx
        if self.peer_feedforward:
            ws.tmp_m -= xd_peer
        np.multiply(ws.dx, alpha, out=ws.tmp_m2)
        ws.tmp_m += ws.tmp_m2
        np.matmul(g.K, ws.tmp_m, out=ws.tmp_m2)
        np.matmul(ws.J_hat.T, ws.tmp_m2, out=ws.tau_fb)
        ws.tau_fb *= -1.0
        if self.joint_damping:  # -k_D s: damps the part of s that J_hat^T K J_hat s does not see (m < n)
            np.multiply(ws.s, -self.joint_damping, out=ws.tmp_n)
            ws.tau_fb += ws.tmp_n
        mdl.Y_d(q, qd, ws.qd_r, ws.qdd_r0, out=ws.Y_d)
        np.matmul(ws.Y_d, theta_hat_d, out=ws.tau_0)
        ws.tau_0 += ws.tau_fb
        if self.peer_feedforward:
            np.matmul(ws.M_hat_T.T, ws.J_hat_inv, out=ws.A)
        else:  # no peer acceleration in qdd_r: tau does not depend on it
            ws.A[:] = 0.0
        return ws

    def _right_inverse(self, ws: Workspace) -> None:
        """``J_hat_inv = J^T A_m``, ``A_m = (J J^T + lambda^2 I)^-1`` and ``N = I - J_hat_inv J`` (m < n).

        ``lambda^2`` is 0 without a damped inverse.  No array is allocated (the damping schedule's
        singular values aside).
        """
        J = ws.J_hat
        np.matmul(J, J.T, out=ws.JJt)
        if self.inverse is not None:
            lam2 = self.inverse.damping(J)
            if lam2 != 0.0:
                for i in range(ws.JJt.shape[0]):
                    ws.JJt[i, i] += lam2
        _invert_into(ws.JJt, ws.A_m, ws.inv_work_m)
        np.matmul(J.T, ws.A_m, out=ws.J_hat_inv)
        np.matmul(ws.J_hat_inv, J, out=ws.N)
        np.subtract(ws.eye_n, ws.N, out=ws.N)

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
        if self.peer_feedforward:
            np.matmul(ws.J_hat_inv, xdd_peer, out=ws.qdd_r)
            ws.qdd_r += ws.qdd_r0
        else:
            ws.qdd_r[:] = ws.qdd_r0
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
#: What drives the kinematic update: ``"coupled"``, the paper's (28) on this side's velocity minus its
#: reference; ``"prediction"``, the local task-velocity prediction error ``xd - J_hat qd`` (docs/delay.md).
KINEMATIC_UPDATES = ("coupled", "prediction")
#: The kinematic update of each controller (``"coupled"`` where not named).
KINEMATIC_UPDATE = {"delay_robust": "prediction"}

#: Controller names a scenario may use -> (adapt kinematics, where the task position comes from, peer
#: velocity feed-forward).
CONTROLLERS = {
    "proposed": (True, "sensor", True),
    "baseline": (False, "sensor", True),  # [6] with a task-space position sensor
    "baseline_nominal": (False, "nominal", True),  # [6] computing x from its (wrong) nominal kinematics
    "delay_robust": (True, "sensor", False),  # both adaptations, xd_r = -alpha (x - x_peer(t - T)): docs/delay.md
}


def make_controller(name: str, model: SideModel, gains: PEBGains, **protection) -> AdaptivePEB:
    """``"proposed"`` (Section 3.3), ``"baseline"`` or ``"baseline_nominal"`` (the scheme of [6]), or
    ``"delay_robust"`` (both adaptations, no peer feed-forward, the kinematic update on the prediction
    error ``xd - J_hat qd``: docs/delay.md).

    ``protection`` passes ``inverse``, ``projection_d`` and ``projection_k`` (and, for a redundant robot,
    ``null_space_gain`` and ``q_null``) on to :class:`AdaptivePEB`.
    """
    if name not in CONTROLLERS:
        raise ValueError(f"controller must be one of {sorted(CONTROLLERS)}, got {name!r}")
    adapt, task, feedforward = CONTROLLERS[name]
    protection.setdefault("kinematic_update", KINEMATIC_UPDATE.get(name, "coupled"))
    return AdaptivePEB(
        model, gains, adapt_kinematics=adapt, task_position=task, peer_feedforward=feedforward, **protection
    )
