"""The PEB law on a redundant robot (task dimension m = 2 < n = 3 joints): pseudo-inverse, null space,
exact reference acceleration, and the unchanged square path.

The planar three-link arm is derived once per module (several seconds) from a rigid-body chain.
"""

from __future__ import annotations

import dataclasses
import types

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from checks import assert_close, d5
from teleadapt.control.peb import AdaptivePEB, PEBGains
from teleadapt.control.robust import DampedInverse
from teleadapt.interaction.forces import ZeroForce
from teleadapt.models.chain import RevoluteJoint, RigidLink, chain_arm
from teleadapt.models.model import _compile, side_model
from teleadapt.models.regressor import group_monomials, kinematic_parameterization
from teleadapt.models.symbolic import Interaction, combine
from teleadapt.sim.closed_loop import ClosedLoop, Side
from teleadapt.sim.friction import Friction
from teleadapt.sim.plant import Plant

L_TRUE = (0.4, 0.35, 0.25)
M_TRUE = (3.0, 2.0, 1.0)
TH_K_WRONG = np.array([0.46, 0.31, 0.28])  # kinematic estimates ~10-15 % off


def _rod(m, length):
    i = m * length**2 / 12
    return RigidLink(m, (length / 2, 0, 0), (0, 0, 0, i, 0, i))


@pytest.fixture(scope="module")
def planar3():
    """Planar 3R arm in a horizontal plane, 2-D tool-point task; (model, true p)."""
    return _planar3()


def _planar3():
    l1, l2, l3, m1, m2, m3 = sp.symbols("l1 l2 l3 m1 m2 m3", positive=True)
    joints = [RevoluteJoint((0, 0, 0)), RevoluteJoint((l1, 0, 0)), RevoluteJoint((l2, 0, 0))]
    arm = chain_arm(
        "planar3",
        joints,
        [_rod(m1, l1), _rod(m2, l2), _rod(m3, l3)],
        (l3, 0, 0),
        (l1, l2, l3, m1, m2, m3),
        (l1, l2, l3),
        gravity=(0, 0, 0),
        task_axes=(0, 1),
    )
    combined = combine(arm, Interaction.make("environment", 2, mass=False, damping=False, stiffness=False))
    mdl = _compile("planar3", "environment", arm, combined, group_monomials(combined), kinematic_parameterization(arm))
    assert (mdl.n, mdl.m) == (3, 2)
    p = mdl.parameter_vector(dict(zip(("l1", "l2", "l3", "m1", "m2", "m3"), L_TRUE + M_TRUE, strict=True)))
    return mdl, p


def _gains(mdl, alpha=1.5):
    return PEBGains(
        alpha=alpha,
        K=np.array([[40.0, 5.0], [5.0, 30.0]]),
        L_d=2.0 * np.eye(mdl.p_d),
        L_k=np.diag(np.linspace(0.5, 1.0, mdl.w)),
    )


def _law(mdl, **kw):
    alpha = kw.pop("alpha", 1.5)
    return AdaptivePEB(mdl, _gains(mdl, alpha), **kw)


def _random_inputs(rng, mdl, p):
    q = rng.uniform(-1.0, 1.0, mdl.n) + np.array([0.0, 0.9, 0.7])  # away from the straight arm
    qd = rng.normal(size=mdl.n)
    x, xd = rng.normal(scale=0.3, size=(2, mdl.m))
    x_peer, xd_peer = rng.normal(scale=0.3, size=(2, mdl.m))
    th_d = mdl.theta_d(p) * rng.uniform(0.6, 1.4, mdl.p_d)
    th_k = mdl.theta_k(p) * rng.uniform(0.85, 1.15, mdl.w)
    return q, qd, x, xd, x_peer, xd_peer, th_d, th_k


# -- qd_r: pseudo-inverse and null space ------------------------------------------------------------


