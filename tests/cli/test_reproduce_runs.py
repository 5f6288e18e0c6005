"""`teleadapt reproduce` as one coherent results folder: reused folders, failed runs, locks, Ctrl-C, cost."""

import json
import signal
import subprocess
import sys
import time
import tomllib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from teleadapt.reproduce import LOCK, MANIFEST, ResultsFolder
from teleadapt.scenarios.catalog import builtin_path
from teleadapt.scenarios.schema import parse_scenario
from teleadapt.sim.closed_loop import SimulationError
from teleadapt.sim.cost import CostError, check_cost, estimate_cost, record_times
from teleadapt.sim.run import output_times, simulate


def _cli(*args) -> list[str]:
    """The command line of ``teleadapt ARGS`` in this interpreter."""
    return [sys.executable, "-m", "teleadapt.cli", *args]


def _run(*args, cwd=None, timeout=600):
    return subprocess.run(_cli(*args), capture_output=True, text=True, cwd=cwd, timeout=timeout)


def _toml(doc: dict) -> str:
    """A minimal TOML writer for scenario documents (tables, arrays, numbers, strings)."""

    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        return repr(v)

    lines, tables = [], []
    for k, v in doc.items():
        (tables if isinstance(v, dict) else lines).append((k, v))
    out = [f"{k} = {value(v)}" for k, v in lines]
    for name, table in tables:
        out.append(f"[{name}]")
        out += [f"{k} = {value(v)}" for k, v in table.items()]
    return "\n".join(out) + "\n"


def _scenario_file(tmp_path, name, edit=None, base="free_motion", duration=0.3):
    doc = tomllib.loads(builtin_path(base).read_text())
    doc["name"], doc["duration"] = name, duration
    if edit:
        edit(doc)
    path = tmp_path / f"{name}.toml"
    path.write_text(_toml(doc))
    parse_scenario(doc)  # the file is valid
    return path


def _diverging(doc):
    """Sampled at 1 kHz with K far beyond what the sample rate allows: non-finite after 3 ms."""
    doc["gains"]["K_m"] = doc["gains"]["K_s"] = 2e5
    doc["timing"] = {"policy": "sampled", "dt": 1e-3}
    doc["simulation"].update(peer_acceleration="filtered", output_dt=1e-3)


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory):
    d = tmp_path_factory.mktemp("scenarios")
    return {
        "good": _scenario_file(d, "good"),
        "other": _scenario_file(d, "other"),
        "bad": _scenario_file(d, "bad", _diverging),
    }


def test_a_diverging_run_is_a_result_and_the_others_still_run(tmp_path, scenarios):
    out = tmp_path / "out"
    proc = _run(
        "reproduce",
        "--quiet",
        "--out",
        str(out),
        "--scenario",
        str(scenarios["bad"]),
        "--scenario",
        str(scenarios["good"]),
    )
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "bad/proposed failed" in proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"bad/proposed", "bad/baseline", "good/proposed", "good/baseline"}
    for key, t_fail in (("bad/proposed", 0.003), ("bad/baseline", 0.004)):
        m = metrics[key]
        assert m["status"] == "failed"
        assert m["failure"]["time_s"] == pytest.approx(t_fail)
        assert "non-finite" in m["failure"]["reason"]
        assert m["samples"] == round(t_fail / 1e-3)  # every sample before the failure
    assert metrics["good/proposed"]["status"] == "ok"
    # the trajectory up to the failure is kept: samples at 0, 1 and 2 ms
    rows = (out / "bad_proposed.csv").read_text().splitlines()
    assert len(rows) == 1 + 3
    assert float(rows[-1].split(",")[0]) == pytest.approx(0.002)
    assert (out / "good_baseline.csv").exists() and (out / "good_comparison.png").exists()
    report = (out / "report.md").read_text()
    assert "FAILED" in report or "failed" in report
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["status"] == "failed"
    assert "bad_proposed.csv" in manifest["files"]


def test_a_reused_results_folder_is_replaced_not_mixed(tmp_path, scenarios):
    out = tmp_path / "out"
    assert _run("reproduce", "--quiet", "--out", str(out), "--scenario", str(scenarios["good"])).returncode == 0
    assert (out / "good_proposed.csv").exists()
    proc = _run("reproduce", "--out", str(out), "--scenario", str(scenarios["other"]))
    assert proc.returncode == 0, proc.stderr
    assert "replacing the earlier results" in proc.stderr
    left = sorted(p.name for p in out.iterdir() if p.name != LOCK)
    assert not [n for n in left if n.startswith("good")], left
    assert json.loads((out / "metrics.json").read_text()).keys() == {"other/proposed", "other/baseline"}
    assert "good" not in (out / "report.md").read_text()
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["status"] == "complete"
    assert sorted(manifest["files"]) == sorted(n for n in left if n != MANIFEST)


