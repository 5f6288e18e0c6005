"""Numeric model of one side of the teleoperator: a robot combined with its operator or environment.

:func:`side_model` derives the symbolic model once per configuration (cached in-process) and compiles
every quantity the plant and the controllers need into plain numeric functions.  Array conventions:
``q, qd`` have shape ``(n,)``; ``p`` is the vector of physical values in :attr:`SideModel.parameter_names`
order (robot parameters, then the active operator/environment terms, whose ``f*`` entries the
simulation refreshes with ``f*(t)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable

import numpy as np
import sympy as sp

from . import rehab, two_link
from .codegen import compile_function
from .regressor import (
    DynamicParameterization,
    KinematicParameterization,
    dynamic_parameterization,
    group_monomials,
    kinematic_parameterization,
)
from .symbolic import CombinedModel, Interaction, SymbolicArm, combine, time_derivative

__all__ = ["SideModel", "side_model", "ROBOTS", "PARAMETERIZATIONS"]

#: Built-in robots: name -> module with ``NAME``, ``PARAMETER_NAMES``, ``symbolic_arm(gravity)``,
#: ``paper_theta_d(arm, interaction)`` and ``initial_joints(x0, params, branch)``.
ROBOTS = {mod.NAME: mod for mod in (two_link, rehab)}

#: ``paper``: the vectors printed in the paper (Section 5); ``grouped``: derived automatically by
#: merging monomials whose regressor columns are proportional.
PARAMETERIZATIONS = ("paper", "grouped")


@dataclass(frozen=True)
class SideModel:
    """Compiled kernels of one combined model (11) or (12) and its parameterizations.

    Plant kernels use true values ``p``: ``h(q, p)`` (m,), ``J(q, p)`` (m, n), ``J_dot(q, qd, p)``,
    ``M(q, p)``, ``C(q, qd, p)`` (n, n), ``G(q, p)`` (n,) of the combined model, and ``M_q, C_q, G_q`` of the
    robot alone.  Controller kernels need no true value: ``Y_d(q, qd, qdr, qddr)`` (n, p_d),
    ``Y_M(q)`` (n, n, p_d) with ``M_hat[:, j] = Y_M[j] @ theta_hat_d``, ``Y_k(q, qd)`` (m, w),
    ``J_k(q, theta_k)`` and ``J_dot_k(q, qd, theta_k)`` (m, n) — the Jacobian at any kinematic estimate.
    """

    robot: str
    kind: str  # "operator" (master side) or "environment" (slave side)
    n: int
    m: int
    parameter_names: tuple[str, ...]
    theta_d_names: tuple[str, ...]
    theta_k_names: tuple[str, ...]
    force_index: tuple[int, ...]  # positions in p of f*_1..f*_m (-1 where that axis has no force)
    symbolic: CombinedModel = field(repr=False)
    dynamic: DynamicParameterization = field(repr=False)
    kinematic: KinematicParameterization = field(repr=False)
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
    h_k: Callable = field(repr=False)  # h_k(q, theta_k): the task map at a kinematic estimate
    theta_d: Callable = field(repr=False)  # theta_d(p) -> (p_d,)
    theta_k: Callable = field(repr=False)  # theta_k(p) -> (w,)

    @property
    def p_d(self) -> int:
        return len(self.theta_d_names)

    @property
    def w(self) -> int:
        return len(self.theta_k_names)

    def parameter_vector(self, values: dict[str, float]) -> np.ndarray:
        """``p`` from a mapping of parameter names to values; force entries may be omitted (0).

        Keys the model does not have are ignored, so one table can serve several models (scenario files
        reject unknown keys at load time).
        """
        forces = {self.parameter_names[i] for i in self.force_index if i >= 0}
        missing = [k for k in self.parameter_names if k not in values and k not in forces]
        if missing:
            raise KeyError(f"missing parameter values: {', '.join(missing)}")
        return np.array([float(values.get(k, 0.0)) for k in self.parameter_names])


def _interaction(kind: str, m: int, active: tuple[bool, bool, bool], force_axes: tuple[int, ...]) -> Interaction:
    return Interaction.make(
        kind, m, mass=active[0], damping=active[1], stiffness=active[2], force_axes=force_axes
    )


@lru_cache(maxsize=None)
def side_model(
    robot: str,
    kind: str,
    *,
    gravity: float = 0.0,
    active: tuple[bool, bool, bool] = (True, True, True),
    force_axes: tuple[int, ...] = (),
    parameterization: str = "paper",
) -> SideModel:
    """Derive and compile one side.

    Parameters
    ----------
    robot
        A name in :data:`ROBOTS`.
    kind
        ``"operator"`` for the master/operator model (11), ``"environment"`` for the slave (12).
    gravity
        [m/s^2]; 0 for a horizontal plane.
    active
        Which of the interaction mass, damping and stiffness terms are present (free motion: none).
    force_axes
        Task axes along which an exogenous force ``f*`` acts.
    parameterization
        ``"paper"`` or ``"grouped"`` (see :data:`PARAMETERIZATIONS`).
    """
    if robot not in ROBOTS:
        raise ValueError(f"robot must be one of {sorted(ROBOTS)}, got {robot!r}")
    if parameterization not in PARAMETERIZATIONS:
        raise ValueError(f"parameterization must be one of {PARAMETERIZATIONS}, got {parameterization!r}")
    mod = ROBOTS[robot]
    arm = mod.symbolic_arm(gravity)
    it = _interaction(kind, arm.m, active, force_axes)
    model = combine(arm, it)
    if parameterization == "paper":
        dyn = dynamic_parameterization(model, "paper", mod.paper_theta_d(arm, it))
    else:
        dyn = group_monomials(model)
    kin = kinematic_parameterization(arm)
    return _compile(robot, kind, arm, model, dyn, kin)


def _compile(robot, kind, arm: SymbolicArm, model: CombinedModel, dyn, kin) -> SideModel:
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
    return SideModel(
        robot=robot,
        kind=kind,
        n=arm.n,
        m=arm.m,
        parameter_names=tuple(str(p) for p in params),
        theta_d_names=tuple(str(t) for t in dyn.theta),
        theta_k_names=tuple(str(t) for t in kin.theta),
        force_index=f_index,
        symbolic=model,
        dynamic=dyn,
        kinematic=kin,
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
        h_k=cf("h_k", [a_q, a_tk], arm.h),
        theta_d=cf("theta_d", [a_p], sp.Matrix(dyn.theta)),
        theta_k=cf("theta_k", [a_p], sp.Matrix(kin.theta)),
    )


def symbolic_time_derivative(expr: sp.Matrix, side: SideModel) -> sp.Matrix:
    """``d/dt expr(q)`` along joint motion (used by tests and documentation)."""
    s = side.symbolic.arm.symbols
    return time_derivative(expr, s.q, s.qd)
