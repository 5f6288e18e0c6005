"""``--vary NAME=SPEC``: which scenario value a sweep changes, and how its values are drawn.

NAME is a dotted path into the scenario's TOML document, with optional list indices:
``gains.alpha``, ``master.parameters.m1``, ``master.theta_hat_k0[1]``, ``gains.K_m[0][1]``,
``duration``.  The prefix ``both.`` sets the same value on the master and on the slave
(``both.theta_hat_k0[0]`` sets ``master.theta_hat_k0[0]`` and ``slave.theta_hat_k0[0]``).  The path
must be present in the document and hold a number; values are in the document's units (SI: m, kg,
s, N/m, ...).

SPEC is one of

* ``uniform(a,b)``      -- random, uniform on [a, b), a < b;
* ``loguniform(a,b)``   -- random, ``exp(uniform(log a, log b))``, 0 < a < b;
* ``normal(mu,sigma)``  -- random, Gaussian, sigma > 0;
* ``grid(a,b,n)``       -- n >= 2 evenly spaced values from a to b, both included, a != b;
* ``list(v1,v2,...)``   -- the values given, at least one.

How many runs: the grid and list specs form a Cartesian product (the *grid points*, in the order the
``--vary`` options are given, the last one varying fastest); at every grid point the random specs are
drawn ``runs`` times.  Total runs = (product of the grid/list sizes) x ``runs``; ``runs`` defaults to
1 when every spec is a grid or list and to :data:`DEFAULT_RANDOM_RUNS` when any is random.  Run
``i`` is grid point ``i // runs``, draw ``i % runs``.  Random values come from
``numpy.random.default_rng(seed)``, one ``(grid points, runs)`` array per random spec in the order
given, so a sweep is a pure function of (specs, runs, seed).
"""

from __future__ import annotations

import copy
import difflib
import itertools
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "DEFAULT_RANDOM_RUNS",
    "GRID_KINDS",
    "RANDOM_KINDS",
    "Plan",
    "SweepError",
    "Vary",
    "SCHEDULER_SCHEMES",
    "apply_values",
    "base_document",
    "check_batched",
    "check_runs",
    "check_scheduler_address",
    "leaf_paths",
    "make_plan",
    "parse_vary",
    "set_value",
]

RANDOM_KINDS = ("uniform", "loguniform", "normal")
GRID_KINDS = ("grid", "list")
#: ``--runs`` when a sweep has a random spec and none is given.
DEFAULT_RANDOM_RUNS = 100

_SEGMENT = r"[A-Za-z_][A-Za-z0-9_]*(?:\[\d+\])*"
_NAME_RE = re.compile(rf"^{_SEGMENT}(?:\.{_SEGMENT})*$")
_SPEC_RE = re.compile(r"^\s*([A-Za-z_]+)\s*\((.*)\)\s*$", re.DOTALL)
_FORMS = {
    "uniform": "uniform(a,b) with a < b",
    "loguniform": "loguniform(a,b) with 0 < a < b",
    "normal": "normal(mu,sigma) with sigma > 0",
    "grid": "grid(a,b,n) with a != b and an integer n >= 2",
    "list": "list(v1,v2,...) with at least one value",
}


class SweepError(ValueError):
    """Bad sweep input (a ``--vary`` name or spec, ``--runs``, an output folder, a scheduler address)."""


Key = str | int  # a table key or a list index


@dataclass(frozen=True)
class Vary:
    """One ``--vary NAME=SPEC``: ``targets`` are the document paths it sets (two for ``both.``)."""

    name: str
    kind: str
    args: tuple[float, ...]
    targets: tuple[tuple[Key, ...], ...]

    @property
    def spec(self) -> str:
        """The spec in a canonical form, e.g. ``uniform(0.5,2)``."""
        return f"{self.kind}({','.join(_short(a) for a in self.args)})"

    @property
    def is_random(self) -> bool:
        return self.kind in RANDOM_KINDS

    def grid_values(self) -> np.ndarray:
        """The values of a grid or list spec."""
        if self.kind == "grid":
            a, b, n = self.args
            return np.linspace(a, b, int(n))
        return np.array(self.args, dtype=float)

    def draw(self, rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
        """Random values of a random spec."""
        a, b = self.args
        if self.kind == "uniform":
            return rng.uniform(a, b, shape)
        if self.kind == "loguniform":
            return np.exp(rng.uniform(math.log(a), math.log(b), shape))
        return rng.normal(a, b, shape)


@dataclass(frozen=True)
class Plan:
    """Every run of a sweep: ``values[i, j]`` is the value of ``varies[j]`` in run ``i``."""

    varies: tuple[Vary, ...]
    runs: int  # draws per grid point
    seed: int
    values: np.ndarray  # (n_runs, n_varies) float

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.varies)

    @property
    def n_runs(self) -> int:
        return int(self.values.shape[0])

    def document(self, base: dict, run_id: int) -> dict:
        """The scenario document of run ``run_id``: a copy of ``base`` with the varied values set."""
        return apply_values(base, self.varies, self.values[run_id])