def test_a_folder_that_is_not_a_results_folder_is_refused(tmp_path, scenarios):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("my own file")
    proc = _run("reproduce", "--out", str(out), "--scenario", str(scenarios["good"]))
    assert proc.returncode == 2
    assert "not a teleadapt results folder" in proc.stderr and "Traceback" not in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]  # nothing written into it
    assert (out / "notes.txt").read_text() == "my own file"


@pytest.mark.parametrize("where", ["file", "/proc/teleadapt-results", "/sys/teleadapt"])
def test_an_unusable_out_is_one_line(tmp_path, scenarios, where):
    target = tmp_path / "a_file" if where == "file" else where
    if where == "file":
        target.write_text("x")
    proc = _run("reproduce", "--out", str(target), "--scenario", str(scenarios["good"]))
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and "--out" in proc.stderr


def test_a_second_reproduce_into_a_locked_folder_stops_at_once(tmp_path, scenarios):
    out = tmp_path / "out"
    with ResultsFolder.open(out):
        t0 = time.monotonic()
        proc = _run("reproduce", "--out", str(out), "--scenario", str(scenarios["good"]))
        assert time.monotonic() - t0 < 60
    assert proc.returncode == 2
    assert "being written by another teleadapt reproduce" in proc.stderr
    with ResultsFolder.open(out):  # released with the first
        pass


def test_two_concurrent_reproduce_runs_never_crash_each_other(tmp_path, scenarios):
    out = tmp_path / "out"
    cmd = _cli("reproduce", "--quiet", "--out", str(out), "--scenario", str(scenarios["good"]))
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for _ in range(3)]
    results = [(p.wait(timeout=600), p.stderr.read()) for p in procs]
    codes = sorted(rc for rc, _ in results)
    assert all(rc in (0, 2) for rc in codes) and 0 in codes, results
    for rc, err in results:
        assert "Traceback" not in err
        if rc == 2:
            assert "being written by another" in err
    assert json.loads((out / MANIFEST).read_text())["status"] == "complete"
    assert not list(out.glob(".*partial*"))


def test_ctrl_c_stops_cleanly_and_keeps_finished_runs(tmp_path, scenarios):
    out = tmp_path / "out"
    slow = _scenario_file(tmp_path, "slow", duration=60.0)
    proc = subprocess.Popen(
        _cli("reproduce", "--quiet", "--out", str(out), "--scenario", str(scenarios["good"]), "--scenario", str(slow)),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # a runner started in the background (nohup ... &) ignores SIGINT, and a child inherits that: give
        # the child the default disposition, so that Python installs its KeyboardInterrupt handler
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 300

    def kept() -> set[str]:  # the runs metrics.json holds (written after a run's data and figures)
        try:
            return set(json.loads((out / "metrics.json").read_text()))
        except (OSError, ValueError):
            return set()

    while "good/baseline" not in kept():  # the good scenario's both runs are done; the slow one has started
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.2)
    time.sleep(1.0)  # into the slow run
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert {"good/proposed", "good/baseline"} <= set(metrics)
    assert json.loads((out / MANIFEST).read_text())["status"] == "interrupted"
    assert "good" in (out / "report.md").read_text()
    assert not list(out.glob(".*partial*"))


# -- cost and step budget --------------------------------------------------------------------------
def test_work_that_cannot_finish_or_fit_is_refused_with_the_numbers(tmp_path):
    sampled = _run("reproduce", "--out", str(tmp_path / "a"), "--scenario", "rehab_experiment", "--duration", "1e9")
    assert sampled.returncode == 2, sampled.stderr
    assert "closed-loop steps" in sampled.stderr and " h of compute" in sampled.stderr
    assert not (tmp_path / "a").exists()
    continuous = _run("reproduce", "--out", str(tmp_path / "b"), "--scenario", "free_motion", "--duration", "1e9")
    assert continuous.returncode == 2, continuous.stderr
    assert "recorded signals need" in continuous.stderr and "TiB" in continuous.stderr
    for proc in (sampled, continuous):
        assert "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1


def test_cost_estimate(free_motion):
    c = estimate_cost(free_motion)
    assert c.steps == 0 and c.records == 6001
    assert check_cost(c, memory=1e12) > 0.0
    with pytest.raises(CostError, match="recorded signals need"):
        check_cost(c, memory=c.record_bytes)
    with pytest.raises(CostError, match="over the limit of 1e-06 h"):
        check_cost([("run", c)], max_hours=1e-6)


