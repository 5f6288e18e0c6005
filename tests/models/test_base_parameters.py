"""Base (identifiable) parameter sets: full column rank, exact grouping, and the torques they reproduce.

Models: the paper's contact master of the two-link arm, the rehabilitation robot, a planar three-link
rigid-body chain, a hand-made inertia with a non-proportional dependence, and a chain with
floating-point geometry.
"""

import numpy as np
import pytest
import sympy as sp

from teleadapt.models import symbolic
from teleadapt.models.base import BaseParameterization, base_parameters
from teleadapt.models.chain import RevoluteJoint, RigidLink, chain_arm
from teleadapt.models.codegen import compile_function
from teleadapt.models.model import side_model
from teleadapt.models.regressor import (
    DynamicParameterization,
    ParameterizationError,
    dynamic_parameterization,
    group_monomials,
    monomial_regressor,
)

TOL = 1e-10


def _free(arm):
    return symbolic.combine(
        arm, symbolic.Interaction.make("environment", arm.m, mass=False, damping=False, stiffness=False)
    )


def _rod(m, length):
    """Uniform slender rod along the link's x axis from its joint (as in test_chain_pinocchio)."""
    i = m * length**2 / 12
    return RigidLink(m, (length / 2, 0, 0), (0, 0, 0, i, 0, i))


@pytest.fixture(scope="module")
def contact_master():
    return side_model("two_link_planar", "operator", force_axes=(0,))


@pytest.fixture(scope="module")
def three_link():
    l1, l2, l3, m1, m2, m3 = sp.symbols("l1 l2 l3 m1 m2 m3", positive=True)
    joints = [RevoluteJoint((0, 0, 0)), RevoluteJoint((l1, 0, 0)), RevoluteJoint((l2, 0, 0))]
    links = [_rod(m1, l1), _rod(m2, l2), _rod(m3, l3)]
    gravity = (0, -sp.Rational(981, 100), 0)  # rational, so that the symbolic check runs too
    arm = chain_arm(
        "planar3", joints, links, (l3, 0, 0), (l1, l2, l3, m1, m2, m3), (l1, l2, l3), gravity=gravity, task_axes=(0, 1)
    )
    return _free(arm)


def _dependent_inertia():
    """``M = diag(a + c, b + c/2)`` and ``G = (a + c) cos q1, (b + c/2) sin q2``: column c = a + b/2.

    No two columns are proportional, so :func:`group_monomials` keeps all three.
    """
    s = symbolic.ArmSymbols.make(2)
    q1, q2 = s.q
    a, b, c = sp.symbols("a b c", positive=True)
    M = sp.Matrix([[a + c, 0], [0, b + c / 2]])
    G = sp.Matrix([(a + c) * sp.cos(q1), (b + c / 2) * sp.sin(q2)])
    arm = symbolic.inertia_arm("dependent", s, (a, b, c), (), M, sp.Matrix([q1, q2]), G)
    return _free(arm), (a, b, c)


def _float_chain():
    """Planar three-link chain, horizontal, with float lengths and symbolic masses and inertias."""
    lengths = [sp.Float(0.4123), sp.Float(0.3517), sp.Float(0.2791)]
    masses = sp.symbols("m1 m2 m3", positive=True)
    inertias = sp.symbols("I1 I2 I3", positive=True)
    joints = [RevoluteJoint((0, 0, 0)), RevoluteJoint((lengths[0], 0, 0)), RevoluteJoint((lengths[1], 0, 0))]
    links = [
        RigidLink(m, (length / 2, 0, 0), (0, 0, 0, 0, 0, i))
        for m, length, i in zip(masses, lengths, inertias, strict=True)
    ]
    arm = chain_arm("float3", joints, links, (lengths[2], 0, 0), masses + inertias, (), task_axes=(0, 1))
    return _free(arm)


