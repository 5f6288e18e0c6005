"""The MuJoCo plant (issue 14): MuJoCo's model equals teleadapt's, free motion and an always-touched wall
match the analytic plant, and contact opens and closes where the operator makes it.

MuJoCo is a real dependency of these tests (the ``mujoco`` extra, installed by the README's test
command): nothing here is skipped.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest

import teleadapt as ta
from teleadapt.analysis.metrics import contact_events
from teleadapt.fast.engine import as_sampled
from teleadapt.models.model import ROBOTS
from teleadapt.scenarios.schema import PlantSpec, ScenarioError, parse_scenario, read_scenario_text
from teleadapt.sim.build import build_sampled, resolve_scenario
from teleadapt.sim.closed_loop import SimulationError
from teleadapt.sim.mujoco_plant import MujocoPlant


def _so100():
    from teleadapt.robot import load_description

    robots = Path(
        importlib.metadata.distribution("example-robot-data").locate_file(
            "cmeel.prefix/share/example-robot-data/robots"
        )
    )
    return load_description(robots / "so_arm_description/urdf/so100.urdf")


def _scenario(name: str):
    return ta.load_scenario(ta.builtin_scenario(name))


def _on(sc, kind: str):
    return dataclasses.replace(
        sc, plant=PlantSpec(kind) if kind == "analytic" else dataclasses.replace(sc.plant, kind=kind)
    )


def _mujoco_side(desc, values, gravity, parameterization, kind="environment"):
    """A bare MujocoPlant of one robot (no operator or environment) and the analytic model's M, C, G."""
    from teleadapt.interaction.forces import ZeroForce
    from teleadapt.models.model import side_model
    from teleadapt.sim.plant import Plant

    model = side_model(desc, kind, gravity=gravity, active=(False, False, False), parameterization=parameterization)
    base = Plant(model=model, p=model.parameter_vector(values), force=ZeroForce(model.m), impedance=(0.0, 0.0, 0.0))
    return MujocoPlant(base, desc, values, gravity=gravity, dt=1e-3, substeps=1), model, base.p


@pytest.mark.parametrize("robot", ["two_link_planar", "spatial_three_dof", "so100"])
def test_mass_matrix_and_bias_forces_equal_teleadapts(robot):
    """mj_fullM and qfrc_bias against M(q) and C(q, qd) qd + G(q) at random states, with gravity (the SO-100:
    a real URDF, through the recursive Newton-Euler model)."""
    desc = _so100() if robot == "so100" else ROBOTS[robot]
    values = desc.values({})
    # a URDF's "base" vector comes from the recursive Newton-Euler path (seconds); "grouped" would derive it
    plant, model, p = _mujoco_side(desc, values, 9.81, "base" if robot == "so100" else "grouped")
    rng = np.random.default_rng(3)
    d, n = plant.mj_data, desc.n
    for _ in range(10):
        q, qd = rng.uniform(-np.pi, np.pi, n), rng.uniform(-2.0, 2.0, n)
        plant._set(q, qd)
        mujoco.mj_forward(plant.mj_model, d)
        M = np.zeros((plant.mj_model.nv, plant.mj_model.nv))
        mujoco.mj_fullM(plant.mj_model, d, M)
        M_ref = model.M(q, p)
        bias_ref = model.C(q, qd, p) @ qd + model.G(q, p)
        scale = max(1.0, np.abs(M_ref).max())
        assert np.abs(M[:n, :n] - M_ref).max() <= 1e-9 * scale
        assert np.abs(d.qfrc_bias[:n] - bias_ref).max() <= 1e-9 * max(1.0, np.abs(bias_ref).max())
        x, xd, J = plant.task(0.0, q, qd)
        assert np.allclose(x, model.h(q, p), atol=1e-12) and np.allclose(J, model.J(q, p), atol=1e-12)


def test_free_motion_matches_the_analytic_plant_over_20_s():
    sc = as_sampled(_scenario("free_motion"))
    ref = ta.simulate(sc, "proposed", engine="compiled", duration=20.0)
    mj = ta.simulate(_on(sc, "mujoco"), "proposed", engine="compiled", duration=20.0)
    for key in ("x_m", "x_s"):
        assert np.abs(mj[key] - ref[key]).max() < 1e-4  # < 0.1 mm
    assert mj.meta["plant"]["kind"] == "mujoco" and mj.meta["plant"]["timestep"] == pytest.approx(1e-3)


