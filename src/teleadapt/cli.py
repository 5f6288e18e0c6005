"""``teleadapt`` command line: ``reproduce``, ``check-model``, ``init-scenario``, ``sweep`` and ``bench``."""

from __future__ import annotations

import argparse
import os
import sys

__all__ = ["main"]


def _check_model(args) -> int:
    """Compile a robot and print the worst residual of every identity; exit 1 when one fails."""
    from .check import check_model, load_model
    from .models.description import DescriptionError
    from .models.regressor import ParameterizationError
    from .models.urdf import URDFError

    if args.task_axes is not None and (
        not args.task_axes or set(args.task_axes) - set("xyz") or len(set(args.task_axes)) != len(args.task_axes)
    ):
        print(
            f"teleadapt check-model: --task-axes must be distinct letters of xyz, got {args.task_axes!r}",
            file=sys.stderr,
        )
        return 2
    import math

    for bad, text in (
        (args.samples < 1, f"--samples must be an integer >= 1, got {args.samples}"),
        (args.seed < 0, f"--seed must be an integer >= 0, got {args.seed}"),
        (not math.isfinite(args.gravity), f"--gravity must be a finite number [m/s^2], got {args.gravity}"),
    ):
        if bad:
            print(f"teleadapt check-model: {text}", file=sys.stderr)
            return 2
    from .models.numeric_chain import symbolic_cost_note
    from .robot import load_description

    try:
        axes = None if args.task_axes is None else tuple("xyz".index(c) for c in args.task_axes)
        desc = load_description(args.description, args.uncertain or None, axes, args.tip)
        note = symbolic_cost_note(desc, args.parameterization)
        if note:
            print(f"teleadapt check-model: {note}", file=sys.stderr, flush=True)
        model = load_model(desc, gravity=args.gravity, parameterization=args.parameterization)
    except (DescriptionError, URDFError, ParameterizationError, ValueError, ArithmeticError) as exc:
        print(f"teleadapt check-model: {exc}", file=sys.stderr)  # ArithmeticError: a model the numbers break
        return 2
    except (RecursionError, MemoryError) as exc:
        print(
            f"teleadapt check-model: the symbolic model of {args.description} is too large to compile "
            f"({type(exc).__name__}); keep the geometry known (the default uncertainty, 'inertial' and 'tool') "
            "for a numeric model",
            file=sys.stderr,
        )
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
    from .reproduce import add_parser as add_reproduce

    add_reproduce(sub)
    chk = sub.add_parser("check-model", help="compile a robot and check its identities and Pinocchio agreement")
    chk.add_argument("description", metavar="DESCRIPTION", help="a built-in robot name or a URDF file")
    chk.add_argument(
        "--uncertain",
        nargs="+",
        metavar="NAME",
        default=[],
        help="URDF values to make uncertain: the groups inertial, translations, tool, or LINK.mass, "
        "LINK.mx|my|mz, LINK.ixx..izz, JOINT.x|y|z, tool.x|y|z; LINK is a moving link's URDF name or "
        "link1..linkN in chain order, JOINT a joint's URDF name (default: inertial tool; every value the "
        "dynamics depend on must be uncertain, e.g. inertial tool.x)",
    )
    chk.add_argument(
        "--task-axes",
        default=None,
        metavar="AXES",
        help="tool coordinates forming the task of a URDF, e.g. xy (default: xyz)",
    )
    chk.add_argument(
        "--tip",
        default=None,
        metavar="LINK",
        help="URDF link whose origin is the tool point; the chain runs from the root to it (default: the "
        "end of the longest chain of revolute joints)",
    )
    chk.add_argument("--gravity", type=float, default=9.81, help="[m/s^2] along the robot's gravity direction")
    chk.add_argument("--parameterization", default="base", choices=("base", "grouped", "paper"))
    chk.add_argument("--samples", type=int, default=20, help="random states per identity (default 20)")
    chk.add_argument("--seed", type=int, default=0)
    chk.add_argument("--no-pinocchio", action="store_true", help="skip the comparison with Pinocchio")
    chk.add_argument(
        "--show-parameters", action="store_true", help="print which physical combination each dynamic parameter is"
    )
    chk.set_defaults(func=_check_model)
    from .init_scenario import add_parser as add_init

    add_init(sub)
    from .sweep.cli import add_parser as add_sweep

    add_sweep(sub)
    from .bench.cli import add_parser as add_bench

    add_bench(sub)
    from .play.cli import add_parser as add_play

    add_play(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except BrokenPipeError:  # the reader went away (`teleadapt check-model ... | head`): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
