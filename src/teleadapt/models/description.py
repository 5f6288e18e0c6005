"""Robot descriptions: what a user writes (or loads) to get a teleadapt model.

A :class:`RobotDescription` says everything the model compiler needs and nothing it derives:

* the joint count ``n`` and task dimension ``m`` (``m <= n``),
* the physical parameters, each an *uncertain* value with a nominal (datasheet) value, a unit and a
  meaning (:class:`Parameter`),
* which quantities form the kinematic parameter vector ``theta_k`` — parameters, or *derived*
  quantities defined from them (Example 2's ``l0 cos q0``, Example 3's ``f beta1 l1 / (z - f)``), so that
  ``J qd`` is linear in ``theta_k`` (Property 3),
* how to derive the symbolic arm (a serial chain of rigid bodies, or custom SymPy code for mechanisms
  that are not plain chains, such as the rehabilitation robot, or task spaces that are not Cartesian,
  such as a camera's image),
* a canonical ``key`` text: two descriptions with the same key give the same model, which is what the
  on-disk kernel cache is keyed by.

Descriptions come from :func:`chain_description` (joints and links, URDF style or DH rows via
:func:`~teleadapt.models.chain.from_dh`), :func:`urdf_description` (a URDF file) or
:func:`module_description` (a built-in robot's datasheet module).  Every error is a
:class:`DescriptionError` that names the offending field.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import sympy as sp

from .chain import InertialLink, RevoluteJoint, RigidLink, chain_arm, link_values
from .plausibility import PLAUSIBLE_RANGES as PLAUSIBLE_RANGES  # re-exported: part of this API
from .plausibility import implausible
from .symbolic import SymbolicArm

__all__ = [
    "Parameter",
    "RobotDescription",
    "ChainData",
    "JointLimits",
    "JointFriction",
    "DescriptionError",
    "chain_description",
    "urdf_description",
    "module_description",
]


class DescriptionError(ValueError):
    """A robot description is incomplete or inconsistent; ``field`` names the offending entry."""

    def __init__(self, field: str, message: str):
        self.field = field
        super().__init__(f"{field}: {message}")


@dataclass(frozen=True)
class Parameter:
    """One uncertain physical value: its symbol name, nominal value, SI unit and meaning."""

    name: str
    nominal: float
    unit: str = ""
    meaning: str = ""

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise DescriptionError("parameters", f"a parameter name must be an identifier, got {self.name!r}")
        if self.nominal is None:
            raise DescriptionError(f"parameters.{self.name}", "an uncertain value needs a nominal value")
        try:
            v = float(self.nominal)
        except (TypeError, ValueError):
            raise DescriptionError(
                f"parameters.{self.name}", f"nominal value must be a number, got {self.nominal!r}"
            ) from None
        if not math.isfinite(v):
            raise DescriptionError(f"parameters.{self.name}", f"nominal value must be finite, got {self.nominal!r}")
        object.__setattr__(self, "nominal", v)

    @property
    def symbol(self) -> sp.Symbol:
        return sp.Symbol(self.name, real=True)


@dataclass(frozen=True)
class ChainData:
    """A serial chain of rigid bodies, for an independent engine (Pinocchio) to rebuild the robot.

    ``task_map(values) -> (S, offset)`` gives the task position as ``S @ tool_position + offset``
    (``S`` is (m, 3)), so that Jacobians can be compared too.
    """

    joints: tuple[RevoluteJoint, ...]
    links: tuple[RigidLink | InertialLink, ...]
    tool_xyz: tuple
    gravity_direction: tuple[float, ...]
    task_map: Callable[[dict], tuple[np.ndarray, np.ndarray]] = field(repr=False, compare=False)


@dataclass(frozen=True)
class JointLimits:
    """One joint's URDF ``<limit>``: ``lower`` / ``upper`` [rad], ``effort`` [N m], ``velocity`` [rad/s];
    None where the URDF gives none (``lower`` / ``upper`` of a ``continuous`` joint)."""

    lower: float | None = None
    upper: float | None = None
    effort: float | None = None
    velocity: float | None = None


@dataclass(frozen=True)
class JointFriction:
    """One joint's URDF ``<dynamics>``: viscous ``damping`` [N m s/rad] and Coulomb ``friction`` [N m]."""

    damping: float = 0.0
    friction: float = 0.0


