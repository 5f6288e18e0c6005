"""Results to take elsewhere: ``Result.to_pandas``, ``Result.save``/``Result.load`` (csv, parquet, mat) and
``teleadapt reproduce --format``."""

import json
import re

import numpy as np
import pytest

from checks import reproduce_cli
from teleadapt.scenarios.catalog import builtin_path
from teleadapt.scenarios.schema import load_scenario
from teleadapt.sim.result import CSV_SIGNALS, Result, check_mat_name
from teleadapt.sim.run import simulate


@pytest.fixture(scope="module")
def run():
    return simulate(load_scenario(builtin_path("free_motion")), "proposed", duration=0.2)


def _same_numbers(a: Result, b: Result, names):
    assert a.t.dtype == b.t.dtype == np.float64
    assert np.array_equal(a.t, b.t)
    assert sorted(a.signals) == sorted(names)
    for key in names:
        assert a.signals[key].shape == b.signals[key].shape, key
        assert np.array_equal(a.signals[key], b.signals[key], equal_nan=True), key


def test_csv_round_trip_is_exact(run, tmp_path):
    path = run.save(tmp_path / "r.csv")
    back = Result.load(path)
    _same_numbers(back, run, CSV_SIGNALS)
    assert back.meta == {}  # a CSV keeps numbers only


