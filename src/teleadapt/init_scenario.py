"""``teleadapt init-scenario``: write a complete, commented scenario for any robot that runs as written.

What it chooses, and why (the written file says it too):

* **start poses** — the best-conditioned of a few hundred seeded joint configurations (smallest condition
  number of the true Jacobian ``J(q)``, away from the base: ``||x|| >= 0.3`` of the robot's reach); the
  master starts there, the slave ``offset`` [m] (default 2 % of the reach) away along every task axis,
  both found again by inverse kinematics from that configuration (``ik_seed``), so the file is the same
  pose whatever the IK's home;
* **believed values** — every uncertain value off its true one by ``margin`` (default 20 %): the inertial
  values below (links believed lighter), the lengths above, so that
  ``theta_hat(0) = theta(believed)`` is wrong in both the dynamics and the kinematics, as in the paper's
  studies (why lighter: :func:`_believed`);
* **gains** — ``K`` so that the fastest velocity-loop rate ``r_max = max eig(M^-1 J_hat^T K J_hat)`` at the
  start is ``RATE_TARGET`` (100 1/s): a 1 kHz controller then runs at ``r_max dt = 0.1``, well inside the
  rule ``r_max dt <= 0.35`` of :mod:`teleadapt.control.tuning`; ``alpha`` (the position-error rate of
  (17)) 1/s, slow against ``r_max``; adaptation gains ``L_d``, ``L_k`` scaled by the regressors' size at
  the start, so that the estimates move by a fraction of their error per second rather than per sample.

The scenario is then resolved (start poses, estimates, Jacobians checked) before the file is written, so
that a bad choice is an error here, not a surprise in ``reproduce``.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

__all__ = ["add_parser", "scenario_text", "RATE_TARGET"]

#: Fastest velocity-loop rate [1/s] the chosen ``K`` gives at the start (``r_max dt = 0.1`` at 1 kHz).
RATE_TARGET = 100.0


def add_parser(sub) -> None:
    p = sub.add_parser(
        "init-scenario",
        help="write a complete, commented scenario for any robot (built-in, URDF) that runs as written",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("master", metavar="MASTER", help="the master robot: a built-in name or a URDF file")
    p.add_argument("--slave", default=None, metavar="SLAVE", help="the slave robot (default: the master's)")
    p.add_argument(
        "--motion", choices=("free", "contact"), default="free", help="free motion or contact (default free)"
    )
    p.add_argument("--timing", choices=("continuous", "sampled"), default="continuous", help="default continuous")
    p.add_argument("--out", required=True, metavar="FILE.toml", help="the scenario file to write (not overwritten)")
    p.add_argument("--name", default=None, help="the scenario's name (default: from the file name)")
    p.add_argument("--uncertain", nargs="+", default=None, metavar="NAME", help="URDF values the controllers estimate")
    p.add_argument("--task-axes", default=None, metavar="AXES", help="tool coordinates of the task, e.g. xy")
    p.add_argument("--margin", type=float, default=0.2, help="relative error of every believed value (default 0.2)")
    p.add_argument("--duration", type=float, default=20.0, help="simulated time [s] (default 20)")
    p.add_argument("--gravity", type=float, default=9.81, help="[m/s^2] (default 9.81; 0 for a horizontal robot)")
    p.add_argument("--seed", type=int, default=0, help="seed of the start-pose search (default 0)")
    p.add_argument("--force", action="store_true", help="overwrite FILE.toml if it exists")
    p.set_defaults(func=handle)


def handle(args) -> int:
    from .scenarios.errors import ScenarioError

    out = Path(args.out)
    bad = [
        (out.suffix.lower() != ".toml", f"--out must name a .toml file, got {args.out!r}"),
        (out.exists() and not args.force, f"--out: {out} exists; choose another file or add --force"),
        (not (0.0 < args.margin < 0.9), f"--margin must lie in (0, 0.9), got {args.margin}"),
        (not (math.isfinite(args.duration) and args.duration > 0), f"--duration must be > 0 s, got {args.duration}"),
        (not (math.isfinite(args.gravity) and args.gravity >= 0), f"--gravity must be >= 0, got {args.gravity}"),
    ]
    axes = None
    if args.task_axes is not None:
        ok = args.task_axes and not set(args.task_axes) - set("xyz") and len(set(args.task_axes)) == len(args.task_axes)
        bad.append((not ok, f"--task-axes must be distinct letters of xyz, got {args.task_axes!r}"))
        if ok:
            axes = [("xyz").index(c) for c in args.task_axes]
    for is_bad, text in bad:
        if is_bad:
            print(f"teleadapt init-scenario: {text}", file=sys.stderr)
            return 2
    out.parent.mkdir(parents=True, exist_ok=True)
    name = args.name or "".join(c if c.isalnum() else "_" for c in out.stem)
    if not name.isidentifier():
        name = f"s_{name}"
    try:
        text = scenario_text(
            args.master,
            args.slave,
            motion=args.motion,
            timing=args.timing,
            name=name,
            uncertain=args.uncertain,
            task_axes=axes,
            margin=args.margin,
            duration=args.duration,
            gravity=args.gravity,
            seed=args.seed,
            folder=out.parent,
        )
    except (ScenarioError, ValueError) as exc:
        print(f"teleadapt init-scenario: {exc}", file=sys.stderr)
        return 2
    out.write_text(text, encoding="utf-8")
    print(f"wrote {out}: run it with  teleadapt reproduce --scenario {out}")
    return 0


def _robot_entry(spec: str, folder: Path) -> str:
    """The robot as the file names it: a built-in name, or the URDF's path relative to the file's folder."""
    from .models.catalog import ROBOTS

    if spec in ROBOTS:
        return spec
    path = Path(spec).resolve()
    try:
        return str(path.relative_to(folder.resolve()))
    except ValueError:
        import os

        return os.path.relpath(path, folder.resolve())


def _start_pose(model, p, n: int, seed: int) -> np.ndarray:
    """The best-conditioned of 400 seeded configurations whose tool is at least 0.3 reach from the base."""
    rng = np.random.default_rng(seed)
    qs = rng.uniform(-math.pi, math.pi, (400, n))
    base = model.h(np.zeros(n), p) * 0.0
    xs = np.array([model.h(q, p) for q in qs])
    reach = float(np.max(np.linalg.norm(xs - base, axis=1)))
    best, best_c = None, math.inf
    for q, x in zip(qs, xs, strict=True):
        if np.linalg.norm(x - base) < 0.3 * reach:
            continue
        s = np.linalg.svd(model.J(q, p), compute_uv=False)
        c = s[0] / s[-1] if s[-1] > 0 else math.inf
        if c < best_c:
            best, best_c = q, c
    if best is None:
        raise ValueError("no well-conditioned start pose found: the robot's task map does not move the tool")
    return best


def _believed(desc, margin: float) -> dict[str, float]:
    """Believed values: every inertial value ``margin`` below its true one (links believed lighter), every
    kinematic length ``margin`` longer.

    The signs matter once the peer's acceleration is not exact (sampled controllers, docs/architecture.md
    "peer acceleration"): on the sliding manifold the common motion of the two arms is fed back with gain
    ``1 / (a b)`` for ``J_hat_m = a J_m``, ``J_hat_s = b J_s``, and the loop through ``M_hat J_hat^-1 xdd_peer``
    with gain about ``(M_hat / M) / a`` per side: longer believed links (``a, b > 1``) and lighter believed
    links keep both below one.  Estimates off the other way make the same gains exceed one and the
    common motion grow (measured on a 3-DOF URDF arm: non-finite at 0.14 s, at 1 kHz and in continuous time
    with a filtered peer acceleration)."""
    kinematic = set(desc.kinematic)
    out = {}
    for prm in desc.parameters:
        if prm.nominal != 0.0:
            out[prm.name] = prm.nominal * (1.0 + margin if prm.name in kinematic else 1.0 - margin)
    return out


def _fmt(v: float) -> str:
    return f"{float(v):.6g}" if v != 0 else "0.0"


def _vec(vals) -> str:
    return "[" + ", ".join(_fmt(v) for v in vals) + "]"


def scenario_text(
    master: str,
    slave: str | None = None,
    *,
    motion: str = "free",
    timing: str = "continuous",
    name: str = "my_scenario",
    uncertain=None,
    task_axes=None,
    margin: float = 0.2,
    duration: float = 20.0,
    gravity: float = 9.81,
    seed: int = 0,
    folder: Path = Path("."),
) -> str:
    """The TOML text of a scenario for ``master`` (and ``slave``, default the same robot); see the module
    docstring for what is chosen.  ``folder`` is where the file will live (robot paths are written
    relative to it).  Raises :class:`~teleadapt.scenarios.errors.ScenarioError` or ``ValueError``."""
    import tomllib

    from .control.tuning import velocity_loop_rate
    from .models.model import numeric_inverse_kinematics, side_model
    from .scenarios.robots import robot_description
    from .scenarios.schema import parse_scenario
    from .sim.build import build_sides, resolve_scenario

    folder = Path(folder)
    slave = master if slave is None else slave
    entries = {tag: _robot_entry(spec, folder) for tag, spec in (("master", master), ("slave", slave))}
    descs = {
        tag: robot_description(
            spec, f"{tag}.robot", Path("."), uncertain if spec not in _builtin() else None, task_axes
        )
        for tag, spec in (("master", master), ("slave", slave))
    }
    dm, ds = descs["master"], descs["slave"]
    if not dm.gravity_direction:
        gravity = 0.0
    bare = side_model(dm, "environment", active=(False, False, False))
    p_m = bare.parameter_vector(dm.values())
    q_m = _start_pose(bare, p_m, dm.n, seed)
    x_m = bare.h(q_m, p_m)
    reach = max(float(np.linalg.norm(x_m)), 1e-3)
    offset = 0.02 * reach if dm.task_unit == "m" else 20.0
    x_s = x_m + offset
    q_s = np.array(numeric_inverse_kinematics(ds, x_s, ds.nominal(), seed=q_m))
    lines: list[str] = []
    add = lines.append
    what = dm.name if dm == ds else f"{dm.name} (master) and {ds.name} (slave)"
    add(f"# {what}: {motion} motion, written by `teleadapt init-scenario` (see its --help for the choices).")
    add("# Every value is in SI units; edit freely: `teleadapt reproduce --scenario THIS_FILE` validates it first.")
    add(f'name = "{name}"')
    add(f'title = "{what}, {motion} motion, uncertain kinematics and dynamics"')
    add(f"duration = {_fmt(duration)}                     # s")
    add('controllers = ["proposed", "baseline"]')
    add(f"gravity = {_fmt(gravity)}                      # m/s^2 along the robot's gravity direction")
    add('parameterization = "base"           # the identifiable combinations of the uncertain inertial values')
    sides = {}
    for tag, desc, q0, x0 in (("master", dm, q_m, x_m), ("slave", ds, q_s, x_s)):
        believed = _believed(desc, margin)
        sides[tag] = (desc, q0, x0, believed)
        add("")
        add(f"[{tag}]")
        add(f'robot = "{entries[tag]}"')
        if uncertain and entries[tag] not in _builtin():
            add("uncertain = [" + ", ".join(f'"{u}"' for u in uncertain) + "]")
        if task_axes is not None and entries[tag] not in _builtin():
            add(f"task_axes = {list(task_axes)}")
        add(f"x0 = {_vec(x0)}          # start [{desc.task_unit}], by inverse kinematics from ik_seed")
        add(f"ik_seed = {_vec(q0)}     # rad")
        add(f"# what the controller believes: inertial values {margin:.0%} below the true (file) ones,")
        add(f"# lengths {margin:.0%} longer (why these signs: teleadapt.init_scenario._believed)")
        add("believed = { " + ", ".join(f"{k} = {_fmt(v)}" for k, v in believed.items()) + " }")
        if motion == "contact" and tag == "master":
            add("# the operator (7): a hand of 0.5 kg on a 50 N/m, 5 N s/m grip pushing 2 N along the first axis")
            add(
                'operator = { m = 0.5, b = 5.0, k = 50.0, anchor = "initial", '
                f'force = {{ kind = "constant", value = {_vec([2.0] + [0.0] * (desc.m - 1))} }} }}'
            )
        if motion == "contact" and tag == "slave":
            add("# the environment (8): a 200 N/m, 2 N s/m spring at rest at the slave's start")
            add('environment = { m = 0.0, b = 2.0, k = 200.0, anchor = "initial" }')
    # gains: first a provisional document to size them from the resolved start
    doc = tomllib.loads(
        "\n".join(lines) + "\n[gains]\nalpha = 1.0\nK_m = 1.0\nK_s = 1.0\nL_md = 1.0\n"
        "L_sd = 1.0\nL_mk = 1.0\nL_sk = 1.0\n"
    )
    sc = resolve_scenario(parse_scenario(doc, base_dir=folder))
    ms = build_sides(sc, "proposed")
    gains = {}
    for side, spec, tag in zip(ms, (sc.master, sc.slave), "ms", strict=True):
        q = np.asarray(spec.q0, float)
        M = side.model.M(q, side.p)
        J_hat = side.model.J_k(q, np.asarray(spec.theta_hat_k0, float))
        gains[f"K_{tag}"] = RATE_TARGET / velocity_loop_rate(M, J_hat, 1.0)
        # adaptation: L ~ 1 / |Y|^2 at a unit reference motion, so the estimates respond in about a second
        n = spec.robot.n
        Y_d = side.model.Y_d(q, np.zeros(n), np.ones(n), np.ones(n))
        Y_k = side.model.Y_k(q, np.ones(n))
        gains[f"L_{tag}d"] = 1.0 / max(float(np.sum(Y_d**2)), 1e-12)
        gains[f"L_{tag}k"] = 1.0 / max(gains[f"K_{tag}"] * float(np.sum(Y_k**2)), 1e-12)
    add("")
    add("[gains]")
    add(
        f"# K_m, K_s: the fastest velocity-loop rate max eig(M^-1 J_hat^T K J_hat) at the start is {RATE_TARGET:g} 1/s,"
    )
    add("# r_max dt = 0.1 at 1 kHz (the rule r_max dt <= 0.35: teleadapt.control.tuning); alpha: position-error")
    add("# rate [1/s]; L_*d, L_*k: adaptation gains, 1/|Y|^2 of the regressors at the start (unit rates)")
    add("alpha = 1.0")
    for key in ("K_m", "K_s", "L_md", "L_sd", "L_mk", "L_sk"):
        add(f"{key} = {gains[key]:.4g}")
    add("")
    add("[timing]")
    if timing == "sampled":
        add('policy = "sampled"                # controllers at 1 kHz with zero-order-hold torques')
        add("dt = 0.001                         # s")
        add("substeps = 1")
        add("")
        add("[simulation]")
        add('peer_acceleration = "filtered"     # a sampled controller differentiates the peer\'s velocity')
        add("output_dt = 0.01")
        add("")
        add("[sensors]")
        add("encoder_counts = 1048576            # 2^20 counts per revolution")
    else:
        add('policy = "continuous"              # or "sampled" with dt = 0.001 (1 kHz)')
        add("")
        add("[simulation]")
        add("rtol = 1e-7")
        add("atol = 1e-10")
        add("output_dt = 0.01")
    add("")
    add("[claims]")
    add('convergence = "the proposed scheme drives the master-slave position error to zero"')
    text = "\n".join(lines) + "\n"
    resolve_scenario(parse_scenario(tomllib.loads(text), base_dir=folder))  # the file runs as written
    return text


def _builtin():
    from .models.catalog import ROBOTS

    return ROBOTS
