"""Chain descriptions written as URDF, read by Pinocchio and by our reader, against the symbolic model.

Each chain is derived symbolically by :func:`teleadapt.models.chain.chain_arm` (compiled with
:func:`teleadapt.models.codegen.compile_function`) and written with
:func:`teleadapt.models.urdf_writer.chain_to_urdf`; :class:`PinocchioReference` on that text must give
the same M, C(q, qd) qd + G, G, tool position and tool Jacobian to 1e-9 relative on seeded random
states, and :func:`load_urdf` must give back the same numbers as the description.
"""

import functools
import sys

import numpy as np
import pytest
import sympy as sp

pytest.importorskip("pinocchio")

from checks import assert_close
from teleadapt.models.chain import RevoluteJoint, RigidLink, chain_arm
from teleadapt.models.codegen import compile_function
from teleadapt.models.pinocchio_ref import PinocchioReference
from teleadapt.models.urdf import load_urdf
from teleadapt.models.urdf_writer import chain_to_urdf, numeric_chain

TOL = 1e-9


def _rod(m, length, along):
    """A uniform slender rod of mass m [kg], length [m] along the link's ``along`` axis from its joint."""
    com, diag = [0, 0, 0], [m * length**2 / 12] * 3
    com[along], diag[along] = length / 2, 0
    return RigidLink(m, tuple(com), (diag[0], 0, 0, diag[1], 0, diag[2]))


def _planar_three_link():
    l1, l2, l3, m1, m2, m3 = params = sp.symbols("l1 l2 l3 m1 m2 m3", positive=True)
    joints = [RevoluteJoint((0, 0, 0)), RevoluteJoint((l1, 0, 0)), RevoluteJoint((l2, 0, 0))]
    links = [_rod(m1, l1, 0), _rod(m2, l2, 0), _rod(m3, l3, 0)]
    values = dict(zip(params, (0.4, 0.35, 0.25, 3.0, 2.0, 1.0), strict=True))
    return joints, links, (l3, 0, 0), params, (0, -9.81, 0), (0, 1), values


def _spatial_three_dof():
    """Base yaw, then two pitch joints (a tilted one): a common 3-DOF haptic master; 3-D position task."""
    d0, a1, a2, m1, m2, m3 = params = sp.symbols("d0 a1 a2 m1 m2 m3", positive=True)
    joints = [
        RevoluteJoint((0, 0, 0), axis=(0, 0, 1)),
        RevoluteJoint((0, 0, d0), rpy=(0.1, 0, 0), axis=(0, 1, 0)),
        RevoluteJoint((a1, 0, 0), axis=(0, 1, 0)),
    ]
    links = [_rod(m1, d0, 2), _rod(m2, a1, 0), _rod(m3, a2, 0)]
    values = dict(zip(params, (0.15, 0.3, 0.25, 0.8, 0.5, 0.3), strict=True))
    return joints, links, (a2, 0, 0), params, (0, 0, -9.81), (0, 1, 2), values


def _two_point_masses():
    """Example 1: planar two-link arm, point masses m1, m2 at the distal ends, no link inertia."""
    l1, l2, m1, m2 = params = sp.symbols("l1 l2 m1 m2", positive=True)
    joints = [RevoluteJoint((0, 0, 0)), RevoluteJoint((l1, 0, 0))]
    links = [RigidLink(m1, (l1, 0, 0), (0,) * 6), RigidLink(m2, (l2, 0, 0), (0,) * 6)]
    values = {"l1": 0.5, "l2": 0.4, "m1": 1.2, "m2": 0.9}  # by name
    return joints, links, (l2, 0, 0), params, (0, -9.81, 0), (0, 1), values


