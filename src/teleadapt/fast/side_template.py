"""One side of the teleoperator in compiled form: the PEB law, its sampled controller, plant and sensors.

This file is a *template*: :func:`teleadapt.fast.codegen.side_module_source` pastes the text below the
``template`` marker after a side model's dimensions (``N`` joints, ``MT`` task axes, ``PD`` dynamic and
``W`` kinematic parameters, ``NP`` physical values) and its kernels ``k_h, k_J, ..., k_theta_k``, and
compiles every function with Numba.  The names it uses but does not define come from there.

Everything of one side lives in one flat float64 buffer ``b``, laid out by :mod:`teleadapt.fast.layout`
(the generated module defines one offset constant per slot, ``SIZE`` and ``LAYOUT``: name -> (offset,
size)).  Matrices are stored row-major.  The equations are those of
:mod:`teleadapt.control.peb` (law (17)-(29), Remark 1's projection and damped inverse, the exact
``qdd_r`` of a redundant robot), :mod:`teleadapt.control.sampled` (filtered differences, forward Euler
updates, projection by clipping, torque saturation), :mod:`teleadapt.sim.sampled` (ZOH, RK4 plant,
encoder quantization and sensor noise) and :mod:`teleadapt.sim.friction`, in the same order of
operations, so that compiled and NumPy results agree to rounding.
"""

# N, MT, PD, W, NP, FUSED_TASK, the k_* kernels and the slot offsets (teleadapt.fast.layout) are defined by
# the generated module (ruff: F821 is ignored for the templates in pyproject.toml)
import math

import numpy as np

# --- template ---
TINY = 1e-150  # control.sampled.TINY: filtered values below it are flushed to zero
REDUNDANT = MT < N
#: Signals :func:`record` writes per sample, in order (name, width); the sim.result names with _m / _s.
RECORD = (
    ("q", N),
    ("qd", N),
    ("qdd", N),
    ("x", MT),
    ("xd", MT),
    ("xdd", MT),
    ("tau", N),
    ("s", N),
    ("V", 1),
    ("theta_hat_d", PD),
    ("theta_hat_k", W),
    ("theta_d", PD),
    ("f", MT),
)
RECORD_WIDTH = sum(w_ for _, w_ in RECORD)


# -- small dense linear algebra on the buffer (row-major; sizes are compile-time constants) --------------
def mat_vec(b, o_a, rows, cols, o_x, o_y):
    """``y = A x``."""
    for i in range(rows):
        acc = 0.0
        for j in range(cols):
            acc += b[o_a + i * cols + j] * b[o_x + j]
        b[o_y + i] = acc


def mat_t_vec(b, o_a, rows, cols, o_x, o_y):
    """``y = A^T x`` for ``A`` of shape (rows, cols)."""
    for j in range(cols):
        acc = 0.0
        for i in range(rows):
            acc += b[o_a + i * cols + j] * b[o_x + i]
        b[o_y + j] = acc


def _pivot(b, w, width, n, c):
    """Partial pivoting of the ``n``-row augmented matrix at ``w``: move the row with the largest ``|entry|``
    of column ``c`` (from row ``c`` on) into row ``c``; False if that entry is zero or not finite."""
    piv = c
    best = abs(b[w + c * width + c])
    for r in range(c + 1, n):
        if abs(b[w + r * width + c]) > best:
            piv = r
            best = abs(b[w + r * width + c])
    if not (best > 0.0 and math.isfinite(best)):
        return False
    if piv != c:
        for j in range(width):
            tmp = b[w + c * width + j]
            b[w + c * width + j] = b[w + piv * width + j]
            b[w + piv * width + j] = tmp
    return True


def gauss_jordan(b, o_a, n, o_out):
    """``out = A^-1`` by Gauss-Jordan with partial pivoting (as ``control.peb._inverse``); False if singular."""
    w = INV_W
    width = 2 * n
    for i in range(n):
        for j in range(n):
            b[w + i * width + j] = b[o_a + i * n + j]
            b[w + i * width + n + j] = 1.0 if i == j else 0.0
    for c in range(n):
        if not _pivot(b, w, width, n, c):
            return False
        d = b[w + c * width + c]
        for j in range(width):
            b[w + c * width + j] /= d
        for r in range(n):
            f = b[w + r * width + c]
            if r != c and f != 0.0:
                for j in range(width):
                    b[w + r * width + j] -= b[w + c * width + j] * f
    for i in range(n):
        for j in range(n):
            b[o_out + i * n + j] = b[w + i * width + n + j]
    return True


