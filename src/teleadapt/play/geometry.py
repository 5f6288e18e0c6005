"""Where to draw a robot: its joint origins and tool point in task coordinates, from its true chain.

The playground draws the *true* arms (the controllers do not know them), so the points come from the
robot's :class:`~teleadapt.models.description.ChainData` evaluated at the side's true parameters: each
joint frame is its parent's, moved by the joint's ``xyz`` [m], turned by its ``rpy`` [rad], then rotated by
``q_i`` [rad] about its ``axis``; the tool point is ``tool_xyz`` in the last frame.  Points are mapped to
task coordinates as the task position is, ``S p + offset`` (so a planar arm's points are its ``(x, y)``).
"""

from __future__ import annotations

import numpy as np

from ..models.urdf_writer import numeric_chain

__all__ = ["ArmDrawing"]


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation by ``angle`` [rad] about the unit ``axis``."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: ``Rz(y) Ry(p) Rx(r)``."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


class ArmDrawing:
    """The drawable points of one true arm: ``points(q)`` -> (n + 2, m) array, base first, tool last."""

    def __init__(self, chain, values: dict):
        joints, _, tool = numeric_chain(chain.joints, chain.links, chain.tool_xyz, values)
        self._origins = [np.asarray(j.xyz, float) for j in joints]
        self._turns = [_rpy(*map(float, j.rpy)) for j in joints]
        self._axes = [np.asarray(j.axis, float) for j in joints]
        self._tool = np.asarray(tool, float)
        S, offset = chain.task_map(values)
        self.S, self.offset = np.asarray(S, float), np.asarray(offset, float)
        #: An upper bound of the tool's distance from the base [task unit]: the lengths of the links in line.
        lever = [np.linalg.norm(o) for o in self._origins] + [np.linalg.norm(self._tool)]
        self.reach = float(np.linalg.norm(self.S, 2) * sum(lever))

    def points(self, q) -> np.ndarray:
        """Base, every joint origin and the tool point at joint angles ``q`` [rad], in task coordinates."""
        R, p = np.eye(3), np.zeros(3)
        out = [p.copy()]
        for origin, turn, axis, qi in zip(self._origins, self._turns, self._axes, q, strict=True):
            p = p + R @ origin
            R = R @ turn @ _axis_rotation(axis, float(qi))
            out.append(p.copy())
        out.append(p + R @ self._tool)
        return np.array(out) @ self.S.T + self.offset
