"""Rigid-body serial chains (groundwork of the model compiler) against Pinocchio, an independent engine.

The same chains are built twice: symbolically by :func:`teleadapt.models.chain.chain_arm` and
numerically as a ``pinocchio.Model``; M, C(q, qd) qd + G, G and the tool-point Jacobian must agree to
1e-9 relative on seeded random states.
"""

import numpy as np
import pytest
import sympy as sp

from teleadapt.models.chain import RevoluteJoint, RigidLink, chain_arm, rotation_rpy
from teleadapt.models.codegen import compile_function

pin = pytest.importorskip("pinocchio")

TOL = 1e-9


def _rod(m, length, along):
    """A uniform slender rod of mass m and length l along the link's ``along`` axis from its joint."""
    com = [0, 0, 0]
    com[along] = length / 2
    i = m * length**2 / 12
    diag = [i, i, i]
    diag[along] = 0
    return RigidLink(m, tuple(com), (diag[0], 0, 0, diag[1], 0, diag[2]))


def _planar_three_link():
    l1, l2, l3, m1, m2, m3 = sp.symbols("l1 l2 l3 m1 m2 m3", positive=True)
    joints = [RevoluteJoint((0, 0, 0)), RevoluteJoint((l1, 0, 0)), RevoluteJoint((l2, 0, 0))]
    links = [_rod(m1, l1, 0), _rod(m2, l2, 0), _rod(m3, l3, 0)]
    params = (l1, l2, l3, m1, m2, m3)
    values = dict(zip(params, (0.4, 0.35, 0.25, 3.0, 2.0, 1.0), strict=True))
    return joints, links, (l3, 0, 0), params, (0, -9.81, 0), (0, 1), values


def _spatial_three_dof():
    """The geometry of a common 3-DOF haptic master: base yaw, then two pitch joints; 3-D position task."""
    d0, a1, a2, m1, m2, m3 = sp.symbols("d0 a1 a2 m1 m2 m3", positive=True)
    joints = [
        RevoluteJoint((0, 0, 0), axis=(0, 0, 1)),
        RevoluteJoint((0, 0, d0), rpy=(0.1, 0, 0), axis=(0, 1, 0)),
        RevoluteJoint((a1, 0, 0), axis=(0, 1, 0)),
    ]
    links = [_rod(m1, d0, 2), _rod(m2, a1, 0), _rod(m3, a2, 0)]
    params = (d0, a1, a2, m1, m2, m3)
    values = dict(zip(params, (0.15, 0.3, 0.25, 0.8, 0.5, 0.3), strict=True))
    return joints, links, (a2, 0, 0), params, (0, 0, -9.81), (0, 1, 2), values


def _numeric(expr, values):
    return np.array(expr.subs(values).evalf(), dtype=float)


def _pin_model(joints, links, tool, gravity, values):
    model = pin.Model()
    parent = 0
    for jt, ln in zip(joints, links, strict=True):
        R = _numeric(rotation_rpy(jt.rpy), values)
        placement = pin.SE3(R, _numeric(sp.Matrix(jt.xyz), values).ravel())
        parent = model.addJoint(parent, pin.JointModelRevoluteUnaligned(np.array(jt.axis, float)), placement, "j")
        I_com = _numeric(
            sp.Matrix(
                [
                    [ln.inertia[0], ln.inertia[1], ln.inertia[2]],
                    [ln.inertia[1], ln.inertia[3], ln.inertia[4]],
                    [ln.inertia[2], ln.inertia[4], ln.inertia[5]],
                ]
            ),
            values,
        )
        inertia = pin.Inertia(
            float(sp.sympify(ln.mass).subs(values)), _numeric(sp.Matrix(ln.com), values).ravel(), I_com
        )
        model.appendBodyToJoint(parent, inertia, pin.SE3.Identity())
    model.gravity.linear = np.array(gravity, float)
    return model, parent, _numeric(sp.Matrix(tool), values).ravel()