@dataclass(frozen=True, eq=False)
class RobotDescription:
    """Everything the model compiler needs about one robot (see the module docstring).

    ``derived`` maps the names of derived quantities to SymPy expressions in the parameters;
    ``build(gravity)`` derives the :class:`~teleadapt.models.symbolic.SymbolicArm` for a gravitational
    acceleration [m/s^2] along ``gravity_direction``; ``ik(x0, values, branch)`` is an optional analytic
    inverse kinematics (otherwise damped Newton iterations start from ``home``: see
    :func:`teleadapt.models.model.initial_joints`).  ``joint_limits`` and ``joint_friction`` (one entry per
    joint, or empty) are what a URDF says of each joint: available to a plant, not part of the rigid-body
    model, nor of ``key``.
    """

    name: str
    n: int
    m: int
    parameters: tuple[Parameter, ...]
    kinematic: tuple[str, ...]
    build: Callable[[float], SymbolicArm] = field(repr=False)
    key: str = field(repr=False)
    derived: tuple[tuple[str, sp.Expr], ...] = ()
    task_labels: tuple[str, ...] = ()
    task_unit: str = "m"
    home: tuple[float, ...] = ()
    ik: Callable | None = field(default=None, repr=False)
    paper_theta_d: Callable | None = field(default=None, repr=False)
    printed_theta_d: dict | None = field(default=None, repr=False)
    chain: ChainData | None = field(default=None, repr=False)
    gravity_direction: tuple[float, ...] = ()
    summary: str = ""
    joint_limits: tuple[JointLimits, ...] = ()
    joint_friction: tuple[JointFriction, ...] = ()

    def __post_init__(self):
        if self.n < 1:
            raise DescriptionError("joints", f"{self.name}: a robot needs at least one joint, got {self.n}")
        if not 1 <= self.m <= self.n:
            raise DescriptionError(
                "task",
                f"{self.name}: the task dimension must lie in [1, n = {self.n}] "
                f"(the PEB law needs J to have full row rank), got {self.m}",
            )
        names = [p.name for p in self.parameters]
        dup = sorted({x for x in names if names.count(x) > 1})
        if dup:
            raise DescriptionError(f"parameters.{dup[0]}", "declared more than once")
        known = set(names) | {d for d, _ in self.derived}
        for k in self.kinematic:
            if k not in known:
                raise DescriptionError(
                    f"kinematic.{k}",
                    f"is neither a parameter nor a derived quantity of {self.name} (known: {sorted(known)})",
                )
        for d, expr in self.derived:
            missing = sorted(str(s) for s in sp.sympify(expr).free_symbols if str(s) not in names)
            if missing:
                raise DescriptionError(f"derived.{d}", f"uses {', '.join(missing)}, which have no nominal value")
        if not self.task_labels:
            object.__setattr__(self, "task_labels", tuple(f"x{i + 1}" for i in range(self.m)))
        if len(self.task_labels) != self.m:
            raise DescriptionError("task_labels", f"need {self.m} labels, got {len(self.task_labels)}")
        if not self.home:
            object.__setattr__(self, "home", tuple(0.3 for _ in range(self.n)))

    # identity: the key says what the model is
    def __hash__(self) -> int:
        return hash(self.key)

    def __eq__(self, other) -> bool:
        return isinstance(other, RobotDescription) and other.key == self.key

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @property
    def digest(self) -> str:
        return hashlib.sha256(self.key.encode()).hexdigest()[:16]

    def nominal(self) -> dict[str, float]:
        """Nominal (datasheet) values of every parameter."""
        return {p.name: p.nominal for p in self.parameters}

    def values(self, given: dict[str, float] | None = None) -> dict[str, float]:
        """Parameter values (``given`` overriding the nominal ones) and every derived quantity."""
        out = self.nominal()
        if given:
            unknown = sorted(set(given) - set(out))
            if unknown:
                raise DescriptionError(
                    f"parameters.{unknown[0]}", f"is not a parameter of {self.name}; known: {list(out)}"
                )
            out.update({k: float(v) for k, v in given.items()})
        env = {sp.Symbol(k, real=True): v for k, v in out.items()}
        for name, expr in self.derived:
            out[name] = float(sp.sympify(expr).subs(env))
        return out

    def theta_k_values(self, given: dict[str, float] | None = None) -> np.ndarray:
        """``theta_k`` at the given (or nominal) values."""
        v = self.values(given)
        return np.array([v[k] for k in self.kinematic])


