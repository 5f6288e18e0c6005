"""Base (identifiable) parameters: a minimal dynamic parameter vector with a full-rank regressor.

The monomial regressor ``Y_mono`` of :func:`~teleadapt.models.regressor.monomial_regressor` has one
column per monomial of the physical parameters (``l1*l2*m2``, ``b_h*l2**2``, ...).  Its columns are
often linearly dependent as functions of ``(q, qd, qdr, qddr)``: two point masses at the same place
give equal columns, and less obvious sums of columns cancel as well.  An adaptive law estimates a
vector whose regressor columns are dependent only up to a null space it can never identify, and
``Y^T Y`` stays singular however rich the motion; a *base* parameter set removes that null space.

Method (numerical rank, symbolic result):

1. evaluate ``Y_mono`` at seeded random states, ``q`` uniform in [-pi, pi] rad and ``qd, qdr, qddr``
   uniform in [-2, 2] (rad/s, rad/s^2), with at least three stacked rows per column;
2. scale every column to unit norm and walk through the columns in the monomials' order, keeping a
   column when its residual after projection onto the kept ones (Gram-Schmidt, orthogonalized twice)
   exceeds :data:`RANK_TOLERANCE`;
3. write every dropped column as ``Y_mono[:, dep] = Y_mono[:, kept] @ R[:, dep]`` (least squares, the
   residual must vanish), rationalize the entries of ``R`` that are close to a fraction with a small
   denominator (symbolic robots) and keep the others as floats (floating-point geometry, e.g. a URDF);
4. ``Y_base = Y_mono[:, kept]`` (the symbolic columns, nothing inverted) and
   ``theta_base_i = monomial_kept_i + sum_dep R[i, dep] * monomial_dep``, so that
   ``Y_base theta_base = Y_mono theta_mono`` identically;
5. check that identity numerically on fresh random states and random positive parameter values and,
   when every coefficient is rational and the model is small, symbolically.

Which monomial of a dependent set represents it depends on the column order: the first one that
occurs in ``monomial_regressor`` is kept, later ones are folded into it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp

from .regressor import DynamicParameterization, ParameterizationError, monomial_regressor
from .symbolic import CombinedModel

__all__ = ["RANK_TOLERANCE", "BaseParameterization", "base_parameters"]

#: Residual norm below which a unit-norm column counts as dependent on the columns kept before it.
#: Round-off after projecting onto a few hundred orthonormal columns is ~1e-14, while a genuinely
#: independent column of a trigonometric-polynomial regressor sampled at >= 3 random rows per column
#: leaves a residual many orders of magnitude above 1e-9; this sits safely between the two.
RANK_TOLERANCE = 1e-9

#: Scaled coefficients ``|R_ij| * |Y_i| / |Y_j|`` below this are round-off and are set to zero.
_ZERO_TOLERANCE = 1e-10
#: Residual norm of a (unit-norm) dropped column rebuilt from the kept ones, above which it is not
#: considered a combination of them: far above round-off, far below the residual of an independent column.
_RESIDUAL_TOLERANCE = 1e-6
#: Coefficients within this relative distance of a fraction with denominator <= _MAX_DENOMINATOR are
#: taken to be that fraction (symbolic models have coefficients such as 1/2, 1/12, 2).
_RATIONAL_TOLERANCE = 1e-9
_MAX_DENOMINATOR = 1000
#: Relative tolerance of the numerical check ``Y_base theta_base == Y_mono theta_mono``.
_CHECK_TOLERANCE = 1e-9
#: The symbolic check expands column identities; above this many terms in ``Y_mono`` it is skipped
#: (the numerical check still runs).
_SYMBOLIC_CHECK_MAX_TERMS = 20000


@dataclass(frozen=True)
class BaseParameterization(DynamicParameterization):
    """A :class:`DynamicParameterization` whose regressor ``Y`` has full column rank.

    ``groups[i]`` lists the ``(monomial, coefficient)`` pairs of base parameter ``i``:
    ``theta[i] = sum_j coefficient_j * monomial_j``; a monomial may appear in several groups when its
    column is a combination of several kept columns.  ``rank`` is the numerical rank of the monomial
    regressor, i.e. ``len(theta)``.
    """

    groups: tuple[tuple[tuple[sp.Expr, sp.Expr], ...], ...]
    rank: int

    def describe(self) -> list[str]:
        """One line per base parameter: which physical combination it is and how many monomials it merges."""
        lines = []
        for i, (theta, group) in enumerate(zip(self.theta, self.groups, strict=True)):
            shown = theta if not theta.atoms(sp.Float) else sp.N(theta, 6)
            line = f"theta_{i + 1} = {shown}"
            if len(group) > 1:
                line += f"  (merges {len(group)} monomials)"
            lines.append(line)
        return lines


def _numeric(args, matrix: sp.Matrix):
    """``matrix`` as a function of one 1-D array per symbol group in ``args``, returning floats.

    ``sympy.lambdify`` rather than :func:`~teleadapt.models.codegen.compile_function`: the regressor is
    evaluated only a few times per column, and for a chain with hundreds of monomials the common
    subexpression search of the compiled kernel costs far more than the evaluations it speeds up.
    """
    f = sp.lambdify(args, matrix, "numpy")
    return lambda *x: np.asarray(f(*x), dtype=float)


def _state_samples(s, count: int, rng: np.random.Generator):
    n = s.n
    for _ in range(count):
        yield (
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-2.0, 2.0, n),
            rng.uniform(-2.0, 2.0, n),
            rng.uniform(-2.0, 2.0, n),
        )


def _stack(Y_fn, s, count: int, rng: np.random.Generator) -> np.ndarray:
    return np.vstack([Y_fn(*x) for x in _state_samples(s, count, rng)])


#: Columns whose norm is below this fraction of the largest one are numerically zero.
_VANISHING_COLUMN = 1e-12


def _independent_columns(A: np.ndarray, tol: float) -> list[int]:
    """Indices of the columns of ``A`` (unit norm) that raise the rank, in order (Gram-Schmidt, twice)."""
    Q = np.empty((A.shape[0], 0))
    kept = []
    for j in range(A.shape[1]):
        r = A[:, j].copy()
        for _ in range(2):  # one pass loses orthogonality on nearly dependent columns
            r -= Q @ (Q.T @ r)
        norm = float(np.linalg.norm(r))
        if norm > tol:
            kept.append(j)
            Q = np.column_stack([Q, r / norm])
    return kept


def _coefficient(x: float) -> sp.Expr:
    """``x`` as a small-denominator fraction when it is one to round-off, else as a float."""
    tol = _RATIONAL_TOLERANCE * abs(x)  # relative: a small genuine coefficient must not become 0
    r = sp.nsimplify(x, rational=True, tolerance=tol)
    if r != 0 and r.q <= _MAX_DENOMINATOR and abs(float(r) - x) <= tol:
        return r
    return sp.Float(x)


def base_parameters(model: CombinedModel, name: str = "base", *, seed: int = 0) -> BaseParameterization:
    """Reduce the monomials of ``M qddr + C qdr + G`` to a base (identifiable) parameter set.

    Parameters
    ----------
    model
        The combined model (11) or (12).
    name
        Name of the resulting parameterization.
    seed
        Seed of the random states and parameter values used to find and to check the dependencies.

    Returns
    -------
    BaseParameterization
        ``Y`` is a column subset of the monomial regressor with full column rank; ``theta`` and
        ``groups`` give each base parameter as a combination of monomials.

    Raises
    ------
    ParameterizationError
        If the model has a parameter-free term (from :func:`monomial_regressor`), if a dropped column
        is not reproduced by the kept ones, or if the final check ``Y_base theta_base == Y_mono
        theta_mono`` fails.
    """
    monomials, Y_mono = monomial_regressor(model)
    s = model.arm.symbols
    n, p = Y_mono.shape
    Y_fn = _numeric((s.q, s.qd, s.qdr, s.qddr), Y_mono)
    rng = np.random.default_rng(seed)

    A = _stack(Y_fn, s, max(3, math.ceil(3 * p / n)), rng)
    scale = np.linalg.norm(A, axis=0)
    # A column of round-off (a floating-point model's leftover sin^2 + cos^2 - 1, ~1e-16 of the others)
    # must not count as independent once normalised: it vanishes, and is dependent on anything.
    vanishing = scale <= _VANISHING_COLUMN * scale.max()
    A[:, vanishing] = 0.0
    scale[vanishing] = 1.0
    A = A / scale
    kept = _independent_columns(A, RANK_TOLERANCE)
    dependent = [j for j in range(p) if j not in kept]

    # Scaled problem A_kept Rs = A_dep, then R = diag(1/scale_kept) Rs diag(scale_dep).
    coefficients = np.zeros((len(kept), p))
    if dependent:
        Rs, *_ = np.linalg.lstsq(A[:, kept], A[:, dependent], rcond=None)
        Rs[np.abs(Rs) < _ZERO_TOLERANCE] = 0.0
        residual = np.linalg.norm(A[:, kept] @ Rs - A[:, dependent], axis=0)
        bad = [monomials[dependent[k]] for k in np.flatnonzero(residual > _RESIDUAL_TOLERANCE)]
        if bad:
            raise ParameterizationError(
                f"{name}: the columns of {', '.join(map(str, bad))} are not combinations of the kept "
                "columns to round-off; the rank decision is unreliable for this model"
            )
        coefficients[:, dependent] = Rs / scale[kept][:, None] * scale[dependent][None, :]

    groups = []
    for i, k in enumerate(kept):
        group = [(monomials[k], sp.Integer(1))]
        group += [(monomials[j], _coefficient(coefficients[i, j])) for j in dependent if coefficients[i, j] != 0.0]
        groups.append(tuple(group))
    theta = tuple(sp.Add(*(c * m for m, c in g)) for g in groups)
    Y_base = Y_mono[:, kept]

    _check_numerically(name, model, monomials, theta, Y_fn, kept, rng)
    _check_symbolically(name, Y_mono, kept, dependent, groups, monomials)
    return BaseParameterization(name=name, theta=theta, Y=Y_base, groups=tuple(groups), rank=len(kept))


def _check_numerically(name, model, monomials, theta, Y_fn, kept, rng) -> None:
    """``Y_base theta_base == Y_mono theta_mono`` at fresh random states and positive parameter values."""
    params = model.parameters
    mono_fn = _numeric((params,), sp.Matrix(monomials))
    theta_fn = _numeric((params,), sp.Matrix(theta))
    s = model.arm.symbols
    worst, size = 0.0, 0.0
    for x in _state_samples(s, 8, rng):
        values = rng.uniform(0.5, 2.0, len(params))
        Y = Y_fn(*x)
        full = Y @ mono_fn(values)[:, 0]
        worst = max(worst, float(np.max(np.abs(Y[:, kept] @ theta_fn(values)[:, 0] - full))))
        size = max(size, float(np.max(np.abs(full))))
    if worst > _CHECK_TOLERANCE * max(size, 1e-300):
        raise ParameterizationError(
            f"{name}: Y_base theta_base differs from M qddr + C qdr + G by {worst:.3e} "
            f"(relative {worst / size:.3e}) at random states"
        )


def _check_symbolically(name, Y_mono, kept, dependent, groups, monomials) -> None:
    """Every dropped column equals its combination of kept columns, exactly (rational models only).

    ``Y_base theta_base - Y_mono theta_mono = sum_dep (Y_kept R[:, dep] - Y_mono[:, dep]) monomial_dep``
    and the monomials are distinct, so checking each column identity is the same as checking the sum.
    """
    coeffs = {(i, m): c for i, g in enumerate(groups) for m, c in g[1:]}
    if any(isinstance(c, sp.Float) for c in coeffs.values()) or Y_mono.atoms(sp.Float):
        return
    if sum(len(sp.Add.make_args(e)) for e in Y_mono) > _SYMBOLIC_CHECK_MAX_TERMS:
        return
    for j in dependent:
        combo = sum(
            (coeffs.get((i, monomials[j]), 0) * Y_mono[:, k] for i, k in enumerate(kept)), sp.zeros(Y_mono.shape[0], 1)
        )
        diff = (combo - Y_mono[:, j]).applyfunc(sp.expand)
        if diff != sp.zeros(*diff.shape):
            # the same function may be written differently (cos(q1 + q2) against a product)
            diff = diff.applyfunc(lambda e: sp.trigsimp(sp.expand(e, trig=True)))
        if diff != sp.zeros(*diff.shape):
            raise ParameterizationError(
                f"{name}: the column of {monomials[j]} is not exactly the combination of kept columns "
                "found numerically (a rationalized coefficient is wrong)"
            )
