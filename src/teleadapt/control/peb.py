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

:meth:`AdaptivePEB.prepare` records the law's terms in a :class:`Workspace`, among them ``A`` and ``tau_0``
so that a simulation can close the algebraic loop between the two sides exactly, or feed an estimate of
``xdd_peer``; :meth:`AdaptivePEB.finish` then gives ``tau`` and ``theta_hat_d_dot``.  Each equation is one
NumPy line, commented with its number: this is the readable reference, and it allocates its terms at
every step.  The real-time step that allocates nothing is the compiled one,
:class:`teleadapt.fast.controller.CompiledSampledPEB`, tested against this law to rounding.

The baseline ("the scheme in [6]") is the same controller with ``adapt_kinematics=False``: its
kinematic estimates stay at their initial (wrong) values; everything else, including the sensors it
reads, is identical, so that a comparison isolates kinematic adaptation.
"""

from __future__ import annotations

import math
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
    """The terms of one side's law, as the last :meth:`AdaptivePEB.prepare` / :meth:`AdaptivePEB.finish` computed them.

    A record, not a set of buffers: every call assigns fresh arrays to the attributes, so an array read
    from it stays as it was after later calls (``AdaptivePEB.workspace`` gives one with every term zero).
    :meth:`AdaptivePEB.prepare` sets the terms that do not need the peer's acceleration: ``dx``, ``dxd``,
    ``J_hat``, ``J_hat_inv``, ``theta_hat_k_dot`` (with ``e`` and ``Y_k`` when the kinematics adapt),
    ``xd_r``, ``qd_r``, ``s``, ``J_hat_dot``, ``qdd_r0``, ``M_hat``, ``A``, ``tau_fb`` and ``tau_0``; for
    ``m < n`` also ``A_m = (J_hat J_hat^T + lambda^2 I)^-1``, ``N`` and ``z``, which are None when
    ``m == n``.  :meth:`AdaptivePEB.finish` sets ``qdd_r``, ``Y_d``, ``tau`` and ``theta_hat_d_dot``.

    The allocation-free real-time step is the compiled one
    (:class:`teleadapt.fast.controller.CompiledSampledPEB`), which keeps these terms in one flat buffer.
    """

    def __init__(self, n: int, m: int, p_d: int, w: int):
        z = np.zeros
        self.dx, self.dxd, self.e, self.xd_r = z(m), z(m), z(m), z(m)
        self.J_hat, self.J_hat_dot, self.J_hat_inv, self.A = z((m, n)), z((m, n)), z((n, m)), z((n, m))
        self.Y_k, self.theta_hat_k_dot = z((m, w)), z(w)
        self.qd_r, self.qdd_r0, self.qdd_r, self.s = z(n), z(n), z(n), z(n)
        self.M_hat, self.Y_d, self.tau_fb, self.tau_0, self.tau = z((n, n)), z((n, p_d)), z(n), z(n), z(n)
        self.theta_hat_d_dot = z(p_d)
        # redundant robots (m < n) only: arrays then, else None; read only on the redundant path (hence Any)
        self.A_m: Any = z((m, m)) if m < n else None
        self.N: Any = z((n, n)) if m < n else None
        self.z: Any = z(n) if m < n else None


def _inverse(A: np.ndarray) -> np.ndarray:
    """``A^-1`` by Gauss-Jordan elimination with partial pivoting; ``LinAlgError`` when ``A`` is singular.

    The compiled engine's algorithm (``fast/side_template.py::gauss_jordan``), so the two agree to rounding.
    """
    n = A.shape[0]
    aug = np.concatenate((A, np.eye(n)), axis=1)  # [A | I] -> [I | A^-1]
    for c in range(n):
        piv = max(range(c, n), key=lambda r: abs(aug[r, c]))  # the first largest |entry| of column c
        best = abs(aug[piv, c])
        if not best > 0.0 or not math.isfinite(best):
            raise np.linalg.LinAlgError("singular matrix")
        if piv != c:
            aug[c], aug[piv] = aug[piv].copy(), aug[c].copy()
        aug[c] /= aug[c, c]
        for r in range(n):
            if r != c and aug[r, c] != 0.0:
                aug[r] -= aug[c] * aug[r, c]
    return aug[:, n:].copy()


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
        """A record of this law's terms, all zero, for :meth:`prepare` / :meth:`finish` to assign to."""
        mdl = self.model
        return Workspace(mdl.n, mdl.m, mdl.p_d, mdl.w)

    def prepare(
        self, q, qd, x, xd, x_peer, xd_peer, theta_hat_d, theta_hat_k, ws: Workspace | None = None
    ) -> Workspace:
        """Terms of the law from own joint/task measurements and the peer's task position/velocity.

        Assigns them to ``ws`` (a fresh workspace when None) and returns it.  Raises
        ``numpy.linalg.LinAlgError`` when ``J_hat`` (``J_hat J_hat^T`` for ``m < n``) is singular.
        """
        mdl, g = self.model, self.gains
        alpha, K, k_N = g.alpha, g.K, self.null_space_gain
        ff = self.peer_feedforward
        xd_ff = xd_peer if ff else np.zeros(mdl.m)  # the peer velocity fed forward (none: delay_robust)
        ws = self.workspace() if ws is None else ws
        ws.dx = x - x_peer
        ws.dxd = xd - xd_peer
        ws.J_hat = J = mdl.J_k(q, theta_hat_k)  # J_hat(q, theta_hat_k) of (15)
        if self.redundant:
            self._right_inverse(ws)
        elif self.inverse is None:
            ws.J_hat_inv = _inverse(J)
        else:
            ws.J_hat_inv = self.inverse(J)  # singularity-robust inverse (Remark 1)
        if self.adapt_kinematics:
            if self.kinematic_update == "prediction":
                ws.e = xd - J @ qd  # task-velocity prediction error, = Y_k theta_tilde_k
            else:
                ws.e = xd - xd_ff + alpha * ws.dx  # dxd + alpha dx of (28); xd + alpha dx without xd_peer
            ws.Y_k = mdl.Y_k(q, qd)
            ws.theta_hat_k_dot = 2.0 * (g.L_k @ (ws.Y_k.T @ (K @ ws.e)))  # (28)
            if self.projection_k is not None:  # Remark 1
                ws.theta_hat_k_dot = self.projection_k.rate(theta_hat_k, ws.theta_hat_k_dot)
        else:  # the baseline of [6]
            ws.theta_hat_k_dot = np.zeros(mdl.w)
        ws.xd_r = -alpha * ws.dx + xd_ff  # (18)
        if self.redundant:  # (17) + N z, with z = -k_N (q - q_null)
            ws.z = -k_N * (q - self.q_null)
            ws.qd_r = ws.J_hat_inv @ ws.xd_r + ws.N @ ws.z
        else:
            ws.qd_r = ws.J_hat_inv @ ws.xd_r  # (17)
        ws.s = qd - ws.qd_r  # (19)
        ws.J_hat_dot = mdl.J_dot_k(q, qd, theta_hat_k) + mdl.dJ_k(q, ws.theta_hat_k_dot)  # d/dt J_hat
        ws.qdd_r0 = ws.J_hat_inv @ (-alpha * ws.dxd - ws.J_hat_dot @ ws.qd_r)  # d/dt (17) less J_hat^-1 xdd_peer
        if self.redundant:  # + N (Jd^T A_m (xd_r - J z) + z_dot), z_dot = -k_N qd
            ws.qdd_r0 += ws.N @ (ws.J_hat_dot.T @ (ws.A_m @ (ws.xd_r - J @ ws.z)) - k_N * qd)
        ws.M_hat = (mdl.Y_M(q) @ theta_hat_d).T  # M_hat of (13); row j of Y_M theta_hat_d is its column j
        ws.A = ws.M_hat @ ws.J_hat_inv if ff else np.zeros((mdl.n, mdl.m))  # tau = A xdd_peer + tau_0
        ws.tau_fb = -(J.T @ (K @ (J @ qd - xd_ff + alpha * ws.dx))) - self.joint_damping * ws.s  # (24), - k_D s
        ws.tau_0 = mdl.Y_d(q, qd, ws.qd_r, ws.qdd_r0) @ theta_hat_d + ws.tau_fb  # (24) at xdd_peer = 0
        return ws

    def _right_inverse(self, ws: Workspace) -> None:
        """``J_hat_inv = J^T A_m``, ``A_m = (J J^T + lambda^2 I)^-1`` and ``N = I - J_hat_inv J`` (m < n).

        ``lambda^2`` is 0 without a damped inverse.
        """
        J = ws.J_hat
        m, n = J.shape
        lam2 = 0.0 if self.inverse is None else self.inverse.damping(J)
        ws.A_m = _inverse(J @ J.T + lam2 * np.eye(m))
        ws.J_hat_inv = J.T @ ws.A_m  # J^+
        ws.N = np.eye(n) - ws.J_hat_inv @ J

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

        The arrays returned are fresh (also recorded in ``ws``); ``xdd_peer`` has no effect without peer
        feed-forward.
        """
        xdd_ff = xdd_peer if self.peer_feedforward else np.zeros(self.model.m)
        ws.qdd_r = ws.J_hat_inv @ xdd_ff + ws.qdd_r0  # d/dt (17)
        ws.Y_d = self.model.Y_d(q, qd, ws.qd_r, ws.qdd_r)
        ws.tau = ws.Y_d @ theta_hat_d + ws.tau_fb  # (24)
        ws.theta_hat_d_dot = -self.gains.L_d @ (ws.Y_d.T @ ws.s)  # (26)
        if self.projection_d is not None:  # Remark 1
            ws.theta_hat_d_dot = self.projection_d.rate(theta_hat_d, ws.theta_hat_d_dot)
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
