"""Your own robot in a scenario (issue 11, item 2): a URDF written here, never seen by the repository,
goes ``teleadapt init-scenario`` -> ``teleadapt reproduce`` with no hand edits.

* the proposed scheme's task error falls below 1 mm in continuous time and at 1 kHz sampled (with 2^20-count
  encoders and filtered velocities);
* the NumPy and the compiled engines agree to 1e-9 on its 1 kHz counterpart (without encoders: with them a
  rounding difference of 1e-16 can move one count and the runs part by one quantum, 6e-6 rad);
* the report and the figures have the three task axes;
* the scenario forms of a robot (built-in name, URDF path relative to the file, inline DH rows), the start
  (x0 by inverse kinematics, from a seed, or q0) and the initial estimates (vectors or ``believed`` values)
  are read as documented, and their mistakes are named.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib

import numpy as np
import pytest

import teleadapt as ta
from checks import raw_scenario
from teleadapt.cli import main
from teleadapt.init_scenario import _reach
from teleadapt.scenarios.schema import ScenarioError, parse_scenario
from teleadapt.sim.build import initial_state, resolve_scenario, side_models

# A yaw-pitch-pitch arm of a desktop haptic device's size, with fixed joints only at the tool (a URDF the
# repository does not ship): turret, upper arm and forearm with their own centres of mass and inertias.
ARM3 = """<?xml version="1.0"?>
<robot name="arm3">
  <link name="base"/>
  <link name="turret"><inertial><origin xyz="0 0 0.05"/><mass value="0.4"/>
    <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0003"/></inertial></link>
  <link name="upper"><inertial><origin xyz="0.12 0 0"/><mass value="0.25"/>
    <inertia ixx="0.00002" ixy="0" ixz="0" iyy="0.0012" iyz="0" izz="0.0012"/></inertial></link>
  <link name="fore"><inertial><origin xyz="0.1 0 0"/><mass value="0.15"/>
    <inertia ixx="0.00001" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/></inertial></link>
  <link name="tip"/>
  <joint name="yaw" type="revolute"><parent link="base"/><child link="turret"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="shoulder" type="revolute"><parent link="turret"/><child link="upper"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="elbow" type="revolute"><parent link="upper"/><child link="fore"/>
    <origin xyz="0.24 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="tool" type="fixed"><parent link="fore"/><child link="tip"/><origin xyz="0.2 0 0"/></joint>
</robot>
"""


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """A user's folder: ``arms/arm3.urdf`` and the two scenarios init-scenario writes for it."""
    root = tmp_path_factory.mktemp("own_robot")
    (root / "arms").mkdir()
    urdf = root / "arms" / "arm3.urdf"
    urdf.write_text(ARM3)
    files = {}
    for timing in ("continuous", "sampled"):
        out = root / "scenarios" / f"arm3_{timing}.toml"
        # --no-check: the tests below run these files themselves (the check is tested over the catalog)
        assert main(["init-scenario", str(urdf), "--timing", timing, "--out", str(out), "--no-check"]) == 0
        files[timing] = out
    return root, files


def test_init_scenario_writes_a_commented_file_that_names_the_urdf_relative_to_itself(workspace):
    _, files = workspace
    text = files["continuous"].read_text()
    doc = tomllib.loads(text)
    assert doc["master"]["robot"] == "../arms/arm3.urdf"
    assert text.count("#") > 10  # commented
    assert "believed" in doc["master"] and "theta_hat_d0" not in doc["master"]
    sc = ta.load_scenario(files["continuous"])
    assert sc.master.robot.n == 3 and sc.task_labels == ("x", "y", "z")
    # believed values 20 % off, as the file's comment says; a tool coordinate the URDF gives as zero 20 % of
    # a tenth of the reach off (a tool of uncertain length)
    true, believed = sc.master.robot.nominal(), sc.master.believed
    assert sc.master.robot.kinematic == ("tool_x", "tool_y", "tool_z")
    tenth = 0.1 * _reach(sc.master.robot)
    assert tenth > 0.0
    assert any(true[k] == 0.0 for k in sc.master.robot.kinematic)
    for name in sc.master.robot.kinematic:
        scale = abs(true[name]) or tenth
        assert abs(believed[name] - true[name]) == pytest.approx(0.2 * scale, rel=1e-5)
    assert believed["link2_mass"] == pytest.approx(0.8 * 0.25, rel=1e-5)


