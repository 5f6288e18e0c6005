"""``teleadapt reproduce``: run scenarios under their controllers and write one coherent results folder.

The folder
    ``--out DIR`` holds the results of exactly one invocation.  A new or empty folder is used as it is;
    a folder that an earlier ``reproduce`` wrote (it carries :data:`MANIFEST`) has the files listed there
    removed first, and the command says so; any other non-empty folder is refused.  While a run goes on,
    ``DIR`` is locked (``fcntl.flock`` on :data:`LOCK`): a second ``reproduce`` into it stops at once with
    a message naming the first one's process.
What is kept
    After every run, its CSV and figures, ``metrics.json`` and ``report.md`` are rewritten together, so
    the folder is always one coherent state of the invocation, however it ends.  A run that fails (the
    loop diverges, the integrator gives up) is a result: its trajectory up to the failure is written,
    ``metrics.json`` and the report mark it failed with when and why, and the other runs go on.
Exit status
    0 every run finished; 1 a run failed (every other run still ran); 2 bad input or an unusable folder,
    before anything is written; 130 interrupted (Ctrl-C), with the finished runs kept.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import re
import signal
import sys
import time
from pathlib import Path

__all__ = ["MANIFEST", "LOCK", "add_parser", "handle", "ResultsFolder", "FolderError"]

#: Marks a folder as written by ``teleadapt reproduce`` and lists what it wrote.
MANIFEST = "teleadapt-results.json"
#: Held (flock) by the ``reproduce`` writing the folder.
LOCK = ".teleadapt.lock"
#: The temporary files of :class:`ResultsFolder` (``.<stem>.<pid>.partial.<ext>``) and of ``Result.save``
#: inside them (``...partial.<ext>.partial``): what a ``reproduce`` killed mid-write leaves behind.
_OWN_TEMPORARY = re.compile(r"\..+\.\d+\.partial(\.[^.]+)*")


def _own_leftover(name: str) -> bool:
    """Whether a file named ``name`` is teleadapt's own lock or temporary file (never a user's)."""
    return name == LOCK or _OWN_TEMPORARY.fullmatch(name) is not None


class FolderError(RuntimeError):
    """The output folder cannot be used (not a results folder, not writable, in use)."""


def add_parser(subparsers) -> None:
    """Register the ``reproduce`` sub-command on an ``argparse`` subparsers object."""
    from .scenarios.catalog import BUILTIN_SCENARIOS, PAPER_SCENARIOS
    from .sim.cost import DEFAULT_MAX_HOURS

    rep = subparsers.add_parser(
        "reproduce",
        help="run the paper's studies (or your scenarios) and write a results folder",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="built-in scenarios: "
        + ", ".join(BUILTIN_SCENARIOS)
        + "\nbuilt-in study: delay_study (delay, jitter and loss; docs/delay.md)"
        + "\ndefault: "
        + ", ".join(PAPER_SCENARIOS)
        + "\n\nexit status: 0 done, 1 a run failed (the others still ran), 2 bad input, 130 interrupted",
    )
    rep.add_argument(
        "--out",
        default="results",
        help="output folder (default: ./results); an earlier reproduce's folder is replaced, any other "
        "non-empty folder is refused",
    )
    rep.add_argument(
        "--scenario",
        action="append",
        default=[],
        metavar="NAME_OR_FILE",
        help="a built-in scenario (see below) or a scenario TOML file; repeatable; default: the paper's studies",
    )
    rep.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="override every scenario's duration [s] (for quick looks)",
    )
    rep.add_argument(
        "--max-hours",
        type=float,
        default=DEFAULT_MAX_HOURS,
        metavar="H",
        help=f"refuse work estimated to need more than H hours of compute (default {DEFAULT_MAX_HOURS:g})",
    )
    rep.add_argument(
        "--format",
        default=("csv",),
        action=_FormatsAction,
        metavar="FMT[,FMT...]",
        help="the files of every run's signals, comma-separated from csv, parquet, mat (default: csv)",
    )
    rep.add_argument(
        "--engine",
        choices=("auto", "numpy", "compiled"),
        default="auto",
        help="auto (default: a sampled-time scenario on the compiled engine, a continuous one on the NumPy "
        "reference, as its time calls for), numpy (the reference engines for every run) or compiled (Numba; "
        "sampled time: a continuous scenario runs as its 1 kHz sampled counterpart, and the report says so)",
    )
    rep.add_argument(
        "--controllers",
        nargs="+",
        default=None,
        metavar="NAME",
        help="the controllers every scenario runs (space- or comma-separated; default: each scenario's own): "
        "built-in names, or FILE.py:NAME for a controller of your own (a factory(side) -> controller in that "
        "file, as examples/own_controller.py; it runs on the numpy engine, a continuous scenario as its 1 kHz "
        "sampled counterpart)",
    )
    rep.add_argument(
        "--delay",
        type=float,
        default=None,
        metavar="MS",
        help="one-way communication delay [ms], both directions, overriding each scenario's [channel]; a "
        "continuous scenario then runs as its 1 kHz sampled counterpart",
    )
    rep.add_argument("--jitter", type=float, default=None, metavar="MS", help="jitter [ms] (as --delay)")
    rep.add_argument("--loss", type=float, default=None, metavar="P", help="packet loss probability (as --delay)")
    rep.add_argument(
        "--peer-acceleration",
        default=None,
        metavar="READING[,READING]",
        help="the delay study only: the readings of the peer's acceleration in qdd_r it runs every case under, "
        "comma-separated from filtered (a filtered difference of the late velocity) and zero (the term left "
        "out) (default: both; docs/delay.md says which result belongs to which)",
    )
    rep.add_argument(
        "--plant",
        choices=("analytic", "mujoco"),
        default=None,
        help="what simulates the true robots, overriding each scenario's plant: analytic (the model's own "
        "equations; a wall becomes a penalty wall with the environment's k and b) or mujoco (pip install "
        "'teleadapt[mujoco]'; a continuous scenario then runs as its 1 kHz sampled counterpart)",
    )
    rep.add_argument("--quiet", action="store_true", help="no progress bar")
    rep.set_defaults(func=handle)


class _FormatsAction(argparse.Action):
    """``--format csv,parquet,mat``: a tuple of known formats, none twice; a one-line error (exit 2) otherwise."""

    def __call__(self, parser, namespace, values, option_string=None):
        from .sim.result import FORMATS

        formats: list[str] = []
        for item in values.split(","):
            fmt = item.strip().lower()
            if fmt not in FORMATS:
                shown = f"unknown format {item.strip()!r}" if item.strip() else f"an empty format in {values!r}"
                sys.exit(_error(f"--format: {shown}; choose from {', '.join(FORMATS)}"))
            if fmt in formats:
                sys.exit(_error(f"--format: {fmt} given twice in {values!r}"))
            formats.append(fmt)
        setattr(namespace, self.dest, tuple(formats))


def _error(message: str) -> int:
    print(f"teleadapt reproduce: {message}", file=sys.stderr)
    return 2


def handle(args) -> int:
    """Run ``teleadapt reproduce``: validate everything, then run, keeping every finished run."""
    from .scenarios.catalog import resolve
    from .scenarios.schema import ScenarioError, load_scenario, with_duration
    from .sim.cost import CostError, check_cost, estimate_cost

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0.0):
        return _error(f"--duration must be a finite number > 0 s, got {args.duration!r}")
    if not (math.isfinite(args.max_hours) and args.max_hours > 0.0):
        return _error(f"--max-hours must be a finite number > 0, got {args.max_hours!r}")
    from .scenarios.catalog import builtin_scenarios

    controllers = _controllers(getattr(args, "controllers", None))
    if isinstance(controllers, str):
        return _error(controllers)
    own = _own_factories(controllers or ())
    if isinstance(own, str):
        return _error(own)
    if own and args.engine == "compiled":
        return _error(f"--engine {args.engine} runs the built-in controllers only; {', '.join(own)} run with numpy")
    from .delay_study import NAME as DELAY_STUDY

    if DELAY_STUDY in args.scenario:
        if len(args.scenario) > 1:
            return _error(f"--scenario {DELAY_STUDY} is a study of its own: give it alone")
        if own:
            return _error(f"--scenario {DELAY_STUDY} runs the built-in controllers only, not {', '.join(own)}")
        return _delay_study(args, controllers)
    if getattr(args, "peer_acceleration", None) is not None:
        return _error(
            f"--peer-acceleration: only the delay study (--scenario {DELAY_STUDY}) takes it; a scenario sets "
            "its own in [simulation] peer_acceleration"
        )
    paths = [resolve(p) for p in args.scenario] if args.scenario else builtin_scenarios()
    scenarios = {}
    from .sim.build import resolve_scenario

    for path in paths:  # validate (and resolve: start poses, estimates) everything before anything is written
        try:
            sc = load_scenario(path)
            if args.duration is not None:
                sc = with_duration(sc, args.duration, field="--duration")
            if controllers:
                sc = dataclasses.replace(sc, controllers=tuple(_run_name(c) for c in controllers))
            sc = _with_channel(sc, args)
            sc = _with_plant(sc, getattr(args, "plant", None), args.engine)
            if (args.engine == "compiled" or own) and sc.timing.policy == "continuous":
                from .fast.engine import as_sampled

                sc = dataclasses.replace(as_sampled(sc), title=f"{sc.title} (its 1 kHz sampled counterpart)")
            sc = resolve_scenario(sc)
        except ScenarioError as exc:
            if exc.field == "scenario":  # the file itself: its message names it
                return _error(str(exc).removeprefix("scenario: "))
            return _error(f"error in scenario {path}: {exc}")
        if sc.name in scenarios:
            return _error(f"two scenarios are named {sc.name!r}")
        scenarios[sc.name] = sc
    runs = [(sc, c) for sc in scenarios.values() for c in sc.controllers]
    try:
        check_cost([(f"{sc.name}/{c}", estimate_cost(sc)) for sc, c in runs], max_hours=args.max_hours)
    except CostError as exc:
        return _error(str(exc))
    try:
        folder = ResultsFolder.open(Path(args.out), args.format, tuple(f"{sc.name}_{c}" for sc, c in runs))
    except FolderError as exc:
        return _error(str(exc))
    with folder:
        _announce_replaced(folder, args.quiet)
        return _run_all(runs, scenarios, folder, args.quiet, args.engine, own)


def _announce_replaced(folder, quiet: bool) -> None:
    if folder.replaced and not quiet:
        print(f"teleadapt: replacing the earlier results in {folder.path} ({folder.replaced} files)", file=sys.stderr)


def _delay_study(args, controllers) -> int:
    """``--scenario delay_study``: the study of :mod:`teleadapt.delay_study` into ``--out``."""
    from .delay_study import CONTROLLERS, NAME, READINGS, run_study, study_scenarios
    from .scenarios.schema import ScenarioError

    for opt in ("delay", "jitter", "loss"):
        if getattr(args, opt, None) is not None:
            return _error(f"--{opt}: the delay study sets its own channels; give it without --{opt}")
    readings = _readings(getattr(args, "peer_acceleration", None))
    if isinstance(readings, str):
        return _error(readings)
    try:
        scenarios = study_scenarios(args.duration)
    except ScenarioError as exc:
        return _error(f"{NAME}: {exc}")
    try:
        folder = ResultsFolder.open(Path(args.out), ("csv",))
    except FolderError as exc:
        return _error(str(exc))
    with folder:
        _announce_replaced(folder, args.quiet)
        return run_study(folder, scenarios, controllers or CONTROLLERS, args.quiet, readings or READINGS)


def _readings(given: str | None) -> tuple[str, ...] | str | None:
    """``--peer-acceleration filtered,zero`` as a tuple of the delay study's readings, None when absent, or the
    message of what is wrong."""
    from .delay_study import READINGS

    if given is None:
        return None
    empty = f"give at least one reading of {', '.join(READINGS)}"
    return _known_names("--peer-acceleration", [given], READINGS, "reading", empty)


def _controllers(given) -> tuple[str, ...] | str | None:
    """``--controllers`` as a tuple of known names and ``FILE.py:NAME`` entries (controllers of the user's
    own), None when absent, or the message of what is wrong."""
    from .options import CONTROLLER_NAMES

    if given is None:
        return None
    entries = [a.strip() for arg in given for a in arg.split(",") if a.strip()]
    own = tuple(a for a in entries if ":" in a)
    return _known_names(
        "--controllers", [",".join(entries)], CONTROLLER_NAMES + own, "controller", "give at least one controller"
    )


def _run_name(entry: str) -> str:
    """The name a run of ``--controllers`` entry ``entry`` is filed under: ``FILE.py:NAME`` -> ``NAME``."""
    return entry.rpartition(":")[2]


def _own_factories(entries) -> dict[str, object] | str:
    """The factories of the ``FILE.py:NAME`` entries of ``--controllers`` by run name, loaded from their
    files, or the message of what is wrong (a missing file, a missing or non-callable name, a clash)."""
    import runpy

    from .options import CONTROLLER_NAMES

    out: dict[str, object] = {}
    for entry in entries:
        if ":" not in entry:
            continue
        path, _, name = entry.rpartition(":")
        if not path.endswith(".py") or not name.isidentifier():
            return f"--controllers: {entry!r}: a controller of your own is given as FILE.py:NAME"
        if not Path(path).is_file():
            return f"--controllers: {entry!r}: no file {path}"
        if name in CONTROLLER_NAMES or name in out:
            return f"--controllers: {entry!r}: the name {name!r} is taken; give the factory another name"
        try:
            namespace = runpy.run_path(path, run_name="teleadapt_own_controller")
        except Exception as exc:  # the user's file: any error in it is theirs, reported with its type
            return f"--controllers: {entry!r}: {path} failed to load: {type(exc).__name__}: {exc}"
        if not callable(namespace.get(name)):
            return f"--controllers: {entry!r}: {path} defines no callable {name!r}"
        out[name] = namespace[name]
    return out


def _known_names(option: str, given, known, noun: str, empty: str) -> tuple[str, ...] | str:
    """The comma-separated names of the arguments ``given`` as a tuple, each one of ``known`` and given once,
    or the message (naming ``option``) of what is wrong."""
    names = [a.strip() for arg in given for a in arg.split(",") if a.strip()]
    if not names:
        return f"{option}: {empty}"
    for i, a in enumerate(names):
        if a not in known:
            return f"{option}: unknown {noun} {a!r}; choose from {', '.join(known)}"
        if a in names[:i]:
            return f"{option}: {a!r} is given twice; list each {noun} once"
    return tuple(names)


def _with_plant(sc, plant: str | None, engine: str):
    """``sc`` on the plant ``--plant`` names (None: its own); on MuJoCo, sampled (see
    :func:`teleadapt.sim.run.mujoco_sampled`)."""

    if plant == "analytic":  # a wall stays, as the analytic plant's penalty wall
        sc = dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, kind="analytic"))
    elif plant == "mujoco":
        sc = dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, kind="mujoco"))
    if sc.plant.kind != "mujoco":
        return sc
    from .sim.run import mujoco_sampled  # with --engine compiled, compiled controllers step against MuJoCo

    return mujoco_sampled(sc)


def _with_channel(sc, args):
    """``sc`` with ``--delay``, ``--jitter``, ``--loss`` overriding its ``[channel]`` (validated as the section
    is, the error naming the option); a continuous scenario given a channel runs as its 1 kHz sampled
    counterpart, and its title says so."""
    from .scenarios.schema import ScenarioError, parse_channel

    given = {
        "delay_ms": getattr(args, "delay", None),
        "jitter_ms": getattr(args, "jitter", None),
        "loss": getattr(args, "loss", None),
    }
    if all(v is None for v in given.values()):
        return sc
    table = dataclasses.asdict(sc.channel)
    if table["burst"] is None or given["loss"] == 0.0:  # --loss 0: no loss, so no bursts of it either
        del table["burst"]
    if given["delay_ms"] is not None:
        table["delay_ms"] = table["delay_ms_slave_to_master"] = given["delay_ms"]
        table["variation_ms"] = min(table["variation_ms"], given["delay_ms"])
    for key in ("jitter_ms", "loss"):
        if given[key] is not None:
            table[key] = given[key]
    option = {"delay_ms": "--delay", "delay_ms_slave_to_master": "--delay", "jitter_ms": "--jitter", "loss": "--loss"}
    try:
        channel = parse_channel(table)
    except ScenarioError as exc:
        name = option.get(exc.field.removeprefix("channel."), exc.field)
        raise ScenarioError(name, str(exc).removeprefix(f"{exc.field}: ")) from None
    if not channel.ideal and sc.timing.policy == "continuous":
        from .fast.engine import as_sampled

        sc = dataclasses.replace(as_sampled(sc), title=f"{sc.title} (its 1 kHz sampled counterpart)")
    return dataclasses.replace(sc, channel=channel)


def _engine_of(sc, ctrl: str, engine: str, own) -> str:
    """The engine ``--engine`` gives the run of ``ctrl`` on ``sc``: ``auto`` is the compiled one for a
    built-in controller in sampled time (it agrees with the NumPy one to 1e-10: tests/fast) and the NumPy
    reference in continuous time (the compiled loop is sampled) and for a controller of one's own."""
    if engine != "auto":
        return engine
    return "compiled" if sc.timing.policy == "sampled" and ctrl not in (own or {}) else "numpy"


