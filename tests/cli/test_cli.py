"""The command line as a user runs it."""

import csv
import json
import subprocess
import sys
from importlib.metadata import entry_points

import pytest

from teleadapt.scenarios.catalog import builtin_path

REQUIRED = [
    "t",
    "x_m_1",
    "x_m_2",
    "x_s_1",
    "x_s_2",
    "f_h_1",
    "f_h_2",
    "f_e_1",
    "f_e_2",
    "theta_hat_md_1",
    "theta_hat_mk_1",
    "theta_hat_sd_1",
    "theta_hat_sk_2",
    "V",
]


def _run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "teleadapt.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=600
    )


def test_console_script_is_declared():
    names = {ep.name: ep.value for ep in entry_points(group="console_scripts")}
    assert names.get("teleadapt") == "teleadapt.cli:main"


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    proc = _run("reproduce", "--out", str(out), "--duration", "1.0")
    assert proc.returncode == 0, proc.stderr
    return out


RUNS = {
    "contact_motion": ("proposed", "baseline"),
    "free_motion": ("proposed", "baseline"),
    "rehab_experiment": ("proposed", "baseline", "baseline_nominal"),
    "rehab_experiment_frictionless": ("proposed", "baseline", "baseline_nominal"),
}


def test_reproduce_writes_every_run(reproduced):
    for scen, ctrls in RUNS.items():
        for ctrl in ctrls:
            path = reproduced / f"{scen}_{ctrl}.csv"
            with open(path) as fh:
                rows = list(csv.reader(fh))
            header = rows[0]
            assert set(REQUIRED) <= set(header)
            dt = 0.005 if scen.startswith("rehab") else 0.01
            assert len(rows) == 1 + round(1.0 / dt) + 1  # 0 .. 1 s every output_dt
            assert float(rows[-1][0]) == pytest.approx(1.0)
            assert (reproduced / f"{scen}_{ctrl}_position.png").stat().st_size > 10_000
    assert (reproduced / "contact_motion_proposed_force.png").exists()
    assert not list(reproduced.glob(".*partial*"))


def test_reproduce_metrics_and_report(reproduced):
    metrics = json.loads((reproduced / "metrics.json").read_text())
    assert set(metrics) == {f"{s}/{c}" for s, cs in RUNS.items() for c in cs}
    m = metrics["free_motion/proposed"]
    for key in (
        "rms_position_error",
        "final_position_error",
        "settling_time_s",
        "settling_threshold",
        "task_unit",
        "peak_torque_Nm",
        "rms_transparency_error",
        "transparency_error_sign",
        "lyapunov",
    ):
        assert key in m
    assert m["lyapunov"]["non_increasing"] is True
    assert m["rms_transparency_error"] == [0.0, 0.0]
    assert metrics["contact_motion/proposed"]["rms_transparency_error"][0] > 0.0
    report = (reproduced / "report.md").read_text()
    assert "about 20 s" in report and "free_motion/baseline" in report
    assert "rehab_experiment/baseline_nominal" in report and "never converges" in report
    assert (reproduced / "rehab_experiment_proposed_estimates.png").exists()


def test_bad_scenario_fails_before_writing_anything(tmp_path):
    text = builtin_path("free_motion").read_text().replace("m1 = 4.6", "m1 = -4.6", 1)
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    out = tmp_path / "out"
    proc = _run(
        "reproduce",
        "--out",
        str(out),
        "--scenario",
        str(builtin_path("contact_motion")),
        "--scenario",
        str(bad),
        "--quiet",
    )
    assert proc.returncode == 2
    assert "master.parameters.m1" in proc.stderr and "must be > 0" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_non_positive_duration_is_rejected(tmp_path):
    proc = _run("reproduce", "--out", str(tmp_path / "o"), "--duration", "0", "--quiet")
    assert proc.returncode == 2 and "--duration" in proc.stderr
    assert not (tmp_path / "o").exists()