def _short(x: float) -> str:
    """The shortest text that reads back as ``x`` (``0.1``, ``3``)."""
    text = repr(float(x))
    return text.removesuffix(".0")


# -- names ---------------------------------------------------------------------------------------
def _split(path: str) -> tuple[Key, ...]:
    keys: list[Key] = []
    for segment in path.split("."):
        head, *indices = segment.split("[")
        keys.append(head)
        keys.extend(int(i.rstrip("]")) for i in indices)
    return tuple(keys)


def _join(keys: tuple[Key, ...]) -> str:
    out = ""
    for k in keys:
        out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else k)
    return out


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def leaf_paths(doc: dict) -> list[str]:
    """Every path of ``doc`` that holds a number, e.g. ``master.theta_hat_k0[1]``."""
    out: list[str] = []

    def walk(node: Any, keys: tuple[Key, ...]) -> None:
        if isinstance(node, dict):
            for k, v in node.items():
                walk(v, keys + (k,))
        elif isinstance(node, list):
            for i, v in enumerate(node):
                walk(v, keys + (i,))
        elif _is_number(node):
            out.append(_join(keys))

    walk(doc, ())
    return out


def _lookup(doc: dict, keys: tuple[Key, ...]) -> Any:
    node: Any = doc
    for k in keys:
        if isinstance(k, int):
            if not isinstance(node, list) or not 0 <= k < len(node):
                raise KeyError(k)
        elif not isinstance(node, dict) or k not in node:
            raise KeyError(k)
        node = node[k]
    return node


def _resolve_name(name: str, doc: dict) -> tuple[tuple[Key, ...], ...]:
    """The document paths a NAME sets; a :class:`SweepError` with close matches if it has none."""
    if not _NAME_RE.match(name):
        raise SweepError(
            f"--vary {name!r}: not a scenario path; expected a dotted name with optional "
            "list indices such as gains.alpha, master.parameters.m1 or master.theta_hat_k0[1]"
        )
    leaves = leaf_paths(doc)
    if name.startswith("both."):
        rest = name[len("both.") :]
        paths = [f"master.{rest}", f"slave.{rest}"]
    else:
        paths = [name]
    targets = []
    for path in paths:
        keys = _split(path)
        try:
            node = _lookup(doc, keys)
        except KeyError:
            node = ...
        if isinstance(node, list) and node and all(_is_number(v) or isinstance(v, list) for v in node):
            raise SweepError(f"--vary {name!r}: {path} is a list; vary one entry, e.g. {path}[0]")
        if not _is_number(node):
            close = difflib.get_close_matches(path, leaves, n=5, cutoff=0.6)
            if not close:  # e.g. a bare parameter name: suggest the paths that end with it
                tail = path.rsplit(".", 1)[-1]
                close = [p for p in leaves if p.rsplit(".", 1)[-1].startswith(tail)][:5]
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            what = "is not a number in the scenario" if node is not ... else "is not in the scenario"
            both = " (both. sets master. and slave.)" if name.startswith("both.") else ""
            raise SweepError(
                f"--vary {name!r}: {path} {what}{both}{hint} "
                f"(names are paths of numbers in the scenario's TOML document)"
            )
        targets.append(keys)
    return tuple(targets)


# -- specs ---------------------------------------------------------------------------------------
def _parse_spec(name: str, text: str) -> tuple[str, tuple[float, ...]]:
    forms = "; ".join(_FORMS.values())
    m = _SPEC_RE.match(text)
    if not m or m.group(1) not in _FORMS:
        raise SweepError(f"--vary {name}={text}: malformed spec; expected one of {forms}")
    kind, body = m.group(1), m.group(2).strip()
    try:
        args = tuple(float(a) for a in body.split(",")) if body else ()
    except ValueError:
        raise SweepError(f"--vary {name}={text}: the arguments must be numbers, as in {_FORMS[kind]}") from None
    if not all(math.isfinite(a) for a in args):
        raise SweepError(f"--vary {name}={text}: the arguments must be finite numbers")
    need = {"uniform": 2, "loguniform": 2, "normal": 2, "grid": 3}.get(kind)
    if (need is not None and len(args) != need) or (kind == "list" and not args):
        raise SweepError(
            f"--vary {name}={text}: {'empty list' if kind == 'list' else 'wrong number of arguments'}; "
            f"expected {_FORMS[kind]}"
        )
    checks: dict[str, Callable[..., bool]] = {
        "uniform": lambda a, b: not a < b,
        "loguniform": lambda a, b: not 0.0 < a < b,
        "normal": lambda mu, sigma: not sigma > 0.0,
        "grid": lambda a, b, n: a == b or n != int(n) or n < 2,
        "list": lambda *v: False,
    }
    bad = checks[kind]
    if bad(*args):
        raise SweepError(f"--vary {name}={text}: empty or degenerate range; expected {_FORMS[kind]}")
    return kind, args


