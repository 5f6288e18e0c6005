"""A unilateral penalty wall on the analytic plant (``[plant.wall]`` with ``plant.kind = "analytic"``): the
force law, the scenario field, agreement of the NumPy and compiled engines, and contact that closes while
the operator pushes and opens when it pulls away (make_break_contact on the analytic plant)."""

import dataclasses
import math
import tomllib

import numpy as np
import pytest

import teleadapt as ta
from teleadapt.fast.engine import simulate_compiled
from teleadapt.scenarios.schema import ScenarioError, parse_scenario, read_scenario_text
from teleadapt.sim.build import build_sides
from teleadapt.sim.contact import PenaltyWall

WALL = PenaltyWall(axis=0, side=1.0, position=0.6, k=1000.0, b=20.0, friction=0.3)


def _analytic(name: str = "make_break_contact"):
    sc = ta.load_scenario(ta.builtin_scenario(name))
    return dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, kind="analytic"))


# -- the force law -----------------------------------------------------------------------------------------
def test_no_force_off_the_wall():
    assert np.all(WALL.force(np.array([0.59, 0.2]), np.array([1.0, 1.0])) == 0.0)
    assert np.all(WALL.force(np.array([0.6, 0.2]), np.array([1.0, 1.0])) == 0.0)  # just touching
    neg = dataclasses.replace(WALL, side=-1.0)
    assert np.all(neg.force(np.array([0.61, 0.2]), np.array([-1.0, 0.0])) == 0.0)  # its free side is +x


def test_normal_force_is_spring_and_damper_and_never_pulls():
    f = WALL.force(np.array([0.61, 0.2]), np.array([0.05, 0.0]))
    assert f == pytest.approx([1000.0 * 0.01 + 20.0 * 0.05, 0.0])
    f = WALL.force(np.array([0.61, 0.2]), np.array([-0.2, 0.0]))  # retracting: 10 N - 4 N
    assert f[0] == pytest.approx(6.0)
    f = WALL.force(np.array([0.61, 0.2]), np.array([-1.0, 0.0]))  # retracting fast: clamped, no pull
    assert np.all(f == 0.0)
    neg = dataclasses.replace(WALL, side=-1.0)  # a wall on the -x side: pushed towards -x
    assert neg.force(np.array([0.59, 0.2]), np.array([-0.05, 0.0])) == pytest.approx([-11.0, 0.0])


def test_friction_opposes_sliding_and_saturates_at_mu_f_n():
    x = np.array([0.61, 0.2])
    for v_y in (0.2, -0.2):
        f = WALL.force(x, np.array([0.0, v_y]))
        f_n = f[0]
        assert f_n == pytest.approx(10.0)
        assert -f[1] * v_y < 0.0  # the robot feels -f_e: against its sliding
        assert abs(f[1]) == pytest.approx(0.3 * f_n * math.tanh(0.2 / 1e-3))  # ~ mu f_n
        assert abs(f[1]) == pytest.approx(0.3 * f_n, rel=1e-12)
    slow = WALL.force(x, np.array([0.0, 1e-4]))[1]
    assert slow == pytest.approx(0.3 * 10.0 * math.tanh(0.1), rel=1e-12)  # smoothed near rest
    assert WALL.force(x, np.array([0.0, 0.0]))[1] == 0.0


# -- the scenario field ------------------------------------------------------------------------------------
def _parse(text: str):
    return parse_scenario(tomllib.loads(text))


def test_the_analytic_plant_takes_a_wall_and_errors_name_the_field():
    text = read_scenario_text(ta.builtin_scenario("make_break_contact")).replace('kind = "mujoco"', 'kind = "analytic"')
    sc = _parse(text)
    assert sc.plant.kind == "analytic" and sc.plant.wall is not None and sc.plant.wall.axis == 0
    # the environment's mass is not used by a penalty wall (MuJoCo's plate needs one)
    assert _parse(text.replace("m = 0.1                              # kg", "m = 0.0")).plant.wall is not None
    with pytest.raises(ScenarioError, match=r"plant\.wall\.axis"):
        _parse(text.replace('axis = "x"', 'axis = "z"'))
    with pytest.raises(ScenarioError, match=r"plant\.wall\.side"):
        _parse(text.replace('side = "positive"', 'side = "up"'))
    with pytest.raises(ScenarioError, match=r"plant\.wall\.gap"):
        _parse(text.replace("gap = 0.005", "gap = -0.005"))


