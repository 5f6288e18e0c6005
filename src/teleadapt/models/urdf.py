"""Load a serial chain from a URDF file into :mod:`teleadapt.models.chain` descriptions.

Supported: ``revolute`` and ``continuous`` joints forming one chain from the root link, link
``<inertial>`` blocks (origin xyz/rpy, mass, inertia), and trailing ``fixed`` joints, whose origins
define the tool point of the position task.  Anything else is reported with the offending element.

A link without ``<inertial>`` (e.g. one with only a ``<visual>`` mesh) is massless, as in the URDF
specification and in Pinocchio's parser; a joint that then moves nothing with mass or inertia would make
the mass matrix singular, and is reported, naming the links.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import sympy as sp

from .chain import RevoluteJoint, RigidLink, rotation_rpy
from .plausibility import implausible

__all__ = ["UrdfChain", "URDFError", "load_urdf"]


class URDFError(ValueError):
    """The URDF cannot be read as a serial chain; the message names the element."""


@dataclass(frozen=True)
class UrdfChain:
    name: str
    joints: tuple[RevoluteJoint, ...]
    links: tuple[RigidLink, ...]
    tool_xyz: tuple[float, float, float]  # tool point in the last moving link's frame [m]
    joint_names: tuple[str | None, ...]  # None: a <joint> without a name attribute
    link_names: tuple[str | None, ...] = ()  # the URDF names of the moving links, in chain order
    without_inertial: tuple[str | None, ...] = ()  # moving links with no <inertial> element (massless)


def _floats(text: str | None, count: int, where: str, default=None) -> tuple[float, ...]:
    if text is None:
        if default is None:
            raise URDFError(f"{where}: missing")
        return default
    try:
        vals = tuple(float(v) for v in text.split())
    except ValueError:
        raise URDFError(f"{where}: not numbers: {text!r}") from None
    if len(vals) != count or not all(np.isfinite(vals)):
        raise URDFError(f"{where}: need {count} finite numbers, got {text!r}")
    return vals


def _origin(el, where: str):
    o = el.find("origin")
    if o is None:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    return (
        _floats(o.get("xyz"), 3, f"{where} origin xyz", (0.0, 0.0, 0.0)),
        _floats(o.get("rpy"), 3, f"{where} origin rpy", (0.0, 0.0, 0.0)),
    )


def _link(el, name: str | None) -> RigidLink:
    inertial = el.find("inertial") if el is not None else None
    if inertial is None:
        return RigidLink(0.0, (0.0, 0.0, 0.0), (0.0,) * 6)
    xyz, rpy = _origin(inertial, f"link '{name}' inertial")
    m_el, i_el = inertial.find("mass"), inertial.find("inertia")
    if m_el is None or i_el is None:
        raise URDFError(f"link '{name}' inertial: needs <mass> and <inertia>")
    mass = _floats(m_el.get("value"), 1, f"link '{name}' mass")[0]
    if mass < 0.0:
        raise URDFError(f"link '{name}' mass: must be >= 0, got {mass}")
    heavy = implausible(mass, "kg", lower=False)  # before the inertia, which m c^2 would swamp in round-off
    if heavy:
        raise URDFError(f"link '{name}' mass: {heavy}")
    keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    i = [_floats(i_el.get(k), 1, f"link '{name}' inertia {k}")[0] for k in keys]
    I_com = np.array([[i[0], i[1], i[2]], [i[1], i[3], i[4]], [i[2], i[4], i[5]]])
    if mass > 0.0 and np.linalg.eigvalsh(I_com).min() < -1e-12 * max(1.0, abs(I_com).max()):
        raise URDFError(
            f"link '{name}' inertia: the tensor must be positive semi-definite, eigenvalues {np.linalg.eigvalsh(I_com)}"
        )
    R = np.array(rotation_rpy(rpy).evalf(), dtype=float)
    I_link = R @ I_com @ R.T  # about the centre of mass, in the link frame
    return RigidLink(
        mass, tuple(xyz), (I_link[0, 0], I_link[0, 1], I_link[0, 2], I_link[1, 1], I_link[1, 2], I_link[2, 2])
    )


def _link_of(joint: ET.Element, tag: str) -> str | None:
    """The ``link`` attribute of a joint's ``<parent>`` or ``<child>``; both must be there."""
    el = joint.find(tag)
    if el is None:
        raise URDFError(f"joint '{joint.get('name')}': needs <parent> and <child>")
    return el.get("link")


