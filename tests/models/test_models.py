"""The derived models against independent numeric references and against the paper's printed numbers.

Every check here is independent of the symbolic derivation in :mod:`teleadapt.models.symbolic`:

* identities of the compiled kernels (``Y_d theta_d = M qddr + C qdr + G``, ``Y_k theta_k = J qd``, ...)
  are evaluated on seeded random samples and random positive physical parameters;
* derivatives are taken numerically: complex-step Jacobians (exact to rounding) of hand-written point
  positions, five-point central differences (step 1e-3, truncation O(h^4)) for time derivatives, and a
  plain central difference (step 1e-6) of ``h`` for ``J``;
* the Lagrangian reference (kinetic energy of two point masses plus the tip mass of the operator or
  environment, a spring potential about the base origin, a Rayleigh damper and the exogenous force) is
  written out here numerically, not taken from the package;
* the paper's printed matrices (Section 4, Section 5.2) are typed in from the paper and shown to be
  wrong where ``docs/paper-errata.md`` says so.

Tolerances are relative to the magnitude of the terms being compared: 1e-10 for identities that hold in
exact arithmetic, 1e-9 for five-point differences, 1e-7 for the step-1e-6 central difference of ``h``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings
from hypothesis import strategies as st

from checks import along, d5
from checks import assert_close as _assert_close
from teleadapt.models.catalog import two_link
from teleadapt.models.model import side_model
from teleadapt.models.regressor import ParameterizationError, dynamic_parameterization
from teleadapt.models.symbolic import Interaction, christoffel_coriolis, combine

ROBOT = two_link.NAME
TOL = 1e-10  # exact identities evaluated in floating point
FD5_TOL = 1e-9  # five-point central differences, step 1e-3
FD2_TOL = 1e-7  # two-point central difference, step 1e-6

#: name -> (side_model keyword arguments, gravity [m/s^2])
CONFIGS = {
    "master_contact": dict(kind="operator", force_axes=(0,)),
    "slave_contact": dict(kind="environment"),
    "free": dict(kind="operator", active=(False, False, False)),
    "grouped_force_xy": dict(kind="operator", force_axes=(0, 1), parameterization="grouped"),
    "grouped_gravity": dict(kind="environment", gravity=9.81, parameterization="grouped"),
    "grouped_gravity_force_xy": dict(kind="operator", gravity=9.81, force_axes=(0, 1), parameterization="grouped"),
}
CONFIG_NAMES = list(CONFIGS)

#: Table 1 of the paper.
TABLE_1 = dict(l1=0.5, l2=0.5, m1=4.6, m2=2.3, m_h=0.2, b_h=50.0, k_h=1000.0, m_e=0.1, b_e=20.0, k_e=1000.0)


def model(name: str):
    kw = dict(CONFIGS[name])
    kind = kw.pop("kind")
    return side_model(ROBOT, kind, **kw)


def gravity_of(name: str) -> float:
    return float(CONFIGS[name].get("gravity", 0.0))


# ----------------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------------


def random_params(sm, rng) -> np.ndarray:
    """Random positive physical values (and signed exogenous forces) in ``sm.parameter_names`` order."""
    ranges = {"l": (0.2, 1.2), "m": (0.5, 5.0), "b": (1.0, 80.0), "k": (10.0, 2000.0), "f": (-50.0, 50.0)}
    values = {}
    for name in sm.parameter_names:
        if name in ("m_h", "m_e"):
            lo, hi = 0.05, 1.0
        else:
            lo, hi = ranges[name[0]]
        values[name] = rng.uniform(lo, hi)
    return sm.parameter_vector(values)


def phys(sm, p) -> dict:
    """Physical reading of ``p``: robot parameters, interaction terms (0 when absent), force, sign."""
    d = dict(zip(sm.parameter_names, p, strict=True))
    s = "h" if sm.kind == "operator" else "e"
    return dict(
        l1=d["l1"],
        l2=d["l2"],
        m1=d["m1"],
        m2=d["m2"],
        m=d.get(f"m_{s}", 0.0),
        b=d.get(f"b_{s}", 0.0),
        k=d.get(f"k_{s}", 0.0),
        f=np.array([d.get(f"f_{s}1_star", 0.0), d.get(f"f_{s}2_star", 0.0)]),
        sigma=-1.0 if sm.kind == "operator" else 1.0,
    )


def random_state(rng, scale: float = 2.0):
    q = rng.uniform(-math.pi, math.pi, 2)
    qd, qdr, qddr = (rng.uniform(-scale, scale, 2) for _ in range(3))
    return q, qd, qdr, qddr


def assert_close(actual, expected, scale, tol=TOL, what=""):
    _assert_close(actual, expected, scale, tol, what)


def skew_part_error(A):
    """``max |A + A^T|``: zero iff ``A`` is skew-symmetric."""
    return float(np.max(np.abs(A + A.T)))


# --- independent Lagrangian reference (two point masses + tip interaction) ----------------------------


def positions(q, l1, l2):
    """Elbow and tip of the two-link arm; works on complex ``q`` (complex-step differentiation)."""
    elbow = np.array([l1 * np.cos(q[0]), l1 * np.sin(q[0])])
    tip = elbow + np.array([l2 * np.cos(q[0] + q[1]), l2 * np.sin(q[0] + q[1])])
    return elbow, tip


def cs_jacobian(f, q, h=1e-30):
    """Complex-step Jacobian of ``f: R^n -> R^m`` (no subtractive cancellation)."""
    cols = []
    for j in range(len(q)):
        dq = np.zeros(len(q), dtype=complex)
        dq[j] = 1j * h
        cols.append(np.imag(f(np.asarray(q, dtype=complex) + dq)) / h)
    return np.stack(cols, axis=-1)


def cs_gradient(f, q, h=1e-30):
    return cs_jacobian(lambda x: np.atleast_1d(f(x)), q, h)[0]


class Reference:
    """Numeric Euler-Lagrange equations of the arm (alone, or with the operator/environment)."""

    def __init__(self, ph: dict, gravity: float, with_interaction: bool = True):
        self.ph, self.g, self.on = ph, gravity, with_interaction

    def jacobians(self, q):
        l1, l2 = self.ph["l1"], self.ph["l2"]
        Je = cs_jacobian(lambda x: positions(x, l1, l2)[0], q)
        Jt = cs_jacobian(lambda x: positions(x, l1, l2)[1], q)
        return Je, Jt

    def M(self, q):
        ph = self.ph
        Je, Jt = self.jacobians(q)
        m_tip = ph["m2"] + (ph["m"] if self.on else 0.0)
        return ph["m1"] * Je.T @ Je + m_tip * Jt.T @ Jt

    def potential(self, q):
        ph = self.ph
        elbow, tip = positions(q, ph["l1"], ph["l2"])
        U = self.g * (ph["m1"] * elbow[1] + ph["m2"] * tip[1])
        if self.on:  # spring about the base origin, exogenous force as a constant-force potential
            U = U + 0.5 * ph["k"] * (tip[0] * tip[0] + tip[1] * tip[1]) + ph["sigma"] * (ph["f"] @ tip)
        return U

    def coriolis(self, q, qd):
        """``d/dt(M qd) - dT/dq`` at ``qdd = 0``, with ``T = qd^T M(q) qd / 2``."""
        Mdot = along(self.M, q, qd)
        dT = np.array([0.5 * qd @ along(self.M, q, e) @ qd for e in np.eye(2)])
        return Mdot @ qd - dT

    def damping(self, q, qd):
        if not self.on:
            return np.zeros(2)
        _, Jt = self.jacobians(q)
        return self.ph["b"] * Jt.T @ (Jt @ qd)

    def G(self, q):
        return cs_gradient(self.potential, q)

    def torque(self, q, qd, qdd):
        return self.M(q) @ qdd + self.coriolis(q, qd) + self.damping(q, qd) + self.G(q)


# --- the paper's printed matrices ---------------------------------------------------------------------


def printed_C_q(q, qd, ph):
    """Section 4, as printed: ``[[-2 h qd2, -h qd2], [h qd2, 0]]``, ``h = l1 l2 m2 s2``."""
    h = ph["l1"] * ph["l2"] * ph["m2"] * math.sin(q[1])
    return np.array([[-2 * h * qd[1], -h * qd[1]], [h * qd[1], 0.0]])


def printed_M_q(q, ph):
    l1, l2, m1, m2 = ph["l1"], ph["l2"], ph["m1"], ph["m2"]
    c2 = math.cos(q[1])
    a = l2**2 * m2 + l1 * l2 * m2 * c2
    return np.array([[l2**2 * m2 + 2 * l1 * l2 * m2 * c2 + l1**2 * (m1 + m2), a], [a, l2**2 * m2]])


def printed_G_q(q, ph, g):
    l1, l2, m1, m2 = ph["l1"], ph["l2"], ph["m1"], ph["m2"]
    c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
    return np.array([m2 * l2 * g * c12 + (m1 + m2) * l1 * g * c1, m2 * l2 * g * c12])


def stacked_regressor(sm, rng, count=40):
    rows = []
    for _ in range(count):
        q, qd, qdr, qddr = random_state(rng)
        rows.append(sm.Y_d(q, qd, qdr, qddr))
    return np.vstack(rows)


def numeric_rank(A, rel=1e-10):
    s = np.linalg.svd(A, compute_uv=False)
    return int(np.sum(s > rel * s[0])), s


# ----------------------------------------------------------------------------------------------------
# Property 1: the dynamic regressor
# ----------------------------------------------------------------------------------------------------

_angle = st.floats(-math.pi, math.pi, allow_nan=False)
_rate = st.floats(-3.0, 3.0, allow_nan=False)


@pytest.mark.parametrize("name", CONFIG_NAMES)
@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    q=st.tuples(_angle, _angle),
    qd=st.tuples(_rate, _rate),
    qdr=st.tuples(_rate, _rate),
    qddr=st.tuples(_rate, _rate),
    seed=st.integers(0, 2**32 - 1),
)
def test_regressor_reproduces_slotine_li_torque(name, q, qd, qdr, qddr, seed):
    """``Y_d(q, qd, qdr, qddr) theta_d(p) = M qddr + C qdr + G`` (Property 1 for (11)-(12))."""
    sm = model(name)
    p = random_params(sm, np.random.default_rng(seed))
    q, qd, qdr, qddr = (np.array(v) for v in (q, qd, qdr, qddr))
    M, C, G = sm.M(q, p), sm.C(q, qd, p), sm.G(q, p)
    lhs = sm.Y_d(q, qd, qdr, qddr) @ sm.theta_d(p)
    rhs = M @ qddr + C @ qdr + G
    scale = np.abs(M) @ np.abs(qddr) + np.abs(C) @ np.abs(qdr) + np.abs(G)
    assert_close(lhs, rhs, float(np.max(scale)) + 1e-300, what="Y_d theta_d")


@pytest.mark.parametrize("name", CONFIG_NAMES)
def test_regressor_matches_independent_lagrangian_equations(name):
    """``Y_d(q, qd, qd, qdd) theta_d`` equals the numeric Euler-Lagrange torque of the point masses."""
    sm = model(name)
    rng = np.random.default_rng(101)
    for _ in range(15):
        p = random_params(sm, rng)
        ref = Reference(phys(sm, p), gravity_of(name))
        q, qd, _, qdd = random_state(rng)
        tau_ref = ref.torque(q, qd, qdd)
        tau = sm.Y_d(q, qd, qd, qdd) @ sm.theta_d(p)
        ph = ref.ph
        L = ph["l1"] + ph["l2"]
        scale = (
            np.max(np.abs(ref.M(q))) * (np.max(np.abs(qdd)) + qd @ qd)
            + ph["b"] * L**2 * np.max(np.abs(qd))
            + gravity_of(name) * (ph["m1"] + ph["m2"]) * L
            + ph["k"] * L**2
            + np.max(np.abs(ph["f"])) * L
        )
        assert_close(tau, tau_ref, scale, FD5_TOL, "Lagrangian torque")


@pytest.mark.parametrize("name", CONFIG_NAMES)
def test_Y_M_gives_the_inertia_matrix(name):
    """``M_hat[:, j] = Y_M[j] theta``: equals ``M`` at the true ``theta``, and is the qddr-part of Y_d."""
    sm = model(name)
    rng = np.random.default_rng(202)
    for _ in range(20):
        p = random_params(sm, rng)
        q, qd, qdr, qddr = random_state(rng)
        YM = sm.Y_M(q)
        assert YM.shape == (sm.n, sm.n, sm.p_d)
        theta = sm.theta_d(p)
        M_hat = np.stack([YM[j] @ theta for j in range(sm.n)], axis=1)
        M = sm.M(q, p)
        assert_close(M_hat, M, np.max(np.abs(M)), what="M from Y_M")
        # any estimate: M_hat(theta_hat) qddr is exactly the qddr-dependent part of Y_d theta_hat
        theta_hat = theta * rng.uniform(0.2, 2.0, theta.shape) + rng.uniform(-1, 1, theta.shape)
        M_hat = np.stack([YM[j] @ theta_hat for j in range(sm.n)], axis=1)
        part = (sm.Y_d(q, qd, qdr, qddr) - sm.Y_d(q, qd, qdr, np.zeros(2))) @ theta_hat
        scale = np.max(np.abs(M_hat)) * np.max(np.abs(qddr))
        assert_close(M_hat @ qddr, part, scale, what="Y_M vs Y_d")
        assert_close(M_hat, M_hat.T, np.max(np.abs(M_hat)), what="M_hat symmetric")


@pytest.mark.parametrize("name", CONFIG_NAMES)
def test_robot_alone_matches_point_mass_lagrangian(name):
    """``M_q``, ``C_q qd``, ``G_q`` of the robot alone vs. the numeric two-point-mass reference."""
    sm = model(name)
    rng = np.random.default_rng(303)
    for _ in range(15):
        p = random_params(sm, rng)
        ref = Reference(phys(sm, p), gravity_of(name), with_interaction=False)
        q, qd, _, _ = random_state(rng)
        Mr = ref.M(q)
        assert_close(sm.M_q(q, p), Mr, np.max(np.abs(Mr)), what="M_q")
        scale = np.max(np.abs(Mr)) * (qd @ qd)
        assert_close(sm.C_q(q, qd, p) @ qd, ref.coriolis(q, qd), scale, FD5_TOL, "C_q qd")
        Gr = ref.G(q)
        g_scale = max(gravity_of(name), 1.0) * (ref.ph["m1"] + ref.ph["m2"]) * (ref.ph["l1"] + ref.ph["l2"])
        assert_close(sm.G_q(q, p), Gr, g_scale, what="G_q")


@pytest.mark.parametrize("name", CONFIG_NAMES)
def test_combined_model_matches_lagrangian_with_interaction(name):
    """``M``, ``C qd``, ``G`` of (11)/(12) vs. the reference with the tip mass, damper, spring and force."""
    sm = model(name)
    rng = np.random.default_rng(404)
    for _ in range(15):
        p = random_params(sm, rng)
        ph = phys(sm, p)
        ref = Reference(ph, gravity_of(name))
        q, qd, _, _ = random_state(rng)
        Mr = ref.M(q)
        assert_close(sm.M(q, p), Mr, np.max(np.abs(Mr)), what="M")
        scale = np.max(np.abs(Mr)) * (qd @ qd) + ph["b"] * (ph["l1"] + ph["l2"]) ** 2 * np.max(np.abs(qd))
        assert_close(sm.C(q, qd, p) @ qd, ref.coriolis(q, qd) + ref.damping(q, qd), scale, FD5_TOL, "C qd")
        L = ph["l1"] + ph["l2"]
        g_scale = gravity_of(name) * (ph["m1"] + ph["m2"]) * L + ph["k"] * L**2 + np.max(np.abs(ph["f"])) * L + 1.0
        assert_close(sm.G(q, p), ref.G(q), g_scale, what="G")


# ----------------------------------------------------------------------------------------------------
# Properties 2 and 4, and the inertia matrix
# ----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", CONFIG_NAMES)
def test_property_2_robot_alone_skew_symmetry(name):
    """``M_q_dot - 2 C_q`` is skew, with ``M_q_dot`` a finite difference of ``M_q`` along ``qd``."""
    sm = model(name)
    rng = np.random.default_rng(505)
    for _ in range(25):
        p = random_params(sm, rng)
        q, qd, _, _ = random_state(rng)
        Mdot = along(lambda x, p=p: sm.M_q(x, p), q, qd)
        Cq = sm.C_q(q, qd, p)
        scale = np.max(np.abs(Mdot)) + 2 * np.max(np.abs(Cq))
        assert skew_part_error(Mdot - 2 * Cq) <= FD5_TOL * scale
        # equivalently (Christoffel form): M_q_dot = C_q + C_q^T
        assert_close(Mdot, Cq + Cq.T, scale, FD5_TOL, "M_q_dot = C_q + C_q^T")


@pytest.mark.parametrize("name", CONFIG_NAMES)
def test_property_4_combined_model(name):
    """``xi^T (M_dot - 2 C) xi = -2 xi^T J^T B J xi`` for random ``xi`` (B = b I; b = 0 in free motion)."""
    sm = model(name)
    rng = np.random.default_rng(606)
    for _ in range(25):
        p = random_params(sm, rng)
        b = phys(sm, p)["b"]
        q, qd, _, _ = random_state(rng)
        xi = rng.uniform(-2, 2, 2)
        Mdot = along(lambda x, p=p: sm.M(x, p), q, qd)
        C, J = sm.C(q, qd, p), sm.J(q, p)
        lhs = xi @ (Mdot - 2 * C) @ xi
        rhs = -2 * b * xi @ J.T @ J @ xi
        scale = (np.max(np.abs(Mdot)) + 2 * np.max(np.abs(C))) * (xi @ xi)
        assert abs(lhs - rhs) <= FD5_TOL * scale
        # the stronger matrix statement: M_dot - 2C + 2 J^T B J is skew-symmetric
        assert skew_part_error(Mdot - 2 * C + 2 * b * J.T @ J) <= FD5_TOL * scale


def test_appendix_1_matrix_step_holds_only_as_a_quadratic_form():
    """Appendix 1 writes ``M_dot = M_q_dot + 2 J^T M_h J_dot``; true only inside ``xi^T (.) xi``."""
    sm = model("master_contact")
    rng = np.random.default_rng(707)
    worst = 0.0
    for _ in range(20):
        p = random_params(sm, rng)
        m_h = phys(sm, p)["m"]
        q, qd, _, _ = random_state(rng)
        J, Jd = sm.J(q, p), sm.J_dot(q, qd, p)
        Mdot = along(lambda x, p=p: sm.M(x, p), q, qd)
        Mqdot = along(lambda x, p=p: sm.M_q(x, p), q, qd)
        printed = Mqdot + 2 * m_h * J.T @ Jd
        correct = Mqdot + m_h * (Jd.T @ J + J.T @ Jd)
        scale = np.max(np.abs(Mdot))
        assert_close(Mdot, correct, scale, FD5_TOL, "M_dot product rule")
        xi = rng.uniform(-2, 2, 2)
        assert abs(xi @ (Mdot - printed) @ xi) <= FD5_TOL * scale * (xi @ xi)
        worst = max(worst, float(np.max(np.abs(Mdot - printed))) / scale)
    assert worst > 1e-2  # as matrices they differ (the printed right side is not even symmetric)


@pytest.mark.parametrize("name", CONFIG_NAMES)
def test_inertia_symmetric_positive_definite(name):
    sm = model(name)
    rng = np.random.default_rng(808)
    special = [np.array([a, b]) for a in (0.0, 1.0) for b in (0.0, math.pi, -math.pi / 2)]
    for i in range(40):
        p = random_params(sm, rng)
        q = special[i] if i < len(special) else rng.uniform(-math.pi, math.pi, 2)
        for M in (sm.M(q, p), sm.M_q(q, p)):
            assert_close(M, M.T, np.max(np.abs(M)), 1e-15, "symmetry")
            eig = np.linalg.eigvalsh(M)
            assert eig[0] > 1e-6 * eig[-1] > 0
            np.linalg.cholesky(M)


# ----------------------------------------------------------------------------------------------------
# Kinematics (3)-(6) and Property 3
# ----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", CONFIG_NAMES)
def test_kinematic_regressor_and_jacobians(name):
    sm = model(name)
    rng = np.random.default_rng(909)
    for _ in range(30):
        p = random_params(sm, rng)
        q, qd, _, _ = random_state(rng)
        theta_k = sm.theta_k(p)
        ph = phys(sm, p)
        assert_close(theta_k, [ph["l1"], ph["l2"]], 1.0, 0.0, "theta_k = [l1, l2]")
        J = sm.J(q, p)
        L = ph["l1"] + ph["l2"]
        scale = L * np.max(np.abs(qd))
        assert_close(sm.Y_k(q, qd) @ theta_k, J @ qd, scale, what="Y_k theta_k = J qd")
        assert_close(sm.J_k(q, theta_k), J, L, what="J_k(q, theta_k(p)) = J(q, p)")
        # any estimate: J_hat qd = Y_k theta_hat (used by the controller)
        theta_hat = rng.uniform(0.1, 2.0, 2)
        J_hat = sm.J_k(q, theta_hat)
        assert_close(sm.Y_k(q, qd) @ theta_hat, J_hat @ qd, 4.0 * np.max(np.abs(qd)), what="Y_k theta_hat = J_hat qd")
        # J = dh/dq by a plain central difference (independent of the symbolic Jacobian)
        step = 1e-6
        J_fd = np.stack([(sm.h(q + step * e, p) - sm.h(q - step * e, p)) / (2 * step) for e in np.eye(2)], axis=1)
        assert_close(J, J_fd, L, FD2_TOL, "J vs central difference of h")
        # h is the tip of the hand-written point-mass model
        assert_close(sm.h(q, p), positions(q, ph["l1"], ph["l2"])[1], L, what="h")
        # the task map at a kinematic estimate
        assert_close(sm.h_k(q, theta_k), sm.h(q, p), L, what="h_k(q, theta_k(p)) = h(q, p)")
        assert_close(sm.h_k(q, theta_hat), positions(q, *theta_hat)[1], 4.0, what="h_k at an estimate")
        # J_dot = d/dt J along qd
        Jd_fd = along(lambda x, p=p: sm.J(x, p), q, qd)
        assert_close(sm.J_dot(q, qd, p), Jd_fd, scale, FD5_TOL, "J_dot vs difference of J")
        assert_close(sm.J_dot_k(q, qd, theta_k), sm.J_dot(q, qd, p), scale, what="J_dot_k")


# ----------------------------------------------------------------------------------------------------
# The paper's printed numbers (Section 5.1)
# ----------------------------------------------------------------------------------------------------

PRINTED_THETA_MD_8 = [0.625, 0.575, 0.05, 12.5, 12.5, 250.0, 1.775, 12.5]
PRINTED_THETA_SD = [0.6, 0.575, 0.025, 5.0, 5.0, 250.0, 1.75, 5.0]
PRINTED_THETA_FREE = [0.575, 0.575, 1.725]


def _syms(sm):
    return {str(s): s for s in sm.symbolic.parameters}


def test_paper_parameter_vectors_are_the_printed_expressions():
    """The symbolic entries of theta_md, theta_sd and the free-motion vector, in the paper's order."""
    m = model("master_contact")
    s = _syms(m)
    l1, l2, m1, m2, mh, bh, kh, f1 = (s[k] for k in ("l1", "l2", "m1", "m2", "m_h", "b_h", "k_h", "f_h1_star"))
    expected = [
        l2**2 * (m2 + mh), l1 * l2 * m2, l1 * l2 * mh, l1 * l2 * bh, l2**2 * bh,
        l1 * l2 * kh, l1**2 * (m1 + m2 + mh), l1**2 * bh, f1 * l1, f1 * l2,
    ]  # fmt: skip
    assert len(m.dynamic.theta) == 10
    assert all(sp.expand(a - b) == 0 for a, b in zip(m.dynamic.theta, expected, strict=True))
    sl = model("slave_contact")
    s = _syms(sl)
    l1, l2, m1, m2, me, be, ke = (s[k] for k in ("l1", "l2", "m1", "m2", "m_e", "b_e", "k_e"))
    expected = [
        l2**2 * (m2 + me), l1 * l2 * m2, l1 * l2 * me, l1 * l2 * be, l2**2 * be,
        l1 * l2 * ke, l1**2 * (m1 + m2 + me), l1**2 * be,
    ]  # fmt: skip
    assert len(sl.dynamic.theta) == 8
    assert all(sp.expand(a - b) == 0 for a, b in zip(sl.dynamic.theta, expected, strict=True))
    fr = model("free")
    s = _syms(fr)
    expected = [s["l2"] ** 2 * s["m2"], s["l1"] * s["l2"] * s["m2"], s["l1"] ** 2 * (s["m1"] + s["m2"])]
    assert len(fr.dynamic.theta) == 3
    assert all(sp.expand(a - b) == 0 for a, b in zip(fr.dynamic.theta, expected, strict=True))


