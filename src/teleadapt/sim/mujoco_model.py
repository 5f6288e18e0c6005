"""MJCF for one side of a scenario: the true robot, with its operator's or environment's body.

Written from the same values teleadapt's own model uses (:class:`~teleadapt.models.description.ChainData`
evaluated at the side's true parameters), so that MuJoCo's ``M(q)`` and bias forces equal the analytic
plant's to round-off (tests/sim/test_mujoco.py):

* one body per joint, at the joint origin (``pos`` and ``quat`` from the URDF-style ``xyz``, ``rpy``), a
  ``hinge`` about its axis, and an explicit ``<inertial>`` (mass, centre of mass, full inertia about it).
  MuJoCo rejects a moving body with zero mass or inertia, so a point mass gets principal moments of
  :data:`INERTIA_FLOOR` and a massless link the mass :data:`MASS_FLOOR` (each 1e-12 of an SI unit: their
  share of ``M`` is below 1e-11 for the built-in arms);
* joint ``damping`` [N m s/rad] and ``frictionloss`` [N m] from the scenario's viscous and Coulomb
  friction.  MuJoCo's dry friction is a constraint with stiction, not the smoothed ``tanh`` of the
  analytic plant (:mod:`teleadapt.sim.friction`); the viscous terms are the same;
* a site ``tool`` at the tool point; with a wall, a sphere geom of radius ``tool_radius`` centred on it;
* the operator's (or an attached environment's) mass ``m`` as a point mass welded at the tool point,
  exempt from gravity (``gravcomp="1"``: the combined model (11)-(12) has no weight of ``M_h``); its spring
  and damper are applied forces (see :mod:`teleadapt.sim.mujoco_plant`);
* a wall (slave side): a plate on a ``slide`` joint along the wall's normal, with ``stiffness = k_e``,
  ``damping = b_e`` and mass ``m_e`` (also exempt from gravity), its face ``gap`` beyond the tool sphere at
  the start, touched through MuJoCo contact (surface ``friction``, contact time constant
  ``contact_timeconst``).  Only the tool sphere and the plate collide.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from ..models.urdf_writer import numeric_chain, rigid_link

__all__ = ["MASS_FLOOR", "INERTIA_FLOOR", "WallGeometry", "side_mjcf"]

MASS_FLOOR = 1e-12  # [kg] written for a massless moving link
INERTIA_FLOOR = 1e-12  # [kg m^2] principal moment written where a link's is zero
_PLATE_HALF = (0.005, 1.0, 1.0)  # [m] half thickness along the normal, half width and height


@dataclass(frozen=True)
class WallGeometry:
    """A wall plate: unit ``normal`` (3,) pointing from the tool into the wall, the tool point ``x_tool``
    (3,) [m] at the start, ``gap`` [m] between the tool sphere and the plate then, ``k``, ``b``, ``m`` of the
    plate's slide joint [N/m, N s/m, kg], surface ``friction`` (Coulomb coefficient), ``tool_radius`` [m]
    and ``contact_timeconst`` [s] (MuJoCo's ``solref``)."""

    normal: tuple[float, ...]  # (3,)
    x_tool: tuple[float, ...]  # (3,) [m]
    gap: float
    k: float
    b: float
    m: float
    friction: float
    tool_radius: float
    contact_timeconst: float


def _f(v) -> str:
    return repr(float(v) + 0.0)


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


def _rpy_quat(rpy) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (URDF's fixed-axis rpy)."""
    r, p, y = (0.5 * float(a) for a in rpy)
    cr, sr, cp, sp_, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            cr * cp * cy + sr * sp_ * sy,
            sr * cp * cy - cr * sp_ * sy,
            cr * sp_ * cy + sr * cp * sy,
            cr * cp * sy - sr * sp_ * cy,
        ]
    )


def _inertial(body: ET.Element, link) -> None:
    mass = float(link.mass)
    ixx, ixy, ixz, iyy, iyz, izz = (float(v) for v in link.inertia)
    if mass == 0.0:
        mass = MASS_FLOOR
    if not any((ixx, ixy, ixz, iyy, iyz, izz)):
        ixx = iyy = izz = INERTIA_FLOOR
    ET.SubElement(body, "inertial", pos=_vec(link.com), mass=_f(mass), fullinertia=_vec((ixx, iyy, izz, ixy, ixz, iyz)))


def _point_mass(parent: ET.Element, name: str, pos, mass: float) -> None:
    body = ET.SubElement(parent, "body", name=name, pos=_vec(pos), gravcomp="1")
    ET.SubElement(body, "inertial", pos="0 0 0", mass=_f(mass), diaginertia=_vec([INERTIA_FLOOR] * 3))


