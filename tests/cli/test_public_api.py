"""The public API: ``import teleadapt as ta`` (issue 11, item 4).

* every public name is reachable from the package, listed in ``__all__`` and ``dir()``, and is the object
  its home module defines;
* ``import teleadapt`` is cheap: it loads none of SymPy, NumPy, SciPy or Numba (checked in a fresh
  interpreter), and the first access to a name loads only what that name needs;
* an unknown attribute is an ``AttributeError`` naming it;
* the README's first Python example starts ``import teleadapt as ta`` and runs as written (with the
  simulation shortened to keep the test fast).
"""

from __future__ import annotations

import functools
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import teleadapt as ta

ROOT = Path(__file__).resolve().parents[2]

PUBLIC = {
    "load_scenario": "teleadapt.scenarios.schema:load_scenario",
    "parse_scenario": "teleadapt.scenarios.schema:parse_scenario",
    "Scenario": "teleadapt.scenarios.schema:Scenario",
    "ScenarioError": "teleadapt.scenarios.schema:ScenarioError",
    "builtin_scenario": "teleadapt.scenarios.catalog:builtin_path",
    "simulate": "teleadapt.sim.run:simulate",
    "Result": "teleadapt.sim.result:Result",
    "SimulationError": "teleadapt.sim.closed_loop:SimulationError",
    "summary": "teleadapt.analysis.metrics:summary",
    "load_robot": "teleadapt.robot:load_model",
    "check_model": "teleadapt.check:check_model",
    "resolve_scenario": "teleadapt.sim.build:resolve_scenario",
    "build_sampled": "teleadapt.sim.build:build_sampled",
    "as_sampled": "teleadapt.fast.engine:as_sampled",
    "Plant": "teleadapt.sim.plant:Plant",
    "IdealChannel": "teleadapt.sim.channel:IdealChannel",
    "OneSampleChannel": "teleadapt.sim.channel:OneSampleChannel",
    "NetworkChannel": "teleadapt.sim.channel:NetworkChannel",
    "Measurement": "teleadapt.sim.signals:Measurement",
    "Message": "teleadapt.sim.signals:Message",
    "SampledPEB": "teleadapt.control.sampled:SampledPEB",
    "SampledController": "teleadapt.control.protocol:SampledController",
    "SideContext": "teleadapt.control.protocol:SideContext",
    "Diagnosable": "teleadapt.control.protocol:Diagnosable",
    "Diagnostics": "teleadapt.control.protocol:Diagnostics",
    "TrueSample": "teleadapt.control.protocol:TrueSample",
    "TruePlant": "teleadapt.sim.plant:TruePlant",
}


def _fresh(code: str) -> str:
    """Run ``code`` in a fresh interpreter; its stdout."""
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=300, check=True
    )
    return out.stdout.strip()


@pytest.mark.parametrize("name", sorted(PUBLIC))
def test_each_public_name_is_its_home_modules_object(name):
    import importlib

    module, attr = PUBLIC[name].split(":")
    assert getattr(ta, name) is getattr(importlib.import_module(module), attr)
    assert name in ta.__all__ and name in dir(ta)
    doc = getattr(ta, name).__doc__
    assert doc and doc.strip(), f"ta.{name} has no docstring"


def test_all_and_dir_list_exactly_the_api():
    assert sorted(ta.__all__) == sorted([*PUBLIC, "__version__"])
    assert set(ta.__all__) <= set(dir(ta))


def test_version_is_the_distributions():
    from importlib import metadata

    assert ta.__version__ == metadata.version("teleadapt")
    assert re.fullmatch(r"\d+\.\d+.*", ta.__version__)


def test_unknown_attribute_raises_attribute_error_naming_it():
    with pytest.raises(AttributeError, match="no_such_thing"):
        _ = ta.no_such_thing
    assert not hasattr(ta, "load_model")  # the numeric API is ``load_robot`` here


def test_importing_teleadapt_loads_no_heavy_dependency():
    heavy = ("sympy", "numpy", "scipy", "numba")
    loaded = _fresh(f"""
        import sys
        import teleadapt as ta
        print(sorted(m for m in {heavy!r} if m in sys.modules))
        ta.builtin_scenario  # a light name stays light
        print(sorted(m for m in {heavy!r} if m in sys.modules))
        print(sorted(m for m in sys.modules if m.startswith("teleadapt.models.catalog.")))
        ta.load_robot  # the numeric API needs SymPy, but no robot datasheet until one is asked for
        print(sorted(m for m in sys.modules if m.startswith("teleadapt.models.catalog.")))
    """).splitlines()
    assert loaded[0] == "[]", loaded
    assert loaded[1] == "[]", loaded
    assert loaded[2] == loaded[3] == "[]", loaded


def test_simulate_returns_a_result():
    sc = ta.load_scenario(ta.builtin_scenario("free_motion"))
    assert isinstance(sc, ta.Scenario)
    r = ta.simulate(sc, "proposed", duration=0.05)
    assert isinstance(r, ta.Result)
    assert r.t[-1] == pytest.approx(0.05)
    assert "rms_position_error" in ta.summary(r)


def test_scenario_errors_are_public():
    with pytest.raises(ta.ScenarioError, match="name"):
        ta.parse_scenario({})
    with pytest.raises(ValueError, match="built-in scenario"):
        ta.builtin_scenario("no_such_scenario")


def _readme_examples() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_readme_first_example_uses_the_public_api_and_runs(monkeypatch, capsys):
    examples = _readme_examples()
    assert examples, "README.md has no Python example"
    code = examples[0]
    assert code.startswith("import teleadapt as ta\n"), code.splitlines()[0]
    assert "from teleadapt." not in code and "import teleadapt." not in code  # no deep imports
    # as written, except that the 60 s simulation is cut to 0.2 s
    monkeypatch.setattr(ta, "simulate", functools.partial(ta.simulate, duration=0.2))
    exec(compile(code, "README.md", "exec"), {"__name__": "readme_example"})
    printed = capsys.readouterr().out.split()
    assert printed[-1] == "True"  # check_model(robot).ok