def test_module_copy_of_the_printed_vectors_matches_the_paper():
    """two_link.PRINTED_THETA_D (used by the report) holds the numbers printed in Section 5.1."""
    printed = two_link.PRINTED_THETA_D
    md = printed[("operator", "contact")]
    assert list(md[:8]) == PRINTED_THETA_MD_8
    assert [c for c, _ in md[8:]] == [17.5, 17.5]
    assert list(printed[("environment", "contact")]) == PRINTED_THETA_SD
    assert list(printed[("operator", "free")]) == list(printed[("environment", "free")]) == PRINTED_THETA_FREE


def test_table_1_true_parameters_match_printed_values():
    m, sl, fr = model("master_contact"), model("slave_contact"), model("free")
    pm = m.parameter_vector(TABLE_1)  # f_h1_star omitted: 0
    assert_close(m.theta_d(pm)[:8], PRINTED_THETA_MD_8, 250.0, 1e-14, "theta_md[0:8]")
    assert_close(sl.theta_d(sl.parameter_vector(TABLE_1)), PRINTED_THETA_SD, 250.0, 1e-14, "theta_sd")
    assert_close(fr.theta_d(fr.parameter_vector(TABLE_1)), PRINTED_THETA_FREE, 1.725, 1e-14, "free theta")
    for s in (m, sl, fr):
        assert_close(s.theta_k(s.parameter_vector(TABLE_1)), [0.5, 0.5], 0.5, 1e-15, "theta_k")


