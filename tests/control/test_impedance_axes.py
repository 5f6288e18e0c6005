"""An operator or environment that acts along some task axes only (``[slave.environment] axes = ["x"]``).

With ``S`` the diagonal 0/1 selection of the named task axes, the combined model (11)-(12) is
``M = M_q + m J^T S J``, ``C = C_q + b J^T S J + m J^T S J_dot``, ``G = G_q + k J^T S h + sigma J^T f*`` and the
recorded force ``f = f* -/+ S (m xdd + b xd + k x)``:

* ``Y_d theta_d = M qddr + C qdr + G`` against that sum computed independently, on the two-link built-in
  (symbolic, grouped) and on the SO-100 URDF (recursive Newton-Euler), with ``M`` symmetric and
  ``M_dot - 2 C + 2 b J^T S J`` skew (Property 4);
* every axis named explicitly is the default model;
* a wall along x only, on both engines: ``f_e``'s y component is ``f*_y = 0`` exactly, x the spring's;
* bad input names ``slave.environment.axes`` and the allowed names; ``paper`` with a subset is refused.
"""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pytest

from checks import expect_scenario_error, raw_scenario
from teleadapt.models.model import side_model
from teleadapt.models.regressor import ParameterizationError
from teleadapt.scenarios.schema import ScenarioError, parse_scenario

IMPEDANCE = {"operator": ("m_h", "b_h", "k_h"), "environment": ("m_e", "b_e", "k_e")}


def _so100():
    from teleadapt.robot import load_description

    robots = Path(
        importlib.metadata.distribution("example-robot-data").locate_file(
            "cmeel.prefix/share/example-robot-data/robots"
        )
    )
    return load_description(robots / "so_arm_description/urdf/so100.urdf")


def _check_identity(side, rows, seed):
    """``Y_d theta_d = M_q qddr + C_q qdr + G_q + J^T S (m (J qddr + J_dot qdr) + b J qdr + k h) + sigma J^T f*``,
    ``M`` the robot's plus ``m J^T S J``, symmetric, and ``M_dot - 2 C + 2 b J^T S J`` skew (Property 4 with
    ``B = b S``), at random states and values."""
    rng = np.random.default_rng(seed)
    n, names = side.n, side.parameter_names
    S = np.diag([1.0 if r in rows else 0.0 for r in range(side.m)])
    sigma = -1.0 if side.kind == "operator" else 1.0
    for _ in range(4):
        p = rng.uniform(0.5, 1.5, len(names))
        m_i, b_i, k_i = (p[names.index(x)] for x in IMPEDANCE[side.kind])
        f_star = np.array([p[i] if i >= 0 else 0.0 for i in side.force_index])
        q, qd, qdr, qddr = (rng.uniform(-1.0, 1.0, n) for _ in range(4))
        J, Jd, h = side.J(q, p), side.J_dot(q, qd, p), side.h(q, p)
        expected = (
            side.M_q(q, p) @ qddr
            + side.C_q(q, qd, p) @ qdr
            + side.G_q(q, p)
            + J.T @ S @ (m_i * (J @ qddr + Jd @ qdr) + b_i * (J @ qdr) + k_i * h)
            + sigma * J.T @ f_star
        )
        lhs = side.Y_d(q, qd, qdr, qddr) @ side.theta_d(p)
        scale = np.max(np.abs(expected))
        assert np.max(np.abs(lhs - expected)) <= 1e-10 * scale
        M = side.M(q, p)
        np.testing.assert_allclose(M, side.M_q(q, p) + m_i * J.T @ S @ J, atol=1e-12 * np.max(np.abs(M)))
        np.testing.assert_allclose(M, M.T, atol=1e-12 * np.max(np.abs(M)))
        eps = 1e-6
        M_dot = (side.M(q + eps * qd, p) - side.M(q - eps * qd, p)) / (2 * eps)
        W = M_dot - 2 * side.C(q, qd, p) + 2 * b_i * J.T @ S @ J  # Property 4 with B = b S
        assert np.max(np.abs(W + W.T)) <= 1e-7 * max(1.0, np.max(np.abs(M_dot)))


def test_the_two_link_model_with_an_environment_along_x_is_the_robots_plus_j_t_s_j():
    side = side_model("two_link_planar", "environment", parameterization="grouped", impedance_axes=(0,))
    assert side.method == "symbolic"
    assert "k_e*l1**2" in side.theta_d_names  # k J^T S h has terms the isotropic k J^T h cancels
    _check_identity(side, (0,), seed=1)


