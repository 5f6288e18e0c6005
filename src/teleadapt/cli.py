"""``teleadapt`` command line: ``reproduce``, ``check-model``, ``sweep`` and ``bench``."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

__all__ = ["main"]


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.partial")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _save_figure(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    tmp = path.with_name(f".{path.name}.partial.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    os.replace(tmp, path)


def _reproduce(args) -> int:
    from tqdm import tqdm

    from .analysis import plots
    from .analysis.metrics import summary
    from .analysis.report import render_report
    from .scenarios.catalog import builtin_scenarios, resolve
    from .scenarios.schema import ScenarioError, load_scenario
    from .sim.closed_loop import SimulationError
    from .sim.run import simulate

    paths = [resolve(p) for p in args.scenario] if args.scenario else builtin_scenarios()
    scenarios = {}
    for path in paths:  # validate everything before anything is written
        try:
            sc = load_scenario(path)
        except ScenarioError as exc:
            print(f"teleadapt: error in scenario {path}: {exc}", file=sys.stderr)
            return 2
        if sc.name in scenarios:
            print(f"teleadapt: error: two scenarios are named {sc.name!r}", file=sys.stderr)
            return 2
        scenarios[sc.name] = sc
    if args.duration is not None and not args.duration > 0:
        print(f"teleadapt: error: --duration must be > 0 s, got {args.duration}", file=sys.stderr)
        return 2

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = [(sc, c) for sc in scenarios.values() for c in sc.controllers]
    total = sum(args.duration or sc.duration for sc, _ in runs)
    metrics: dict[str, dict] = {}
    figures: dict[str, list[str]] = {}
    finished: dict[str, list] = {}  # results of a scenario until its comparison figure is drawn
    done = 0.0
    with tqdm(total=total, unit="sim-s", desc="reproduce", disable=args.quiet, mininterval=0.5 if sys.stderr.isatty() else 5.0,
              bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} sim-s [{elapsed}<{remaining}]") as bar:
        for sc, ctrl in runs:
            key = f"{sc.name}/{ctrl}"
            bar.set_postfix_str(key)

            def progress(t, base=done):
                ahead = min(base + t, total) - bar.n
                if ahead > 0:  # solver stages step back and forth; the bar only moves forward
                    bar.update(ahead)

            try:
                r = simulate(sc, ctrl, duration=args.duration, progress=progress)
            except SimulationError as exc:
                print(f"\nteleadapt: run {key} failed: {exc}", file=sys.stderr)
                print(f"teleadapt: finished runs are kept in {out}", file=sys.stderr)
                return 1
            done += r.meta["duration"]
            bar.update(max(done - bar.n, 0.0))
            stem = f"{sc.name}_{ctrl}"
            r.to_csv(out / f"{stem}.csv")
            files = [f"{stem}.csv"]
            figs = [("position", plots.position_figure(r)), ("estimates", plots.estimates_figure(r))]
            if sc.master.interaction.active != (False, False, False) or sc.slave.interaction.active != (False,) * 3:
                figs.append(("force", plots.force_figure(r)))
            for tag, fig in figs:
                _save_figure(fig, out / f"{stem}_{tag}.png")
                files.append(f"{stem}_{tag}.png")
            metrics[key] = summary(r)
            figures[key] = files
            _atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2))
            finished.setdefault(sc.name, []).append(r)
            if len(finished[sc.name]) == len(sc.controllers):
                name = f"{sc.name}_comparison.png"
                _save_figure(plots.comparison_figure(finished.pop(sc.name)), out / name)
                figures[f"{sc.name} (comparison)"] = [name]
    _atomic_write_text(out / "report.md", render_report(metrics, scenarios, figures))
    if not args.quiet:
        print(f"teleadapt: wrote {len(runs)} runs, metrics.json and report.md to {out}")
    return 0


def _check_model(args) -> int:
    """Compile a robot and print the worst residual of every identity; exit 1 when one fails."""
    from .check import check_model, load_model
    from .models.description import DescriptionError
    from .models.regressor import ParameterizationError
    from .models.urdf import URDFError

    if args.task_axes is not None and (not args.task_axes or set(args.task_axes) - set("xyz")
                                       or len(set(args.task_axes)) != len(args.task_axes)):
        print(f"teleadapt check-model: --task-axes must be distinct letters of xyz, got {args.task_axes!r}",
              file=sys.stderr)
        return 2
    try:
        axes = None if args.task_axes is None else tuple("xyz".index(c) for c in args.task_axes)
        model = load_model(args.description, args.uncertain or None, gravity=args.gravity,
                           parameterization=args.parameterization, task_axes=axes)
    except (DescriptionError, URDFError, ParameterizationError, ValueError) as exc:
        print(f"teleadapt check-model: {exc}", file=sys.stderr)
        return 2
    report = check_model(model, samples=args.samples, seed=args.seed, pinocchio=not args.no_pinocchio)
    print(report.format())
    if args.show_parameters:
        print("dynamic parameters:")
        for line in model.base_parameters():
            print(f"  {line}")
        print("kinematic parameters: " + ", ".join(model.side.theta_k_names))
    return 0 if report.ok else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="teleadapt", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser("reproduce", help="run the paper's simulation studies and write results")
    rep.add_argument("--out", default="results", help="output folder (default: ./results)")
    rep.add_argument("--scenario", action="append", default=[], metavar="NAME_OR_FILE",
                     help="a built-in scenario (contact_motion, free_motion, contact_motion_anchored) or a "
                          "scenario TOML file; repeatable; default: the paper's contact and free motion")
    rep.add_argument("--duration", type=float, default=None, metavar="S",
                     help="override every scenario's duration [s] (for quick looks)")
    rep.add_argument("--quiet", action="store_true", help="no progress bar")
    rep.set_defaults(func=_reproduce)
    chk = sub.add_parser("check-model", help="compile a robot and check its identities and Pinocchio agreement")
    chk.add_argument("description", metavar="DESCRIPTION", help="a built-in robot name or a URDF file")
    chk.add_argument("--uncertain", nargs="+", metavar="NAME", default=[],
                     help="URDF values to make uncertain: LINK.mass, LINK.mx|my|mz, LINK.ixx..izz, JOINT.x|y|z, "
                          "tool.x|y|z (default: every link's inertial values and the non-zero link translations)")
    chk.add_argument("--task-axes", default=None, metavar="AXES",
                     help="tool coordinates forming the task of a URDF, e.g. xy (default: xyz)")
    chk.add_argument("--gravity", type=float, default=9.81, help="[m/s^2] along the robot's gravity direction")
    chk.add_argument("--parameterization", default="base", choices=("base", "grouped", "paper"))
    chk.add_argument("--samples", type=int, default=20, help="random states per identity (default 20)")
    chk.add_argument("--seed", type=int, default=0)
    chk.add_argument("--no-pinocchio", action="store_true", help="skip the comparison with Pinocchio")
    chk.add_argument("--show-parameters", action="store_true",
                     help="print which physical combination each dynamic parameter is")
    chk.set_defaults(func=_check_model)
    from .sweep.cli import add_parser as add_sweep

    add_sweep(sub)
    from .bench.cli import add_parser as add_bench

    add_bench(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
