"""``teleadapt sweep``: specs, the output folder, bad input, and an interrupted sweep resumed for real."""

import hashlib
import json
import math
import os
import signal
import socket
import subprocess
import sys
import time
import tomllib

import numpy as np
import pyarrow.parquet as pq
import pytest

from teleadapt.scenarios.catalog import builtin_path
from teleadapt.sweep.cli import main
from teleadapt.sweep.evaluate import METRICS, evaluate
from teleadapt.sweep.runner import TEST_DELAY_ENV, evaluate_chunk
from teleadapt.sweep.spec import (
    SweepError,
    base_document,
    check_runs,
    make_plan,
    parse_vary,
)
from teleadapt.sweep.store import Store, chunk_ranges, identity_of


@pytest.fixture(scope="module")
def text():
    return builtin_path("free_motion").read_text(encoding="utf-8")


@pytest.fixture(scope="module")
def doc(text):
    return tomllib.loads(text)


# -- specs ---------------------------------------------------------------------------------------
def test_spec_forms_and_layout(doc):
    plan = make_plan(
        [
            "gains.alpha=uniform(0.1,0.5)",
            "both.theta_hat_k0[1]=grid(0.8,1.2,3)",
            "master.parameters.m1=list(4,5)",
            "gains.K_m=loguniform(100,400)",
            "slave.parameters.m2=normal(2.3,0.1)",
        ],
        doc,
        runs=4,
        seed=7,
    )
    assert plan.n_runs == 3 * 2 * 4 and plan.values.shape == (24, 5)
    alpha, k0, m1, K_m, _ = plan.values.T
    assert np.all((0.1 <= alpha) & (alpha < 0.5)) and np.all((100 <= K_m) & (K_m < 400))
    # grid point i // runs, the last grid/list spec varying fastest
    assert np.allclose(k0[::4], [0.8, 0.8, 1.0, 1.0, 1.2, 1.2]) and list(m1[::4]) == [4, 5] * 3
    assert np.all(k0.reshape(6, 4) == k0.reshape(6, 4)[:, :1])
    run = plan.document(doc, 5)
    assert run["master"]["theta_hat_k0"][1] == run["slave"]["theta_hat_k0"][1] == k0[5]
    assert run["gains"]["alpha"] == alpha[5] and run["master"]["parameters"]["m1"] == m1[5]
    assert doc["gains"]["alpha"] == 0.25  # the base document is untouched
    # deterministic in the seed
    again = make_plan(
        [
            "gains.alpha=uniform(0.1,0.5)",
            "both.theta_hat_k0[1]=grid(0.8,1.2,3)",
            "master.parameters.m1=list(4,5)",
            "gains.K_m=loguniform(100,400)",
            "slave.parameters.m2=normal(2.3,0.1)",
        ],
        doc,
        runs=4,
        seed=7,
    )
    assert np.array_equal(plan.values, again.values)
    other = make_plan(["gains.alpha=uniform(0.1,0.5)"], doc, runs=4, seed=8)
    assert not np.array_equal(plan.values[:4, 0], other.values[:, 0])


def test_default_runs(doc):
    assert make_plan(["gains.alpha=grid(0.1,0.5,5)", "duration=list(1,2)"], doc).n_runs == 10
    assert make_plan(["gains.alpha=uniform(0.1,0.5)"], doc).n_runs == 100
    assert np.allclose(make_plan(["gains.alpha=grid(0.1,0.5,5)"], doc).values[:, 0], [0.1, 0.2, 0.3, 0.4, 0.5])


def test_unknown_name_suggests_close_matches(doc):
    with pytest.raises(SweepError, match=r"gains\.alpa.*not in the scenario.*did you mean gains\.alpha"):
        parse_vary("gains.alpa=uniform(0.1,0.5)", doc)
    with pytest.raises(SweepError, match=r"master\.parameters\.m1"):
        parse_vary("m1=uniform(1,2)", doc)
    with pytest.raises(SweepError, match=r"master\.theta_hat_k0\[5\].*did you mean master\.theta_hat_k0\[1\]"):
        parse_vary("both.theta_hat_k0[5]=uniform(1,2)", doc)
    with pytest.raises(SweepError, match=r"is a list; vary one entry, e\.g\. master\.theta_hat_k0\[0\]"):
        parse_vary("master.theta_hat_k0=uniform(1,2)", doc)
    with pytest.raises(SweepError, match="not a number"):
        parse_vary("robot=list(1)", doc)