def side_mjcf(
    name: str,
    chain,
    values: dict,
    *,
    gravity: np.ndarray,
    timestep: float,
    integrator: str,
    damping=None,
    frictionloss=None,
    attached_mass: float = 0.0,
    wall: WallGeometry | None = None,
) -> str:
    """The MJCF document of one side (see the module docstring).

    ``chain``: the robot's :class:`~teleadapt.models.description.ChainData`; ``values``: its true parameter
    values; ``gravity`` (3,) [m/s^2] in the world (base) frame; ``timestep`` [s] of one MuJoCo step;
    ``integrator``: MuJoCo's (``"RK4"``, ``"Euler"``, ``"implicit"``, ``"implicitfast"``); ``damping``,
    ``frictionloss`` per joint [N m s/rad, N m]; ``attached_mass`` [kg] welded at the tool point.
    """
    links = [rigid_link(ln, values) for ln in chain.links]
    joints, links, tool = numeric_chain(chain.joints, links, chain.tool_xyz, values)
    n = len(joints)
    damping = [0.0] * n if damping is None else [float(v) for v in damping]
    frictionloss = [0.0] * n if frictionloss is None else [float(v) for v in frictionloss]
    root = ET.Element("mujoco", model=str(name))
    ET.SubElement(root, "compiler", angle="radian", autolimits="true", inertiafromgeom="false")
    opt = ET.SubElement(root, "option", timestep=_f(timestep), integrator=integrator, gravity=_vec(gravity))
    # no automatic reset: a state that blows up must reach the loop's own finiteness check, not restart
    # silently from qpos0
    ET.SubElement(opt, "flag", contact="enable" if wall is not None else "disable", autoreset="disable")
    world = ET.SubElement(root, "worldbody")
    parent = world
    for i, (jt, ln) in enumerate(zip(joints, links, strict=True), start=1):
        body = ET.SubElement(parent, "body", name=f"link{i}", pos=_vec(jt.xyz), quat=_vec(_rpy_quat(jt.rpy)))
        _inertial(body, ln)
        ET.SubElement(
            body,
            "joint",
            name=f"joint{i}",
            type="hinge",
            axis=_vec(jt.axis),
            damping=_f(damping[i - 1]),
            frictionloss=_f(frictionloss[i - 1]),
            armature="0",
        )
        parent = body
    ET.SubElement(parent, "site", name="tool", pos=_vec(tool), size="0.005")
    if attached_mass > 0.0:
        _point_mass(parent, "interaction_mass", tool, attached_mass)
    if wall is not None:
        _wall(world, parent, tool, wall)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


def _wall(world: ET.Element, last: ET.Element, tool, wall: WallGeometry) -> None:
    """The tool sphere on the last link and the plate on its slide joint (see :class:`WallGeometry`)."""
    solref = f"{_f(wall.contact_timeconst)} 1"
    condim = "3" if wall.friction > 0.0 else "1"
    friction = f"{_f(wall.friction)} 0.005 0.0001"
    common: dict[str, str] = {
        "contype": "1",
        "conaffinity": "1",
        "condim": condim,
        "solref": solref,
        "friction": friction,
    }
    ET.SubElement(
        last, "geom", name="tool_tip", type="sphere", pos=_vec(tool), size=_f(wall.tool_radius), attrib=common
    )
    n = np.asarray(wall.normal, float)
    centre = np.asarray(wall.x_tool, float) + n * (wall.tool_radius + wall.gap + _PLATE_HALF[0])
    # the plate's frame: its x axis along the normal
    e = np.eye(3)[int(np.argmin(np.abs(n)))]
    y = np.cross(n, e)
    y /= np.linalg.norm(y)
    z = np.cross(n, y)
    R = np.column_stack([n, y, z])
    quat = _mat_quat(R)
    plate = ET.SubElement(world, "body", name="wall", pos=_vec(centre), quat=_vec(quat), gravcomp="1")
    ET.SubElement(plate, "inertial", pos="0 0 0", mass=_f(wall.m), diaginertia=_vec([INERTIA_FLOOR] * 3))
    ET.SubElement(
        plate, "joint", name="wall_slide", type="slide", axis="1 0 0", stiffness=_f(wall.k), damping=_f(wall.b)
    )
    ET.SubElement(plate, "geom", name="wall_plate", type="box", size=_vec(_PLATE_HALF), attrib=common)


def _mat_quat(R: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    t = np.trace(R)
    if t > 0.0:
        s = 2.0 * math.sqrt(1.0 + t)
        return np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    i = int(np.argmax(np.diag(R)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = 2.0 * math.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
    q = np.empty(4)
    q[0] = (R[k, j] - R[j, k]) / s
    q[1 + i] = 0.25 * s
    q[1 + j] = (R[j, i] + R[i, j]) / s
    q[1 + k] = (R[k, i] + R[i, k]) / s
    return q
