"""The closed teleoperation loop in continuous time: two combined plants (11)-(12), two controllers.

State vector, in this order (``n`` joints, ``m`` task axes, ``p_*`` / ``w`` parameter counts)::

    q_m, qd_m, q_s, qd_s, theta_hat_md, theta_hat_mk, theta_hat_sd, theta_hat_sk [, z_m, z_s]

``z_*`` exist only with ``peer_acceleration="filtered"``.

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

from dataclasses import dataclass

import numpy as np

from ..control.peb import AdaptivePEB
from ..interaction.forces import ForceProfile
from ..models.model import SideModel
from .diagnosis import condition_number, diagnose_jacobian, diagnose_loop
from .friction import Friction
from .plant import Plant

__all__ = ["Side", "ClosedLoop", "SimulationError", "PEER_ACCELERATION"]

PEER_ACCELERATION = ("exact", "filtered", "zero")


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
    """One side of the loop: the true :class:`~teleadapt.sim.plant.Plant` and its control law.

    The plant's fields are readable here too (``side.model``, ``side.p``, ``side.force``, ...).
    """

    plant: Plant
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
        if master.model.n != slave.model.n or master.model.m != slave.model.m:
            raise ValueError("master and slave must have the same joint and task dimensions")
        self.master, self.slave = master, slave
        self.peer_acceleration = peer_acceleration
        self.tau_f = tau_f
        self.max_loop_condition = max_loop_condition
        n, m = master.model.n, master.model.m
        sizes = [
            ("q_m", n),
            ("qd_m", n),
            ("q_s", n),
            ("qd_s", n),
            ("theta_hat_md", master.model.p_d),
            ("theta_hat_mk", master.model.w),
            ("theta_hat_sd", slave.model.p_d),
            ("theta_hat_sk", slave.model.w),
        ]
        if peer_acceleration == "filtered":
            sizes += [("z_m", m), ("z_s", m)]
        self.slices: dict[str, slice] = {}
        start = 0
        for name, size in sizes:
            self.slices[name] = slice(start, start + size)
            start += size
        self.size = start

    # -- state helpers --------------------------------------------------------------------------
    def pack(self, **parts) -> np.ndarray:
        X = np.zeros(self.size)
        for name, sl in self.slices.items():
            X[sl] = parts.get(name, 0.0)
        return X

    def unpack(self, X: np.ndarray) -> dict[str, np.ndarray]:
        return {name: X[sl] for name, sl in self.slices.items()}

    # -- dynamics -------------------------------------------------------------------------------
    def _evaluate(self, t: float, X: np.ndarray):
        u = self.unpack(X)
        sides = []
        for side, tag in ((self.master, "m"), (self.slave, "s")):
            mdl = side.model
            p = side.p_at(t)
            q, qd = u[f"q_{tag}"], u[f"qd_{tag}"]
            J = mdl.J(q, p)
            sides.append(
                dict(
                    side=side,
                    tag=tag,
                    p=p,
                    q=q,
                    qd=qd,
                    x=mdl.h(q, p),
                    J=J,
                    xd=J @ qd,
                    J_dot=mdl.J_dot(q, qd, p),
                    M=mdl.M(q, p),
                    bias=mdl.C(q, qd, p) @ qd + mdl.G(q, p) - side.friction.torque(qd),
                )
            )
        for s_ in sides:  # what each controller believes its task position is (sensor or nominal)
            s_["x_c"], s_["xd_c"] = s_["side"].controller.task_state(
                s_["q"], s_["qd"], s_["x"], s_["xd"], u[f"theta_hat_{s_['tag']}k"]
            )
        for own, peer in ((sides[0], sides[1]), (sides[1], sides[0])):
            th_d, th_k = u[f"theta_hat_{own['tag']}d"], u[f"theta_hat_{own['tag']}k"]
            try:
                own["prep"] = own["side"].controller.prepare(
                    own["q"], own["qd"], own["x_c"], own["xd_c"], peer["x_c"], peer["xd_c"], th_d, th_k
                )
            except np.linalg.LinAlgError as exc:
                raise SimulationError(f"t = {t:.6g} s: {diagnose_jacobian(own, u)}") from exc
        for s_ in sides:  # Jacobian relating q_dot to the task velocity the controller communicates
            ctrl, mdl = s_["side"].controller, s_["side"].model
            if ctrl.task_position == "sensor":
                s_["J_c"], s_["J_dot_c"] = s_["J"], s_["J_dot"]
            else:
                th_k = u[f"theta_hat_{s_['tag']}k"]
                s_["J_c"] = mdl.J_k(s_["q"], th_k)
                s_["J_dot_c"] = mdl.J_dot_k(s_["q"], s_["qd"], th_k) + mdl.J_k(s_["q"], s_["prep"].theta_hat_k_dot)
        mm, ss = sides
        n = mm["q"].size
        loop_cond = np.nan
        if self.peer_acceleration == "exact":
            Am, As = mm["prep"].A, ss["prep"].A
            L = np.block([[mm["M"], -Am @ ss["J_c"]], [-As @ mm["J_c"], ss["M"]]])
            rhs = np.concatenate(
                [
                    mm["prep"].tau_0 + Am @ (ss["J_dot_c"] @ ss["qd"]) - mm["bias"],
                    ss["prep"].tau_0 + As @ (mm["J_dot_c"] @ mm["qd"]) - ss["bias"],
                ]
            )
            loop_cond = condition_number(L)
            if not loop_cond <= self.max_loop_condition:
                raise SimulationError(
                    f"t = {t:.6g} s: the master-slave algebraic loop is singular (condition number "
                    f"{loop_cond:.3g} > max_loop_condition = {self.max_loop_condition:.3g}): "
                    f"{diagnose_loop(mm, ss, u, self.max_loop_condition)}"
                )
            qdd = np.linalg.solve(L, rhs)
            mm["qdd"], ss["qdd"] = qdd[:n], qdd[n:]
            for own, peer in ((mm, ss), (ss, mm)):
                own["xdd_peer"] = peer["J_c"] @ peer["qdd"] + peer["J_dot_c"] @ peer["qd"]
        elif self.peer_acceleration == "zero":
            for own in sides:
                own["xdd_peer"] = np.zeros_like(own["x"])
        else:
            for own, peer in ((mm, ss), (ss, mm)):
                z = u[f"z_{own['tag']}"]
                own["xdd_peer"] = (peer["xd_c"] - z) / self.tau_f
                own["z_dot"] = own["xdd_peer"]
        for s_ in sides:
            th_d = u[f"theta_hat_{s_['tag']}d"]
            s_["tau"], s_["theta_hat_d_dot"], s_["qdd_r"] = s_["side"].controller.finish(
                s_["prep"], s_["q"], s_["qd"], s_["xdd_peer"], th_d
            )
            if self.peer_acceleration != "exact":
                s_["qdd"] = np.linalg.solve(s_["M"], s_["tau"] - s_["bias"])
        return sides, loop_cond

    def rhs(self, t: float, X: np.ndarray) -> np.ndarray:
        sides, _ = self._evaluate(t, X)
        dX = np.empty_like(X)
        sl = self.slices
        for s_ in sides:
            tag = s_["tag"]
            dX[sl[f"q_{tag}"]] = s_["qd"]
            dX[sl[f"qd_{tag}"]] = s_["qdd"]
            dX[sl[f"theta_hat_{tag}d"]] = s_["theta_hat_d_dot"]
            dX[sl[f"theta_hat_{tag}k"]] = s_["prep"].theta_hat_k_dot
            if self.peer_acceleration == "filtered":
                dX[sl[f"z_{tag}"]] = s_["z_dot"]
        return dX

    def signals(self, t: float, X: np.ndarray) -> dict[str, np.ndarray]:
        """Named signals at one instant (see :class:`teleadapt.sim.result.Result` for the list)."""
        sides, loop_cond = self._evaluate(t, X)
        out: dict[str, np.ndarray] = {"loop_cond": np.array([loop_cond])}
        V = 0.0
        for s_ in sides:
            tag, side, prep = s_["tag"], s_["side"], s_["prep"]
            mdl = side.model
            xdd = s_["J"] @ s_["qdd"] + s_["J_dot"] @ s_["qd"]
            mi, bi, ki = side.impedance
            f_star = side.force(t)
            if mdl.kind == "operator":  # (7): force of the operator on the master
                f = f_star - (mi * xdd + bi * s_["xd"] + ki * s_["x"])
                out["f_h"] = f
            else:  # (8): force of the slave on the environment
                f = f_star + mi * xdd + bi * s_["xd"] + ki * s_["x"]
                out["f_e"] = f
            th_d = X[self.slices[f"theta_hat_{tag}d"]]
            th_k = X[self.slices[f"theta_hat_{tag}k"]]
            Vi = side.controller.lyapunov(prep, s_["M"], mdl.theta_d(s_["p"]), mdl.theta_k(s_["p"]), th_d, th_k)
            V += Vi
            out.update(
                {
                    f"q_{tag}": s_["q"],
                    f"qd_{tag}": s_["qd"],
                    f"qdd_{tag}": s_["qdd"],
                    f"x_{tag}": s_["x"],
                    f"xd_{tag}": s_["xd"],
                    f"xdd_{tag}": xdd,
                    f"tau_{tag}": s_["tau"],
                    f"s_{tag}": prep.s,
                    f"V_{tag}": np.array([Vi]),
                    f"theta_hat_{tag}d": th_d.copy(),
                    f"theta_hat_{tag}k": th_k.copy(),
                    f"theta_{tag}d": mdl.theta_d(s_["p"]),
                }
            )
        out["V"] = np.array([V])
        return out
