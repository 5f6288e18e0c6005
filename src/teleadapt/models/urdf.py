"""Load the serial chain to one tip link of a URDF into :mod:`teleadapt.models.chain` descriptions.

The URDF is a tree of links; the model is the chain of ``revolute`` and ``continuous`` joints from the
root link to a *tip* link.  By default the tip is the arm's end as the package's SRDF names it (its end
effector, moved back past any moving joint the arm's group leaves out, such as a gripper's jaw:
:func:`srdf_of`), else the end of the longest chain counted in revolute and continuous joints, where a
moving joint into a finger or jaw (:data:`GRIPPER_PART`) ends the arm at the link the gripper hangs from.
The tool point of the position task is the tip link's frame origin.  Read as Pinocchio reads
a URDF:

* ``fixed`` joints anywhere (a base frame, mid-chain, a flange, a sensor): the child link is merged
  into the body it is fixed to, its mass, centre of mass and inertia combined rigidly and the frames
  composed; what is fixed to the root is fixed to the world and does not enter the dynamics;
* branches off the chain (links not on the way from the root to the tip, and everything after the
  tip): locked at their zero configuration, whatever their joint type (``prismatic``, ``mimic``, ...),
  and merged into the chain link they hang from, so that their mass counts (gripper fingers locked);
* on the chain, ``prismatic`` joints, ``mimic`` joints and other joint types are refused by name;
* ``<visual>`` and ``<collision>`` (meshes, ``package://`` URIs) are never read;
* each chain joint's ``<limit>`` and ``<dynamics>`` are read into :class:`UrdfChain`.

A link without ``<inertial>`` (e.g. one with only a ``<visual>`` mesh) is massless, as in the URDF
specification and in Pinocchio's parser; a joint that then moves nothing with mass or inertia would make
the mass matrix singular, and is reported, naming the links.  Every refusal is a one-line
:class:`URDFError` naming the link or joint and why.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .chain import RevoluteJoint, RigidLink, rotation_rpy
from .plausibility import implausible

__all__ = ["UrdfChain", "URDFError", "load_urdf", "srdf_of", "GRIPPER_PART"]

_MOVING = ("revolute", "continuous")
_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")


class URDFError(ValueError):
    """The URDF cannot be read as a serial chain; the message names the element."""


@dataclass(frozen=True)
class UrdfChain:
    """The chain from the root to the tip link, with the URDF's names and per-joint data.

    Per chain joint (in chain order): ``damping`` [N m s/rad] and ``friction`` [N m] from ``<dynamics>``
    (0 when absent), ``lower`` / ``upper`` [rad], ``effort`` [N m] and ``velocity`` [rad/s] from
    ``<limit>`` (None when absent; ``lower`` / ``upper`` always None for a ``continuous`` joint).
    These do not enter the rigid-body model and are left out of ``==`` (equal chains: the same model).
    """

    name: str
    joints: tuple[RevoluteJoint, ...]
    links: tuple[RigidLink, ...]
    tool_xyz: tuple[float, float, float]  # tool point (the tip link's origin) in the last moving link's frame [m]
    joint_names: tuple[str | None, ...]  # None: a <joint> without a name attribute
    link_names: tuple[str | None, ...] = ()  # the URDF names of the moving links, in chain order
    without_inertial: tuple[str | None, ...] = ()  # moving links with no <inertial> and nothing merged with mass
    tip: str | None = None  # the tip link
    tip_source: str = field(default="given", compare=False)  # how the tip was chosen, for messages
    merged: tuple[str | None, ...] = ()  # links merged into a chain body (or the world): fixed or locked on it
    locked: tuple[str | None, ...] = ()  # joints off the chain, locked at zero
    damping: tuple[float, ...] = field(default=(), compare=False)
    friction: tuple[float, ...] = field(default=(), compare=False)
    lower: tuple[float | None, ...] = field(default=(), compare=False)
    upper: tuple[float | None, ...] = field(default=(), compare=False)
    effort: tuple[float | None, ...] = field(default=(), compare=False)
    velocity: tuple[float | None, ...] = field(default=(), compare=False)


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
    xyz = _floats(o.get("xyz"), 3, f"{where} origin xyz", (0.0, 0.0, 0.0))
    for axis, v in zip("xyz", xyz, strict=True):  # a 1e300 m offset otherwise surfaces as a nan regressor
        far = implausible(abs(v), "m", lower=False)
        if far:
            raise URDFError(f"{where} origin xyz: |{axis}| {far}")
    return xyz, _floats(o.get("rpy"), 3, f"{where} origin rpy", (0.0, 0.0, 0.0))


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


# -- the tree ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Tree:
    """The URDF's links (name -> element), each link's parent joint and child joints, and the root."""

    links: dict[str | None, ET.Element]
    parent_joint: dict[str | None, ET.Element]
    children: dict[str | None, list[ET.Element]]
    root: str | None


def _tree(root_el: ET.Element) -> _Tree:
    """The link tree of a URDF document; a :class:`URDFError` when the links do not form one tree."""
    links = {el.get("name"): el for el in root_el.findall("link")}
    parent_joint: dict[str | None, ET.Element] = {}
    children: dict[str | None, list[ET.Element]] = {}
    for j in root_el.findall("joint"):
        if j.get("type") not in _TYPES:
            raise URDFError(f"joint '{j.get('name')}': type {j.get('type')!r} is not a URDF joint type {_TYPES}")
        parent_link, c = _link_of(j, "parent"), _link_of(j, "child")
        if c in parent_joint:
            raise URDFError(f"link '{c}' has two parent joints: the links do not form a tree")
        for ln in (parent_link, c):
            if ln not in links:
                raise URDFError(f"joint '{j.get('name')}': unknown link '{ln}'")
        parent_joint[c] = j
        children.setdefault(parent_link, []).append(j)
    if not links:
        raise URDFError("the document has no <link>: it describes no robot")
    roots = [name for name in links if name not in parent_joint]
    if len(roots) != 1:
        raise URDFError(f"the links do not form a tree with one root: roots {roots}")
    seen, todo = {roots[0]}, [roots[0]]
    while todo:
        for j in children.get(todo.pop(), []):
            c = _link_of(j, "child")
            if c in seen:
                raise URDFError(f"joint '{j.get('name')}' closes a loop: the links do not form a tree")
            seen.add(c)
            todo.append(c)
    stray = sorted(set(links) - seen, key=str)
    if stray:
        raise URDFError(f"links {stray} are not reached from the root '{roots[0]}': the links do not form a tree")
    return _Tree(links, parent_joint, children, roots[0])


def _moving_count(tree: _Tree, link: str | None) -> int:
    """How many revolute and continuous joints lie between the root and ``link``."""
    count = 0
    while link in tree.parent_joint:
        j = tree.parent_joint[link]
        count += j.get("type") in _MOVING
        link = _link_of(j, "parent")
    return count


def _only_revolute_or_fixed(tree: _Tree, link: str | None) -> bool:
    while link in tree.parent_joint:
        j = tree.parent_joint[link]
        if j.get("type") not in (*_MOVING, "fixed"):
            return False
        link = _link_of(j, "parent")
    return True


#: A link named like a gripper's moving part (a finger, a jaw, a knuckle, a "gripperMover"): the moving
#: joint into it belongs to the gripper, not to the arm ("gripper" alone names the gripper's body).
GRIPPER_PART = re.compile(r"finger|jaw|knuckle|gripper_?mov", re.IGNORECASE)


def _arm_end(tree: _Tree, leaf: str | None) -> str | None:
    """``leaf``, or, where the way to it passes a joint that moves a gripper's part (:data:`GRIPPER_PART`:
    revolute, continuous or prismatic), the link that joint hangs from (the first such joint from the
    root), unless no revolute joint would be left (a robot finger)."""
    for j in _path(tree, leaf):
        if j.get("type") != "fixed" and GRIPPER_PART.search(str(_link_of(j, "child"))):
            mount = _link_of(j, "parent")
            return mount if _moving_count(tree, mount) > 0 else leaf  # a robot that is all finger stays whole
    return leaf


def _default_tip(tree: _Tree) -> str | None:
    """The end of the arm's longest chain: each leaf link, or where a gripper's finger or jaw leads to it
    the link the gripper hangs from (:func:`_arm_end`), counted in revolute and continuous joints from the
    root; of several, a leaf itself rather than a gripper's mount, then the only one reached through
    revolute and fixed joints alone (a hand rather than its prismatic fingers); a one-line
    :class:`URDFError` listing the candidates when several still tie."""
    leaves = [name for name in tree.links if not tree.children.get(name)]
    ends = {name: _arm_end(tree, name) for name in leaves}
    counts = {end: _moving_count(tree, end) for end in ends.values()}
    best = max(counts.values())
    tips = [end for end in dict.fromkeys(ends.values()) if counts[end] == best]
    if len(tips) > 1:  # a tie: a leaf itself, not a link a gripper's moving part hangs from
        whole = [name for name in tips if ends.get(name) == name]
        tips = whole or tips
    if len(tips) > 1:  # a tie: the one reached through revolute and fixed joints only (a hand, not a finger)
        rigid = [name for name in tips if _only_revolute_or_fixed(tree, name)]
        if len(rigid) == 1:
            return rigid[0]
    if len(tips) > 1:
        raise URDFError(
            f"the tip link is ambiguous: links {', '.join(repr(t) for t in tips)} each end a chain of {best} "
            'revolute joints from the root; choose one (tip = "LINK" in a scenario, --tip LINK)'
        )
    return tips[0]


# -- the tip an SRDF names -----------------------------------------------------------------------------------
def srdf_of(path: str | Path) -> Path | None:
    """The SRDF a robot package ships for the URDF ``path``: ``NAME.srdf`` beside it or in the package's
    ``srdf/`` folder (``robots/NAME.urdf`` or ``urdf/NAME.urdf`` beside ``srdf/NAME.srdf``: the layout of
    ROS description packages and example-robot-data), else the only SRDF that folder holds; None when
    there is none."""
    p = Path(path)
    folder = p.parent.parent / "srdf"
    for candidate in (p.with_suffix(".srdf"), folder / f"{p.stem}.srdf"):
        if candidate.is_file():
            return candidate
    others = sorted(folder.glob("*.srdf")) if folder.is_dir() else []
    return others[0] if len(others) == 1 else None


def _group(srdf: ET.Element, name: str | None, tree: _Tree) -> tuple[set[str | None], str | None, set[str | None]]:
    """The joints of the SRDF group ``name`` (those it lists, those of its ``<chain>`` and of the groups it
    includes), its chain's tip link where that is a link here, and the joints it lists by name."""
    joints: set[str | None] = set()
    listed: set[str | None] = set()
    tip = None
    todo, seen = [name], set()
    while todo:
        gname = todo.pop()
        if gname in seen:
            continue
        seen.add(gname)
        for g in srdf.findall("group"):
            if g.get("name") != gname:
                continue
            listed |= {j.get("name") for j in g.findall("joint")}
            joints |= listed
            for ch in g.findall("chain"):
                if ch.get("tip_link") in tree.links:
                    tip = tip or ch.get("tip_link")
                    joints |= {j.get("name") for j in _path(tree, ch.get("tip_link"))}
            todo += [sub.get("name") for sub in g.findall("group")]
    return joints, tip, listed


