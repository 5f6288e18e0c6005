"""Serial chains of rigid bodies, described URDF-style, derived symbolically.

A chain is a list of revolute joints, each with the placement of its frame in the parent frame
(``xyz`` [m], ``rpy`` [rad], as in a URDF ``<origin>``) and its axis in its own frame, and a list of
links, each with mass [kg], centre of mass [m] and inertia tensor about the centre of mass [kg m^2] in
the link (joint) frame.  Any entry may be a SymPy symbol (an uncertain or identified quantity).

Derivation: homogeneous transforms ``T_i = T_{i-1} Trans(xyz_i) Rot(rpy_i) Rot(axis_i, q_i)``;
``M = sum_i m_i J_vi^T J_vi + J_wi^T R_i I_i R_i^T J_wi`` with the linear Jacobian ``J_vi`` of the
centre of mass and the angular Jacobian ``J_wi`` (world-frame joint axes), ``G = dU/dq`` with
``U = -sum_i m_i g^T p_i``, then :func:`~teleadapt.models.symbolic.inertia_arm` for ``C`` (Christoffel),
``J`` and ``J_dot``.  The task map is the tool point's position, or a subset of its coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .symbolic import ArmSymbols, SymbolicArm, inertia_arm

__all__ = ["RevoluteJoint", "RigidLink", "DHRow", "chain_arm", "from_dh", "rotation_rpy", "rotation_axis"]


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
        I = Rx * sp.Matrix([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]) * Rx.T
        links.append(RigidLink(row.link.mass, tuple(com), (I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2])))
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


def chain_arm(name: str, joints, links, tool_xyz, parameters, kinematic_parameters, *,
              gravity=(0, 0, 0), task_axes=(0, 1, 2)) -> SymbolicArm:
    """Derive a serial chain; ``task_axes`` picks the tool coordinates that form the task space."""
    joints, links = list(joints), list(links)
    if not joints:
        raise ValueError(f"{name}: a chain needs at least one joint")
    if len(joints) != len(links):
        raise ValueError(f"{name}: {len(joints)} joints but {len(links)} links; need one link per joint")
    s = ArmSymbols.make(len(joints))
    qv = sp.Matrix(s.q)
    R, p = sp.eye(3), sp.zeros(3, 1)
    g = sp.Matrix(gravity)
    M = sp.zeros(len(joints), len(joints))
    U = sp.Integer(0)
    axes_world, origins = [], []
    for i, (jt, ln) in enumerate(zip(joints, links)):
        p = p + R * sp.Matrix(jt.xyz)
        R = R * rotation_rpy(jt.rpy)
        axes_world.append(R * sp.Matrix(jt.axis))
        origins.append(p)
        R = R * rotation_axis(jt.axis, s.q[i])
        c = p + R * sp.Matrix(ln.com)
        Jv = c.jacobian(qv)
        Jw = sp.zeros(3, len(joints))
        for j in range(i + 1):
            Jw[:, j] = axes_world[j]
        M += ln.mass * (Jv.T * Jv) + Jw.T * (R * _inertia_matrix(ln.inertia) * R.T) * Jw
        U += -ln.mass * (g.T * c)[0, 0]
    tip = p + R * sp.Matrix(tool_xyz)
    h = sp.Matrix([tip[a] for a in task_axes])
    # trigsimp makes symbolic chains readable but is very slow on floating-point entries (a URDF)
    numeric = any(isinstance(a, sp.Float) for a in M.atoms(sp.Number))
    simplify = sp.expand if numeric else (lambda e: sp.trigsimp(sp.expand(e)))
    M = ((M + M.T) / 2).applyfunc(simplify)  # symmetric by construction; this removes float round-off
    G = sp.Matrix([simplify(sp.diff(U, qk)) for qk in s.q])
    return inertia_arm(name, s, parameters, kinematic_parameters, M, h.applyfunc(simplify), G)