@pytest.mark.parametrize("t", [5.0, 10.0, 17.3, 31.4159, 50.0])
def test_force_entries_of_theta_md_are_12_5_not_17_5(t):
    """theta_md[8:10] = f_h1* [l1, l2] = 25 (1 - cos 0.1t) * 0.5 = 12.5 (1 - cos 0.1t), not 17.5 (...)."""
    m = model("master_contact")
    f = 25.0 * (1.0 - math.cos(0.1 * t))
    theta = m.theta_d(m.parameter_vector({**TABLE_1, "f_h1_star": f}))
    ours = 12.5 * (1.0 - math.cos(0.1 * t))
    printed = 17.5 * (1.0 - math.cos(0.1 * t))
    assert_close(theta[8:], [ours, ours], ours, 1e-14, "theta_md[8:10]")
    assert_close(theta[:8], PRINTED_THETA_MD_8, 250.0, 1e-14, "theta_md[0:8] (force-independent)")
    assert np.all(np.abs(theta[8:] - printed) >= 0.2 * ours)


# ----------------------------------------------------------------------------------------------------
# The paper's printed matrices (Section 4 and Section 5.2)
# ----------------------------------------------------------------------------------------------------


def test_printed_M_q_and_G_q_of_section_4_agree():
    """The printed M_q and G_q of Section 4 are correct (gravity along -y)."""
    sm = model("grouped_gravity")
    rng = np.random.default_rng(1111)
    for _ in range(20):
        p = random_params(sm, rng)
        ph = phys(sm, p)
        q = rng.uniform(-math.pi, math.pi, 2)
        M = sm.M_q(q, p)
        assert_close(M, printed_M_q(q, ph), np.max(np.abs(M)), what="printed M_q")
        G = printed_G_q(q, ph, 9.81)
        assert_close(sm.G_q(q, p), G, 9.81 * (ph["m1"] + ph["m2"]) * (ph["l1"] + ph["l2"]), what="printed G_q")