def _run_all(runs, scenarios, folder: ResultsFolder, quiet: bool, engine: str = "numpy", own=None) -> int:
    """Run ``runs`` (``(scenario, controller name)``) into ``folder``; ``own`` maps the names of controllers of
    the user's own to their factories."""
    from tqdm import tqdm

    from .analysis import plots
    from .analysis.metrics import summary
    from .analysis.report import render_report
    from .sim.closed_loop import SimulationError
    from .sim.run import simulate

    total = sum(sc.duration for sc, _ in runs)
    metrics: dict[str, dict] = {}
    figures: dict[str, list[str]] = {}
    finished: dict[str, list] = {}  # results of a scenario until its comparison figure is drawn
    failed: list[str] = []
    unplotted: dict[str, str] = {}  # figures that could not be drawn, and why
    done = 0.0

    def publish(status: str) -> None:
        folder.write_text("metrics.json", json.dumps(metrics, indent=2))
        folder.write_text("report.md", render_report(metrics, scenarios, figures))
        folder.set_status(status)

    bar = tqdm(
        total=total,
        unit="sim-s",
        desc="reproduce",
        disable=quiet,
        mininterval=0.5 if sys.stderr.isatty() else 5.0,
        bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} sim-s [{elapsed}<{remaining}]",
    )
    try:
        with bar, _sigterm_as_interrupt():
            for sc, ctrl in runs:
                key = f"{sc.name}/{ctrl}"
                bar.set_postfix_str(key)

                def progress(t, base=done):
                    ahead = min(base + t, total) - bar.n
                    if ahead > 0:  # solver stages step back and forth; the bar only moves forward
                        bar.update(ahead)

                failure = None
                try:
                    r = simulate(
                        sc, (own or {}).get(ctrl, ctrl), engine=_engine_of(sc, ctrl, engine, own), progress=progress
                    )
                except SimulationError as exc:
                    reason = re.sub(r"^t = [^:]* s: ", "", str(exc).removeprefix(f"{key}: "))
                    r, failure = exc.result, {"time_s": exc.time, "reason": reason}
                    failed.append(key)
                    bar.write(f"teleadapt: run {key} failed: {exc}", file=sys.stderr)
                done += sc.duration
                bar.update(max(done - bar.n, 0.0))
                metrics[key], figures[key] = _write_run(folder, sc, ctrl, r, failure, plots, summary)
                if r is not None and r.t.size > 1:
                    finished.setdefault(sc.name, []).append(r)
                if sum(k.startswith(f"{sc.name}/") for k in metrics) == len(sc.controllers) and finished.get(sc.name):
                    name = f"{sc.name}_comparison.png"
                    why = _save_figure(folder, name, plots.comparison_figure, finished.pop(sc.name))
                    if why is None:
                        figures[f"{sc.name} (comparison)"] = [name]
                    else:
                        unplotted[name] = why
                unplotted.update(metrics[key].get("figures_not_written", {}))
                publish("running")
    except KeyboardInterrupt:
        publish("interrupted")
        folder.remove_partials()
        print(
            f"\nteleadapt: interrupted; {len(metrics)} of {len(runs)} runs are kept in {folder.path}", file=sys.stderr
        )
        return 130
    except BaseException:  # a fault of teleadapt itself: the folder must not claim to be running
        publish("failed")
        raise
    publish("failed" if failed or unplotted else "complete")
    if unplotted:
        print(
            f"teleadapt: {len(unplotted)} figure(s) could not be drawn ({', '.join(unplotted)}); every run's data "
            f"and metrics are in {folder.path} (a run's figures not drawn, and why: figures_not_written)",
            file=sys.stderr,
        )
    if failed:
        print(
            f"teleadapt: {len(failed)} of {len(runs)} runs failed ({', '.join(failed)}); every run is in "
            f"{folder.path}, the failed ones marked in metrics.json and report.md",
            file=sys.stderr,
        )
    if failed or unplotted:
        return 1
    if not quiet:
        print(f"teleadapt: wrote {len(runs)} runs, metrics.json and report.md to {folder.path}")
    return 0