def solve(b, o_a, o_rhs, o_x):
    """``x = A^-1 rhs`` for the (N, N) matrix at ``o_a`` (Gaussian elimination, partial pivoting); False if singular."""
    w = SOLVE_W
    width = N + 1
    for i in range(N):
        for j in range(N):
            b[w + i * width + j] = b[o_a + i * N + j]
        b[w + i * width + N] = b[o_rhs + i]
    for c in range(N):
        if not _pivot(b, w, width, N, c):
            return False
        for r in range(c + 1, N):
            f = b[w + r * width + c] / b[w + c * width + c]
            if f != 0.0:
                for j in range(c, width):
                    b[w + r * width + j] -= f * b[w + c * width + j]
    for i in range(N - 1, -1, -1):
        acc = b[w + i * width + N]
        for j in range(i + 1, N):
            acc -= b[w + i * width + j] * b[o_x + j]
        b[o_x + i] = acc / b[w + i * width + i]
    return True


def spd_solve(b, o_a, o_rhs, o_x):
    """``x = A^-1 rhs`` for the symmetric positive definite (N, N) matrix at ``o_a`` (the plant's inertia), by
    Cholesky ``A = L L^T`` (no pivoting: a fixed sequence of operations); False if ``A`` is not positive
    definite or not finite."""
    w = SOLVE_W  # L, row-major (N, N), in the first N * N entries
    for j in range(N):
        d = b[o_a + j * N + j]
        for k in range(j):
            d -= b[w + j * N + k] * b[w + j * N + k]
        if not (d > 0.0 and math.isfinite(d)):
            return False
        d = math.sqrt(d)
        b[w + j * N + j] = d
        for i in range(j + 1, N):
            acc = b[o_a + i * N + j]
            for k in range(j):
                acc -= b[w + i * N + k] * b[w + j * N + k]
            b[w + i * N + j] = acc / d
    for i in range(N):  # L y = rhs
        acc = b[o_rhs + i]
        for k in range(i):
            acc -= b[w + i * N + k] * b[o_x + k]
        b[o_x + i] = acc / b[w + i * N + i]
    for i in range(N - 1, -1, -1):  # L^T x = y
        acc = b[o_x + i]
        for k in range(i + 1, N):
            acc -= b[w + k * N + i] * b[o_x + k]
        b[o_x + i] = acc / b[w + i * N + i]
    return True


def damping(b):
    """``lambda^2`` of the damped inverse of ``J_hat`` (robust.DampedInverse); ``sigma_min^2 = min eig(J J^T)``."""
    for i in range(MT):
        for j in range(MT):
            acc = 0.0
            for k in range(N):
                acc += b[J_HAT + i * N + k] * b[J_HAT + j * N + k]
            b[JJT + i * MT + j] = acc
    if MT == 1:
        lam_min = b[JJT]
    elif MT == 2:
        a, c, d = b[JJT], b[JJT + 1], b[JJT + 3]
        lam_min = 0.5 * (a + d) - math.sqrt(0.25 * (a - d) * (a - d) + c * c)
    else:
        lam_min = np.linalg.eigvalsh(b[JJT : JJT + MT * MT].copy().reshape((MT, MT)))[0]
    sigma_min = math.sqrt(max(lam_min, 0.0))
    eps = b[EPS]
    if sigma_min >= eps:
        return 0.0
    return b[LAM] * b[LAM] * (1.0 - (sigma_min / eps) * (sigma_min / eps))


def invert_jacobian(b):
    """``J_INV`` (and ``A_M``, ``N_S`` when redundant) from ``J_HAT``; False if singular."""
    lam2 = damping(b) if b[EPS] > 0.0 else 0.0
    if not REDUNDANT and lam2 == 0.0:
        return gauss_jordan(b, J_HAT, N, J_INV)
    # J^T (J J^T + lambda^2 I)^-1; for m < n also N = I - J^+ J
    for i in range(MT):
        for j in range(MT):
            acc = 0.0
            for k in range(N):
                acc += b[J_HAT + i * N + k] * b[J_HAT + j * N + k]
            b[JJT + i * MT + j] = acc + (lam2 if i == j else 0.0)
    if not gauss_jordan(b, JJT, MT, A_M):
        return False
    for i in range(N):
        for j in range(MT):
            acc = 0.0
            for k in range(MT):
                acc += b[J_HAT + k * N + i] * b[A_M + k * MT + j]
            b[J_INV + i * MT + j] = acc
    if REDUNDANT:
        for i in range(N):
            for j in range(N):
                acc = 0.0
                for k in range(MT):
                    acc += b[J_INV + i * MT + k] * b[J_HAT + k * N + j]
                b[N_S + i * N + j] = (1.0 if i == j else 0.0) - acc
    return True