def test_printed_C_q_of_section_4_is_wrong():
    """Printed C_q gives a wrong C qd in row 2 and violates Property 2; ours gives neither defect."""
    sm = model("free")
    rng = np.random.default_rng(1212)
    row2_gap, skew_gap = 0.0, 0.0
    for _ in range(30):
        p = random_params(sm, rng)
        ph = phys(sm, p)
        q, qd, _, _ = random_state(rng)
        ref = Reference(ph, 0.0, with_interaction=False)
        c_ref = ref.coriolis(q, qd)
        Cp, C = printed_C_q(q, qd, ph), sm.C_q(q, qd, p)
        h = ph["l1"] * ph["l2"] * ph["m2"] * math.sin(q[1])
        scale = np.max(np.abs(ref.M(q))) * (qd @ qd)
        # ours: the Christoffel form [[-h qd2, -h (qd1 + qd2)], [h qd1, 0]]
        christoffel = np.array([[-h * qd[1], -h * (qd[0] + qd[1])], [h * qd[0], 0.0]])
        assert_close(C, christoffel, abs(h) * 4 + 1e-300, what="Christoffel C_q")
        assert_close(C @ qd, c_ref, scale, FD5_TOL, "our C_q qd")
        # (a) printed row 1 of C qd is right, row 2 is h qd1 qd2 instead of h qd1^2
        assert abs((Cp @ qd)[0] - c_ref[0]) <= FD5_TOL * scale
        assert_close((Cp @ qd)[1], h * qd[0] * qd[1], scale, what="printed row 2")
        row2_gap = max(row2_gap, abs((Cp @ qd)[1] - c_ref[1]) / scale)
        # (b) M_q_dot - 2 C_printed is not skew; M_q_dot - 2 C_ours is
        Mdot = along(lambda x, p=p: sm.M_q(x, p), q, qd)
        m_scale = np.max(np.abs(Mdot)) + 2 * np.max(np.abs(Cp))
        assert skew_part_error(Mdot - 2 * C) <= FD5_TOL * m_scale
        skew_gap = max(skew_gap, skew_part_error(Mdot - 2 * Cp) / m_scale)
        # (c) even with (2,1) corrected to h qd1, the printed first row is a valid factorization
        #     (right C qd) but not a skew one
        Cfix = Cp.copy()
        Cfix[1, 0] = h * qd[0]
        assert_close(Cfix @ qd, c_ref, scale, FD5_TOL, "corrected printed C qd")
        # M_q_dot - 2 C_fix + (.)^T = [[4 h qd2, -2 h qd1], [-2 h qd1, 0]]
        expected_gap = 2 * max(abs(2 * h * qd[1]), abs(h * qd[0]))
        assert_close(skew_part_error(Mdot - 2 * Cfix), expected_gap, m_scale, FD5_TOL, "corrected printed C")
    assert row2_gap > 1e-2
    assert skew_gap > 1e-2