def test_free_motion_of_a_3_dof_urdf_robot_matches(tmp_path):
    """A 3-DOF spatial arm written as a URDF and read back (the URDF path), with gravity, 20 s."""
    sc = as_sampled(_scenario("spatial3_free_motion"))
    ref = ta.simulate(sc, "proposed", engine="compiled", duration=20.0)
    mj = ta.simulate(_on(sc, "mujoco"), "proposed", engine="compiled", duration=20.0)
    assert np.abs(mj["x_s"] - ref["x_s"]).max() < 1e-4
    assert np.abs(mj["x_m"] - ref["x_m"]).max() < 1e-4


def test_a_continuous_scenario_runs_as_its_sampled_counterpart():
    r = ta.simulate(_on(_scenario("free_motion"), "mujoco"), "proposed", duration=0.2)
    assert r.meta["timing"] == "sampled" and "sampled counterpart" in r.meta["title"]
    assert "MuJoCo RK4" in r.meta["method"]


@pytest.mark.parametrize("controller", ["proposed", "delay_robust"])
def test_an_always_touched_wall_matches_the_spring_environment(controller):
    sc = _scenario("contact_wall")
    mj = ta.simulate(sc, controller, engine="compiled")  # compiled controllers (agreement: below)
    ref = ta.simulate(_on(sc, "analytic"), controller, engine="compiled")
    assert np.all(mj["contact_s"][1:, 0] == 1.0)  # touching from the first push on
    for key in ("x_m", "x_s"):
        assert np.abs(mj[key] - ref[key]).max() < 1e-3  # < 1 mm
    # the contact force is the spring's: k_e (x - x(0)) + b_e xd + m_e xdd along x, none along y
    assert np.abs(mj["f_e"][:, 0] - ref["f_e"][:, 0]).max() < 0.05 * np.abs(ref["f_e"][:, 0]).max()
    assert np.all(mj["f_e"][:, 1] == 0.0)


@pytest.mark.parametrize("controller", ["proposed", "baseline", "delay_robust"])
def test_make_break_contact_opens_and_closes_when_the_operator_says(controller):
    r = ta.simulate(_scenario("make_break_contact"), controller, engine="compiled")
    finite = all(np.all(np.isfinite(r[k])) for k in ("x_m", "x_s", "q_m", "q_s", "tau_m", "tau_s", "f_h", "f_e"))
    assert finite and r.t[-1] == pytest.approx(20.0)
    ev = contact_events(r)
    closes = [e["time_s"] for e in ev if e["event"] == "closes"]
    assert closes and 1.0 < closes[0] < 3.0  # the push (1-3 s) brings the slave onto the wall
    c = r["contact_s"][:, 0]
    assert np.all(c[r.t < 1.0] == 0.0)  # 5 mm of free space before the push
    if controller != "baseline":  # the baseline loses the slave during the slide (docs: the MuJoCo plant)
        # closed while holding (and, for the proposed scheme, while sliding; delay_robust's tool skips
        # on the surface between 8.4 and 11 s)
        hold = (r.t > 3.0) & (r.t < (11.0 if controller == "proposed" else 8.0))
        assert np.all(c[hold] == 1.0)
        assert np.all(c[r.t > 14.0] == 0.0)  # open for good once the operator has pulled away
        assert any(e["event"] == "opens" and 11.0 < e["time_s"] < 14.0 for e in ev)


def test_the_mujoco_wall_needs_a_plate_mass():
    text = read_scenario_text(ta.builtin_scenario("make_break_contact"))

    def parse(t):
        return parse_scenario(tomllib.loads(t))

    # (on the analytic plant the wall is a penalty wall with no plate: tests/sim/test_contact_analytic.py)
    with pytest.raises(ScenarioError, match=r"slave\.environment\.m"):
        parse(text.replace("m = 0.1                              # kg", "m = 0.0"))
    with pytest.raises(ScenarioError, match=r"plant\.integrator"):
        parse(text.replace('integrator = "RK4"', 'integrator = "leapfrog"'))