@pytest.mark.parametrize("make", [_planar_three_link, _spatial_three_dof], ids=["planar3", "spatial3"])
def test_chain_matches_pinocchio(make):
    joints, links, tool, params, gravity, axes, values = make()
    arm = chain_arm("chain", joints, links, tool, params, params[:3], gravity=gravity, task_axes=axes)
    s = arm.symbols
    args = [("q", s.q), ("qd", s.qd), ("p", params)]
    M_f = compile_function("M", args[:1] + args[2:], arm.M)
    bias_f = compile_function("bias", args, arm.C * sp.Matrix(s.qd) + arm.G)
    G_f = compile_function("G", args[:1] + args[2:], arm.G)
    J_f = compile_function("J", args[:1] + args[2:], arm.J)
    h_f = compile_function("h", args[:1] + args[2:], arm.h)
    p = np.array([values[k] for k in params])
    model, tip_joint, tool_xyz = _pin_model(joints, links, tool, gravity, values)
    data = model.createData()
    rng = np.random.default_rng(11)
    for _ in range(20):
        q, qd = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-2.0, 2.0, 3)
        M_pin = pin.crba(model, data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        scale = np.abs(M_pin).max()
        assert np.abs(M_f(q, p) - M_pin).max() <= TOL * scale
        nle = pin.nonLinearEffects(model, data, q, qd)
        assert np.abs(bias_f(q, qd, p) - nle).max() <= TOL * max(1.0, np.abs(nle).max())
        grav = pin.computeGeneralizedGravity(model, data, q)
        assert np.abs(G_f(q, p) - grav).max() <= TOL * max(1.0, np.abs(grav).max())
        pin.forwardKinematics(model, data, q)
        pin.computeJointJacobians(model, data, q)
        oMi = data.oMi[tip_joint]
        tip = oMi.act(tool_xyz)
        assert np.abs(h_f(q, p) - tip[list(axes)]).max() <= TOL
        Jj = pin.getJointJacobian(model, data, tip_joint, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        r = tip - oMi.translation
        J_tip = Jj[:3] - np.cross(r, Jj[3:].T).T  # v_tip = v_joint + w x r
        assert np.abs(J_f(q, p) - J_tip[list(axes)]).max() <= TOL


def test_chain_rejects_bad_descriptions():
    m = sp.Symbol("m", positive=True)
    with pytest.raises(ValueError, match="at least one joint"):
        chain_arm("empty", [], [], (0, 0, 0), (m,), ())
    with pytest.raises(ValueError, match="one link per joint"):
        chain_arm("short", [RevoluteJoint((0, 0, 0))], [], (0, 0, 0), (m,), ())


URDF = """<?xml version="1.0"?>
<robot name="arm3">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.2 0 0" rpy="0 0 0.3"/><mass value="3.0"/>
    <inertia ixx="0.01" ixy="0.001" ixz="0" iyy="0.04" iyz="0" izz="0.045"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.15 0.01 0"/><mass value="2.0"/>
    <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.021"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0.1 0 0.02" rpy="0.3 -0.2 0.5"/><mass value="1.0"/>
    <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.005" iyz="0.0005" izz="0.006"/></inertial></link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3.2" upper="3.2" effort="10" velocity="10"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.4 0 0.05" rpy="0.2 0 0"/>
    <axis xyz="0 1 0"/><limit lower="-3.2" upper="3.2" effort="10" velocity="10"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/><origin xyz="0.3 0 0"/>
    <axis xyz="0 1 1"/><limit lower="-3.2" upper="3.2" effort="10" velocity="10"/></joint>
  <joint name="tip" type="fixed"><parent link="l3"/><child link="tool"/><origin xyz="0.25 0 0"/></joint>
</robot>
"""


def test_urdf_chain_matches_pinocchio_reading_the_same_file(tmp_path):
    """Our URDF reader + derivation against Pinocchio's own URDF parser and algorithms."""
    from teleadapt.models.urdf import load_urdf

    path = tmp_path / "arm3.urdf"
    path.write_text(URDF)
    uc = load_urdf(path)
    assert uc.joint_names == ("j1", "j2", "j3") and uc.tool_xyz == (0.25, 0.0, 0.0)
    arm = chain_arm("arm3", uc.joints, uc.links, uc.tool_xyz, (), (), gravity=(0, 0, -9.81))
    s = arm.symbols
    M_f = compile_function("M", [("q", s.q)], arm.M)
    bias_f = compile_function("bias", [("q", s.q), ("qd", s.qd)], arm.C * sp.Matrix(s.qd) + arm.G)
    h_f = compile_function("h", [("q", s.q)], arm.h)
    model = pin.buildModelFromXML(URDF)
    data = model.createData()
    fid = model.getFrameId("tool")
    rng = np.random.default_rng(5)
    for _ in range(10):
        q, qd = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-2.0, 2.0, 3)
        M_pin = pin.crba(model, data, q)
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        assert np.abs(M_f(q) - M_pin).max() <= TOL * np.abs(M_pin).max()
        nle = pin.nonLinearEffects(model, data, q, qd)
        assert np.abs(bias_f(q, qd) - nle).max() <= TOL * max(1.0, np.abs(nle).max())
        pin.framesForwardKinematics(model, data, q)
        assert np.abs(h_f(q) - data.oMf[fid].translation).max() <= TOL


def test_urdf_continuous_joint_reads_as_revolute(tmp_path):
    from teleadapt.models.urdf import load_urdf

    a, b = tmp_path / "a.urdf", tmp_path / "b.urdf"
    a.write_text(URDF)
    b.write_text(URDF.replace('name="j3" type="revolute"', 'name="j3" type="continuous"'))
    assert load_urdf(a) == load_urdf(b)


@pytest.mark.parametrize(
    "text, fragment",
    [
        (URDF.replace('<child link="l3"/>', '<child link="l2"/>', 1), "two parent joints"),
        (URDF.replace('ixx="0.01" ixy="0.001"', 'ixx="-0.5" ixy="0.001"'), "positive semi-definite"),
        (URDF.replace('name="j3" type="revolute"', 'name="j3" type="prismatic"'), "not supported"),
        ("<robot name='x'><link name='a'/></robot>", "no moving joint"),
        ("<robot", "cannot read as XML"),
    ],
)
def test_urdf_errors_name_the_problem(tmp_path, text, fragment):
    from teleadapt.models.urdf import URDFError, load_urdf

    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(URDFError, match=fragment):
        load_urdf(path)


def test_dh_rows_give_the_same_chain_as_their_transforms():
    """A spatial DH chain: our tool position and M against DH matrices multiplied out numerically here."""
    from teleadapt.models.chain import DHRow, from_dh

    rows_num = [(0.3, 0.05, np.pi / 2), (0.0, 0.4, 0.0), (0.1, 0.35, -np.pi / 3)]
    links = [
        RigidLink(2.0, (0.0, -0.1, 0.0), (0.02, 0.0, 0.0, 0.01, 0.0, 0.02)),
        RigidLink(1.5, (-0.2, 0.0, 0.0), (0.004, 0.0, 0.0, 0.02, 0.0, 0.02)),
        RigidLink(1.0, (-0.15, 0.0, 0.02), (0.003, 0.0, 0.0, 0.01, 0.001, 0.012)),
    ]
    rows = [
        DHRow(sp.nsimplify(d), sp.nsimplify(a), sp.nsimplify(al, [sp.pi]), ln)
        for (d, a, al), ln in zip(rows_num, links, strict=True)
    ]
    joints, clinks, tool = from_dh(rows)
    arm = chain_arm("dh3", joints, clinks, tool, (), (), gravity=(0, 0, -9.81))
    s = arm.symbols
    h_f = compile_function("h", [("q", s.q)], arm.h)
    M_f = compile_function("M", [("q", s.q)], arm.M)
    G_f = compile_function("G", [("q", s.q)], arm.G)

    def dh(theta, d, a, al):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(al), np.sin(al)
        return np.array(
            [[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1.0]]
        )

    def frames(q):
        T, out = np.eye(4), []
        for qi, row in zip(q, rows_num, strict=True):
            T = T @ dh(qi, *row)
            out.append(T)
        return out

    def energy_terms(q, qd, eps=1e-6):
        """Kinetic-energy inertia and potential of the DH model by numeric differentiation."""

        def coms(qq):
            return [F[:3, :3] @ np.array(ln.com) + F[:3, 3] for F, ln in zip(frames(qq), links, strict=True)]

        M = np.zeros((3, 3))
        Fq = frames(q)
        for i, ln in enumerate(links):
            Jv = np.column_stack([(coms(q + eps * e)[i] - coms(q - eps * e)[i]) / (2 * eps) for e in np.eye(3)])
            Jw = np.zeros((3, 3))
            z = np.array([0, 0, 1.0])
            for j in range(i + 1):
                Jw[:, j] = (np.eye(3) if j == 0 else Fq[j - 1][:3, :3]) @ z
            ixx, ixy, ixz, iyy, iyz, izz = ln.inertia
            I_com = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
            R = Fq[i][:3, :3]
            M += ln.mass * Jv.T @ Jv + Jw.T @ R @ I_com @ R.T @ Jw

        def U(qq):
            return sum(ln.mass * 9.81 * c[2] for c, ln in zip(coms(qq), links, strict=True))

        G = np.array([(U(q + eps * e) - U(q - eps * e)) / (2 * eps) for e in np.eye(3)])
        return M, G

    rng = np.random.default_rng(8)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 3)
        assert np.abs(h_f(q) - frames(q)[-1][:3, 3]).max() <= 1e-12
        M_ref, G_ref = energy_terms(q, None)
        assert np.abs(M_f(q) - M_ref).max() <= 1e-8 * np.abs(M_ref).max()
        assert np.abs(G_f(q) - G_ref).max() <= 1e-7 * max(1.0, np.abs(G_ref).max())
