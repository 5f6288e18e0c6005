"""Write a serial-chain description (:mod:`teleadapt.models.chain`) as a URDF.

The file has a fixed base link ``link0``, moving links ``link1 .. linkn`` joined by revolute joints
``joint1 .. jointn`` and a trailing fixed joint ``tool_joint`` to a massless link ``tool`` at the tool
point, so that :func:`teleadapt.models.urdf.load_urdf` and Pinocchio's URDF parser both read it back as
the same chain.

Every moving link gets an ``<inertial>`` block at its centre of mass, even when the mass or the inertia
tensor is zero: a point mass is ``mass > 0`` with all six inertia entries 0 (Pinocchio keeps it as a
point mass), and a massless link is ``mass = 0`` with whatever rotational inertia it has (Pinocchio drops
the lever of a zero mass, which changes nothing in the dynamics).  Numbers are written with ``repr``,
so they read back bit for bit.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence

import sympy as sp

from .chain import InertialLink, RevoluteJoint, RigidLink

__all__ = ["WIDE_LIMIT", "chain_to_urdf", "numeric_chain", "rigid_link"]

WIDE_LIMIT = 1e6  # |position limit| [rad], effort [N m] and velocity [rad/s] written for revolute joints
_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def _value(entry, where: str, values: Mapping[str, float]) -> float:
    """``entry`` (a number or SymPy expression) as a finite float, or a ValueError naming ``where``."""
    if isinstance(entry, (int, float)) and not isinstance(entry, bool):
        v = float(entry)
    else:
        expr = sp.sympify(entry)
        missing = sorted({s.name for s in expr.free_symbols if s.name not in values})
        if missing:
            plural = "s" if len(missing) > 1 else ""
            raise ValueError(f"{where}: depends on symbol{plural} {', '.join(missing)} with no value")
        expr = expr.xreplace({s: sp.Float(values[s.name], 17) for s in expr.free_symbols})
        try:
            z = complex(expr.evalf(17))
        except TypeError:
            raise ValueError(f"{where}: does not evaluate to a number: {expr}") from None
        if not (math.isfinite(z.real) and math.isfinite(z.imag)):
            raise ValueError(f"{where}: evaluates to {expr.evalf(17)}, not a finite number")
        if z.imag != 0.0:
            raise ValueError(f"{where}: evaluates to a complex number {z}")
        v = z.real
    if not math.isfinite(v):
        raise ValueError(f"{where}: evaluates to {v}, not a finite number")
    return v + 0.0  # no negative zero in the file


def rigid_link(link, values: dict) -> RigidLink:
    """``link`` by its mass, centre of mass and inertia about it (an :class:`InertialLink` converted at
    ``values``).  A massless link has no centre of mass: its inertia about the frame origin is kept, at
    the origin (Pinocchio and MuJoCo drop the lever of a zero mass)."""
    if not isinstance(link, InertialLink):
        return link
    env = {sp.Symbol(k, real=True): v for k, v in values.items()}
    if float(sp.sympify(link.mass).subs(env)) == 0.0:
        return RigidLink(0.0, (0.0, 0.0, 0.0), tuple(float(sp.sympify(v).subs(env)) for v in link.inertia))
    return link.to_rigid(values)


def numeric_chain(joints: Sequence[RevoluteJoint], links: Sequence[RigidLink], tool_xyz, values=None):
    """Evaluate a chain description to floats.

    Parameters
    ----------
    joints, links
        One :class:`RevoluteJoint` (origin xyz [m], rpy [rad], unit axis) and one :class:`RigidLink`
        (mass [kg], centre of mass [m], inertia about it [kg m^2]) per joint; entries may be SymPy
        expressions.
    tool_xyz
        Tool point in the last link's frame [m].
    values
        Maps SymPy symbols (or their names) to floats; every expression must evaluate to a finite float.

    Returns
    -------
    tuple
        ``(joints, links, tool_xyz)`` with plain floats everywhere.

    Raises
    ------
    ValueError
        Naming the entry, e.g. ``links[1].com[0]: depends on symbol l2 with no value``; also for an
        empty chain, a joint/link count mismatch, a negative mass or a non-unit axis.
    """
    joints, links = list(joints), list(links)
    if not joints:
        raise ValueError("a chain needs at least one joint")
    if len(joints) != len(links):
        raise ValueError(f"{len(joints)} joints but {len(links)} links; need one link per joint")
    vals = {(k.name if isinstance(k, sp.Symbol) else str(k)): float(v) for k, v in (values or {}).items()}

    def vec(entries, where, size):
        entries = tuple(entries)
        if len(entries) != size:
            raise ValueError(f"{where}: needs {size} entries, got {len(entries)}")
        return tuple(_value(e, f"{where}[{k}]", vals) for k, e in enumerate(entries))

    out_j, out_l = [], []
    for i, (jt, ln) in enumerate(zip(joints, links, strict=True)):
        axis = vec(jt.axis, f"joints[{i}].axis", 3)
        if abs(math.hypot(*axis) - 1.0) > 1e-9:
            raise ValueError(f"joints[{i}].axis: must be a unit vector, got {axis}")
        out_j.append(RevoluteJoint(vec(jt.xyz, f"joints[{i}].xyz", 3), vec(jt.rpy, f"joints[{i}].rpy", 3), axis))
        mass = _value(ln.mass, f"links[{i}].mass", vals)
        if mass < 0.0:
            raise ValueError(f"links[{i}].mass: must be >= 0, got {mass}")
        out_l.append(RigidLink(mass, vec(ln.com, f"links[{i}].com", 3), vec(ln.inertia, f"links[{i}].inertia", 6)))
    return out_j, out_l, vec(tool_xyz, "tool_xyz", 3)


def _text(v) -> str:
    return repr(float(v))


def _origin(parent: ET.Element, xyz, rpy=(0.0, 0.0, 0.0)) -> None:
    ET.SubElement(parent, "origin", xyz=" ".join(map(_text, xyz)), rpy=" ".join(map(_text, rpy)))


def chain_to_urdf(
    name: str,
    joints: Sequence[RevoluteJoint],
    links: Sequence[RigidLink],
    tool_xyz,
    values=None,
    *,
    joint_type: str = "revolute",
) -> str:
    """The URDF text of a serial chain.

    Parameters
    ----------
    name
        Robot name.
    joints, links, tool_xyz, values
        As for :func:`numeric_chain` (lengths [m], angles [rad], masses [kg], inertias [kg m^2]).
    joint_type
        ``"revolute"`` (default; limits of +-:data:`WIDE_LIMIT`, so that Pinocchio gives one
        configuration entry per joint) or ``"continuous"`` (Pinocchio then uses ``(cos q, sin q)``).

    Returns
    -------
    str
        The URDF document.
    """
    if joint_type not in ("revolute", "continuous"):
        raise ValueError(f"joint_type: must be 'revolute' or 'continuous', got {joint_type!r}")
    joints, links, tool = numeric_chain(joints, links, tool_xyz, values)
    robot = ET.Element("robot", name=str(name))
    ET.SubElement(robot, "link", name="link0")
    for i, ln in enumerate(links, start=1):
        inertial = ET.SubElement(ET.SubElement(robot, "link", name=f"link{i}"), "inertial")
        _origin(inertial, ln.com)
        ET.SubElement(inertial, "mass", value=_text(ln.mass))
        ET.SubElement(inertial, "inertia", {k: _text(v) for k, v in zip(_INERTIA_KEYS, ln.inertia, strict=True)})
    ET.SubElement(robot, "link", name="tool")
    for i, jt in enumerate(joints, start=1):
        joint = ET.SubElement(robot, "joint", name=f"joint{i}", type=joint_type)
        ET.SubElement(joint, "parent", link=f"link{i - 1}")
        ET.SubElement(joint, "child", link=f"link{i}")
        _origin(joint, jt.xyz, jt.rpy)
        ET.SubElement(joint, "axis", xyz=" ".join(map(_text, jt.axis)))
        if joint_type == "revolute":
            w = _text(WIDE_LIMIT)
            ET.SubElement(joint, "limit", lower=_text(-WIDE_LIMIT), upper=w, effort=w, velocity=w)
    tool_joint = ET.SubElement(robot, "joint", name="tool_joint", type="fixed")
    ET.SubElement(tool_joint, "parent", link=f"link{len(joints)}")
    ET.SubElement(tool_joint, "child", link="tool")
    _origin(tool_joint, tool)
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
