"""Numeric model of one side of the teleoperator: a robot combined with its operator or environment.

:func:`side_model` derives the symbolic model once per configuration (cached in-process) and compiles
every quantity the plant and the controllers need into plain numeric functions.  Array conventions:
``q, qd`` have shape ``(n,)``; ``p`` is the vector of physical values in :attr:`SideModel.parameter_names`
order (robot parameters, then the active operator/environment terms, whose ``f*`` entries the
simulation refreshes with ``f*(t)``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache, lru_cache

import numpy as np
import sympy as sp

from ..options import PARAMETERIZATIONS  # re-exported: the names live in teleadapt.options
from . import cache as kernel_cache
from .catalog import ROBOTS  # the built-in robots (lazy): name -> RobotDescription
from .chain import link_values
from .codegen import compile_function, load_kernel
from .description import RobotDescription
from .kernel import Kernel
from .numeric_chain import kernel_function, kernel_shapes, numeric_chain_arrays, numeric_chain_reason
from .regressor import (
    DynamicParameterization,
    KinematicParameterization,
    ParameterizationError,
    dynamic_parameterization,
    group_monomials,
    kinematic_parameterization,
)
from .symbolic import CombinedModel, Interaction, SymbolicArm, combine, time_derivative

__all__ = [
    "SideModel",
    "side_model",
    "ROBOTS",
    "PARAMETERIZATIONS",
    "resolve_robot",
    "default_parameterization",
    "initial_joints",
    "numeric_inverse_kinematics",
    "UncertainSelectionError",
]


_KERNELS = (
    "h",
    "J",
    "J_dot",
    "M",
    "C",
    "G",
    "M_q",
    "C_q",
    "G_q",
    "Y_d",
    "Y_M",
    "Y_k",
    "J_k",
    "J_dot_k",
    "dJ_k",
    "h_k",
    "theta_d",
    "theta_k",
)


def resolve_robot(robot: str | RobotDescription) -> RobotDescription:
    """A description from a built-in robot name (or the description itself)."""
    if isinstance(robot, RobotDescription):
        return robot
    if robot not in ROBOTS:
        raise ValueError(f"robot must be one of {sorted(ROBOTS)}, got {robot!r}")
    return ROBOTS[robot]


def default_parameterization(robot: str | RobotDescription) -> str:
    """``paper`` where the paper prints a parameter vector for the robot, else ``base``."""
    return "paper" if resolve_robot(robot).paper_theta_d is not None else "base"


@dataclass(frozen=True)
class SideModel:
    """Compiled kernels of one combined model (11) or (12) and its parameterizations.

    Plant kernels use true values ``p``: ``h(q, p)`` (m,), ``J(q, p)`` (m, n), ``J_dot(q, qd, p)``,
    ``M(q, p)``, ``C(q, qd, p)`` (n, n), ``G(q, p)`` (n,) of the combined model, and ``M_q, C_q, G_q`` of the
    robot alone.  Controller kernels need no true value: ``Y_d(q, qd, qdr, qddr)`` (n, p_d),
    ``Y_M(q)`` (n, n, p_d) with ``M_hat[:, j] = Y_M[j] @ theta_hat_d``, ``Y_k(q, qd)`` (m, w),
    ``J_k(q, theta_k)`` and ``J_dot_k(q, qd, theta_k)`` (m, n) — the Jacobian at any kinematic estimate.

    The symbolic model (``symbolic``, ``dynamic``, ``kinematic``) is derived on first access only: a model
    loaded from the kernel cache (``from_cache``) runs without SymPy work.
    """

    robot: str
    kind: str  # "operator" (master side) or "environment" (slave side)
    n: int
    m: int
    parameter_names: tuple[str, ...]
    theta_d_names: tuple[str, ...]
    theta_k_names: tuple[str, ...]
    force_index: tuple[int, ...]  # positions in p of f*_1..f*_m (-1 where that axis has no force)
    h: Callable = field(repr=False)
    J: Callable = field(repr=False)
    J_dot: Callable = field(repr=False)
    M: Callable = field(repr=False)
    C: Callable = field(repr=False)
    G: Callable = field(repr=False)
    M_q: Callable = field(repr=False)
    C_q: Callable = field(repr=False)
    G_q: Callable = field(repr=False)
    Y_d: Callable = field(repr=False)
    Y_M: Callable = field(repr=False)
    Y_k: Callable = field(repr=False)
    J_k: Callable = field(repr=False)
    J_dot_k: Callable = field(repr=False)
    dJ_k: Callable = field(repr=False)  # dJ_k(q, v) = sum_j v_j dJ/dtheta_kj: J's change for a change v of theta_k
    h_k: Callable = field(repr=False)  # h_k(q, theta_k): the task map at a kinematic estimate
    theta_d: Callable = field(repr=False)  # theta_d(p) -> (p_d,)
    theta_k: Callable = field(repr=False)  # theta_k(p) -> (w,)
    derived: tuple[tuple[str, str], ...] = ()  # parameters defined from others: (name, expression)
    derivation: Callable | None = field(default=None, repr=False, compare=False)  # () -> (model, dyn, kin)
    from_cache: bool = False
    build_seconds: float = 0.0  # derivation + code generation, or cache load [s]
    method: str = "symbolic"  # "symbolic" (SymPy, generated code) or "rnea" (teleadapt.models.numeric_chain)
    chain_arrays: object = field(default=None, repr=False, compare=False)  # the rnea model's ChainArrays

    interaction_names: tuple[str, ...] = ()  # the operator's or environment's terms in p (m_h, b_h, ...)

    @property
    def is_free(self) -> bool:
        """True when no operator or environment term is modelled (free motion)."""
        return not self.interaction_names

    def _derivation(self) -> tuple:
        if self.method == "rnea":
            raise TypeError(f"{self.robot}: no symbolic model: it was built numerically (recursive Newton-Euler)")
        if self.derivation is None:
            raise TypeError("'NoneType' object is not callable")  # as calling the missing derivation would
        return self.derivation()

    @property
    def symbolic(self) -> CombinedModel:
        return self._derivation()[0]

    @property
    def dynamic(self) -> DynamicParameterization:
        return self._derivation()[1]

    @property
    def kinematic(self) -> KinematicParameterization:
        return self._derivation()[2]

    @property
    def p_d(self) -> int:
        return len(self.theta_d_names)

    @property
    def w(self) -> int:
        return len(self.theta_k_names)

    def parameter_vector(self, values: dict[str, float]) -> np.ndarray:
        """``p`` from a mapping of parameter names to values; force entries may be omitted (0).

        Derived parameters (Example 2's ``l0c = l0 cos q0``) are computed from the others when absent.
        Keys the model does not have are ignored, so one table can serve several models (scenario files
        reject unknown keys at load time).
        """
        values = dict(values)
        for name, expr in self.derived:
            if name not in values:
                e = sp.sympify(expr)
                need = {str(x) for x in e.free_symbols}
                if need <= set(values):
                    values[name] = float(e.subs({x: values[str(x)] for x in e.free_symbols}))
        forces = {self.parameter_names[i] for i in self.force_index if i >= 0}
        missing = [k for k in self.parameter_names if k not in values and k not in forces]
        if missing:
            raise KeyError(f"missing parameter values: {', '.join(missing)}")
        return np.array([float(values.get(k, 0.0)) for k in self.parameter_names])

    def cache_entry(self) -> dict:
        """What the kernel cache stores: names and the generated kernels' records (:meth:`Kernel.to_json`)."""
        return {
            "robot": self.robot,
            "kind": self.kind,
            "n": self.n,
            "m": self.m,
            "parameter_names": list(self.parameter_names),
            "theta_d_names": list(self.theta_d_names),
            "theta_k_names": list(self.theta_k_names),
            "force_index": list(self.force_index),
            "derived": [list(d) for d in self.derived],
            "interaction_names": list(self.interaction_names),
            "kernels": {k: getattr(self, k).kernel.to_json() for k in _KERNELS},
        }

    @classmethod
    def from_cache_entry(cls, entry: dict, derivation: Callable, t0: float) -> SideModel:
        records = entry["kernels"]
        if not isinstance(records, dict):
            raise TypeError(f"kernel cache: 'kernels' must be a dict, got {type(records).__name__}")
        kernels = {}
        for k, record in records.items():
            kernel = Kernel.from_json(record)
            if kernel.name != k:
                raise ValueError(f"kernel cache: the record stored as {k!r} is named {kernel.name!r}")
            kernels[k] = load_kernel(kernel)
        return cls(
            robot=entry["robot"],
            kind=entry["kind"],
            n=entry["n"],
            m=entry["m"],
            parameter_names=tuple(entry["parameter_names"]),
            theta_d_names=tuple(entry["theta_d_names"]),
            theta_k_names=tuple(entry["theta_k_names"]),
            force_index=tuple(entry["force_index"]),
            derived=tuple(tuple(d) for d in entry["derived"]),
            interaction_names=tuple(entry["interaction_names"]),
            derivation=derivation,
            from_cache=True,
            build_seconds=time.perf_counter() - t0,
            **kernels,
        )


def _interaction(
    kind: str, m: int, active: tuple[bool, bool, bool], force_axes: tuple[int, ...], axes: tuple[int, ...] | None = None
) -> Interaction:
    return Interaction.make(
        kind, m, mass=active[0], damping=active[1], stiffness=active[2], force_axes=force_axes, axes=axes
    )


def side_model(
    robot: str | RobotDescription,
    kind: str,
    *,
    gravity: float = 0.0,
    active: tuple[bool, bool, bool] = (True, True, True),
    force_axes: tuple[int, ...] = (),
    parameterization: str | None = None,
    impedance_axes: tuple[int, ...] | None = None,
) -> SideModel:
    """Derive and compile one side (cached in-process, and on disk by :mod:`teleadapt.models.cache`).

    Parameters
    ----------
    robot
        A name in :data:`ROBOTS`, or a :class:`~teleadapt.models.description.RobotDescription`.
    kind
        ``"operator"`` for the master/operator model (11), ``"environment"`` for the slave (12).
    gravity
        [m/s^2] along the robot's gravity direction; 0 for a horizontal plane.
    active
        Which of the interaction mass, damping and stiffness terms are present (free motion: none).
    force_axes
        Task axes along which an exogenous force ``f*`` acts.
    parameterization
        One of :data:`PARAMETERIZATIONS`; None: :func:`default_parameterization`.
    impedance_axes
        Task rows along which the mass, damping and stiffness act (``M_i = m S``, ...); None or every row:
        all of them, the paper's isotropic ``M_i = m I``.
    """
    desc = resolve_robot(robot)
    if parameterization is None:
        parameterization = default_parameterization(desc)
    axes = _impedance_rows(impedance_axes, desc.m)
    return _side_model(
        desc, kind, float(gravity), tuple(bool(a) for a in active), tuple(force_axes), parameterization, axes
    )


def _impedance_rows(axes, m: int) -> tuple[int, ...] | None:
    """``axes`` as sorted distinct task rows; None when it selects every row (``S = I``)."""
    if axes is None:
        return None
    rows = tuple(sorted({int(a) for a in axes}))
    if not rows or any(not 0 <= a < m for a in rows):
        raise ValueError(f"impedance_axes must be a non-empty subset of the task rows 0..{m - 1}, got {tuple(axes)}")
    return None if len(rows) == m else rows


@cache
def _side_model(
    desc: RobotDescription, kind: str, gravity: float, active, force_axes, parameterization, axes=None
) -> SideModel:
    if parameterization not in PARAMETERIZATIONS:
        raise ValueError(f"parameterization must be one of {PARAMETERIZATIONS}, got {parameterization!r}")
    if parameterization == "paper" and desc.paper_theta_d is None:
        raise ValueError(
            f"{desc.name}: the paper prints no parameter vector for this robot; "
            "use parameterization 'base' or 'grouped'"
        )
    if parameterization == "paper" and axes is not None:
        raise ParameterizationError(
            f"{desc.name}: the paper's parameter vector assumes an isotropic {kind} (M = m I, B = b I, K = k I); "
            f"with the impedance along task rows {list(axes)} only, use parameterization 'grouped' or 'base'"
        )
    if parameterization == "base" and numeric_chain_reason(desc) is None:
        return _numeric_side(desc, kind, gravity, active, force_axes, axes)
    config: tuple = (kind, gravity, active, force_axes, parameterization)
    if axes is not None:  # only then: the isotropic models keep their cache keys
        config = (*config, ("impedance_axes", axes))
    derivation = lru_cache(maxsize=1)(lambda: _derive(desc, *config)[1:])
    key = kernel_cache.entry_key(desc.key, config)
    t0 = time.perf_counter()
    entry = kernel_cache.load(key)
    if entry is not None:
        try:
            return SideModel.from_cache_entry(entry, derivation, t0)
        except (KeyError, TypeError, SyntaxError, ValueError):
            pass  # a corrupt entry: derive again and overwrite it
    arm, model, dyn, kin = _derive(desc, *config)
    side = _compile(desc.name, kind, arm, model, dyn, kin, derived=desc.derived, seconds=time.perf_counter() - t0)
    kernel_cache.store(key, side.cache_entry())
    return side


def _numeric_side(desc: RobotDescription, kind: str, gravity: float, active, force_axes, axes=None) -> SideModel:
    """A chain with known geometry by recursive Newton-Euler (:mod:`teleadapt.models.numeric_chain`)."""
    t0 = time.perf_counter()
    it = _interaction(kind, desc.m, active, force_axes, axes)
    ch = desc.chain
    assert ch is not None
    used = {str(v) for ln in ch.links for v in link_values(ln)} | {str(v) for v in ch.tool_xyz}
    robot_names = tuple(k for k in desc.parameter_names if k in used)
    names = robot_names + tuple(str(p) for p in it.parameters)
    arrays, theta_d_names = numeric_chain_arrays(desc, names, it, gravity)
    theta_k_names = tuple(k for k in desc.kinematic if k in used)
    shapes = kernel_shapes(desc.n, desc.m, len(theta_d_names), len(theta_k_names))
    kernels = {k: kernel_function(k, shapes[k], arrays) for k in _KERNELS}
    f_index = tuple(names.index(str(f)) if isinstance(f, sp.Symbol) else -1 for f in it.f_star)
    return SideModel(
        robot=desc.name,
        kind=kind,
        n=desc.n,
        m=desc.m,
        parameter_names=names,
        theta_d_names=theta_d_names,
        theta_k_names=theta_k_names,
        force_index=f_index,
        interaction_names=tuple(str(p) for p in it.parameters),
        method="rnea",
        chain_arrays=arrays,
        build_seconds=time.perf_counter() - t0,
        **kernels,
    )


class UncertainSelectionError(ParameterizationError):
    """A chain's choice of uncertain values leaves a part of its model that no parameter carries (its
    message says which choice works)."""


def _selection_hint(desc: RobotDescription, exc: ParameterizationError) -> str:
    """``exc`` of a chain robot's derivation, with why its uncertain values cannot work and what does."""
    chosen = ", ".join(desc.parameter_names) or "none"
    works = (
        "make every inertial value uncertain, the group inertial (part of the default), e.g. --uncertain "
        'inertial tool.x (uncertain = ["inertial", "tool.x"] in a scenario)'
    )
    if "not linear in the kinematic parameters" in str(exc):
        return (
            f"{desc.name}: with the uncertain values {chosen}, {exc.args[0].split(': ', 1)[-1]}: with the joint "
            "translations known, J qd has a known part J_0 qd beside Y_k theta_k, which only the numeric model "
            f"takes, and it needs every inertial value uncertain ({numeric_chain_reason(desc)}); {works}, or make "
            "the translations uncertain too (the group translations)"
        )
    return (
        f"{desc.name}: with the uncertain values {chosen}, {exc}, i.e. the values not declared uncertain leave a "
        "known part in M qddr + C qdr + G, and the adaptive law needs all of it to be Y_d theta_d "
        f"({numeric_chain_reason(desc) or 'a value it depends on is known'}); {works}"
    )


def _derive(desc: RobotDescription, kind, gravity, active, force_axes, parameterization, axes_entry=None):
    try:
        return _derivation(desc, kind, gravity, active, force_axes, parameterization, axes_entry)
    except ParameterizationError as exc:
        if desc.chain is None or not any(m in str(exc) for m in _SELECTION_MESSAGES):  # not the choice's fault
            raise
        raise UncertainSelectionError(_selection_hint(desc, exc)) from None


#: What :mod:`.regressor` says when a chain's uncertain values leave a known part of ``Y_d`` or ``Y_k``.
_SELECTION_MESSAGES = ("does not depend on any parameter", "not linear in the kinematic parameters")


def _derivation(desc: RobotDescription, kind, gravity, active, force_axes, parameterization, axes_entry=None):
    from .base import base_parameters

    arm = desc.build(gravity)
    axes = None if axes_entry is None else axes_entry[1]
    it = _interaction(kind, arm.m, active, force_axes, axes)
    model = combine(arm, it)
    if parameterization == "paper":
        assert desc.paper_theta_d is not None  # side_model checks it before deriving
        dyn = dynamic_parameterization(model, "paper", desc.paper_theta_d(arm, it))
    elif parameterization == "grouped":
        dyn = group_monomials(model)
    else:
        dyn = base_parameters(model)
    return arm, model, dyn, kinematic_parameterization(arm)


def _compile(
    robot,
    kind,
    arm: SymbolicArm,
    model: CombinedModel,
    dyn,
    kin,
    *,
    derived=(),
    derivation=None,
    seconds: float | None = None,
) -> SideModel:
    t0 = time.perf_counter()
    s = arm.symbols
    params = model.parameters
    a_q, a_qd = ("q", s.q), ("qd", s.qd)
    a_p = ("p", params)
    a_qdr, a_qddr = ("qdr", s.qdr), ("qddr", s.qddr)
    a_tk = ("theta_k", kin.theta)
    extra = arm.h.free_symbols - set(s.q) - set(kin.theta)
    if extra:
        raise ValueError(f"{robot}: h depends on {extra}, which are not kinematic parameters")
    Y_M = [dyn.Y.diff(qdd).applyfunc(sp.expand) for qdd in s.qddr]
    f_index = tuple(params.index(f) if isinstance(f, sp.Symbol) else -1 for f in model.interaction.f_star)
    cf = compile_function
    names = {str(p) for p in params}
    return SideModel(
        robot=robot,
        kind=kind,
        n=arm.n,
        m=arm.m,
        parameter_names=tuple(str(p) for p in params),
        theta_d_names=tuple(str(t) for t in dyn.theta),
        theta_k_names=tuple(str(t) for t in kin.theta),
        force_index=f_index,
        h=cf("h", [a_q, a_p], arm.h),
        J=cf("J", [a_q, a_p], arm.J),
        J_dot=cf("J_dot", [a_q, a_qd, a_p], arm.J_dot),
        M=cf("M", [a_q, a_p], model.M),
        C=cf("C", [a_q, a_qd, a_p], model.C),
        G=cf("G", [a_q, a_p], model.G),
        M_q=cf("M_q", [a_q, a_p], arm.M),
        C_q=cf("C_q", [a_q, a_qd, a_p], arm.C),
        G_q=cf("G_q", [a_q, a_p], arm.G),
        Y_d=cf("Y_d", [a_q, a_qd, a_qdr, a_qddr], dyn.Y),
        Y_M=cf("Y_M", [a_q], Y_M),
        Y_k=cf("Y_k", [a_q, a_qd], kin.Y),
        J_k=cf("J_k", [a_q, a_tk], arm.J),
        J_dot_k=cf("J_dot_k", [a_q, a_qd, a_tk], arm.J_dot),
        dJ_k=cf("dJ_k", [a_q, a_tk], arm.J),  # J is linear in theta_k (kinematic_parameterization checks it)
        h_k=cf("h_k", [a_q, a_tk], arm.h),
        theta_d=cf("theta_d", [a_p], sp.Matrix(dyn.theta)),
        theta_k=cf("theta_k", [a_p], sp.Matrix(kin.theta)),
        derived=tuple((n_, str(e)) for n_, e in derived if n_ in names),
        interaction_names=tuple(str(p) for p in model.interaction.parameters),
        derivation=derivation or (lambda: (model, dyn, kin)),
        build_seconds=(seconds or 0.0) + time.perf_counter() - t0,
    )


# -- inverse kinematics (needs the compiled task map, so it lives here, not in description.py) ---------
def initial_joints(robot: str | RobotDescription, x0, values: dict, branch: str = "positive") -> tuple[float, ...]:
    """Joint angles [rad] that put the task point at ``x0`` with the true parameter ``values``.

    The robot's own closed-form inverse kinematics (``RobotDescription.ik``) where it has one, else
    :func:`numeric_inverse_kinematics`.  ``x0`` is in task coordinates (m, or px for an image space);
    ``branch`` picks the elbow (``"positive"`` or ``"negative"``).
    """
    desc = resolve_robot(robot)
    if desc.ik is not None:
        return tuple(desc.ik(x0, values, branch))
    return numeric_inverse_kinematics(desc, x0, values, branch)


def numeric_inverse_kinematics(
    desc: RobotDescription,
    x0,
    values: dict,
    branch: str = "positive",
    *,
    seed=None,
    tol: float = 1e-12,
    iterations: int = 200,
) -> tuple[float, ...]:
    """Damped Newton iterations on ``h(q) = x0`` from ``seed`` [rad], default ``desc.home``
    (``branch="negative"`` negates the home posture: the other elbow of most arms).

    For a redundant robot the answer is the solution nearest the start in the least-squares sense of
    the steps.  Raises ``ValueError`` (naming ``x0``) when no solution is found: out of reach, or too far
    from the start for the iteration to converge.
    """
    if branch not in ("positive", "negative"):
        raise ValueError(f"branch must be 'positive' or 'negative', got {branch!r}")
    x0 = np.asarray(x0, float)
    if x0.shape != (desc.m,) or not np.all(np.isfinite(x0)):
        raise ValueError(f"x0 must be {desc.m} finite numbers, got {x0.tolist()}")
    mdl = side_model(desc, "environment", active=(False, False, False))
    p = mdl.parameter_vector(desc.values({k: v for k, v in values.items() if k in desc.parameter_names}))
    if seed is None:
        q = np.array(desc.home, float) * (1.0 if branch == "positive" else -1.0)
    else:
        q = np.array(seed, float)
        if q.shape != (desc.n,) or not np.all(np.isfinite(q)):
            raise ValueError(f"the seed must be {desc.n} finite joint angles [rad], got {q.tolist()}")
    start = q.copy()
    for _ in range(iterations):
        e = x0 - mdl.h(q, p)
        if np.linalg.norm(e) <= tol * max(1.0, float(np.linalg.norm(x0))):
            return tuple(float(v) for v in q)
        J = mdl.J(q, p)
        lam2 = 1e-6 * max(1.0, float(np.trace(J @ J.T)))
        q = q + J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(desc.m), e)
    origin = "the home posture" if seed is None else "the seed"
    raise ValueError(
        f"x0 = {x0.tolist()} is not reachable from {origin} {np.round(start, 6).tolist()} of {desc.name} "
        f"(inverse kinematics did not converge; residual {np.linalg.norm(e):.3g}): a point out of reach, or "
        "one the iteration cannot find from there (try another elbow or an ik_seed)"
    )


def symbolic_time_derivative(expr: sp.Matrix, side: SideModel) -> sp.Matrix:
    """``d/dt expr(q)`` along joint motion (used by tests and documentation)."""
    s = side.symbolic.arm.symbols
    return time_derivative(expr, s.q, s.qd)
