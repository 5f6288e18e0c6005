"""Closed-loop behaviour: the Lyapunov function, convergence, and the q_ddot_r loop."""

import dataclasses

import numpy as np
import pytest

from teleadapt.analysis.metrics import lyapunov_check, settling_time
from teleadapt.sim.build import build_loop
from teleadapt.sim.closed_loop import SimulationError
from teleadapt.sim.run import simulate


def _tight(sc, **changes):
    sim = dataclasses.replace(sc.simulation, rtol=1e-10, atol=1e-12, **changes)
    return dataclasses.replace(sc, simulation=sim)


@pytest.fixture(scope="module")
def free_proposed(free_motion):
    return simulate(_tight(free_motion), "proposed", duration=25.0)


@pytest.fixture(scope="module")
def free_baseline(free_motion):
    return simulate(free_motion, "baseline", duration=25.0)


def test_lyapunov_non_increasing_in_free_motion(free_proposed):
    """(35): V of (32)-(34) never increases when the true parameters are constant."""
    V = free_proposed["V"][:, 0]
    assert V[0] > 1.0  # the check is not vacuous: the run starts far from equilibrium
    increase = np.diff(V).max()
    assert increase <= 1e-8 * V[0], increase
    assert V[-1] < 0.05 * V[0]


def test_lyapunov_check_can_fail_when_parameters_vary(contact_motion):
    """In contact motion theta_md holds f_h1*(t) l1, f_h1*(t) l2: V is not a Lyapunov function there."""
    r = simulate(contact_motion, "proposed", duration=20.0)
    assert not lyapunov_check(r)["non_increasing"]


def test_position_error_converges_with_proposed_scheme(free_proposed):
    e = free_proposed.position_error
    assert e[0] > 0.1
    assert e[-1] < 5e-4
    t_settle = settling_time(free_proposed, 1e-3)
    assert t_settle is not None and t_settle < 25.0


def test_proposed_converges_faster_than_baseline(free_proposed, free_baseline):
    """Section 5.1.2: the proposed scheme tracks faster than [6] in free motion."""
    assert free_proposed.position_error[-1] < 0.5 * free_baseline.position_error[-1]


def test_baseline_keeps_its_kinematic_estimates(free_baseline, free_motion):
    assert np.all(free_baseline["theta_hat_mk"] == np.array(free_motion.master.theta_hat_k0))
    assert np.all(free_baseline["theta_hat_sk"] == np.array(free_motion.slave.theta_hat_k0))


def test_proposed_adapts_kinematic_estimates(free_proposed):
    assert np.abs(free_proposed["theta_hat_mk"][-1] - free_proposed["theta_hat_mk"][0]).max() > 0.1


def test_filtered_peer_acceleration_approaches_exact(free_motion):
    """A fast first-order differentiator of the peer velocity reproduces the exact q_ddot_r loop."""
    exact = simulate(_tight(free_motion), "proposed", duration=3.0)
    filt = simulate(
        _tight(free_motion, peer_acceleration="filtered", filter_time_constant=1e-4), "proposed", duration=3.0
    )
    slow = simulate(
        _tight(free_motion, peer_acceleration="filtered", filter_time_constant=3e-2), "proposed", duration=3.0
    )
    err_fast = np.abs(filt["x_m"] - exact["x_m"]).max()
    err_slow = np.abs(slow["x_m"] - exact["x_m"]).max()
    assert err_fast < 1e-4
    assert err_fast < 0.1 * err_slow


def test_torque_is_affine_in_peer_acceleration(free_motion):
    """prepare()/finish() split: tau = A xdd_peer + tau_0 for any peer acceleration."""
    loop, X0 = build_loop(free_motion, "proposed")
    rng = np.random.default_rng(3)
    u = loop.unpack(X0 + rng.normal(scale=0.05, size=X0.size))
    side = loop.master
    p = side.p_at(0.0)
    q, qd = u["q_m"], u["qd_m"]
    mdl = side.model
    x, xd = mdl.h(q, p), mdl.J(q, p) @ qd
    prep = side.controller.prepare(q, qd, x, xd, x + 0.01, xd - 0.02, u["theta_hat_md"], u["theta_hat_mk"])
    for _ in range(5):
        xdd = rng.normal(size=2)
        tau, _, _ = side.controller.finish(prep, q, qd, xdd, u["theta_hat_md"])
        np.testing.assert_allclose(tau, prep.A @ xdd + prep.tau_0, rtol=1e-12, atol=1e-12)


def test_exact_loop_is_singular_with_exact_estimates(free_motion):
    """With M_hat = M and J_hat = J on both sides only the relative acceleration is determined."""
    loop, X0 = build_loop(free_motion, "proposed")
    u = loop.unpack(X0.copy())
    for side, tag in ((loop.master, "m"), (loop.slave, "s")):
        u[f"theta_hat_{tag}d"][:] = side.model.theta_d(side.p)
        u[f"theta_hat_{tag}k"][:] = side.model.theta_k(side.p)
    X = loop.pack(**u)
    with pytest.raises(SimulationError, match="algebraic loop is singular"):
        loop.rhs(0.0, X)