# -- constructors -------------------------------------------------------------------------------------
def _check_symbols(exprs: dict[str, object], known: set[str]) -> None:
    for where, e in exprs.items():
        e = sp.sympify(e)
        missing = sorted(str(s) for s in e.free_symbols if str(s) not in known)
        if missing:
            raise DescriptionError(
                where,
                f"uncertain symbol {missing[0]!r} has no nominal value: declare Parameter({missing[0]!r}, nominal=...)",
            )


def _check_links(links, values: dict[str, float]) -> None:
    env = {sp.Symbol(k, real=True): v for k, v in values.items()}
    for i, ln in enumerate(links):
        mass = float(sp.sympify(ln.mass).subs(env))
        ixx, ixy, ixz, iyy, iyz, izz = (float(sp.sympify(v).subs(env)) for v in ln.inertia)
        if mass == 0.0 and not any((ixx, ixy, ixz, iyy, iyz, izz)):
            continue  # a massless link (e.g. between two joints of a wrist)
        if not mass > 0.0:
            raise DescriptionError(
                f"links[{i}].mass",
                f"must be > 0 at the nominal values (or the link entirely massless), got {mass:g} kg",
            )
        heavy = implausible(mass, "kg", lower=False)  # before the inertia: m c^2 would swamp it in round-off
        if heavy:
            raise DescriptionError(f"links[{i}].mass", f"{heavy} at the nominal values")
        I_com = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        if isinstance(ln, InertialLink):  # about the centre of mass, less the parallel-axis round-off
            ixx, ixy, ixz, iyy, iyz, izz = ln.to_rigid(values).inertia
            I_com = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
            I_com[np.abs(I_com) < 1e-12 * max(1.0, np.abs(I_com).max())] = 0.0
        if not np.any(I_com):
            continue  # a point mass
        eig = np.linalg.eigvalsh(I_com)
        if eig.min() <= 0.0:
            raise DescriptionError(
                f"links[{i}].inertia",
                "must be positive definite (or all zero for a point "
                f"mass) at the nominal values; eigenvalues "
                f"{np.round(eig, 12).tolist()} kg m^2",
            )


def _srepr(obj) -> str:
    return (
        sp.srepr(sp.sympify(obj))
        if not isinstance(obj, (tuple, list))
        else "(" + ",".join(_srepr(o) for o in obj) + ")"
    )