def test_a_stiff_continuous_loop_stops_as_failed_naming_its_stiffness(free_motion):
    """Gains x 1e6: the explicit integrator's steps collapse; the run stops within seconds, not hours."""
    doc = tomllib.loads(builtin_path("free_motion").read_text())
    doc["gains"]["K_m"] = doc["gains"]["K_s"] = 2e8
    sc = parse_scenario(doc)
    t0 = time.monotonic()
    with pytest.raises(SimulationError, match=r"stiff: its fastest mode is [0-9.e+]+ 1/s") as info:
        simulate(sc, "proposed")
    assert time.monotonic() - t0 < 60
    assert "simulation.max_steps = 1000000" in str(info.value)
    r = info.value.result
    assert r.meta["status"] == "failed" and r.t.size >= 1
    assert info.value.time == pytest.approx(r.meta["failure"]["time_s"])


# -- the end point is always recorded ----------------------------------------------------------------
@settings(max_examples=1000, deadline=None)
@given(st.floats(min_value=0.01, max_value=10.0, allow_nan=False))
def test_output_times_end_at_the_duration(T):
    t = output_times(T, 0.01)
    assert t[0] == 0.0 and t[-1] == T
    assert t.size == record_times(T, 0.01)
    gaps = np.diff(t)
    assert np.all(gaps > 0.0) and np.all(gaps <= 0.01 * (1 + 1e-9))
    assert np.allclose(gaps[:-1], 0.01, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("duration", [0.7, 0.69, 0.13])
def test_continuous_runs_end_at_the_duration(free_motion, duration):
    r = simulate(free_motion, "proposed", duration=duration)
    assert r.t[-1] == duration
    assert r.t.size == round(duration / 0.01) + 1


def test_sampled_runs_record_the_last_sample(tmp_path):
    """Recorded every 5 ms, a 13 ms run still ends with its sample at 13 ms (NumPy and compiled)."""
    from teleadapt.fast import simulate_compiled

    doc = tomllib.loads(builtin_path("rehab_experiment").read_text())
    doc["duration"] = 0.013
    sc = parse_scenario(doc)
    assert sc.simulation.output_dt == pytest.approx(0.005)
    r = simulate(sc, "proposed")
    np.testing.assert_allclose(r.t, [0.0, 0.005, 0.010, 0.013], rtol=0, atol=1e-15)
    c = simulate_compiled(sc, "proposed")
    np.testing.assert_array_equal(c.t, r.t)
    np.testing.assert_allclose(c["x_s"], r["x_s"], rtol=0, atol=1e-10)


def test_a_compiled_run_that_diverges_keeps_its_samples(tmp_path):
    from teleadapt.fast import simulate_compiled

    doc = tomllib.loads(builtin_path("free_motion").read_text())
    doc["duration"] = 0.5
    _diverging(doc)
    sc = parse_scenario(doc)
    with pytest.raises(SimulationError) as numpy_run:
        simulate(sc, "proposed")
    with pytest.raises(SimulationError) as compiled_run:
        simulate_compiled(sc, "proposed")
    a, b = numpy_run.value, compiled_run.value
    assert a.time == pytest.approx(b.time) == pytest.approx(0.003)
    np.testing.assert_array_equal(a.result.t, b.result.t)
    np.testing.assert_allclose(a.result["x_m"], b.result["x_m"], rtol=0, atol=1e-10)
    assert b.result.meta["status"] == "failed"


def test_reproduce_help_lists_every_builtin_scenario():
    from teleadapt.scenarios.catalog import BUILTIN_SCENARIOS

    proc = _run("reproduce", "--help")
    assert proc.returncode == 0
    text = " ".join(proc.stdout.split())
    for name in BUILTIN_SCENARIOS:
        assert name in text, name


def test_a_scenario_that_is_a_folder_is_one_line(tmp_path):
    proc = _run("reproduce", "--out", str(tmp_path / "out"), "--scenario", str(tmp_path))
    assert proc.returncode == 2
    assert proc.stderr == f"teleadapt reproduce: {tmp_path} is a folder, not a scenario file\n"


def test_a_duration_that_is_not_whole_samples_is_refused_before_running(tmp_path):
    proc = _run("reproduce", "--out", str(tmp_path / "out"), "--scenario", "rehab_experiment", "--duration", "0.0105")
    assert proc.returncode == 2
    assert "--duration: must be a whole number of samples" in proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("value", ["inf", "nan", "-1", "0"])
def test_a_duration_that_is_not_a_finite_positive_number_is_one_line(tmp_path, value):
    proc = _run("reproduce", "--out", str(tmp_path / "out"), "--scenario", "free_motion", "--duration", value)
    assert proc.returncode == 2
    assert proc.stderr == f"teleadapt reproduce: --duration must be a finite number > 0 s, got {float(value)!r}\n"


# -- a run whose numbers blow up, and figures that cannot be drawn ---------------------------------------
def _blown_up_run(sc, controller, **kw):
    """What a diverging MuJoCo run hands back: a SimulationError whose trajectory, 50 ms of the real run with
    every signal scaled up geometrically, reaches 1e285 (finite)."""
    from teleadapt.sim.result import Result

    r = simulate(sc, controller, duration=0.05)
    grow = np.geomspace(1.0, 1e285, r.t.size)[:, None]
    r = Result(r.t, {k: v * grow for k, v in r.signals.items()}, {**r.meta, "status": "failed"})
    raise SimulationError(f"{sc.name}/{controller}: t = 0.05 s: the state became non-finite", time=0.05, result=r)


def _reproduce_in_process(out, scenario, monkeypatch, simulate_as):
    from teleadapt.cli import main
    from teleadapt.sim import run

    monkeypatch.setattr(run, "simulate", simulate_as)
    return main(["reproduce", "--quiet", "--out", str(out), "--scenario", str(scenario)])


def test_a_run_that_blows_up_to_1e285_is_kept_with_its_figures(tmp_path, scenarios, monkeypatch, capsys):
    out = tmp_path / "out"
    assert _reproduce_in_process(out, scenarios["good"], monkeypatch, _blown_up_run) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and "could not be drawn" not in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"good/proposed", "good/baseline"}
    assert metrics["good/proposed"]["status"] == "failed" and metrics["good/proposed"]["samples"] == 6
    assert metrics["good/proposed"]["max_position_error"] > 1e280
    assert json.loads((out / MANIFEST).read_text())["status"] == "failed"
    for name in ("good_proposed_position.png", "good_proposed_estimates.png", "good_comparison.png"):
        assert (out / name).stat().st_size > 0, name