def load_urdf(path: str | Path, text: str | None = None) -> UrdfChain:
    """Read ``path`` (or the document ``text``, ``path`` then only naming it) as a serial chain; raises
    :class:`URDFError` naming what is wrong."""
    try:
        root = ET.parse(path).getroot() if text is None else ET.fromstring(text)
    except (ET.ParseError, OSError) as exc:
        raise URDFError(f"{path}: cannot read as XML: {exc}") from None
    links = {el.get("name"): el for el in root.findall("link")}
    joints = root.findall("joint")
    child_of: dict[str | None, ET.Element] = {}
    for j in joints:
        parent_link, c = _link_of(j, "parent"), _link_of(j, "child")
        if c in child_of:
            raise URDFError(f"link '{c}' has two parent joints: the links do not form a tree")
        for ln in (parent_link, c):
            if ln not in links:
                raise URDFError(f"joint '{j.get('name')}': unknown link '{ln}'")
        child_of[c] = j
    roots = [name for name in links if name not in child_of]
    if len(roots) != 1:
        raise URDFError(f"the links do not form a tree with one root: roots {roots}")
    by_parent: dict[str | None, list[ET.Element]] = {}
    for j in joints:
        by_parent.setdefault(_link_of(j, "parent"), []).append(j)
    chain_j: list[RevoluteJoint] = []
    chain_l: list[RigidLink] = []
    names: list[str | None] = []
    moving: list[str | None] = []
    tool = sp.eye(4)
    link: str | None = roots[0]
    seen: set[str | None] = set()
    while by_parent.get(link):
        if len(by_parent[link]) > 1:
            raise URDFError(f"link '{link}' has {len(by_parent[link])} child joints: only serial chains are supported")
        j = by_parent[link][0]
        jname, jtype = j.get("name"), j.get("type")
        child = _link_of(j, "child")
        if child in seen:
            raise URDFError(f"joint '{jname}' closes a loop: the links do not form a tree")
        seen.add(child)
        xyz, rpy = _origin(j, f"joint '{jname}'")
        if jtype in ("revolute", "continuous"):
            if tool != sp.eye(4):
                raise URDFError(f"joint '{jname}': fixed joints are only supported at the end of the chain")
            axis_el = j.find("axis")
            axis = _floats(
                axis_el.get("xyz") if axis_el is not None else None,
                3,
                f"joint '{jname}' axis",
                (1.0, 0.0, 0.0),
            )
            norm = float(np.linalg.norm(axis))
            if norm == 0.0:
                raise URDFError(f"joint '{jname}' axis: must be non-zero")
            chain_j.append(RevoluteJoint(xyz, rpy, tuple(a / norm for a in axis)))
            chain_l.append(_link(links[child], child))
            names.append(jname)
            moving.append(child)
        elif jtype == "fixed":
            T = sp.eye(4)
            T[:3, :3] = rotation_rpy(rpy)
            T[:3, 3] = sp.Matrix(xyz)
            tool = tool * T
        else:
            raise URDFError(f"joint '{jname}': type {jtype!r} is not supported (revolute, continuous, fixed)")
        link = child
    stray = sorted(set(links) - seen - {roots[0]}, key=str)
    if stray:
        raise URDFError(f"links {stray} are not reached from the root '{roots[0]}': the links do not form a tree")
    if not chain_j:
        raise URDFError(f"{path}: the chain has no moving joint")
    _check_moves_mass(chain_l, names, moving, links)
    tx, ty, tz = (float(v) for v in tool[:3, 3])
    tool_xyz = (tx, ty, tz)
    return UrdfChain(
        root.get("name", "robot"),
        tuple(chain_j),
        tuple(chain_l),
        tool_xyz,
        tuple(names),
        tuple(moving),
        tuple(n for n in moving if links[n].find("inertial") is None),
    )


def _check_moves_mass(chain_l, joint_names, link_names, elements) -> None:
    """A joint whose links (its own and all after it) have no mass and no inertia has a zero column in
    the mass matrix: report it, naming the massless links and why they are."""
    for i in range(len(chain_l)):
        if all(ln.mass == 0.0 and not any(ln.inertia) for ln in chain_l[i:]):
            why = [
                f"'{n}' ({'has no <inertial>' if elements[n].find('inertial') is None else 'mass 0'})"
                for n in link_names[i:]
            ]
            raise URDFError(
                f"joint '{joint_names[i]}' moves only massless links ({', '.join(why)}; a link "
                "without <inertial> is massless, as in URDF and Pinocchio), so the mass matrix is "
                f"singular: give link '{link_names[-1]}' an <inertial> with a mass > 0"
            )
