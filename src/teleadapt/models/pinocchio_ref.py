"""Pinocchio as an independent reference engine for a serial chain read from a URDF.

Only for checks: :mod:`pinocchio` is imported when a reference is built, and its absence is reported
with the package to install.  Arrays are in the chain's joint order: for a serial chain of 1-DOF joints
Pinocchio's velocity order is the chain order, and ``continuous`` joints (stored by Pinocchio as
``(cos q, sin q)``) are converted from the joint angle here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["PinocchioReference"]


def _pinocchio():
    try:
        import pinocchio
    except ImportError as exc:
        raise ImportError("Pinocchio is needed for this check: pip install pin") from exc
    return pinocchio


class PinocchioReference:
    """Dynamics and tool kinematics of a fixed-base serial chain of revolute joints, by Pinocchio.

    Parameters
    ----------
    model
        A ``pinocchio.Model`` of a serial chain of 1-DOF revolute (or continuous) joints.
    tool_frame
        Name of the frame whose origin is the tool point.
    gravity
        Gravity in the world frame [m/s^2].
    """

    def __init__(self, model, tool_frame: str = "tool", gravity=(0.0, 0.0, -9.81)):
        pin = _pinocchio()
        self._pin, self.model = pin, model
        joints = list(model.joints)[1:]
        for i, jm in enumerate(joints, start=1):
            revolute = jm.shortname().startswith("JointModelR")  # RX/RY/RZ, RUB*, Revolute(Unbounded)Unaligned
            if not revolute or jm.nv != 1 or jm.nq not in (1, 2) or jm.idx_v != i - 1 or model.parents[i] != i - 1:
                raise ValueError(
                    f"joint '{model.names[i]}' ({jm.shortname()}, nq={jm.nq}, nv={jm.nv}): need a serial chain "
                    f"of 1-DOF revolute joints (nv == n), joint i the child of joint i-1"
                )
        self.n = len(joints)
        self._q_slots = [(jm.idx_q, jm.nq) for jm in joints]
        if not model.existFrame(tool_frame):
            raise ValueError(
                f"tool_frame: no frame '{tool_frame}' in the model; frames: {[f.name for f in model.frames]}"
            )
        self._tool = model.getFrameId(tool_frame)
        model.gravity.linear = np.asarray(gravity, dtype=float)
        self.data = model.createData()

    @classmethod
    def from_urdf_string(cls, text: str, tool_frame: str = "tool", gravity=(0.0, 0.0, -9.81)):
        """Build from URDF text (see the class parameters)."""
        return cls(_pinocchio().buildModelFromXML(text), tool_frame, gravity)

    @classmethod
    def from_urdf(cls, path: str | Path, tool_frame: str = "tool", gravity=(0.0, 0.0, -9.81)):
        """Build from a URDF file (see the class parameters)."""
        return cls(_pinocchio().buildModelFromUrdf(str(path)), tool_frame, gravity)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Joint names in chain order."""
        return tuple(self.model.names)[1:]

    def _vec(self, x, what: str) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n,):
            raise ValueError(f"{what}: need shape ({self.n},), got {x.shape}")
        return x

    def _config(self, q) -> np.ndarray:
        """Pinocchio's configuration vector for joint angles ``q`` [rad]."""
        q = self._vec(q, "q")
        out = np.empty(self.model.nq)
        for qi, (k, nq) in zip(q, self._q_slots, strict=True):
            out[k : k + nq] = qi if nq == 1 else (np.cos(qi), np.sin(qi))
        return out

    def M(self, q) -> np.ndarray:
        """Joint-space inertia matrix (n, n) [kg m^2] at angles ``q`` [rad]."""
        M = self._pin.crba(self.model, self.data, self._config(q))
        return np.triu(M) + np.triu(M, 1).T  # Pinocchio fills the upper triangle only

    def bias(self, q, qd) -> np.ndarray:
        """``C(q, qd) qd + G(q)`` (n,) [N m] at angles ``q`` [rad], rates ``qd`` [rad/s]."""
        return self._pin.nonLinearEffects(self.model, self.data, self._config(q), self._vec(qd, "qd")).copy()

    def G(self, q) -> np.ndarray:
        """Gravity torques (n,) [N m] at angles ``q`` [rad]."""
        return self._pin.computeGeneralizedGravity(self.model, self.data, self._config(q)).copy()

    def tool_position(self, q) -> np.ndarray:
        """Tool point in the world frame (3,) [m] at angles ``q`` [rad]."""
        self._pin.framesForwardKinematics(self.model, self.data, self._config(q))
        return self.data.oMf[self._tool].translation.copy()

    def tool_jacobian(self, q) -> np.ndarray:
        """Translational Jacobian of the tool point (3, n) [m/rad], world-aligned, at angles ``q`` [rad]."""
        pin = self._pin
        J = pin.computeFrameJacobian(
            self.model, self.data, self._config(q), self._tool, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )
        return J[:3].copy()