def test_an_operator_along_y_with_a_force_along_x_keeps_f_star_on_its_own_axis():
    side = side_model("two_link_planar", "operator", parameterization="grouped", force_axes=(0,), impedance_axes=(1,))
    _check_identity(side, (1,), seed=2)


def test_the_so100_rnea_model_with_an_environment_along_x_is_the_robots_plus_j_t_s_j():
    side = side_model(_so100(), "environment", gravity=9.81, active=(True, True, True), impedance_axes=(0,))
    assert side.method == "rnea"
    np.testing.assert_array_equal(side.chain_arrays.iw, [1.0, 0.0, 0.0])
    _check_identity(side, (0,), seed=3)


@pytest.mark.parametrize("robot", ["two_link_planar", "so100"])
def test_every_axis_named_is_the_default_model(robot):
    desc = _so100() if robot == "so100" else robot
    kw = {"parameterization": "grouped"} if robot == "two_link_planar" else {"gravity": 9.81}
    default = side_model(desc, "environment", **kw)
    every = side_model(desc, "environment", impedance_axes=tuple(range(default.m)), **kw)
    assert every is default  # the same cached model: the same expressions and cache key


def _wall_along_x(engine_data=None) -> dict:
    """contact_motion, grouped, an environment along x only (its k_e pulls x to the origin, nothing in y)."""
    data = raw_scenario("contact_motion")
    data["parameterization"] = "grouped"
    for side in ("master", "slave"):
        del data[side]["theta_hat_d0"]
        data[side]["believed"] = {"m2": 2.0}
    data["slave"]["environment"]["axes"] = ["x"]
    return data


@pytest.mark.parametrize("anchor", ["origin", "initial"])
def test_a_wall_along_x_records_no_impedance_force_in_y_on_both_engines(anchor):
    from teleadapt.fast import as_sampled
    from teleadapt.sim.run import simulate

    data = _wall_along_x()
    data["slave"]["environment"]["anchor"] = anchor
    sc = as_sampled(parse_scenario(data))
    assert sc.slave.interaction.axes == (0,)
    runs = {e: simulate(sc, "proposed", engine=e, duration=0.5) for e in ("numpy", "compiled")}
    for r in runs.values():
        f_e, x, xd, xdd = (r.signals[k] for k in ("f_e", "x_s", "xd_s", "xdd_s"))
        assert np.all(f_e[:, 1] == 0.0)  # f*_y = 0 and no spring, damper or mass along y
        assert np.max(np.abs(xd[:, 1])) > 1e-8 and np.min(x[:, 1]) > 0.19  # though it moves, 0.2 m off in y
        x_rest = 0.0 if anchor == "origin" else 0.6  # the spring at rest at the origin or at x_s(0)
        along_x = 0.1 * xdd[:, 0] + 20.0 * xd[:, 0] + 1000.0 * (x[:, 0] - x_rest)  # contact_motion's m_e, b_e, k_e
        assert np.max(np.abs(f_e[:, 0] - along_x)) <= 1e-9 * max(1.0, np.max(np.abs(along_x)))
    a, b = runs["numpy"].signals, runs["compiled"].signals
    for key in ("x_s", "x_m", "f_e", "f_h", "tau_s"):
        scale = max(1.0, float(np.max(np.abs(a[key]))))
        assert np.max(np.abs(a[key] - b[key])) <= 1e-9 * scale, key


@pytest.mark.parametrize(
    ("axes", "fragment"),
    [(["q"], "allowed names are ['x', 'y']"), ([], "non-empty list"), (["x", "x"], "at most once"), ("x", "list")],
)
def test_bad_axes_name_the_field_and_the_allowed_names(axes, fragment):
    data = _wall_along_x()
    data["slave"]["environment"]["axes"] = axes
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data)
    assert info.value.field == "slave.environment.axes"
    assert fragment in str(info.value)


def test_the_paper_parameterization_refuses_a_subset_of_axes():
    with pytest.raises(ParameterizationError, match="isotropic"):
        side_model("two_link_planar", "environment", parameterization="paper", impedance_axes=(0,))
    data = raw_scenario("contact_motion")
    data["slave"]["environment"]["axes"] = ["x"]
    expect_scenario_error(data, "parameterization", "'grouped'")
