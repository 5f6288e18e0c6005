"""Scenario files: the paper's studies load; each bad value is named with its field and range."""

import copy

import numpy as np
import pytest

from checks import expect_scenario_error, raw_scenario
from teleadapt.scenarios.catalog import builtin_path
from teleadapt.scenarios.schema import ScenarioError, load_scenario


def test_contact_motion_matches_section_5_1_1(contact_motion):
    sc = contact_motion
    assert sc.duration >= 60.0 and sc.controllers == ("proposed", "baseline")
    assert sc.master.x0 == sc.slave.x0 == (0.6, 0.2)
    assert sc.master.theta_hat_d0 == (0.5, 0.6, 0.1, 11, 13, 240, 1, 12, 13, 10)
    assert sc.slave.theta_hat_d0 == (0.3, 0.5, 0.02, 6, 6, 240, 2, 4)
    assert sc.master.interaction.force(10 * np.pi)[0] == pytest.approx(50.0)  # 25(1 - cos(pi))
    np.testing.assert_array_equal(sc.gains["L_md"], 40 * np.eye(10))


def test_free_motion_matches_section_5_1_2(free_motion):
    sc = free_motion
    assert sc.master.x0 == (0.6, 0.2) and sc.slave.x0 == (0.5, 0.3)
    assert sc.master.theta_hat_d0 == sc.slave.theta_hat_d0 == (0.4, 0.8, 1.0)
    assert sc.master.interaction.active == (False, False, False)


def test_negative_mass_is_named():
    d = raw_scenario("contact_motion")
    d["master"]["parameters"]["m1"] = -4.6
    expect_scenario_error(d, "master.parameters.m1", "must be > 0")


def test_negative_environment_stiffness_is_named():
    d = raw_scenario("contact_motion")
    d["slave"]["environment"]["k"] = -1.0
    expect_scenario_error(d, "slave.environment.k", "must be >= 0")


def test_unknown_controller_is_named():
    d = raw_scenario("free_motion")
    d["controllers"] = ["proposed", "slotine"]
    expect_scenario_error(d, "controllers[1]", "'baseline', 'baseline_nominal', 'delay_robust', 'proposed'")


@pytest.mark.parametrize("path", [("master", "x0"), ("gains", "alpha"), ("slave", "theta_hat_k0")])
def test_missing_field_is_named(path):
    d = raw_scenario("free_motion")
    del d[path[0]][path[1]]
    expect_scenario_error(d, ".".join(path), "required")


def test_missing_top_level_field_is_named():
    d = raw_scenario("free_motion")
    del d["duration"]
    expect_scenario_error(d, "duration", "required")


def test_misspelled_field_is_named():
    d = raw_scenario("free_motion")
    d["gains"]["K_mm"] = 3.0
    expect_scenario_error(d, "gains.K_mm", "unknown field")


def test_wrong_number_of_initial_estimates_is_named():
    d = raw_scenario("contact_motion")
    d["slave"]["theta_hat_d0"] = d["slave"]["theta_hat_d0"][:5]
    expect_scenario_error(d, "slave.theta_hat_d0", "must have 8 entries")


def test_unreachable_initial_position_is_named():
    d = raw_scenario("free_motion")
    d["slave"]["x0"] = [1.2, 0.3]
    expect_scenario_error(d, "slave.x0", "out of reach")


def test_gain_matrix_must_be_positive_definite():
    d = raw_scenario("free_motion")
    d["gains"]["K_m"] = [[1.0, 2.0], [2.0, 1.0]]
    expect_scenario_error(d, "gains.K_m", "positive definite")


def test_output_step_longer_than_run_is_named():
    d = raw_scenario("free_motion")
    d["simulation"]["output_dt"] = 100.0
    expect_scenario_error(d, "simulation.output_dt", "<= 60")


def test_string_where_number_expected_is_named():
    d = raw_scenario("free_motion")
    d["master"]["parameters"]["l1"] = "half a metre"
    expect_scenario_error(d, "master.parameters.l1", "must be a number")


def test_invalid_toml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario(tmp_path / "nope.toml")


def test_unknown_force_kind_is_named():
    d = copy.deepcopy(raw_scenario("contact_motion"))
    d["master"]["operator"]["force"] = {"kind": "sawtooth"}
    expect_scenario_error(d, "master.operator.force.kind", "raised_cosine")


def test_anchor_reading_needs_a_vector_that_holds_it():
    """Springs at rest at x(0) add K x(0) force terms that the printed theta_md has no entries for."""
    d = raw_scenario("contact_motion")
    d["master"]["operator"]["anchor"] = "initial"
    expect_scenario_error(d, "parameterization", "f_h2_star")


def test_anchor_readings_differ_in_the_initial_force():
    from teleadapt.sim.run import simulate

    literal = load_scenario(builtin_path("contact_motion"))
    anchored = load_scenario(builtin_path("contact_motion_anchored"))
    f_lit = simulate(literal, "proposed", duration=0.05)["f_h"][0]
    f_anc = simulate(anchored, "proposed", duration=0.05)["f_h"][0]
    # K_h x_m(0) = 1000 [0.6, 0.2] N pulls the master towards the base in the literal reading
    np.testing.assert_allclose(f_lit, -1000.0 * np.array([0.6, 0.2]), rtol=0.02)
    assert np.linalg.norm(f_anc) < 0.01 * np.linalg.norm(f_lit)


def test_the_names_the_schema_accepts_are_the_ones_the_code_implements():
    """teleadapt.options lists the choices so that validation needs no implementation module; they must be
    exactly what control.peb and sim.closed_loop implement."""
    from teleadapt.control.peb import CONTROLLERS
    from teleadapt.options import CONTROLLER_NAMES, PEER_ACCELERATION
    from teleadapt.sim import closed_loop

    assert set(CONTROLLERS) == set(CONTROLLER_NAMES)
    assert closed_loop.PEER_ACCELERATION == PEER_ACCELERATION
