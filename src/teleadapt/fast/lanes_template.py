"""One side's plant for many runs at once, the run index innermost: the vectorised half of a batch.

A *template* pasted into a side module (:func:`teleadapt.fast.codegen.side_module_source`) after
:mod:`teleadapt.fast.side_template`, on the same layout: ``B[slot, run]`` is the side buffer of
:mod:`teleadapt.fast.layout` transposed (structure of arrays), so every slot offset of the side module
applies.  ``kl_M``, ``kl_C``, ``kl_G`` are the plant's kernels printed by
:meth:`teleadapt.models.kernel.Kernel.lanes_source` with vectorisable ``sin``/``cos``.

Each function below is one loop over the runs around straight-line code (the small loops over joints
have compile-time trip counts and unroll), which LLVM turns into vector code across runs.  The equations
and their order are those of the side template's :func:`rk4`, :func:`acceleration` (Cholesky solve),
:func:`p_at` and :func:`advance`, so each run's numbers are the scalar path's but for the last bits of
``sin``/``cos`` (:mod:`teleadapt.fast.vector_math`, within 2.2e-16).  It covers the plant without a wall,
a hand or a piecewise-linear force (:data:`LANES_UNSUPPORTED` names the slots that must be zero); a run
with one of those takes the scalar batch.  Coulomb friction calls ``math.tanh`` (not vectorised) when a
run of the block has it.
"""

# N, MT, NP, the slot offsets and the kl_* kernels are defined by the generated module (ruff: F821 is
# ignored for the templates in pyproject.toml)
import math

# --- template ---
from teleadapt.fast import vector_math

#: The side-buffer slots that must be 0.0 in every run for :func:`advance_lanes` (what it leaves out).
LANES_UNSUPPORTED = (("wall", WALL_ON), ("hand", HAND_ON), ("piecewise-linear force", PW_N))


def p_at_lanes(B, t):
    """:func:`p_at` of every run (no piecewise-linear force): ``P`` with ``f*(t)`` into ``P_T``."""
    for r in range(B.shape[1]):
        for i in range(NP):
            B[P_T + i, r] = B[P + i, r]
        for a in range(MT):
            idx = int(B[F_IDX + a, r])
            amp = B[F_A + a, r]
            v = B[F_C + a, r] + amp * (1.0 - vector_math.cos(B[F_OMEGA, r] * t))
            if amp == 0.0:
                v = B[F_C + a, r]
            if idx >= 0:
                B[P_T + idx, r] = v


def acceleration_lanes(B, o_q, o_qd, o_qdd, coulomb):
    """:func:`acceleration` of every run: ``qdd = M^-1 (tau - C qd - G + tau_friction)`` by Cholesky.

    A matrix that is not positive definite gives a NaN (``sqrt`` of a negative) or infinite ``qdd``
    where the scalar solve returns False; :func:`advance_lanes` reports either as not finite.
    ``coulomb``: some run has Coulomb friction.
    """
    kl_M(B, o_q, P_T, MM)
    kl_C(B, o_q, o_qd, P_T, CC)
    kl_G(B, o_q, P_T, GG)
    w = SOLVE_W
    for r in range(B.shape[1]):
        for i in range(N):
            acc = 0.0
            for j in range(N):
                acc += B[CC + i * N + j, r] * B[o_qd + j, r]
            v = B[o_qd + i, r]
            friction = -B[B_V + i, r] * v
            if coulomb and B[F_COUL + i, r] != 0.0:
                friction -= B[F_COUL + i, r] * math.tanh(v / B[V_C, r])
            B[RHS + i, r] = B[TAU + i, r] - acc - B[GG + i, r] + friction
        for j in range(N):  # M = L L^T, L row-major in SOLVE_W
            d = B[MM + j * N + j, r]
            for k in range(j):
                d -= B[w + j * N + k, r] * B[w + j * N + k, r]
            d = math.sqrt(d)
            B[w + j * N + j, r] = d
            for i in range(j + 1, N):
                acc = B[MM + i * N + j, r]
                for k in range(j):
                    acc -= B[w + i * N + k, r] * B[w + j * N + k, r]
                B[w + i * N + j, r] = acc / d
        for i in range(N):  # L y = rhs
            acc = B[RHS + i, r]
            for k in range(i):
                acc -= B[w + i * N + k, r] * B[o_qdd + k, r]
            B[o_qdd + i, r] = acc / B[w + i * N + i, r]
        for ii in range(N):  # L^T x = y
            i = N - 1 - ii
            acc = B[o_qdd + i, r]
            for k in range(i + 1, N):
                acc -= B[w + k * N + i, r] * B[o_qdd + k, r]
            B[o_qdd + i, r] = acc / B[w + i * N + i, r]


def _copy_lanes(B, o_src, o_dst):
    for r in range(B.shape[1]):
        for i in range(N):
            B[o_dst + i, r] = B[o_src + i, r]


def _stage_lanes(B, o_kq, o_kv, h):
    """:func:`_stage` of every run: ``SQ, SQD = Q + h kq, QD + h kv``."""
    for r in range(B.shape[1]):
        for i in range(N):
            B[SQ + i, r] = B[Q + i, r] + h * B[o_kq + i, r]
            B[SQD + i, r] = B[QD + i, r] + h * B[o_kv + i, r]


def rk4_lanes(B, t, h, coulomb):
    """:func:`rk4` of every run: one classical Runge-Kutta step of length ``h`` [s] of ``Q, QD``."""
    p_at_lanes(B, t)
    _copy_lanes(B, QD, K1Q)
    acceleration_lanes(B, Q, QD, K1V, coulomb)
    p_at_lanes(B, t + h / 2)
    _stage_lanes(B, K1Q, K1V, h / 2)
    _copy_lanes(B, SQD, K2Q)
    acceleration_lanes(B, SQ, SQD, K2V, coulomb)
    _stage_lanes(B, K2Q, K2V, h / 2)
    _copy_lanes(B, SQD, K3Q)
    acceleration_lanes(B, SQ, SQD, K3V, coulomb)
    p_at_lanes(B, t + h)
    _stage_lanes(B, K3Q, K3V, h)
    _copy_lanes(B, SQD, K4Q)
    acceleration_lanes(B, SQ, SQD, K4V, coulomb)
    for r in range(B.shape[1]):
        for i in range(N):
            B[Q + i, r] = B[Q + i, r] + h / 6 * (B[K1Q + i, r] + 2 * B[K2Q + i, r] + 2 * B[K3Q + i, r] + B[K4Q + i, r])
            B[QD + i, r] = B[QD + i, r] + h / 6 * (
                B[K1V + i, r] + 2 * B[K2V + i, r] + 2 * B[K3V + i, r] + B[K4V + i, r]
            )


def advance_lanes(B, t, dt, substeps):
    """:func:`advance` of every run: hold ``TAU`` over ``[t, t + dt)`` by ``substeps`` RK4 steps.

    Whether each run's state is still finite is left to the caller (it reads ``Q``, ``QD`` back)."""
    coulomb = False
    for r in range(B.shape[1]):
        for i in range(N):
            coulomb |= B[F_COUL + i, r] != 0.0
    h = dt / substeps
    for i in range(substeps):
        rk4_lanes(B, t + i * h, h, coulomb)


INLINE = INLINE + ("kl_M", "kl_C", "kl_G")
