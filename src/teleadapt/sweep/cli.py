"""``teleadapt sweep SCENARIO --vary NAME=SPEC ... [--runs N] [--seed S] [--scheduler ADDRESS]``.

A Monte Carlo / grid study of one scenario.  Every run's scenario is checked before anything starts;
the runs go to an embedded local Dask cluster (or to an existing one with ``--scheduler``), and their
metrics land chunk by chunk in ``DIR/parts``; at the end they are combined into
``DIR/results.parquet`` and summarised in ``DIR/summary.md`` and ``DIR/summary.png``.  Rerunning an
interrupted sweep with the same arguments computes only the runs that are missing.

Before anything starts, every run's scenario, the scheduler address, the output folder and the cost
(closed-loop steps, and the compute time they take, against ``--max-hours``) are checked.

Exit status: 0 done, 1 a run or the cluster failed, 2 bad input, 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["DEFAULT_CHUNK_SIZE", "add_parser", "main"]

#: Runs per task (and per part file) unless ``--chunk-size`` says otherwise.
DEFAULT_CHUNK_SIZE = 8

_EPILOG = """\
NAME is a dotted path of a number in the scenario's TOML document, with list indices:
  gains.alpha, gains.K_m, master.parameters.m1, master.theta_hat_k0[1], slave.environment.k, duration;
  both.NAME sets master.NAME and slave.NAME to the same value.
SPEC is uniform(a,b), loguniform(a,b), normal(mu,sigma) (random: --runs draws per grid point),
  grid(a,b,n) (n values from a to b) or list(v1,v2,...).  Grid and list specs form a Cartesian
  product; total runs = product of their sizes x --runs (default 1 with only grid/list specs, 100
  with a random one).
