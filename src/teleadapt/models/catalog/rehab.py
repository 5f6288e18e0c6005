"""The Quanser 2-DOF planar rehabilitation robot of Section 5.2 (two identical units, master and slave).

Datasheet (Table 3)
-------------------
==========  ========================================================  ==========
symbol      meaning                                                   value
==========  ========================================================  ==========
l1, l2      link lengths (measured, values provided by Quanser)        0.254 m, 0.2667 m
alpha1..3   identified inertia constants of ``M_q`` [28]               0.06256, 0.00289, 0.04194 kg m^2
==========  ========================================================  ==========

Dynamics: ``M_q = [[alpha1, -1/2 alpha2 sin(q1 - q2)], [-1/2 alpha2 sin(q1 - q2), alpha3]]``, no gravity
(planar).  ``C_q`` is derived here from ``M_q`` by the Christoffel symbols (the matrix printed in the
paper is not; see docs/paper-errata.md).  Kinematics (both joints are driven from the base, the second
link's angle is measured from the -y axis)::

    x = l1 cos q1 + l2 sin q2,    y = l1 sin q1 - l2 cos q2

so ``theta_k = [l1, l2]`` and ``theta_d = [alpha1, alpha2, alpha3]``.
"""

from __future__ import annotations

import math
import sys

import sympy as sp

from ..description import Parameter, module_description
from ..symbolic import ArmSymbols, Interaction, SymbolicArm, inertia_arm

__all__ = [
    "NAME",
    "DESCRIPTION",
    "TABLE_3",
    "PARAMETER_NAMES",
    "PRINTED_THETA_D",
    "symbolic_arm",
    "paper_theta_d",
    "inverse_kinematics",
    "initial_joints",
]

NAME = "rehab_quanser"

#: Table 3 of the paper.
TABLE_3 = {"l1": 0.254, "l2": 0.2667, "alpha1": 0.06256, "alpha2": 0.00289, "alpha3": 0.04194}
PARAMETER_NAMES = tuple(TABLE_3)

#: theta_d = [alpha1, alpha2, alpha3] as printed in Table 3 (free motion only), keyed like
#: ``two_link.PRINTED_THETA_D``.
PRINTED_THETA_D = {(kind, "free"): (0.06256, 0.00289, 0.04194) for kind in ("operator", "environment")}


def symbolic_arm(gravity: float = 0.0) -> SymbolicArm:
    """The robot; it moves in a horizontal plane, so ``gravity`` must be 0."""
    if gravity != 0.0:
        raise ValueError(f"{NAME} is planar and horizontal: gravity must be 0, got {gravity}")
    s = ArmSymbols.make(2)
    q1, q2 = s.q
    l1, l2, a1, a2, a3 = sp.symbols("l1 l2 alpha1 alpha2 alpha3", positive=True)
    m12 = -sp.Rational(1, 2) * a2 * sp.sin(q1 - q2)
    M = sp.Matrix([[a1, m12], [m12, a3]])
    h = sp.Matrix([l1 * sp.cos(q1) + l2 * sp.sin(q2), l1 * sp.sin(q1) - l2 * sp.cos(q2)])
    return inertia_arm(NAME, s, (l1, l2, a1, a2, a3), (l1, l2), M, h)


def paper_theta_d(arm: SymbolicArm, it: Interaction) -> list[sp.Expr]:
    """``[alpha1, alpha2, alpha3]`` (Section 5.2, free motion only)."""
    if not it.is_free:
        raise ValueError(f"{NAME}: the paper uses this robot in free motion only; use 'grouped'")
    return list(arm.parameters[2:])


def inverse_kinematics(x: float, y: float, params: dict, branch: str = "positive") -> tuple[float, float]:
    """Joint angles [rad] for the tip at ``(x, y)`` [m]; ``branch`` picks the sign of ``q1 - atan2(y, x)``."""
    if branch not in ("positive", "negative"):
        raise ValueError(f"branch must be 'positive' or 'negative', got {branch!r}")
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"x0 must be finite, got [{x}, {y}]")
    l1, l2 = params["l1"], params["l2"]
    r = math.hypot(x, y)
    k = (x * x + y * y + l1 * l1 - l2 * l2) / (2.0 * l1)
    if r == 0.0 or abs(k) > r:
        raise ValueError(
            f"x0 = [{x}, {y}] is out of reach: its distance from the base must lie in "
            f"[{abs(l1 - l2)}, {l1 + l2}] m, got {r:.6g} m"
        )
    q1 = math.atan2(y, x) + (1.0 if branch == "positive" else -1.0) * math.acos(k / r)
    q2 = math.atan2(x - l1 * math.cos(q1), -(y - l1 * math.sin(q1)))
    return q1, q2


def initial_joints(x0, params: dict, branch: str = "positive") -> tuple[float, float]:
    """Robot-registry interface: joint angles for task position ``x0`` with the true link lengths."""
    return inverse_kinematics(x0[0], x0[1], params, branch)


DESCRIPTION = module_description(
    sys.modules[__name__],
    n=2,
    m=2,
    parameters=(
        Parameter("l1", TABLE_3["l1"], "m", "length of link 1"),
        Parameter("l2", TABLE_3["l2"], "m", "length of link 2 (driven from the base)"),
        Parameter("alpha1", TABLE_3["alpha1"], "kg m^2", "identified inertia constant M_q[0, 0]"),
        Parameter("alpha2", TABLE_3["alpha2"], "kg m^2", "identified coupling constant of M_q[0, 1]"),
        Parameter("alpha3", TABLE_3["alpha3"], "kg m^2", "identified inertia constant M_q[1, 1]"),
    ),
    kinematic=("l1", "l2"),
    build=symbolic_arm,
    task_labels=("x", "y"),
    home=(1.0, 0.5),
    ik=lambda x0, values, branch: inverse_kinematics(x0[0], x0[1], values, branch),
    paper_theta_d=paper_theta_d,
    printed_theta_d=PRINTED_THETA_D,
    summary="Quanser rehabilitation robot (Section 5.2): custom kinematics, identified inertia, no serial chain",
)