@pytest.mark.parametrize(
    "spec, match",
    [
        ("uniform(1,1)", "a < b"),
        ("uniform(2,1)", "a < b"),
        ("grid(1,2,0)", "n >= 2"),
        ("grid(1,1,3)", "a != b"),
        ("grid(1,2,2.5)", "integer n"),
        ("list()", "at least one value"),
        ("loguniform(0,1)", "0 < a < b"),
        ("normal(1,0)", "sigma > 0"),
        ("normal(1,-1)", "sigma > 0"),
        ("uniform(1)", "uniform\\(a,b\\)"),
        ("unifrm(1,2)", "malformed"),
        ("uniform(1,x)", "must be numbers"),
        ("uniform(1,inf)", "finite"),
        ("uniform[1,2]", "malformed"),
    ],
)
def test_bad_specs(doc, spec, match):
    with pytest.raises(SweepError, match=match) as info:
        parse_vary(f"gains.alpha={spec}", doc)
    assert "gains.alpha" in str(info.value)


def test_other_bad_input(doc):
    with pytest.raises(SweepError, match="NAME=SPEC"):
        parse_vary("gains.alpha", doc)
    with pytest.raises(SweepError, match="--runs must be an integer >= 1"):
        make_plan(["gains.alpha=uniform(0.1,0.5)"], doc, runs=0)
    with pytest.raises(SweepError, match="both set master.theta_hat_k0"):
        make_plan(["both.theta_hat_k0[0]=list(1)", "master.theta_hat_k0[0]=list(2)"], doc)
    with pytest.raises(SweepError, match="at least one --vary"):
        make_plan([], doc)


def test_every_run_is_validated(text, doc):
    base = base_document(text, duration=0.05)
    plan = make_plan(["master.parameters.m1=normal(1,2)"], base, runs=50, seed=0)
    bad = int(np.argmax(plan.values[:, 0] <= 0))
    with pytest.raises(SweepError, match=rf"run {bad} \(master.parameters.m1 = .*master.parameters.m1: must be > 0"):
        check_runs(plan, base)
    with pytest.raises(SweepError, match="--duration"):
        base_document(text, duration=-1.0)
    with pytest.raises(SweepError, match=r"--controllers.*controllers\[0\]"):
        base_document(text, controllers=["nope"])


# -- evaluation ----------------------------------------------------------------------------------
def test_evaluate_schema_and_divergence(text):
    from teleadapt.scenarios.schema import parse_scenario

    base = base_document(text, duration=0.05)
    plan = make_plan(["gains.alpha=list(0.2,0.3)"], base)
    rows = evaluate_chunk(base, plan.varies, [0, 1], plan.values, ("proposed", "baseline"))
    assert [(r["run_id"], r["controller"]) for r in rows] == [
        (0, "proposed"),
        (0, "baseline"),
        (1, "proposed"),
        (1, "baseline"),
    ]
    assert [r["gains.alpha"] for r in rows] == [0.2, 0.2, 0.3, 0.3]
    assert all(set(r) == {"run_id", "controller", "gains.alpha", *METRICS} for r in rows)
    assert all(r["diverged"] == 0.0 and math.isnan(r["settling_time_s"]) and r["rms_position_error"] > 0 for r in rows)

    wild = base_document(text, duration=0.5)
    wild["gains"] = {**wild["gains"], "K_m": 2e9, "K_s": 2e9}  # the sampled loop cannot hold these
    tame, out = evaluate([parse_scenario(base_document(text, duration=0.5)), parse_scenario(wild)], "proposed")
    assert tuple(out) == METRICS and out["diverged"] == 1.0 and tame["diverged"] == 0.0
    assert all(math.isnan(out[k]) for k in METRICS if k != "diverged")


# -- the output folder ---------------------------------------------------------------------------
def _store(root, text, seed=0, names=("gains.alpha",)):
    ident = identity_of(text, [(n, "uniform(0.1,0.5)") for n in names], 4, seed, ["proposed", "baseline"], 0.05)
    return Store(root, ident, names, METRICS, ("proposed", "baseline"))


def _rows(runs):
    return [
        {"run_id": r, "controller": c, "gains.alpha": 0.1 * r, **dict.fromkeys(METRICS, 0.5)}
        for r in runs
        for c in ("proposed", "baseline")
    ]