def test_init_scenario_refuses_to_overwrite_and_names_bad_options(workspace, capsys):
    root, files = workspace
    assert main(["init-scenario", str(root / "arms" / "arm3.urdf"), "--out", str(files["continuous"])]) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["init-scenario", "no_such_arm.urdf", "--out", str(root / "x.toml")]) == 2
    assert "URDF file not found" in capsys.readouterr().err
    assert main(["init-scenario", "two_link_planar", "--margin", "2", "--out", str(root / "y.toml")]) == 2
    assert "--margin must lie in (0, 0.9)" in capsys.readouterr().err


def _metrics(out) -> dict:
    return json.loads((out / "metrics.json").read_text())


@pytest.mark.parametrize("timing", ["continuous", "sampled"])
def test_reproduce_runs_the_written_scenario_and_the_error_falls_below_1_mm(workspace, timing):
    root, files = workspace
    out = root / f"results_{timing}"
    assert main(["reproduce", "--scenario", str(files[timing]), "--out", str(out), "--quiet"]) == 0
    m = _metrics(out)[f"arm3_{timing}/proposed"]
    assert m["status"] == "ok"
    assert m["final_position_error"] < 1e-3
    assert m["settling_time_s"] < 15.0  # below 1 mm and staying there well before the end (20 s)
    assert m["task_labels"] == ["x", "y", "z"] and len(m["final_error_axes"]) == 3
    if timing == "continuous":
        assert m["lyapunov"]["non_increasing"]
    report = (out / "report.md").read_text()
    assert "arm3" in report
    for name in ("position", "estimates"):
        assert (out / f"arm3_{timing}_proposed_{name}.png").stat().st_size > 10_000


def test_the_1khz_counterpart_agrees_between_the_numpy_and_the_compiled_engine(workspace):
    from teleadapt.fast import as_sampled
    from teleadapt.fast.engine import simulate_compiled

    _, files = workspace
    sc = as_sampled(ta.load_scenario(files["continuous"]))  # exact sensors: no quantisation
    ref = ta.simulate(sc, "proposed", duration=3.0)
    fast = simulate_compiled(sc, "proposed", duration=3.0)
    for key in ("q_m", "q_s", "x_m", "x_s", "tau_m", "theta_hat_md", "theta_hat_sk"):
        np.testing.assert_allclose(fast.signals[key], ref.signals[key], rtol=0, atol=1e-9, err_msg=key)
    assert np.linalg.norm(ref.signals["x_m"][-1] - ref.signals["x_s"][-1]) < np.linalg.norm(
        ref.signals["x_m"][0] - ref.signals["x_s"][0]
    )


# -- the scenario forms ------------------------------------------------------------------------------------
def _urdf_doc(workspace, **master):
    root, files = workspace
    doc = tomllib.loads(files["continuous"].read_text())
    doc["master"].update(master)
    return doc, root / "scenarios"


def test_believed_values_are_the_initial_estimates_through_the_models_own_theta(workspace):
    doc, base = _urdf_doc(workspace, believed={"link2_mass": 0.3, "tool_y": 0.05})
    sc = resolve_scenario(parse_scenario(doc, base_dir=base))
    model_m, _ = side_models(sc)
    values = sc.master.robot.values({"link2_mass": 0.3, "tool_y": 0.05})  # the rest at the file's values
    np.testing.assert_allclose(sc.master.theta_hat_d0, model_m.theta_d(model_m.parameter_vector(values)), rtol=1e-14)
    given = {"link2_mass": 0.3, "tool_y": 0.05}
    np.testing.assert_allclose(sc.master.theta_hat_k0, sc.master.robot.theta_k_values(given), rtol=1e-14)
    assert sc.master.theta_hat_k0 == pytest.approx((0.2, 0.05, 0.0))