def chain_description(
    name: str,
    joints: Sequence[RevoluteJoint],
    links: Sequence[RigidLink | InertialLink],
    tool_xyz,
    parameters: Sequence[Parameter],
    kinematic: Sequence[str],
    *,
    task_axes=(0, 1, 2),
    gravity_direction=(0.0, 0.0, -1.0),
    task_labels=None,
    home=(),
    summary: str = "",
    paper_theta_d=None,
    printed_theta_d=None,
) -> RobotDescription:
    """A serial chain of rigid bodies whose task is (a subset of) the tool point's coordinates.

    Entries of ``joints``, ``links`` and ``tool_xyz`` may be numbers or SymPy symbols; every symbol must
    be one of ``parameters`` (an uncertain value with its nominal value).  ``kinematic`` lists
    ``theta_k``; the tool position is linear in joint-origin translations, so link lengths and offsets can
    be kinematic parameters, rotations cannot.
    """
    joints, links = tuple(joints), tuple(links)
    if not joints:
        raise DescriptionError("joints", f"{name}: a chain needs at least one joint (got a zero-length chain)")
    if len(links) != len(joints):
        raise DescriptionError("links", f"{name}: {len(joints)} joints but {len(links)} links; one link per joint")
    parameters = tuple(parameters)
    known = {p.name for p in parameters}
    exprs = {}
    for i, jt in enumerate(joints):
        for f, vals in (("xyz", jt.xyz), ("rpy", jt.rpy), ("axis", jt.axis)):
            exprs.update({f"joints[{i}].{f}[{k}]": v for k, v in enumerate(vals)})
    for i, ln in enumerate(links):
        exprs[f"links[{i}].mass"] = ln.mass
        first = ("first_moment", ln.first_moment) if isinstance(ln, InertialLink) else ("com", ln.com)
        exprs.update({f"links[{i}].{first[0]}[{k}]": v for k, v in enumerate(first[1])})
        exprs.update({f"links[{i}].inertia[{k}]": v for k, v in enumerate(ln.inertia)})
    exprs.update({f"tool_xyz[{k}]": v for k, v in enumerate(tool_xyz)})
    _check_symbols(exprs, known)
    for i, jt in enumerate(joints):
        for f in ("rpy", "axis"):
            if any(sp.sympify(v).free_symbols for v in getattr(jt, f)):
                raise DescriptionError(
                    f"joints[{i}].{f}",
                    "joint rotations must be numbers: a kinematic parameter enters J linearly only as a translation",
                )
    _check_links(links, {p.name: p.nominal for p in parameters})
    task_axes = tuple(task_axes)
    if not task_axes or any(a not in (0, 1, 2) for a in task_axes) or len(set(task_axes)) != len(task_axes):
        raise DescriptionError("task_axes", f"must be distinct entries of (0, 1, 2), got {task_axes}")
    g = tuple(float(v) for v in gravity_direction)
    syms = {p.name: p.symbol for p in parameters}
    sub = {sp.Symbol(k): s for k, s in syms.items()}  # symbols the user made without real=True

    def fix(v):
        return sp.sympify(v).xreplace(sub)

    joints_f = tuple(
        RevoluteJoint(tuple(map(fix, j.xyz)), tuple(map(fix, j.rpy)), tuple(map(fix, j.axis))) for j in joints
    )
    links_f = tuple(
        type(ln)(fix(ln.mass), tuple(map(fix, link_values(ln)[1:4])), tuple(map(fix, ln.inertia))) for ln in links
    )
    tool_f = tuple(map(fix, tool_xyz))
    key = "|".join(
        [
            "chain",
            name,
            _srepr([j.xyz + j.rpy + j.axis for j in joints_f]),
            _srepr([link_values(ln) for ln in links_f]),
            repr([type(ln).__name__ for ln in links_f]),
            _srepr(tool_f),
            repr([(p.name, p.nominal) for p in parameters]),
            repr(tuple(kinematic)),
            repr(task_axes),
            repr(g),
        ]
    )
    used = set().union(
        *(
            sp.sympify(e).free_symbols
            for e in [v for j in joints_f for v in j.xyz]
            + [v for ln in links_f for v in link_values(ln)]
            + list(tool_f)
        )
    )
    order = tuple(syms[p.name] for p in parameters if syms[p.name] in used)
    kin = tuple(syms[k] for k in kinematic)

    def build(gravity: float) -> SymbolicArm:
        gvec = tuple(sp.nsimplify(gravity) * sp.nsimplify(c) for c in g)
        return chain_arm(name, joints_f, links_f, tool_f, order, kin, gravity=gvec, task_axes=task_axes)

    def task_map(values):
        S = np.zeros((len(task_axes), 3))
        for r, a in enumerate(task_axes):
            S[r, a] = 1.0
        return S, np.zeros(len(task_axes))

    labels = task_labels or tuple("xyz"[a] for a in task_axes)
    return RobotDescription(
        name=name,
        n=len(joints),
        m=len(task_axes),
        parameters=parameters,
        kinematic=tuple(kinematic),
        build=build,
        key=key,
        task_labels=tuple(labels),
        home=tuple(home),
        paper_theta_d=paper_theta_d,
        printed_theta_d=printed_theta_d,
        chain=ChainData(joints_f, links_f, tool_f, g, task_map),
        gravity_direction=g,
        summary=summary,
    )


