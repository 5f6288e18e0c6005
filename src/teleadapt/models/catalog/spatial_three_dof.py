"""A spatial 3-DOF arm with the geometry of a common 3-DOF haptic master, for a 3-D position task.

Datasheet
---------
=========  =========================================================  ==================  ======
symbol     meaning                                                    nominal             unit
=========  =========================================================  ==================  ======
d0         height of the shoulder above the base yaw joint             0.10                m
a1         upper-arm length (shoulder to elbow)                        0.21                m
a2         forearm length (elbow to the stylus tip)                    0.21                m
m1, m2,    masses of the turret, upper arm and forearm (uniform rods)  0.30, 0.15, 0.10    kg
m3
=========  =========================================================  ==================  ======

Joint 1 turns the turret about the vertical z axis; joints 2 (shoulder) and 3 (elbow) pitch about the
turret's y axis — the yaw/pitch/pitch layout of PHANToM-type haptic devices.  Lengths and masses are
round numbers of that device's size, not a vendor datasheet.  The turret is a rod along z of length
``d0`` and radius 0.04 m (its yaw inertia keeps the yaw mode from becoming stiff when the arm points
up); upper arm and forearm are rods along x of radius 0.01 m.  Task: the tip's ``(x, y, z)`` [m];
``theta_k = [d0, a1, a2]``; gravity along ``-z``.
"""

from __future__ import annotations

import sympy as sp

from ..chain import RevoluteJoint, RigidLink
from ..description import Parameter, chain_description

__all__ = ["NAME", "DESCRIPTION"]

NAME = "spatial_three_dof"


def _rod(m, length, axis: int, radius) -> RigidLink:
    ia, it = m * radius**2 / 2, m * (3 * radius**2 + length**2) / 12
    com, diag = [0, 0, 0], [it, it, it]
    com[axis], diag[axis] = length / 2, ia
    return RigidLink(m, tuple(com), (diag[0], 0, 0, diag[1], 0, diag[2]))


_d0, _a1, _a2, _m1, _m2, _m3 = sp.symbols("d0 a1 a2 m1 m2 m3", real=True)

DESCRIPTION = chain_description(
    NAME,
    joints=[
        RevoluteJoint((0, 0, 0), axis=(0, 0, 1)),
        RevoluteJoint((0, 0, _d0), axis=(0, 1, 0)),
        RevoluteJoint((_a1, 0, 0), axis=(0, 1, 0)),
    ],
    links=[
        _rod(_m1, _d0, 2, sp.Rational(1, 25)),
        _rod(_m2, _a1, 0, sp.Rational(1, 100)),
        _rod(_m3, _a2, 0, sp.Rational(1, 100)),
    ],
    tool_xyz=(_a2, 0, 0),
    parameters=(
        Parameter("d0", 0.10, "m", "shoulder height above the yaw joint"),
        Parameter("a1", 0.21, "m", "upper-arm length"),
        Parameter("a2", 0.21, "m", "forearm length"),
        Parameter("m1", 0.30, "kg", "turret mass"),
        Parameter("m2", 0.15, "kg", "upper-arm mass"),
        Parameter("m3", 0.10, "kg", "forearm mass"),
    ),
    kinematic=("d0", "a1", "a2"),
    task_axes=(0, 1, 2),
    gravity_direction=(0.0, 0.0, -1.0),
    home=(0.2, -0.5, 1.2),
    summary="spatial 3-DOF arm (yaw, pitch, pitch) of haptic-master geometry, 3-D tip position task",
)