def _srdf_tip(tree: _Tree, srdf: ET.Element) -> str | None:
    """The arm's tip by an SRDF, or None where it names none that is a link here.

    The end effector's ``parent_link``, else the ``tip_link`` of the group whose chain has the most moving
    joints here, else the deepest link reached through the joints of the group with the most moving
    joints; then moved towards the root past the first moving joint that the arm's group does not hold,
    or that it holds only through its ``<chain>`` and that leads into a gripper's finger or jaw
    (:data:`GRIPPER_PART`): a jaw is not the arm's tip where the SRDF's chain runs to it but its list of
    joints stops before it."""
    moving = {j.get("name") for j in tree.parent_joint.values() if j.get("type") in _MOVING}
    ee = next((e for e in srdf.findall("end_effector") if e.get("parent_link") in tree.links), None)
    groups = [_group(srdf, g.get("name"), tree) for g in srdf.findall("group")]
    if ee is not None:
        tip = ee.get("parent_link")
        arm, _, listed = _group(srdf, ee.get("parent_group") or ee.get("group"), tree)
    elif any(g[1] is not None for g in groups):
        arm, tip, listed = max((g for g in groups if g[1] is not None), key=lambda g: len(g[0] & moving))
    else:
        arm, _, listed = max(groups, key=lambda g: len(g[0] & moving), default=(set(), None, set()))
        inside = [ln for ln in tree.links if all(j.get("name") in arm for j in _path(tree, ln))]
        tip = max(inside, key=lambda ln: (_moving_count(tree, ln), len(_path(tree, ln))), default=None)
        if tip is None or not arm & moving:
            return None
    for j in _path(tree, tip):
        name = j.get("name")
        if j.get("type") not in _MOVING or not arm & moving:
            continue
        if name not in arm or (name not in listed and GRIPPER_PART.search(str(_link_of(j, "child")))):
            return _link_of(j, "parent")
    return tip


