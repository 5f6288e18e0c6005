"""Example 2 of the paper: the two-link arm of Example 1 holding an object (a tool).

Datasheet
---------
=========  ==================================================  ===========  ======
symbol     meaning                                             nominal      unit
=========  ==================================================  ===========  ======
l1, l2     link lengths                                        0.5, 0.5     m
m1, m2     point masses at the distal end of each link         4.6, 2.3     kg
l0         length of the held object, grasp point to its tip   0.2          m
q0         grasp angle of the object relative to link 2        0.3          rad
m0         point mass at the object's tip                      0.5          kg
=========  ==================================================  ===========  ======

Task space: the object's tip, ``x = [l1 c1 + l2 c12 + l0 c120, l1 s1 + l2 s12 + l0 s120]`` [m] with
``c120 = cos(q1 + q2 + q0)``, which gives the Jacobian printed in Example 2.  ``J qd`` is linear in
``theta_k = [l1, l2, l0 cos q0, l0 sin q0]`` (``c120 = c12 cos q0 - s12 sin q0``); ``l0`` and ``q0`` enter
only through the two derived quantities ``l0c = l0 cos q0`` and ``l0s = l0 sin q0``.  ``l2`` and ``l0c``
enter the tip position only as ``l2 + l0c``, so ``Y_k`` has rank 3 of 4: the kinematic update law still
works (it is a gradient law), but only ``l2 + l0 cos q0`` is identifiable from tip motion.  Gravity acts
along ``-y`` when switched on; the defaults are Table 1's robot values.
"""

from __future__ import annotations

import sys

import numpy as np
import sympy as sp

from ..chain import RevoluteJoint, RigidLink
from ..description import ChainData, Parameter, module_description
from ..symbolic import ArmSymbols, SymbolicArm, point_mass_arm
from .two_link import link_ends

__all__ = ["NAME", "DESCRIPTION", "symbolic_arm"]

NAME = "two_link_tool"

NOMINAL = {"l1": 0.5, "l2": 0.5, "m1": 4.6, "m2": 2.3, "l0": 0.2, "q0": 0.3, "m0": 0.5}


def symbolic_arm(gravity: float = 0.0) -> SymbolicArm:
    """Derive the arm and its object from point masses; ``gravity`` [m/s^2] acts along ``-y``."""
    s = ArmSymbols.make(2)
    q1, q2 = s.q
    l1, l2, m1, m2, m0, l0c, l0s = sp.symbols("l1 l2 m1 m2 m0 l0c l0s", real=True)
    elbow, wrist = link_ends(q1, q2, l1, l2)  # Example 1's arm; the object is held at its tip
    c12, s12 = sp.cos(q1 + q2), sp.sin(q1 + q2)
    tip = wrist + sp.Matrix([l0c * c12 - l0s * s12, l0c * s12 + l0s * c12])  # l0 [c120, s120]
    return point_mass_arm(
        NAME,
        s,
        parameters=(l1, l2, m1, m2, m0, l0c, l0s),
        kinematic_parameters=(l1, l2, l0c, l0s),
        masses=[(m1, elbow), (m2, wrist), (m0, tip)],
        h=tip,
        gravity=sp.Matrix([0, -sp.nsimplify(gravity)]),
    )


def _chain() -> ChainData:
    """Link 2 and the object as one rigid body with two point masses, for Pinocchio."""
    l1, l2, m1, m2, m0, l0c, l0s = sp.symbols("l1 l2 m1 m2 m0 l0c l0s", real=True)
    mass = m2 + m0
    cx, cy = (m2 * l2 + m0 * (l2 + l0c)) / mass, m0 * l0s / mass
    pts = [(m2, l2 - cx, -cy), (m0, l2 + l0c - cx, l0s - cy)]  # point masses relative to the COM
    ixx = sum(m * y**2 for m, _, y in pts)
    iyy = sum(m * x**2 for m, x, _ in pts)
    ixy = -sum(m * x * y for m, x, y in pts)
    izz = ixx + iyy
    zero = (0, 0, 0, 0, 0, 0)
    return ChainData(
        joints=(RevoluteJoint((0, 0, 0)), RevoluteJoint((l1, 0, 0))),
        links=(RigidLink(m1, (l1, 0, 0), zero), RigidLink(mass, (cx, cy, 0), (ixx, ixy, 0, iyy, 0, izz))),
        tool_xyz=(l2 + l0c, l0s, 0),
        gravity_direction=(0.0, -1.0, 0.0),
        task_map=lambda values: (np.eye(2, 3), np.zeros(2)),
    )


_l0, _q0 = sp.symbols("l0 q0", real=True)

DESCRIPTION = module_description(
    sys.modules[__name__],
    n=2,
    m=2,
    parameters=(
        Parameter("l1", NOMINAL["l1"], "m", "length of link 1"),
        Parameter("l2", NOMINAL["l2"], "m", "length of link 2 (joint 2 to the grasp point)"),
        Parameter("m1", NOMINAL["m1"], "kg", "point mass at the distal end of link 1"),
        Parameter("m2", NOMINAL["m2"], "kg", "point mass at the distal end of link 2"),
        Parameter("m0", NOMINAL["m0"], "kg", "point mass at the tip of the held object"),
        Parameter("l0", NOMINAL["l0"], "m", "length of the held object"),
        Parameter("q0", NOMINAL["q0"], "rad", "grasp angle of the object relative to link 2"),
    ),
    kinematic=("l1", "l2", "l0c", "l0s"),
    derived=(("l0c", _l0 * sp.cos(_q0)), ("l0s", _l0 * sp.sin(_q0))),
    build=symbolic_arm,
    task_labels=("x", "y"),
    home=(0.3, 1.2),
    chain=_chain(),
    gravity_direction=(0.0, -1.0),
    summary="Example 2: two-link arm holding an object of uncertain length l0 and grasp angle q0",
)
