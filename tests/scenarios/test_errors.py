"""Bad input gives one line on stderr (``teleadapt <command>: ...``) and exit status 2, never a traceback.

Scenario files that are not text, URDFs the model compiler used to trip over (one joint, a link with no
``<inertial>``), ``--uncertain`` names as the URDF spells them, and durations that are not whole samples.
"""

import dataclasses
import subprocess
import sys

import pytest

from teleadapt.scenarios.catalog import builtin_path
from teleadapt.scenarios.schema import ScenarioError, load_scenario, parse_scenario


def _run(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "teleadapt.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=600
    )


def one_line_error(proc, command: str) -> str:
    """The single stderr line of a refused command (exit status 2, no traceback)."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"teleadapt {command}: ") or lines[0].startswith("teleadapt: "), lines[0]
    return lines[0]


# -- scenario files that are not scenario text --------------------------------------------------------
@pytest.fixture
def bad_files(tmp_path):
    folder = tmp_path / "a_folder.toml"
    folder.mkdir()
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe")
    latin1 = tmp_path / "latin1.toml"
    latin1.write_bytes(
        builtin_path("free_motion")
        .read_text(encoding="utf-8")
        .replace('title = "', 'title = "caf\xe9 ', 1)
        .encode("latin-1")
    )
    nul = tmp_path / "nul.toml"
    nul.write_bytes(b'name = "x"\x00\n')
    return {
        "folder": (folder, "is a folder, not a scenario file"),
        "binary": (binary, "is a binary file, not a scenario"),
        "latin1": (latin1, "is not UTF-8 text (byte 0xe9 at offset"),
        "nul": (nul, "is a binary file, not a scenario"),
    }


@pytest.mark.parametrize("kind", ["folder", "binary", "latin1", "nul"])
def test_load_scenario_names_a_file_that_is_not_text(bad_files, kind):
    path, reason = bad_files[kind]
    with pytest.raises(ScenarioError, match="^scenario: ") as info:
        load_scenario(path)
    assert reason in str(info.value) and str(path) in str(info.value) and "\n" not in str(info.value)


def test_load_scenario_unreadable(tmp_path, monkeypatch):
    import builtins

    path = tmp_path / "locked.toml"
    path.write_text('name = "x"\n')
    real_open = builtins.open

    def denied(file, *args, **kw):  # root reads any file: the refusal is simulated
        if str(file) == str(path):
            raise PermissionError(13, "Permission denied", str(file))
        return real_open(file, *args, **kw)

    monkeypatch.setattr(builtins, "open", denied)
    with pytest.raises(ScenarioError, match=r"^scenario: cannot read .*locked\.toml: permission denied$"):
        load_scenario(path)


def test_load_scenario_refuses_an_endless_file():
    with pytest.raises(ScenarioError, match=r"^scenario: /dev/zero is larger than 16 MiB: not a scenario file"):
        load_scenario("/dev/zero")  # reading it whole would never end


@pytest.mark.parametrize("kind", ["folder", "binary", "latin1"])
def test_reproduce_rejects_a_scenario_that_is_not_text(bad_files, tmp_path, kind):
    path, reason = bad_files[kind]
    line = one_line_error(
        _run("reproduce", "--scenario", str(path), "--out", str(tmp_path / "out"), "--quiet"), "reproduce"
    )
    assert reason in line


@pytest.mark.parametrize("kind", ["folder", "binary", "latin1"])
def test_sweep_rejects_a_scenario_that_is_not_text(bad_files, tmp_path, kind):
    path, reason = bad_files[kind]
    line = one_line_error(
        _run("sweep", str(path), "--vary", "gains.alpha=list(0.2)", "--out", str(tmp_path / "o"), "--quiet"), "sweep"
    )
    assert f"cannot read the scenario {str(path)!r}: " in line and reason in line
    assert not (tmp_path / "o").exists()


# -- duplicate controllers ------------------------------------------------------------------------------
def test_duplicate_controllers_in_a_scenario_are_refused():
    import tomllib

    doc = tomllib.loads(builtin_path("free_motion").read_text(encoding="utf-8"))
    doc["controllers"] = ["proposed", "baseline", "proposed"]
    with pytest.raises(ScenarioError, match=r"^controllers\[2\]: 'proposed' is listed twice \(also controllers\[0\]\)"):
        parse_scenario(doc)


# -- duration overrides: validated as a scenario's own duration is ---------------------------------------
def test_with_duration_checks_whole_samples(free_motion):
    from teleadapt.scenarios.schema import with_duration

    rehab = load_scenario(builtin_path("rehab_experiment"))  # sampled at 1 kHz
    assert with_duration(rehab, 0.25).duration == 0.25
    assert with_duration(rehab, 0.25) == dataclasses.replace(rehab, duration=0.25)
    with pytest.raises(
        ScenarioError,
        match=r"^--duration: must be a whole number of samples timing\.dt = 0\.001 s "
        r"of rehab_experiment, got 0\.0105 s \(10\.5 samples; e\.g\. 0\.01 s\)",
    ):
        with_duration(rehab, 0.0105, field="--duration")
    with pytest.raises(
        ScenarioError,
        match=r"^duration: must be at least the recording interval "
        r"simulation\.output_dt = 0\.01 s of free_motion, got 0\.005 s",
    ):
        with_duration(free_motion, 0.005)
    for bad, why in (
        (float("inf"), "must be finite"),
        (float("nan"), "must be finite"),
        (0.0, "must be > 0"),
        (-1.0, "must be > 0"),
        (True, "must be a number"),
    ):
        with pytest.raises(ScenarioError, match=f"^--duration: {why}"):
            with_duration(rehab, bad, field="--duration")


# -- check-model -------------------------------------------------------------------------------------
_INERTIAL = (
    '<inertial><origin xyz="{c} 0 0"/><mass value="{m}"/>'
    '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
)


def _urdf(path, links, joints, tool=0.3):
    """``links``: (name, mass or None for a mesh-only link); ``joints``: (name, parent, child, x offset)."""
    body = ['<link name="base"/>']
    for name, mass in links:
        inner = (
            _INERTIAL.format(c=0.2, m=mass)
            if mass is not None
            else f'<visual><geometry><mesh filename="{name}.stl"/></geometry></visual>'
        )
        body.append(f'<link name="{name}">{inner}</link>')
    body.append('<link name="tip"/>')
    for name, parent, child, x in joints:
        body.append(
            f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
            f'<origin xyz="{x} 0 0"/><axis xyz="0 0 1"/>'
            '<limit lower="-3" upper="3" effort="10" velocity="10"/></joint>'
        )
    body.append(
        f'<joint name="tip_joint" type="fixed"><parent link="{joints[-1][2]}"/><child link="tip"/>'
        f'<origin xyz="{tool} 0 0"/></joint>'
    )
    path.write_text('<?xml version="1.0"?>\n<robot name="probe">\n' + "\n".join(body) + "\n</robot>\n")
    return path


def test_check_model_of_a_one_joint_urdf(tmp_path):
    path = _urdf(tmp_path / "pendulum.urdf", [("arm", 1.0)], [("shoulder", "base", "arm", 0.0)])
    proc = _run("check-model", str(path), "--task-axes", "x")
    assert proc.returncode == 0, proc.stderr
    assert "n = 1 joints, m = 1 task axes" in proc.stdout and proc.stdout.rstrip().endswith("all checks passed")
    assert "pass   " in proc.stdout and "Pinocchio: M" in proc.stdout
    line = one_line_error(_run("check-model", str(path)), "check-model")  # the default task is x, y, z
    assert "pendulum.urdf has 1 joints, fewer than the 3 task axes" in line and "--task-axes x)" in line


def test_check_model_of_a_link_without_inertial(tmp_path):
    """A link with only a mesh is massless (as URDF and Pinocchio read it); at the end of the chain it leaves
    the last joint moving nothing, which is said in one line."""
    path = _urdf(
        tmp_path / "mesh.urdf",
        [("upper_arm", 1.0), ("forearm", None)],
        [("shoulder", "base", "upper_arm", 0.0), ("elbow", "upper_arm", "forearm", 1.0)],
    )
    line = one_line_error(_run("check-model", str(path), "--task-axes", "xy"), "check-model")
    assert line == (
        "teleadapt check-model: joint 'elbow' moves only massless links ('forearm' (has no <inertial>); "
        "a link without <inertial> is massless, as in URDF and Pinocchio), so the mass matrix is "
        "singular: give link 'forearm' an <inertial> with a mass > 0"
    )


def test_check_model_of_a_massless_link_between_two_joints(tmp_path):
    """A mesh-only wrist between massive links: massless, and the model agrees with Pinocchio's reading."""
    path = _urdf(
        tmp_path / "wrist.urdf",
        [("upper_arm", 1.0), ("wrist", None), ("hand", 0.5)],
        [
            ("shoulder", "base", "upper_arm", 0.0),
            ("elbow", "upper_arm", "wrist", 1.0),
            ("wrist_joint", "wrist", "hand", 0.6),
        ],
    )
    proc = _run("check-model", str(path), "--task-axes", "xy")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "massless, with no <inertial> (as URDF and Pinocchio read them): wrist" in proc.stdout
    assert "pass   " in proc.stdout and "Pinocchio: M" in proc.stdout
    assert proc.stdout.rstrip().endswith("all checks passed")