@pytest.mark.parametrize("modeled", [False, True])
def test_only_the_wall_acts_on_the_true_slave(modeled):
    sc = _analytic()
    sc = dataclasses.replace(
        sc, plant=dataclasses.replace(sc.plant, wall=dataclasses.replace(sc.plant.wall, modeled=modeled))
    )
    _, slave = build_sides(sc, "proposed")
    pl = slave.plant
    assert pl.wall == PenaltyWall(axis=0, side=1.0, position=0.6 + 0.005, k=1000.0, b=20.0, friction=0.3)
    assert pl.impedance == (0.0, 0.0, 0.0) and np.all(pl.force(1.0) == 0.0)
    mdl = pl.model
    if modeled:  # the side model carries m_e, b_e, k_e (the controller's), the true values are zero
        assert any(name in mdl.parameter_names for name in ("k_e", "b_e", "m_e"))
    p = pl.p_at(2.0)
    for name in ("m_e", "b_e", "k_e"):
        if name in mdl.parameter_names:
            assert p[mdl.parameter_names.index(name)] == 0.0


# -- the two engines ---------------------------------------------------------------------------------------
def test_numpy_and_compiled_engines_agree_through_contact_closing():
    sc = _analytic()
    ref = ta.simulate(sc, "proposed", duration=2.0)
    fast = simulate_compiled(sc, "proposed", duration=2.0)
    f = ref["f_e"][:, 0]
    assert np.all(f[ref.t < 1.0] == 0.0) and f[-1] > 0.0  # contact closes within the run
    assert fast.meta["plant"] == ref.meta["plant"] and "wall" in ref.meta["plant"]
    for key, tol in (("x_s", 1e-12), ("x_m", 1e-12), ("q_s", 1e-12), ("f_e", 1e-9), ("f_h", 1e-9), ("tau_s", 1e-8)):
        assert np.abs(fast[key] - ref[key]).max() < tol, key  # measured: 2.3e-15 m, 8e-12 N, 3e-11 N m (3 s)


# -- the physics -------------------------------------------------------------------------------------------
def test_contact_closes_on_the_push_holds_the_slave_at_the_wall_and_opens_on_the_pull():
    sc = _analytic()
    r = simulate_compiled(sc, "proposed")  # 20 s
    f = r["f_e"][:, 0]
    on = f > 0.0
    changes = np.flatnonzero(np.diff(on.astype(int))) + 1
    events = [(float(r.t[i]), "closes" if on[i] else "opens") for i in changes]
    # measured: closes 1.24 s, opens 12.02 s (MuJoCo: closes 1.24 s, opens ~12 s)
    assert [e for _, e in events] == ["closes", "opens"]
    assert 1.0 < events[0][0] < 3.0 and 11.0 < events[1][0] < 14.0
    hold = (r.t > 3.0) & (r.t < 11.0)
    assert np.all(f[hold] > 0.0)  # pushing on the wall while holding and sliding
    pen = r["x_s"][hold, 0] - (0.6 + 0.005)
    assert np.all(pen > 0.0) and np.all(pen < 0.03)  # held at the wall: f_n / k of a few N on 1000 N/m
    assert np.allclose(pen, f[hold] / 1000.0, atol=1e-3)  # the penetration is the spring's (b_e xd small)
    assert np.all(r["f_e"][r.t > 14.0] == 0.0)


def test_plant_analytic_keeps_the_wall_and_an_always_touched_one_is_the_spring():
    """``reproduce --plant analytic`` keeps ``[plant.wall]`` as the penalty wall; contact_wall's (touched from
    the start, pushed on) then matches the attached spring (8) up to the plate mass m_e = 0.1 kg it lacks
    (measured over the full 10 s: 0.19 mm in x_s, 0.19 N of 64 N in f_e)."""
    from teleadapt.reproduce import _with_plant
    from teleadapt.scenarios.schema import PlantSpec

    sc = ta.load_scenario(ta.builtin_scenario("contact_wall"))
    on = _with_plant(sc, "analytic", "numpy")
    assert on.plant.kind == "analytic" and on.plant.wall == sc.plant.wall
    # on the compiled engine (the engines agree through a penalty wall's contact: the test above)
    wall = ta.simulate(on, "proposed", duration=2.0, engine="compiled")
    spring = ta.simulate(dataclasses.replace(sc, plant=PlantSpec()), "proposed", duration=2.0, engine="compiled")
    assert np.all(wall["f_e"][1:, 0] > 0.0)  # never leaves the wall
    assert np.abs(wall["x_s"] - spring["x_s"]).max() < 1e-3
    assert np.abs(wall["f_e"] - spring["f_e"]).max() < 0.05 * np.abs(spring["f_e"]).max()
