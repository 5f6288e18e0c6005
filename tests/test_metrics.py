"""Metrics are pure functions of a Result: checked on signals whose answers are known in closed form."""

import numpy as np
import pytest

from teleadapt.analysis.metrics import (decay_rate, final_position_error, lyapunov_check, peak_torque,
                                        rms_force_error, rms_position_error, settling_time)
from teleadapt.sim.result import Result


def _result(e, t=None, V=None):
    t = np.linspace(0.0, 10.0, e.size) if t is None else t
    x_m = np.column_stack([e, np.zeros_like(e)])
    sig = {"x_m": x_m, "x_s": np.zeros_like(x_m),
           "tau_m": np.column_stack([np.sin(t), 3 * np.cos(t)]), "tau_s": -np.ones((t.size, 2)),
           "f_h": np.column_stack([np.ones_like(t), np.zeros_like(t)]), "f_e": np.zeros((t.size, 2)),
           "V": (np.exp(-t) if V is None else V)[:, None]}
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


def test_peak_torque_and_force_error():
    r = _result(np.zeros(101))
    assert peak_torque(r) == pytest.approx(3.0)
    assert rms_force_error(r) == [pytest.approx(1.0), 0.0]


def test_lyapunov_check_detects_one_increase():
    t = np.linspace(0.0, 10.0, 101)
    V = np.exp(-t)
    assert lyapunov_check(_result(np.zeros(101), t, V))["non_increasing"]
    V[50] += 1e-3
    out = lyapunov_check(_result(np.zeros(101), t, V))
    assert not out["non_increasing"]
    assert out["max_increase"] == pytest.approx(V[50] - V[49])