def test_store_parts_resume_and_finish(tmp_path, text):
    root = tmp_path / "sweep"
    store = _store(root, text)
    assert store.check() == "new" and not root.exists()
    chunks = chunk_ranges(5, 2)
    assert chunks == [range(2), range(2, 4), range(4, 5)]
    store.create({"chunk_size": 2})
    store.write_part(1, _rows(chunks[1]))
    assert not (root / "results.parquet").exists()
    again = _store(root, text)
    assert again.check() == "resume" and again.chunk_size(8) == 2
    assert again.finished_chunks(chunks) == {1}
    for k in (0, 2):
        again.write_part(k, _rows(chunks[k]))
    again.finish(len(chunks), {"chunk_size": 2})
    table = pq.read_table(root / "results.parquet")
    assert table.column_names == ["run_id", "controller", "gains.alpha", *METRICS]
    assert table.column("run_id").to_pylist() == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]
    assert _store(root, text).check() == "complete"


def test_store_part_is_atomic(tmp_path, text, monkeypatch):
    store = _store(tmp_path / "sweep", text)
    store.create({"chunk_size": 2})

    def broken(table, fh):  # the process dies half-way through writing a part
        fh.write(b"PAR1 half a file")
        raise KeyboardInterrupt

    monkeypatch.setattr(pq, "write_table", broken)
    with pytest.raises(KeyboardInterrupt):
        store.write_part(0, _rows(range(2)))
    assert not store.part_path(0).exists()
    assert store.finished_chunks(chunk_ranges(4, 2)) == set()
    monkeypatch.undo()
    store.create({"chunk_size": 2})  # a restart clears the debris
    assert list((tmp_path / "sweep" / "parts").iterdir()) == []


def test_store_refuses_another_sweep(tmp_path, text):
    root = tmp_path / "sweep"
    _store(root, text).create({"chunk_size": 2})
    with pytest.raises(SweepError, match=r"holds another sweep \(it differs in seed\).*--overwrite"):
        _store(root, text, seed=1).check()
    assert _store(root, text, seed=1).check(overwrite=True) == "new"
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(SweepError, match="holds files but no sweep"):
        _store(tmp_path / "other", text).check()


# -- the command line ----------------------------------------------------------------------------
def test_cli_bad_input_leaves_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["sweep", "free_motion", "--out", str(out), "--duration", "0.05", "--quiet"]
    assert main(args + ["--vary", "gains.alpa=uniform(0.1,0.5)"]) == 2
    assert "teleadapt sweep: --vary 'gains.alpa'" in capsys.readouterr().err
    assert main(args + ["--vary", "gains.alpha=uniform(0.5,0.5)"]) == 2
    assert "empty or degenerate range" in capsys.readouterr().err
    assert not out.exists()


def test_unreachable_scheduler_fails_fast(tmp_path, capsys):
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "out"
    start = time.monotonic()
    rc = main(
        [
            "sweep",
            "free_motion",
            "--vary",
            "gains.alpha=uniform(0.1,0.5)",
            "--runs",
            "2",
            "--duration",
            "0.05",
            "--out",
            str(out),
            "--scheduler",
            f"tcp://127.0.0.1:{port}",
            "--quiet",
        ]
    )
    assert rc == 2 and time.monotonic() - start < 15
    assert f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port} within 5 s" in capsys.readouterr().err
    assert not out.exists()


def _digest(path):
    st = path.stat()
    return st.st_ino, st.st_mtime_ns, hashlib.sha256(path.read_bytes()).hexdigest()


def test_killed_sweep_resumes_without_recomputing(tmp_path):
    """A real sweep on the embedded cluster, SIGKILLed with its workers midway, then rerun."""
    out = tmp_path / "sweep"
    cmd = [
        sys.executable,
        "-m",
        "teleadapt.sweep.cli",
        "sweep",
        "free_motion",
        "--vary",
        "gains.alpha=uniform(0.1,0.5)",
        "--vary",
        "both.theta_hat_k0[0]=list(0.9,1.1)",
        "--runs",
        "6",
        "--seed",
        "3",
        "--duration",
        "0.05",
        "--chunk-size",
        "2",
        "--out",
        str(out),
        "--quiet",
    ]
    parts = out / "parts"
    env = {**os.environ, TEST_DELAY_ENV: "1.5"}  # every chunk takes >= 1.5 s: 6 chunks, 2 workers
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not (parts.is_dir() and list(parts.glob("part-*.parquet"))):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no part appeared"
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the client and its worker processes
        proc.communicate()
    before = {p.name: _digest(p) for p in parts.glob("part-*.parquet")}
    assert 1 <= len(before) < 6
    assert not (out / "results.parquet").exists()

    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    assert f"{2 * len(before)} of 12 runs already done" in done.stderr
    assert {p.name: _digest(p) for p in parts.glob("part-*.parquet") if p.name in before} == before
    assert len(list(parts.glob("part-*.parquet"))) == 6
    table = pq.read_table(out / "results.parquet")
    assert table.column_names == ["run_id", "controller", "gains.alpha", "both.theta_hat_k0[0]", *METRICS]
    pairs = list(zip(table.column("run_id").to_pylist(), table.column("controller").to_pylist(), strict=True))
    assert sorted(pairs) == sorted((r, c) for r in range(12) for c in ("proposed", "baseline"))
    assert all(not math.isnan(v) for v in table.column("rms_position_error").to_pylist())
    assert set(table.column("both.theta_hat_k0[0]").to_pylist()) == {0.9, 1.1}
    assert "## proposed" in done.stdout and (out / "summary.png").stat().st_size > 0

    again = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)  # complete: only the summary
    assert again.returncode == 0 and "already complete" in again.stdout