# -- the law (control.peb.AdaptivePEB) -------------------------------------------------------------------
def task_state(b, o_q, o_qd, o_x_sensor, o_xd_sensor, o_x, o_xd):
    """``(x, xd)`` as the controller takes them: the sensor's, or ``h(q, theta_hat_k)``, ``J_hat qd``."""
    if b[NOMINAL] != 0.0:
        k_h_k(b, o_q, TH_K, o_x)
        k_J_k(b, o_q, TH_K, J_TMP)
        mat_vec(b, J_TMP, MT, N, o_qd, o_xd)
    else:
        for i in range(MT):
            b[o_x + i] = b[o_x_sensor + i]
            b[o_xd + i] = b[o_xd_sensor + i]


def rate_projection(b, o_theta, o_rate, size, on, o_lo, o_hi):
    """Continuous-time projection: an update pointing out of the box at its boundary is zeroed."""
    if b[on] != 0.0:
        for j in range(size):
            th, r = b[o_theta + j], b[o_rate + j]
            if (th >= b[o_hi + j] and r > 0.0) or (th <= b[o_lo + j] and r < 0.0):
                b[o_rate + j] = 0.0


def basis_times(b, o_qd, o_out):
    """``Y_k`` (MT, W) from ``J_BASIS`` (``FUSED_TASK``): column ``j`` is ``J_basis[j] qd``."""
    for j in range(W):
        for r in range(MT):
            acc = 0.0
            for c in range(N):
                acc += b[J_BASIS + (j * MT + r) * N + c] * b[o_qd + c]
            b[o_out + r * W + j] = acc


def basis_combination(b, o_v, o_out):
    """``dJ_k(v) = sum_j v_j J_basis[j]`` (MT, N) from ``J_BASIS`` (``FUSED_TASK``)."""
    for i in range(MT * N):
        acc = 0.0
        for j in range(W):
            acc += b[o_v + j] * b[J_BASIS + j * MT * N + i]
        b[o_out + i] = acc