def test_vectors_override_believed_and_a_wrong_count_names_the_field(workspace):
    doc, base = _urdf_doc(workspace, theta_hat_k0=[0.11, 0.26, 0.22])
    sc = resolve_scenario(parse_scenario(doc, base_dir=base))
    assert sc.master.theta_hat_k0 == (0.11, 0.26, 0.22)
    doc, base = _urdf_doc(workspace, theta_hat_d0=[1.0, 2.0])
    with pytest.raises(ScenarioError) as info:
        resolve_scenario(parse_scenario(doc, base_dir=base))
    assert info.value.field == "master.theta_hat_d0" and "must have" in str(info.value)


def test_a_start_from_joint_angles_and_from_a_seed(workspace):
    doc, base = _urdf_doc(workspace)
    x0 = doc["master"].pop("x0")
    seed = doc["master"].pop("ik_seed")
    doc["master"]["q0"] = seed
    sc = resolve_scenario(parse_scenario(doc, base_dir=base))
    np.testing.assert_allclose(sc.master.x0, x0, atol=2e-6)  # the file rounds x0 to 6 digits
    np.testing.assert_allclose(initial_state(sc)["q_m"], seed)
    doc["master"].pop("q0")
    doc["master"]["x0"] = [2.0, 0.0, 0.0]  # 2 m from a 0.54 m arm
    with pytest.raises(ScenarioError) as info:
        resolve_scenario(parse_scenario(doc, base_dir=base))
    assert info.value.field == "master.x0" and "is not reachable" in str(info.value)


def test_robot_field_mistakes_are_named(workspace):
    doc, base = _urdf_doc(workspace, robot="arms/missing.urdf")
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc, base_dir=base)
    assert info.value.field == "master.robot" and "URDF file not found" in str(info.value)
    doc, base = _urdf_doc(workspace, uncertain=["upper.mass", "elbw.x"])
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc, base_dir=base)
    assert info.value.field == "master.uncertain" and "did you mean elbow.x" in str(info.value)
    d = raw_scenario("free_motion")
    d["master"]["uncertain"] = ["m1"]
    with pytest.raises(ScenarioError) as info:
        parse_scenario(d)
    assert info.value.field == "master.uncertain" and "built-in robot" in str(info.value)
    doc, base = _urdf_doc(workspace, x0=[0.1, 0.1, 0.1], q0=[0.0, 0.0, 0.0])
    with pytest.raises(ScenarioError) as info:
        parse_scenario(doc, base_dir=base)
    assert info.value.field == "master.x0" and "one of them" in str(info.value)


def test_inline_dh_rows_are_the_same_robot_as_the_written_urdf(tmp_path):
    """Standard DH rows of a planar 2R arm (d = alpha = 0) in the scenario itself: the same model as the
    built-in two_link_planar's geometry at its nominal values, checked through M(q) and h(q)."""
    rows = [
        {"a": 0.4, "mass": 1.0, "com": [-0.2, 0.0, 0.0], "inertia": [1e-5, 0.0, 0.0, 0.0133, 0.0, 0.0133]},
        {"a": 0.3, "mass": 0.8, "com": [-0.15, 0.0, 0.0], "inertia": [1e-5, 0.0, 0.0, 0.006, 0.0, 0.006]},
    ]
    d = raw_scenario("free_motion")
    for tag in ("master", "slave"):
        d[tag] = {
            "robot": {"name": "dh2", "dh": rows},
            "task_axes": [0, 1],
            "x0": [0.4, 0.3] if tag == "master" else [0.45, 0.25],
            "believed": {"tool_x": 0.36, "link1_mass": 0.8, "link2_mass": 0.64},
        }
    d["parameterization"] = "base"
    d["gains"] = {"alpha": 1.0, "K_m": 5.0, "K_s": 5.0, "L_md": 0.05, "L_sd": 0.05, "L_mk": 0.1, "L_sk": 0.1}
    sc = resolve_scenario(parse_scenario(d))
    desc = sc.master.robot
    assert desc.n == 2 and desc.m == 2 and desc.kinematic == ("tool_x", "tool_y", "tool_z")
    model, _ = side_models(sc)
    p = model.parameter_vector(desc.values())
    q = np.array([0.3, 0.9])
    x_expected = [0.4 * np.cos(0.3) + 0.3 * np.cos(1.2), 0.4 * np.sin(0.3) + 0.3 * np.sin(1.2)]
    np.testing.assert_allclose(model.h(q, p), x_expected, atol=1e-12)
    # M11 of a planar 2R arm with point-like links: I1 + I2 + m1 c1^2 + m2 (l1^2 + c2^2 + 2 l1 c2 cos q2)
    i1, i2, c1, c2 = 0.0133, 0.006, 0.2, 0.15
    m11 = i1 + i2 + 1.0 * c1**2 + 0.8 * (0.4**2 + c2**2 + 2 * 0.4 * c2 * np.cos(0.9))
    assert model.M(q, p)[0, 0] == pytest.approx(m11, rel=1e-12)
    r = ta.simulate(sc, "proposed", duration=1.0)
    e = np.linalg.norm(r.signals["x_m"] - r.signals["x_s"], axis=1)
    assert e[-1] < 0.5 * e[0]  # a DH robot runs and converges like any other


