"""A controller written outside the package runs through ``ta.simulate`` like the built-in ones.

The controller is ``examples/own_controller.py``'s task-space PD (20 lines, public names only); a
second one here reports diagnostics of its own.
"""

import ast
import json
import runpy
from pathlib import Path

import numpy as np
import pytest

import teleadapt as ta

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "own_controller.py"
TaskPD = runpy.run_path(str(EXAMPLE))["TaskPD"]


@pytest.fixture(scope="module")
def free_sampled():
    return ta.as_sampled(ta.load_scenario(ta.builtin_scenario("free_motion")))


def test_the_example_imports_nothing_private():
    tree = ast.parse(EXAMPLE.read_text())
    imported = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    imported += [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert sorted(imported) == ["numpy", "teleadapt"]
    cls = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "TaskPD")
    assert cls.end_lineno - cls.lineno + 1 <= 20


def test_a_pd_of_ones_own_couples_the_sides(free_sampled):
    r = ta.simulate(free_sampled, TaskPD, duration=1.5)
    e = np.linalg.norm(r["x_m"] - r["x_s"], axis=1)
    assert e[0] > 0.1  # the paper's start: the sides 0.14 m apart
    assert e[-1] < 1e-4 * e[0]
    assert r.meta["controller"] == "TaskPD" and r.meta["adapt_kinematics"] is None
    # the recorded torque is the PD's: at the first sample both velocities are zero and the peer's message
    # is its initial one, so tau_m = J_hat_m^T k (x_s0 - x_m0)
    sc = ta.resolve_scenario(free_sampled)
    mdl_m = ta.build_sampled(sc, "proposed")[0].controller.model
    J = mdl_m.J_k(r["q_m"][0], sc.master.theta_hat_k0)
    assert np.allclose(r["tau_m"][0], J.T @ (200.0 * (r["x_s"][0] - r["x_m"][0])), rtol=1e-12, atol=1e-12)
    # nothing estimated, nothing claimed: s and V are NaN, the estimates empty, the Lyapunov check not made
    assert np.all(np.isnan(r["V"])) and np.all(np.isnan(r["s_s"]))
    assert r["theta_hat_md"].shape == (r.t.size, 0)
    m = ta.summary(r)
    assert m["lyapunov"]["non_increasing"] is None
    assert m["final_position_error"] == pytest.approx(e[-1])


def test_without_coupling_the_sides_stay_apart(free_sampled):
    r = ta.simulate(free_sampled, lambda side: TaskPD(side, k=0.0, b=0.0), duration=0.3)
    e = np.linalg.norm(r["x_m"] - r["x_s"], axis=1)
    assert e[-1] > 0.5 * e[0]  # what made the sides meet above was the controller's coupling
    assert r.meta["controller"] == "<lambda>"


class Diagnosed(TaskPD):
    """The PD, reporting a sliding variable and a 'V' of its own: the recorder keeps what it returns."""

    def diagnostics(self, true, st):
        s = true.qd.copy()
        return ta.Diagnostics(s=s, V=0.5 * float(s @ true.M @ s), theta_hat_d=np.zeros(1), theta_hat_k=np.ones(2))


def test_a_diagnosable_controller_is_recorded_through_its_diagnostics(free_sampled):
    r = ta.simulate(free_sampled, Diagnosed, duration=0.2)
    assert isinstance(Diagnosed.__new__(Diagnosed), ta.Diagnosable)
    assert np.array_equal(r["s_m"], r["qd_m"]) and np.array_equal(r["s_s"], r["qd_s"])
    assert np.all(r["V"][1:] > 0.0) and r["theta_hat_sk"].shape == (r.t.size, 2)
    assert ta.summary(r)["lyapunov"]["non_increasing"] is not None


def test_the_built_in_controller_is_diagnosable_and_a_plant_is_a_true_plant(free_sampled):
    master, slave, ctrl_m, _ = ta.build_sampled(free_sampled, "proposed")
    assert isinstance(ctrl_m, ta.SampledController) and isinstance(ctrl_m, ta.Diagnosable)
    assert isinstance(master.plant, ta.TruePlant) and isinstance(slave.plant, ta.TruePlant)


class _NoStep:
    dt = 1e-3

    def init(self, *a):
        return None

    def message(self, st):
        return None