"""


def add_parser(subparsers) -> None:
    """Register the ``sweep`` sub-command on an ``argparse`` subparsers object."""
    p = subparsers.add_parser(
        "sweep",
        help="a Monte Carlo / grid study of a scenario on a Dask cluster",
        description=__doc__.split("\n\n")[1],
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", metavar="SCENARIO", help="a built-in scenario name or a scenario TOML file")
    p.add_argument(
        "--vary",
        action="append",
        required=True,
        metavar="NAME=SPEC",
        help="a scenario value and how to vary it; repeatable",
    )
    p.add_argument(
        "--runs",
        type=int,
        default=None,
        metavar="N",
        help="random draws per grid point (default: 1 with only grid/list specs, else 100)",
    )
    p.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the random draws (default 0)")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="an existing Dask scheduler, e.g. tcp://host:8786 (default: an embedded local cluster)",
    )
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default: sweeps/<scenario name>)")
    p.add_argument(
        "--controllers",
        nargs="+",
        default=None,
        metavar="NAME",
        help="controllers to compare (default: the scenario's)",
    )
    p.add_argument(
        "--duration", type=float, default=None, metavar="S", help="override every run's duration [s] (for quick looks)"
    )
    p.add_argument(
        "--chunk-size",
        type=int,
        default=None,
        metavar="K",
        help=f"runs per task and per part file (default {DEFAULT_CHUNK_SIZE}; a resumed sweep keeps its own)",
    )
    from ..sim.cost import DEFAULT_MAX_HOURS  # a small module: the CLI stays cheap to build

    p.add_argument(
        "--max-hours",
        type=float,
        default=None,
        metavar="H",
        help="refuse a sweep whose estimated compute time (all runs and controllers, summed over the "
        f"workers) exceeds H hours (default {DEFAULT_MAX_HOURS:g})",
    )
    p.add_argument("--overwrite", action="store_true", help="discard a different sweep found in DIR")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=handle)


def handle(args) -> int:
    """Run ``teleadapt sweep``; messages for the user go to stderr, the summary to stdout."""
    from .spec import SweepError

    try:
        return _sweep(args)
    except SweepError as exc:
        print(f"teleadapt sweep: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # writing the output folder failed
        print(f"teleadapt sweep: failed: {exc}", file=sys.stderr)
        return 1


def _sweep(args) -> int:
    import math

    from .spec import SweepError, base_document, check_batched, check_runs, check_scheduler_address, make_plan

    if args.scheduler is not None:  # its form now; whether it answers once everything else is checked
        check_scheduler_address(args.scheduler)
    if args.max_hours is not None and not (math.isfinite(args.max_hours) and args.max_hours > 0.0):
        raise SweepError(f"--max-hours must be a finite number > 0, got {args.max_hours!r}")

    from ..analysis.metrics import settling_threshold
    from ..scenarios.catalog import BUILTIN_SCENARIOS, resolve
    from ..scenarios.schema import ScenarioError, parse_scenario, read_scenario_text
    from ..sim.cost import DEFAULT_MAX_HOURS
    from .evaluate import METRICS
    from .runner import SchedulerLost
    from .store import PARTS, Store, chunk_ranges, identity_of

    max_hours = DEFAULT_MAX_HOURS if args.max_hours is None else args.max_hours
    path = resolve(args.scenario)
    try:
        text = read_scenario_text(path)
    except ScenarioError as exc:
        try:
            missing = not path.exists()
        except OSError:  # a name the file system refuses (too long, ...): the message says so
            missing = False
        hint = f"; give a scenario file or one of {list(BUILTIN_SCENARIOS)}" if missing else ""
        raise SweepError(f"cannot read the scenario {args.scenario!r}: {str(exc).split(': ', 1)[-1]}{hint}") from None
    requested = None if args.controllers is None else [c for a in args.controllers for c in a.split(",") if c]
    base = base_document(text, controllers=requested, duration=args.duration, base_dir=path.parent)
    sc = parse_scenario(base)
    check_batched(sc, sc.name, f"teleadapt reproduce --scenario {args.scenario}")
    plan = make_plan(args.vary, base, runs=args.runs, seed=args.seed)
    if args.duration is not None and "duration" in plan.names:
        raise SweepError("--duration and --vary duration=... contradict each other; give one of them")
    if args.chunk_size is not None and args.chunk_size < 1:
        raise SweepError(f"--chunk-size must be an integer >= 1, got {args.chunk_size}")
    check_runs(plan, base, args.scenario)
    controllers = tuple(sc.controllers)
    estimate = _check_cost(sc, plan, controllers, max_hours)
    if not args.quiet:
        print(f"teleadapt sweep: {estimate}", file=sys.stderr)
    out = Path(args.out) if args.out else Path("sweeps") / sc.name
    identity = identity_of(
        text, [(v.name, v.spec) for v in plan.varies], plan.runs, plan.seed, list(controllers), args.duration
    )
    store = Store(out, identity, plan.names, METRICS, controllers)
    state = store.check(overwrite=args.overwrite)
    unit = sc.task_unit
    info = {
        "scenario": sc.name,
        "scenario_file": str(path),
        "n_runs": plan.n_runs,
        "runs": plan.runs,
        "seed": plan.seed,
        "vary": [[v.name, v.spec] for v in plan.varies],
        "controllers": list(controllers),
        "duration": args.duration,
        "task_unit": unit,
        "threshold": settling_threshold(unit),
        "columns": ["run_id", "controller", *plan.names, *METRICS],
    }
    rebuild = False
    if state == "complete":
        problem = store.results_problem(plan.n_runs)
        if problem is None:
            return _report(store, info, args, already=True)
        chunks = chunk_ranges(plan.n_runs, store.chunk_size(DEFAULT_CHUNK_SIZE))
        if store.finished_chunks(chunks) != set(range(len(chunks))):
            raise SweepError(
                f"{store.results_path} is corrupt ({problem}) and the parts in {out / PARTS} are "
                "incomplete; pass --overwrite to discard this sweep and compute it again"
            )
        print(
            f"teleadapt sweep: {store.results_path} is corrupt ({problem}); rebuilding it from {out / PARTS}",
            file=sys.stderr,
        )
        state, rebuild = "resume", True
    store.check_writable()  # before any run: an output folder that cannot be written is bad input

    chunk_size = args.chunk_size or DEFAULT_CHUNK_SIZE
    if state == "resume":
        chunk_size = store.chunk_size(chunk_size)
        if args.chunk_size is not None and args.chunk_size != chunk_size:
            print(f"teleadapt sweep: resuming with the sweep's chunk size {chunk_size}", file=sys.stderr)
    info["chunk_size"] = chunk_size
    chunks = chunk_ranges(plan.n_runs, chunk_size)
    done = store.finished_chunks(chunks) if state == "resume" else set()
    remaining = {k: r for k, r in enumerate(chunks) if k not in done}
    done_runs = plan.n_runs - sum(len(r) for r in remaining.values())
    if done_runs and not rebuild:
        print(f"teleadapt sweep: resuming {out}: {done_runs} of {plan.n_runs} runs already done", file=sys.stderr)

    if remaining:
        try:
            _compute(store, info, args, base, plan, remaining, controllers, done_runs)
        except KeyboardInterrupt:
            print(
                f"\nteleadapt sweep: interrupted; the finished runs are kept in {out}; rerun the same command "
                "to compute the rest",
                file=sys.stderr,
            )
            return 130
        except SweepError:
            raise
        except SchedulerLost as exc:
            kept = sum(len(chunks[k]) for k in store.finished_chunks(chunks))
            print(
                f"\nteleadapt sweep: {exc}; the {kept} finished runs of {plan.n_runs} are kept in {out}; rerun the "
                "same command, with a scheduler there, to compute the rest",
                file=sys.stderr,
            )
            return 1
        except Exception as exc:  # a run, the cluster or the disk failed
            print(f"\nteleadapt sweep: failed: {type(exc).__name__}: {exc}", file=sys.stderr)
            print(
                f"teleadapt sweep: the finished runs are kept in {out}; rerun the same command to resume",
                file=sys.stderr,
            )
            return 1
    else:
        store.create(info)
    store.finish(len(chunks), info)
    return _report(store, info, args, already=False)


def _check_cost(sc, plan, controllers, max_hours: float) -> str:
    """The estimated work of the sweep, in words; a :class:`SweepError` before anything starts when its
    compute time exceeds ``max_hours``.

    The estimate is :func:`teleadapt.sim.cost.estimate_cost` of the compiled loop, a lower bound per
    closed-loop step.  The batch engine keeps metrics only: its memory per run is two state buffers of a
    few kB whatever the duration, so time, not memory, is what can run out.
    """
    from collections import Counter

    from ..fast.engine import as_sampled
    from ..sim.cost import estimate_cost
    from .spec import SweepError

    if "duration" in plan.names:
        durations = Counter(float(v) for v in plan.values[:, plan.names.index("duration")])
    else:
        durations = Counter({float(sc.duration): plan.n_runs})
    sampled = as_sampled(sc)
    costs = [
        estimate_cost(sampled, T, engine="compiled", runs=count * len(controllers), record=False)
        for T, count in durations.items()
    ]
    steps = sum(c.steps * c.runs for c in costs)
    hours = sum(c.seconds for c in costs) / 3600.0
    span = f"{min(durations):g} s" if len(durations) == 1 else f"{min(durations):g} to {max(durations):g} s"
    count = f"{steps:,}" if steps < 10**15 else f"{float(steps):.3g}"
    what = (
        f"{plan.n_runs:,} run(s) x {len(controllers)} controller(s) of {span} at {sampled.timing.dt:g} s "
        f"samples: {count} closed-loop steps, at least {_hours(hours)} of compute"
    )
    if hours > max_hours:
        raise SweepError(
            f"this sweep is {what}, over the limit of --max-hours {max_hours:g}; shorten the "
            "duration, make fewer runs, or raise --max-hours"
        )
    return what


def _hours(h: float) -> str:
    if h >= 1.0:
        return f"{h:,.3g} h"
    if h * 60.0 >= 1.0:
        return f"{h * 60.0:.3g} min"
    return f"{h * 3600.0:.3g} s"


def _compute(store, info, args, base, plan, remaining, controllers, done_runs) -> None:
    from tqdm import tqdm

    from ..scenarios.schema import parse_scenario
    from .evaluate import warm_up
    from .runner import dask_client, run_chunks

    with dask_client(args.scheduler) as client:  # connect before anything is written
        store.create(info, overwrite=args.overwrite)
        if not args.quiet:
            print("teleadapt sweep: loading the compiled loop (compiled on first use only)", file=sys.stderr)
        warm_up(parse_scenario(base), controllers)  # workers on this machine then load it from the cache
        with tqdm(
            total=plan.n_runs,
            initial=done_runs,
            unit="run",
            desc=f"sweep {info['scenario']}",
            disable=args.quiet,
            mininterval=0.5 if sys.stderr.isatty() else 5.0,
        ) as bar:

            def on_chunk(k, rows):
                store.write_part(k, rows)
                bar.update(len(remaining[k]))

            run_chunks(client, base, plan.varies, plan.values, remaining, controllers, on_chunk)


def _report(store, info, args, already: bool) -> int:
    from .summary import write_summary

    table = store.read_results()
    summary_md = store.root / "summary.md"
    text = None
    if already and summary_md.exists() and (store.root / "summary.png").exists():
        try:
            text = summary_md.read_text(encoding="utf-8").rstrip("\n")
        except (OSError, UnicodeDecodeError):
            text = None  # damaged: written again
    if text is None:
        text = write_summary(store.root, table, info)
    print(text)
    print(
        f"\n{'already complete: ' if already else ''}{store.results_path} ({table.num_rows} rows), "
        f"{store.root / 'summary.png'}"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m teleadapt.sweep.cli sweep ...``: the sub-command on its own parser."""
    parser = argparse.ArgumentParser(prog="teleadapt")
    add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