def _samples(n, count, seed):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        yield (rng.uniform(-np.pi, np.pi, n), rng.uniform(-2, 2, n), rng.uniform(-2, 2, n), rng.uniform(-2, 2, n))


def _regressor_args(model):
    s = model.arm.symbols
    return [("q", s.q), ("qd", s.qd), ("qdr", s.qdr), ("qddr", s.qddr)]


def _stacked(model, Y, count=30, seed=123):
    f = compile_function("Y", _regressor_args(model), Y)
    return np.vstack([f(*x) for x in _samples(model.arm.n, count, seed)])


def _assert_reproduces_torque(model, base, seed=99):
    """``Y_base theta_base == M qddr + C qdr + G`` at random states and positive parameter values."""
    s, params = model.arm.symbols, model.parameters
    qp = [("q", s.q), ("p", params)]
    M = compile_function("M", qp, model.M)
    C = compile_function("C", [("q", s.q), ("qd", s.qd), ("p", params)], model.C)
    G = compile_function("G", qp, model.G)
    Y = compile_function("Y", _regressor_args(model), base.Y)
    theta = compile_function("theta", [("p", params)], sp.Matrix(base.theta))
    rng = np.random.default_rng(seed)
    for q, qd, qdr, qddr in _samples(model.arm.n, 10, seed):
        p = rng.uniform(0.5, 2.0, len(params))
        tau = M(q, p) @ qddr + C(q, qd, p) @ qdr + G(q, p)
        err = np.max(np.abs(Y(q, qd, qdr, qddr) @ theta(p) - tau))
        assert err <= TOL * np.max(np.abs(tau)), f"{base.name}: error {err:.3e} at q={q}"


def _contains(base, expr):
    return any(sp.expand(t - expr) == 0 for t in base.theta)


def test_contact_master_base_set(contact_master):
    model = contact_master.symbolic
    l1, l2, m1, m2 = model.arm.parameters
    m_h = model.interaction.m
    monomials, Y_mono = monomial_regressor(model)
    assert len(monomials) == 13
    rank_mono = np.linalg.matrix_rank(_stacked(model, Y_mono))

    # the paper's 10-entry vector is rank deficient: the l1*l2*m2 and l1*l2*m_h columns are identical
    paper = contact_master.dynamic
    assert len(paper.theta) == 10
    i, j = paper.theta.index(l1 * l2 * m2), paper.theta.index(l1 * l2 * m_h)
    assert (paper.Y[:, i] - paper.Y[:, j]).applyfunc(sp.expand) == sp.zeros(2, 1)
    assert np.linalg.matrix_rank(_stacked(model, paper.Y)) == 9

    base = base_parameters(model)
    assert isinstance(base, BaseParameterization) and isinstance(base, DynamicParameterization)
    assert rank_mono == 9
    assert base.rank == len(base.theta) == base.Y.shape[1] == rank_mono
    sv = np.linalg.svd(_stacked(model, base.Y, seed=321), compute_uv=False)
    assert sv[-1] > 1e-6 * sv[0], sv
    assert _contains(base, l1 * l2 * m2 + l1 * l2 * m_h)
    assert _contains(base, l1**2 * (m1 + m2 + m_h))
    # groups agree with theta, the result does not depend on the seed, and it is a valid parameterization
    for t, g in zip(base.theta, base.groups, strict=True):
        assert sp.expand(t - sum(c * m for m, c in g)) == 0
    assert base_parameters(model, seed=5).theta == base.theta
    assert dynamic_parameterization(model, "check", base.theta).Y == base.Y


def test_base_set_reproduces_torques(contact_master, three_link):
    rehab = side_model("rehab_quanser", "operator", active=(False, False, False), parameterization="grouped")
    sizes = {}
    for name, model in [("two_link", contact_master.symbolic), ("rehab", rehab.symbolic), ("planar3", three_link)]:
        base = base_parameters(model, name)
        _assert_reproduces_torque(model, base)
        sizes[name] = (len(monomial_regressor(model)[0]), base.rank)
    assert sizes == {"two_link": (13, 9), "rehab": (3, 3), "planar3": (16, 9)}


