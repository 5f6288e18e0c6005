"""The closed teleoperation loop in continuous time: two combined plants (11)-(12), two controllers.

State vector, in this order (``n`` joints, ``m`` task axes, ``p_*`` / ``w`` parameter counts)::

    q_m, qd_m, q_s, qd_s, theta_hat_md, theta_hat_mk, theta_hat_sd, theta_hat_sk [, z_m, z_s]

``z_*`` exist only with ``peer_acceleration="filtered"``.  :class:`StateLayout` holds the slices, one
:class:`SideSlices` per side; an evaluation computes one :class:`SideEval` per side.  Each controller
reads the peer's communicated task position and velocity at the same instant (the semantics of
:class:`~teleadapt.sim.channel.IdealChannel`; a solver's evaluations are not monotone in time, so no
channel object with a queue is kept between them).

How each controller gets the peer's task acceleration ``xdd_peer`` (it enters ``qdd_r``):

``"exact"``
    The two torques are affine in the two accelerations (see :mod:`teleadapt.control.peb`), so the
    plants and controllers form an algebraic loop that is linear in ``(qdd_m, qdd_s)``::

        [ M_m          -A_m J_s ] [qdd_m]   [tau0_m + A_m Jdot_s qd_s - C_m qd_m - G_m]
        [ -A_s J_m      M_s     ] [qdd_s] = [tau0_s + A_s Jdot_m qd_m - C_s qd_s - G_s]

    It is solved exactly at every evaluation, which is the continuous-time system the proof of the
    Theorem is about.  The loop matrix becomes singular when ``M_hat = M`` and ``J_hat = J`` on both
    sides (``A_m J_s A_s J_m = M_m M_s``): with exact estimates only the *relative* acceleration is
    determined.  Its condition number is recorded as the signal ``loop_cond`` and the run stops with a
    :class:`SimulationError` if it exceeds ``max_loop_condition``; the message names the cause found at
    that instant (see :func:`diagnose_loop`).
``"filtered"``
    Each side differentiates the peer's task velocity with a first-order filter of time constant
    ``tau_f`` [s]: ``z_dot = (xd_peer - z)/tau_f``, ``xdd_peer ~ (xd_peer - z)/tau_f``, as a real
    controller would.  There is no algebraic loop; (35) then holds only approximately.
``"zero"``
    The term ``M_hat J_hat^-1 xdd_peer`` is left out of the torque (the peer's acceleration treated as
    unknown): no loop, no differentiation, an unmodelled perturbation in (35).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from ..control.peb import AdaptivePEB, Workspace
from ..interaction.forces import ForceProfile
from ..models.model import SideModel
from ..options import PEER_ACCELERATION  # the names, shared with the scenario schema
from .diagnosis import condition_number, diagnose_jacobian, diagnose_loop
from .friction import Friction
from .plant import TruePlant
from .signals import SideRecord, record_signals

__all__ = ["Side", "ClosedLoop", "StateLayout", "SideSlices", "SideEval", "SimulationError", "PEER_ACCELERATION"]


class SimulationError(RuntimeError):
    """The closed loop cannot be continued (singular algebraic loop or Jacobian estimate).

    ``time`` [s] is when it stopped (None if unknown); ``result`` the trajectory recorded up to then (a
    :class:`~teleadapt.sim.result.Result` with ``meta["status"] == "failed"``), set by the engines.
    """

    def __init__(self, message: str, *, time: float | None = None, result=None):
        super().__init__(message)
        self.time = time
        self.result = result


@dataclass(frozen=True)
class Side:
    """One side of the loop: the true plant (a :class:`~teleadapt.sim.plant.TruePlant`) and its control law.

    The plant's fields are readable here too (``side.model``, ``side.p``, ``side.force``, ...).
    """

    plant: TruePlant
    controller: AdaptivePEB

    @property
    def model(self) -> SideModel:
        return self.plant.model

    @property
    def p(self) -> np.ndarray:
        return self.plant.p

    @property
    def force(self) -> ForceProfile:
        return self.plant.force

    @property
    def impedance(self) -> tuple[float, float, float]:
        return self.plant.impedance

    @property
    def friction(self) -> Friction:
        return self.plant.friction

    def p_at(self, t: float) -> np.ndarray:
        """True parameter values at time ``t`` [s], with ``f*(t)`` in its slots."""
        return self.plant.p_at(t)


@dataclass(frozen=True)
class SideSlices:
    """Where one side's states lie in the loop's state vector ``X``; ``z`` only with a filtered peer
    acceleration."""

    q: slice
    qd: slice
    theta_hat_d: slice
    theta_hat_k: slice
    z: slice | None = None


class StateLayout:
    """The typed layout of ``X``: :class:`SideSlices` per side tag and the flat names of :meth:`names`."""

    def __init__(self, n: tuple[int, int], m: int, p_d: tuple[int, int], w: tuple[int, int], filtered: bool):
        n_m, n_s = n
        sizes = [("q_m", n_m), ("qd_m", n_m), ("q_s", n_s), ("qd_s", n_s)]
        for tag, pd_i, w_i in zip(("m", "s"), p_d, w, strict=True):
            sizes += [(f"theta_hat_{tag}d", pd_i), (f"theta_hat_{tag}k", w_i)]
        if filtered:
            sizes += [("z_m", m), ("z_s", m)]
        self.slices: dict[str, slice] = {}
        start = 0
        for name, size in sizes:
            self.slices[name] = slice(start, start + size)
            start += size
        self.size = start
        sl = self.slices
        self.sides = {
            tag: SideSlices(
                q=sl[f"q_{tag}"],
                qd=sl[f"qd_{tag}"],
                theta_hat_d=sl[f"theta_hat_{tag}d"],
                theta_hat_k=sl[f"theta_hat_{tag}k"],
                z=sl.get(f"z_{tag}"),
            )
            for tag in ("m", "s")
        }


@dataclass
class SideEval:
    """One side's quantities at one evaluation of the loop (true plant values unless named ``_c``: what
    its controller believes, or an estimate).  Fields after ``bias`` are filled as the evaluation
    proceeds."""

    side: Side
    tag: str
    p: np.ndarray  # true parameters at t
    q: np.ndarray  # views of X
    qd: np.ndarray
    theta_hat_d: np.ndarray
    theta_hat_k: np.ndarray
    x: np.ndarray
    J: np.ndarray
    xd: np.ndarray
    J_dot: np.ndarray
    M: np.ndarray
    bias: np.ndarray  # C qd + G - tau_friction [N m]
    x_c: np.ndarray = field(init=False)  # the task position and velocity the controller uses and sends
    xd_c: np.ndarray = field(init=False)
    prep: Workspace = field(init=False)
    J_c: np.ndarray = field(init=False)  # Jacobian relating qd to xd_c, and its derivative
    J_dot_c: np.ndarray = field(init=False)
    qdd: np.ndarray = field(init=False)
    xdd_peer: np.ndarray = field(init=False)
    z_dot: np.ndarray = field(init=False)
    tau: np.ndarray = field(init=False)
    theta_hat_d_dot: np.ndarray = field(init=False)
    qdd_r: np.ndarray = field(init=False)


class ClosedLoop:
    """Right-hand side and recorded signals of the master-slave system."""

    def __init__(
        self,
        master: Side,
        slave: Side,
        peer_acceleration: str = "exact",
        tau_f: float = 0.01,
        max_loop_condition: float = 1e10,
    ):
        if peer_acceleration not in PEER_ACCELERATION:
            raise ValueError(f"peer_acceleration must be one of {PEER_ACCELERATION}, got {peer_acceleration!r}")
        if master.model.m != slave.model.m:
            raise ValueError("master and slave must have the same task dimension (their joint counts may differ)")
        self.master, self.slave = master, slave
        self.peer_acceleration = peer_acceleration
        self.tau_f = tau_f
        self.max_loop_condition = max_loop_condition
        self.layout = StateLayout(
            (master.model.n, slave.model.n),
            master.model.m,
            (master.model.p_d, slave.model.p_d),
            (master.model.w, slave.model.w),
            filtered=peer_acceleration == "filtered",
        )
        self.slices = self.layout.slices
        self.size = self.layout.size

    # -- state helpers --------------------------------------------------------------------------
    def pack(self, **parts) -> np.ndarray:
        """``X`` from named parts (``q_m=..., theta_hat_sk=...``; missing ones are zero)."""
        X = np.zeros(self.size)
        for name, sl in self.slices.items():
            X[sl] = parts.get(name, 0.0)
        return X

    def unpack(self, X: np.ndarray) -> dict[str, np.ndarray]:
        """The named parts of ``X`` (views)."""
        return {name: X[sl] for name, sl in self.slices.items()}

    # -- dynamics -------------------------------------------------------------------------------
    def _side_eval(self, side: Side, tag: str, t: float, X: np.ndarray) -> SideEval:
        sl = self.layout.sides[tag]
        mdl = side.model
        p = side.p_at(t)
        q, qd = X[sl.q], X[sl.qd]
        J = mdl.J(q, p)
        return SideEval(
            side=side,
            tag=tag,
            p=p,
            q=q,
            qd=qd,
            theta_hat_d=X[sl.theta_hat_d],
            theta_hat_k=X[sl.theta_hat_k],
            x=mdl.h(q, p),
            J=J,
            xd=J @ qd,
            J_dot=mdl.J_dot(q, qd, p),
            M=mdl.M(q, p),
            bias=mdl.C(q, qd, p) @ qd + mdl.G(q, p) - side.friction.torque(qd),
        )

    def _evaluate(self, t: float, X: np.ndarray) -> tuple[list[SideEval], float]:
        sides = [self._side_eval(self.master, "m", t, X), self._side_eval(self.slave, "s", t, X)]
        for e in sides:  # what each controller believes its task position is (sensor or nominal)
            e.x_c, e.xd_c = e.side.controller.task_state(e.q, e.qd, e.x, e.xd, e.theta_hat_k)
        for own, peer in ((sides[0], sides[1]), (sides[1], sides[0])):
            try:
                own.prep = own.side.controller.prepare(
                    own.q, own.qd, own.x_c, own.xd_c, peer.x_c, peer.xd_c, own.theta_hat_d, own.theta_hat_k
                )
            except np.linalg.LinAlgError as exc:
                raise SimulationError(f"t = {t:.6g} s: {diagnose_jacobian(own)}") from exc
        for e in sides:  # Jacobian relating q_dot to the task velocity the controller communicates
            ctrl, mdl = e.side.controller, e.side.model
            if ctrl.task_position == "sensor":
                e.J_c, e.J_dot_c = e.J, e.J_dot
            else:
                e.J_c = mdl.J_k(e.q, e.theta_hat_k)
                e.J_dot_c = mdl.J_dot_k(e.q, e.qd, e.theta_hat_k) + mdl.dJ_k(e.q, e.prep.theta_hat_k_dot)
        mm, ss = sides
        n = mm.q.size
        loop_cond = np.nan
        if self.peer_acceleration == "exact":
            Am, As = mm.prep.A, ss.prep.A
            L = np.block([[mm.M, -Am @ ss.J_c], [-As @ mm.J_c, ss.M]])
            rhs = np.concatenate(
                [
                    mm.prep.tau_0 + Am @ (ss.J_dot_c @ ss.qd) - mm.bias,
                    ss.prep.tau_0 + As @ (mm.J_dot_c @ mm.qd) - ss.bias,
                ]
            )
            loop_cond = condition_number(L)
            if not loop_cond <= self.max_loop_condition:
                raise SimulationError(
                    f"t = {t:.6g} s: the master-slave algebraic loop is singular (condition number "
                    f"{loop_cond:.3g} > max_loop_condition = {self.max_loop_condition:.3g}): "
                    f"{diagnose_loop(mm, ss, self.max_loop_condition)}"
                )
            qdd = np.linalg.solve(L, rhs)
            mm.qdd, ss.qdd = qdd[:n], qdd[n:]
            for own, peer in ((mm, ss), (ss, mm)):
                own.xdd_peer = peer.J_c @ peer.qdd + peer.J_dot_c @ peer.qd
        elif self.peer_acceleration == "zero":
            for own in sides:
                own.xdd_peer = np.zeros_like(own.x)
        else:
            for own, peer in ((mm, ss), (ss, mm)):
                z = X[self.layout.sides[own.tag].z]
                own.xdd_peer = (peer.xd_c - z) / self.tau_f
                own.z_dot = own.xdd_peer
        for e in sides:
            e.tau, e.theta_hat_d_dot, e.qdd_r = e.side.controller.finish(e.prep, e.q, e.qd, e.xdd_peer, e.theta_hat_d)
            if self.peer_acceleration != "exact":
                e.qdd = np.linalg.solve(e.M, e.tau - e.bias)
        return sides, loop_cond

    def diagnose(self, t: float, X: np.ndarray) -> str | None:
        """Why the loop cannot be integrated on at ``(t, X)``, for an integrator that gave up there (its step
        collapsed below the spacing of floating-point numbers) before any evaluation failed: with the exact
        ``q̈ᵣ`` loop, its condition number and the cause :func:`diagnose_loop` finds; the reason of an
        evaluation that fails; else None (nothing to add)."""
        try:
            sides, loop_cond = self._evaluate(t, X)
        except SimulationError as exc:
            return re.sub(r"^t = [^:]* s: ", "", str(exc))
        if self.peer_acceleration != "exact":
            return None
        return (
            f"the master-slave algebraic loop has condition number {loop_cond:.3g} there: "
            f"{diagnose_loop(sides[0], sides[1], self.max_loop_condition)}"
        )

    def rhs(self, t: float, X: np.ndarray) -> np.ndarray:
        sides, _ = self._evaluate(t, X)
        dX = np.empty_like(X)
        for e in sides:
            sl = self.layout.sides[e.tag]
            dX[sl.q] = e.qd
            dX[sl.qd] = e.qdd
            dX[sl.theta_hat_d] = e.theta_hat_d_dot
            dX[sl.theta_hat_k] = e.prep.theta_hat_k_dot
            if sl.z is not None:
                dX[sl.z] = e.z_dot
        return dX

    def signals(self, t: float, X: np.ndarray) -> dict[str, np.ndarray]:
        """Named signals at one instant (see :class:`teleadapt.sim.result.Result` for the list)."""
        sides, loop_cond = self._evaluate(t, X)
        records = []
        for e in sides:
            plant, law, mdl = e.side.plant, e.side.controller, e.side.model
            xdd = e.J @ e.qdd + e.J_dot @ e.qd
            Vi = law.lyapunov(e.prep, e.M, mdl.theta_d(e.p), mdl.theta_k(e.p), e.theta_hat_d, e.theta_hat_k)
            record = SideRecord(
                f=plant.interaction_force(t, e.x, e.xd, xdd),
                q=e.q,
                qd=e.qd,
                qdd=e.qdd,
                x=e.x,
                xd=e.xd,
                xdd=xdd,
                tau=e.tau,
                s=e.prep.s,
                V=np.array([Vi]),
                theta_hat_d=e.theta_hat_d.copy(),
                theta_hat_k=e.theta_hat_k.copy(),
                theta_d=mdl.theta_d(e.p),
            )
            records.append((e.tag, mdl.kind, record))
        return record_signals(records, loop_cond)