@pytest.fixture(scope="module")
def scheduler():
    """An existing Dask cluster (one worker thread in this process)."""
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        yield cluster.scheduler_address


def test_existing_scheduler_and_a_failing_run(tmp_path, scheduler, capsys, monkeypatch):
    args = [
        "sweep",
        "free_motion",
        "--vary",
        "gains.alpha=list(0.2,0.3,0.4)",
        "--duration",
        "0.05",
        "--controllers",
        "proposed",
        "--chunk-size",
        "2",
        "--scheduler",
        scheduler,
        "--quiet",
    ]
    assert main(args + ["--out", str(tmp_path / "ok")]) == 0
    table = pq.read_table(tmp_path / "ok" / "results.parquet")
    assert table.column("gains.alpha").to_pylist() == [0.2, 0.3, 0.4]
    assert set(table.column("controller").to_pylist()) == {"proposed"}
    capsys.readouterr()

    from teleadapt.sweep import runner

    def broken(scenarios, controller):
        raise RuntimeError("engine exploded")

    monkeypatch.setattr(runner, "evaluate", broken)
    assert main(args + ["--out", str(tmp_path / "bad")]) == 1
    assert "engine exploded" in capsys.readouterr().err
    assert not (tmp_path / "bad" / "results.parquet").exists()


def test_a_thousand_run_sweep_completes_on_the_embedded_cluster(tmp_path, capsys):
    """1,000 Monte Carlo runs x 2 controllers through the compiled batch engine and two worker processes."""
    from teleadapt.cli import main

    out = tmp_path / "big"
    code = main(
        [
            "sweep",
            "free_motion",
            "--vary",
            "both.theta_hat_k0[0]=uniform(0.9,1.1)",
            "--vary",
            "gains.alpha=uniform(0.2,0.3)",
            "--runs",
            "1000",
            "--duration",
            "0.05",
            "--chunk-size",
            "100",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0, capsys.readouterr().err
    table = pq.read_table(out / "results.parquet")
    assert table.num_rows == 2000
    assert sorted(set(table.column("run_id").to_pylist())) == list(range(1000))
    assert sum(table.column("diverged").to_pylist()) == 0
    rms = np.array(table.column("rms_position_error").to_pylist())
    assert np.all(rms > 0) and np.unique(rms).size > 1900  # every run really computed with its own values
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"


def test_a_killed_scheduler_is_one_line_and_keeps_the_finished_runs(tmp_path):
    """A real external scheduler and worker; the scheduler SIGKILLed after the first part: one line saying so
    (it printed two tracebacks of distributed's first), exit 1, the parts kept."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    scheduler = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1", "--port", str(port)]
        + ["--no-dashboard"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    worker = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1", "--no-dashboard"],
        env={**os.environ, TEST_DELAY_ENV: "2"},  # every chunk takes >= 2 s on the worker
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "teleadapt.cli", "sweep", "free_motion", "--vary", "gains.alpha=grid(0.1,0.5,8)"]
    cmd += ["--duration", "0.05", "--chunk-size", "2", "--scheduler", address, "--out", str(out), "--quiet"]
    try:
        deadline = time.monotonic() + 60
        while True:  # the scheduler is up when it accepts a connection
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.2)
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        parts = out / "parts"
        while not (parts.is_dir() and list(parts.glob("part-*.parquet"))):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline + 60, "no part appeared"
            time.sleep(0.1)
        scheduler.kill()
        _, err = proc.communicate(timeout=120)
    finally:
        for p in (scheduler, worker):
            p.kill()
            p.wait()
    kept = len(list(parts.glob("part-*.parquet")))
    assert proc.returncode == 1, err
    assert "Traceback" not in err, err
    assert err.strip() == (
        f"teleadapt sweep: lost the Dask scheduler at {address}; the {2 * kept} finished runs of 8 are kept in "
        f"{out}; rerun the same command, with a scheduler there, to compute the rest"
    )
    assert 1 <= kept < 4 and not (out / "results.parquet").exists()