def prepare(b, o_q, o_qd, o_x, o_xd, o_xp, o_xdp, o_thd, o_thk, full):
    """Terms of (17)-(29) before the peer's acceleration is known (``AdaptivePEB.prepare``).

    ``full``: also ``tau_0`` and ``A = M_hat J_hat^-1`` (the continuous exact loop needs them; a sampled
    step does not).  Returns False when ``J_hat`` is singular.
    """
    alpha = b[ALPHA]
    for i in range(MT):
        b[DX + i] = b[o_x + i] - b[o_xp + i]
        b[DXD + i] = b[o_xd + i] - b[o_xdp + i]
    if FUSED_TASK:  # one pass of the chain's kinematics: J_hat, J_dot_k and the basis of dJ_k and Y_k
        k_task_k(b, o_q, o_qd, o_thk, J_HAT, J_HAT_DOT, J_BASIS)
    else:
        k_J_k(b, o_q, o_thk, J_HAT)
    if not invert_jacobian(b):
        return False
    if b[ADAPT] != 0.0:  # (28)-(29): 2 L_k Y_k^T K (dxd + alpha dx)
        if b[KPRED] != 0.0:  # 2 L_k Y_k^T K (xd - J_hat qd)
            mat_vec(b, J_HAT, MT, N, o_qd, E)
            for i in range(MT):
                b[E + i] = b[o_xd + i] - b[E + i]
        else:
            for i in range(MT):
                b[E + i] = b[DX + i] * alpha + (b[DXD + i] if b[FF] != 0.0 else b[o_xd + i])
        mat_vec(b, K, MT, MT, E, TM)
        if FUSED_TASK:
            basis_times(b, o_qd, Y_K)
        else:
            k_Y_k(b, o_q, o_qd, Y_K)
        mat_t_vec(b, Y_K, MT, W, TM, TW)
        mat_vec(b, L_K, W, W, TW, THK_DOT)
        for j in range(W):
            b[THK_DOT + j] *= 2.0
        rate_projection(b, o_thk, THK_DOT, W, PROJ_K, PK_LO, PK_HI)
    else:
        for j in range(W):
            b[THK_DOT + j] = 0.0
    for i in range(MT):  # (18)
        b[XD_R + i] = b[DX + i] * -alpha + b[o_xdp + i] * b[FF]
    mat_vec(b, J_INV, N, MT, XD_R, QD_R)  # (17)
    k_n = b[K_N]
    if REDUNDANT and k_n > 0.0:  # + N z, z = -k_N (q - q_null)
        for i in range(N):
            b[Z + i] = (b[o_q + i] - b[Q_NULL + i]) * -k_n
        mat_vec(b, N_S, N, N, Z, TN)
        for i in range(N):
            b[QD_R + i] += b[TN + i]
    for i in range(N):  # (19)
        b[S + i] = b[o_qd + i] - b[QD_R + i]
    if FUSED_TASK:  # d/dt J_hat = J_dot_k (already in J_HAT_DOT) + dJ_k(theta_hat_k_dot)
        basis_combination(b, THK_DOT, J_TMP)
    else:
        k_J_dot_k(b, o_q, o_qd, o_thk, J_HAT_DOT)  # d/dt J_hat = J_dot_k + dJ_k(theta_hat_k_dot)
        k_dJ_k(b, o_q, THK_DOT, J_TMP)
    for i in range(MT * N):
        b[J_HAT_DOT + i] += b[J_TMP + i]
    mat_vec(b, J_HAT_DOT, MT, N, QD_R, TM)
    for i in range(MT):
        b[TM2 + i] = b[DXD + i] * -alpha - b[TM + i]
    mat_vec(b, J_INV, N, MT, TM2, QDD_R0)
    if REDUNDANT:  # + N (Jd^T A_m (xd_r - J z) + z_dot), z_dot = -k_N qd
        if k_n > 0.0:
            mat_vec(b, J_HAT, MT, N, Z, TM)
            for i in range(MT):
                b[TM + i] = b[XD_R + i] - b[TM + i]
        else:
            for i in range(MT):
                b[TM + i] = b[XD_R + i]
        mat_vec(b, A_M, MT, MT, TM, TM2)
        mat_t_vec(b, J_HAT_DOT, MT, N, TM2, TN)
        if k_n > 0.0:
            for i in range(N):
                b[TN + i] += b[o_qd + i] * -k_n
        mat_vec(b, N_S, N, N, TN, TN2)
        for i in range(N):
            b[QDD_R0 + i] += b[TN2 + i]
    mat_vec(b, J_HAT, MT, N, o_qd, TM)  # feedback of (24): J_hat qd - xd_peer + alpha dx
    for i in range(MT):
        b[TM + i] = b[TM + i] - b[o_xdp + i] * b[FF] + b[DX + i] * alpha
    mat_vec(b, K, MT, MT, TM, TM2)
    mat_t_vec(b, J_HAT, MT, N, TM2, TAU_FB)
    k_d = b[K_D]
    for i in range(N):
        b[TAU_FB + i] = -b[TAU_FB + i]
        if k_d != 0.0:  # -k_D s
            b[TAU_FB + i] += b[S + i] * -k_d
    if full:
        k_Y_M(b, o_q, Y_M)
        mat_vec(b, Y_M, N * N, PD, o_thd, M_HAT_T)  # row j: column j of M_hat
        k_Y_d(b, o_q, o_qd, QD_R, QDD_R0, Y_D)
        mat_vec(b, Y_D, N, PD, o_thd, TAU_0)
        for i in range(N):
            b[TAU_0 + i] += b[TAU_FB + i]
        for i in range(N):  # A = M_hat_T^T J_inv
            for j in range(MT):
                acc = 0.0
                for k in range(N):
                    acc += b[M_HAT_T + k * N + i] * b[J_INV + k * MT + j]
                b[A + i * MT + j] = acc * b[FF]
    return True


def finish(b, o_q, o_qd, o_xddp, o_thd):
    """``tau`` (24) into ``TAU_W`` and ``theta_hat_d_dot`` (26) once ``xdd_peer`` is known (``AdaptivePEB.finish``)."""
    mat_vec(b, J_INV, N, MT, o_xddp, QDD_R)
    for i in range(N):
        b[QDD_R + i] = b[QDD_R + i] * b[FF] + b[QDD_R0 + i]
    if FUSED_TASK:  # Y_d theta_hat_d and Y_d^T s by recursions, without Y_d (rnea.regressor_apply)
        k_Y_d_apply(b, o_q, o_qd, QD_R, QDD_R, o_thd, S, TAU_W, TP)
    else:
        k_Y_d(b, o_q, o_qd, QD_R, QDD_R, Y_D)
        mat_vec(b, Y_D, N, PD, o_thd, TAU_W)
        mat_t_vec(b, Y_D, N, PD, S, TP)  # for (26): -L_d Y_d^T s
    for i in range(N):
        b[TAU_W + i] += b[TAU_FB + i]
    mat_vec(b, L_D, PD, PD, TP, THD_DOT)
    for j in range(PD):
        b[THD_DOT + j] *= -1.0
    rate_projection(b, o_thd, THD_DOT, PD, PROJ_D, PD_LO, PD_HI)