def _path(tree: _Tree, tip: str | None) -> list[ET.Element]:
    """The joints from the root to ``tip``, in order."""
    out = []
    link = tip
    while link in tree.parent_joint:
        out.append(tree.parent_joint[link])
        link = _link_of(out[-1], "parent")
    return out[::-1]


def _check_chain_joint(j: ET.Element) -> None:
    """Refuse, by name, a joint on the chain to the tip that is not revolute, continuous or fixed."""
    jname, jtype = j.get("name"), j.get("type")
    mimic = j.find("mimic")
    if mimic is not None:
        raise URDFError(
            f"joint '{jname}' mimics '{mimic.get('joint')}': mimic joints on the chain to the tip are not supported"
        )
    if jtype == "prismatic":
        raise URDFError(
            f"joint '{jname}' is prismatic: prismatic joints on the chain to the tip are not supported "
            "(revolute, continuous, fixed; off the chain they are locked)"
        )
    if jtype not in (*_MOVING, "fixed"):
        raise URDFError(
            f"joint '{jname}': type {jtype!r} is not supported on the chain to the tip (revolute, continuous, fixed)"
        )


# -- frames and rigid merging ------------------------------------------------------------------------------
def _rpy_matrix(rpy) -> np.ndarray:
    """URDF rotation ``Rz(yaw) Ry(pitch) Rx(roll)`` for ``rpy`` [rad]."""
    r, p, y = rpy
    cr, sr, cp, sp_, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp_], [0.0, 1.0, 0.0], [-sp_, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return Rz @ Ry @ Rx


def _transform(xyz, rpy) -> np.ndarray:
    """Homogeneous transform (4, 4) of a URDF ``<origin>``: translation ``xyz`` [m], rotation ``rpy`` [rad]."""
    T = np.eye(4)
    T[:3, :3] = _rpy_matrix(rpy)
    T[:3, 3] = xyz
    return T


def _rpy_of(R: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] with ``Rz(yaw) Ry(pitch) Rx(roll) = R``; yaw 0 at gimbal lock, the roll
    then fitted to what is left, so that the angles reproduce ``R`` to round-off."""
    pitch = float(np.arctan2(-R[2, 0], np.hypot(R[0, 0], R[1, 0])))
    yaw = float(np.arctan2(R[1, 0], R[0, 0])) if np.hypot(R[0, 0], R[1, 0]) > 1e-12 else 0.0
    rest = (_rpy_matrix((0.0, pitch, yaw))).T @ R  # = Rx(roll)
    roll = float(np.arctan2(rest[2, 1], rest[1, 1]))
    return roll, pitch, yaw


def _joint_origin(j: ET.Element, T_before: np.ndarray) -> tuple[tuple, tuple]:
    """A chain joint's origin (xyz [m], rpy [rad]) in the previous moving link's frame, ``T_before`` being
    the fixed joints between them; the URDF's own numbers when there are none."""
    xyz, rpy = _origin(j, f"joint '{j.get('name')}'")
    if np.array_equal(T_before, np.eye(4)):
        return xyz, rpy
    T = T_before @ _transform(xyz, rpy)
    return tuple(float(v) for v in T[:3, 3]), _rpy_of(T[:3, :3])


def _merge(parts: list[tuple[np.ndarray, RigidLink]]) -> RigidLink:
    """One rigid body from ``parts`` (each a link with its frame in the body frame, (4, 4)): masses
    added, centre of mass the mass-weighted mean, inertias about it by the parallel-axis theorem [kg m^2]."""
    parts = [(T, ln) for T, ln in parts if ln.mass != 0.0 or any(ln.inertia)]
    if not parts:
        return RigidLink(0.0, (0.0, 0.0, 0.0), (0.0,) * 6)
    if len(parts) == 1 and np.array_equal(parts[0][0], np.eye(4)):
        return parts[0][1]  # the link alone: its own numbers
    masses = np.array([float(ln.mass) for _, ln in parts])  # type: ignore[arg-type]  # numbers, read here
    coms = [T[:3, :3] @ np.asarray(ln.com, float) + T[:3, 3] for T, ln in parts]
    mass = float(masses.sum())
    com = np.sum([m * c for m, c in zip(masses, coms, strict=True)], axis=0) / mass if mass > 0.0 else np.zeros(3)
    inertia = np.zeros((3, 3))
    for (T, ln), m, c in zip(parts, masses, coms, strict=True):
        i = ln.inertia
        I_c = np.array([[i[0], i[1], i[2]], [i[1], i[3], i[4]], [i[2], i[4], i[5]]], dtype=float)
        d = c - com
        inertia += T[:3, :3] @ I_c @ T[:3, :3].T + m * (d @ d * np.eye(3) - np.outer(d, d))
    return RigidLink(
        mass,
        tuple(float(v) for v in com),
        tuple(float(inertia[a, b]) for a, b in ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))),
    )


