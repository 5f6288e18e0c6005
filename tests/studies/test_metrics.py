"""Metrics are pure functions of a Result: checked on signals whose answers are known in closed form."""

import numpy as np
import pytest

from checks import expect_scenario_error, raw_scenario, synthetic_result
from teleadapt.analysis.metrics import (
    decay_rate,
    final_position_error,
    lyapunov_check,
    peak_torque,
    rms_position_error,
    settling_threshold,
    settling_time,
    summary,
)
from teleadapt.scenarios.schema import parse_scenario
from teleadapt.sim.result import Result, signal_units


def _result(e, t=None, V=None):
    t = np.linspace(0.0, 10.0, e.size) if t is None else t
    x_m = np.column_stack([e, np.zeros_like(e)])
    sig = {
        "x_m": x_m,
        "x_s": np.zeros_like(x_m),
        "tau_m": np.column_stack([np.sin(t), 3 * np.cos(t)]),
        "tau_s": -np.ones((t.size, 2)),
        "f_h": np.column_stack([np.ones_like(t), np.zeros_like(t)]),
        "f_e": np.zeros((t.size, 2)),
        "V": (np.exp(-t) if V is None else V)[:, None],
    }
    return Result(t=t, signals=sig)


def test_exponential_error():
    t = np.linspace(0.0, 10.0, 1001)
    r = _result(0.1 * np.exp(-0.5 * t), t)
    assert decay_rate(r) == pytest.approx(0.5, rel=1e-9)
    # 0.1 exp(-0.5 t) = 1e-3 at t = 2 ln(100) = 9.21 s; the first sample after it
    assert settling_time(r, 1e-3) == pytest.approx(2 * np.log(100.0), abs=0.011)
    assert final_position_error(r) == pytest.approx(0.1 * np.exp(-5.0))
    assert rms_position_error(r) == pytest.approx(np.sqrt(np.mean((0.1 * np.exp(-0.5 * t)) ** 2)))


def test_error_that_comes_back_has_no_settling_time():
    t = np.linspace(0.0, 10.0, 101)
    assert settling_time(_result(np.where(t > 9.95, 0.01, 0.0), t)) is None
    assert settling_time(_result(np.zeros(101), t)) == 0.0
    e = np.where((t > 2.0) & (t < 4.0), 0.01, 0.0)  # leaves and re-enters the band
    assert settling_time(_result(e, t)) == pytest.approx(4.0)


def test_peak_torque():
    assert peak_torque(_result(np.zeros(101))) == pytest.approx(3.0)


def test_lyapunov_check_detects_one_increase():
    t = np.linspace(0.0, 10.0, 101)
    V = np.exp(-t)
    assert lyapunov_check(_result(np.zeros(101), t, V))["non_increasing"]
    V[50] += 1e-3
    out = lyapunov_check(_result(np.zeros(101), t, V))
    assert not out["non_increasing"]
    assert out["max_increase"] == pytest.approx(V[50] - V[49])


def _decaying(unit="m", scale=1.0, **meta):
    """||x_m - x_s|| = 0.1 scale exp(-0.5 t) along the first axis, 0 .. 10 s."""
    t = np.linspace(0.0, 10.0, 1001)
    x_m = np.column_stack([0.1 * scale * np.exp(-0.5 * t), np.zeros_like(t)])
    return synthetic_result(t, x_m, np.zeros_like(x_m), task_unit=unit, **meta)


def test_summary_keys_are_in_the_task_unit():
    m = summary(_decaying("px", 1000.0, task_labels=["u", "v"]))  # 100 px exp(-0.5 t)
    assert (m["task_unit"], m["force_unit"], m["settling_threshold"]) == ("px", "N m/px", 1.0)
    assert m["final_position_error"] == pytest.approx(100.0 * np.exp(-5.0))
    assert m["final_error_axes"] == [pytest.approx(100.0 * np.exp(-5.0)), 0.0]
    # 100 exp(-0.5 t) = 1 px at t = 2 ln(100) = 9.21 s
    assert m["settling_time_s"] == pytest.approx(2 * np.log(100.0), abs=0.011)
    assert m["settling_time_axes_s"] == [m["settling_time_s"], 0.0]
    metre_names = {
        "rms_position_error_m",
        "final_position_error_m",
        "settling_time_1mm_s",
        "settling_time_axes_1mm_s",
        "final_error_axes_m",
    }
    assert not metre_names & set(m)  # no key names a unit the values may not be in


def test_summary_takes_the_settling_threshold_from_the_run():
    stated = summary(_decaying(settling_threshold=1e-2))  # 0.1 exp(-0.5 t) = 1 cm at t = 2 ln 10
    assert stated["settling_threshold"] == 1e-2
    assert stated["settling_time_s"] == pytest.approx(2 * np.log(10.0), abs=0.011)
    assert summary(_decaying())["settling_threshold"] == 1e-3  # none stated: 1 mm
    assert settling_threshold("px") == 1.0 and settling_threshold("px", 0.5) == 0.5


def test_scenario_states_its_settling_threshold():
    data = raw_scenario("free_motion")
    assert parse_scenario(data).settling_threshold is None  # not stated: 1 mm (settling_threshold("m"))
    data["settling_threshold"] = 2e-3
    assert parse_scenario(data).settling_threshold == 2e-3
    data["settling_threshold"] = 0.0
    expect_scenario_error(data, "settling_threshold", "must be > 0")


@pytest.mark.parametrize("samples", [1, 2])
def test_summary_of_a_run_that_stopped_early(samples):
    t = np.arange(samples) * 0.01
    x_m = np.column_stack([0.1 + t, np.zeros_like(t)])
    m = summary(synthetic_result(t, x_m, np.zeros_like(x_m)))
    assert m["decay_rate_1_per_s"] is None and m["settling_time_s"] is None
    assert m["lyapunov"]["non_increasing"] is True
    assert m["final_position_error"] == pytest.approx(0.1 + t[-1])


def test_a_non_finite_last_sample_is_not_settled():
    t = np.linspace(0.0, 1.0, 11)
    x_m = np.column_stack([1e-4 * np.exp(-t), np.zeros_like(t)])  # below 1 mm throughout ...
    x_m[-1] = np.nan  # ... until the state became non-finite: the run failed
    r = synthetic_result(t, x_m, np.zeros_like(x_m))
    assert settling_time(r) is None
    assert summary(r)["decay_rate_1_per_s"] is None  # not a NaN fitted through the failure


def test_signal_units_follow_the_task_unit():
    assert signal_units("m")["x_m"] == "m" and signal_units("m")["f_h"].startswith("N (")
    px = _decaying("px").units
    assert (px["x_s"], px["xd_m"], px["theta_hat_mk"]) == ("px", "px/s", "px")
    assert px["f_e"].startswith("N m/px (")