@pytest.mark.parametrize(
    ("factory", "engine", "error", "says"),
    [
        (lambda side: _NoStep(), "numpy", TypeError, "which is not a SampledController: it needs dt"),
        (lambda side: _with_dt(side, 2e-3), "numpy", ValueError, "side 'm' has dt = 0.002 s"),
        (TaskPD, "compiled", ValueError, "runs the built-in controllers only"),
        (lambda side: _Twisted(side, "tau"), "numpy", TypeError, r"torque of shape \(3,\); it must be \(2,\)"),
        (lambda side: _Twisted(side, "message"), "numpy", TypeError, "must be a Message with x and xd of shape"),
        ("not a callable", "numpy", None, None),
    ],
)
def test_a_bad_controller_of_ones_own_is_refused_by_name(free_sampled, factory, engine, error, says):
    if error is None:  # a string is a built-in's name: an unknown one is refused as before
        with pytest.raises(ValueError, match="controller"):
            ta.simulate(free_sampled, factory, engine=engine, duration=0.01)
        return
    with pytest.raises(error, match=says):
        ta.simulate(free_sampled, factory, engine=engine, duration=0.01)


class _Twisted(TaskPD):
    """The PD with one thing wrong: a torque of three joints for two, or a tuple for a message."""

    def __init__(self, side, wrong):
        super().__init__(side)
        self.wrong = wrong

    def step(self, t, meas, received, st):
        tau, st = super().step(t, meas, received, st)
        return (np.zeros(3), st) if self.wrong == "tau" else (tau, st)

    def message(self, st):
        return (st["x"], st["xd"]) if self.wrong == "message" else super().message(st)


def _with_dt(side, dt):
    c = TaskPD(side)
    c.dt = dt
    return c


def test_a_continuous_scenario_asks_for_its_sampled_counterpart():
    sc = ta.load_scenario(ta.builtin_scenario("free_motion"))
    with pytest.raises(ValueError, match=r"is continuous: run teleadapt.as_sampled\(scenario\)"):
        ta.simulate(sc, TaskPD, duration=0.01)
    with pytest.raises(TypeError, match="callable factory"):
        ta.simulate(sc, 3, duration=0.01)


def test_reproduce_runs_a_controller_of_ones_own_beside_a_built_in(tmp_path):
    from teleadapt.cli import main

    out = tmp_path / "results"
    args = ["reproduce", "--scenario", "rehab_experiment", "--duration", "0.3", "--out", str(out), "--quiet"]
    assert main([*args, "--controllers", f"proposed,{EXAMPLE}:TaskPD"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"rehab_experiment/proposed", "rehab_experiment/TaskPD"}
    assert metrics["rehab_experiment/TaskPD"]["lyapunov"]["non_increasing"] is None
    # --engine auto: the built-in controller of a sampled study compiled, the user's own on NumPy
    assert metrics["rehab_experiment/proposed"]["solver"]["engine"] == "numba"
    assert metrics["rehab_experiment/TaskPD"]["solver"]["engine"] == "numpy"
    report = (out / "report.md").read_text()
    assert "| rehab_experiment/TaskPD | ok |" in report and "not recorded" in report
    assert not (out / "rehab_experiment_TaskPD_estimates.png").exists()  # it estimates nothing
    assert (out / "rehab_experiment_TaskPD_position.png").exists()


@pytest.mark.parametrize(
    ("entry", "extra", "says"),
    [
        ("nofile.py:X", [], "no file nofile.py"),
        (f"{EXAMPLE}:Nope", [], "defines no callable 'Nope'"),
        (f"{EXAMPLE}:proposed", [], "the name 'proposed' is taken"),
        ("own:X", [], "is given as FILE.py:NAME"),
        (f"{EXAMPLE}:TaskPD", ["--engine", "compiled"], "--engine compiled runs the built-in controllers only"),
        (f"{EXAMPLE}:TaskPD", ["--scenario", "delay_study"], "runs the built-in controllers only, not TaskPD"),
    ],
)
def test_reproduce_refuses_a_bad_controller_of_ones_own_before_running(tmp_path, capsys, entry, extra, says):
    from teleadapt.cli import main

    assert main(["reproduce", "--out", str(tmp_path / "r"), "--controllers", entry, *extra]) == 2
    assert says in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