def _branch_parts(tree: _Tree, j: ET.Element, T_parent: np.ndarray, locked: list) -> list:
    """The links of the subtree under joint ``j`` (off the chain, locked at zero), each with its frame in
    the body frame (``T_parent``: the frame of ``j``'s parent link); the locked joints go to ``locked``."""
    if j.get("type") != "fixed":
        locked.append(j.get("name"))
    child = _link_of(j, "child")
    T = T_parent @ _transform(*_origin(j, f"joint '{j.get('name')}'"))
    out = [(T, _link(tree.links[child], child), child)]
    for k in tree.children.get(child, []):
        out += _branch_parts(tree, k, T, locked)
    return out


# -- per-joint data --------------------------------------------------------------------------------------
def _optional(el, attr: str, where: str, *, nonnegative: bool) -> float | None:
    if el is None or el.get(attr) is None:
        return None
    v = _floats(el.get(attr), 1, f"{where} {attr}")[0]
    if nonnegative and v < 0.0:
        raise URDFError(f"{where} {attr}: must be >= 0, got {v}")
    return v


def _joint_data(j: ET.Element) -> tuple[float, float, float | None, float | None, float | None, float | None]:
    """``(damping, friction, lower, upper, effort, velocity)`` of a chain joint (see :class:`UrdfChain`)."""
    jname = j.get("name")
    dyn, lim = j.find("dynamics"), j.find("limit")
    damping = _optional(dyn, "damping", f"joint '{jname}' dynamics", nonnegative=True) or 0.0
    friction = _optional(dyn, "friction", f"joint '{jname}' dynamics", nonnegative=True) or 0.0
    lower = upper = None
    if j.get("type") == "revolute":
        lower = _optional(lim, "lower", f"joint '{jname}' limit", nonnegative=False)
        upper = _optional(lim, "upper", f"joint '{jname}' limit", nonnegative=False)
        if lower is not None and upper is not None and lower > upper:
            raise URDFError(f"joint '{jname}' limit: lower {lower} is above upper {upper}")
    effort = _optional(lim, "effort", f"joint '{jname}' limit", nonnegative=True)
    velocity = _optional(lim, "velocity", f"joint '{jname}' limit", nonnegative=True)
    return damping, friction, lower, upper, effort, velocity