def lyapunov(b, o_thd, o_thk):
    """This side's term of (32) (``AdaptivePEB.lyapunov``) after :func:`prepare`, with the true ``M`` in ``MM``
    and the true parameters in ``TH_D_TRUE``, ``TH_K_TRUE``."""
    v = 0.0
    for i in range(N):
        acc = 0.0
        for j in range(N):
            acc += b[MM + i * N + j] * b[S + j]
        v += 0.5 * b[S + i] * acc
    for i in range(MT):
        acc = 0.0
        for j in range(MT):
            acc += b[K + i * MT + j] * b[DX + j]
        v += b[ALPHA] * b[DX + i] * acc
    for i in range(PD):
        acc = 0.0
        for j in range(PD):
            acc += b[L_D_INV + i * PD + j] * (b[TH_D_TRUE + j] - b[o_thd + j])
        v += 0.5 * (b[TH_D_TRUE + i] - b[o_thd + i]) * acc
    if b[ADAPT] != 0.0:
        for i in range(W):
            acc = 0.0
            for j in range(W):
                acc += b[L_K_INV + i * W + j] * (b[TH_K_TRUE + j] - b[o_thk + j])
            v += 0.5 * (b[TH_K_TRUE + i] - b[o_thk + i]) * acc
    return v


# -- the sampled controller (control.sampled.SampledPEB) -----------------------------------------------
def filtered_difference(b, a, o_y, o_y_prev, o_v, size, dt):
    """``v = a v + (1 - a) (y - y_prev) / dt``; an entry below ``TINY`` becomes (signed) zero, as in
    ``SampledPEB._filtered_difference`` (no subnormal state at rest)."""
    g = (1.0 - a) / dt
    for i in range(size):
        v = b[o_v + i] * a + (b[o_y + i] - b[o_y_prev + i]) * g
        if abs(v) < TINY:
            v *= 0.0
        b[o_v + i] = v


def controller_init(b):
    """``SampledPEB.init`` at the measured ``M_Q``, ``M_X`` (estimates already in ``TH_D``, ``TH_K``)."""
    for i in range(N):
        b[Q_PREV + i] = b[M_Q + i]
        b[QD_EST + i] = 0.0
        b[TAU + i] = 0.0
    for i in range(MT):
        b[X_PREV + i] = b[M_X + i]
        b[XD_SEN + i] = 0.0
        b[XD_PP + i] = 0.0
        b[XDD_PE + i] = 0.0
    b[FIRST] = 1.0
    task_state(b, M_Q, QD_EST, X_PREV, XD_SEN, X_EST, XD_EST)


def controller_step(b):
    """``SampledPEB.step``: torque into ``TAU`` from the measurement slots; False if ``J_hat`` is singular."""
    dt = b[DT]
    if b[FIRST] != 0.0:
        for i in range(MT):
            b[XD_PP + i] = b[M_XDP + i]
        b[FIRST] = 0.0
    if b[MEAS_VEL] != 0.0:
        for i in range(N):
            b[QD_EST + i] = b[M_QD + i]
        for i in range(MT):
            b[XD_SEN + i] = b[M_XD + i]
    else:
        filtered_difference(b, b[A_V], M_Q, Q_PREV, QD_EST, N, dt)
        filtered_difference(b, b[A_V], M_X, X_PREV, XD_SEN, MT, dt)
    for i in range(N):
        b[Q_PREV + i] = b[M_Q + i]
    for i in range(MT):
        b[X_PREV + i] = b[M_X + i]
    task_state(b, M_Q, QD_EST, M_X, XD_SEN, X_EST, XD_EST)
    if b[PEER] != 0.0:
        filtered_difference(b, b[A_A], M_XDP, XD_PP, XDD_PE, MT, dt)
    for i in range(MT):
        b[XD_PP + i] = b[M_XDP + i]
    if not prepare(b, M_Q, QD_EST, X_EST, XD_EST, M_XP, M_XDP, TH_D, TH_K, False):
        return False
    finish(b, M_Q, QD_EST, XDD_PE, TH_D)
    for j in range(PD):  # forward Euler, then projection by clipping
        b[TH_D + j] += b[THD_DOT + j] * dt
        if b[PROJ_D] != 0.0:
            b[TH_D + j] = min(max(b[TH_D + j], b[PD_LO + j]), b[PD_HI + j])
    for j in range(W):
        b[TH_K + j] += b[THK_DOT + j] * dt
        if b[PROJ_K] != 0.0:
            b[TH_K + j] = min(max(b[TH_K + j], b[PK_LO + j]), b[PK_HI + j])
    for i in range(N):
        tau = b[TAU_W + i]
        if b[SAT] != 0.0:
            tau = min(max(tau, -b[TAU_MAX + i]), b[TAU_MAX + i])
        b[TAU + i] = tau
    return True