def test_a_robot_without_a_chain_is_refused_with_the_reason():
    sc = _on(_scenario("rehab_experiment"), "mujoco")
    with pytest.raises(ScenarioError, match="not a serial chain"):
        build_sampled(resolve_scenario(sc), "proposed")


@pytest.mark.parametrize("controller", ["proposed", "delay_robust"])
def test_compiled_controllers_on_the_mujoco_plant_agree_with_the_numpy_ones(controller):
    """engine="compiled" on MuJoCo: the compiled controllers step in the NumPy engine's loop, MuJoCo
    stepping the plants; through the contact closing (1-3.5 s) they agree with the NumPy controllers to
    rounding, so the long MuJoCo runs of this file take that engine."""
    sc = _scenario("make_break_contact")
    ref = ta.simulate(sc, controller, duration=3.5)
    fast = ta.simulate(sc, controller, engine="compiled", duration=3.5)
    assert fast.meta["engine"] == "compiled" and ref.meta["engine"] == "numpy"
    assert np.any(ref["contact_s"][:, 0] == 1.0)  # the window holds a contact
    for key in ("x_m", "x_s", "q_s", "theta_hat_mk", "theta_hat_sd", "tau_m", "tau_s", "V"):
        scale = max(1.0, float(np.abs(ref[key]).max()))
        assert np.abs(fast[key] - ref[key]).max() <= 1e-10 * scale, key
    assert np.abs(fast["f_e"] - ref["f_e"]).max() <= 1e-8 * float(np.abs(ref["f_e"]).max())


def test_the_compiled_loop_refuses_the_mujoco_plant():
    from teleadapt.fast import simulate_compiled

    sc = _scenario("make_break_contact")
    with pytest.raises(ValueError, match="integrates the analytic plant"):
        simulate_compiled(sc, "proposed", duration=0.1)  # not silently on the analytic plant


def test_a_blown_up_state_is_not_reset_silently():
    """MuJoCo resets the data to qpos0 on a non-finite acceleration unless told not to: the plant keeps
    the non-finite state, so the loop's finiteness check stops the run and says when."""
    sc = resolve_scenario(_scenario("make_break_contact"))
    slave = build_sampled(sc, "proposed")[1].plant
    q, qd = slave.step(0.0, np.array(sc.slave.q0), np.zeros(2), np.full(2, 1e200), 1e-3, 4)
    assert not np.all(np.isfinite(q)) and slave.mj_data.time == pytest.approx(1e-3)


def test_the_papers_attached_operator_and_environment_match():
    """contact_motion's springs (7)-(8) on MuJoCo (welded masses, applied spring-dampers held over each
    1 ms step) against the analytic plant: 2 s at 1 kHz."""
    sc = as_sampled(_scenario("contact_motion"))
    ref = ta.simulate(sc, "proposed", duration=2.0)
    mj = ta.simulate(_on(sc, "mujoco"), "proposed", duration=2.0)
    for key in ("x_m", "x_s"):
        assert np.abs(mj[key] - ref[key]).max() < 1e-4
    assert np.abs(mj["f_h"] - ref["f_h"]).max() < 0.05 * np.abs(ref["f_h"]).max()


def test_a_mujoco_run_that_diverges_says_which_signal_and_why():
    """Issue 26, item 16: on the MuJoCo plant a diverging run said only "became non-finite".  Gains a
    thousand times the free-motion study's make the velocity loop ~1e5 1/s at 1 kHz: the failure names the
    signals and that loop (MuJoCo integrates the plant itself, so RK4's limit is not blamed)."""
    d = tomllib.loads(ta.builtin_scenario("free_motion").read_text())
    d["gains"].update(K_m=2e5, K_s=2e5)
    with pytest.raises(SimulationError) as info:
        ta.simulate(_on(parse_scenario(d), "mujoco"), "proposed", duration=0.2)
    message = str(info.value)
    assert "became non-finite" in message and "\n" not in message, message
    assert "velocity loop" in message and "too fast for the sample" in message and "RK4" not in message, message