def test_three_link_groups(three_link):
    l1, l2, _, m1, m2, m3 = three_link.arm.parameters
    base = base_parameters(three_link)
    # rods: the distal links' masses act at the joints, so they fold into the proximal link's terms
    assert _contains(base, l1**2 * (m1 + 3 * m2 + 3 * m3))
    assert _contains(base, l1 * l2 * (m2 + 2 * m3))
    assert _contains(base, l1 * (m1 + 2 * m2 + 2 * m3))
    assert all(c.is_Rational for g in base.groups for _, c in g)


def test_non_proportional_dependence_is_reduced():
    model, (a, b, c) = _dependent_inertia()
    grouped = group_monomials(model)
    assert len(grouped.theta) == 3  # no two columns are proportional
    assert monomial_regressor(model)[0] == (a, c, b)  # order of occurrence: a and c are kept
    base = base_parameters(model)
    assert base.rank == 2
    # column b = 2 (column c - column a), so b folds into both base parameters
    assert base.groups == (((a, 1), (b, -2)), ((c, 1), (b, 2)))
    assert _contains(base, a - 2 * b) and _contains(base, c + 2 * b)
    _assert_reproduces_torque(model, base)


def test_float_geometry():
    model = _float_chain()
    m1, I1 = model.arm.parameters[0], model.arm.parameters[3]
    assert len(monomial_regressor(model)[0]) == 6
    base = base_parameters(model)
    # horizontal plane: link 1's mass acts only through its inertia about joint 1, m1 c1^2 + I1
    assert base.rank == 5
    (group,) = [g for g in base.groups if len(g) > 1]
    assert group[0] == (m1, 1) and group[1][0] == I1
    assert isinstance(group[1][1], sp.Float)
    assert float(group[1][1]) == pytest.approx(1 / (0.4123 / 2) ** 2, rel=1e-9)
    _assert_reproduces_torque(model, base)


def test_describe_names_merged_monomials(contact_master):
    base = base_parameters(contact_master.symbolic)
    lines = base.describe()
    assert len(lines) == base.rank
    merged = 0
    for line, group in zip(lines, base.groups, strict=True):
        if len(group) > 1:
            merged += 1
            assert f"(merges {len(group)} monomials)" in line
            for monomial, _ in group:
                assert str(monomial) in line, (line, monomial)
        else:
            assert "merges" not in line
    assert merged == 3
    assert "theta_3 = l1*l2*m2 + l1*l2*m_h  (merges 2 monomials)" in lines


def test_parameter_free_term_raises():
    s = symbolic.ArmSymbols.make(1)
    a = sp.Symbol("a", positive=True)
    arm = symbolic.inertia_arm("offset", s, (a,), (), sp.Matrix([[a]]), sp.Matrix([s.q[0]]), sp.Matrix([1]))
    with pytest.raises(ParameterizationError, match="does not depend on any parameter"):
        base_parameters(_free(arm))


@pytest.mark.parametrize(
    "error, fragment",
    [(sp.Rational(1, 10**12), "not exactly the combination"), (sp.Rational(1, 10**6), "differs from")],
)
def test_wrong_coefficient_is_caught(contact_master, monkeypatch, error, fragment):
    """A coefficient that is off is caught: symbolically when tiny, numerically when visible."""
    import teleadapt.models.base as base_module

    exact = base_module._coefficient
    # the coefficients that are 1 to round-off (the least-squares solve gives 1 +- a few ulp, as LAPACK builds
    # differ: exactly 1.0 with some, never with NumPy 2.4's) are made wrong by `error`
    monkeypatch.setattr(base_module, "_coefficient", lambda x: exact(x) + error if abs(x - 1.0) < 1e-12 else exact(x))
    with pytest.raises(ParameterizationError, match=fragment):
        base_parameters(contact_master.symbolic)