def parse_vary(text: str, doc: dict) -> Vary:
    """One ``NAME=SPEC`` against the scenario document ``doc``."""
    if "=" not in text:
        raise SweepError(f"--vary {text!r}: expected NAME=SPEC, e.g. gains.alpha=uniform(0.1,0.5)")
    name, spec = (s.strip() for s in text.split("=", 1))
    targets = _resolve_name(name, doc)
    kind, args = _parse_spec(name, spec)
    return Vary(name=name, kind=kind, args=args, targets=targets)


def make_plan(texts: list[str], doc: dict, runs: int | None = None, seed: int = 0) -> Plan:
    """Parse every ``--vary`` and lay out the runs (see the module docstring for the rule)."""
    if not texts:
        raise SweepError("give at least one --vary NAME=SPEC")
    varies = tuple(parse_vary(t, doc) for t in texts)
    seen: dict[tuple, str] = {}
    for v in varies:
        for target in v.targets:
            if target in seen:
                raise SweepError(f"--vary {v.name} and --vary {seen[target]} both set {_join(target)}")
            seen[target] = v.name
    any_random = any(v.is_random for v in varies)
    if runs is None:
        runs = DEFAULT_RANDOM_RUNS if any_random else 1
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise SweepError(f"--runs must be an integer >= 1, got {runs!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise SweepError(f"--seed must be an integer >= 0, got {seed!r}")
    grid = [v for v in varies if not v.is_random]
    points = list(itertools.product(*(v.grid_values() for v in grid))) or [()]
    n_points = len(points)
    values = np.empty((n_points * runs, len(varies)))
    rng = np.random.default_rng(seed)
    g = 0
    for j, v in enumerate(varies):
        if v.is_random:
            values[:, j] = v.draw(rng, (n_points, runs)).reshape(-1)
        else:
            values[:, j] = np.repeat([p[g] for p in points], runs)
            g += 1
    return Plan(varies=varies, runs=runs, seed=seed, values=values)


# -- applying values -----------------------------------------------------------------------------
def set_value(doc: dict, keys: tuple[Key, ...], value: float) -> None:
    """Set ``doc[keys...] = value`` in place; an integer stays one where ``value`` is whole."""
    parent = _lookup(doc, keys[:-1])
    old = parent[keys[-1]]
    parent[keys[-1]] = int(value) if isinstance(old, int) and float(value).is_integer() else float(value)


def apply_values(base: dict, varies: tuple[Vary, ...], values) -> dict:
    """A deep copy of ``base`` with each vary's targets set to its value."""
    doc = copy.deepcopy(base)
    for v, value in zip(varies, values, strict=True):
        for target in v.targets:
            set_value(doc, target, float(value))
    return doc


# -- the base document and the check of every run -----------------------------------------------
def base_document(
    text: str, *, controllers: list[str] | None = None, duration: float | None = None, base_dir=None
) -> dict:
    """The scenario document every run starts from: the TOML ``text`` with the ``--controllers`` and
    ``--duration`` [s] overrides applied, validated as a whole (a :class:`SweepError` names the field).
    Robot files named relative to ``base_dir`` (the scenario file's folder) are made absolute, so that
    every run's document can be parsed anywhere."""
    import tomllib

    from ..scenarios.schema import ScenarioError, absolute_robot_paths, parse_scenario, with_duration

    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"the scenario is not valid TOML: {exc}") from None
    if base_dir is not None:
        doc = absolute_robot_paths(doc, base_dir)
    if controllers is not None:
        seen = [c for i, c in enumerate(controllers) if c in controllers[:i]]
        if seen:
            raise SweepError(f"--controllers: {seen[0]!r} is given twice; list each controller once")
        doc["controllers"] = list(controllers)
    if duration is not None and not (_is_number(duration) and math.isfinite(duration) and duration > 0.0):
        raise SweepError(f"--duration must be a finite number > 0 s, got {duration!r}")
    try:
        sc = parse_scenario(doc)
    except ScenarioError as exc:
        where = "--controllers: " if controllers is not None and exc.field.startswith("controllers") else ""
        raise SweepError(f"{where}the scenario is invalid: {exc}") from None
    try:
        if duration is not None:  # checked as the scenario's own duration is, naming --duration
            sc = with_duration(sc, float(duration), field="--duration")
            doc["duration"] = float(duration)
        _check_sweep_samples(sc, "--duration" if duration is not None else "duration")
    except ScenarioError as exc:
        raise SweepError(str(exc) if duration is not None else f"the scenario is invalid: {exc}") from None
    return doc


