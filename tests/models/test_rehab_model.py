"""The Quanser rehabilitation robot of Section 5.2 against independent numeric references.

Every reference here is written out numerically in this file, not taken from
:mod:`teleadapt.models.catalog.rehab` or :mod:`teleadapt.models.symbolic`:

* the inertia matrix ``M_q = [[a1, -a2/2 sin(q1 - q2)], [-a2/2 sin(q1 - q2), a3]]`` and the task map
  ``x = l1 cos q1 + l2 sin q2``, ``y = l1 sin q1 - l2 cos q2`` are typed in from the paper
  (:func:`paper_M`, :func:`paper_h`); so is the printed Jacobian and the printed (wrong) ``C_q``;
* derivatives are taken numerically: complex-step derivatives (exact to rounding) of the hand-typed
  ``M`` and ``h``; five-point central differences (step 1e-3, truncation O(h^4)) for time derivatives
  along ``qd``; a plain central difference (step 1e-6) of the compiled ``h``;
* the Coriolis references are the Christoffel symbols of the hand-typed ``M`` built from its
  complex-step partial derivatives, and the Euler-Lagrange vector ``M_dot qd - 1/2 d(qd^T M qd)/dq``;
* identities of the compiled kernels (``Y_d theta_d = M qddr + C qdr + G``, ``Y_k theta_k = J qd``,
  ``Y_M``, ``J_k``, ``h_k``) are evaluated on seeded random samples with random positive parameters
  (``alpha2 < 2 sqrt(alpha1 alpha3)`` so that ``M`` stays positive definite) and with Table 3.

Tolerances are relative to the magnitude of the terms being compared: 1e-10 for identities that hold in
exact arithmetic (complex-step references included), 1e-9 for five-point differences, 1e-7 for the
step-1e-6 central difference.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from checks import along
from checks import assert_close as _assert_close
from teleadapt.models.catalog import rehab
from teleadapt.models.model import side_model

ROBOT = "rehab_quanser"
TOL = 1e-10
FD5_TOL = 1e-9
FD2_TOL = 1e-7
KINDS = ("operator", "environment")

#: Table 3 of the paper, typed in from the paper.
PRINTED_TABLE_3 = dict(l1=0.254, l2=0.2667, alpha1=0.06256, alpha2=0.00289, alpha3=0.04194)


def free(kind: str):
    return side_model(ROBOT, kind, active=(False, False, False))


# ----------------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------------


def assert_close(actual, expected, scale, tol=TOL, what=""):
    _assert_close(actual, expected, scale, tol, what)


def cs_partials(f, q, h=1e-30):
    """Complex-step partial derivatives ``[df/dq_0, df/dq_1, ...]`` of an analytic ``f``."""
    out = []
    for j in range(len(q)):
        dq = np.zeros(len(q), dtype=complex)
        dq[j] = 1j * h
        out.append(np.imag(f(np.asarray(q, dtype=complex) + dq)) / h)
    return out


def skew_part_error(A):
    return float(np.max(np.abs(A + A.T)))


def random_values(rng) -> dict:
    """Random positive parameters with ``alpha2 < 2 sqrt(alpha1 alpha3)`` (M positive definite)."""
    l1, l2 = rng.uniform(0.15, 0.6, 2)
    a1, a3 = rng.uniform(0.01, 0.2, 2)
    a2 = rng.uniform(0.05, 0.9) * 2.0 * math.sqrt(a1 * a3)
    return dict(l1=l1, l2=l2, alpha1=a1, alpha2=a2, alpha3=a3)


def random_state(rng, scale=3.0):
    q = rng.uniform(-math.pi, math.pi, 2)
    qd, qdr, qddr = (rng.uniform(-scale, scale, 2) for _ in range(3))
    return q, qd, qdr, qddr


# --- hand-typed formulas of Section 5.2 ---------------------------------------------------------------


def paper_M(q, v):
    """The printed ``M_q`` (works on complex ``q``)."""
    m12 = -0.5 * v["alpha2"] * np.sin(q[0] - q[1])
    return np.array([[v["alpha1"], m12], [m12, v["alpha3"]]])


def paper_h(q, l1, l2):
    """The printed task map (works on complex ``q``)."""
    return np.array([l1 * np.cos(q[0]) + l2 * np.sin(q[1]), l1 * np.sin(q[0]) - l2 * np.cos(q[1])])


def paper_J(q, l1, l2):
    """The printed Jacobian (works on complex ``q``)."""
    return np.array([[-l1 * np.sin(q[0]), l2 * np.cos(q[1])], [l1 * np.cos(q[0]), l2 * np.sin(q[1])]])


def printed_C(q, qd, v):
    """The printed ``C_q`` of Section 5.2 (wrong, docs/paper-errata.md item 7)."""
    c = 0.5 * v["alpha2"] * math.sin(q[0] - q[1])
    return np.array([[0.0, c * qd[1]], [c * qd[0], 0.0]])


def christoffel_reference(q, qd, v):
    """``C_kj = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) qd_i`` from complex-step partials."""
    dM = cs_partials(lambda x: paper_M(x, v), q)
    C = np.zeros((2, 2))
    for k in range(2):
        for j in range(2):
            C[k, j] = sum(0.5 * (dM[i][k, j] + dM[j][k, i] - dM[k][i, j]) * qd[i] for i in range(2))
    return C


def euler_lagrange_coriolis(q, qd, v, M_of=None):
    """``d/dt(M qd) - dT/dq`` at ``qdd = 0``, ``T = qd^T M(q) qd / 2``: ``M_dot`` five-point along ``qd``,
    ``dT/dq`` by complex step; ``M_of(q)`` defaults to the hand-typed ``M_q``."""
    M_of = M_of or (lambda x: paper_M(x, v))
    Mdot = along(M_of, q, qd)
    dT = np.array([0.5 * qd @ d @ qd for d in cs_partials(M_of, q)])
    return Mdot @ qd - dT


def coriolis_scale(v, qd):
    return 0.5 * v["alpha2"] * float(qd @ qd)


# ----------------------------------------------------------------------------------------------------
# parameters
# ----------------------------------------------------------------------------------------------------


def test_table_3_is_the_printed_table():
    assert rehab.TABLE_3 == PRINTED_TABLE_3
    assert rehab.PARAMETER_NAMES == ("l1", "l2", "alpha1", "alpha2", "alpha3")


@pytest.mark.parametrize("kind", KINDS)
def test_parameter_vectors(kind):
    sm = free(kind)
    assert (sm.n, sm.m) == (2, 2)
    assert sm.parameter_names == ("l1", "l2", "alpha1", "alpha2", "alpha3")
    assert sm.theta_d_names == ("alpha1", "alpha2", "alpha3")
    assert sm.theta_k_names == ("l1", "l2")
    assert sm.force_index == (-1, -1)
    p = sm.parameter_vector(rehab.TABLE_3)
    np.testing.assert_array_equal(p, [0.254, 0.2667, 0.06256, 0.00289, 0.04194])
    np.testing.assert_array_equal(sm.theta_d(p), [0.06256, 0.00289, 0.04194])
    np.testing.assert_array_equal(sm.theta_k(p), [0.254, 0.2667])
    # the mapping follows the names, not the positions
    rng = np.random.default_rng(1)
    v = random_values(rng)
    p = sm.parameter_vector(v)
    np.testing.assert_array_equal(sm.theta_d(p), [v["alpha1"], v["alpha2"], v["alpha3"]])
    np.testing.assert_array_equal(sm.theta_k(p), [v["l1"], v["l2"]])


# ----------------------------------------------------------------------------------------------------
# dynamics
# ----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
def test_regressor_reproduces_slotine_li_torque(kind):
    """``Y_d theta_d = M qddr + C qdr + G``, and equals the same with the hand-built Christoffel C."""
    sm = free(kind)
    rng = np.random.default_rng(11 if kind == "operator" else 12)
    for i in range(150):
        v = rehab.TABLE_3 if i < 20 else random_values(rng)
        p = sm.parameter_vector(v)
        q, qd, qdr, qddr = random_state(rng)
        M, C, G = sm.M(q, p), sm.C(q, qd, p), sm.G(q, p)
        Y = sm.Y_d(q, qd, qdr, qddr)
        assert Y.shape == (2, 3)
        lhs = Y @ sm.theta_d(p)
        scale = float(np.max(np.abs(M) @ np.abs(qddr) + np.abs(C) @ np.abs(qdr) + np.abs(G)))
        assert_close(lhs, M @ qddr + C @ qdr + G, scale, what="Y_d theta_d")
        assert_close(G, np.zeros(2), 1.0, 0.0, "no gravity")
        # against the hand-typed M and the numeric Christoffel matrix
        ref = paper_M(q, v) @ qddr + christoffel_reference(q, qd, v) @ qdr
        assert_close(lhs, ref, scale, what="Y_d theta_d vs hand-typed reference")


@pytest.mark.parametrize("kind", KINDS)
def test_Y_M_gives_the_inertia_matrix(kind):
    sm = free(kind)
    rng = np.random.default_rng(21)
    for _ in range(40):
        v = random_values(rng)
        p = sm.parameter_vector(v)
        q, qd, qdr, qddr = random_state(rng)
        YM = sm.Y_M(q)
        assert YM.shape == (2, 2, 3)
        theta = sm.theta_d(p)
        M = sm.M(q, p)
        assert_close((YM @ theta).T, M, np.max(np.abs(M)), what="(Y_M theta_d)^T = M")
        assert_close(M, paper_M(q, v), np.max(np.abs(M)), what="M vs printed M_q")
        # at any estimate, Y_M theta_hat is the qddr-part of Y_d theta_hat
        theta_hat = theta * rng.uniform(0.2, 2.0, 3) + rng.uniform(-0.05, 0.05, 3)
        part = (sm.Y_d(q, qd, qdr, qddr) - sm.Y_d(q, qd, qdr, np.zeros(2))) @ theta_hat
        M_hat = (YM @ theta_hat).T
        assert_close(M_hat @ qddr, part, np.max(np.abs(M_hat)) * np.max(np.abs(qddr)), what="Y_M vs Y_d")


@pytest.mark.parametrize("kind", KINDS)
def test_inertia_is_the_printed_M_q(kind):
    sm = free(kind)
    rng = np.random.default_rng(31)
    for _ in range(50):
        v = random_values(rng)
        p = sm.parameter_vector(v)
        q = rng.uniform(-2 * math.pi, 2 * math.pi, 2)
        ref = paper_M(q, v)
        assert_close(sm.M(q, p), ref, np.max(np.abs(ref)), what="M")
        assert_close(sm.M_q(q, p), ref, np.max(np.abs(ref)), what="M_q")
        # hand-typed entries, not through paper_M: the off-diagonal is -alpha2/2 sin(q1 - q2)
        assert sm.M(q, p)[0, 1] == pytest.approx(-0.5 * v["alpha2"] * math.sin(q[0] - q[1]), rel=1e-12, abs=1e-300)
        assert sm.M(q, p)[0, 0] == v["alpha1"] and sm.M(q, p)[1, 1] == v["alpha3"]


def test_inertia_symmetric_positive_definite_for_table_3():
    sm = free("operator")
    p = sm.parameter_vector(rehab.TABLE_3)
    a1, a2, a3 = 0.06256, 0.00289, 0.04194
    rng = np.random.default_rng(41)
    # q1 - q2 = +-pi/2 gives the largest coupling
    special = [np.array([a, b]) for a in (0.0, math.pi / 2, -math.pi / 2) for b in (0.0, math.pi / 2, -math.pi / 2)]
    for i in range(200):
        q = special[i] if i < len(special) else rng.uniform(-math.pi, math.pi, 2)
        M = sm.M(q, p)
        np.testing.assert_array_equal(M, M.T)
        eig = np.linalg.eigvalsh(M)
        np.linalg.cholesky(M)
        # exact bounds for [[a1, m], [m, a3]], |m| <= a2 / 2
        mid, half = (a1 + a3) / 2, math.hypot((a1 - a3) / 2, a2 / 2)
        assert eig[0] >= mid - half - 1e-15 > 0.04
        assert eig[-1] <= mid + half + 1e-15


@pytest.mark.parametrize("kind", KINDS)
def test_property_2_skew_symmetry(kind):
    """``M_dot - 2 C`` is skew, ``M_dot`` a five-point difference of the compiled ``M`` along ``qd``."""
    sm = free(kind)
    rng = np.random.default_rng(51)
    for i in range(60):
        v = rehab.TABLE_3 if i < 10 else random_values(rng)
        p = sm.parameter_vector(v)
        q, qd, _, _ = random_state(rng)
        scale = coriolis_scale(v, qd) / max(float(np.max(np.abs(qd))), 1e-12)  # ~ |M_dot|, |C|
        for Mfn, C in ((sm.M, sm.C(q, qd, p)), (sm.M_q, sm.C_q(q, qd, p))):
            Mdot = along(lambda x, Mfn=Mfn, p=p: Mfn(x, p), q, qd)
            assert skew_part_error(Mdot - 2 * C) <= FD5_TOL * scale
            assert_close(Mdot, C + C.T, scale, FD5_TOL, "M_dot = C + C^T")


@pytest.mark.parametrize("kind", KINDS)
def test_christoffel_matrix_and_euler_lagrange_vector(kind):
    """``C`` equals the Christoffel matrix of the hand-typed M; ``C qd`` the Euler-Lagrange vector."""
    sm = free(kind)
    rng = np.random.default_rng(61)
    for i in range(60):
        v = rehab.TABLE_3 if i < 10 else random_values(rng)
        p = sm.parameter_vector(v)
        q, qd, _, _ = random_state(rng)
        C = sm.C(q, qd, p)
        assert_close(sm.C_q(q, qd, p), C, 1.0, 0.0, "C_q = C in free motion")
        m_scale = coriolis_scale(v, qd) / max(float(np.max(np.abs(qd))), 1e-12)
        assert_close(C, christoffel_reference(q, qd, v), m_scale, TOL, "C vs numeric Christoffel")
        # the closed form of docs/paper-errata.md item 7, typed in
        c = 0.5 * v["alpha2"] * math.cos(q[0] - q[1])
        assert_close(C, [[0.0, c * qd[1]], [-c * qd[0], 0.0]], m_scale, TOL, "C closed form")
        el = euler_lagrange_coriolis(q, qd, v)
        assert_close(C @ qd, el, coriolis_scale(v, qd), FD5_TOL, "C qd vs Euler-Lagrange")
        # and via the compiled regressor with qdr = qd, qddr = 0
        assert_close(
            sm.Y_d(q, qd, qd, np.zeros(2)) @ sm.theta_d(p),
            el,
            coriolis_scale(v, qd),
            FD5_TOL,
            "Y_d(q, qd, qd, 0) theta_d vs Euler-Lagrange",
        )


def test_printed_C_q_fails_property_2_and_euler_lagrange():
    """The printed ``C_q`` (sin, equal signs) is neither skew-compatible nor the Coriolis vector."""
    sm = free("operator")
    rng = np.random.default_rng(71)
    el_gaps, skew_gaps = [], []
    for i in range(100):
        v = rehab.TABLE_3 if i < 20 else random_values(rng)
        p = sm.parameter_vector(v)
        q, qd, _, _ = random_state(rng)
        qd = qd + np.sign(qd) * 0.5  # keep both rates away from 0
        cs = coriolis_scale(v, qd)
        m_scale = cs / float(np.max(np.abs(qd)))
        Mdot = along(lambda x, p=p: sm.M(x, p), q, qd)
        el = euler_lagrange_coriolis(q, qd, v)
        Cp, C = printed_C(q, qd, v), sm.C(q, qd, p)
        # ours passes on the same samples
        assert skew_part_error(Mdot - 2 * C) <= FD5_TOL * m_scale
        assert_close(C @ qd, el, cs, FD5_TOL, "ours: C qd")
        # the printed one fails
        el_gaps.append(float(np.max(np.abs(Cp @ qd - el))) / cs)
        skew_gaps.append(skew_part_error(Mdot - 2 * Cp) / m_scale)
    el_gaps, skew_gaps = np.array(el_gaps), np.array(skew_gaps)
    assert np.all(el_gaps > 1e-3), f"printed C qd agrees with Euler-Lagrange at a sample ({el_gaps.min():.2e})"
    assert np.all(skew_gaps > 1e-3), f"printed M_dot - 2C is skew at a sample ({skew_gaps.min():.2e})"
    assert el_gaps.max() > 0.5 and skew_gaps.max() > 0.5


# ----------------------------------------------------------------------------------------------------
# kinematics
# ----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
def test_kinematic_regressor_and_jacobians(kind):
    sm = free(kind)
    rng = np.random.default_rng(81)
    for i in range(60):
        v = rehab.TABLE_3 if i < 10 else random_values(rng)
        l1, l2 = v["l1"], v["l2"]
        p = sm.parameter_vector(v)
        q, qd, _, _ = random_state(rng)
        L = l1 + l2
        vscale = L * float(np.max(np.abs(qd)))
        theta_k = sm.theta_k(p)
        J = sm.J(q, p)
        # h is the printed task map, J its complex-step Jacobian and the printed J
        assert_close(sm.h(q, p), paper_h(q, l1, l2), L, what="h")
        J_cs = np.stack(cs_partials(lambda x, l1=l1, l2=l2: paper_h(x, l1, l2), q), axis=1)
        assert_close(J, J_cs, L, what="J vs complex-step dh/dq")
        assert_close(J, paper_J(q, l1, l2), L, what="J vs printed J")
        step = 1e-6
        J_fd = np.stack([(sm.h(q + step * e, p) - sm.h(q - step * e, p)) / (2 * step) for e in np.eye(2)], axis=1)
        assert_close(J, J_fd, L, FD2_TOL, "J vs central difference of compiled h")
        # Property 3 and the estimate kernels
        assert_close(sm.Y_k(q, qd) @ theta_k, J @ qd, vscale, what="Y_k theta_k = J qd")
        assert_close(sm.J_k(q, theta_k), J, L, what="J_k(q, theta_k) = J")
        assert_close(sm.h_k(q, theta_k), sm.h(q, p), L, what="h_k(q, theta_k) = h")
        theta_hat = rng.uniform(0.05, 1.0, 2)
        assert_close(sm.h_k(q, theta_hat), paper_h(q, *theta_hat), 2.0, what="h_k at an estimate")
        assert_close(sm.J_k(q, theta_hat), paper_J(q, *theta_hat), 2.0, what="J_k at an estimate")
        assert_close(
            sm.Y_k(q, qd) @ theta_hat,
            paper_J(q, *theta_hat) @ qd,
            2.0 * np.max(np.abs(qd)),
            what="Y_k theta_hat = J_hat qd",
        )
        # J_dot = d/dt J along qd
        Jd_fd = along(lambda x, p=p: sm.J(x, p), q, qd)
        scale = L * float(qd @ qd)
        assert_close(sm.J_dot(q, qd, p), Jd_fd, scale, FD5_TOL, "J_dot vs five-point dJ/dt")
        Jd_hand = along(lambda x, l1=l1, l2=l2: paper_J(x, l1, l2), q, qd)
        assert_close(sm.J_dot(q, qd, p), Jd_hand, scale, FD5_TOL, "J_dot vs five-point of printed J")
        assert_close(sm.J_dot_k(q, qd, theta_k), sm.J_dot(q, qd, p), scale, what="J_dot_k")


@pytest.mark.parametrize("values", ["table_3", "random"])
def test_inverse_kinematics_round_trip(values):
    sm = free("operator")
    rng = np.random.default_rng(91 if values == "table_3" else 92)
    for _ in range(60):
        v = rehab.TABLE_3 if values == "table_3" else random_values(rng)
        l1, l2 = v["l1"], v["l2"]
        p = sm.parameter_vector(v)
        r = rng.uniform(abs(l1 - l2) + 2e-3, l1 + l2 - 2e-3)
        phi = rng.uniform(-math.pi, math.pi)
        x, y = r * math.cos(phi), r * math.sin(phi)
        sols = {}
        for branch in ("positive", "negative"):
            q = np.array(rehab.inverse_kinematics(x, y, v, branch))
            assert np.all(np.isfinite(q))
            assert_close(paper_h(q, l1, l2), [x, y], l1 + l2, 1e-12, f"paper h(IK) {branch}")
            assert_close(sm.h(q, p), [x, y], l1 + l2, 1e-12, f"h(IK) {branch}")
            # the docstring: the branch is the sign of q1 - atan2(y, x)
            offset = q[0] - math.atan2(y, x)
            assert offset > 0 if branch == "positive" else offset < 0
            assert rehab.initial_joints([x, y], v, branch) == tuple(q)
            sols[branch] = q
        gap = np.angle(np.exp(1j * (sols["positive"] - sols["negative"])))
        assert np.max(np.abs(gap)) > 1e-3, "the two branches coincide"


@pytest.mark.parametrize("x, y", [(0.6, 0.0), (0.0, -0.5208), (0.4, 0.4), (0.005, 0.0), (0.0, 0.0)])
def test_inverse_kinematics_unreachable(x, y):
    # l1 + l2 = 0.5207 and |l1 - l2| = 0.0127 for Table 3
    with pytest.raises(ValueError, match="out of reach") as err:
        rehab.inverse_kinematics(x, y, rehab.TABLE_3, "positive")
    assert f"{0.254 + 0.2667}" in str(err.value)


def test_inverse_kinematics_rejects_unknown_branch():
    with pytest.raises(ValueError, match="branch must be"):
        rehab.inverse_kinematics(0.3, -0.2, rehab.TABLE_3, "up")


# ----------------------------------------------------------------------------------------------------
# configurations the model refuses
# ----------------------------------------------------------------------------------------------------


def test_gravity_is_rejected():
    with pytest.raises(ValueError, match="gravity"):
        rehab.symbolic_arm(gravity=9.81)
    with pytest.raises(ValueError, match="gravity"):
        side_model(ROBOT, "operator", gravity=9.81, active=(False, False, False))
    rehab.symbolic_arm(gravity=0.0)  # the default plane is fine


@pytest.mark.parametrize(
    "kind, kw",
    [
        ("operator", dict(force_axes=(0,))),
        ("operator", dict(force_axes=(0,), active=(False, False, False))),
        ("operator", dict()),
        ("environment", dict()),
    ],
)
def test_paper_parameterization_is_free_motion_only(kind, kw):
    with pytest.raises(ValueError, match="free motion only"):
        side_model(ROBOT, kind, parameterization="paper", **kw)


def test_grouped_contact_model_is_consistent():
    """The grouped parameterization does accept contact; check Property 1 and M = M_q + m_h J^T J."""
    sm = side_model(ROBOT, "operator", force_axes=(0,), parameterization="grouped")
    assert sm.parameter_names == ("l1", "l2", "alpha1", "alpha2", "alpha3", "m_h", "b_h", "k_h", "f_h1_star")
    rng = np.random.default_rng(101)
    for _ in range(30):
        v = random_values(rng)
        v.update(
            m_h=rng.uniform(0.05, 1.0),
            b_h=rng.uniform(1.0, 50.0),
            k_h=rng.uniform(10.0, 1000.0),
            f_h1_star=rng.uniform(-20.0, 20.0),
        )
        p = sm.parameter_vector(v)
        q, qd, qdr, qddr = random_state(rng)
        l1, l2 = v["l1"], v["l2"]
        J = paper_J(q, l1, l2)
        M_ref = paper_M(q, v) + v["m_h"] * J.T @ J
        M, C, G = sm.M(q, p), sm.C(q, qd, p), sm.G(q, p)
        assert_close(M, M_ref, np.max(np.abs(M_ref)), what="M with tip mass")

        # Coriolis of T = qd^T (M_q + m_h J^T J) qd / 2 plus the damper b_h J^T J qd
        def M_tip(x, l1=l1, l2=l2, v=v):
            Jx = paper_J(x, l1, l2)  # the printed J, checked against dh/dq in the kinematics test
            return paper_M(x, v) + v["m_h"] * Jx.T @ Jx

        el = euler_lagrange_coriolis(q, qd, v, M_tip) + v["b_h"] * J.T @ J @ qd
        c_scale = float(np.max(np.abs(M_ref))) * float(qd @ qd) + v["b_h"] * (l1 + l2) ** 2 * np.max(np.abs(qd))
        assert_close(C @ qd, el, c_scale, FD5_TOL, "C qd with tip mass and damper")
        # spring about the base origin and the operator force (sigma = -1) along x
        G_ref = J.T @ (v["k_h"] * paper_h(q, l1, l2) - np.array([v["f_h1_star"], 0.0]))
        assert_close(G, G_ref, v["k_h"] * (l1 + l2) ** 2 + abs(v["f_h1_star"]) * (l1 + l2), what="G")
        lhs = sm.Y_d(q, qd, qdr, qddr) @ sm.theta_d(p)
        scale = float(np.max(np.abs(M) @ np.abs(qddr) + np.abs(C) @ np.abs(qdr) + np.abs(G)))
        assert_close(lhs, M @ qddr + C @ qdr + G, scale, what="grouped Y_d theta_d")
