"""Example 3 of the paper: the two-link arm of Example 1 observed by a camera, task space in pixels.

Datasheet
---------
=========  ==================================================  ============  ======
symbol     meaning                                             nominal       unit
=========  ==================================================  ============  ======
l1, l2     link lengths                                        0.5, 0.5      m
m1, m2     point masses at the distal end of each link         4.6, 2.3      kg
f          focal length                                        0.008         m
z          distance from the robot's plane to the camera       1.0           m
beta1      horizontal scale of the image sensor                100000        px/m
beta2      vertical scale of the image sensor                  100000        px/m
=========  ==================================================  ============  ======

Task space: image coordinates ``x = f/(z - f) diag(beta1, beta2) [l1 c1 + l2 c12, l1 s1 + l2 s12]`` [px]
of the tip (up to a constant principal-point offset, which cancels in ``x_m - x_s``), so that
``J = f/(z - f) diag(beta1, beta2) J_e`` is the Jacobian printed in Example 3 (a camera fixed above the
plane; see docs/paper-errata.md on the paper's "eye-in-hand").  ``J qd`` is linear in the four derived
products ``theta_k = [k11, k12, k21, k22]``, ``k_ij = f beta_i l_j / (z - f)`` [px]; the camera
constants are identifiable only through them.  Dynamics: Example 1's (``l1, l2, m1, m2``).  With an
operator or environment in image space, their ``m, b, k`` are in pixel units (N s^2/px ...).
"""

from __future__ import annotations

import sys

import numpy as np
import sympy as sp

from ..description import Parameter, module_description
from ..symbolic import ArmSymbols, SymbolicArm, point_mass_arm
from .two_link import _point_mass_chain, link_ends

__all__ = ["NAME", "DESCRIPTION", "symbolic_arm"]

NAME = "two_link_camera"

NOMINAL = {"l1": 0.5, "l2": 0.5, "m1": 4.6, "m2": 2.3, "f": 0.008, "z": 1.0, "beta1": 1.0e5, "beta2": 1.0e5}


def symbolic_arm(gravity: float = 0.0) -> SymbolicArm:
    """Example 1's arm with the image map as its task map; ``gravity`` [m/s^2] acts along ``-y``."""
    s = ArmSymbols.make(2)
    q1, q2 = s.q
    l1, l2, m1, m2, k11, k12, k21, k22 = sp.symbols("l1 l2 m1 m2 k11 k12 k21 k22", real=True)
    elbow, tip = link_ends(q1, q2, l1, l2)
    image = sp.Matrix([k11 * sp.cos(q1) + k12 * sp.cos(q1 + q2), k21 * sp.sin(q1) + k22 * sp.sin(q1 + q2)])
    return point_mass_arm(
        NAME,
        s,
        parameters=(l1, l2, m1, m2, k11, k12, k21, k22),
        kinematic_parameters=(k11, k12, k21, k22),
        masses=[(m1, elbow), (m2, tip)],
        h=image,
        gravity=sp.Matrix([0, -sp.nsimplify(gravity)]),
    )


def _image_map(values: dict) -> tuple[np.ndarray, np.ndarray]:
    c = values["f"] / (values["z"] - values["f"])
    return np.array([[c * values["beta1"], 0.0, 0.0], [0.0, c * values["beta2"], 0.0]]), np.zeros(2)


def _chain():
    base = _point_mass_chain()
    return type(base)(base.joints, base.links, base.tool_xyz, base.gravity_direction, _image_map)


_l1, _l2, _f, _z, _b1, _b2 = sp.symbols("l1 l2 f z beta1 beta2", real=True)
_c = _f / (_z - _f)

DESCRIPTION = module_description(
    sys.modules[__name__],
    n=2,
    m=2,
    parameters=(
        Parameter("l1", NOMINAL["l1"], "m", "length of link 1"),
        Parameter("l2", NOMINAL["l2"], "m", "length of link 2"),
        Parameter("m1", NOMINAL["m1"], "kg", "point mass at the distal end of link 1"),
        Parameter("m2", NOMINAL["m2"], "kg", "point mass at the distal end of link 2"),
        Parameter("f", NOMINAL["f"], "m", "focal length"),
        Parameter("z", NOMINAL["z"], "m", "distance from the robot's plane to the camera"),
        Parameter("beta1", NOMINAL["beta1"], "px/m", "horizontal scale of the image sensor"),
        Parameter("beta2", NOMINAL["beta2"], "px/m", "vertical scale of the image sensor"),
    ),
    kinematic=("k11", "k12", "k21", "k22"),
    derived=(("k11", _c * _b1 * _l1), ("k12", _c * _b1 * _l2), ("k21", _c * _b2 * _l1), ("k22", _c * _b2 * _l2)),
    build=symbolic_arm,
    task_labels=("u", "v"),
    task_unit="px",
    home=(0.3, 1.2),
    chain=_chain(),
    gravity_direction=(0.0, -1.0),
    summary="Example 3: two-link arm seen by a camera; task space in pixels, f, z, beta1, beta2 uncertain",
)