@pytest.fixture(scope="module")
def named_urdf(tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "arm2.urdf"
    return _urdf(
        path,
        [("upper_arm", 1.0), ("forearm", 0.8)],
        [("shoulder", "base", "upper_arm", 0.0), ("elbow_joint", "upper_arm", "forearm", 1.0)],
        tool=0.8,
    )


CHAIN_NAMES = ["link1.izz", "link2.mass", "link2.mx", "link2.my", "link2.izz", "elbow_joint.x", "tool.x"]
URDF_NAMES = ["upper_arm.izz", "forearm.mass", "forearm.mx", "forearm.my", "forearm.izz", "elbow_joint.x", "tool.x"]


def test_uncertain_accepts_the_urdfs_own_link_names(named_urdf):
    from teleadapt.models.description import urdf_description

    by_chain = urdf_description(named_urdf, CHAIN_NAMES, task_axes=(0, 1))
    by_urdf = urdf_description(named_urdf, URDF_NAMES, task_axes=(0, 1))
    assert by_urdf.key == by_chain.key  # the same model, whichever names are used
    assert by_urdf.parameter_names == (
        "link1_izz",
        "elbow_joint_x",
        "link2_mass",
        "link2_mx",
        "link2_my",
        "link2_izz",
        "tool_x",
    )
    meaning = {p.name: p.meaning for p in by_urdf.parameters}
    assert meaning["link2_mass"] == "mass of link forearm (link2)"
    proc = _run("check-model", str(named_urdf), "--task-axes", "xy", "--uncertain", *URDF_NAMES, "--show-parameters")
    assert proc.returncode == 0, proc.stderr
    assert "theta_4 = link2_izz" in proc.stdout and "all checks passed" in proc.stdout


def test_unknown_uncertain_name_lists_the_valid_names(named_urdf):
    line = one_line_error(
        _run("check-model", str(named_urdf), "--task-axes", "xy", "--uncertain", "forarm.mass"), "check-model"
    )
    assert line.startswith(
        "teleadapt check-model: uncertain.forarm.mass: no such value in arm2.urdf (did you mean forearm.mass"
    )
    assert (
        "valid names are LINK.FIELD with LINK a moving link (upper_arm or link1, forearm or link2) and FIELD one "
        "of mass, mx, my, mz, ixx, ixy, ixz, iyy, iyz, izz; JOINT.x|y|z with JOINT one of shoulder, "
        "elbow_joint; tool.x|y|z; e.g. upper_arm.mass, elbow_joint.x, tool.x"
    ) in line


def test_uncertain_name_that_means_two_links_is_refused(tmp_path):
    """The URDF calls its moving links link2 and link3: ``link2.mass`` could be either."""
    from teleadapt.models.description import DescriptionError, urdf_description

    path = _urdf(
        tmp_path / "shifted.urdf",
        [("link2", 1.0), ("link3", 0.8)],
        [("j1", "base", "link2", 0.0), ("j2", "link2", "link3", 1.0)],
    )
    with pytest.raises(
        DescriptionError,
        match=r"^uncertain\.link2\.mass: means two values in shifted\.urdf: the mass "
        r"of moving link 1 \(the URDF's 'link2'\) \(named unambiguously "
        r"link1\.mass\) and the mass of moving link 2 \(the URDF's 'link3'\) "
        r"\(named unambiguously link3\.mass\)",
    ):
        urdf_description(path, ["link2.mass"], task_axes=(0, 1))
    d = urdf_description(path, ["link1.mass", "link3.mass"], task_axes=(0, 1))
    assert d.parameter_names == ("link1_mass", "link2_mass")


@pytest.mark.parametrize(
    "args, message",
    [
        (["--samples", "0"], "--samples must be an integer >= 1, got 0"),
        (["--seed", "-1"], "--seed must be an integer >= 0, got -1"),
        (["--gravity", "nan"], "--gravity must be a finite number [m/s^2], got nan"),
    ],
)
def test_check_model_bad_numbers(args, message):
    line = one_line_error(_run("check-model", "two_link_planar", "--no-pinocchio", *args), "check-model")
    assert line == f"teleadapt check-model: {message}"


def test_a_duration_too_long_to_count_samples_is_refused(free_motion):
    """1e308 s is finite, but 1e308 / 1 ms is not: counting its samples used to raise OverflowError."""
    import tomllib

    from teleadapt.scenarios.schema import with_duration

    doc = tomllib.loads(builtin_path("free_motion").read_text(encoding="utf-8"))
    doc["duration"] = 1e308
    with pytest.raises(ScenarioError, match=r"^timing\.dt: must divide the duration 1e\+308 s into whole samples"):
        parse_scenario(doc)
    with pytest.raises(
        ScenarioError,
        match=r"^--duration: must be a whole number of samples timing\.dt = 0\.001 s "
        r"of free_motion, got 1e\+308 s \(inf samples\)$",
    ):
        with_duration(free_motion, 1e308, field="--duration")


# -- numbers and paths the file system or the model cannot take -------------------------------------------
def _two_link(tmp_path, elbow=1.0, name="arm2.urdf"):
    return _urdf(
        tmp_path / name,
        [("upper_arm", 1.0), ("forearm", 0.8)],
        [("shoulder", "base", "upper_arm", 0.0), ("elbow_joint", "upper_arm", "forearm", elbow)],
        tool=0.8,
    )


@pytest.mark.parametrize("command", ["check-model", "init-scenario"])
def test_a_joint_origin_of_1e300_is_one_line_naming_it(tmp_path, command):
    """Was: ArithmeticError (the base parameters' residual is nan) after the model was built."""
    path = _two_link(tmp_path, elbow="1e300")
    args = ["--out", str(tmp_path / "s.toml")] if command == "init-scenario" else []
    line = one_line_error(_run(command, str(path), "--task-axes", "xy", *args), command)
    assert line.endswith("joint 'elbow_joint' origin xyz: |x| must be <= 1000 m (a plausible length), got 1e+300 m"), (
        line
    )
    assert not (tmp_path / "s.toml").exists()


@pytest.mark.parametrize("out", ["/proc/teleadapt-test.toml", "/proc/no/such/teleadapt-test.toml", "long"])
def test_init_scenario_checks_its_out_before_any_work(tmp_path, out):
    """Was: the start poses, gains and a 46 s check, and then a traceback writing into /proc."""
    out = str(tmp_path / ("a" * 5000 + ".toml")) if out == "long" else out
    line = one_line_error(_run("init-scenario", "two_link_planar", "--out", out), "init-scenario")
    assert line.startswith(f"teleadapt init-scenario: --out {out}: cannot write ")
    assert line.endswith("; choose another --out")


LONG = "a" * 5000


@pytest.mark.parametrize("command", ["check-model", "init-scenario"])
def test_a_robot_path_too_long_for_the_file_system_is_one_line(tmp_path, command):
    path = tmp_path / f"{LONG}.urdf"
    args = ["--out", str(tmp_path / "s.toml")] if command == "init-scenario" else []
    line = one_line_error(_run(command, str(path), *args), command)
    assert f"cannot use the path {path}: File name too long" in line, line[:300]


def test_a_scenario_robot_path_too_long_is_one_line(tmp_path):
    text = builtin_path("free_motion").read_text(encoding="utf-8")
    assert 'robot = "two_link_planar"' in text
    path = tmp_path / "long_robot.toml"
    path.write_text(text.replace('robot = "two_link_planar"', f'robot = "{LONG}.urdf"', 1))
    line = one_line_error(_run("reproduce", "--scenario", str(path), "--out", str(tmp_path / "o")), "reproduce")
    assert f"robot: cannot use the path {tmp_path / LONG}.urdf: File name too long" in line, line[:300]
    line = one_line_error(_run("sweep", f"{tmp_path / LONG}.toml", "--vary", "gains.alpha=list(1)"), "sweep")
    assert line.startswith(f"teleadapt sweep: cannot read the scenario '{tmp_path / LONG}.toml': ")
    assert line.endswith(": File name too long")


def test_the_readmes_uncertain_example_works_and_a_partial_choice_says_what_to_do(tmp_path):
    """The README's example was ["link2.mass", "tool.x"], which fails on any URDF whose other inertial values
    move something: "row 0 ... term that does not depend on any parameter", and no hint."""
    import json
    import re
    from pathlib import Path

    from checks import expect_scenario_error, raw_scenario

    readme = (Path(__file__).parents[2] / "docs" / "guide" / "own-robot.md").read_text(encoding="utf-8")
    names = json.loads(re.search(r"with `uncertain = (\[[^\]]*\])`", readme)[1])
    path = _two_link(tmp_path)
    proc = _run("check-model", str(path), "--task-axes", "xy", "--uncertain", *names, "--no-pinocchio")
    assert proc.returncode == 0 and proc.stdout.rstrip().endswith("all checks passed"), proc.stderr
    partial = ["forearm.mass", "tool.x"]
    line = one_line_error(_run("check-model", str(path), "--task-axes", "xy", "--uncertain", *partial), "check-model")
    assert "with the uncertain values link2_mass, tool_x, row 0 of the model has a term" in line
    assert "(not every inertial value of link 1 is uncertain)" in line and "--uncertain inertial tool.x" in line
    doc = raw_scenario("free_motion")
    for side in ("master", "slave"):
        doc[side].update(robot=str(path), uncertain=partial, task_axes=[0, 1], believed={"link2_mass": 0.8})
        for key in ("theta_hat_d0", "theta_hat_k0", "parameters"):
            doc[side].pop(key, None)
    doc.pop("parameterization", None)
    expect_scenario_error(doc, "master.uncertain", '(uncertain = ["inertial", "tool.x"] in a scenario)')