def test_printed_rehabilitation_robot_C_q_is_not_christoffel():
    """Section 5.2: the Christoffel C of the printed M_q involves cos(q1 - q2); the printed C uses sin."""
    q1, q2, qd1, qd2 = sp.symbols("q1 q2 qd1 qd2", real=True)
    a1, a2, a3, l1, l2 = sp.symbols("alpha1 alpha2 alpha3 l1 l2", positive=True)
    q, qd = (q1, q2), sp.Matrix([qd1, qd2])
    s = sp.sin(q1 - q2)
    M = sp.Matrix([[a1, -a2 * s / 2], [-a2 * s / 2, a3]])
    C_printed = sp.Matrix([[0, a2 * s * qd2 / 2], [a2 * s * qd1 / 2, 0]])
    C = christoffel_coriolis(M, q, qd)
    c = sp.cos(q1 - q2)
    assert sp.simplify(C - sp.Matrix([[0, a2 * c * qd2 / 2], [-a2 * c * qd1 / 2, 0]])) == sp.zeros(2, 2)
    # Coriolis vector from the Euler-Lagrange equations of T = qd^T M qd / 2
    T = (qd.T * M * qd)[0] / 2
    lag = sp.Matrix([sum(sp.diff(T, qd[i], q[k]) * qd[k] for k in range(2)) - sp.diff(T, q[i]) for i in range(2)])
    assert sp.simplify(lag - C * qd) == sp.zeros(2, 1)
    assert sp.simplify(lag - C_printed * qd) != sp.zeros(2, 1)
    Mdot = sum((M.diff(q[k]) * qd[k] for k in range(2)), sp.zeros(2, 2))
    assert sp.simplify((Mdot - 2 * C) + (Mdot - 2 * C).T) == sp.zeros(2, 2)
    assert sp.simplify((Mdot - 2 * C_printed) + (Mdot - 2 * C_printed).T) != sp.zeros(2, 2)
    # the printed Jacobian of the same section is right
    h = sp.Matrix([l1 * sp.cos(q1) + l2 * sp.sin(q2), l1 * sp.sin(q1) - l2 * sp.cos(q2)])
    J_printed = sp.Matrix([[-l1 * sp.sin(q1), l2 * sp.cos(q2)], [l1 * sp.cos(q1), l2 * sp.sin(q2)]])
    assert h.jacobian(sp.Matrix(q)) - J_printed == sp.zeros(2, 2)