def _write_run(folder, sc, ctrl, r, failure, plots, summary) -> tuple[dict, list[str]]:
    """One run's data files, metrics entry and figures, in that order (``r`` may be partial, or None if nothing
    was recorded); a figure that cannot be drawn is listed with why under ``figures_not_written``."""
    import numpy as np

    stem = f"{sc.name}_{ctrl}"
    files: list[str] = []
    entry: dict = {"status": "ok" if failure is None else "failed"}
    if failure is not None:
        entry["failure"] = failure
    if r is None or r.t.size == 0:
        return entry, files
    for fmt in folder.formats:
        folder.write_result(f"{stem}.{fmt}", r, fmt)
        files.append(f"{stem}.{fmt}")
    with np.errstate(over="ignore", invalid="ignore"):  # a diverged run's metrics may overflow to inf
        entry.update(summary(r))
    entry["samples"] = int(r.t.size)
    entry["end_time_s"] = float(r.t[-1])
    figs = [("position", plots.position_figure)]
    if r["theta_hat_mk"].shape[1] or r["theta_hat_md"].shape[1]:  # a controller of one's own may estimate nothing
        figs.append(("estimates", plots.estimates_figure))
    if any(sc.master.interaction.active) or any(sc.slave.interaction.active):
        figs.append(("force", plots.force_figure))
    if "contact_s" in r.signals:
        figs.append(("contact", plots.contact_figure))
    for tag, make in figs:
        why = _save_figure(folder, f"{stem}_{tag}.png", make, r)
        if why is None:
            files.append(f"{stem}_{tag}.png")
        else:
            entry.setdefault("figures_not_written", {})[f"{stem}_{tag}.png"] = why
    return entry, files