def test_reproduce_with_the_compiled_engine_and_a_sweep_run_the_written_scenario(workspace, capsys):
    """The same file through ``reproduce --engine compiled`` and through ``sweep`` (the compiled batch on the
    embedded Dask cluster), varying a believed value by its dotted path."""
    import pyarrow.parquet as pq

    root, files = workspace
    out = root / "results_compiled"
    assert (
        main(["reproduce", "--scenario", str(files["sampled"]), "--out", str(out), "--engine", "compiled", "--quiet"])
        == 0
    )
    m = _metrics(out)["arm3_sampled/proposed"]
    assert m["status"] == "ok" and m["final_position_error"] < 1e-3
    sweep = root / "sweep"
    # in a process of its own, as a user runs it: the Dask client's threads must not outlive the test in
    # this one (tests/control/test_redundant_control.py measures allocations with tracemalloc, which sees every thread)
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "teleadapt.cli",
            "sweep",
            str(files["sampled"]),
            "--vary",
            "both.believed.link3_mass=uniform(0.115,0.125)",
            "--runs",
            "4",
            "--duration",
            "2",
            "--controllers",
            "proposed",
            "--out",
            str(sweep),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    table = pq.read_table(sweep / "results.parquet")
    assert table.num_rows == 4 and sum(table.column("diverged").to_pylist()) == 0
    rms = table.column("rms_position_error").to_pylist()
    # every run with its own believed forearm mass (link2_mass would not do: in joint-frame standard
    # parameters a link's mass enters only where its frame origin moves, and the shoulder's is on the yaw axis)
    assert len(set(rms)) == 4