def _massless_rotor():
    """A massless link with rotational inertia (and an off-centre COM) then a point mass, tilted axis."""
    a, b, m, ia, ib, ic, iab = params = sp.symbols("a b m ia ib ic iab", positive=True)
    joints = [
        RevoluteJoint((0, 0, 0)),
        RevoluteJoint((a, 0, 0), rpy=(0.3, 0, 0), axis=(0, sp.Rational(3, 5), sp.Rational(4, 5))),
    ]
    links = [RigidLink(0, (a / 2, 0, 0), (ia, iab, 0, ib, 0, ic)), RigidLink(m, (b, 0, 0), (0,) * 6)]
    values = dict(zip(params, (0.3, 0.2, 0.7, 0.02, 0.03, 0.04, 0.005), strict=True))
    return joints, links, (b, 0, 0), params, (0, 0, -9.81), (0, 1, 2), values


CHAINS = {
    "planar3": _planar_three_link,
    "spatial3": _spatial_three_dof,
    "point_masses": _two_point_masses,
    "massless_rotor": _massless_rotor,
}


@functools.cache
def _symbolic(case):
    """The compiled symbolic model of a chain (derived once per test session)."""
    joints, links, tool, params, gravity, axes, values = CHAINS[case]()
    arm = chain_arm(case, joints, links, tool, params, (), gravity=gravity, task_axes=axes)
    s = arm.symbols
    q, qd, p = ("q", s.q), ("qd", s.qd), ("p", params)
    fns = {
        "M": compile_function("M", [q, p], arm.M),
        "G": compile_function("G", [q, p], arm.G),
        "bias": compile_function("bias", [q, qd, p], arm.C * sp.Matrix(s.qd) + arm.G),
        "h": compile_function("h", [q, p], arm.h),
        "J": compile_function("J", [q, p], arm.J),
    }
    pv = np.array([values[k] if k in values else values[k.name] for k in params])
    return fns, pv, len(joints)


@pytest.mark.parametrize("joint_type", ["revolute", "continuous"])
@pytest.mark.parametrize("case", list(CHAINS))
def test_written_urdf_matches_symbolic_model(case, joint_type):
    joints, links, tool, _, gravity, axes, values = CHAINS[case]()
    fns, p, n = _symbolic(case)
    ref = PinocchioReference.from_urdf_string(
        chain_to_urdf(case, joints, links, tool, values, joint_type=joint_type), gravity=gravity
    )
    assert ref.n == n and ref.joint_names == tuple(f"joint{i}" for i in range(1, n + 1))
    axes = list(axes)
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, qd = rng.uniform(-np.pi, np.pi, n), rng.uniform(-2.0, 2.0, n)
        M = ref.M(q)
        assert_close(fns["M"](q, p), M, np.abs(M).max(), TOL, "M")
        bias, G = ref.bias(q, qd), ref.G(q)
        assert_close(fns["bias"](q, qd, p), bias, max(1.0, np.abs(bias).max()), TOL, "bias")
        assert_close(fns["G"](q, p), G, max(1.0, np.abs(G).max()), TOL, "G")
        assert_close(fns["h"](q, p), ref.tool_position(q)[axes], 1.0, TOL, "tool position")
        assert_close(fns["J"](q, p), ref.tool_jacobian(q)[axes], 1.0, TOL, "tool Jacobian")


def test_point_masses_stay_point_masses():
    """Example 1 in closed form: M = [[m1 l1^2 + m2 (l1^2 + l2^2 + 2 l1 l2 c2), ...]]."""
    joints, links, tool, _, gravity, _, v = _two_point_masses()
    ref = PinocchioReference.from_urdf_string(chain_to_urdf("ex1", joints, links, tool, v), gravity=gravity)
    assert [float(i.mass) for i in ref.model.inertias[1:]] == [v["m1"], v["m2"]]
    assert all(np.all(i.inertia == 0.0) for i in ref.model.inertias)
    l1, l2, m1, m2, c2 = v["l1"], v["l2"], v["m1"], v["m2"], np.cos(0.7)
    m12 = m2 * (l2**2 + l1 * l2 * c2)
    expected = np.array([[m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * c2), m12], [m12, m2 * l2**2]])
    assert_close(ref.M([0.2, 0.7]), expected, np.abs(expected).max(), 1e-12, "M")


