"""Every built-in scenario runs at a real controller rate (issue 11, item 7).

At 1 kHz, with encoders and velocities from filtered differences (``control/sampled.py``: 50 Hz
velocity, 20 Hz peer-acceleration cut-offs), on the compiled engine, the proposed scheme must stay finite
and its task error must settle below the scenario's threshold within the scenario's duration.  Encoders:
2^20 counts per revolution (a 20-bit absolute encoder, as on current servo drives); the two sampled
replicas keep their own sensors (20000 counts, task-sensor noise).  See docs/architecture.md, "Gains and
the sample rate", for the rule the gains obey and for what coarser encoders do.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from teleadapt.analysis.metrics import settling_threshold, settling_time
from teleadapt.control.tuning import (
    RATE_DT_LIMIT,
    max_stable_gain_scale,
    sample_rate_check,
    velocity_loop_rate,
)
from teleadapt.fast import as_sampled, simulate_compiled
from teleadapt.scenarios.catalog import BUILTIN_SCENARIOS, DELAY_SCENARIOS, MUJOCO_SCENARIOS, builtin_path
from teleadapt.scenarios.schema import load_scenario

DT = 1e-3  # [s]: a 1 kHz controller
ENCODER_COUNTS = 2**20  # counts per revolution


def at_1khz_with_encoders(sc):
    """``sc`` as a 1 kHz sampled-data scenario with encoders and filtered velocities."""
    if sc.timing.policy == "sampled":  # the replicas: already 1 kHz with their own encoders
        assert sc.timing.dt == DT and sc.sensors.encoder_counts and not sc.sensors.measure_velocity
        return sc
    s = as_sampled(sc, dt=DT)
    return dataclasses.replace(
        s, sensors=dataclasses.replace(s.sensors, encoder_counts=ENCODER_COUNTS, measure_velocity=False)
    )


def _settles(sc) -> float | None:
    r = simulate_compiled(at_1khz_with_encoders(sc), "proposed")  # SimulationError if it goes non-finite
    assert np.all(np.isfinite(r.position_error))
    threshold = settling_threshold(r.meta.get("task_unit", "m"), r.meta.get("settling_threshold"))
    return settling_time(r, threshold)


# the delay scenarios: test_delay.py; the MuJoCo ones (sampled already, no compiled plant): test_mujoco.py
@pytest.mark.parametrize("name", [n for n in BUILTIN_SCENARIOS if n not in DELAY_SCENARIOS + MUJOCO_SCENARIOS])
def test_builtin_scenario_converges_at_1khz_with_encoders(name):
    sc = load_scenario(builtin_path(name))
    t_settle = _settles(sc)
    assert t_settle is not None and t_settle < sc.duration, (name, t_settle)


# -- the rule ------------------------------------------------------------------------------------------
#: The 3-DOF scenarios' gains before issue 11/7: both diverge at 1 kHz (t = 0.045 s and 0.067 s).
OLD_GAINS = {
    "planar3_free_motion": {"K": 200.0, "joint_damping": 2.0, "L_d": 20.0},
    "spatial3_free_motion": {"K": 20.0, "joint_damping": 0.0, "L_d": 0.5},
}


def _with_gains(sc, K, joint_damping, L_d):
    g = dict(sc.gains)
    for tag in ("m", "s"):
        g[f"K_{tag}"] = K * np.eye(g[f"K_{tag}"].shape[0])
        g[f"L_{tag}d"] = L_d * np.eye(g[f"L_{tag}d"].shape[0])
    g["joint_damping"] = joint_damping
    return dataclasses.replace(sc, gains=g)


@pytest.mark.parametrize("name", sorted(OLD_GAINS))
def test_rule_flags_the_old_3dof_gains_and_accepts_the_new(name):
    sc = load_scenario(builtin_path(name))
    new = sample_rate_check(sc, dt=DT)
    assert new["ok"] and new["gain_scale"] == 1.0, new
    old_sc = _with_gains(sc, **OLD_GAINS[name])
    old = sample_rate_check(old_sc, dt=DT)
    assert not old["ok"] and max(old["rate_dt"].values()) > 0.8, old  # 1.05 and 0.99
    assert old["gain_scale"] < 0.4
    # ... and what the rule flags does diverge at 1 kHz, while the continuous loop cannot tell
    from teleadapt.sim.closed_loop import SimulationError

    with pytest.raises(SimulationError) as info:
        _settles(old_sc)
    assert info.value.time < 0.1


def test_rule_scales_with_the_sample_rate():
    sc = load_scenario(builtin_path("spatial3_free_motion"))
    fast = sample_rate_check(_with_gains(sc, **OLD_GAINS["spatial3_free_motion"]), dt=DT / 5)
    assert fast["ok"]  # the old gains are fine at 5 kHz (a run there converges too)
    assert max_stable_gain_scale(1000.0, DT) == pytest.approx(RATE_DT_LIMIT)
    assert max_stable_gain_scale(100.0, DT) == 1.0
    # the rate is the mode of M s_dot = -(J^T K J + k_D I) s: a 1-DOF arm of inertia m l^2 and K
    assert velocity_loop_rate([[0.5 * 0.2**2]], [[0.2]], 10.0) == pytest.approx(10.0 / 0.5)
    assert velocity_loop_rate([[2.0]], [[1.0]], 4.0, joint_damping=2.0) == pytest.approx(3.0)
