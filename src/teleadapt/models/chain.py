"""Serial chains of rigid bodies, described URDF-style, derived symbolically.

A chain is a list of revolute joints, each with the placement of its frame in the parent frame
(``xyz`` [m], ``rpy`` [rad], as in a URDF ``<origin>``) and its axis in its own frame, and a list of
links, each with mass [kg], centre of mass [m] and inertia tensor about the centre of mass [kg m^2] in
the link (joint) frame.  Any entry may be a SymPy symbol (an uncertain or identified quantity).

Derivation: homogeneous transforms ``T_i = T_{i-1} Trans(xyz_i) Rot(rpy_i) Rot(axis_i, q_i)``;
``M = sum_i m_i J_vi^T J_vi + J_wi^T R_i I_i R_i^T J_wi`` with the linear Jacobian ``J_vi`` of the
centre of mass and the angular Jacobian ``J_wi`` (world-frame joint axes), ``G = dU/dq`` with
``U = -sum_i m_i g^T p_i``, ``C`` from the Christoffel symbols of ``M``, ``J = dh/dq`` and ``J_dot``.
All of it runs in a polynomial ring in ``sin q_k, cos q_k`` and the parameters (:class:`_TrigRing`),
which keeps a 6-DOF derivation to seconds where expression trees take hours.  The task map is the tool
point's position, or a subset of its coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp
from sympy.polys.domains import QQ, RR
from sympy.polys.rings import ring

from .symbolic import ArmSymbols, SymbolicArm

__all__ = [
    "RevoluteJoint",
    "RigidLink",
    "InertialLink",
    "link_values",
    "DHRow",
    "chain_arm",
    "from_dh",
    "rotation_rpy",
    "rotation_axis",
]


@dataclass(frozen=True)
class RevoluteJoint:
    xyz: tuple  # origin of the joint frame in the parent frame [m]
    rpy: tuple = (0, 0, 0)  # roll, pitch, yaw of the joint frame [rad]
    axis: tuple = (0, 0, 1)  # rotation axis in the joint frame (unit vector)


@dataclass(frozen=True)
class RigidLink:
    mass: object  # [kg]
    com: tuple  # centre of mass in the link frame [m]
    inertia: tuple  # (ixx, ixy, ixz, iyy, iyz, izz) about the centre of mass, link frame [kg m^2]


@dataclass(frozen=True)
class InertialLink:
    """A link by its standard (barycentric) inertial parameters, in which the dynamics is linear.

    ``first_moment = mass * com`` [kg m] and ``inertia`` about the link-frame origin [kg m^2]
    (``I_o = I_c + m (c^T c 1 - c c^T)``), both in the link (joint) frame — the ten values per link that
    identification works with.
    """

    mass: object  # [kg]
    first_moment: tuple  # (m cx, m cy, m cz) [kg m]
    inertia: tuple  # (ixx, ixy, ixz, iyy, iyz, izz) about the link-frame origin [kg m^2]

    @classmethod
    def from_rigid(cls, link: RigidLink) -> InertialLink:
        m, c = sp.sympify(link.mass), sp.Matrix(link.com)
        I_o = _inertia_matrix(link.inertia) + m * ((c.T * c)[0, 0] * sp.eye(3) - c * c.T)
        I_o = I_o.applyfunc(sp.expand)
        return cls(
            m, tuple(sp.expand(m * v) for v in c), (I_o[0, 0], I_o[0, 1], I_o[0, 2], I_o[1, 1], I_o[1, 2], I_o[2, 2])
        )

    @property
    def com(self) -> tuple:
        return tuple(sp.sympify(h) / sp.sympify(self.mass) for h in self.first_moment)

    def to_rigid(self, values: dict[str, float]) -> RigidLink:
        """The numeric :class:`RigidLink` (inertia about the COM, ``I_o - m (c^T c 1 - c c^T)``) at ``values``
        (names to floats); the link must have mass > 0."""
        env = {sp.Symbol(k, real=True): v for k, v in values.items()}
        m = float(sp.sympify(self.mass).subs(env))
        c = [float(sp.sympify(h).subs(env)) / m for h in self.first_moment]
        I_o = [float(sp.sympify(v).subs(env)) for v in self.inertia]
        cc = sum(x * x for x in c)
        ixx, iyy, izz = (I_o[0] - m * (cc - c[0] ** 2), I_o[3] - m * (cc - c[1] ** 2), I_o[5] - m * (cc - c[2] ** 2))
        ixy, ixz, iyz = I_o[1] + m * c[0] * c[1], I_o[2] + m * c[0] * c[2], I_o[4] + m * c[1] * c[2]
        return RigidLink(m, tuple(c), (ixx, ixy, ixz, iyy, iyz, izz))


def link_values(link) -> tuple:
    """The ten inertial entries of a link, in its own form (for keys and checks)."""
    first = link.first_moment if isinstance(link, InertialLink) else link.com
    return (link.mass, *first, *link.inertia)


@dataclass(frozen=True)
class DHRow:
    """Standard Denavit-Hartenberg row of a revolute joint: ``T_i = Rz(q_i) Tz(d) Tx(a) Rx(alpha)``.

    The link's centre of mass [m] and inertia about it [kg m^2] are given in frame ``i`` (after the row's
    fixed part), as DH datasheets do.
    """

    d: object  # [m]
    a: object  # [m]
    alpha: object  # [rad]
    link: RigidLink


def from_dh(rows) -> tuple[list[RevoluteJoint], list[RigidLink], tuple]:
    """Joints, links (in joint frames) and the tool point of a DH chain, for :func:`chain_arm`.

    Row ``i``'s fixed part ``Tz(d) Tx(a) Rx(alpha)`` becomes the origin of joint ``i + 1`` (``xyz = (a, 0,
    d)``, ``rpy = (alpha, 0, 0)``); the last row's places the tool point at the origin of frame ``n``.
    """
    rows = list(rows)
    joints, links = [], []
    xyz, rpy = (0, 0, 0), (0, 0, 0)
    for row in rows:
        joints.append(RevoluteJoint(xyz, rpy, (0, 0, 1)))
        Rx = rotation_axis((1, 0, 0), row.alpha)
        offset = sp.Matrix([row.a, 0, row.d])
        com = offset + Rx * sp.Matrix(row.link.com)
        ixx, ixy, ixz, iyy, iyz, izz = row.link.inertia
        I_rot = Rx * sp.Matrix([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]) * Rx.T
        links.append(
            RigidLink(
                row.link.mass,
                tuple(com),
                (I_rot[0, 0], I_rot[0, 1], I_rot[0, 2], I_rot[1, 1], I_rot[1, 2], I_rot[2, 2]),
            )
        )
        xyz, rpy = (row.a, 0, row.d), (row.alpha, 0, 0)
    return joints, links, xyz


def rotation_axis(axis, angle) -> sp.Matrix:
    """Rodrigues' rotation about a unit ``axis``."""
    k = sp.Matrix(axis)
    K = sp.Matrix([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return sp.eye(3) + sp.sin(angle) * K + (1 - sp.cos(angle)) * K * K


def rotation_rpy(rpy) -> sp.Matrix:
    """URDF convention: ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = rpy
    return rotation_axis((0, 0, 1), y) * rotation_axis((0, 1, 0), p) * rotation_axis((1, 0, 0), r)


def _inertia_matrix(i) -> sp.Matrix:
    ixx, ixy, ixz, iyy, iyz, izz = i
    return sp.Matrix([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


class _TrigRing:
    """Polynomials in ``s_k = sin q_k``, ``c_k = cos q_k``, the parameters and ``qd``.

    Kinematics and energy of a serial chain are polynomials in these generators, so the derivation runs
    in SymPy's sparse polynomial ring (dictionaries of exponent tuples), far faster than on expression
    trees: ``d/dq_k`` is ``c_k d/ds_k - s_k d/dc_k``, and every product is reduced modulo
    ``s_k^2 + c_k^2 - 1`` (a Groebner basis, so the normal form is unique).
    """

    def __init__(self, n: int, params, q, qd, exact: bool):
        self.n = n
        self.s_syms = [sp.Dummy(f"s{k + 1}") for k in range(n)]
        self.c_syms = [sp.Dummy(f"c{k + 1}") for k in range(n)]
        gens = [*self.s_syms, *self.c_syms, *params, *qd]
        self.exact = exact
        self.R, *g = ring(gens, QQ if exact else RR)
        self.s, self.c = g[:n], g[n : 2 * n]
        self.qd = g[2 * n + len(params) :]
        self.back = {
            **{self.s_syms[k]: sp.sin(q[k]) for k in range(n)},
            **{self.c_syms[k]: sp.cos(q[k]) for k in range(n)},
        }

    def __call__(self, expr):
        try:
            return self.R(sp.sympify(expr))
        except Exception as exc:  # SymPy raises several types here
            raise ValueError(f"{expr} is not a polynomial in the chain's parameters") from exc

    def reduce(self, p):
        """Normal form modulo ``s_k^2 + c_k^2 = 1``; in floating point, round-off terms are dropped.

        A floating-point chain leaves terms of relative size 1e-16 where exact arithmetic would cancel
        (``cos^2 + sin^2 - 1`` evaluated in floats); they carry no information and multiply the
        expression size at every product, so terms below ``1e-13`` of the polynomial's largest
        coefficient are removed (with sines, cosines and unit-scale parameters their total effect is far
        below the 1e-9 agreement the tests demand).
        """
        if not p:
            return p
        out: dict = {}
        stack = list(p.items())
        while stack:  # s_k^2 -> 1 - c_k^2 until no sine appears squared
            monom, coeff = stack.pop()
            k = next((k for k in range(self.n) if monom[k] >= 2), None)
            if k is None:
                out[monom] = out.get(monom, 0) + coeff
                continue
            lower = monom[:k] + (monom[k] - 2,) + monom[k + 1 :]
            j = self.n + k
            stack.append((lower, coeff))
            stack.append((lower[:j] + (lower[j] + 2,) + lower[j + 1 :], -coeff))
        if not self.exact and out:
            cut = 1e-13 * max(abs(v) for v in out.values())
            out = {k: v for k, v in out.items() if abs(v) > cut}
        else:
            out = {k: v for k, v in out.items() if v}
        return self.R(out) if out else self.R.zero

    def dq(self, p, k: int):
        return self.c[k] * p.diff(self.s[k]) - self.s[k] * p.diff(self.c[k])

    def matrix(self, mat) -> list[list]:
        return [[self(mat[i, j]) for j in range(mat.shape[1])] for i in range(mat.shape[0])]

    def expr(self, p) -> sp.Expr:
        return sp.expand(p.as_expr().xreplace(self.back))


def _mul(A, B, red=None):
    out = [
        [sum((A[i][k] * B[k][j] for k in range(len(B))), A[0][0].ring.zero) for j in range(len(B[0]))]
        for i in range(len(A))
    ]
    return [[red(x) for x in row] for row in out] if red else out


def _T(A):
    return [list(col) for col in zip(*A, strict=True)]


def _numeric_constant(e):
    e = sp.sympify(e)
    if e.free_symbols or e.is_Rational:
        return e
    return sp.Float(sp.N(e, 17), 17)


def chain_arm(
    name: str, joints, links, tool_xyz, parameters, kinematic_parameters, *, gravity=(0, 0, 0), task_axes=(0, 1, 2)
) -> SymbolicArm:
    """Derive a serial chain; ``task_axes`` picks the tool coordinates that form the task space.

    Entries may be numbers or polynomials in ``parameters``; rotations (``rpy``, ``axis``) must be
    numbers.  Exact numbers give an exact derivation, any floating-point entry a floating-point one.
    """
    joints, links = list(joints), list(links)
    if not joints:
        raise ValueError(f"{name}: a chain needs at least one joint")
    if len(joints) != len(links):
        raise ValueError(f"{name}: {len(joints)} joints but {len(links)} links; need one link per joint")
    n = len(joints)
    s = ArmSymbols.make(n)
    params = tuple(parameters)
    fixed_R = [rotation_rpy(jt.rpy).applyfunc(_numeric_constant) for jt in joints]
    entries = [
        *fixed_R,
        *(sp.Matrix(jt.xyz) for jt in joints),
        *(sp.Matrix(jt.axis) for jt in joints),
        *(sp.Matrix(link_values(ln)) for ln in links),
        sp.Matrix(tool_xyz),
        sp.Matrix(gravity),
    ]
    stray = set().union(*(m.free_symbols for m in entries)) - set(params)
    if stray:
        raise ValueError(f"{name}: the chain uses {sorted(map(str, stray))}, which are not among its parameters")
    exact = not any(isinstance(a, sp.Float) for m in entries for a in m.atoms(sp.Number))
    tr = _TrigRing(n, params, s.q, s.qd, exact)
    red = tr.reduce
    zero, one = tr.R.zero, tr.R.one
    R = [[one if i == j else zero for j in range(3)] for i in range(3)]
    p = [[zero] for _ in range(3)]
    g = tr.matrix(sp.Matrix(gravity))
    M = [[zero] * n for _ in range(n)]
    U = zero
    axes_world = []
    for i, (jt, ln) in enumerate(zip(joints, links, strict=True)):
        p = [[p[r][0] + x] for r, x in enumerate(_mul(R, tr.matrix(sp.Matrix(jt.xyz)))[k][0] for k in range(3))]
        R = _mul(R, tr.matrix(fixed_R[i]))
        axes_world.append([row[0] for row in _mul(R, tr.matrix(sp.Matrix(jt.axis)))])
        ax = sp.Matrix(jt.axis)
        K = sp.Matrix([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
        I3, K1, K2 = tr.matrix(sp.eye(3)), tr.matrix(K), tr.matrix(K * K)
        Rj = [[I3[r][c] + tr.s[i] * K1[r][c] + (one - tr.c[i]) * K2[r][c] for c in range(3)] for r in range(3)]
        R = _mul(R, Rj, red)
        mass = tr(ln.mass)
        Jw = [[axes_world[j][r] if j <= i else zero for j in range(n)] for r in range(3)]
        if isinstance(ln, InertialLink):
            # KE = m/2 |v_o|^2 + v_o . (w x R h) + 1/2 w^T R I_o R^T w about the joint origin p
            a = [red(x[0]) for x in _mul(R, tr.matrix(sp.Matrix(ln.first_moment)))]
            Jv = [[tr.dq(p[r][0], j) for j in range(n)] for r in range(3)]
            A = [[zero, -a[2], a[1]], [a[2], zero, -a[0]], [-a[1], a[0], zero]]  # [R h]x
            cross = _mul(_mul(_T(Jw), A), Jv)  # Jw^T [a]x Jv; its transpose is -Jv^T [a]x Jw
            mass_term = _mul(_T(Jv), Jv)
            extra = [[cross[r][c_] + cross[c_][r] for c_ in range(n)] for r in range(n)]
            moment = [red(mass * p[r][0] + a[r]) for r in range(3)]  # m p_com = m p + R h
        else:
            com = _mul(R, tr.matrix(sp.Matrix(ln.com)))
            c = [red(p[r][0] + com[r][0]) for r in range(3)]
            Jv = [[tr.dq(c[r], j) for j in range(n)] for r in range(3)]
            mass_term = _mul(_T(Jv), Jv)
            extra = None
            moment = [mass * c[r] for r in range(3)]
        I_world = _mul(_mul(R, tr.matrix(_inertia_matrix(ln.inertia))), _T(R), red)
        JwT_I_Jw = _mul(_mul(_T(Jw), I_world), Jw)
        for a_ in range(n):
            for b in range(a_, n):
                M[a_][b] = M[a_][b] + mass * mass_term[a_][b] + JwT_I_Jw[a_][b] + (extra[a_][b] if extra else zero)
        U = U - sum((g[r][0] * moment[r] for r in range(3)), zero)
    for ia in range(n):
        for ib in range(ia, n):
            M[ia][ib] = red(M[ia][ib])
            M[ib][ia] = M[ia][ib]
    tool = _mul(R, tr.matrix(sp.Matrix(tool_xyz)))
    tip = [red(p[r][0] + tool[r][0]) for r in range(3)]
    h = [tip[a] for a in task_axes]
    G = [red(tr.dq(U, k)) for k in range(n)]
    dM = [[[red(tr.dq(M[a][b], k)) for b in range(n)] for a in range(n)] for k in range(n)]
    # reduced too: the three derivatives cancel in part, and in floating point leave round-off terms (for the
    # UR5-like arm they were half of C and of Y_d, 56 % of Y_d's generated source)
    C = [
        [red(sum(((dM[i][k][j] + dM[j][k][i] - dM[k][i][j]) * tr.qd[i] for i in range(n)), zero) / 2) for j in range(n)]
        for k in range(n)
    ]
    J = [[red(tr.dq(hr, k)) for k in range(n)] for hr in h]
    J_dot = [
        [red(sum((tr.dq(J[r][k], j) * tr.qd[j] for j in range(n)), zero)) for k in range(n)] for r in range(len(h))
    ]

    def mat(rows):
        return sp.Matrix([[tr.expr(x) for x in row] for row in rows])

    return SymbolicArm(
        name=name,
        symbols=s,
        parameters=params,
        kinematic_parameters=tuple(kinematic_parameters),
        h=mat([[x] for x in h]),
        J=mat(J),
        J_dot=mat(J_dot),
        M=mat(M),
        C=mat(C),
        G=mat([[x] for x in G]),
    )