def _save_figure(folder, name: str, make, data) -> str | None:
    """Draw ``make(data)`` into ``name``; None when written, else why not (one line; nothing else is lost).

    The figures are drawn from any data (:mod:`teleadapt.analysis.plots` clips what it cannot plot), so a
    failure here is a fault in drawing; the run's data files and metrics are written before its figures."""
    try:
        folder.save_figure(name, make(data))
    except Exception as exc:
        folder.remove_partials()
        why = f"{type(exc).__name__}: {exc}"
        print(f"teleadapt: figure {name} could not be drawn ({why})", file=sys.stderr)
        return why
    return None


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM stops a run as Ctrl-C does (finished runs kept, exit 130)."""

    def raise_interrupt(signum, frame):
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, raise_interrupt)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


class ResultsFolder:
    """The ``--out`` folder of one invocation: locked, emptied of an earlier run, written atomically.

    Every file goes through a temporary named with this process's id and is renamed into place, and is
    listed in :data:`MANIFEST` (with the invocation's status: running, complete, failed, interrupted).
    """

    def __init__(self, path: Path, lock_fd: int, replaced: int, formats: tuple[str, ...] = ("csv",)):
        self.path = path
        self.formats = tuple(formats)
        self._lock_fd = lock_fd
        self.replaced = replaced
        self.files: list[str] = []
        self._started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        self.set_status("running")

    @classmethod
    def open(cls, path: Path, formats: tuple[str, ...] = ("csv",), runs: tuple[str, ...] = ()) -> ResultsFolder:
        """Lock ``path`` (created if missing) and clear an earlier reproduce's files; raises FolderError.

        ``formats``: the files of each run's signals (:meth:`write_result`); with ``mat``, the struct name of
        every run ``<scenario>_<controller>`` of ``runs`` (:func:`~teleadapt.sim.result.mat_struct_name`)
        must be a MATLAB name, checked before anything is written."""
        import fcntl

        if "mat" in formats:
            from .sim.result import check_mat_name, mat_struct_name

            for run in runs:
                try:
                    check_mat_name(mat_struct_name(run), "struct name")
                except ValueError as exc:
                    raise FolderError(f"--format mat: {exc}") from None

        if path.exists() and not path.is_dir():
            raise FolderError(f"--out {path} is a file, not a folder")
        if path.is_dir():
            cls._manifest_or_empty(path)  # refuse a foreign folder before writing anything into it
        try:
            path.mkdir(parents=True, exist_ok=True)
            fd = os.open(path / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise FolderError(f"--out {path}: cannot write there ({exc.strerror or exc})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 64, 0).decode("ascii", "replace").strip() or "?"
            os.close(fd)
            raise FolderError(
                f"--out {path} is being written by another teleadapt reproduce (pid {holder}); "
                "wait for it or choose another folder"
            ) from None
        except OSError as exc:
            os.close(fd)
            raise FolderError(f"--out {path}: cannot lock it ({exc.strerror or exc})") from None
        try:
            replaced = cls._clear(path)
            os.ftruncate(fd, 0)
            os.pwrite(fd, str(os.getpid()).encode("ascii"), 0)
            return cls(path, fd, replaced, formats)
        except BaseException:
            os.close(fd)
            raise

    @staticmethod
    def _manifest_or_empty(path: Path) -> dict | None:
        """The manifest of an earlier reproduce in ``path``, None if it is empty or holds nothing but
        teleadapt's own lock and temporary files (a reproduce killed while writing its first manifest);
        FolderError otherwise."""
        try:
            if all(_own_leftover(p.name) for p in path.iterdir()):
                return None
            listed = json.loads((path / MANIFEST).read_text(encoding="utf-8"))
            if listed.get("tool") == "teleadapt reproduce" and isinstance(listed.get("files"), list):
                return listed
        except PermissionError as exc:
            raise FolderError(f"--out {path}: cannot read it ({exc.strerror})") from None
        except (OSError, ValueError, AttributeError):
            pass
        raise FolderError(
            f"--out {path} is not empty and is not a teleadapt results folder (it has no "
            f"{MANIFEST}); give a new or empty folder"
        )

    @classmethod
    def _clear(cls, path: Path) -> int:
        """Remove what an earlier reproduce wrote here (checked again under the lock)."""
        listed = cls._manifest_or_empty(path)
        own = {MANIFEST, "metrics.json", "report.md"} | ({str(f) for f in listed["files"]} if listed else set())
        removed = 0
        for p in path.iterdir():
            if p.name != LOCK and (p.name in own or _own_leftover(p.name)) and p.is_file():
                p.unlink()
                removed += 1
        return removed

    def __enter__(self) -> ResultsFolder:
        return self

    def __exit__(self, *exc) -> None:
        os.close(self._lock_fd)  # releases the lock

    # -- writing ------------------------------------------------------------------------------
    def _tmp(self, name: str) -> Path:
        stem, dot, ext = name.rpartition(".")
        return self.path / f".{stem}.{os.getpid()}.partial{dot}{ext}"

    def _commit(self, tmp: Path, name: str) -> None:
        os.replace(tmp, self.path / name)
        if name not in self.files and name != MANIFEST:
            self.files.append(name)

    def write_text(self, name: str, text: str) -> None:
        tmp = self._tmp(name)
        tmp.write_text(text, encoding="utf-8")
        self._commit(tmp, name)

    def write_csv(self, name: str, result) -> None:
        self.write_result(name, result, "csv")

    def write_result(self, name: str, result, fmt: str) -> None:
        """Write ``result`` as ``fmt`` (csv, parquet, mat: :meth:`Result.save`) through a temporary."""
        if not name.endswith(f".{fmt}"):
            raise ValueError(f"{name}: a {fmt} file must end in .{fmt}")
        tmp = self._tmp(name)
        if fmt == "mat":
            from .sim.result import mat_struct_name

            result.save(tmp, name=mat_struct_name(name.removesuffix(".mat")))
        else:
            result.save(tmp)
        self._commit(tmp, name)

    def save_figure(self, name: str, fig) -> None:
        import matplotlib.pyplot as plt

        tmp = self._tmp(name)
        try:
            fig.savefig(tmp, dpi=120)
        finally:
            plt.close(fig)
        self._commit(tmp, name)

    def set_status(self, status: str) -> None:
        doc = {
            "tool": "teleadapt reproduce",
            "status": status,
            "pid": os.getpid(),
            "started": self._started,
            "files": list(self.files),
        }
        self.write_text(MANIFEST, json.dumps(doc, indent=2))

    def remove_partials(self) -> None:
        for p in self.path.glob(f".*.{os.getpid()}.partial*"):
            with contextlib.suppress(OSError):
                p.unlink()
