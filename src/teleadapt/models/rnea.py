"""Numeric dynamics of a serial chain with known geometry: recursive Newton-Euler, its regressor, Jacobians.

Where a chain's geometry is known and only its inertial values (and the tool offset) are uncertain, the
dynamic regressor is the classical inertial one (Atkeson, An, Hollerbach 1986) and is computed here in
O(n^2) floating-point operations, with nothing derived symbolically: a 7-joint arm costs no compile time
of its own (these functions are compiled once, for every robot, and cached by Numba).

Conventions (as :mod:`teleadapt.models.chain`): joint ``i``'s frame is ``T_i = T_{i-1} Trans(trans_i)
Rot(rot_i) Rot(axis_i, q_i)``; link ``i``'s ten standard inertial values ``pi_i = (m, m c_x, m c_y, m c_z,
I_xx, I_xy, I_xz, I_yy, I_yz, I_zz)`` are in that frame, the inertia about its origin [kg, kg m, kg m^2].
Spatial vectors are (angular; linear) in body coordinates.

Slotine-Li form.  With body velocities ``v_i`` (from ``qd``) and reference velocities ``vr_i`` (from ``qdr``),
the reference accelerations ``ar_i = X_i ar_{i-1} + S_i qddr_i - (S_i qd_i) x vr_i`` and the body-level
factorization ``B(I, v) vr = 1/2 [v x* (I vr) + vr x* (I v) + I (v x vr)]`` give
``tau = M qddr + C(q, qd) qdr + G``.  ``B(I, v)`` is skew-symmetric (``(v x*) I + I (v x)`` is, and so is
``f`` mapped to ``v x* f`` as a matrix in ``v``) and ``B(I, v) v = v x* I v``; with ``M = sum J_i^T I_i J_i``
and ``C = sum J_i^T (B_i J_i + I_i J_dot_i)``, ``M_dot - 2 C = sum (J_dot_i^T I_i J_i - J_i^T I_i J_dot_i)
- 2 J_i^T B_i J_i`` is skew (Property 2).  It is also the Christoffel ``C`` of
:mod:`teleadapt.models.symbolic` (Echeandia and Wensing 2021), the one with ``C(q, a) b = C(q, b) a``;
tests check both on random states, and Pinocchio's regressor.

Every entry point takes the chain's constants first (:class:`ChainArrays`, unpacked), then its inputs,
then a flat ``out`` array it writes (row-major), then ``work``, scratch of at least :func:`work_size`
numbers (nothing here allocates: see "scratch" below), and returns nothing.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.core.imputils import impl_ret_borrowed
from numba.extending import intrinsic
from numba.np.arrayobj import make_array, populate_array

__all__ = ["ChainArrays", "ENTRY_POINTS", "work_size"]


class ChainArrays(NamedTuple):
    """The numbers that define one side's chain model (see the module docstring), as arrays.

    ``rot`` (n, 3, 3), ``trans`` (n, 3) [m], ``axis`` (n, 3): the joints.  ``gvec`` (3,): gravitational
    acceleration [m/s^2] in the base frame.  ``task`` (m,): tool coordinates forming the task.  ``tool0``
    (3,) [m]: the known part of the tool offset in the last link's frame; ``tool_k`` / ``tool_p`` (3,):
    where each uncertain offset coordinate sits in ``theta_k`` / ``p`` (-1: known).  ``pi_p`` (n, 10):
    where each inertial value sits in ``p``.  ``inter`` (3 + m,): where ``m, b, k, f*_1..f*_m`` of the
    operator or environment sit in ``p`` (-1: absent); ``sigma`` (1,): -1 operator, +1 environment.
    ``mono`` (r, 3): the interaction monomials ``(term, alpha, beta)``, term 0, 1, 2 for m, b, k and
    ``3 + i`` for ``f*_i``, alpha and beta 0 for the constant one or ``1 + c`` for tool coordinate ``c``
    (beta -1 for a force term).  ``cols`` (p_d,): the regressor columns kept; ``P`` (p_d, 10 n + r): the
    base parameters ``theta_d = P theta_full``.  ``iw`` (m,): the diagonal of the selection ``S`` of the
    operator's or environment's impedance, 1.0 on the task rows its ``m, b, k`` act along, 0.0 elsewhere
    (``M_i = m S``; all ones: the paper's isotropic ``M_i = m I``); ``f*`` is not weighted.
    """

    rot: np.ndarray
    trans: np.ndarray
    axis: np.ndarray
    gvec: np.ndarray
    task: np.ndarray
    tool0: np.ndarray
    tool_k: np.ndarray
    tool_p: np.ndarray
    pi_p: np.ndarray
    inter: np.ndarray
    sigma: np.ndarray
    mono: np.ndarray
    cols: np.ndarray
    P: np.ndarray
    iw: np.ndarray


# -- scratch ----------------------------------------------------------------------------------------------
# Nothing here allocates: compiled code calls these functions at every step and every RK4 stage.  Every
# entry point takes ``work``, a flat float64 array of at least :func:`work_size` numbers whose contents on
# entry do not matter; each function takes the arrays it needs from the front of the ``work`` it is given,
# as views (:func:`_view`, or a slice for a vector), and passes the rest, ``work[own:]``, to the functions
# it calls, which do the same; functions called one after another share that rest.  ``_*_size`` is a
# function's own part plus the largest of its callees'.  A compiled side passes a slot of its buffer
# (``rnea_work``, :mod:`teleadapt.fast.layout`), the Python kernels of
# :mod:`teleadapt.models.numeric_chain` a new array.
@intrinsic
def _view(typingctx, work, offset, shape):
    """``work[offset:offset + prod(shape)].reshape(shape)`` (``work`` 1-D, C-contiguous; ``shape`` a tuple of
    integers): the same view, built in place.  In compiled code ``reshape`` calls a C function of Numba's
    (``numba_attempt_nocopy_reshape``) that the optimiser cannot see into: with a dozen views per kernel
    call, views by reshape made the kernels up to 20 % slower than the small arrays they replace.  A view
    past the end of ``work`` raises IndexError."""
    if not (
        isinstance(work, types.Array)
        and work.ndim == 1
        and work.layout == "C"
        and isinstance(offset, types.Integer)
        and isinstance(shape, types.BaseTuple)
        and all(isinstance(d, types.Integer) for d in shape)
    ):
        return None
    view_type = work.copy(ndim=len(shape), layout="C")

    def codegen(context, builder, sig, args):
        work_type, offset_type, shape_type = sig.args
        ary = make_array(work_type)(context, builder, args[0])
        intp = types.intp
        start = context.cast(builder, args[1], offset_type, intp)
        dims = [
            context.cast(builder, d, t, intp)
            for d, t in zip(cgutils.unpack_tuple(builder, args[2]), shape_type, strict=True)
        ]
        size = context.get_constant(intp, 1)
        for d in dims:
            size = builder.mul(size, d)
        end = builder.add(start, size)
        outside = builder.or_(
            builder.icmp_signed("<", start, context.get_constant(intp, 0)),
            builder.icmp_signed(">", end, ary.nitems),
        )
        with builder.if_then(outside, likely=False):
            context.call_conv.return_user_exc(builder, IndexError, ("rnea: scratch (work) too small",))
        strides, stride = [], ary.itemsize
        for d in reversed(dims):
            strides.insert(0, stride)
            stride = builder.mul(stride, d)
        out = make_array(sig.return_type)(context, builder)
        populate_array(
            out,
            data=cgutils.gep_inbounds(builder, ary.data, start),
            shape=dims,
            strides=strides,
            itemsize=ary.itemsize,
            meminfo=ary.meminfo,
        )
        return impl_ret_borrowed(context, builder, sig.return_type, out._getvalue())

    return view_type(work, offset, shape), codegen


_KINEMATICS_W = 36  # _kinematics: tmp, step, zk (3,); Rf, Rj, Ra (3, 3)
_POINT_JACOBIAN_W = 12  # _point_jacobian: a, b, t1, t2 (3,)
_FORWARD_W = 45  # _forward: w, v, wr, vr, aw, al, t, s, zero (3,); Rj, Ra (3, 3)
_FULL_THETA_W = 4  # _full_theta: one_a (4,)


@njit(cache=True, inline="always")
def _tool_out_size(n):
    """The outputs of :func:`_tool_terms` (:func:`_tool_views`): P (3,), J, Jd (3, n), b (3, 3), B, Bd (3, 3, n)."""
    return 12 + 24 * n


@njit(cache=True, inline="always")
def _tool_terms_size(n):
    return 12 * n + 30 + max(_KINEMATICS_W, _POINT_JACOBIAN_W)


@njit(cache=True, inline="always")
def _rnea_size(n):
    return 33 * n + 30 + _FORWARD_W


@njit(cache=True, inline="always")
def _mass_matrix_size(n):
    return 21 * n + 42


@njit(cache=True, inline="always")
def _robot_regressor_size(n):
    return 27 * n + 198 + _FORWARD_W


@njit(cache=True, inline="always")
def _interaction_basis_size(n):
    return _tool_out_size(n) + _tool_terms_size(n)


@njit(cache=True, inline="always")
def _interaction_columns_size(n, m):
    return 8 * m * n + 13 * m + _interaction_basis_size(n)


@njit(cache=True, inline="always")
def _full_regressor_size(n, m):
    return 3 + max(_robot_regressor_size(n), _interaction_columns_size(n, m))


@njit(cache=True, inline="always")
def _interaction_matrices_size(n):
    return 3 + _tool_out_size(n) + _tool_terms_size(n)


@njit(cache=True, inline="always")
def _task_size(n):
    return 3 + _tool_out_size(n) + 3 * n + 3 + _tool_terms_size(n)


@njit(cache=True, inline="always")
def _regressor_size(n, m, r):
    return 2 * n + n * (10 * n + r) + _full_regressor_size(n, m)


@njit(cache=True, inline="always")
def _regressor_apply_size(n, m, r):
    return 2 * (10 * n + r) + 33 * n + 216 + n * r + max(_FORWARD_W, _interaction_columns_size(n, m))


@njit(cache=True, inline="always")
def _theta_d_size(n, r):
    return 10 * n + r + _FULL_THETA_W


@njit(cache=True, inline="always")
def _dynamics_size(n, m):
    rest = max(_rnea_size(n), _interaction_matrices_size(n), _mass_matrix_size(n))
    return 13 * n + 3 * n * n + 3 * m * n + 3 * m + 6 + rest


def work_size(n: int, m: int, r: int) -> int:
    """Numbers of scratch (``work``) that every entry point needs for a chain of ``n`` joints, ``m`` task
    coordinates and ``r`` interaction monomials (``ChainArrays.mono``'s rows): the largest entry point's."""
    return int(
        max(
            _task_size(n),
            _regressor_size(n, m, r),
            _regressor_apply_size(n, m, r),
            _theta_d_size(n, r),
            _dynamics_size(n, m),
        )
    )


# -- small vector helpers ---------------------------------------------------------------------------------
# Products are loops, not ``@``: in compiled code ``@`` calls BLAS, whose per-call overhead (about 0.2 us)
# made a 6-joint arm's task kernel cost 5 us for some forty 3 x 3 products.
@njit(cache=True)
def _mm(A, B, out):
    """``out = A @ B`` for small matrices (``out`` must not be ``A`` or ``B``)."""
    out[:, :] = 0.0
    for i in range(A.shape[0]):
        for k in range(A.shape[1]):
            a = A[i, k]
            for j in range(B.shape[1]):
                out[i, j] += a * B[k, j]


@njit(cache=True)
def _mv(A, x, out):
    """``out = A @ x`` for a small matrix and a vector (``out`` must not be ``x``)."""
    for i in range(A.shape[0]):
        acc = 0.0
        for k in range(A.shape[1]):
            acc += A[i, k] * x[k]
        out[i] = acc


@njit(cache=True, inline="always")
def _cross(a, b, out):
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]


@njit(cache=True, inline="always")
def _mm3(A, B, out):
    """``out = A @ B`` for 3 x 3 matrices (``out`` must not be ``A`` or ``B``)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit(cache=True, inline="always")
def _mv3(A, x, out):
    """``out = A @ x`` for a 3 x 3 matrix (``out`` must not be ``x``)."""
    for i in range(3):
        out[i] = A[i, 0] * x[0] + A[i, 1] * x[1] + A[i, 2] * x[2]


@njit(cache=True, inline="always")
def _rotate_in_place(E, x, t):
    """``x = E (x - t)`` in place, for 3-vectors."""
    a0, a1, a2 = x[0] - t[0], x[1] - t[1], x[2] - t[2]
    for i in range(3):
        x[i] = E[i, 0] * a0 + E[i, 1] * a1 + E[i, 2] * a2


@njit(cache=True, inline="always")
def _joint_rotation_into(rot, axis, q, Ra, out):
    """``out = rot @ Rot(axis, q)`` (Rodrigues), the joint frame's orientation in its parent frame;
    ``Ra`` (3, 3) is scratch."""
    s, c = np.sin(q), np.cos(q)
    kx, ky, kz = axis[0], axis[1], axis[2]
    v = 1.0 - c
    Ra[0, 0] = c + kx * kx * v
    Ra[0, 1] = kx * ky * v - kz * s
    Ra[0, 2] = kx * kz * v + ky * s
    Ra[1, 0] = ky * kx * v + kz * s
    Ra[1, 1] = c + ky * ky * v
    Ra[1, 2] = ky * kz * v - kx * s
    Ra[2, 0] = kz * kx * v - ky * s
    Ra[2, 1] = kz * ky * v + kx * s
    Ra[2, 2] = c + kz * kz * v
    _mm3(rot, Ra, out)


# -- kinematics in the base frame -------------------------------------------------------------------------
@njit(cache=True)
def _kinematics(rot, trans, axis, q, qd, z, o, zd, od, R, p, w, pd, work):
    """World axes ``z`` (n, 3), joint origins ``o`` (n, 3), their rates ``zd``, ``od``, and the last link's
    orientation ``R`` (3, 3), origin ``p`` (3,), angular velocity ``w`` (3,) and origin velocity ``pd``,
    written into those arrays."""
    n = rot.shape[0]
    # work: tmp, step, zk (3,); Rf, Rj, Ra (3, 3)
    vecs = _view(work, 0, (3, 3))
    tmp, step, zk = vecs[0], vecs[1], vecs[2]
    mats = _view(work, 9, (3, 3, 3))
    Rf, Rj, Ra = mats[0], mats[1], mats[2]
    for r in range(3):
        for c in range(3):
            R[r, c] = 1.0 if r == c else 0.0
        p[r] = 0.0
        w[r] = 0.0
        pd[r] = 0.0
    for k in range(n):
        _mv3(R, trans[k], step)
        _cross(w, step, tmp)
        for r in range(3):
            o[k, r] = p[r] + step[r]
            od[k, r] = pd[r] + tmp[r]
        _mm3(R, rot[k], Rf)
        _mv3(Rf, axis[k], zk)
        _cross(w, zk, tmp)
        for r in range(3):
            z[k, r] = zk[r]
            zd[k, r] = tmp[r]
            p[r] = o[k, r]
            pd[r] = od[k, r]
            w[r] += zk[r] * qd[k]
        _joint_rotation_into(rot[k], axis[k], q[k], Ra, Rj)
        _mm3(R, Rj, Rf)
        for r in range(3):
            for c in range(3):
                R[r, c] = Rf[r, c]


@njit(cache=True, inline="always")
def _point_jacobian(z, o, zd, od, P, Pd, J, Jd, work):
    """``J`` (3, n) of a point ``P`` rigidly attached to the last link (velocity ``Pd``) and ``J_dot``."""
    n = z.shape[0]
    # work: a, b, t1, t2 (3,)
    vecs = _view(work, 0, (4, 3))
    a, b, t1, t2 = vecs[0], vecs[1], vecs[2], vecs[3]
    for k in range(n):
        for r in range(3):
            a[r] = P[r] - o[k, r]
            b[r] = Pd[r] - od[k, r]
        _cross(z[k], a, t1)
        for r in range(3):
            J[r, k] = t1[r]
        _cross(zd[k], a, t1)
        _cross(z[k], b, t2)
        for r in range(3):
            Jd[r, k] = t1[r] + t2[r]


@njit(cache=True, inline="always")
def _tool_offset(tool0, tool_idx, vec, out):
    """``out`` (3,): the tool offset, ``tool0`` with coordinate ``c`` replaced by ``vec[tool_idx[c]]`` where
    ``tool_idx[c] >= 0``."""
    for c in range(3):
        out[c] = vec[tool_idx[c]] if tool_idx[c] >= 0 else tool0[c]


@njit(cache=True, inline="always")
def _tool_views(work, n):
    """The outputs of :func:`_tool_terms` as views of ``work[:_tool_out_size(n)]``: P, J, Jd, b, B, Bd."""
    P = work[0:3]
    J = _view(work, 3, (3, n))
    Jd = _view(work, 3 + 3 * n, (3, n))
    b = _view(work, 3 + 6 * n, (3, 3))
    B = _view(work, 12 + 6 * n, (3, 3, n))
    Bd = _view(work, 12 + 15 * n, (3, 3, n))
    return P, J, Jd, b, B, Bd


@njit(cache=True)
def _tool_terms(rot, trans, axis, q, qd, a, P, J, Jd, b, B, Bd, work):
    """Task-frame-free tool quantities at offset ``a``, written into: ``P`` position (3,), ``J`` (3, n),
    ``Jd`` J_dot (3, n), and the offset basis: ``b`` (3, 3) with column c = R e_c, ``B`` (3, 3, n) = d b_c / dq,
    ``Bd`` its rate (:func:`_tool_views` carves them)."""
    n = rot.shape[0]
    # work: z, o, zd, od (n, 3); p, w, pd, Ra, tmp, Pd, bc, bcd, t1, t2 (3,); then _kinematics' or
    # _point_jacobian's
    z = _view(work, 0, (n, 3))
    o = _view(work, 3 * n, (n, 3))
    zd = _view(work, 6 * n, (n, 3))
    od = _view(work, 9 * n, (n, 3))
    vecs = _view(work, 12 * n, (10, 3))
    p, w, pd, Ra, tmp = vecs[0], vecs[1], vecs[2], vecs[3], vecs[4]
    Pd, bc, bcd, t1, t2 = vecs[5], vecs[6], vecs[7], vecs[8], vecs[9]
    rest = work[12 * n + 30 :]
    R = b  # the last link's orientation: its columns are the offset basis
    _kinematics(rot, trans, axis, q, qd, z, o, zd, od, R, p, w, pd, rest)
    _mv(R, a, Ra)
    _cross(w, Ra, tmp)
    for r in range(3):
        P[r] = p[r] + Ra[r]
        Pd[r] = pd[r] + tmp[r]
    _point_jacobian(z, o, zd, od, P, Pd, J, Jd, rest)
    for c in range(3):
        for r in range(3):
            bc[r] = R[r, c]
        _cross(w, bc, bcd)
        for k in range(n):
            _cross(z[k], bc, t1)
            for r in range(3):
                B[c, r, k] = t1[r]
            _cross(zd[k], bc, t1)
            _cross(z[k], bcd, t2)
            for r in range(3):
                Bd[c, r, k] = t1[r] + t2[r]


# -- recursive Newton-Euler (Slotine-Li form) -------------------------------------------------------------
@njit(cache=True)
def _forward(rot, trans, axis, q, qd, qdr, qddr, g, V, VR, AR, E, work):
    """Body velocities ``V``, reference velocities ``VR`` and reference accelerations ``AR`` of every link:
    (n, 6) each, and the parent-to-child rotations ``E`` (n, 3, 3), written into those arrays."""
    n = rot.shape[0]
    # work: w, v, wr, vr, aw, al, t, s, zero (3,); Rj, Ra (3, 3)
    vecs = _view(work, 0, (9, 3))
    w, v, wr, vr, aw = vecs[0], vecs[1], vecs[2], vecs[3], vecs[4]
    al, t, s, zero = vecs[5], vecs[6], vecs[7], vecs[8]
    mats = _view(work, 27, (2, 3, 3))
    Rj, Ra = mats[0], mats[1]
    for r in range(3):
        w[r] = 0.0
        v[r] = 0.0
        wr[r] = 0.0
        vr[r] = 0.0
        aw[r] = 0.0
        al[r] = -g[r]
        zero[r] = 0.0
    for i in range(n):
        _joint_rotation_into(rot[i], axis[i], q[i], Ra, Rj)
        for a in range(3):
            for b in range(3):
                E[i, a, b] = Rj[b, a]
        Ei = E[i]
        r_ = trans[i]
        _cross(r_, w, t)
        _rotate_in_place(Ei, v, t)
        _cross(r_, wr, t)
        _rotate_in_place(Ei, vr, t)
        _cross(r_, aw, t)
        _rotate_in_place(Ei, al, t)
        _rotate_in_place(Ei, w, zero)
        _rotate_in_place(Ei, wr, zero)
        _rotate_in_place(Ei, aw, zero)
        for c in range(3):
            w[c] += axis[i, c] * qd[i]
            wr[c] += axis[i, c] * qdr[i]
            aw[c] += axis[i, c] * qddr[i]
            s[c] = axis[i, c] * qd[i]
        # ar -= (S qd) x vr   (motion cross product; S qd has no linear part)
        _cross(s, wr, t)
        for c in range(3):
            aw[c] -= t[c]
        _cross(s, vr, t)
        for c in range(3):
            al[c] -= t[c]
        for c in range(3):
            V[i, c], V[i, 3 + c] = w[c], v[c]
            VR[i, c], VR[i, 3 + c] = wr[c], vr[c]
            AR[i, c], AR[i, 3 + c] = aw[c], al[c]


@njit(cache=True, inline="always")
def _inertia_times(pi, x, out):
    """``out = I(pi) x`` for a spatial motion vector ``x`` (angular; linear)."""
    m, hx, hy, hz = pi[0], pi[1], pi[2], pi[3]
    ixx, ixy, ixz, iyy, iyz, izz = pi[4], pi[5], pi[6], pi[7], pi[8], pi[9]
    w0, w1, w2, v0, v1, v2 = x[0], x[1], x[2], x[3], x[4], x[5]
    out[0] = ixx * w0 + ixy * w1 + ixz * w2 + hy * v2 - hz * v1
    out[1] = ixy * w0 + iyy * w1 + iyz * w2 + hz * v0 - hx * v2
    out[2] = ixz * w0 + iyz * w1 + izz * w2 + hx * v1 - hy * v0
    out[3] = m * v0 + w1 * hz - w2 * hy
    out[4] = m * v1 + w2 * hx - w0 * hz
    out[5] = m * v2 + w0 * hy - w1 * hx


@njit(cache=True, inline="always")
def _inertia_regressor(x, K):
    """``K`` (6, 10) with ``I(pi) x = K pi``."""
    w0, w1, w2, v0, v1, v2 = x[0], x[1], x[2], x[3], x[4], x[5]
    K[:, :] = 0.0
    K[0, 2], K[0, 3], K[0, 4], K[0, 5], K[0, 6] = v2, -v1, w0, w1, w2
    K[1, 3], K[1, 1], K[1, 5], K[1, 7], K[1, 8] = v0, -v2, w0, w1, w2
    K[2, 1], K[2, 2], K[2, 6], K[2, 8], K[2, 9] = v1, -v0, w0, w1, w2
    K[3, 0], K[3, 3], K[3, 2] = v0, w1, -w2
    K[4, 0], K[4, 1], K[4, 3] = v1, w2, -w0
    K[5, 0], K[5, 2], K[5, 1] = v2, w0, -w1


@njit(cache=True, inline="always")
def _force_cross(x, F, out):
    """``out = x x* F`` (spatial force cross product): (w x n + v x f; w x f)."""
    w0, w1, w2, v0, v1, v2 = x[0], x[1], x[2], x[3], x[4], x[5]
    n0, n1, n2, f0, f1, f2 = F[0], F[1], F[2], F[3], F[4], F[5]
    out[0] = w1 * n2 - w2 * n1 + v1 * f2 - v2 * f1
    out[1] = w2 * n0 - w0 * n2 + v2 * f0 - v0 * f2
    out[2] = w0 * n1 - w1 * n0 + v0 * f1 - v1 * f0
    out[3] = w1 * f2 - w2 * f1
    out[4] = w2 * f0 - w0 * f2
    out[5] = w0 * f1 - w1 * f0


@njit(cache=True, inline="always")
def _motion_cross(x, y, out):
    """``out = x x y`` (spatial motion cross product): (w x wy; w x vy + v x wy)."""
    w0, w1, w2, v0, v1, v2 = x[0], x[1], x[2], x[3], x[4], x[5]
    a0, a1, a2, b0, b1, b2 = y[0], y[1], y[2], y[3], y[4], y[5]
    out[0] = w1 * a2 - w2 * a1
    out[1] = w2 * a0 - w0 * a2
    out[2] = w0 * a1 - w1 * a0
    out[3] = w1 * b2 - w2 * b1 + v1 * a2 - v2 * a1
    out[4] = w2 * b0 - w0 * b2 + v2 * a0 - v0 * a2
    out[5] = w0 * b1 - w1 * b0 + v0 * a1 - v1 * a0


@njit(cache=True, inline="always")
def _to_parent(E, r, F, out):
    """A spatial force from child to parent coordinates: ``f_p = E^T f``, ``n_p = E^T n + r x f_p``."""
    for a in range(3):
        out[a] = E[0, a] * F[0] + E[1, a] * F[1] + E[2, a] * F[2]
        out[3 + a] = E[0, a] * F[3] + E[1, a] * F[4] + E[2, a] * F[5]
    f0, f1, f2 = out[3], out[4], out[5]
    out[0] += r[1] * f2 - r[2] * f1
    out[1] += r[2] * f0 - r[0] * f2
    out[2] += r[0] * f1 - r[1] * f0


@njit(cache=True, inline="always")
def _body_regressor(v, vr, ar, U, K1, K2, col, tmp, vxv):
    """``U`` (6, 10) with ``U pi = I ar + 1/2 [v x* (I vr) + vr x* (I v) + I (v x vr)]``: one link's
    Slotine-Li regressor at body level (module docstring); ``K1``, ``K2`` (6, 10), ``col``, ``tmp``,
    ``vxv`` (6,) are scratch."""
    _inertia_regressor(ar, U)
    _inertia_regressor(vr, K1)
    _inertia_regressor(v, K2)
    _motion_cross(v, vr, vxv)
    for c in range(10):
        for k in range(6):
            col[k] = K1[k, c]
        _force_cross(v, col, tmp)
        for k in range(6):
            U[k, c] += 0.5 * tmp[k]
        for k in range(6):
            col[k] = K2[k, c]
        _force_cross(vr, col, tmp)
        for k in range(6):
            U[k, c] += 0.5 * tmp[k]
    _inertia_regressor(vxv, K1)
    for k in range(6):
        for c in range(10):
            U[k, c] += 0.5 * K1[k, c]


@njit(cache=True)
def _rnea(rot, trans, axis, pi, q, qd, qdr, qddr, g, tau, work):
    """``tau = M qddr + C(q, qd) qdr + G`` of the chain with inertial values ``pi`` (n, 10); gravity ``g``."""
    n = rot.shape[0]
    # work: V, VR, AR, F (n, 6), E (n, 3, 3), a, b, c, vxv, up (6,); then _forward's
    V = _view(work, 0, (n, 6))
    VR = _view(work, 6 * n, (n, 6))
    AR = _view(work, 12 * n, (n, 6))
    F = _view(work, 18 * n, (n, 6))
    E = _view(work, 24 * n, (n, 3, 3))
    vecs = _view(work, 33 * n, (5, 6))
    a, b, c, vxv, up = vecs[0], vecs[1], vecs[2], vecs[3], vecs[4]
    _forward(rot, trans, axis, q, qd, qdr, qddr, g, V, VR, AR, E, work[33 * n + 30 :])
    for i in range(n):  # every row of F is set here before the backward pass adds to it
        _inertia_times(pi[i], AR[i], a)
        _inertia_times(pi[i], VR[i], b)
        _force_cross(V[i], b, c)
        for k in range(6):
            F[i, k] = a[k] + 0.5 * c[k]
        _inertia_times(pi[i], V[i], b)
        _force_cross(VR[i], b, c)
        _motion_cross(V[i], VR[i], vxv)
        _inertia_times(pi[i], vxv, a)
        for k in range(6):
            F[i, k] += 0.5 * (c[k] + a[k])
    for i in range(n - 1, -1, -1):
        tau[i] = axis[i, 0] * F[i, 0] + axis[i, 1] * F[i, 1] + axis[i, 2] * F[i, 2]
        if i > 0:
            _to_parent(E[i], trans[i], F[i], up)
            for k in range(6):
                F[i - 1, k] += up[k]


@njit(cache=True)
def _mass_matrix(rot, trans, axis, pi, q, M, work):
    """``M(q)`` (n, n) of the chain: column ``j`` is :func:`_rnea` at rest without gravity and ``qddr = e_j``,
    with the joint rotations computed once instead of once per column, and the terms that vanish at rest
    (every velocity product, the accelerations of the links before ``j``) left out: the same numbers
    (zeros aside, whose sign may differ) in a fraction of the time."""
    n = rot.shape[0]
    # work: E (n, 3, 3), AR, F (n, 6), aw, al, t, zero (3,), Rj, Ra (3, 3), a, up (6,)
    E = _view(work, 0, (n, 3, 3))
    AR = _view(work, 9 * n, (n, 6))
    F = _view(work, 15 * n, (n, 6))
    vecs = _view(work, 21 * n, (4, 3))
    aw, al, t, zero = vecs[0], vecs[1], vecs[2], vecs[3]
    mats = _view(work, 21 * n + 12, (2, 3, 3))
    Rj, Ra = mats[0], mats[1]
    six = _view(work, 21 * n + 30, (2, 6))
    a, up = six[0], six[1]
    for i in range(n):  # as _forward
        _joint_rotation_into(rot[i], axis[i], q[i], Ra, Rj)
        for r in range(3):
            for c in range(3):
                E[i, r, c] = Rj[c, r]
    for r in range(3):
        zero[r] = 0.0
    for j in range(n):
        for r in range(3):
            aw[r] = 0.0
            al[r] = 0.0
        for i in range(j, n):  # _forward's accelerations; links before j stay at rest
            _cross(trans[i], aw, t)
            _rotate_in_place(E[i], al, t)
            _rotate_in_place(E[i], aw, zero)
            if i == j:
                for c in range(3):
                    aw[c] += axis[i, c]
            for c in range(3):
                AR[i, c], AR[i, 3 + c] = aw[c], al[c]
        for i in range(n):  # _rnea's body forces, I a (zero before link j)
            if i < j:
                for k in range(6):
                    F[i, k] = 0.0
            else:
                _inertia_times(pi[i], AR[i], a)
                for k in range(6):
                    F[i, k] = a[k]
        for i in range(n - 1, -1, -1):  # _rnea's backward pass
            M[i, j] = axis[i, 0] * F[i, 0] + axis[i, 1] * F[i, 1] + axis[i, 2] * F[i, 2]
            if i > 0:
                _to_parent(E[i], trans[i], F[i], up)
                for k in range(6):
                    F[i - 1, k] += up[k]


@njit(cache=True)
def _robot_regressor(rot, trans, axis, q, qd, qdr, qddr, g, Y, work):
    """``Y`` (n, 10 n): ``Y pi = M qddr + C qdr + G`` for the stacked inertial values ``pi``."""
    n = rot.shape[0]
    # work: V, VR, AR (n, 6), E (n, 3, 3), U, K1, K2 (6, 10), col, tmp, vxv (6,); then _forward's
    V = _view(work, 0, (n, 6))
    VR = _view(work, 6 * n, (n, 6))
    AR = _view(work, 12 * n, (n, 6))
    E = _view(work, 18 * n, (n, 3, 3))
    mats = _view(work, 27 * n, (3, 6, 10))
    U, K1, K2 = mats[0], mats[1], mats[2]
    vecs = _view(work, 27 * n + 180, (3, 6))
    col, tmp, vxv = vecs[0], vecs[1], vecs[2]
    _forward(rot, trans, axis, q, qd, qdr, qddr, g, V, VR, AR, E, work[27 * n + 198 :])
    Y[:, :] = 0.0
    for j in range(n):
        _body_regressor(V[j], VR[j], AR[j], U, K1, K2, col, tmp, vxv)
        for i in range(j, -1, -1):
            for c in range(10):
                Y[i, 10 * j + c] = axis[i, 0] * U[0, c] + axis[i, 1] * U[1, c] + axis[i, 2] * U[2, c]
            if i > 0:
                for c in range(10):
                    for k in range(6):
                        col[k] = U[k, c]
                    _to_parent(E[i], trans[i], col, tmp)
                    for k in range(6):
                        U[k, c] = tmp[k]


@njit(cache=True)
def _inertial_values(pi_p, p, pi):
    """``pi`` (n, 10): the inertial values at their places ``pi_p`` in ``p``."""
    n = pi_p.shape[0]
    for i in range(n):
        for k in range(10):
            pi[i, k] = p[pi_p[i, k]]


# -- the task: tool point, its Jacobians and the interaction terms ----------------------------------------
@njit(cache=True)
def _interaction_basis(rot, trans, axis, task, tool0, tool_k, q, qd, Bs, Bds, hs, work):
    """Task-row bases of the interaction terms, written into: ``Bs`` (1 + 3, m, n) with ``Bs[0]`` the Jacobian
    at the known offset ``tool0`` and ``Bs[1 + c]`` its derivative in tool coordinate ``c``; ``Bds`` their
    rates; ``hs`` (1 + 3, m) the matching task positions (``hs[0]`` at ``tool0``, ``hs[1 + c] = R e_c``)."""
    n = rot.shape[0]
    m = task.shape[0]
    # work: the outputs of _tool_terms; then its own
    P, J, Jd, b, B, Bd = _tool_views(work, n)
    _tool_terms(rot, trans, axis, q, qd, tool0, P, J, Jd, b, B, Bd, work[_tool_out_size(n) :])
    Bs[:, :, :] = 0.0
    Bds[:, :, :] = 0.0
    hs[:, :] = 0.0
    for r in range(m):
        a = task[r]
        for k in range(n):
            Bs[0, r, k] = J[a, k]
            Bds[0, r, k] = Jd[a, k]
        hs[0, r] = P[a]
        for c in range(3):
            if tool_k[c] >= 0:
                for k in range(n):
                    Bs[1 + c, r, k] = B[c, a, k]
                    Bds[1 + c, r, k] = Bd[c, a, k]
                hs[1 + c, r] = b[a, c]


@njit(cache=True)
def _interaction_columns(rot, trans, axis, task, tool0, tool_k, sigma, mono, iw, q, qd, qdr, qddr, static, out, work):
    """The interaction monomials' regressor columns ``out`` (n, r); ``static`` 0 leaves out k and f*.
    The impedance monomials (m, b, k) sum over the task rows weighted by ``iw`` (``J^T S J``, ...)."""
    n = rot.shape[0]
    m = task.shape[0]
    # work: Bs, Bds (4, m, n), hs, wm, wb (4, m), t (m,); then _interaction_basis'
    Bs = _view(work, 0, (4, m, n))
    Bds = _view(work, 4 * m * n, (4, m, n))
    o = 8 * m * n
    hs = _view(work, o, (4, m))
    wm = _view(work, o + 4 * m, (4, m))  # B qddr + Bd qdr
    wb = _view(work, o + 8 * m, (4, m))  # B qdr
    t = work[o + 12 * m : o + 13 * m]
    _interaction_basis(rot, trans, axis, task, tool0, tool_k, q, qd, Bs, Bds, hs, work[o + 13 * m :])
    for a in range(4):
        _mv(Bs[a], qddr, wm[a])
        _mv(Bds[a], qdr, t)
        for r in range(m):
            wm[a, r] += t[r]
        _mv(Bs[a], qdr, wb[a])
    out[:, :] = 0.0
    for j in range(mono.shape[0]):
        term, al, be = mono[j, 0], mono[j, 1], mono[j, 2]
        if term >= 3:
            if static != 0:
                for i in range(n):
                    out[i, j] = sigma[0] * Bs[al, term - 3, i]
            continue
        if term == 2 and static == 0:
            continue
        if term == 0:
            u, v = wm[be], wm[al]
        elif term == 1:
            u, v = wb[be], wb[al]
        else:
            u, v = hs[be], hs[al]
        for i in range(n):
            acc = 0.0
            for r in range(m):
                acc += iw[r] * Bs[al, r, i] * u[r]
                if al != be:
                    acc += iw[r] * Bs[be, r, i] * v[r]
            out[i, j] = acc


@njit(cache=True)
def _full_theta(pi_p, tool_p, inter, mono, p, th, work):
    """``th = theta_full = (pi_1, ..., pi_n, interaction monomials)`` at physical values ``p``."""
    n = pi_p.shape[0]
    for i in range(n):
        for k in range(10):
            th[10 * i + k] = p[pi_p[i, k]]
    one_a = work[0:_FULL_THETA_W]  # (1, a_x, a_y, a_z)
    one_a[:] = 1.0
    for c in range(3):
        if tool_p[c] >= 0:
            one_a[1 + c] = p[tool_p[c]]
    for j in range(mono.shape[0]):
        term, al, be = mono[j, 0], mono[j, 1], mono[j, 2]
        v = p[inter[term]] * one_a[al]
        if be >= 0:
            v *= one_a[be]
        th[10 * n + j] = v


@njit(cache=True)
def _full_regressor(rot, trans, axis, gvec, task, tool0, tool_k, sigma, mono, iw, q, qd, qdr, qddr, static, Y, work):
    """``Y`` (n, 10 n + r): every column, before the base-parameter reduction; without gravity, ``k`` and
    ``f*`` where ``static`` is 0."""
    n = rot.shape[0]
    # work: g (3,); then _robot_regressor's or _interaction_columns'
    g = work[0:3]
    scale = 1.0 if static != 0 else 0.0
    for c in range(3):
        g[c] = gvec[c] * scale
    _robot_regressor(rot, trans, axis, q, qd, qdr, qddr, g, Y[:, : 10 * n], work[3:])
    if mono.shape[0] > 0:
        _interaction_columns(
            rot, trans, axis, task, tool0, tool_k, sigma, mono, iw, q, qd, qdr, qddr, static, Y[:, 10 * n :], work[3:]
        )


# -- entry points (the kernels of a side model) -----------------------------------------------------------
# Five compiled functions serve every kernel (a mode argument picks the quantity): each compiled entry
# point carries its own optimised copy of the recursions, so fewer of them compile several times faster.
@njit(cache=True)
def regressor(rot, trans, axis, gvec, task, tool0, tool_k, sigma, mono, cols, iw, mode, q, qd, qdr, qddr, out, work):
    """mode 0: ``Y_d`` (n, p_d); 1: ``Y_M`` (n, n, p_d), ``Y_M[j]`` the regressor of ``M e_j`` (``qd``,
    ``qdr``, ``qddr`` unused); 2: the full regressor before the base reduction, (n, 10 n + r)."""
    n, pd, nf = rot.shape[0], cols.shape[0], 10 * rot.shape[0] + mono.shape[0]
    # work: z, e (n,), Y (n, 10 n + r); then _full_regressor's
    z = work[0:n]
    e = work[n : 2 * n]
    Y = _view(work, 2 * n, (n, nf))
    rest = work[2 * n + n * nf :]
    if mode == 2:
        _full_regressor(rot, trans, axis, gvec, task, tool0, tool_k, sigma, mono, iw, q, qd, qdr, qddr, 1, Y, rest)
        for i in range(n):
            for c in range(nf):
                out[i * nf + c] = Y[i, c]
    elif mode == 0:
        _full_regressor(rot, trans, axis, gvec, task, tool0, tool_k, sigma, mono, iw, q, qd, qdr, qddr, 1, Y, rest)
        for i in range(n):
            for j in range(pd):
                out[i * pd + j] = Y[i, cols[j]]
    else:
        z[:] = 0.0
        for j in range(n):
            e[:] = 0.0
            e[j] = 1.0
            _full_regressor(rot, trans, axis, gvec, task, tool0, tool_k, sigma, mono, iw, q, z, z, e, 0, Y, rest)
            for i in range(n):
                for c in range(pd):
                    out[(j * n + i) * pd + c] = Y[i, cols[c]]


@njit(cache=True)
def regressor_apply(
    rot,
    trans,
    axis,
    gvec,
    task,
    tool0,
    tool_k,
    sigma,
    mono,
    cols,
    iw,
    q,
    qd,
    qdr,
    qddr,
    theta,
    s,
    out_tau,
    out_grad,
    work,
):
    """``out_tau = Y_d theta`` (n,) and ``out_grad = Y_d^T s`` (p_d,) in O(n), without forming ``Y_d``.

    Link ``j``'s block of the full regressor is ``Y[i, 10 j + c] = S_i^T X*_{i<-j} U_j[:, c]`` for ``i <= j``
    (``U_j`` of :func:`_body_regressor`, ``X*`` its transport to the parent).  So
    ``Y theta`` is the backward pass of the body forces ``U_j pi_j`` (recursive Newton-Euler), and, as the
    transpose of a force transform is a motion transform, ``(Y^T s)`` over link ``j``'s block is ``U_j^T
    v_j(s)``, with ``v_j(s)`` the spatial velocity of link ``j`` for joint rates ``s``.  ``theta`` holds base
    parameters (columns ``cols`` of the full regressor).
    """
    n, pd, r = rot.shape[0], cols.shape[0], mono.shape[0]
    nf = 10 * n + r
    # work: full, grad (10 n + r,), V, VR, AR, F (n, 6), E (n, 3, 3), U, K1, K2 (6, 10), col, tmp, vxv, vs,
    # up (6,), t, zero (3,), Yi (n, r); then _forward's or _interaction_columns'
    full = work[0:nf]
    grad = work[nf : 2 * nf]
    o = 2 * nf
    V = _view(work, o, (n, 6))
    VR = _view(work, o + 6 * n, (n, 6))
    AR = _view(work, o + 12 * n, (n, 6))
    F = _view(work, o + 18 * n, (n, 6))
    E = _view(work, o + 24 * n, (n, 3, 3))
    o += 33 * n
    mats = _view(work, o, (3, 6, 10))
    U, K1, K2 = mats[0], mats[1], mats[2]
    vecs = _view(work, o + 180, (5, 6))
    col, tmp, vxv, vs, up = vecs[0], vecs[1], vecs[2], vecs[3], vecs[4]
    t = work[o + 210 : o + 213]
    zero = work[o + 213 : o + 216]
    o += 216
    Yi = _view(work, o, (n, r))
    rest = work[o + n * r :]
    full[:] = 0.0
    for c in range(pd):
        full[cols[c]] = theta[c]
    _forward(rot, trans, axis, q, qd, qdr, qddr, gvec, V, VR, AR, E, rest)
    grad[:] = 0.0
    F[:, :] = 0.0
    vs[:] = 0.0  # link velocity for joint rates s, (angular; linear) in link coordinates
    w_s, v_s = vs[:3], vs[3:]  # views
    zero[:] = 0.0
    for j in range(n):
        _cross(trans[j], w_s, t)  # as _forward's velocities, with s for qd
        _rotate_in_place(E[j], v_s, t)
        _rotate_in_place(E[j], w_s, zero)
        for c in range(3):
            w_s[c] += axis[j, c] * s[j]
        _body_regressor(V[j], VR[j], AR[j], U, K1, K2, col, tmp, vxv)
        for c in range(10):
            acc = 0.0
            for k in range(6):
                acc += U[k, c] * vs[k]
                F[j, k] += U[k, c] * full[10 * j + c]
            grad[10 * j + c] = acc
    for i in range(n - 1, -1, -1):
        out_tau[i] = axis[i, 0] * F[i, 0] + axis[i, 1] * F[i, 1] + axis[i, 2] * F[i, 2]
        if i > 0:
            _to_parent(E[i], trans[i], F[i], up)
            for k in range(6):
                F[i - 1, k] += up[k]
    if r > 0:
        _interaction_columns(rot, trans, axis, task, tool0, tool_k, sigma, mono, iw, q, qd, qdr, qddr, 1, Yi, rest)
        for i in range(n):
            for jj in range(r):
                out_tau[i] += Yi[i, jj] * full[10 * n + jj]
                grad[10 * n + jj] += Yi[i, jj] * s[i]
    for c in range(pd):
        out_grad[c] = grad[cols[c]]


def full_regressor(rot, trans, axis, gvec, task, tool0, tool_k, sigma, mono, iw, q, qd, qdr, qddr, out):
    """Every column, before the base-parameter reduction: (n, 10 n + r), flat in ``out``."""
    cols = np.zeros(0, dtype=np.int64)
    work = np.empty(work_size(rot.shape[0], task.shape[0], mono.shape[0]))
    regressor(rot, trans, axis, gvec, task, tool0, tool_k, sigma, mono, cols, iw, 2, q, qd, qdr, qddr, out, work)


@njit(cache=True)
def theta_d(pi_p, tool_p, inter, mono, P, p, out, work):
    n, r = pi_p.shape[0], mono.shape[0]
    # work: theta_full (10 n + r,); then _full_theta's
    th = work[0 : 10 * n + r]
    _full_theta(pi_p, tool_p, inter, mono, p, th, work[10 * n + r :])
    _mv(P, th, out)


@njit(cache=True)
def theta_k(tool_k, tool_p, p, out, work):
    """``work`` is unused (every entry point takes one)."""
    for c in range(3):
        if tool_k[c] >= 0:
            out[tool_k[c]] = p[tool_p[c]]


@njit(cache=True)
def task(rot, trans, axis, task_axes, tool0, tool_idx, mode, q, qd, vec, out, work):
    """The task map at the tool offset whose uncertain coordinates are ``vec[tool_idx]``: mode 0 ``h``
    (m,), 1 ``J`` (m, n), 2 ``J_dot`` (m, n); with ``tool_idx`` the places in ``theta_k``: mode 3
    ``dJ_k`` (m, n), the change of ``J`` for a change ``vec`` of ``theta_k``, and mode 4 ``Y_k`` (m, w), whose
    column ``tool_idx[c]`` is ``dJ/da_c qd`` (``vec`` unused).  ``qd`` is unused in modes 0, 1 and 3."""
    n, m = rot.shape[0], task_axes.shape[0]
    # work: a (3,), the outputs of _tool_terms, acc (3, n), col (3,); then _tool_terms'
    a = work[0:3]
    P, Jt, Jd, b, B, Bd = _tool_views(work[3:], n)
    o = 3 + _tool_out_size(n)
    acc = _view(work, o, (3, n))
    col = work[o + 3 * n : o + 3 * n + 3]
    if mode <= 2:
        _tool_offset(tool0, tool_idx, vec, a)
    else:
        a[:] = 0.0
    _tool_terms(rot, trans, axis, q, qd, a, P, Jt, Jd, b, B, Bd, work[o + 3 * n + 3 :])
    if mode == 0:
        for r in range(m):
            out[r] = P[task_axes[r]]
    elif mode == 1:
        for r in range(m):
            for k in range(n):
                out[r * n + k] = Jt[task_axes[r], k]
    elif mode == 2:
        for r in range(m):
            for k in range(n):
                out[r * n + k] = Jd[task_axes[r], k]
    elif mode == 3:
        acc[:, :] = 0.0
        for c in range(3):
            if tool_idx[c] >= 0:
                v = vec[tool_idx[c]]
                for r in range(3):
                    for k in range(n):
                        acc[r, k] += v * B[c, r, k]
        for r in range(m):
            for k in range(n):
                out[r * n + k] = acc[task_axes[r], k]
    else:
        w = 0
        for c in range(3):
            if tool_idx[c] >= 0:
                w += 1
        out[: m * w] = 0.0
        for c in range(3):
            j = tool_idx[c]
            if j >= 0:
                _mv(B[c], qd, col)
                for r in range(m):
                    out[r * w + j] = col[task_axes[r]]


@njit(cache=True)
def task_k(rot, trans, axis, task_axes, tool0, tool_idx, q, qd, vec, out_J, out_Jd, out_basis, work):
    """One kinematic pass for the controller (``FUSED_TASK`` of the side template): ``J_k`` (m, n) and
    ``J_dot_k`` (m, n) at the offset ``vec[tool_idx]``, and ``out_basis`` (w, m, n), ``out_basis[j] =
    dJ/dtheta_kj`` (``dJ_k(v) = sum_j v_j out_basis[j]``, ``Y_k[:, j] = out_basis[j] qd``), as modes 1 to 4
    of :func:`task` give them one by one."""
    n, m = rot.shape[0], task_axes.shape[0]
    # work: a (3,), the outputs of _tool_terms; then _tool_terms'
    a = work[0:3]
    P, Jt, Jd, b, B, Bd = _tool_views(work[3:], n)
    _tool_offset(tool0, tool_idx, vec, a)
    _tool_terms(rot, trans, axis, q, qd, a, P, Jt, Jd, b, B, Bd, work[3 + _tool_out_size(n) :])
    for r in range(m):
        for k in range(n):
            out_J[r * n + k] = Jt[task_axes[r], k]
            out_Jd[r * n + k] = Jd[task_axes[r], k]
    for c in range(3):
        j = tool_idx[c]
        if j >= 0:
            for r in range(m):
                for k in range(n):
                    out_basis[(j * m + r) * n + k] = B[c, task_axes[r], k]


@njit(cache=True)
def _interaction_matrices(rot, trans, axis, task, tool0, tool_p, inter, q, qd, p, Jm, Jdm, hm, coef, f, work):
    """Written into: ``Jm`` (m, n), ``Jdm`` J_dot (m, n), ``hm`` (m,) at the true offset and ``coef`` (3,):
    ``m, b, k``, and ``f`` (m,): ``f*``, from ``p``."""
    n, m = rot.shape[0], task.shape[0]
    # work: a (3,), the outputs of _tool_terms; then _tool_terms'
    a = work[0:3]
    P, Jt, Jdt, b, B, Bd = _tool_views(work[3:], n)
    _tool_offset(tool0, tool_p, p, a)
    _tool_terms(rot, trans, axis, q, qd, a, P, Jt, Jdt, b, B, Bd, work[3 + _tool_out_size(n) :])
    for r in range(m):
        for k in range(n):
            Jm[r, k] = Jt[task[r], k]
            Jdm[r, k] = Jdt[task[r], k]
        hm[r] = P[task[r]]
        f[r] = p[inter[3 + r]] if inter[3 + r] >= 0 else 0.0
    for t in range(3):
        coef[t] = p[inter[t]] if inter[t] >= 0 else 0.0


@njit(cache=True)
def dynamics(
    rot, trans, axis, gvec, task, tool0, tool_p, pi_p, inter, sigma, iw, mode, robot_only, q, qd, p, out, work
):
    """The plant at true values ``p``: mode 0 ``M`` (n, n), 1 ``C(q, qd)`` (n, n), 2 ``G`` (n,), 3 the bias
    ``C(q, qd) qd + G(q)`` (n,) by one recursion instead of the n that ``C`` takes; of the robot alone where
    ``robot_only`` is 1, else with the operator's or environment's terms (``m J^T S J``, ...,
    ``S = diag(iw)``).  ``qd`` is unused in modes 0 and 2."""
    n, m = rot.shape[0], task.shape[0]
    # work: pi (n, 10), z, e, tau (n,), zero (3,), A (n, n), and for the interaction terms Jm, Jdm (m, n),
    # hm, f, v (m,), coef (3,), JS (n, m), JJ, JJd (n, n); then _rnea's or _interaction_matrices'
    pi = _view(work, 0, (n, 10))
    z = work[10 * n : 11 * n]
    e = work[11 * n : 12 * n]
    tau = work[12 * n : 13 * n]
    zero = work[13 * n : 13 * n + 3]
    o = 13 * n + 3
    A = _view(work, o, (n, n))
    o += n * n
    Jm = _view(work, o, (m, n))
    Jdm = _view(work, o + m * n, (m, n))
    o += 2 * m * n
    hm = work[o : o + m]
    f = work[o + m : o + 2 * m]
    v = work[o + 2 * m : o + 3 * m]
    coef = work[o + 3 * m : o + 3 * m + 3]
    o += 3 * m + 3
    JS = _view(work, o, (n, m))  # J^T S
    JJ = _view(work, o + n * m, (n, n))
    JJd = _view(work, o + n * m + n * n, (n, n))
    rest = work[o + n * m + 2 * n * n :]
    _inertial_values(pi_p, p, pi)
    z[:] = 0.0
    if mode >= 2:  # G, or with mode 3 Slotine-Li's recursion at qd_r = qd, qdd_r = 0: C(q, qd) qd + G(q)
        vel = qd if mode == 3 else z
        _rnea(rot, trans, axis, pi, q, vel, vel, z, gvec, tau, rest)
        if robot_only == 0:  # + J^T (k S h + sigma f*), and with mode 3 + J^T S (b J qd + m J_dot qd)
            _interaction_matrices(rot, trans, axis, task, tool0, tool_p, inter, q, vel, p, Jm, Jdm, hm, coef, f, rest)
            for r in range(m):
                v[r] = coef[2] * (iw[r] * hm[r]) + sigma[0] * f[r]
                if mode == 3:
                    jv, jdv = 0.0, 0.0
                    for k in range(n):
                        jv += Jm[r, k] * qd[k]
                        jdv += Jdm[r, k] * qd[k]
                    v[r] += iw[r] * (coef[1] * jv + coef[0] * jdv)
            for i in range(n):  # tau += J^T v
                acc = 0.0
                for r in range(m):
                    acc += Jm[r, i] * v[r]
                tau[i] += acc
        for i in range(n):
            out[i] = tau[i]
        return
    zero[:] = 0.0
    if mode == 0:
        _mass_matrix(rot, trans, axis, pi, q, A, rest)
    for j in range(n if mode == 1 else 0):
        e[:] = 0.0
        e[j] = 1.0
        _rnea(rot, trans, axis, pi, q, qd, e, z, zero, tau, rest)
        for i in range(n):
            A[i, j] = tau[i]
    if robot_only == 0:
        vel = z if mode == 0 else qd
        _interaction_matrices(rot, trans, axis, task, tool0, tool_p, inter, q, vel, p, Jm, Jdm, hm, coef, f, rest)
        for i in range(n):
            for r in range(m):
                JS[i, r] = Jm[r, i] * iw[r]
        _mm(JS, Jm, JJ)
        if mode == 0:
            for i in range(n):
                for j in range(n):
                    A[i, j] += coef[0] * JJ[i, j]
        else:
            _mm(JS, Jdm, JJd)
            for i in range(n):
                for j in range(n):
                    A[i, j] += coef[1] * JJ[i, j] + coef[0] * JJd[i, j]
    for i in range(n):
        for j in range(n):
            out[i * n + j] = A[i, j]


_GEOMETRY = ("rot", "trans", "axis")
_TASK = (*_GEOMETRY, "task", "tool0")
_REGRESSOR = (*_GEOMETRY, "gvec", "task", "tool0", "tool_k", "sigma", "mono", "cols", "iw")
_PLANT = (*_GEOMETRY, "gvec", "task", "tool0", "tool_p", "pi_p", "inter", "sigma", "iw")

#: The kernels of a side model: the function, the :class:`ChainArrays` fields it takes first, then its
#: inputs (a name: the kernel's argument; a number: a constant; ``q`` standing in for an unused argument).
ENTRY_POINTS: dict[str, tuple[Any, tuple[str, ...], tuple[str | int, ...]]] = {
    "h": (task, (*_TASK, "tool_p"), (0, "q", "q", "p")),
    "J": (task, (*_TASK, "tool_p"), (1, "q", "q", "p")),
    "J_dot": (task, (*_TASK, "tool_p"), (2, "q", "qd", "p")),
    "h_k": (task, (*_TASK, "tool_k"), (0, "q", "q", "theta_k")),
    "J_k": (task, (*_TASK, "tool_k"), (1, "q", "q", "theta_k")),
    "J_dot_k": (task, (*_TASK, "tool_k"), (2, "q", "qd", "theta_k")),
    "dJ_k": (task, (*_TASK, "tool_k"), (3, "q", "q", "theta_k")),
    "Y_k": (task, (*_TASK, "tool_k"), (4, "q", "qd", "q")),
    "Y_d": (regressor, _REGRESSOR, (0, "q", "qd", "qdr", "qddr")),
    "Y_M": (regressor, _REGRESSOR, (1, "q", "q", "q", "q")),
    "theta_d": (theta_d, ("pi_p", "tool_p", "inter", "mono", "P"), ("p",)),
    "theta_k": (theta_k, ("tool_k", "tool_p"), ("p",)),
    "M": (dynamics, _PLANT, (0, 0, "q", "q", "p")),
    "C": (dynamics, _PLANT, (1, 0, "q", "qd", "p")),
    "G": (dynamics, _PLANT, (2, 0, "q", "q", "p")),
    "M_q": (dynamics, _PLANT, (0, 1, "q", "q", "p")),
    "C_q": (dynamics, _PLANT, (1, 1, "q", "qd", "p")),
    "G_q": (dynamics, _PLANT, (2, 1, "q", "q", "p")),
}