@pytest.mark.parametrize("k_N", [0.0, 3.0])
def test_reference_velocity_tracks_task_reference(planar3, k_N):
    """J_hat qd_r = xd_r exactly; qd_r = J^+ xd_r + N z with N z in the null space of J_hat."""
    mdl, p = planar3
    rng = np.random.default_rng(1)
    q_null = np.array([0.2, -0.4, 0.9])
    law = _law(mdl, null_space_gain=k_N, q_null=q_null)
    ws = law.workspace()
    for _ in range(10):
        q, qd, x, xd, x_peer, xd_peer, th_d, th_k = _random_inputs(rng, mdl, p)
        law.prepare(q, qd, x, xd, x_peer, xd_peer, th_d, th_k, ws=ws)
        J = mdl.J_k(q, th_k)
        xd_r = xd_peer - law.gains.alpha * (x - x_peer)
        assert_close(J @ ws.qd_r, xd_r, max(1.0, np.abs(xd_r).max()), 1e-12, "J_hat qd_r")
        J_pinv = np.linalg.pinv(J)
        assert_close(ws.J_hat_inv, J_pinv, np.abs(J_pinv).max(), 1e-12, "J^+")
        N = np.eye(mdl.n) - J_pinv @ J
        Nz = ws.qd_r - J_pinv @ xd_r
        assert_close(Nz, N @ (-k_N * (q - q_null)), 1.0, 1e-12, "N z")
        assert_close(J @ Nz, np.zeros(mdl.m), 1.0, 1e-12, "J N z")
        if k_N > 0.0:
            assert np.abs(Nz).max() > 0.05  # the term is really there
        else:
            assert np.abs(Nz).max() < 1e-12  # minimum-norm solution


# -- qdd_r = d/dt qd_r ------------------------------------------------------------------------------

W = np.array([1.3, 0.7, 1.9])


def _signals(t):
    """Smooth q(t), qd(t), own x, xd, peer x, xd, xdd (all analytic)."""
    q = np.array([0.1, 0.9, 0.6]) + 0.4 * np.sin(W * t + np.array([0.0, 0.5, 1.0]))
    qd = 0.4 * W * np.cos(W * t + np.array([0.0, 0.5, 1.0]))
    c, s = np.cos(1.1 * t), np.sin(1.1 * t)
    x, xd = np.array([0.5 + 0.1 * s, 0.3 + 0.05 * c]), np.array([0.11 * c, -0.055 * s])
    c2, s2 = np.cos(0.8 * t), np.sin(0.8 * t)
    x_p = np.array([0.45 + 0.12 * c2, 0.35 + 0.08 * s2])
    xd_p = np.array([-0.096 * s2, 0.064 * c2])
    xdd_p = np.array([-0.0768 * c2, -0.0512 * s2])
    return q, qd, x, xd, x_p, xd_p, xdd_p


def _qd_r(law, th_d, t, th_k):
    q, qd, x, xd, x_p, xd_p, _ = _signals(t)
    return law.prepare(q, qd, x, xd, x_p, xd_p, th_d, th_k).qd_r.copy()


def _theta_k_rate(law, th_d, t, th_k):
    q, qd, x, xd, x_p, xd_p, _ = _signals(t)
    return law.prepare(q, qd, x, xd, x_p, xd_p, th_d, th_k).theta_hat_k_dot.copy()


def _theta_k_path(law, th_d, t0, th_k0, h):
    """theta_hat_k(t0 + j h), j = -2..2, integrated with the law's own rate (RK4, local error O(h^5))."""
    out = {0: th_k0.copy()}
    for sign in (1, -1):
        th, t, dt = th_k0.copy(), t0, sign * h
        for j in (1, 2):

            def f(tt, yy):
                return _theta_k_rate(law, th_d, tt, yy)

            k1 = f(t, th)
            k2 = f(t + dt / 2, th + dt / 2 * k1)
            k3 = f(t + dt / 2, th + dt / 2 * k2)
            k4 = f(t + dt, th + dt * k3)
            th = th + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            t += dt
            out[sign * j] = th
    return out