# -- plant, sensors and the true task signals (sim.sampled, sim.friction) ------------------------------
def interp(b, a, t):
    """The piecewise-linear force's axis ``a`` at ``t`` [s], as ``np.interp`` computes it (held outside)."""
    n = int(b[PW_N])
    if t < b[PW_T]:
        return b[PW_V + a]
    if t >= b[PW_T + n - 1]:
        return b[PW_V + (n - 1) * MT + a]
    j = 0
    while b[PW_T + j + 1] <= t:
        j += 1
    y0 = b[PW_V + j * MT + a]
    if b[PW_T + j] == t:
        return y0
    slope = (b[PW_V + (j + 1) * MT + a] - y0) / (b[PW_T + j + 1] - b[PW_T + j])
    return slope * (t - b[PW_T + j]) + y0


def p_at(b, t):
    """True values at time ``t`` into ``P_T``: ``P`` with ``f*(t)`` in its slots."""
    for i in range(NP):
        b[P_T + i] = b[P + i]
    for a in range(MT):
        idx = int(b[F_IDX + a])
        if idx >= 0:  # a zero amplitude adds exactly 0.0: skip the cosine
            amp = b[F_A + a]
            if b[PW_N] > 0.0:  # OffsetForce(PiecewiseLinearForce): base(t) + offset
                b[P_T + idx] = interp(b, a, t) + b[F_C + a]
            else:
                b[P_T + idx] = b[F_C + a] + amp * (1.0 - math.cos(b[F_OMEGA] * t)) if amp != 0.0 else b[F_C + a]


def wall_force(b, o_q, o_qd, o_f):
    """The wall's force ``f_e`` [N] (``sim.contact.PenaltyWall.force``) at the joint state ``(o_q, o_qd)``
    into ``o_f``, with the true kinematics at ``P_T``; leaves ``J`` in ``WALL_JS``."""
    k_h(b, o_q, P_T, WALL_XS)
    k_J(b, o_q, P_T, WALL_JS)
    mat_vec(b, WALL_JS, MT, N, o_qd, WALL_XDS)
    for i in range(MT):
        b[o_f + i] = 0.0
    a = int(b[WALL_AXIS])
    side = b[WALL_SIDE]
    pen = side * (b[WALL_XS + a] - b[WALL_POS])
    if pen <= 0.0:
        return
    f_n = max(0.0, b[WALL_K] * pen + b[WALL_B] * side * b[WALL_XDS + a])
    b[o_f + a] = side * f_n
    speed2 = 0.0
    for i in range(MT):
        if i != a:
            speed2 += b[WALL_XDS + i] * b[WALL_XDS + i]
    if b[WALL_MU] != 0.0 and speed2 > 0.0:
        speed = math.sqrt(speed2)
        g = b[WALL_MU] * f_n * math.tanh(speed / b[WALL_VC]) / speed
        for i in range(MT):
            if i != a:
                b[o_f + i] = g * b[WALL_XDS + i]


def acceleration(b, o_q, o_qd, o_qdd):
    """``qdd = M^-1 (tau - C qd - G + tau_friction - J^T f_wall)`` at ``P_T`` with the held torque ``TAU``
    (the wall's term where ``WALL_ON``); False if singular.  On the RNEA path ``C qd + G`` is one kernel,
    ``k_bias``."""
    k_M(b, o_q, P_T, MM)
    if FUSED_TASK:  # the RNEA path: C qd + G by one recursion into GG (C's n recursions skipped)
        k_bias(b, o_q, o_qd, P_T, GG)
    else:
        k_C(b, o_q, o_qd, P_T, CC)
        k_G(b, o_q, P_T, GG)
    for i in range(N):
        acc = 0.0
        if not FUSED_TASK:
            for j in range(N):
                acc += b[CC + i * N + j] * b[o_qd + j]
        v = b[o_qd + i]
        friction = -b[B_V + i] * v
        if b[F_COUL + i] != 0.0:
            friction -= b[F_COUL + i] * math.tanh(v / b[V_C])
        b[RHS + i] = b[TAU + i] - acc - b[GG + i] + friction
    if b[WALL_ON] != 0.0:  # - J^T f_e
        wall_force(b, o_q, o_qd, WALL_FS)
        _add_jacobian_transpose(b, WALL_JS, WALL_FS, -1.0)
    if b[HAND_ON] != 0.0:  # + J^T f_hand
        hand_force(b, o_q, o_qd)
        _add_jacobian_transpose(b, H_J, HAND_F, 1.0)
    return spd_solve(b, MM, RHS, o_qdd)