def test_reproduce_refuses_a_scenario_whose_start_is_out_of_reach_before_writing(workspace, capsys):
    root, files = workspace
    bad = root / "scenarios" / "unreachable.toml"
    text = files["continuous"].read_text()
    doc = tomllib.loads(text)
    line = next(ln for ln in text.splitlines() if ln.startswith("x0 = "))
    bad.write_text(text.replace(line, "x0 = [3.0, 0.0, 0.0]", 1).replace(f'name = "{doc["name"]}"', 'name = "far"'))
    out = root / "results_unreachable"
    assert main(["reproduce", "--scenario", str(bad), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "master.x0" in err and "is not reachable" in err
    assert not out.exists()


# -- init-scenario over the catalog (issue 11, item 7) -------------------------------------------------------
@pytest.mark.parametrize(
    "robot",
    ["two_link_planar", "two_link_tool", "two_link_camera", "spatial_three_dof", "rehab_quanser", "planar_three_link"],
)
def test_init_scenario_writes_a_scenario_that_converges_for_every_built_in_robot(robot, tmp_path, capsys):
    """The check init-scenario runs before it writes: the proposed scheme on the file, in continuous time and
    at 1 kHz with 2^20-count encoders and filtered velocities, below 1 mm (1 px) at the end; its findings are
    in the file's header, and the file loads and resolves as written."""
    out = tmp_path / f"{robot}.toml"
    assert main(["init-scenario", robot, "--duration", "10", "--out", str(out)]) == 0, capsys.readouterr().err
    checked = [ln for ln in out.read_text().splitlines() if ln.startswith("# checked: ")]
    assert len(checked) == 4 and "continuous time" in checked[0] and "1 kHz, 2^20-count encoders" in checked[1]
    assert "[6]'s (kinematics not adapted)" in checked[2] and "the proposed scheme against [6]" in checked[3]
    unit = "px" if robot == "two_link_camera" else "m"
    for line in checked[:2]:
        final = float(line.split(" to ")[1].split(f" {unit} in ")[0])
        assert final < (1.0 if unit == "px" else 1e-3), line
    resolve_scenario(ta.load_scenario(out))


def test_init_scenario_writes_a_scenario_that_can_show_the_papers_point(workspace, tmp_path, capsys):
    """Issue 26, item 4: for this 3-DOF URDF arm init-scenario wrote the same believed values on both sides
    and ``L_mk = L_sk = 0.012`` (sized at unit joint rates), under which the kinematic estimates did not
    move: the proposed scheme and [6] gave the same run to the last digit.  Now the sides believe
    differently (the slave half as far off), ``L_k`` is sized at the start's reference motion, the
    estimates move by a good share of their error within the run, and the header says how far the two
    schemes differ — numbers the test reads back from a run of its own."""
    root, _ = workspace
    out = tmp_path / "arm3.toml"
    assert main(["init-scenario", str(root / "arms" / "arm3.urdf"), "--duration", "8", "--out", str(out)]) == 0
    sc = resolve_scenario(ta.load_scenario(out))
    assert sc.master.believed != sc.slave.believed
    for name, v in sc.master.believed.items():  # the slave: half the master's error, the same sign
        true = sc.slave.robot.values(sc.slave.parameters).get(name)
        if true is not None and v != true:
            assert sc.slave.believed[name] - true == pytest.approx(0.5 * (v - true), rel=1e-4, abs=1e-9)
    runs = {c: ta.simulate(sc, c) for c in ("proposed", "baseline")}
    for tag in "ms":
        th = runs["proposed"][f"theta_hat_{tag}k"]
        true = np.asarray(runs["proposed"].meta[f"theta_k_true_{tag}"])
        # moved by more than 5 % of its error (9 % and 27 % measured; with L_k sized at unit rates, 0.01 %)
        assert np.linalg.norm(th[-1] - th[0]) > 0.05 * np.linalg.norm(th[0] - true)
    e_p, e_b = (runs[c].position_error[-1] for c in ("proposed", "baseline"))
    assert e_p != e_b
    header = next(ln for ln in out.read_text().splitlines() if "the proposed scheme against [6]" in ln)
    assert f"final |x_m - x_s| {e_p:.3g} against {e_b:.3g} m" in header, header


def test_init_scenario_refuses_what_it_cannot_make_converge(workspace, tmp_path, capsys):
    """The URDF arm hanging in gravity that the adaptive law is to compensate, in free motion with nobody
    holding the master: the gravity estimate's error accelerates both arms alike and nothing in (17)-(29)
    restores their common motion (docs/architecture.md); init-scenario says so and writes nothing."""
    root, _ = workspace
    out = tmp_path / "hanging.toml"
    urdf = str(root / "arms" / "arm3.urdf")
    assert main(["init-scenario", urdf, "--gravity", "9.81", "--duration", "10", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "does not converge, so it was not written" in err and "continuous time: failed at t =" in err
    assert not out.exists()


def test_init_scenario_pairs_two_different_robots(workspace, tmp_path, capsys):
    """A built-in master with the URDF arm as slave: one task (3-D position, metres), two robots, each side's
    believed values searched for its own robot; the check converges."""
    root, _ = workspace
    out = tmp_path / "mixed.toml"
    code = main(
        [
            "init-scenario",
            "spatial_three_dof",
            "--slave",
            str(root / "arms" / "arm3.urdf"),
            "--duration",
            "10",
            "--out",
            str(out),
        ]
    )
    assert code == 0, capsys.readouterr().err
    sc = resolve_scenario(ta.load_scenario(out))
    assert sc.robot == "spatial_three_dof+arm3" and sc.slave.robot.name == "arm3"
    assert set(sc.master.believed) <= set(sc.master.robot.parameter_names)
    assert set(sc.slave.believed) <= set(sc.slave.robot.parameter_names)
    assert sum(ln.startswith("# checked: ") for ln in out.read_text().splitlines()) == 4