def test_bench_rejects_a_json_path_in_a_missing_folder(tmp_path, capsys):
    from teleadapt.cli import main

    assert main(["bench", "--quick", "--json", str(tmp_path / "nope" / "b.json")]) == 2
    assert "--json" in capsys.readouterr().err


def test_bench_targets_are_judged_against_the_issue_limits():
    from teleadapt.bench.suite import _targets

    res = {
        "controller_step": [
            {"model": "2-DOF", "compiled_packed_us": 0.9},
            {"model": "6-DOF", "compiled_packed_us": 6.0},
        ],
        "contact_motion_1khz": {"compiled_metrics_only_s": 0.009, "ratio_metrics_only": 99.0},
        "batch": [
            {"steps_per_s": 1e6, "vectorised_steps_per_s": 2e6},
            {"steps_per_s": 3e7, "vectorised_steps_per_s": 1e6},
        ],
    }
    met = {t["target"]: t["met"] for t in _targets(res)}
    assert met == {
        "step_2dof_us": True,
        "step_6dof_us": False,
        "contact_40s_ms": True,
        "contact_40s_ratio": False,
        "batch_steps_per_s": True,
        "step_6dof_vs_pinocchio": None,  # no peer figure in this result
    }
    res["batch"] = [{"steps_per_s": 1e6, "vectorised_steps_per_s": 1.2e7}]  # the faster of the two counts
    assert {t["target"]: t["met"] for t in _targets(res)}["batch_steps_per_s"] is True
    res["controller_step"][1]["ratio_pinocchio"] = 3.0
    assert {t["target"]: t["met"] for t in _targets(res)}["step_6dof_vs_pinocchio"] is False
    res["controller_step"].pop()
    assert {t["target"]: t["met"] for t in _targets(res)}["step_6dof_us"] is None  # --quick: not measured


def test_a_missed_bench_target_says_what_limits_it_from_the_same_run():
    from teleadapt.bench.suite import _targets

    res = {
        "controller_step": [{"model": "2-DOF", "compiled_packed_us": 0.5}],
        "contact_motion_1khz": {"compiled_metrics_only_s": 0.028, "ratio_metrics_only": 700.0},
        "batch": [
            {"runs": 100, "steps_per_s": 2.8e6, "threads": 2, "vectorised_steps_per_s": 3.2e6},
            {
                "runs": 1000,
                "steps_per_s": 2.8e6,
                "threads": 2,
                "vectorised_steps_per_s": 3.5e6,
                "vectorised_ratio_to_scalar": 1.25,
            },
        ],
        "sample_breakdown": {
            "plant_m_ns": 230.0,
            "plant_s_ns": 170.0,
            "controller_m_ns": 150.0,
            "controller_s_ns": 130.0,
        },
    }
    res["contact_motion_1khz"].update(duration_s=40.0, dt_s=1e-3)
    why = {t["target"]: t.get("limited_by") for t in _targets(res)}
    assert why["step_2dof_us"] is None  # met: nothing to explain
    assert (
        "allows 250 ns per sample" in why["contact_40s_ms"]
        and "plants (one RK4 step each) take 400 ns" in why["contact_40s_ms"]
    )
    # one run on one core: 40,000 samples in 28 ms = 1.43e6/s; 2 cores at most 2.86e6; 1e7 needs 3.5x per core
    assert "1.43e+06" in why["batch_steps_per_s"] and "needs 3.5x per core" in why["batch_steps_per_s"]
    assert "gave x1.25 of the scalar batch at 1000 runs" in why["batch_steps_per_s"]  # the best vectorised
    assert "SIMD probe" not in why["batch_steps_per_s"]  # no probe in this result
    res["simd_probe"] = {"scalar_ns": 20.2, "lanes_vector_ns": 6.5}
    why = {t["target"]: t.get("limited_by") for t in _targets(res)}["batch_steps_per_s"]
    assert "6.5 ns per run against 20.2 ns scalar (3.1x)" in why and "controllers do not vectorise" in why
