"""``teleadapt bench [--quick] [--json FILE]``."""

from __future__ import annotations

import sys
from pathlib import Path

__all__ = ["add_parser"]


def add_parser(subparsers) -> None:
    """Register the ``bench`` sub-command on an ``argparse`` subparsers object."""
    p = subparsers.add_parser(
        "bench",
        help="time the compiled controller step, runs and batches against the NumPy reference",
        description="Time the compiled controller step (2-, 3- and 6-DOF), the 40 s contact motion at 1 kHz and "
        "batches of 1 to 10,000 runs, each against the NumPy reference measured in the same run.",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="a short version (about a minute once compiled): no 6-DOF model, shorter references and "
        "batches of 1, 100 and 1000 runs",
    )
    p.add_argument("--json", default=None, metavar="FILE", help="also write the results as JSON to FILE")
    p.set_defaults(func=_bench)


def _bench(args) -> int:
    from .suite import run_suite, write_json

    if args.json is not None:
        target = Path(args.json)
        if not target.parent.exists():
            print(f"teleadapt bench: --json: the folder {target.parent} does not exist", file=sys.stderr)
            return 2
    res = run_suite(quick=args.quick, say=lambda line: print(line, flush=True))
    if args.json is not None:
        write_json(res, args.json)
        print(f"teleadapt bench: wrote {args.json}")
    return 0