def _naive_and_full(law, ws, mdl, q, qd, x, xd, x_p, xd_p, xdd_p, th_k):
    """The formula of the docstring in plain NumPy, and the same without ``N Jd^T A_m (xd_r - J z)``."""
    g, k_N = law.gains, law.null_space_gain
    J = mdl.J_k(q, th_k)
    Jd = mdl.J_dot_k(q, qd, th_k) + mdl.J_k(q, ws.theta_hat_k_dot)
    A_m = np.linalg.inv(J @ J.T)
    Jp = J.T @ A_m
    N = np.eye(mdl.n) - Jp @ J
    z = -k_N * (q - law.q_null)
    xd_r = xd_p - g.alpha * (x - x_p)
    xdd_r = xdd_p - g.alpha * (xd - xd_p)
    qd_r = Jp @ xd_r + N @ z
    naive = Jp @ (xdd_r - Jd @ qd_r) + N @ (-k_N * qd)
    return naive, naive + N @ (Jd.T @ A_m @ (xd_r - J @ z))


@pytest.mark.parametrize("adapt", [False, True], ids=["fixed_theta_k", "adaptive_theta_k"])
@pytest.mark.parametrize("k_N", [0.0, 2.5])
def test_reference_acceleration_is_exact_derivative(planar3, adapt, k_N):
    """qdd_r from prepare/finish = central difference of qd_r along q(t), x_peer(t), theta_hat_k(t)."""
    mdl, p = planar3
    law = _law(mdl, adapt_kinematics=adapt, null_space_gain=k_N, q_null=np.array([0.3, 0.5, -0.2]))
    th_d = mdl.theta_d(p) * 1.2
    h = 2.5e-4  # theta_hat_k moves fast (rates of several 1/s): O(h^4) truncation ~1e-8
    for t0 in (0.0, 0.7, 2.1):
        th_k0 = TH_K_WRONG.copy()
        if adapt:
            path = _theta_k_path(law, th_d, t0, th_k0, h)
            fd = d5(lambda e, t0=t0, path=path: _qd_r(law, th_d, t0 + e, path[round(e / h)]), h)
        else:
            fd = d5(lambda e, t0=t0, th_k0=th_k0: _qd_r(law, th_d, t0 + e, th_k0), h)
        q, qd, x, xd, x_p, xd_p, xdd_p = _signals(t0)
        ws = law.prepare(q, qd, x, xd, x_p, xd_p, th_d, th_k0)
        if adapt:
            assert np.abs(ws.theta_hat_k_dot).max() > 1e-2  # the adaptation term really enters Jd
        _, _, qdd_r = law.finish(ws, q, qd, xdd_p, th_d)
        scale = max(1.0, np.abs(fd).max())
        assert_close(qdd_r, fd, scale, 1e-7, f"qdd_r vs d/dt qd_r at t = {t0}")
        naive, full = _naive_and_full(law, ws, mdl, q, qd, x, xd, x_p, xd_p, xdd_p, th_k0)
        assert_close(qdd_r, full, scale, 1e-12, "qdd_r vs the NumPy formula")
        # dropping N Jd^T A_m xd_r (the naive J^+(xdd_r - Jd qd_r) + N z_dot) misses by far more
        assert np.abs(naive - fd).max() > 1e4 * 1e-7 * scale


class _ConstantDamping(DampedInverse):
    """A damped inverse whose lambda^2 does not depend on J."""

    def damping(self, J):
        return 0.01