# ----------------------------------------------------------------------------------------------------
# Identifiability of the paper's vectors and the grouped parameterization
# ----------------------------------------------------------------------------------------------------


def test_paper_theta_md_has_two_identical_regressor_columns():
    """l1 l2 m2 and l1 l2 m_h multiply the same column: the printed theta_md is rank 9 of 10."""
    sm = model("master_contact")
    i2, ih = sm.theta_d_names.index("l1*l2*m2"), sm.theta_d_names.index("l1*l2*m_h")
    assert (i2, ih) == (1, 2)
    rng = np.random.default_rng(1313)
    Y = stacked_regressor(sm, rng)
    assert_close(Y[:, i2], Y[:, ih], np.max(np.abs(Y[:, i2])), 1e-14, "identical columns")
    rank, sv = numeric_rank(Y)
    assert Y.shape[1] == 10 and rank == 9
    assert sv[-1] <= 1e-13 * sv[0] and sv[-2] >= 1e-6 * sv[0]
    # the slave vector has the same defect (l1 l2 m2, l1 l2 m_e): rank 7 of 8
    sl = model("slave_contact")
    Ys = stacked_regressor(sl, rng)
    assert Ys.shape[1] == 8 and numeric_rank(Ys)[0] == 7
    # ... while the free-motion vector is minimal
    Yf = stacked_regressor(model("free"), rng)
    assert Yf.shape[1] == 3 and numeric_rank(Yf)[0] == 3


@pytest.mark.parametrize("kind, axes", [("operator", (0,)), ("environment", ())])
def test_grouped_parameterization_merges_the_duplicate_columns(kind, axes):
    paper = side_model(ROBOT, kind, force_axes=axes)
    grouped = side_model(ROBOT, kind, force_axes=axes, parameterization="grouped")
    assert grouped.parameter_names == paper.parameter_names
    assert grouped.p_d == paper.p_d - 1
    s = _syms(grouped)
    mi = s["m_h" if kind == "operator" else "m_e"]
    merged = sp.expand(s["l1"] * s["l2"] * (s["m2"] + mi))
    assert sum(sp.expand(t - merged) == 0 for t in grouped.dynamic.theta) == 1
    rng = np.random.default_rng(1414)
    Y = stacked_regressor(grouped, rng)
    assert numeric_rank(Y)[0] == grouped.p_d  # full column rank
    for _ in range(10):
        p = random_params(paper, rng)
        q, qd, qdr, qddr = random_state(rng)
        a = grouped.Y_d(q, qd, qdr, qddr) @ grouped.theta_d(p)
        b = paper.Y_d(q, qd, qdr, qddr) @ paper.theta_d(p)
        assert_close(a, b, np.max(np.abs(b)) + np.max(np.abs(paper.M(q, p))), what="grouped = paper")


@pytest.mark.parametrize("name", [n for n in CONFIG_NAMES if CONFIGS[n].get("parameterization") == "grouped"])
def test_grouped_configurations_have_full_column_rank(name):
    sm = model(name)
    Y = stacked_regressor(sm, np.random.default_rng(1515), count=60)
    assert numeric_rank(Y)[0] == sm.p_d


def test_grouped_is_minimal_for_standard_gravity_with_vertical_force():
    """The factor -1/g between the f_h2* l_i and m l_i columns must be found exactly for any g."""
    sm = side_model(ROBOT, "operator", gravity=9.80665, force_axes=(0, 1), parameterization="grouped")
    Y = stacked_regressor(sm, np.random.default_rng(1616), count=60)
    assert numeric_rank(Y)[0] == sm.p_d


# ----------------------------------------------------------------------------------------------------
# ParameterizationError
# ----------------------------------------------------------------------------------------------------


def test_printed_theta_md_cannot_represent_a_force_along_y():
    """The printed theta_md (f_h1* terms only) lacks the f_h2* l1, f_h2* l2 monomials of a 2-axis force."""
    arm = two_link.symbolic_arm()
    model_xy = combine(arm, Interaction.make("operator", 2, force_axes=(0, 1)))
    printed = two_link.paper_theta_d(arm, Interaction.make("operator", 2, force_axes=(0,)))
    assert len(printed) == 10
    with pytest.raises(ParameterizationError, match=r"f_h2_star\*l1") as err:
        dynamic_parameterization(model_xy, "paper", printed)
    assert "f_h2_star*l2" in str(err.value)
    assert "f_h1_star" not in str(err.value)


def test_side_model_paper_vector_rejects_a_force_along_y():
    """side_model(..., force_axes=(0, 1), parameterization="paper") raises: f_h2* terms are missing."""
    with pytest.raises(ParameterizationError, match=r"f_h2_star\*l1") as err:
        side_model(ROBOT, "operator", force_axes=(0, 1), parameterization="paper")
    assert "f_h2_star*l2" in str(err.value)
    # the grouped vector represents the same model (see test_regressor_reproduces_slotine_li_torque)
    assert side_model(ROBOT, "operator", force_axes=(0, 1), parameterization="grouped").p_d == 11


