"""``teleadapt sweep`` refuses what it cannot do before any run, in one line with exit status 2.

Duplicate controllers, scheduler addresses that are not addresses, output folders that cannot be written,
durations that are not whole samples, sweeps that cannot finish, and a damaged results.parquet on rerun.
"""

import os
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from teleadapt.scenarios.catalog import builtin_path
from teleadapt.sweep.cli import main
from teleadapt.sweep.spec import SweepError, base_document, make_plan

QUICK = ["--vary", "gains.alpha=list(0.2,0.3)", "--duration", "0.05", "--quiet"]


def _refused(capsys, args) -> str:
    assert main(["sweep", *args]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("teleadapt sweep: ") and "Traceback" not in err, err
    return lines[0]


def _run(*args):
    return subprocess.run([sys.executable, "-m", "teleadapt.cli", *args], capture_output=True, text=True, timeout=300)


# -- duplicate controllers ------------------------------------------------------------------------------
@pytest.mark.parametrize("given", [["proposed", "proposed"], ["proposed,baseline", "proposed"]])
def test_duplicate_controllers_are_refused(tmp_path, capsys, given):
    line = _refused(capsys, ["free_motion", *QUICK, "--out", str(tmp_path / "o"), "--controllers", *given])
    assert line == "teleadapt sweep: --controllers: 'proposed' is given twice; list each controller once"
    assert not (tmp_path / "o").exists()


def test_duplicate_controllers_in_the_scenario_file(tmp_path, capsys):
    text = builtin_path("free_motion").read_text(encoding="utf-8")
    path = tmp_path / "twice.toml"
    path.write_text(text.replace('controllers = ["proposed", "baseline"]', 'controllers = ["proposed", "proposed"]'))
    assert 'controllers = ["proposed", "proposed"]' in path.read_text()
    line = _refused(capsys, [str(path), *QUICK, "--out", str(tmp_path / "o")])
    assert line == (
        "teleadapt sweep: the scenario is invalid: controllers[1]: 'proposed' is listed twice "
        "(also controllers[0]); list each controller once"
    )


# -- what the batch engine cannot run ---------------------------------------------------------------------
@pytest.mark.parametrize(
    "scenario, because, instead",
    [
        (
            "delay_free_motion",
            "delay_free_motion cannot be swept: its [channel] delays, jitters or drops messages (delay_ms = 200, "
            "delay_ms_slave_to_master = 200), and the batch engine has the one-sample channel only",
            "teleadapt reproduce --scenario delay_free_motion",
        ),
        (
            "make_break_contact",
            "make_break_contact cannot be swept: it runs on the MuJoCo plant (plant.kind = 'mujoco'), and the "
            "batch engine integrates the analytic plant",
            'plant = "analytic"',
        ),
    ],
    ids=["channel", "mujoco"],
)
def test_a_scenario_the_batch_cannot_run_is_refused_before_anything_starts(
    tmp_path, capsys, scenario, because, instead
):
    start = time.monotonic()
    line = _refused(capsys, [scenario, *QUICK, "--out", str(tmp_path / "o")])
    assert line.startswith(f"teleadapt sweep: {because}; "), line
    assert instead in line
    assert time.monotonic() - start < 10  # no cluster was started
    assert not (tmp_path / "o").exists()


def test_a_varied_channel_the_batch_cannot_run_is_refused_naming_the_run(tmp_path, capsys):
    path = tmp_path / "ideal_channel.toml"
    path.write_text(builtin_path("rehab_experiment").read_text(encoding="utf-8") + "\n[channel]\ndelay_ms = 0.0\n")
    args = [str(path), "--vary", "channel.delay_ms=list(0,20)", "--duration", "0.05", "--quiet"]
    line = _refused(capsys, [*args, "--out", str(tmp_path / "o")])
    assert line.startswith(
        "teleadapt sweep: run 1 (channel.delay_ms = 20) cannot be swept: its [channel] delays, jitters or drops "
        "messages (delay_ms = 20, delay_ms_slave_to_master = 20), and the batch engine has the one-sample channel "
        f"only; run it with teleadapt reproduce --scenario on a copy of {path} with these values"
    ), line
    assert not (tmp_path / "o").exists()


# -- the scheduler address --------------------------------------------------------------------------------
FORM = "expected SCHEME://HOST:PORT such as tcp://10.0.0.5:8786, with SCHEME one of tcp, tls, ws, wss, ucx, inproc"


@pytest.mark.parametrize(
    "address, message",
    [
        ("foo://127.0.0.1:8786", f"--scheduler 'foo://127.0.0.1:8786': unknown scheme 'foo'; {FORM}"),
        ("tcp://127.0.0.1", f"--scheduler 'tcp://127.0.0.1': no port; {FORM}"),
        ("", f"--scheduler: empty address; {FORM}"),
        (
            "tcp://:8786",
            f"--scheduler 'tcp://:8786': '' is not a host name or IP address (an IPv6 address goes in "
            f"brackets, [::1]); {FORM}",
        ),
        (
            "tcp://host:99999",
            "--scheduler 'tcp://host:99999': the port must be an integer from 1 to 65535, got '99999'",
        ),
        (
            "tcp://host:8786/path",
            "--scheduler 'tcp://host:8786/path': the port must be an integer from 1 to 65535, got '8786/path'",
        ),
    ],
)
def test_malformed_scheduler_is_refused_at_once(tmp_path, capsys, address, message):
    start = time.monotonic()
    line = _refused(capsys, ["free_motion", *QUICK, "--out", str(tmp_path / "o"), "--scheduler", address])
    assert time.monotonic() - start < 0.5
    assert line == f"teleadapt sweep: {message}"
    assert not (tmp_path / "o").exists()


def test_scheduler_address_forms():
    from teleadapt.sweep.spec import check_scheduler_address

    for good in (
        "tcp://127.0.0.1:8786",
        "127.0.0.1:8786",
        "tls://sched.example.org:8786",
        "ws://[::1]:8786",
        "inproc://10.0.0.1/1234/1",
    ):
        assert check_scheduler_address(good) == good
    for bad in ("tcp://::1:8786", "ucx://host", "inproc://", "   "):
        with pytest.raises(SweepError, match="--scheduler"):
            check_scheduler_address(bad)


@pytest.mark.parametrize("address", ["foo://127.0.0.1:8786", "tls://127.0.0.1:1"])
def test_a_scheduler_that_cannot_be_used_leaves_no_traceback(tmp_path, address):
    """A wrong scheme used to take 11 s and print ``Exception ignored in: <function Client.__del__`` after the
    error; tls:// without a TLS configuration is a well-formed address that fails in the Client itself."""
    start = time.monotonic()
    proc = _run("sweep", "free_motion", *QUICK, "--out", str(tmp_path / "o"), "--scheduler", address)
    assert time.monotonic() - start < 8
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and "__del__" not in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not (tmp_path / "o").exists()


# -- the output folder ------------------------------------------------------------------------------------
@pytest.mark.parametrize("where", ["/proc/teleadapt-sweep-test", "/sys/teleadapt-sweep-test"])
def test_an_output_folder_that_cannot_be_written(capsys, where):
    if not Path(where).parent.is_dir():
        pytest.skip(f"no {Path(where).parent} here")
    line = _refused(capsys, ["free_motion", *QUICK, "--out", where])
    assert line.startswith(f"teleadapt sweep: --out {where}: cannot write in {Path(where).parent} (")
    assert line.endswith("); choose another --out") and "rerun" not in line
    assert not Path(where).exists()


def test_an_output_folder_under_a_file(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    line = _refused(capsys, ["free_motion", *QUICK, "--out", str(tmp_path / "file" / "sweep")])
    assert (
        line == f"teleadapt sweep: --out {tmp_path / 'file' / 'sweep'}: {tmp_path / 'file'} is not a folder; "
        "choose another --out"
    )


# -- durations ---------------------------------------------------------------------------------------
def test_a_duration_that_is_not_whole_samples_is_refused_at_validation(tmp_path, capsys):
    line = _refused(
        capsys,
        [
            "rehab_experiment",
            "--vary",
            "gains.alpha=list(0.2)",
            "--duration",
            "0.0105",
            "--out",
            str(tmp_path / "o"),
            "--quiet",
        ],
    )
    assert line == (
        "teleadapt sweep: --duration: must be a whole number of samples timing.dt = 0.001 s of "
        "rehab_experiment, got 0.0105 s (10.5 samples; e.g. 0.01 s)"
    )
    # a continuous-time scenario runs with 1 ms samples in a sweep, whatever its (unused) timing.dt
    text = builtin_path("free_motion").read_text(encoding="utf-8").replace("duration = 60.0", "duration = 0.0505", 1)
    path = tmp_path / "half_ms.toml"
    path.write_text(text + "\n[timing]\ndt = 0.0005\n")
    assert tomllib.loads(path.read_text())["duration"] == 0.0505
    line = _refused(capsys, [str(path), "--vary", "gains.alpha=list(0.2)", "--out", str(tmp_path / "o"), "--quiet"])
    assert line == (
        "teleadapt sweep: the scenario is invalid: duration: a sweep runs a continuous-time scenario "
        "with 0.001 s samples, so the duration must be a whole number of them, got 0.0505 s"
    )
    assert not (tmp_path / "o").exists()


def test_a_sweep_that_cannot_finish_is_refused_with_the_numbers(tmp_path, capsys):
    line = _refused(
        capsys,
        [
            "free_motion",
            "--vary",
            "gains.alpha=list(0.2,0.3)",
            "--duration",
            "1e9",
            "--out",
            str(tmp_path / "o"),
            "--quiet",
        ],
    )
    assert line.startswith(
        "teleadapt sweep: this sweep is 2 run(s) x 2 controller(s) of 1e+09 s at 0.001 s samples: "
        "4,000,000,000,000 closed-loop steps, at least "
    )
    assert line.endswith(
        " h of compute, over the limit of --max-hours 24; shorten the duration, make fewer runs, or raise --max-hours"
    )
    # the limit is the user's: ten 1e4 s runs are 2e8 steps, more than a second of compute
    line = _refused(
        capsys,
        [
            "free_motion",
            "--vary",
            "gains.alpha=grid(0.2,0.3,10)",
            "--duration",
            "1e4",
            "--max-hours",
            "0.0001",
            "--out",
            str(tmp_path / "o"),
            "--quiet",
        ],
    )
    assert "200,000,000 closed-loop steps" in line and "over the limit of --max-hours 0.0001" in line
    line = _refused(capsys, ["free_motion", *QUICK, "--max-hours", "0", "--out", str(tmp_path / "o")])
    assert line == "teleadapt sweep: --max-hours must be a finite number > 0, got 0.0"
    assert not (tmp_path / "o").exists()


def test_the_cost_of_a_varied_duration():
    from teleadapt.scenarios.schema import parse_scenario
    from teleadapt.sweep.cli import _check_cost

    base = base_document(builtin_path("free_motion").read_text(encoding="utf-8"))
    plan = make_plan(["duration=list(1,2,3)"], base, runs=2)
    what = _check_cost(parse_scenario(base), plan, ("proposed", "baseline"), 24.0)
    assert what.startswith("6 run(s) x 2 controller(s) of 1 to 3 s at 0.001 s samples: 24,000 closed-loop steps")


# -- a damaged results.parquet on rerun -----------------------------------------------------------------
def _same(a, b) -> bool:
    """Equal tables, NaN (a run that never settled) equal to NaN."""
    if a.column_names != b.column_names:
        return False
    return all(
        np.array_equal(
            np.asarray(a.column(c).to_pylist()),
            np.asarray(b.column(c).to_pylist()),
            equal_nan=a.column(c).type != "string",
        )
        for c in a.column_names
    )


def test_a_corrupt_results_file_is_rebuilt_from_intact_parts(tmp_path, capsys):
    out = tmp_path / "sweep"
    args = ["free_motion", *QUICK, "--controllers", "proposed", "--out", str(out)]
    assert main(["sweep", *args]) == 0
    capsys.readouterr()
    results = out / "results.parquet"
    good = pq.read_table(results)
    results.write_bytes(b"PAR1 not a parquet file")
    assert main(["sweep", *args]) == 0
    captured = capsys.readouterr()
    assert captured.err.strip() == (
        f"teleadapt sweep: {results} is corrupt (unreadable: Parquet magic bytes not found "
        "in footer. Either the file is corrupted or this is not a parquet file.); "
        f"rebuilding it from {out / 'parts'}"
    )
    assert _same(pq.read_table(results), good) and f"{results} (2 rows)" in captured.out

    pq.write_table(good.slice(0, 1), results)  # readable, but not this sweep's rows
    assert main(["sweep", *args]) == 0
    assert "its 1 rows are not the 2 (run, controller) rows of this sweep" in capsys.readouterr().err
    assert _same(pq.read_table(results), good)

    results.write_bytes(b"PAR1 not a parquet file")
    os.remove(out / "parts" / "part-00000.parquet")
    line = _refused(capsys, args)
    assert line == (
        f"teleadapt sweep: {results} is corrupt (unreadable: Parquet magic bytes not found in footer. "
        f"Either the file is corrupted or this is not a parquet file.) and the parts in {out / 'parts'} "
        "are incomplete; pass --overwrite to discard this sweep and compute it again"
    )
    assert main(["sweep", *args, "--overwrite"]) == 0
    table = pq.read_table(results)
    assert table.column("run_id").to_pylist() == [0, 1]
    assert np.allclose(table.column("rms_position_error").to_pylist(), good.column("rms_position_error").to_pylist())