def test_damped_inverse_nonsquare(planar3):
    """DampedInverse is J^T (J J^T + lambda^2 I)^-1 for m < n, the law uses the same, and with a
    constant lambda the reference acceleration is still the exact derivative."""
    mdl, p = planar3
    th_k = mdl.theta_k(p)
    inv = DampedInverse(epsilon=0.05, lambda_max=0.1)
    J_far = mdl.J_k(np.array([0.2, 1.0, 0.8]), th_k)
    assert inv.damping(J_far) == 0.0
    assert_close(inv(J_far), np.linalg.pinv(J_far), 1.0, 1e-12, "undamped DampedInverse = J^+")
    J_near = mdl.J_k(np.array([0.2, 1e-3, 2e-3]), th_k)  # almost straight arm
    lam2 = inv.damping(J_near)
    assert lam2 > 0.5 * 0.1**2
    ref = J_near.T @ np.linalg.inv(J_near @ J_near.T + lam2 * np.eye(2))
    assert_close(inv(J_near), ref, np.abs(ref).max(), 1e-12, "damped J^#")
    law = _law(mdl, inverse=inv, null_space_gain=1.0)
    q = np.array([0.2, 1e-3, 2e-3])
    ws = law.prepare(q, np.zeros(3), np.zeros(2), np.zeros(2), np.array([0.01, 0.0]), np.zeros(2), mdl.theta_d(p), th_k)
    assert_close(ws.J_hat_inv, ref, np.abs(ref).max(), 1e-12, "the law's damped J^#")
    with pytest.raises(ValueError, match="more rows than columns"):
        inv(np.ones((3, 2)))

    law = _law(mdl, adapt_kinematics=False, inverse=_ConstantDamping(), null_space_gain=2.0)
    th_d = mdl.theta_d(p)
    fd = d5(lambda e: _qd_r(law, th_d, 0.4 + e, TH_K_WRONG), 1e-3)
    q, qd, x, xd, x_p, xd_p, xdd_p = _signals(0.4)
    ws = law.prepare(q, qd, x, xd, x_p, xd_p, th_d, TH_K_WRONG)
    _, _, qdd_r = law.finish(ws, q, qd, xdd_p, th_d)
    assert_close(qdd_r, fd, max(1.0, np.abs(fd).max()), 1e-7, "damped qdd_r vs d/dt qd_r")