@pytest.mark.parametrize("case", list(CHAINS))
def test_load_urdf_reads_back_the_same_numbers(case, tmp_path):
    joints, links, tool, _, _, _, values = CHAINS[case]()
    path = tmp_path / f"{case}.urdf"
    path.write_text(chain_to_urdf(case, joints, links, tool, values))
    uc = load_urdf(path)
    nj, nl, nt = numeric_chain(joints, links, tool, values)
    assert uc.name == case and uc.joint_names == tuple(f"joint{i}" for i in range(1, len(nj) + 1))
    assert uc.tool_xyz == nt and list(uc.links) == nl  # bit for bit: numbers are written with repr
    for a, b in zip(uc.joints, nj, strict=True):
        assert a.xyz == b.xyz and a.rpy == b.rpy
        assert np.abs(np.subtract(a.axis, b.axis)).max() <= 1e-15  # load_urdf normalises the axis
    assert PinocchioReference.from_urdf(path).n == len(nj)


@pytest.mark.parametrize(
    "edit, fragment",
    [
        (
            lambda j, ln, t, v: (j, ln, t, {k: x for k, x in v.items() if k != "l2"}),
            "links[1].com[0]: depends on symbol l2 with no value",
        ),
        (
            lambda j, ln, t, v: ([j[0], RevoluteJoint((sp.Symbol("d"), 0, 0))], ln, t, v),
            "joints[1].xyz[0]: depends on symbol d with no value",
        ),
        (
            lambda j, ln, t, v: (
                j,
                [RigidLink(sp.Symbol("m1") * sp.Symbol("k") * sp.Symbol("c"), (0, 0, 0), (0,) * 6), ln[1]],
                t,
                v,
            ),
            "links[0].mass: depends on symbols c, k with no value",
        ),
        (
            lambda j, ln, t, v: (j, ln, (sp.Symbol("l2") / sp.Symbol("z"), 0, 0), {**v, "z": 0.0}),
            "tool_xyz[0]: evaluates to zoo, not a finite number",
        ),
        (lambda j, ln, t, v: (j, [RigidLink(-1.0, (0, 0, 0), (0,) * 6), ln[1]], t, v), "links[0].mass: must be >= 0"),
        (lambda j, ln, t, v: ([RevoluteJoint((0, 0, 0), axis=(0, 1, 1)), j[1]], ln, t, v), "must be a unit vector"),
        (lambda j, ln, t, v: (j, ln[:1], t, v), "2 joints but 1 links"),
        (lambda j, ln, t, v: ([], [], t, v), "at least one joint"),
    ],
)
def test_writer_errors_name_the_entry(edit, fragment):
    joints, links, tool, _, _, _, values = _two_point_masses()
    args = edit(joints, links, tool, values)
    with pytest.raises(ValueError) as info:
        chain_to_urdf("ex1", *args)
    assert fragment in str(info.value)


def test_reference_rejects_what_it_cannot_represent(monkeypatch):
    joints, links, tool, _, _, _, values = _two_point_masses()
    text = chain_to_urdf("ex1", joints, links, tool, values)
    with pytest.raises(ValueError, match="joint_type"):
        chain_to_urdf("ex1", joints, links, tool, values, joint_type="prismatic")
    with pytest.raises(ValueError, match="need a serial chain of 1-DOF revolute joints"):
        PinocchioReference.from_urdf_string(
            text.replace('name="joint2" type="revolute"', 'name="joint2" type="prismatic"')
        )
    with pytest.raises(ValueError, match="no frame 'flange'"):
        PinocchioReference.from_urdf_string(text, tool_frame="flange")
    with pytest.raises(ValueError, match=r"q: need shape \(2,\)"):
        PinocchioReference.from_urdf_string(text).M(np.zeros(3))
    monkeypatch.setitem(sys.modules, "pinocchio", None)  # as if not installed
    with pytest.raises(ImportError, match="Pinocchio is needed for this check: pip install pin"):
        PinocchioReference.from_urdf_string(text)
