"""Side models of serial chains with known geometry, by recursive Newton-Euler instead of symbolic algebra.

A chain qualifies (:func:`numeric_chain_reason` returns None) when every joint translation and rotation is
a number, every one of the ten inertial values of every link is an uncertain parameter, and the tool
offset's coordinates are numbers or kinematic parameters — the default uncertainty of a URDF: what users
are unsure of is what a link weighs and where its mass sits, and what tool it holds; the geometry comes
from the drawing.  Then:

* ``Y_d`` is the classical inertial regressor (:mod:`teleadapt.models.rnea`) of the robot, plus one column
  per monomial of the operator's or environment's terms in the tool offset (``m_h``, ``m_h a_x``,
  ``m_h a_x a_y``, ...: ``J^T M_i J`` is quadratic in the offset);
* ``theta_d`` is a base set of those (Gautier 1990): the regressor is evaluated at seeded random states,
  columns are kept in order when independent of the kept ones (Gram-Schmidt on unit-norm columns, as
  :mod:`teleadapt.models.base` does for symbolic models) and every dropped one is folded into the kept ones
  with its least-squares coefficients; the identity ``Y_base theta_base = Y_full theta_full`` is checked
  on fresh states before the model is returned, and each entry is named by the combination it is;
* ``J qd = J_0(q) qd + Y_k(q, qd) theta_k`` with ``theta_k`` the uncertain tool coordinates: affine, not
  linear as the paper's Property 3 has it.  Every estimation error the proof uses is a difference
  ``(J - J_hat) qd = Y_k (theta_k - theta_hat_k)``, in which the known part ``J_0 qd`` cancels, so the
  argument of Section 3 holds unchanged (docs/architecture.md); the one place where linearity was used,
  ``d/dt J_hat``, uses the kernel ``dJ_k`` (the change of ``J`` with ``theta_k``) instead of ``J_k``.

Nothing here imports SymPy at run time beyond reading the description; a model costs a few milliseconds
to build once the Numba functions of :mod:`teleadapt.models.rnea` are compiled (once per machine).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import sympy as sp

from .chain import InertialLink, link_values, rotation_rpy
from .description import RobotDescription
from .rnea import ENTRY_POINTS, ChainArrays, full_regressor

__all__ = [
    "numeric_chain_reason",
    "numeric_chain_arrays",
    "kernel_source",
    "kernel_function",
    "symbolic_cost_note",
    "RANK_TOLERANCE",
]

#: A unit-norm column whose residual after projection on the kept ones is below this is dependent.
RANK_TOLERANCE = 1e-9
#: A column whose norm is below this fraction of the largest one vanishes identically (round-off only).
_VANISHING = 1e-12
#: Fold coefficients (scaled to unit-norm columns) below this are round-off.
_ZERO_TOLERANCE = 1e-10
#: ``Y_base theta_base`` must reproduce ``Y_full theta_full`` to this relative residual.
_CHECK_TOLERANCE = 1e-9


def _number(e) -> float | None:
    e = sp.sympify(e)
    return None if e.free_symbols else float(e)


def numeric_chain_reason(desc: RobotDescription) -> str | None:
    """None if :mod:`teleadapt.models.rnea` can model ``desc``, else why not (one line)."""
    ch = desc.chain
    if ch is None:
        return "not a serial chain of rigid bodies"
    params = set(desc.parameter_names)
    for i, jt in enumerate(ch.joints):
        if any(_number(v) is None for v in (*jt.xyz, *jt.rpy, *jt.axis)):
            return f"joint {i + 1}'s origin is uncertain (a kinematic parameter inside the chain)"
    for i, ln in enumerate(ch.links):
        if not isinstance(ln, InertialLink):
            return f"link {i + 1} is not given by its standard inertial values"
        vals = (ln.mass, *ln.first_moment, *ln.inertia)
        if not all(isinstance(v, sp.Symbol) and str(v) in params for v in vals):
            return f"not every inertial value of link {i + 1} is uncertain"
    for c, v in zip("xyz", ch.tool_xyz, strict=True):
        if _number(v) is None and not (isinstance(v, sp.Symbol) and str(v) in desc.kinematic):
            return f"the tool offset's {c} is an expression, not a number or a kinematic parameter"
    return None


def symbolic_cost_note(desc: RobotDescription, parameterization: str = "base") -> str | None:
    """A warning before a chain is derived symbolically at a cost of minutes (None when it is cheap)."""
    if desc.chain is None or numeric_chain_reason(desc) is None and parameterization == "base":
        return None
    moved = [k for k in desc.kinematic if not k.startswith("tool_")]
    if desc.n < 5 or not moved:
        return None
    return (
        f"{desc.name}: {desc.n} joints with {len(moved)} uncertain joint translations need a symbolic "
        "derivation, which takes about ten minutes at six joints (a UR5: 575 s on 2 cores) where the default, "
        "geometry known, takes under a second once compiled"
    )


def _snap(R: np.ndarray) -> np.ndarray:
    """Rotation entries within 1e-15 of 0 or +-1 (cos(pi/2) in floating point) made exact."""
    R = np.array(R, float)
    for target in (0.0, 1.0, -1.0):
        R[np.abs(R - target) < 1e-15] = target
    return R


def _monomials(active_terms, force_axes, uncertain_tool) -> list[tuple[int, int, int]]:
    alphas = [0] + [1 + c for c in uncertain_tool]
    out = []
    for t in active_terms:
        for ia, a in enumerate(alphas):
            for b in alphas[ia:]:
                out.append((t, a, b))
    for i in force_axes:
        out.extend((3 + i, a, -1) for a in alphas)
    return out


def _monomial_name(mono, inter_names, tool_names) -> str:
    term, a, b = mono
    factors = [inter_names[term]] + [tool_names[x - 1] for x in (a, b) if x > 0]
    return "*".join(factors)


def numeric_chain_arrays(
    desc: RobotDescription, parameter_names: tuple[str, ...], interaction, gravity: float, *, seed: int = 11
) -> tuple[ChainArrays, tuple[str, ...]]:
    """The arrays of one side's model and the names of its base parameters.

    ``parameter_names``: the side's ``p`` (robot values, then the interaction's); ``interaction``: the
    :class:`~teleadapt.models.symbolic.Interaction` (which of m, b, k, f* are present).
    """
    ch = desc.chain
    assert ch is not None
    n = desc.n
    index = {k: i for i, k in enumerate(parameter_names)}
    rot = np.array([_snap(np.array(rotation_rpy(jt.rpy).evalf(), float)) for jt in ch.joints]).reshape(n, 3, 3)
    trans = np.array([[float(v) for v in jt.xyz] for jt in ch.joints]).reshape(n, 3)
    axis = np.array([[float(v) for v in jt.axis] for jt in ch.joints]).reshape(n, 3)
    gvec = gravity * np.array(ch.gravity_direction, float)
    S, _offset = ch.task_map(desc.nominal())
    task = np.array([int(np.argmax(row)) for row in S], dtype=np.int64)
    tool0 = np.zeros(3)
    tool_k = -np.ones(3, dtype=np.int64)
    tool_p = -np.ones(3, dtype=np.int64)
    tool_names = ["", "", ""]
    for c, v in enumerate(ch.tool_xyz):
        if isinstance(sp.sympify(v), sp.Symbol):
            tool_k[c] = desc.kinematic.index(str(v))
            tool_p[c] = index[str(v)]
            tool_names[c] = str(v)
        else:
            tool0[c] = float(v)
    pi_p = np.array([[index[str(v)] for v in link_values(ln)] for ln in ch.links], dtype=np.int64)
    it = interaction
    terms = (it.m, it.b, it.k)
    inter_syms = [*terms, *it.f_star]
    inter = np.array([index[str(e)] if isinstance(e, sp.Symbol) else -1 for e in inter_syms], dtype=np.int64)
    inter_names = [str(e) for e in inter_syms]
    active = [t for t in range(3) if isinstance(terms[t], sp.Symbol)]
    forces = [i for i, f in enumerate(it.f_star) if isinstance(f, sp.Symbol)]
    uncertain_tool = [c for c in range(3) if tool_k[c] >= 0]
    mono = np.array(_monomials(active, forces, uncertain_tool), dtype=np.int64).reshape(-1, 3)
    sigma = np.array([float(it.sigma)])
    iw = np.array(it.selection, dtype=float).reshape(-1)  # S's diagonal over the task rows
    full_names = [str(v) for ln in ch.links for v in link_values(ln)] + [
        _monomial_name(tuple(mo), inter_names, tool_names) for mo in mono
    ]
    n_full = len(full_names)

    def stack(rng, count):
        rows = []
        for _ in range(count):
            q = rng.uniform(-np.pi, np.pi, n)
            qd, qdr, qddr = (rng.uniform(-2.0, 2.0, n) for _ in range(3))
            out = np.empty(n * n_full)
            full_regressor(rot, trans, axis, gvec, task, tool0, tool_k, sigma, mono, iw, q, qd, qdr, qddr, out)
            rows.append(out.reshape(n, n_full))
        return np.vstack(rows)

    rng = np.random.default_rng(seed)
    Y = stack(rng, max(8, -(-3 * n_full // n)))
    norms = np.linalg.norm(Y, axis=0)
    kept: list[int] = []
    basis = np.zeros((Y.shape[0], 0))
    for j in range(n_full):
        if norms[j] <= _VANISHING * norms.max():  # identically zero up to round-off (|R e_c|^2 = 1 ...)
            continue
        c = Y[:, j] / norms[j]
        r = c - basis @ (basis.T @ c)
        r = r - basis @ (basis.T @ r)
        if np.linalg.norm(r) > RANK_TOLERANCE:
            kept.append(j)
            basis = np.column_stack([basis, r / np.linalg.norm(r)])
    Yk = Y[:, kept]
    coeff, *_ = np.linalg.lstsq(Yk, Y, rcond=None)  # Y_full = Y_kept @ coeff
    scaled = coeff * (np.linalg.norm(Yk, axis=0)[:, None] / np.maximum(norms, 1e-300)[None, :])
    coeff[np.abs(scaled) < _ZERO_TOLERANCE] = 0.0
    for r, j in enumerate(kept):
        coeff[:, j] = 0.0
        coeff[r, j] = 1.0
    # check Y_kept theta_base = Y_full theta_full on fresh states for random values
    Y2 = stack(np.random.default_rng(seed + 1), 6)
    th = np.random.default_rng(seed + 2).uniform(0.5, 2.0, n_full)
    lhs, rhs = Y2[:, kept] @ (coeff @ th), Y2 @ th
    err = float(np.linalg.norm(lhs - rhs)) / max(float(np.linalg.norm(rhs)), 1e-300)
    if not err <= _CHECK_TOLERANCE:
        raise ArithmeticError(
            f"{desc.name}: the base parameters do not reproduce the full regressor (relative residual {err:.2g})"
        )
    names = []
    for r, j in enumerate(kept):
        parts = [full_names[j]]
        for d in range(n_full):
            if d != j and coeff[r, d] != 0.0:
                c = coeff[r, d]
                parts.append(f"{'-' if c < 0 else '+'} {abs(c):.6g}*{full_names[d]}")
        names.append(" ".join(parts))
    arrays = ChainArrays(
        rot=rot,
        trans=trans,
        axis=axis,
        gvec=gvec,
        task=task,
        tool0=tool0,
        tool_k=tool_k,
        tool_p=tool_p,
        pi_p=pi_p,
        inter=inter,
        sigma=sigma,
        mono=mono,
        cols=np.array(kept, dtype=np.int64),
        P=coeff,
        iw=iw,
    )
    return arrays, tuple(names)


def kernel_shapes(n: int, m: int, p_d: int, w: int) -> dict[str, tuple[int, ...]]:
    return {
        "h": (m,),
        "J": (m, n),
        "J_dot": (m, n),
        "h_k": (m,),
        "J_k": (m, n),
        "J_dot_k": (m, n),
        "dJ_k": (m, n),
        "Y_k": (m, w),
        "Y_d": (n, p_d),
        "Y_M": (n, n, p_d),
        "theta_d": (p_d,),
        "theta_k": (w,),
        "M": (n, n),
        "C": (n, n),
        "G": (n,),
        "M_q": (n, n),
        "C_q": (n, n),
        "G_q": (n,),
    }


def kernel_source(name: str, shape: tuple[int, ...]) -> str:
    """The Python text of kernel ``name``: a call of :mod:`teleadapt.models.rnea` on the side's arrays ``_A``,
    with new scratch of ``_WORK`` numbers (:func:`~teleadapt.models.rnea.work_size`)."""
    fn, fields, inputs = ENTRY_POINTS[name]
    fn_name = getattr(fn, "__name__", name)
    args = list(dict.fromkeys(a for a in inputs if isinstance(a, str)))
    call = [f"_A.{f}" for f in fields] + [a if isinstance(a, str) else str(a) for a in inputs]
    call += ["out.reshape(-1)", "np.empty(_WORK)"]
    return (
        f"def {name}({', '.join(args)}, out=None):\n"
        f"    if out is None:\n"
        f"        out = np.empty({shape})\n"
        f"    _rnea.{fn_name}({', '.join(call)})\n"
        f"    return out\n"
    )


def kernel_function(name: str, shape: tuple[int, ...], arrays: ChainArrays):
    """Kernel ``name`` as a Python function (its text on ``.source``)."""
    from . import rnea

    source = kernel_source(name, shape)
    work = rnea.work_size(arrays.rot.shape[0], arrays.task.shape[0], arrays.mono.shape[0])
    namespace = {"np": np, "_rnea": rnea, "_A": arrays, "_WORK": work}
    exec(compile(source, f"<teleadapt chain kernel {name}>", "exec"), namespace)
    fn: Any = namespace[name]
    fn.source = source
    return fn