def test_parameterization_error_messages():
    arm = two_link.symbolic_arm()
    it = Interaction.make("operator", 2, force_axes=(0,))
    mdl = combine(arm, it)
    l1, l2, m1, m2 = arm.parameters
    mh, bh, kh, f1 = it.parameters
    good = two_link.paper_theta_d(arm, it)
    # two monomials with different columns merged into one entry
    merged = [good[0], l1 * l2 * (m2 + bh), *good[2:3], *good[4:]]
    with pytest.raises(ParameterizationError, match=r"merged in one entry.*columns differ") as err:
        dynamic_parameterization(mdl, "bad", merged)
    assert "b_h*l1*l2" in str(err.value)
    # a monomial the model does not contain
    with pytest.raises(ParameterizationError, match=r"l1\*m1, which does not occur"):
        dynamic_parameterization(mdl, "bad", [*good, l1 * m1])
    # a non-constant coefficient (q1 is not a parameter: Poly treats it as a coefficient)
    with pytest.raises(ParameterizationError, match="non-constant coefficient"):
        dynamic_parameterization(mdl, "bad", [*good[:-1], good[-1] * arm.symbols.q[0]])
    # linearly dependent entries
    with pytest.raises(ParameterizationError, match="linearly dependent"):
        dynamic_parameterization(mdl, "bad", [*good, 2 * good[3]])
    # the free-motion vector misses every interaction monomial
    free = Interaction.make("operator", 2, mass=False, damping=False, stiffness=False)
    with pytest.raises(ParameterizationError, match=r"k_h\*l1\*l2"):
        dynamic_parameterization(mdl, "bad", two_link.paper_theta_d(arm, free))


def test_side_model_rejects_unknown_names():
    with pytest.raises(ValueError, match="robot must be one of"):
        side_model("three_link", "operator")
    with pytest.raises(ValueError, match="parameterization must be one of"):
        side_model(ROBOT, "operator", parameterization="minimal")
    with pytest.raises(ValueError, match="'operator' or 'environment'"):
        side_model(ROBOT, "human")
    with pytest.raises(KeyError, match="l2"):
        model("free").parameter_vector({"l1": 0.5, "m1": 1.0, "m2": 1.0})


# ----------------------------------------------------------------------------------------------------
# Inverse kinematics
# ----------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("elbow", ["positive", "negative"])
def test_inverse_kinematics_round_trip(elbow):
    sm = model("free")
    rng = np.random.default_rng(1818 if elbow == "positive" else 1819)
    for _ in range(50):
        l1, l2 = rng.uniform(0.2, 1.2, 2)
        r = rng.uniform(abs(l1 - l2) + 1e-3, l1 + l2 - 1e-3)
        phi = rng.uniform(-math.pi, math.pi)
        x, y = r * math.cos(phi), r * math.sin(phi)
        q = np.array(two_link.inverse_kinematics(x, y, l1, l2, elbow=elbow))
        assert (q[1] > 0) if elbow == "positive" else (q[1] < 0)
        assert abs(q[1]) < math.pi
        p = sm.parameter_vector({"l1": l1, "l2": l2, "m1": 1.0, "m2": 1.0})
        assert_close(sm.h(q, p), [x, y], l1 + l2, 1e-12, "h(IK(x))")
    # the paper's start x(0) = [0.6, 0.2] with Table 1, on the q2 > 0 branch
    q = np.array(two_link.inverse_kinematics(0.6, 0.2, 0.5, 0.5))
    assert q[1] > 0
    assert_close(sm.h(q, sm.parameter_vector(TABLE_1)), [0.6, 0.2], 1.0, 1e-14, "x(0)")


@pytest.mark.parametrize("x, y, l1, l2", [(1.2, 0.0, 0.5, 0.5), (0.0, -1.0001, 0.5, 0.5), (0.05, 0.0, 0.8, 0.5)])
def test_inverse_kinematics_unreachable(x, y, l1, l2):
    with pytest.raises(ValueError, match="out of reach") as err:
        two_link.inverse_kinematics(x, y, l1, l2)
    assert f"[{abs(l1 - l2)}, {l1 + l2}] m" in str(err.value)


def test_inverse_kinematics_rejects_unknown_branch():
    with pytest.raises(ValueError, match="elbow must be"):
        two_link.inverse_kinematics(0.6, 0.2, 0.5, 0.5, elbow="up")


# ----------------------------------------------------------------------------------------------------
# Section 3.3: the Lyapunov derivative (35) needs (24) with the *estimated* and (28) with the *measured*
# velocity error, and the factor 2 in (28)
# ----------------------------------------------------------------------------------------------------


def _spd(rng, n, lo, hi):
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return Q @ np.diag(rng.uniform(lo, hi, n)) @ Q.T