def _add_jacobian_transpose(b, o_J, o_f, sign):
    """``RHS += sign J^T f`` for a task force ``f`` (``J`` of shape (MT, N) at ``o_J``)."""
    for i in range(N):
        acc = 0.0
        for a in range(MT):
            acc += b[o_J + a * N + i] * b[o_f + a]
        b[RHS + i] += sign * acc


def hand_force(b, o_q, o_qd):
    """The hand's force ``k (x_hand - x) - b xd`` [N] at a joint state into ``HAND_F`` (and ``H_J = J``)."""
    k_h(b, o_q, P_T, H_X)
    k_J(b, o_q, P_T, H_J)
    mat_vec(b, H_J, MT, N, o_qd, H_XD)
    for a in range(MT):
        b[HAND_F + a] = b[HAND_K] * (b[HAND_X + a] - b[H_X + a]) - b[HAND_B] * b[H_XD + a]


def _stage(b, o_q, o_qd, o_kq, o_kv, h):
    for i in range(N):
        b[SQ + i] = b[o_q + i] + h * b[o_kq + i]
        b[SQD + i] = b[o_qd + i] + h * b[o_kv + i]


def rk4(b, t, h):
    """One classical Runge-Kutta step of length ``h`` of the plant state ``Q, QD`` (as ``sim.sampled._rk4``)."""
    ok = True
    p_at(b, t)
    for i in range(N):
        b[K1Q + i] = b[QD + i]
    ok &= acceleration(b, Q, QD, K1V)
    p_at(b, t + h / 2)
    _stage(b, Q, QD, K1Q, K1V, h / 2)
    for i in range(N):
        b[K2Q + i] = b[SQD + i]
    ok &= acceleration(b, SQ, SQD, K2V)
    _stage(b, Q, QD, K2Q, K2V, h / 2)
    for i in range(N):
        b[K3Q + i] = b[SQD + i]
    ok &= acceleration(b, SQ, SQD, K3V)
    p_at(b, t + h)
    _stage(b, Q, QD, K3Q, K3V, h)
    for i in range(N):
        b[K4Q + i] = b[SQD + i]
    ok &= acceleration(b, SQ, SQD, K4V)
    for i in range(N):
        b[Q + i] = b[Q + i] + h / 6 * (b[K1Q + i] + 2 * b[K2Q + i] + 2 * b[K3Q + i] + b[K4Q + i])
        b[QD + i] = b[QD + i] + h / 6 * (b[K1V + i] + 2 * b[K2V + i] + 2 * b[K3V + i] + b[K4V + i])
    return ok


def advance(b, t, dt, substeps):
    """Hold ``TAU`` over ``[t, t + dt)``: ``substeps`` RK4 steps; False if the state is no longer finite."""
    h = dt / substeps
    ok = True
    for i in range(substeps):
        ok &= rk4(b, t + i * h, h)
    for i in range(N):
        ok &= math.isfinite(b[Q + i]) and math.isfinite(b[QD + i])
    return ok


def true_task(b, t):
    """``P_T``, ``x = h(q)``, ``J``, ``xd = J qd`` of the true plant at ``t``, and the wall's force there into
    ``WALL_F`` (with a wall)."""
    p_at(b, t)
    k_h(b, Q, P_T, X_T)
    k_J(b, Q, P_T, J_T)
    mat_vec(b, J_T, MT, N, QD, XD_T)
    if b[WALL_ON] != 0.0:
        wall_force(b, Q, QD, WALL_F)