def _identifier(text: str) -> str:
    s = re.sub(r"\W", "_", text)
    return s if s and not s[0].isdigit() else f"_{s}"


#: Inertial values ``--uncertain`` accepts for a moving URDF link: mass [kg], first moments
#: ``m c`` [kg m] and the inertia about the joint-frame origin [kg m^2] (standard parameters).
URDF_FIELDS = ("mass", "mx", "my", "mz", "ixx", "ixy", "ixz", "iyy", "iyz", "izz")

#: Names ``uncertain`` accepts for groups of values: every link's ten inertial values, every non-zero joint
#: translation after the first joint (kinematic parameters inside the chain: a symbolic derivation, whose
#: cost grows steeply with the joint count), and the three coordinates of the tool offset.
UNCERTAIN_GROUPS = ("inertial", "translations", "tool")
#: The default: what users are unsure of (masses, centres of mass, inertias, payload; the tool held),
#: with the geometry of the drawing known — modelled numerically (:mod:`teleadapt.models.numeric_chain`).
UNCERTAIN_DEFAULT = ("inertial", "tool")


def urdf_description(
    path: str | Path,
    uncertain: Sequence[str] | None = None,
    *,
    gravity_direction=(0.0, 0.0, -1.0),
    task_axes: Sequence[int] | None = None,
    text: str | None = None,
    tip: str | None = None,
) -> RobotDescription:
    """A URDF serial chain, with chosen values made uncertain (nominal value: the URDF's).

    ``uncertain`` names values as ``<link>.<field>`` with a field of :data:`URDF_FIELDS` — the standard
    inertial parameters of a moving link in its joint frame (mass, first moments ``m c``, inertia about the
    frame origin), in which the dynamics is linear — and ``<joint>.x`` (``.y``, ``.z``) or ``tool.x`` ... —
    joint-origin translations and the tool offset, which become kinematic parameters.  A moving link is
    named by its URDF name (``forearm.mass``) or by its place in the chain, ``link1`` being the first
    moving link (``link2.mass``); a joint by its URDF name (``elbow.x``).  Either way the parameter is
    called ``link2_mass`` (``elbow_x``).  A name that could mean two values (a URDF link called
    ``link2`` that is not the second moving link) is refused, with the names that are not ambiguous.
    Groups of :data:`UNCERTAIN_GROUPS` may be named too: ``inertial`` (every link's ten values),
    ``translations`` (every non-zero joint translation after the first joint, as kinematic parameters)
    and ``tool`` (the tool offset's three coordinates, kinematic parameters).  ``None`` (the default) is
    :data:`UNCERTAIN_DEFAULT`, ``("inertial", "tool")``: the geometry known, so that the model is built
    numerically in milliseconds (:mod:`~teleadapt.models.numeric_chain`) where uncertain translations
    need a symbolic derivation that takes minutes at six joints.  Values not named stay the URDF's numbers;
    the dynamics must still be covered by uncertain values (a term no parameter multiplies is reported).
    ``task_axes`` picks tool coordinates (0, 1, 2 for x, y, z); the default is all three, which needs
    ``n >= 3``.  ``text``: the URDF document itself (``path`` then only names it).  ``tip``: the link whose
    origin is the tool point, the chain running from the root to it (default: see
    :func:`~teleadapt.models.urdf.load_urdf`); fixed joints are merged, branches off the chain locked at
    zero and merged into the chain link they hang from (the ``summary`` lists both).  Each joint's
    ``<limit>`` and ``<dynamics>`` become ``joint_limits`` and ``joint_friction``.
    """
    from .urdf import load_urdf

    ch = load_urdf(path, text, tip)
    link_names = [f"link{i + 1}" for i in range(len(ch.joints))]  # the moving links, in chain order
    own_names = list(ch.link_names) or link_names  # ... and as the URDF names them
    params: list[Parameter] = []
    kinematic: list[str] = []
    # every name --uncertain accepts -> the labels it may mean (the chain-order one names the parameter)
    names: dict[str, set[str]] = {}
    for lname, own in zip(link_names, own_names, strict=True):
        for f in URDF_FIELDS:
            for alias in (f"{lname}.{f}", f"{own}.{f}"):
                names.setdefault(alias, set()).add(f"{lname}.{f}")
    for jname in ch.joint_names:
        for c in "xyz":
            names.setdefault(f"{jname}.{c}", set()).add(f"joint:{jname}.{c}")
    for c in "xyz":
        names.setdefault(f"tool.{c}", set()).add(f"tool:tool.{c}")
    groups = {g for g in (UNCERTAIN_DEFAULT if uncertain is None else uncertain) if g in UNCERTAIN_GROUPS}
    requested = _uncertain_labels(
        [u for u in (uncertain or ()) if u not in UNCERTAIN_GROUPS],
        names,
        link_names,
        own_names,
        ch.joint_names,
        Path(path).name,
    )

    def maybe(label: str, value: float, unit: str, meaning: str, kin: bool, group: str):
        if not (group in groups or label in requested):
            return sp.Float(value) if value != int(value) else sp.Integer(int(value))
        sym = _identifier(label.split(":")[-1].replace(".", "_"))
        params.append(Parameter(sym, value, unit, meaning))
        if kin:
            kinematic.append(sym)
        return sp.Symbol(sym, real=True)

    joints, links = [], []
    for i, (jt, ln, jname) in enumerate(zip(ch.joints, ch.links, ch.joint_names, strict=True)):
        xyz = tuple(
            maybe(
                f"joint:{jname}.{c}",
                v,
                "m",
                f"origin of joint {jname} along {c}",
                True,
                "translations" if i > 0 and v != 0.0 else "",
            )
            for c, v in zip("xyz", jt.xyz, strict=True)
        )
        joints.append(RevoluteJoint(xyz, jt.rpy, jt.axis))
        lname, own = link_names[i], own_names[i]
        which = lname if own == lname else f"{own} ({lname})"
        vals = link_values(InertialLink.from_rigid(ln))
        units = ("kg",) + ("kg m",) * 3 + ("kg m^2",) * 6
        entries = [
            maybe(f"{lname}.{f}", float(v), u, f"{f} of link {which}", False, "inertial")
            for f, v, u in zip(URDF_FIELDS, vals, units, strict=True)
        ]
        links.append(InertialLink(entries[0], tuple(entries[1:4]), tuple(entries[4:])))
    tool = tuple(
        maybe(f"tool:tool.{c}", v, "m", f"tool offset along {c}", True, "tool")
        for c, v in zip("xyz", ch.tool_xyz, strict=True)
    )
    axes = (0, 1, 2) if task_axes is None else tuple(task_axes)
    if len(axes) > len(joints):
        raise DescriptionError(
            "task_axes",
            f"{Path(path).name} has {len(joints)} joints, fewer than the "
            f"{len(axes)} task axes {axes}; choose at most {len(joints)} "
            f"(e.g. --task-axes {'xyz'[: min(len(joints), 2)]})",
        )
    desc = chain_description(
        _identifier(ch.name),
        joints,
        links,
        tool,
        params,
        kinematic,
        gravity_direction=gravity_direction,
        task_axes=axes,
        summary=_urdf_summary(Path(path).name, ch),
    )
    return dataclasses.replace(
        desc,
        key=f"{desc.key}|tip={ch.tip!r}",
        joint_limits=tuple(JointLimits(*v) for v in zip(ch.lower, ch.upper, ch.effort, ch.velocity, strict=True)),
        joint_friction=tuple(JointFriction(*v) for v in zip(ch.damping, ch.friction, strict=True)),
    )