def _check_sweep_samples(sc, field: str = "duration") -> None:
    """A sweep runs a continuous-time scenario as its sampled-data counterpart
    (:func:`teleadapt.fast.as_sampled`, 1 ms samples): its duration must be whole samples of that too."""
    from ..fast.engine import as_sampled
    from ..scenarios.schema import ScenarioError, whole_samples

    dt = as_sampled(sc).timing.dt
    if not whole_samples(sc.duration, dt):
        raise ScenarioError(
            field,
            f"a sweep runs a continuous-time scenario with {dt:g} s samples, so the "
            f"duration must be a whole number of them, got {sc.duration:g} s",
        )


def check_batched(sc, who: str, rerun: str) -> None:
    """A :class:`SweepError` when the batch engine cannot run ``sc``
    (:func:`teleadapt.fast.engine.why_not_batched`), saying why and what to use instead: ``who`` names it
    (the scenario, or one run), ``rerun`` says how ``teleadapt reproduce`` would run it."""
    from ..fast.engine import why_not_batched

    why = why_not_batched(sc)
    if why is None:
        return
    copy = 'plant = "analytic" (a wall then is a penalty wall)' if sc.plant.kind != "analytic" else "no [channel]"
    raise SweepError(
        f"{who} cannot be swept: {why}; run it with {rerun} (one run at a time, on any plant and channel), "
        f"or sweep a copy of the scenario with {copy}"
    )


def check_runs(plan: Plan, base: dict, scenario: str = "SCENARIO") -> None:
    """Validate the scenario of every run with the schema, and check that the batch engine can run it
    (:func:`check_batched`; ``scenario``: how the user gave the scenario, a name or a file), before anything
    runs or is written."""
    from ..scenarios.schema import ScenarioError, parse_scenario

    for run_id in range(plan.n_runs):
        values = ", ".join(f"{n} = {v:.6g}" for n, v in zip(plan.names, plan.values[run_id], strict=True))
        try:
            sc = parse_scenario(plan.document(base, run_id))
            _check_sweep_samples(sc)
        except ScenarioError as exc:
            raise SweepError(
                f"run {run_id} ({values}) is not a valid scenario: {exc.field}: {str(exc).split(': ', 1)[-1]}"
            ) from None
        rerun = f"teleadapt reproduce --scenario on a copy of {scenario} with these values"
        check_batched(sc, f"run {run_id} ({values})", rerun)


# -- the scheduler address -----------------------------------------------------------------------
#: Address schemes of ``distributed`` (``tcp`` when an address has none, as Dask assumes).
SCHEDULER_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx", "inproc")
_HOST_RE = re.compile(r"^(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+)$")


def check_scheduler_address(address: str) -> str:
    """``address`` if it has the form of a Dask scheduler address, ``SCHEME://HOST:PORT`` (SCHEME one of
    :data:`SCHEDULER_SCHEMES`, default ``tcp``; an IPv6 HOST in brackets; PORT 1..65535) or
    ``inproc://...``; a :class:`SweepError` saying what is wrong otherwise.  Nothing is contacted."""
    form = "expected SCHEME://HOST:PORT such as tcp://10.0.0.5:8786, with SCHEME one of " + ", ".join(SCHEDULER_SCHEMES)
    text = address.strip() if isinstance(address, str) else ""
    if not text:
        raise SweepError(f"--scheduler: empty address; {form}")
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "tcp", text
    if scheme not in SCHEDULER_SCHEMES:
        raise SweepError(f"--scheduler {address!r}: unknown scheme {scheme!r}; {form}")
    if scheme == "inproc":
        if not rest:
            raise SweepError(f"--scheduler {address!r}: an inproc address needs a location after inproc://")
        return text
    host, colon, port = rest.rpartition(":")
    if not colon or not port:
        raise SweepError(f"--scheduler {address!r}: no port; {form}")
    if not host or not _HOST_RE.match(host) or (":" in host and not host.startswith("[")):
        raise SweepError(
            f"--scheduler {address!r}: {host!r} is not a host name or IP address "
            f"(an IPv6 address goes in brackets, [::1]); {form}"
        )
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise SweepError(f"--scheduler {address!r}: the port must be an integer from 1 to 65535, got {port!r}")
    return text