def sense(b, noise, o_noise):
    """Encoder quantization and noise on ``q``, noise on ``x`` (``SensorModel.read``) into the measurement slots.

    ``noise[o_noise:]`` holds standard normal draws: ``N`` for the joints (if their std > 0), then ``MT``
    for the task sensor (if its std > 0), in the order NumPy's generator draws them in ``sim.sampled``.
    Returns the offset after the draws used.
    """
    step = b[ENC]
    for i in range(N):
        v = b[Q + i]
        b[M_Q + i] = np.rint(v / step) * step if step > 0.0 else v
    if b[J_NOISE] > 0.0:
        for i in range(N):
            b[M_Q + i] = b[M_Q + i] + (0.0 + b[J_NOISE] * noise[o_noise + i])
        o_noise += N
    for i in range(MT):
        b[M_X + i] = b[X_T + i]
    if b[T_NOISE] > 0.0:
        for i in range(MT):
            b[M_X + i] = b[X_T + i] + (0.0 + b[T_NOISE] * noise[o_noise + i])
        o_noise += MT
    for i in range(N):
        b[M_QD + i] = b[QD + i]
    for i in range(MT):
        b[M_XD + i] = b[XD_T + i]
    return o_noise


def noise_per_sample(b):
    """How many standard normal draws :func:`sense` uses per sample."""
    return (N if b[J_NOISE] > 0.0 else 0) + (MT if b[T_NOISE] > 0.0 else 0)


def record(b, t, o_xp, o_xdp, rec, row, col):
    """Write this side's signals (:data:`RECORD`) at ``t`` into ``rec[row, col:]`` (as ``sim.sampled._record``).

    ``o_xp``, ``o_xdp``: the peer's *true* task position and velocity, copied into this buffer.
    Returns this side's Lyapunov term.
    """
    p_at(b, t)
    acceleration(b, Q, QD, QDD)  # leaves the true M in MM
    k_J_dot(b, Q, QD, P_T, JD_T)
    mat_vec(b, J_T, MT, N, QDD, XDD_T)
    mat_vec(b, JD_T, MT, N, QD, TM)
    for i in range(MT):
        b[XDD_T + i] += b[TM + i]
    k_theta_d(b, P_T, TH_D_TRUE)
    k_theta_k(b, P_T, TH_K_TRUE)
    prepare(b, Q, QD, X_T, XD_T, o_xp, o_xdp, TH_D, TH_K, False)
    v = lyapunov(b, TH_D, TH_K)
    c = col
    for o, size in ((Q, N), (QD, N), (QDD, N), (X_T, MT), (XD_T, MT), (XDD_T, MT), (TAU, N), (S, N)):
        for i in range(size):
            rec[row, c + i] = b[o + i]
        c += size
    rec[row, c] = v
    c += 1
    for o, size in ((TH_D, PD), (TH_K, W), (TH_D_TRUE, PD)):
        for i in range(size):
            rec[row, c + i] = b[o + i]
        c += size
    m_i, b_i, k_i = b[IMP], b[IMP + 1], b[IMP + 2]
    if b[WALL_ON] != 0.0:  # the wall's force at the sample state (true_task), as Plant.interaction_force
        for a in range(MT):
            rec[row, c + a] = b[WALL_F + a]
        return v
    for a in range(MT):
        idx = int(b[F_IDX + a])
        f_star = b[P_T + idx] if idx >= 0 else 0.0  # f*(t), put into P_T by p_at
        imp = b[IMP_AXES + a] * (m_i * b[XDD_T + a] + b_i * b[XD_T + a] + k_i * b[X_T + a])
        rec[row, c + a] = f_star - imp if b[OPERATOR] != 0.0 else f_star + imp
    return v


#: Small functions Numba inlines into their callers (a call per matrix-vector product would dominate).
INLINE = (
    "k_M",
    "k_C",
    "k_G",
    "k_h",
    "k_J",
    "mat_vec",
    "mat_t_vec",
    "p_at",
    "interp",
    "_stage",
    "acceleration",
    "solve",
    "_pivot",
    "filtered_difference",
    "rate_projection",
    "task_state",
    "basis_times",
    "basis_combination",
)


def controller_step_packed(b, y):
    """:func:`controller_step` from one packed measurement ``y = (q, x, x_peer, xd_peer[, qd, xd])``."""
    o = 0
    for off, size in ((M_Q, N), (M_X, MT), (M_XP, MT), (M_XDP, MT)):
        for i in range(size):
            b[off + i] = y[o + i]
        o += size
    measured = y.size >= N + 3 * MT + N + MT
    b[MEAS_VEL] = 1.0 if measured else 0.0
    if measured:
        for off, size in ((M_QD, N), (M_XD, MT)):
            for i in range(size):
                b[off + i] = y[o + i]
            o += size
    return controller_step(b)
