"""Linear parameterizations: the Slotine-Li regressor (Property 1) and the kinematic one (Property 3).

The dynamic regressor is obtained by expanding ``M qddr + C qdr + G`` of the *combined* model as a
polynomial in the physical parameters: each monomial that occurs (``l1*l2*m2``, ``l1*l2*b_h``, ...)
is one column of a "monomial regressor".  A parameter vector is then a list of expressions, each a
linear combination of monomials with constant coefficients (``l2**2*(m2 + m_h)``); the regressor for
it is derived, and verified, from the monomial regressor.  ``group_monomials`` builds such a vector
automatically by merging monomials whose columns are proportional.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import sympy as sp

from .symbolic import ArmSymbols, CombinedModel, SymbolicArm

__all__ = [
    "DynamicParameterization",
    "KinematicParameterization",
    "ParameterizationError",
    "monomial_regressor",
    "dynamic_parameterization",
    "group_monomials",
    "kinematic_parameterization",
]


class ParameterizationError(ValueError):
    """A parameter vector cannot represent the model it was asked to parameterize."""


@dataclass(frozen=True)
class DynamicParameterization:
    """``Y_d(q, qd, qdr, qddr) theta_d = M qddr + C qdr + G``."""

    name: str
    theta: tuple[sp.Expr, ...]  # each entry an expression in the physical parameters
    Y: sp.Matrix  # (n, p)


@dataclass(frozen=True)
class KinematicParameterization:
    """``Y_k(q, qd) theta_k = J qd``; ``J_basis[j] = dJ/dtheta_kj`` so that ``J = sum theta_kj J_j``."""

    theta: tuple[sp.Symbol, ...]
    Y: sp.Matrix  # (m, w)
    J_basis: tuple[sp.Matrix, ...]  # w matrices (m, n)
    J_dot_basis: tuple[sp.Matrix, ...]  # w matrices (m, n)


def _slotine_li_torque(model: CombinedModel, s: ArmSymbols) -> sp.Matrix:
    qdr, qddr = sp.Matrix(s.qdr), sp.Matrix(s.qddr)
    return (model.M * qddr + model.C * qdr + model.G).applyfunc(sp.expand)


def monomial_regressor(model: CombinedModel) -> tuple[tuple[sp.Expr, ...], sp.Matrix]:
    """Monomials of the physical parameters that occur in ``M qddr + C qdr + G`` and their columns."""
    s = model.arm.symbols
    tau = _slotine_li_torque(model, s)
    params = model.parameters
    pset = set(params)
    rows = []
    monomials: list[sp.Expr] = []
    for i in range(tau.shape[0]):
        # split every term of the expanded row into (coefficient, parameter monomial): linear in the
        # number of terms, where building a Poly over trigonometric coefficients is not
        terms: dict[sp.Expr, list] = {}
        for term in sp.Add.make_args(tau[i]):
            if term == 0:
                continue
            coeff, mono = term.as_independent(*pset, as_Add=False)
            if mono == 1:
                raise ParameterizationError(
                    f"row {i} of the model has a term that does not depend on any parameter: {coeff}"
                )
            terms.setdefault(mono, []).append(coeff)
        powers = {mono: tuple(sp.degree(mono, p) for p in params) for mono in terms}
        row = {}
        for mono in sorted(terms, key=lambda mo: powers[mo], reverse=True):  # Poly.terms() order
            coeff = sp.Add(*terms[mono])
            if coeff == 0:
                continue
            row[mono] = coeff
            if mono not in monomials:
                monomials.append(mono)
        rows.append(row)
    Y = sp.Matrix(len(rows), len(monomials), lambda i, j: rows[i].get(monomials[j], 0))
    return tuple(monomials), Y


def _random_samples(symbols, count: int, seed: int):
    rng = np.random.default_rng(seed)
    return [dict(zip(symbols, rng.uniform(-2.0, 2.0, len(symbols)), strict=True)) for _ in range(count)]


def _regressor_symbols(s: ArmSymbols):
    return (*s.q, *s.qd, *s.qdr, *s.qddr)


def dynamic_parameterization(model: CombinedModel, name: str, theta) -> DynamicParameterization:
    """Regressor for a given parameter vector ``theta`` (expressions in the physical parameters).

    Each entry of ``theta`` must be a linear combination of monomials with constant coefficients; the
    regressor ``Y`` must satisfy ``Y theta = M qddr + C qdr + G`` identically.  If it cannot (a monomial of
    the model is missing from ``theta``, or two monomials merged in one entry have columns that differ)
    a :class:`ParameterizationError` says which.
    """
    monomials, Y_mono = monomial_regressor(model)
    theta = tuple(sp.expand(sp.sympify(t)) for t in theta)
    params = model.parameters
    P = sp.zeros(len(theta), len(monomials))
    for r, expr in enumerate(theta):
        poly = sp.Poly(expr, *params)
        for powers, coeff in poly.terms():
            mono = sp.Mul(*(p**e for p, e in zip(params, powers, strict=True)))
            if not coeff.is_number:
                raise ParameterizationError(f"{name}: entry {r} ({expr}) has a non-constant coefficient")
            if mono not in monomials:
                raise ParameterizationError(
                    f"{name}: entry {r} ({expr}) contains {mono}, which does not occur in the model"
                )
            P[r, monomials.index(mono)] = coeff
    missing = [monomials[j] for j in range(len(monomials)) if all(P[r, j] == 0 for r in range(len(theta)))]
    if missing:
        raise ParameterizationError(
            f"{name}: the model depends on {', '.join(map(str, missing))}, which no entry of theta contains"
        )
    # Y P = Y_mono; P has full row rank for a sensible vector, so Y = Y_mono P^T (P P^T)^-1.
    PPt = P * P.T
    if PPt.det() == 0:
        raise ParameterizationError(f"{name}: the entries of theta are linearly dependent")
    Y = (Y_mono * P.T * PPt.inv()).applyfunc(sp.expand)
    residual = (Y * P - Y_mono).applyfunc(sp.expand)
    if residual != sp.zeros(*residual.shape):
        bad = [
            monomials[j] for j in range(len(monomials)) if any(residual[i, j] != 0 for i in range(residual.shape[0]))
        ]
        raise ParameterizationError(
            f"{name}: monomials {', '.join(map(str, bad))} are merged in one entry of theta but their "
            "regressor columns differ, so no regressor reproduces the model"
        )
    return DynamicParameterization(name=name, theta=theta, Y=Y)


def group_monomials(model: CombinedModel, name: str = "grouped") -> DynamicParameterization:
    """Merge monomials whose regressor columns are equal up to a constant factor.

    The result has one entry per group, ``sum_j c_j mono_j`` with the first monomial's column as the
    regressor column.  Proportionality is detected on random samples and then confirmed symbolically.
    """
    monomials, Y_mono = monomial_regressor(model)
    s = model.arm.symbols
    syms = _regressor_symbols(s)
    samples = _random_samples(syms, 6, seed=7)
    f = sp.lambdify(syms, Y_mono, "numpy")
    stack = np.vstack([np.asarray(f(*[smp[x] for x in syms]), dtype=float) for smp in samples])
    groups: list[list[tuple[int, sp.Expr]]] = []
    for j in range(len(monomials)):
        placed = False
        for g in groups:
            j0 = g[0][0]
            a, b = stack[:, j0], stack[:, j]
            ratio = float(a @ b / (a @ a))
            if np.allclose(b, ratio * a, rtol=1e-10, atol=1e-12):
                # the exact factor, from one entry where the first column is non-zero
                i0 = next(i for i in range(Y_mono.shape[0]) if sp.expand(Y_mono[i, j0]) != 0)
                c = sp.simplify(Y_mono[i0, j] / Y_mono[i0, j0])
                if not (c.free_symbols & set(syms)) and sp.expand(Y_mono[:, j] - c * Y_mono[:, j0]) == sp.zeros(
                    Y_mono.shape[0], 1
                ):
                    g.append((j, c))
                    placed = True
                    break
        if not placed:
            groups.append([(j, sp.Integer(1))])
    theta = [sp.factor(sum((c * monomials[j] for j, c in g), sp.Integer(0))) for g in groups]
    return dynamic_parameterization(model, name, theta)


def kinematic_parameterization(arm: SymbolicArm) -> KinematicParameterization:
    """``J qd = Y_k(q, qd) theta_k`` for ``theta_k = arm.kinematic_parameters`` (Property 3)."""
    theta = arm.kinematic_parameters
    qd = sp.Matrix(arm.symbols.qd)
    xd = (arm.J * qd).applyfunc(sp.expand)
    Y = xd.jacobian(sp.Matrix(theta)).applyfunc(sp.expand)
    linear = not (Y.free_symbols & set(theta))
    if not linear or (Y * sp.Matrix(theta) - xd).applyfunc(sp.expand) != sp.zeros(*xd.shape):
        raise ParameterizationError(
            f"{arm.name}: J qd is not linear in the kinematic parameters {', '.join(map(str, theta))}"
        )
    J_basis = tuple(arm.J.diff(t).applyfunc(sp.expand) for t in theta)
    J_dot_basis = tuple(arm.J_dot.diff(t).applyfunc(sp.expand) for t in theta)
    return KinematicParameterization(theta=theta, Y=Y, J_basis=J_basis, J_dot_basis=J_dot_basis)