def _axis(j: ET.Element) -> tuple[float, float, float]:
    """A chain joint's unit axis in its own frame (URDF default: x)."""
    jname = j.get("name")
    axis_el = j.find("axis")
    axis = _floats(axis_el.get("xyz") if axis_el is not None else None, 3, f"joint '{jname}' axis", (1.0, 0.0, 0.0))
    norm = float(np.linalg.norm(axis))
    if norm == 0.0:
        raise URDFError(f"joint '{jname}' axis: must be non-zero")
    a = tuple(v / norm for v in axis)
    return a[0], a[1], a[2]


# -- the chain ---------------------------------------------------------------------------------------------
def _parse(path: str | Path, text: str | None) -> ET.Element:
    try:
        return ET.parse(path).getroot() if text is None else ET.fromstring(text)
    except (ET.ParseError, OSError) as exc:
        raise URDFError(f"{path}: cannot read as XML: {exc}") from None


def load_urdf(path: str | Path, text: str | None = None, tip: str | None = None) -> UrdfChain:
    """Read the chain from the root to ``tip`` of ``path`` (or of the document ``text``, ``path`` then only
    naming it); raises :class:`URDFError` naming what is wrong.

    Parameters
    ----------
    path
        The URDF file (or, with ``text``, its name for messages).
    text
        The URDF document itself, optional.
    tip
        The link whose frame origin is the tool point; default: the arm's end by the SRDF beside the file
        (:func:`srdf_of`; not for ``text``), else the end of the longest chain (see the module docstring;
        an error lists the candidates when several tie).  ``UrdfChain.tip_source`` says which.
    """
    root = _parse(path, text)
    tree = _tree(root)
    tip_source = "given"
    if tip is None:
        srdf = srdf_of(path) if text is None else None
        if srdf is not None:
            tip = _srdf_tip(tree, _parse(srdf, None))
            tip_source = f"the arm's end in {srdf.name}"
        if tip is None:
            tip, tip_source = _default_tip(tree), "the end of the longest chain"
    elif tip not in tree.links:
        raise URDFError(f"tip link '{tip}' is not a link of {Path(path).name}; links: {sorted(map(str, tree.links))}")
    path_joints = _path(tree, tip)
    for pj in path_joints:
        _check_chain_joint(pj)
    on_path = {_link_of(pj, "child") for pj in path_joints} | {tree.root}
    chain_j: list[RevoluteJoint] = []
    names: list[str | None] = []
    moving: list[str | None] = []
    data: list[tuple] = []
    bodies: list[list] = [[]]  # parts (frame in the body frame, link, name) of each body; bodies[0]: the world
    locked: list[str | None] = []
    link, T = tree.root, np.eye(4)  # the current link and its frame in the current body's frame
    steps: list[ET.Element | None] = [*path_joints, None]
    for j in steps:
        bodies[-1].append((T, _link(tree.links[link], link), link))
        for k in tree.children.get(link, []):
            if _link_of(k, "child") not in on_path:
                bodies[-1] += _branch_parts(tree, k, T, locked)
        if j is None:
            break
        child = _link_of(j, "child")
        if j.get("type") == "fixed":
            T = T @ _transform(*_origin(j, f"joint '{j.get('name')}'"))
        else:
            xyz, rpy = _joint_origin(j, T)
            chain_j.append(RevoluteJoint(xyz, rpy, _axis(j)))
            names.append(j.get("name"))
            moving.append(child)
            data.append(_joint_data(j))
            bodies.append([])
            T = np.eye(4)
        link = child
    if not chain_j:
        raise URDFError(f"{path}: the chain to the tip '{tip}' has no moving joint")
    chain_l = [_merge([(Tp, ln) for Tp, ln, _ in parts]) for parts in bodies[1:]]
    _check_moves_mass(chain_l, names, moving, tree.links)
    tool_xyz = (float(T[0, 3]), float(T[1, 3]), float(T[2, 3]))
    cols = list(zip(*data, strict=True))
    return UrdfChain(
        root.get("name", "robot"),
        tuple(chain_j),
        tuple(chain_l),
        tool_xyz,
        tuple(names),
        tuple(moving),
        tuple(
            n
            for n, ln in zip(moving, chain_l, strict=True)
            if tree.links[n].find("inertial") is None and ln.mass == 0.0 and not any(ln.inertia)
        ),
        tip=tip,
        tip_source=tip_source,
        merged=tuple(name for parts in bodies for _, _, name in parts[1:]),
        locked=tuple(locked),
        damping=tuple(cols[0]),
        friction=tuple(cols[1]),
        lower=tuple(cols[2]),
        upper=tuple(cols[3]),
        effort=tuple(cols[4]),
        velocity=tuple(cols[5]),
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