def _urdf_summary(file: str, ch) -> str:
    """One line on what was read of a URDF: joints, tip, merged and locked links, massless links."""
    out = f"URDF {file}: {len(ch.joints)} revolute joints to tip '{ch.tip}' ({ch.tip_source})"
    if ch.locked:
        out += "; joints off the chain locked at zero: " + ", ".join(map(str, ch.locked))
    if ch.merged:
        out += "; links merged rigidly into the chain link they are fixed or locked to (the root's: the world): "
        out += ", ".join(map(str, ch.merged))
    if ch.without_inertial:
        out += "; massless, with no <inertial> (as URDF and Pinocchio read them): " + ", ".join(
            str(n) for n in ch.without_inertial
        )
    return out


def _uncertain_labels(
    uncertain: Sequence[str], names: dict[str, set[str]], link_names, own_names, joint_names, file: str
) -> set[str]:
    """The labels of the ``uncertain`` names (see :func:`urdf_description`); a :class:`DescriptionError` for a
    name that is unknown or means two values, listing the valid names."""
    import difflib

    out: set[str] = set()
    for u in uncertain:
        labels = names.get(u)
        if labels is None:
            close = difflib.get_close_matches(u, list(names), n=3, cutoff=0.6)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            moving = ", ".join(
                own if own == ln else f"{own} or {ln}" for own, ln in zip(own_names, link_names, strict=True)
            )
            raise DescriptionError(
                f"uncertain.{u}",
                f"no such value in {file}{hint}; valid names are LINK.FIELD "
                f"with LINK a moving link ({moving}) and FIELD one of "
                f"{', '.join(URDF_FIELDS)}; JOINT.x|y|z with JOINT one of "
                f"{', '.join(joint_names)}; tool.x|y|z; e.g. "
                f"{own_names[0]}.mass, {joint_names[-1]}.x, tool.x",
            )
        if len(labels) > 1:
            what = []
            for label in sorted(labels):
                other = sorted(a for a, ls in names.items() if ls == {label})
                what.append(
                    _label_text(label, link_names, own_names)
                    + (f" (named unambiguously {' or '.join(other)})" if other else "")
                )
            raise DescriptionError(
                f"uncertain.{u}",
                f"means two values in {file}: {' and '.join(what)}: a name of "
                f"the URDF is also a chain-order name (link1..link"
                f"{len(link_names)}, tool)",
            )
        out |= labels
    return out


def _label_text(label: str, link_names, own_names) -> str:
    kind, _, rest = label.rpartition(":")
    name, value = rest.split(".")
    if kind == "joint":
        return f"the {value} origin of joint '{name}'"
    if kind == "tool":
        return f"the tool offset along {value}"
    i = link_names.index(name)
    return f"the {value} of moving link {i + 1} (the URDF's '{own_names[i]}')"


def module_description(
    module,
    *,
    n: int,
    m: int,
    parameters: Sequence[Parameter],
    kinematic: Sequence[str],
    build: Callable[[float], SymbolicArm],
    **kw,
) -> RobotDescription:
    """A built-in robot written as a datasheet module; the module's source text is its key."""
    source = inspect.getsource(module)
    return RobotDescription(
        name=module.NAME,
        n=n,
        m=m,
        parameters=tuple(parameters),
        kinematic=tuple(kinematic),
        build=build,
        key=f"module|{module.__name__}|{source}",
        **kw,
    )
