"""A planar three-link arm (three revolute joints, 2-D position task: redundant by one).

Datasheet
---------
=========  ======================================================  =================  ======
symbol     meaning                                                 nominal            unit
=========  ======================================================  =================  ======
l1..l3     link lengths (joint to joint, last: joint 3 to the tip)  0.4, 0.35, 0.25    m
m1..m3     link masses (uniform rods of radius 0.02 m)              3.0, 2.0, 1.0      kg
=========  ======================================================  =================  ======

Each link is a uniform rod along its frame's x axis: centre of mass at ``l_i / 2``, inertia about it
``diag(m r^2/2, m (3 r^2 + l^2)/12, m (3 r^2 + l^2)/12)`` with ``r = 0.02 m``.  Joints turn about z; the
arm moves in the x-y plane, gravity along ``-y`` when switched on.  Task: the tip's ``(x, y)`` [m];
``theta_k = [l1, l2, l3]``.  With ``m = 2 < n = 3`` the controller uses the pseudo-inverse of ``J_hat``
(and an optional null-space term), see :mod:`teleadapt.control.peb`.
"""

from __future__ import annotations

import sympy as sp

from ..chain import RevoluteJoint, RigidLink
from ..description import Parameter, chain_description

__all__ = ["NAME", "DESCRIPTION", "ROD_RADIUS"]

NAME = "planar_three_link"
ROD_RADIUS = sp.Rational(1, 50)  # [m]


def rod(m, length, radius=ROD_RADIUS) -> RigidLink:
    """A uniform rod of mass ``m`` [kg] along x from its joint: COM at ``length/2``, inertia about it."""
    ia = m * radius**2 / 2
    it = m * (3 * radius**2 + length**2) / 12
    return RigidLink(m, (length / 2, 0, 0), (ia, 0, 0, it, 0, it))


_l1, _l2, _l3, _m1, _m2, _m3 = sp.symbols("l1 l2 l3 m1 m2 m3", real=True)

DESCRIPTION = chain_description(
    NAME,
    joints=[RevoluteJoint((0, 0, 0)), RevoluteJoint((_l1, 0, 0)), RevoluteJoint((_l2, 0, 0))],
    links=[rod(_m1, _l1), rod(_m2, _l2), rod(_m3, _l3)],
    tool_xyz=(_l3, 0, 0),
    parameters=(
        Parameter("l1", 0.4, "m", "length of link 1"),
        Parameter("l2", 0.35, "m", "length of link 2"),
        Parameter("l3", 0.25, "m", "length of link 3 (joint 3 to the tip)"),
        Parameter("m1", 3.0, "kg", "mass of link 1"),
        Parameter("m2", 2.0, "kg", "mass of link 2"),
        Parameter("m3", 1.0, "kg", "mass of link 3"),
    ),
    kinematic=("l1", "l2", "l3"),
    task_axes=(0, 1),
    gravity_direction=(0.0, -1.0, 0.0),
    home=(0.4, 0.8, 0.6),
    summary="planar three-link arm of uniform rods, 2-D tip position task (redundant)",
)