class _MasterLoop:
    """One master side of (17)-(29) driven by a prescribed slave motion ``x_s(t)`` (quadratic in t)."""

    def __init__(self, seed, law="estimated", update="measured", factor=2.0, f_rate=0.0):
        self.sm = sm = model("master_contact")
        rng = np.random.default_rng(seed)
        values = {k: v * rng.uniform(0.8, 1.2) for k, v in TABLE_1.items()}
        self.p0 = sm.parameter_vector(values | {"f_h1_star": rng.uniform(0.0, 40.0)})
        self.fi = sm.force_index[0]
        self.f_rate = f_rate
        self.law, self.update, self.factor = law, update, factor
        self.alpha = rng.uniform(0.2, 2.0)
        self.K = _spd(rng, 2, 10.0, 60.0)
        self.L_d = _spd(rng, sm.p_d, 1.0, 10.0)
        self.L_k = _spd(rng, 2, 0.1, 1.0)
        self.theta_k = sm.theta_k(self.p0)
        th_d = sm.theta_d(self.p0)
        self.z0 = dict(
            q=np.array([rng.uniform(-1, 1), rng.uniform(0.5, 2.5)]),  # away from the q2 = 0 singularity
            qd=rng.uniform(-1.5, 1.5, 2),
            th_d=th_d * rng.uniform(0.7, 1.3, th_d.shape),
            th_k=self.theta_k * rng.uniform(0.7, 1.3, 2),
        )
        self.xs = (rng.uniform(0.3, 0.7, 2), rng.uniform(-0.5, 0.5, 2), rng.uniform(-2, 2, 2))

    def p(self, t):
        p = self.p0.copy()
        p[self.fi] += self.f_rate * t
        return p

    def x_s(self, t):
        a, b, c = self.xs
        return a + b * t + 0.5 * c * t * t

    def xd_s(self, t):
        _, b, c = self.xs
        return b + c * t

    def qd_r(self, q, th_k, t):
        dx = self.sm.h(q, self.p0) - self.x_s(t)
        return np.linalg.solve(self.sm.J_k(q, th_k), self.xd_s(t) - self.alpha * dx)

    def V(self, q, qd, th_d, th_k, t):
        sm = self.sm
        s = qd - self.qd_r(q, th_k, t)
        dx = sm.h(q, self.p0) - self.x_s(t)
        e_d = sm.theta_d(self.p(t)) - th_d
        e_k = self.theta_k - th_k
        return (
            0.5 * s @ sm.M(q, self.p(t)) @ s
            + self.alpha * dx @ self.K @ dx
            + 0.5 * e_d @ np.linalg.solve(self.L_d, e_d)
            + 0.5 * e_k @ np.linalg.solve(self.L_k, e_k)
        )

    def velocities(self, q, qd, th_k, t):
        sm = self.sm
        measured = sm.J(q, self.p0) @ qd - self.xd_s(t)
        estimated = sm.J_k(q, th_k) @ qd - self.xd_s(t)
        return measured, estimated

    def derivative(self, z, t):
        sm, K, a = self.sm, self.K, self.alpha
        q, qd, th_d, th_k = z["q"], z["qd"], z["th_d"], z["th_k"]
        p = self.p(t)
        dx = sm.h(q, self.p0) - self.x_s(t)
        measured, estimated = self.velocities(q, qd, th_k, t)
        v_up = measured if self.update == "measured" else estimated
        th_k_dot = self.factor * self.L_k @ sm.Y_k(q, qd).T @ K @ (v_up + a * dx)
        qd_r = self.qd_r(q, th_k, t)
        step = self.step(qd, th_k, th_k_dot)
        qdd_r = d5(lambda e: self.qd_r(q + e * qd, th_k + e * th_k_dot, t + e), step)
        Y = sm.Y_d(q, qd, qd_r, qdd_r)
        v_law = estimated if self.law == "estimated" else measured
        tau = Y @ th_d - sm.J_k(q, th_k).T @ K @ (v_law + a * dx)  # (24)
        qdd = np.linalg.solve(sm.M(q, p), tau - sm.C(q, qd, p) @ qd - sm.G(q, p))  # (11)
        th_d_dot = -self.L_d @ Y.T @ (qd - qd_r)  # (26)
        return dict(q=qd, qd=qdd, th_d=th_d_dot, th_k=th_k_dot)

    @staticmethod
    def step(qd, th_k, th_k_dot):
        """Difference step that keeps the perturbation of q and theta_hat_k (V is nonlinear in them) small."""
        return 1e-3 / max(1.0, float(np.max(np.abs(qd))), float(np.max(np.abs(th_k_dot) / np.abs(th_k))))

    def vdot_numeric(self, t=0.0):
        """dV/dt along the closed loop: a five-point difference of V along the state derivative."""
        z, zd = self.z0, self.derivative(self.z0, t)
        step = self.step(z["qd"], z["th_k"], zd["th_k"])
        return d5(lambda e: self.V(*(z[k] + e * zd[k] for k in ("q", "qd", "th_d", "th_k")), t + e), step)

    def vdot_35(self, t=0.0):
        """(35) with matrix gains: -dxd'K dxd - a^2 dx'K dx - (Y_k e_k)'K(Y_k e_k) - s'J'B J s."""
        sm, K, a = self.sm, self.K, self.alpha
        q, qd, th_k = self.z0["q"], self.z0["qd"], self.z0["th_k"]
        dx = sm.h(q, self.p0) - self.x_s(t)
        measured, _ = self.velocities(q, qd, th_k, t)
        z = sm.Y_k(q, qd) @ (self.theta_k - th_k)
        s = qd - self.qd_r(q, th_k, t)
        J = sm.J(q, self.p0)
        b = phys(sm, self.p0)["b"]
        terms = [measured @ K @ measured, a * a * dx @ K @ dx, z @ K @ z, b * s @ J.T @ J @ s]
        e = measured + a * dx
        self.e, self.z = e, z  # e = dxd + a dx (measured), z = Y_k dtheta_k = (J - J_hat) qd
        return -sum(terms), sum(abs(x) for x in terms) + abs(2 * e @ K @ z)


@pytest.mark.parametrize("seed", range(6))
def test_lyapunov_derivative_35_is_exact_with_the_printed_laws(seed):
    loop = _MasterLoop(seed)
    vdot, scale = loop.vdot_35()
    assert abs(loop.vdot_numeric() - vdot) <= 1e-8 * scale


#: Other readings of (24)/(28) and the term each leaves in V_dot on top of (35), with e = dxd + a dx
#: (measured) and z = Y_k dtheta_k: V_dot = (35) + residual(e, z, K).
_READINGS = {
    "factor_1_in_28": (dict(factor=1.0), lambda e, z, K: e @ K @ z),
    "estimated_velocity_in_28": (dict(update="estimated"), lambda e, z, K: 2 * z @ K @ z),
    "measured_velocity_in_24": (dict(law="measured"), lambda e, z, K: -z @ K @ (e - z)),
}


@pytest.mark.parametrize("reading", list(_READINGS))
def test_lyapunov_derivative_35_fails_for_other_readings(reading):
    variant, residual = _READINGS[reading]
    for seed in range(4):
        loop = _MasterLoop(seed, **variant)
        vdot, scale = loop.vdot_35()
        extra = residual(loop.e, loop.z, loop.K)
        assert abs(extra) >= 1e-5 * scale  # the leftover term is there ...
        assert abs(loop.vdot_numeric() - (vdot + extra)) <= 1e-8 * (scale + abs(extra))  # ... and is exactly it


@pytest.mark.parametrize("seed", range(3))
def test_lyapunov_derivative_gains_a_term_when_f_h_star_varies(seed):
    """theta_md contains f_h1*(t): then V_dot = (35) + dtheta_d' L_d^-1 theta_d_dot, not sign-definite."""
    loop = _MasterLoop(seed, f_rate=3.0)
    vdot, scale = loop.vdot_35()
    sm = loop.sm
    e_d = sm.theta_d(loop.p(0.0)) - loop.z0["th_d"]
    theta_d_dot = (sm.theta_d(loop.p(1.0)) - sm.theta_d(loop.p(-1.0))) / 2.0  # theta_d is affine in f*
    extra = e_d @ np.linalg.solve(loop.L_d, theta_d_dot)
    assert abs(extra) >= 1e-5 * scale
    assert abs(loop.vdot_numeric() - (vdot + extra)) <= 1e-8 * (scale + abs(extra))