@pytest.mark.parametrize("cut", ["in_a_number", "after_a_comma", "a_short_row"])
def test_a_truncated_csv_is_refused_naming_the_file_and_line(run, tmp_path, cut):
    """Was: loaded without error (the last number cut short), or a bare float or NumPy error naming neither
    the file nor the line."""
    text = run.save(tmp_path / "r.csv").read_text()
    lines = text.splitlines(keepends=True)
    last = lines[-1].rstrip("\n")
    if cut == "in_a_number":  # every field there, the last one cut short: only the missing newline tells
        broken = "".join(lines[:-1]) + last[:-3]
    elif cut == "after_a_comma":
        broken = "".join(lines[:-1]) + last[: last.index(",", len(last) // 2) + 1]
    else:  # a row with fewer fields, then the rest of the file
        broken = "".join(lines[:-2]) + ",".join(lines[-2].split(",")[:5]) + "\n" + lines[-1]
    path = tmp_path / "broken.csv"
    path.write_text(broken)
    row = len(lines) - (1 if cut == "a_short_row" else 0)  # the damaged line, counting from 1
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: line {row}: ") as info:
        Result.load(path)
    assert "truncated" in str(info.value) or "fields" in str(info.value)


def test_csv_is_still_what_to_csv_writes(run, tmp_path):
    run.to_csv(tmp_path / "a.csv")
    run.save(tmp_path / "b.csv")
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


@pytest.mark.parametrize("ext", ["parquet", "mat"])
def test_round_trip_keeps_every_signal_and_meta(run, tmp_path, ext):
    path = run.save(tmp_path / f"r.{ext}")
    assert path.exists() and not list(tmp_path.glob(".*partial*"))
    back = Result.load(path)
    _same_numbers(back, run, list(run.signals))
    assert back.meta == run.meta
    assert back.units == run.units


def test_parquet_metadata_has_units_parameters_and_meta(run, tmp_path):
    import pyarrow.parquet as pq

    table = pq.read_table(run.save(tmp_path / "r.parquet"))
    assert table.column_names == list(run.to_pandas().columns)
    desc = json.loads(table.schema.metadata[b"teleadapt"])
    assert desc["column_units"]["time"] == "s" and desc["column_units"]["x_m_1"] == "m"
    assert desc["parameters"]["theta_hat_md"] == run.meta["theta_md_names"]
    assert desc["meta"]["scenario"] == "free_motion"


def test_mat_layout_is_one_struct_per_run(run, tmp_path):
    import scipy.io

    doc = scipy.io.loadmat(run.save(tmp_path / "r.mat"), simplify_cells=True)
    assert [k for k in doc if not k.startswith("__")] == ["free_motion_proposed"]
    s = doc["free_motion_proposed"]
    assert s["time"].shape == run.t.shape
    assert s["x_m"].shape == run.signals["x_m"].shape == (run.t.size, 2)
    assert s["units"]["x_m"] == "m" and s["units"]["time"] == "s"
    assert s["meta"]["controller"] == "proposed"
    assert list(s["parameters"]["theta_hat_mk"]) == run.meta["theta_k_names"]


def test_pandas_layout_and_attrs(run):
    df = run.to_pandas()
    assert df.columns[0] == "time"
    assert list(df.columns[1:5]) == ["x_m_1", "x_m_2", "x_s_1", "x_s_2"]
    assert "V" in df.columns and "V_1" not in df.columns  # scalars unsuffixed
    csv_names, _ = run.columns()
    assert list(df.columns[: len(csv_names)]) == ["time", *csv_names[1:]]  # the CSV's columns first
    assert len(df.columns) == 1 + sum(v.shape[1] for v in run.signals.values())
    assert np.array_equal(df["time"].to_numpy(), run.t)
    assert np.array_equal(df["theta_hat_md_3"].to_numpy(), run.signals["theta_hat_md"][:, 2])
    assert set(df.attrs["units"]) == set(df.columns)
    assert df.attrs["units"]["time"] == "s" and df.attrs["units"]["xd_m_1"] == "m/s"
    assert df.attrs["parameters"]["theta_hat_sd"] == run.meta["theta_sd_names"]
    assert df.attrs["signals"]["x_m"] == ["x_m_1", "x_m_2"]
    assert df.attrs["meta"] == run.meta
    json.dumps(df.attrs)  # every attr is JSON-serialisable


def test_meta_that_json_cannot_hold_is_converted(run, tmp_path):
    meta = {**run.meta, "gain": np.float64(2.5), "count": np.int64(3), "vec": np.arange(3.0), "pair": (1, 2)}
    r = Result(run.t, run.signals, meta)
    attrs = r.to_pandas().attrs
    assert attrs["meta"]["vec"] == [0.0, 1.0, 2.0] and attrs["meta"]["pair"] == [1, 2]
    json.dumps(attrs)
    for ext in ("parquet", "mat"):
        back = Result.load(r.save(tmp_path / f"m.{ext}"))
        assert back.meta["gain"] == 2.5 and back.meta["count"] == 3
        assert back.meta["vec"] == [0.0, 1.0, 2.0] and back.meta["pair"] == [1, 2]


@pytest.mark.parametrize(
    "name, rule",
    [
        ("a" * 32, "at most 31"),
        ("1run", "must start with a letter"),
        ("_run", "must start with a letter"),
        ("free-motion", "only letters, digits and _"),
    ],
)
def test_matlab_names_are_checked(run, tmp_path, name, rule):
    check_mat_name("a" * 31)
    with pytest.raises(ValueError, match=rule) as info:
        check_mat_name(name)
    assert repr(name) in str(info.value)
    with pytest.raises(ValueError, match=rule):
        run.save(tmp_path / "r.mat", name=name)
    assert not list(tmp_path.iterdir())  # nothing written, no partial left


def test_a_run_named_beyond_matlab_gets_a_short_deterministic_struct_name(run, tmp_path):
    """Was refused: the default run rehab_experiment_frictionless/baseline_nominal is 46 characters."""
    import hashlib

    import scipy.io

    from teleadapt.sim.result import mat_struct_name

    full = "a_very_long_scenario_name_indeed_proposed"
    short = f"a_very_long_scenario_nam_{hashlib.sha256(full.encode()).hexdigest()[:6]}"
    assert mat_struct_name(full) == short and len(short) == 31
    assert mat_struct_name("free_motion_proposed") == "free_motion_proposed"  # short names are kept
    assert mat_struct_name("rehab_experiment_frictionless_baseline") != mat_struct_name(
        "rehab_experiment_frictionless_baseline_nominal"
    )
    r = Result(run.t, run.signals, {**run.meta, "scenario": "a_very_long_scenario_name_indeed"})
    path = r.save(tmp_path / "r.mat")
    doc = scipy.io.loadmat(path, simplify_cells=True)
    assert [k for k in doc if not k.startswith("__")] == [short]
    assert doc[short]["meta"]["scenario"] == "a_very_long_scenario_name_indeed"  # the full name is inside
    assert Result.load(path).meta == r.meta
    with pytest.raises(ValueError, match="at most 31"):  # a name given explicitly is the user's: checked as is
        r.save(tmp_path / "r.mat", name=full)


def test_unknown_extension(run, tmp_path):
    with pytest.raises(ValueError, match="unknown format '.xls'"):
        run.save(tmp_path / "r.xls")


def _reproduce(*args):
    return reproduce_cli(*args)


def _scenario(tmp_path, name="tiny"):
    text = builtin_path("free_motion").read_text()
    assert 'name = "free_motion"' in text and "duration = 60.0" in text
    path = tmp_path / f"{name}.toml"
    path.write_text(
        text.replace('name = "free_motion"', f'name = "{name}"').replace("duration = 60.0", "duration = 0.2")
    )
    return path


def test_reproduce_writes_every_format(tmp_path):
    out = tmp_path / "out"
    proc = _reproduce("--out", str(out), "--scenario", str(_scenario(tmp_path)), "--format", "csv,parquet,mat")
    assert proc.returncode == 0, proc.stderr
    sc = load_scenario(_scenario(tmp_path))
    manifest = json.loads((out / "teleadapt-results.json").read_text())
    report = (out / "report.md").read_text()
    for ctrl in sc.controllers:
        results = {ext: Result.load(out / f"tiny_{ctrl}.{ext}") for ext in ("csv", "parquet", "mat")}
        _same_numbers(results["csv"], results["parquet"], CSV_SIGNALS)
        _same_numbers(results["mat"], results["parquet"], list(results["parquet"].signals))
        assert results["mat"].meta == results["parquet"].meta and results["mat"].meta["scenario"] == "tiny"
        for ext in ("csv", "parquet", "mat"):
            assert f"tiny_{ctrl}.{ext}" in manifest["files"]
            assert f"tiny_{ctrl}.{ext}" in report
    assert not list(out.glob("*partial*"))


def test_reproduce_default_is_csv_only(tmp_path):
    out = tmp_path / "out"
    proc = _reproduce("--out", str(out), "--scenario", str(_scenario(tmp_path)))
    assert proc.returncode == 0, proc.stderr
    assert list(out.glob("*.csv")) and not list(out.glob("*.parquet")) and not list(out.glob("*.mat"))


@pytest.mark.parametrize(
    "value, message",
    [
        ("xls", "teleadapt reproduce: --format: unknown format 'xls'; choose from csv, parquet, mat"),
        ("csv,xls", "teleadapt reproduce: --format: unknown format 'xls'; choose from csv, parquet, mat"),
        ("csv,", "teleadapt reproduce: --format: an empty format in 'csv,'; choose from csv, parquet, mat"),
        ("mat,csv,mat", "teleadapt reproduce: --format: mat given twice in 'mat,csv,mat'"),
    ],
)
def test_reproduce_bad_format(tmp_path, value, message):
    out = tmp_path / "out"
    proc = _reproduce("--out", str(out), "--scenario", str(_scenario(tmp_path)), "--format", value)
    assert proc.returncode == 2
    assert proc.stderr.strip() == message
    assert not out.exists()


def test_reproduce_mat_shortens_a_long_run_name(tmp_path):
    """Was: exit 2, '--format mat: MATLAB struct name ... at most 31 allowed', for the default run's names."""
    import scipy.io

    from teleadapt.sim.result import mat_struct_name

    out = tmp_path / "out"
    name = "a_scenario_name_too_long_for_matlab"
    proc = _reproduce("--out", str(out), "--scenario", str(_scenario(tmp_path, name)), "--format", "mat")
    assert proc.returncode == 0, proc.stderr
    for ctrl in load_scenario(_scenario(tmp_path, name)).controllers:
        doc = scipy.io.loadmat(out / f"{name}_{ctrl}.mat", simplify_cells=True)
        assert [k for k in doc if not k.startswith("__")] == [mat_struct_name(f"{name}_{ctrl}")]


def test_reproduce_mat_refuses_a_run_matlab_cannot_name_before_running(tmp_path):
    out = tmp_path / "out"
    proc = _reproduce("--out", str(out), "--scenario", str(_scenario(tmp_path, "_hidden")), "--format", "mat")
    assert proc.returncode == 2
    assert "--format mat" in proc.stderr and "'_hidden_" in proc.stderr and "must start with a letter" in proc.stderr
    assert not out.exists()