def test_a_figure_that_cannot_be_drawn_keeps_the_metrics_and_marker(tmp_path, scenarios, monkeypatch, capsys):
    from teleadapt.analysis import plots

    def broken(r):
        raise OverflowError("cannot convert float infinity to integer")

    monkeypatch.setattr(plots, "estimates_figure", broken)
    out = tmp_path / "out"
    assert _reproduce_in_process(out, scenarios["good"], monkeypatch, simulate) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "figure good_proposed_estimates.png could not be drawn (OverflowError: cannot convert" in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["good/proposed"]["status"] == "ok" and metrics["good/proposed"]["rms_position_error"] > 0
    assert metrics["good/proposed"]["figures_not_written"] == {
        "good_proposed_estimates.png": "OverflowError: cannot convert float infinity to integer"
    }
    manifest = json.loads((out / MANIFEST).read_text())
    assert manifest["status"] == "failed" and "good_proposed_position.png" in manifest["files"]
    assert not (out / "good_proposed_estimates.png").exists() and not list(out.glob(".*partial*"))


def test_a_folder_left_by_a_kill_during_the_first_marker_write_is_recognised(tmp_path, scenarios):
    """SIGKILL between writing the marker's temporary file and renaming it: the folder holds only the lock and
    that temporary, and the next reproduce into it takes it as its own (it was refused as foreign)."""
    out = tmp_path / "out"
    kill_in_first_write = (
        "import os, signal, sys\n"
        "from pathlib import Path\n"
        "from teleadapt.reproduce import MANIFEST, ResultsFolder\n"
        "real = os.replace\n"
        "def replace(src, dst):\n"
        "    if Path(dst).name == MANIFEST:\n"
        "        os.kill(os.getpid(), signal.SIGKILL)\n"
        "    real(src, dst)\n"
        "os.replace = replace\n"
        "ResultsFolder.open(Path(sys.argv[1]))\n"
    )
    killed = subprocess.run([sys.executable, "-c", kill_in_first_write, str(out)], capture_output=True, timeout=120)
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    left = sorted(p.name for p in out.iterdir())
    assert LOCK in left and len(left) == 2 and ".partial" in left[0] and MANIFEST not in left, left
    proc = _run("reproduce", "--quiet", "--out", str(out), "--scenario", str(scenarios["good"]))
    assert proc.returncode == 0, proc.stderr
    assert json.loads((out / MANIFEST).read_text())["status"] == "complete"
    assert not list(out.glob(".*partial*"))
