"""No import cycle among teleadapt's modules, function-level imports included (issue 11, item 3).

Every ``import`` / ``from ... import`` statement anywhere in a module (top level, inside functions,
under ``if TYPE_CHECKING``) is an edge; relative imports are resolved; ``from pkg import name`` is an
edge to ``pkg.name`` when that is a module, else to ``pkg``; importing ``a.b.c`` also executes the
``__init__`` of ``a.b`` (and ``a``), so those are edges too.  Cycles are the strongly connected
components (Tarjan) with more than one module, or a module importing itself.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

SRC = Path(__file__).resolve().parents[2] / "src"


def module_files(root: Path, package: str) -> dict[str, Path]:
    """``{dotted module name: file}`` for every module of the package at ``root / package``."""
    out = {}
    for path in sorted((root / package).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def _parents(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


def import_graph(root: Path, package: str) -> dict[str, set[str]]:
    """Edges ``module -> modules it imports`` among the modules of ``package``.

    Explicit edges: the module named by ``import x.y`` or ``from x import y`` (``x.y`` when that is a
    module, else ``x``).  Implicit edges: the packages above every explicit target, whose ``__init__``
    runs first — except the importer itself and its own enclosing packages, which are already
    initialised (or being initialised) whenever the importer runs.
    """
    modules = module_files(root, package)
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        here = name if path.name == "__init__.py" else name.rpartition(".")[0]  # relative imports' anchor
        explicit: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            if isinstance(node, ast.Import):
                explicit.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    anchor = here.split(".")[: len(here.split(".")) - (node.level - 1)]
                    base = ".".join(anchor + ([node.module] if node.module else []))
                else:
                    base = node.module or ""
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    explicit.add(sub if sub in modules else base)
        own_packages = {*_parents(name), name}  # a package importing its own submodule does not re-run
        implicit = {p for t in explicit for p in _parents(t)} - own_packages
        graph[name] = {t for t in explicit | implicit if t in modules}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with a cycle (Tarjan), each sorted; sorted by first module."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or v in graph.get(v, ()):
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def _describe(found: list[list[str]]) -> str:
    return "\n".join(f"  cycle of {len(c)}: {', '.join(c)}" for c in found)


def test_teleadapt_has_no_import_cycle():
    found = cycles(import_graph(SRC, "teleadapt"))
    assert not found, "import cycles among teleadapt's modules:\n" + _describe(found)


def _write(root: Path, files: dict[str, str]) -> None:
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def test_a_known_cycle_is_detected(tmp_path):
    # pkg.a -> pkg.sub.b (absolute, top level); pkg.sub.b -> pkg.sub.c (relative, in a function);
    # pkg.sub.c -> pkg.a (``from .. import a``: a module named by ``from pkg import name``).
    # pkg.d imports pkg.a only: it is not in the cycle.  pkg.e -> pkg.sub.f, whose package
    # __init__ imports pkg.e: a cycle through the implicit parent-package edge.
    _write(
        tmp_path,
        {
            "pkg/__init__.py": "",
            "pkg/a.py": "import pkg.sub.b\n",
            "pkg/sub/__init__.py": "from ..e import X\n",
            "pkg/sub/b.py": "def f():\n    from .c import g\n    return g\n",
            "pkg/sub/c.py": "from .. import a\n",
            "pkg/sub/f.py": "Y = 1\n",
            "pkg/d.py": "from pkg import a\n",
            "pkg/e.py": "X = 1\ndef h():\n    from pkg.sub.f import Y\n    return Y\n",
        },
    )
    graph = import_graph(tmp_path, "pkg")
    assert graph["pkg.sub.b"] == {"pkg.sub.c"}  # the function-level relative import; own __init__ is no edge
    assert graph["pkg.sub.c"] == {"pkg.a"}  # ``from .. import a``: the module, not the package
    assert graph["pkg.a"] == {"pkg.sub", "pkg.sub.b"}  # ``import pkg.sub.b`` also runs pkg/sub/__init__
    assert graph["pkg.d"] == {"pkg.a"}
    found = cycles(graph)
    assert found == [["pkg.a", "pkg.sub.b", "pkg.sub.c"], ["pkg.e", "pkg.sub"]]
    assert "pkg.d" not in _describe(found) and "cycle of 3" in _describe(found)
    assert cycles({"pkg.d": {"pkg.d"}}) == [["pkg.d"]]  # a module importing itself


def test_an_acyclic_package_passes(tmp_path):
    _write(
        tmp_path,
        {
            "pkg/__init__.py": "",
            "pkg/a.py": "from . import b\n",
            "pkg/b.py": "def f():\n    from pkg.c import Z\n",
            "pkg/c.py": "Z = 0\n",
        },
    )
    assert cycles(import_graph(tmp_path, "pkg")) == []


def test_validating_a_scenario_imports_neither_sim_nor_control_and_derives_nothing(tmp_path):
    """Issue 11, item 3: ``load_scenario`` checks every field (a URDF robot's file is read) but derives no
    model: neither ``teleadapt.sim`` nor ``teleadapt.control`` is imported, nor ``teleadapt.models.model``,
    the module that derives and compiles side models."""
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(
        '<?xml version="1.0"?><robot name="arm"><link name="base"/>'
        '<link name="a"><inertial><origin xyz="0.1 0 0"/><mass value="1"/>'
        '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
        '<link name="b"><inertial><origin xyz="0.1 0 0"/><mass value="1"/>'
        '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
        '<joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/></joint>'
        '<joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0.3 0 0"/>'
        '<axis xyz="0 0 1"/></joint></robot>'
    )
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        'name = "s"\nduration = 1.0\ncontrollers = ["proposed"]\nrobot = "arm.urdf"\n'
        "[master]\ntask_axes = [0, 1]\nx0 = [0.3, 0.2]\nbelieved = { link2_mass = 0.8 }\n"
        "[slave]\ntask_axes = [0, 1]\nx0 = [0.32, 0.2]\nbelieved = { link2_mass = 0.8 }\n"
        "[gains]\nalpha = 1.0\nK_m = 5.0\nK_s = 5.0\nL_md = 0.1\nL_sd = 0.1\nL_mk = 0.1\nL_sk = 0.1\n"
    )
    code = f"""
        import sys
        import teleadapt as ta
        for path in (ta.builtin_scenario("contact_motion"), {str(scenario)!r}):
            sc = ta.load_scenario(path)
        print(sc.master.robot.n, sc.master.theta_hat_d0)
        print(sorted(m for m in sys.modules if m.startswith(("teleadapt.sim", "teleadapt.control",
                                                               "teleadapt.models.model"))))
    """
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    first, second = out.stdout.strip().splitlines()
    assert first == "2 None"  # the URDF was read; theta_hat_d0 (from `believed`) is not derived yet
    assert second == "[]"
