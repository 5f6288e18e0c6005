"""Example 1 of the paper: a two-link planar revolute arm with point masses.

Datasheet
---------
=========  ===========================================  =====
symbol     meaning                                      unit
=========  ===========================================  =====
l1, l2     link lengths (joint 1 to 2, joint 2 to tip)  m
m1, m2     point masses at the distal end of each link  kg
q1         angle of link 1 from the base x axis         rad
q2         angle of link 2 relative to link 1           rad
=========  ===========================================  =====

Task space: the tip position ``x = [l1 c1 + l2 c12, l1 s1 + l2 s12]`` [m] (a Cartesian position sensor,
Example 1).  Kinematic parameters ``theta_k = [l1, l2]``.  Gravity, when switched on, acts along ``-y``
(the arm moves in a vertical plane); the paper's simulations use a horizontal plane (``g = 0``).

Table 1 values are in :data:`TABLE_1`.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import sympy as sp

from ..chain import RevoluteJoint, RigidLink
from ..description import ChainData, Parameter, module_description
from ..symbolic import ArmSymbols, Interaction, SymbolicArm, point_mass_arm

__all__ = [
    "NAME",
    "DESCRIPTION",
    "TABLE_1",
    "PARAMETER_NAMES",
    "PRINTED_THETA_D",
    "initial_joints",
    "symbolic_arm",
    "paper_theta_d",
    "inverse_kinematics",
]

NAME = "two_link_planar"

#: Table 1 of the paper: robot parameters [m, kg] (master and slave are identical).
TABLE_1 = {"l1": 0.5, "l2": 0.5, "m1": 4.6, "m2": 2.3}
PARAMETER_NAMES = tuple(TABLE_1)

#: The true parameter vectors as printed in Section 5.1, keyed by (side kind, motion).  Entries that
#: vary with time are given as (coefficient, "(1 − cos 0.1t)").  Compare with :func:`paper_theta_d`
#: evaluated at Table 1: see docs/paper-errata.md.
PRINTED_THETA_D = {
    ("operator", "contact"): (
        0.625,
        0.575,
        0.05,
        12.5,
        12.5,
        250.0,
        1.775,
        12.5,
        (17.5, "(1 − cos 0.1t)"),
        (17.5, "(1 − cos 0.1t)"),
    ),
    ("environment", "contact"): (0.6, 0.575, 0.025, 5.0, 5.0, 250.0, 1.75, 5.0),
    ("operator", "free"): (0.575, 0.575, 1.725),
    ("environment", "free"): (0.575, 0.575, 1.725),
}


def link_ends(q1, q2, l1, l2) -> tuple[sp.Matrix, sp.Matrix]:
    """Positions [m] of the elbow and of the tip (the distal ends of links 1 and 2); Examples 2 and 3
    build on the same arm."""
    elbow = sp.Matrix([l1 * sp.cos(q1), l1 * sp.sin(q1)])
    return elbow, elbow + sp.Matrix([l2 * sp.cos(q1 + q2), l2 * sp.sin(q1 + q2)])


def symbolic_arm(gravity: float = 0.0) -> SymbolicArm:
    """Derive the arm from its point masses; ``gravity`` [m/s^2] acts along ``-y``."""
    s = ArmSymbols.make(2)
    q1, q2 = s.q
    l1, l2, m1, m2 = sp.symbols("l1 l2 m1 m2", positive=True)
    elbow, tip = link_ends(q1, q2, l1, l2)
    g = sp.nsimplify(gravity)
    return point_mass_arm(
        NAME,
        s,
        parameters=(l1, l2, m1, m2),
        kinematic_parameters=(l1, l2),
        masses=[(m1, elbow), (m2, tip)],
        h=tip,
        gravity=sp.Matrix([0, -g]),
    )


def paper_theta_d(arm: SymbolicArm, it: Interaction) -> list[sp.Expr]:
    """The parameter vectors printed in Section 5.1 for this arm.

    Free motion (no operator/environment terms): ``[l2^2 m2, l1 l2 m2, l1^2 (m1 + m2)]``.
    Contact motion: ``[l2^2(m2+m), l1 l2 m2, l1 l2 m, l1 l2 b, l2^2 b, l1 l2 k, l1^2(m1+m2+m), l1^2 b]``
    followed by ``f*_1 l1, f*_1 l2`` when the exogenous force acts along x (the master of 5.1.1).
    """
    l1, l2, m1, m2 = arm.parameters
    if it.is_free:
        return [l2**2 * m2, l1 * l2 * m2, l1**2 * (m1 + m2)]
    m, b, k = it.m, it.b, it.k
    theta = [
        l2**2 * (m2 + m),
        l1 * l2 * m2,
        l1 * l2 * m,
        l1 * l2 * b,
        l2**2 * b,
        l1 * l2 * k,
        l1**2 * (m1 + m2 + m),
        l1**2 * b,
    ]
    f1 = it.f_star[0]  # the paper prints entries for a force along x only
    theta += [f1 * l1, f1 * l2]
    return [t for t in theta if t != 0]  # terms switched off in the scenario drop out


def inverse_kinematics(x: float, y: float, l1: float, l2: float, elbow: str = "positive") -> tuple[float, float]:
    """Joint angles [rad] that put the tip at ``(x, y)`` [m].

    ``elbow="positive"`` picks ``q2 in (0, pi)`` (the elbow to the right of the line base-to-tip when
    looking along it), ``"negative"`` picks ``q2 in (-pi, 0)``.
    """
    if elbow not in ("positive", "negative"):
        raise ValueError(f"elbow must be 'positive' or 'negative', got {elbow!r}")
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"x0 must be finite, got [{x}, {y}]")
    c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if not -1.0 <= c2 <= 1.0:
        reach = (abs(l1 - l2), l1 + l2)
        raise ValueError(
            f"x0 = [{x}, {y}] is out of reach: its distance from the base must lie in "
            f"[{reach[0]}, {reach[1]}] m, got {math.hypot(x, y):.6g} m"
        )
    q2 = math.acos(c2) * (1.0 if elbow == "positive" else -1.0)
    q1 = math.atan2(y, x) - math.atan2(l2 * math.sin(q2), l1 + l2 * math.cos(q2))
    return q1, q2


def initial_joints(x0, params: dict, branch: str = "positive") -> tuple[float, float]:
    """Robot-registry interface: joint angles for task position ``x0`` with the true link lengths."""
    return inverse_kinematics(x0[0], x0[1], params["l1"], params["l2"], branch)


def _point_mass_chain() -> ChainData:
    """The same robot as a chain of rigid bodies (point masses, no rotational inertia), for Pinocchio."""
    l1, l2, m1, m2 = sp.symbols("l1 l2 m1 m2", real=True)
    zero = (0, 0, 0, 0, 0, 0)
    return ChainData(
        joints=(RevoluteJoint((0, 0, 0)), RevoluteJoint((l1, 0, 0))),
        links=(RigidLink(m1, (l1, 0, 0), zero), RigidLink(m2, (l2, 0, 0), zero)),
        tool_xyz=(l2, 0, 0),
        gravity_direction=(0.0, -1.0, 0.0),
        task_map=lambda values: (np.eye(2, 3), np.zeros(2)),
    )


DESCRIPTION = module_description(
    sys.modules[__name__],
    n=2,
    m=2,
    parameters=(
        Parameter("l1", TABLE_1["l1"], "m", "length of link 1 (joint 1 to joint 2)"),
        Parameter("l2", TABLE_1["l2"], "m", "length of link 2 (joint 2 to the tip)"),
        Parameter("m1", TABLE_1["m1"], "kg", "point mass at the distal end of link 1"),
        Parameter("m2", TABLE_1["m2"], "kg", "point mass at the distal end of link 2"),
    ),
    kinematic=("l1", "l2"),
    build=symbolic_arm,
    task_labels=("x", "y"),
    home=(0.3, 1.2),
    ik=lambda x0, values, branch: inverse_kinematics(x0[0], x0[1], values["l1"], values["l2"], branch),
    paper_theta_d=paper_theta_d,
    printed_theta_d=PRINTED_THETA_D,
    chain=_point_mass_chain(),
    gravity_direction=(0.0, -1.0),
    summary="Example 1: two-link planar arm, point masses, Cartesian tip sensor",
)
