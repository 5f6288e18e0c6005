"""Models the benchmark times: the paper's 2-DOF arm, the spatial 3-DOF arm, and a 6-DOF UR5-like arm.

The 6-DOF arm has the standard DH geometry and link masses of a Universal Robots UR5 (published
datasheet values); its centres of mass are rounded from the published ones and its link inertias are
those of uniform rods of radius 5 cm along each link, which is enough for timing.  Uncertain: the six
link masses (dynamics) and the six non-zero DH translations (kinematics), a 3-D tool-position task.
"""

from __future__ import annotations

import math

import sympy as sp

from ..models.chain import DHRow, RigidLink, from_dh
from ..models.description import Parameter, RobotDescription, chain_description

__all__ = ["ur5_like"]

_D = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)  # [m]
_A = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)  # [m]
_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)  # [rad]
_MASS = (3.7, 8.393, 2.275, 1.219, 1.219, 0.1879)  # [kg]
_COM = (
    (0.0, -0.0256, 0.0019),
    (0.2125, 0.0, 0.1134),
    (0.15, 0.0, 0.0265),
    (0.0, -0.0018, 0.0163),
    (0.0, 0.0018, 0.0163),
    (0.0, 0.0, -0.0012),
)  # [m], in DH frame i


def _rod_inertia(m, length: float) -> tuple:
    r = 0.05
    ia, it = m * r * r / 2, m * (3 * r * r + length * length) / 12
    return (it, 0.0, 0.0, it, 0.0, ia)


def ur5_like() -> RobotDescription:
    """The 6-DOF UR5-like arm (n = 6, m = 3)."""
    params, rows = [], []
    for i in range(6):
        m = sp.Symbol(f"m{i + 1}", real=True)
        params.append(Parameter(f"m{i + 1}", _MASS[i], "kg", f"mass of link {i + 1}"))
        d, a = _D[i], _A[i]
        if d:
            d = sp.Symbol(f"d{i + 1}", real=True)
            params.append(Parameter(f"d{i + 1}", _D[i], "m", f"DH offset d of joint {i + 1}"))
        if a:
            a = sp.Symbol(f"a{i + 1}", real=True)
            params.append(Parameter(f"a{i + 1}", _A[i], "m", f"DH length a of joint {i + 1}"))
        length = max(abs(_A[i]), abs(_D[i]), 0.1)
        rows.append(DHRow(d=d, a=a, alpha=_ALPHA[i], link=RigidLink(m, _COM[i], _rod_inertia(m, length))))
    joints, links, tool = from_dh(rows)
    kinematic = tuple(p.name for p in params if p.name[0] in "ad")
    return chain_description(
        "ur5_like",
        joints,
        links,
        tool,
        params,
        kinematic,
        task_axes=(0, 1, 2),
        gravity_direction=(0.0, 0.0, -1.0),
        home=(0.0, -1.2, 1.5, -0.3, 1.2, 0.0),
        summary="6-DOF arm with UR5 DH geometry and masses, 3-D tool position task",
    )