def test_redundant_compiled_step_allocates_nothing():
    """The compiled real-time step stays allocation-free for m < n (pseudo-inverse, null space and joint
    damping on: the built-in planar3_free_motion at 1 kHz), measured in a fresh interpreter: tracemalloc
    sees every thread, and threads that earlier tests leave behind (a Dask client's, a thread pool's)
    allocate too.

    This promise moved from the NumPy ``prepare`` / ``finish``, which are now the readable reference (one
    line per equation, fresh arrays at every step).  Calibration on this machine: 0.25 kB for the compiled
    step; the NumPy ``SampledPEB.step`` on the same scenario 5.8 kB (1.2 kB with the former in-place law).
    """
    import subprocess
    import sys
    from pathlib import Path

    here = Path(__file__).parents[1]  # tests/, where checks.py is
    code = (
        f"import sys; sys.path.insert(0, {str(here)!r}); from checks import compiled_step_peak_rises; "
        "from teleadapt.fast import as_sampled; from teleadapt.scenarios.catalog import builtin_path; "
        "from teleadapt.scenarios.schema import load_scenario; "
        "print(min(compiled_step_peak_rises(as_sampled(load_scenario(builtin_path('planar3_free_motion'))))))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert int(proc.stdout.split()[-1]) < 1000


# -- the square path --------------------------------------------------------------------------------


def test_square_path_unchanged():
    """m == n: the plain J^-1 formulas, no null-space buffers, and the null-space arguments do nothing."""
    mdl = side_model("two_link_planar", "environment", active=(False, False, False))
    p = mdl.parameter_vector({"l1": 0.5, "l2": 0.5, "m1": 4.6, "m2": 2.3})
    rng = np.random.default_rng(5)
    plain = _law(mdl)
    with_null = _law(mdl, null_space_gain=4.0, q_null=np.array([0.3, 0.2]))
    assert not plain.redundant
    for _ in range(10):
        q = rng.uniform(0.3, 1.2, 2)
        qd = rng.normal(size=2)
        x, xd, x_p, xd_p, xdd_p = rng.normal(scale=0.3, size=(5, 2))
        th_d = mdl.theta_d(p) * rng.uniform(0.6, 1.4, mdl.p_d)
        th_k = mdl.theta_k(p) * rng.uniform(0.85, 1.15, mdl.w)
        ws = plain.prepare(q, qd, x, xd, x_p, xd_p, th_d, th_k)
        assert ws.N is None and ws.A_m is None
        tau, _, qdd_r = plain.finish(ws, q, qd, xdd_p, th_d)
        J = mdl.J_k(q, th_k)
        Jd = mdl.J_dot_k(q, qd, th_k) + mdl.J_k(q, ws.theta_hat_k_dot)
        J_inv = np.linalg.inv(J)
        alpha = plain.gains.alpha
        xd_r = xd_p - alpha * (x - x_p)
        qd_r = J_inv @ xd_r
        qdd_r0 = J_inv @ (-alpha * (xd - xd_p) - Jd @ qd_r)
        M_hat = np.stack([mdl.Y_M(q)[j] @ th_d for j in range(2)], axis=1)
        for got, want, what in (
            (ws.qd_r, qd_r, "qd_r"),
            (ws.qdd_r0, qdd_r0, "qdd_r0"),
            (qdd_r, J_inv @ xdd_p + qdd_r0, "qdd_r"),
            (ws.A, M_hat @ J_inv, "A"),
        ):
            assert_close(got, want, max(1.0, np.abs(want).max()), 1e-12, what)
        ws2 = with_null.prepare(q, qd, x, xd, x_p, xd_p, th_d, th_k)
        tau2, _, qdd_r2 = with_null.finish(ws2, q, qd, xdd_p, th_d)
        assert np.array_equal(ws2.qd_r, ws.qd_r) and np.array_equal(qdd_r2, qdd_r)
        assert np.array_equal(tau2, tau)


# -- constructor errors -----------------------------------------------------------------------------


def test_constructor_errors(planar3):
    mdl, _ = planar3
    g = _gains(mdl)
    for bad in (-0.1, float("nan"), float("inf"), "fast"):
        with pytest.raises(ValueError, match="null_space_gain"):
            AdaptivePEB(mdl, g, null_space_gain=bad)
    with pytest.raises(ValueError, match=r"q_null must have shape \(3,\)"):
        AdaptivePEB(mdl, g, null_space_gain=1.0, q_null=np.zeros(2))
    with pytest.raises(ValueError, match="q_null must be finite"):
        AdaptivePEB(mdl, g, null_space_gain=1.0, q_null=np.array([0.0, np.nan, 0.0]))
    with pytest.raises(TypeError, match="DampedInverse"):
        AdaptivePEB(mdl, g, inverse=np.linalg.pinv)
    fake = types.SimpleNamespace(n=2, m=3)  # a 3-D task for a 2-joint arm
    with pytest.raises(
        ValueError, match="task dimension m=3 exceeds joint count n=2: the PEB law needs J_hat to have full row rank"
    ):
        AdaptivePEB(fake, g)
    law = AdaptivePEB(mdl, g, null_space_gain=2, q_null=[0.1, 0.2, 0.3])
    assert law.null_space_gain == 2.0 and law.q_null.tolist() == [0.1, 0.2, 0.3]
    assert AdaptivePEB(mdl, g).q_null.tolist() == [0.0, 0.0, 0.0]


# -- closed loop ------------------------------------------------------------------------------------


@pytest.mark.parametrize("k_N, T, factor", [(0.0, 2.0, 10.0), (1.0, 1.0, 4.0)])
def test_closed_loop_redundant_teleoperation(planar3, k_N, T, factor):
    """Master and slave 3R arms in free motion, different initial task positions, wrong kinematic and
    dynamic estimates, exact peer acceleration: the position error shrinks and V of (32)-(34) never
    increases.

    The dynamic estimates adapt slowly (L_d = 1e-6): the law does not feed back the null-space part of
    s, so with fast dynamic adaptation theta_hat_d keeps moving (inside its Lyapunov bound) and the
    exact algebraic loop between the sides becomes singular within about a second.  Horizons are short
    for the same reason: the undamped self-motion later makes the common-mode motion of the pair
    erratic (and sensitive to the gains).  These settings were checked to be insensitive to rtol
    (1e-7..1e-9), to +-0.02 rad on q_m(0) and to +-10-20 % on K and L_k.
    """
    mdl, p = planar3
    master_mdl = dataclasses.replace(mdl, kind="operator")  # free motion: the same combined model

    def side(model):
        gains = PEBGains(alpha=2.0, K=40.0 * np.eye(2), L_d=1e-6 * np.eye(model.p_d), L_k=0.5 * np.eye(model.w))
        law = AdaptivePEB(model, gains, null_space_gain=k_N, q_null=np.array([0.3, 0.9, 0.6]))
        plant = Plant(
            model=model,
            p=p,
            force=ZeroForce(2),
            impedance=(0.0, 0.0, 0.0),
            friction=Friction(viscous=(0.0,) * 3, coulomb=(0.0,) * 3),
        )
        return Side(plant, law)

    loop = ClosedLoop(side(master_mdl), side(mdl), peer_acceleration="exact")
    th_d0 = 0.6 * mdl.theta_d(p)
    X0 = loop.pack(
        q_m=np.array([0.3, 0.9, 0.6]),
        q_s=np.array([0.1, 1.3, 0.4]),
        theta_hat_md=th_d0,
        theta_hat_sd=th_d0,
        theta_hat_mk=TH_K_WRONG,
        theta_hat_sk=TH_K_WRONG,
    )
    sol = solve_ivp(loop.rhs, (0.0, T), X0, method="DOP853", rtol=1e-8, atol=1e-10, t_eval=np.linspace(0.0, T, 41))
    assert sol.success, sol.message
    sig = [loop.signals(t, X) for t, X in zip(sol.t, sol.y.T, strict=True)]
    err = np.array([np.linalg.norm(s["x_m"] - s["x_s"]) for s in sig])
    V = np.array([s["V"][0] for s in sig])  # ~7e5: mostly the constant theta_tilde_d term
    assert err[0] > 0.07
    assert err[-1] < err[0] / factor, f"task error {err[0]:.3g} -> {err[-1]:.3g}"
    assert np.max(np.diff(V)) <= 1e-6, f"V increased by {np.max(np.diff(V)):.3g}"
    assert V[0] - V[-1] > 0.5  # not vacuous: s, dx and theta_tilde_k terms fall from about 1


# -- joint damping: -k_D s, the extension that damps the null-space part of s ---------------------------


def test_joint_damping_adds_minus_k_D_s(planar3):
    mdl, p = planar3
    rng = np.random.default_rng(5)
    q, qd, x, xd, x_p, xd_p, th_d, th_k = _random_inputs(rng, mdl, p)
    xdd_p = rng.normal(size=mdl.m)
    plain, damped = _law(mdl, null_space_gain=1.0), _law(mdl, null_space_gain=1.0, joint_damping=2.5)
    ws0 = plain.prepare(q, qd, x, xd, x_p, xd_p, th_d, th_k)
    tau0 = plain.finish(ws0, q, qd, xdd_p, th_d)[0].copy()
    ws1 = damped.prepare(q, qd, x, xd, x_p, xd_p, th_d, th_k)
    tau1, th_d_dot1, _ = damped.finish(ws1, q, qd, xdd_p, th_d)
    assert np.linalg.norm(ws1.s) > 1e-3  # a non-trivial s, so the check below can fail
    np.testing.assert_allclose(tau1 - tau0, -2.5 * ws1.s, rtol=1e-12, atol=1e-12)
    # the adaptation law and the reference motion are untouched
    np.testing.assert_array_equal(ws1.qd_r, ws0.qd_r)
    np.testing.assert_allclose(th_d_dot1, ws0.theta_hat_d_dot, rtol=1e-14, atol=0.0)


@pytest.mark.parametrize("bad", [-1.0, float("nan"), "x"])
def test_joint_damping_rejects_bad_values(planar3, bad):
    mdl, _ = planar3
    with pytest.raises(ValueError, match="joint_damping"):
        _law(mdl, joint_damping=bad)
