"""``teleadapt init-scenario``: write a complete, commented scenario for any robot that runs as written.

What it chooses, and why (the written file says it too):

* **start poses** — the best-conditioned of a few hundred seeded joint configurations within the joint
  limits a URDF gives (smallest condition number of the true Jacobian ``J(q)``, away from the base:
  ``||x|| >= 0.3`` of the robot's reach); the master starts there, the slave ``offset`` [m] (default 2 % of
  the reach) away along every task axis, both found again by inverse kinematics from that configuration
  (``ik_seed``; a slave of another joint count from the best-conditioned of its own seeded solutions), so
  the file is the same pose whatever the IK's home; where the check below fails, the next seed's pose is
  tried (``--tries``, default 3);
* **gravity** — 0 by default (the robots' own controllers compensate it): in free motion with nobody
  holding the master the law has no restoring term for the arms' common motion, which a gravity
  estimate's error then accelerates (docs/architecture.md, "Gravity and the common motion");
* **joint friction** — none by default (``--friction none``): a URDF's ``<dynamics>`` values are left out
  of the true robots, for the reason gravity is: the paper's law has no friction term, torque-controlled
  arms compensate their joints' friction, and the values published (often a simulator's tuning) can stop
  the arm or make it too stiff to integrate: Coulomb friction smoothed over 1 mrad/s is a damping of
  ``F_c / v_c`` (1000 N m s/rad for 1 N m) that a wrist link of 1e-4 kg m^2 turns into a mode of 1e7 1/s,
  which neither RK4 at 1 kHz (stable below about 2.8 / h) nor an explicit solver in 20 s can follow
  (:func:`friction_rate`).  ``--friction urdf`` keeps them, with ``substeps`` chosen for that mode, or
  refuses in one line where no practical number of substeps suffices;
* **believed values** — every uncertain value off its true one by ``margin`` (default 20 %) on the master
  and by half of it on the slave, above or below as keeps the loop gains through the peer smallest
  (:func:`_believed`), so that ``theta_hat(0) = theta(believed)`` is wrong in both the dynamics and the
  kinematics and the two sides believe differently, as in the paper's studies (the same signs on both
  sides: opposite ones make the kinematic gain of the common motion ``1/(ab)`` nearly one, which the
  common motion then follows undamped, amplified by ``1/|ab - 1|``);
* **gains** — ``K`` so that the fastest velocity-loop rate ``r_max = max eig(M^-1 J_hat^T K J_hat)`` at the
  start is ``RATE_TARGET`` (100 1/s): a 1 kHz controller then runs at ``r_max dt = 0.1``, well inside the
  rule ``r_max dt <= 0.35`` of :mod:`teleadapt.control.tuning`; ``alpha`` (the position-error rate of
  (17)) 1/s, slow against ``r_max``; ``L_d`` scaled by the dynamic regressor's size at the start
  (``1/|Y_d|^2`` at unit rates); ``L_k`` from the motion the start's error asks for, so that the kinematic
  estimates move within the run: ``L_k = c alpha / (K |Y_k(q0, qd_r0)|^2)`` with ``qd_r0 = J_hat^+ alpha
  (x_peer - x)`` the reference joint rates at the start (:func:`_kinematic_gain`; with ``c = 1`` the
  published arms' estimates move by a tenth to most of their error while the error decays); where the
  check fails with ``c = 1`` it is tried with ``c = 0.1`` (:data:`KINEMATIC_RESPONSES`);
* **the paper's point, measured** — the check below also runs the scheme of [6] (kinematics not
  adapted) and the written file says how far the two differ: final errors, settling times, and how far
  the kinematic estimates moved.

The scenario is then resolved (start poses, estimates, Jacobians checked) before the file is written, so
that a bad choice is an error here, not a surprise in ``reproduce``.
"""

from __future__ import annotations

import argparse
import math
import re
import sys
from pathlib import Path

import numpy as np

__all__ = ["add_parser", "scenario_text", "friction_rate", "RATE_TARGET", "FRICTION_CHOICES"]

#: What ``--friction`` may say of the true robots' joint friction.
FRICTION_CHOICES = ("none", "urdf")

#: Fastest velocity-loop rate [1/s] the chosen ``K`` gives at the start (``r_max dt = 0.1`` at 1 kHz).
RATE_TARGET = 100.0
#: The position-error rate ``alpha`` [1/s] of (18) written: slow against ``RATE_TARGET``.
ALPHA = 1.0
#: Decay rate [1/s] of a redundant arm's null-space modes under the joint damping ``k_D`` chosen for it.
NULL_RATE = 20.0
#: ``L_k K |Y_k(q0, qd_r0)|^2 / alpha`` [-]: the kinematic adaptation's rate at the start's reference motion,
#: over the rate ``alpha`` at which that motion decays.  At 1 the estimates of the published arms moved by
#: 11-86 % of their initial error in the check's run (xArm7, UR5, Kinova; at 0.1, by 1-12 %); the paper's
#: free-motion study has 12-14.  Where the estimates then become close to exact on both sides, the exact
#: algebraic loop turns singular (the two-link arm at 0.3 s, its lengths both kinematic and dynamic), so
#: :data:`KINEMATIC_RESPONSES` are tried in turn at each start pose.
KINEMATIC_RESPONSE = 1.0
#: The kinematic responses init-scenario tries at each start pose, the first whose check converges written.
KINEMATIC_RESPONSES = (KINEMATIC_RESPONSE, 0.1)
#: ``lambda h`` up to which init-scenario lets classical RK4 integrate a decaying mode ``-lambda``: a
#: margin below the real-axis boundary of its stability region, :data:`teleadapt.sim.diagnosis.RK4_LIMIT`.
RK4_STABLE = 2.0
#: At most this many RK4 substeps per sample for a stiff plant (``--friction urdf``).
MAX_SUBSTEPS = 64


def _gain_for_rate(M, J_hat, k_D: float, rate) -> float:
    """The scalar ``K`` with ``rate(M, J_hat, K, k_D) = RATE_TARGET`` (bisection in log K; the rate grows
    with ``K``)."""
    lo, hi = 1e-9, 1e9
    for _ in range(100):
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if rate(M, J_hat, mid, k_D) < RATE_TARGET else (lo, mid)
    return math.sqrt(lo * hi)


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
        "--motion",
        choices=("free",),
        default="free",
        help="free motion (contact is not offered yet: every contact scenario it wrote failed its own check)",
    )
    p.add_argument("--timing", choices=("continuous", "sampled"), default="continuous", help="default continuous")
    p.add_argument("--out", required=True, metavar="FILE.toml", help="the scenario file to write (not overwritten)")
    p.add_argument("--name", default=None, help="the scenario's name (default: from the file name)")
    p.add_argument("--uncertain", nargs="+", default=None, metavar="NAME", help="URDF values the controllers estimate")
    p.add_argument("--task-axes", default=None, metavar="AXES", help="tool coordinates of the task, e.g. xy")
    p.add_argument("--tip", default=None, metavar="LINK", help="URDF only: the link that ends the chain (the tool)")
    p.add_argument(
        "--slave-tip", default=None, metavar="LINK", help="URDF only: the slave's tip, where it differs (default --tip)"
    )
    p.add_argument(
        "--tries",
        type=int,
        default=3,
        help="start poses (seeds --seed, --seed + 1, ...) to check before giving up (default 3)",
    )
    p.add_argument(
        "--margin",
        type=float,
        default=0.2,
        help="relative error of every believed value on the master (default 0.2); the slave's is half of it",
    )
    p.add_argument(
        "--friction",
        choices=FRICTION_CHOICES,
        default="none",
        help="the true robots' joint friction: none (default: the arms' own controllers compensate it, as they "
        "do gravity) or the URDF's <dynamics> values (with RK4 substeps chosen for the stiffness they give)",
    )
    p.add_argument("--duration", type=float, default=20.0, help="simulated time [s] (default 20)")
    p.add_argument(
        "--gravity",
        type=float,
        default=0.0,
        help="[m/s^2] gravity the adaptive law compensates (default 0: the robots' own controllers compensate it, "
        "as torque-controlled arms do; with gravity and no operator holding the master, free motion has no "
        "restoring term for the arms' common motion)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the start-pose search (default 0)")
    p.add_argument("--force", action="store_true", help="overwrite FILE.toml if it exists")
    p.add_argument(
        "--no-check",
        action="store_true",
        help="write the file without first running it (by default the proposed scheme is run on it, in "
        "continuous time and at 1 kHz with encoders, and the file is written only if both converge)",
    )
    p.set_defaults(func=handle)


def _out_problem(out: Path, force: bool) -> str | None:
    """Why ``--out`` cannot be written, found before any work (None: it can): a file there without
    ``--force``, a name the file system refuses (too long, ...), or a folder that cannot be made or written
    (``/proc``, a read-only file system; probed with a temporary file, removed at once)."""
    import os
    import tempfile

    try:
        if out.exists() and not force:
            return f"--out: {out} exists; choose another file or add --force"
        where = out.parent
        while not where.exists() and where.parent != where:  # the nearest folder that exists
            where = where.parent
        if not where.is_dir():
            return f"--out {out}: cannot write in {where}, which is not a folder; choose another --out"
        fd, probe = tempfile.mkstemp(prefix=".teleadapt-probe-", suffix=".toml", dir=where)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return f"--out {out}: cannot write there ({exc.strerror or exc}); choose another --out"
    return None


def handle(args) -> int:
    from .scenarios.errors import ScenarioError

    out = Path(args.out)
    unwritable = _out_problem(out, args.force)
    bad = [
        (out.suffix.lower() != ".toml", f"--out must name a .toml file, got {args.out!r}"),
        (unwritable is not None, unwritable or ""),
        (not (0.0 < args.margin < 0.9), f"--margin must lie in (0, 0.9), got {args.margin}"),
        (args.tries < 1, f"--tries must be an integer >= 1, got {args.tries}"),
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
    failures: list[str] = []
    # each start pose with the kinematic adaptation of KINEMATIC_RESPONSES in turn: the first that converges
    attempts = [(args.seed + a, r) for a in range(1 if args.no_check else args.tries) for r in KINEMATIC_RESPONSES]
    for seed, response in attempts[:1] if args.no_check else attempts:
        try:
            text = scenario_text(
                args.master,
                args.slave,
                motion=args.motion,
                timing=args.timing,
                name=name,
                uncertain=args.uncertain,
                task_axes=axes,
                tip=args.tip,
                slave_tip=args.slave_tip,
                margin=args.margin,
                friction=args.friction,
                duration=args.duration,
                gravity=args.gravity,
                seed=seed,
                folder=out.parent,
                kinematic_response=response,
            )
        except (ScenarioError, ValueError) as exc:
            print(f"teleadapt init-scenario: {exc}", file=sys.stderr)
            return 2
        if args.no_check:
            break
        print(
            f"teleadapt init-scenario: running the proposed scheme on it, start pose of seed {seed}, kinematic "
            f"adaptation {response:g} alpha (--no-check skips this) ...",
            file=sys.stderr,
        )
        ok, lines = check_scenario_text(text, out.parent)
        if ok:
            text = text.replace(_CHECK_MARK, "\n".join(f"# checked: {line}" for line in lines), 1)
            break
        failures.append(
            f"start pose of seed {seed}, kinematic adaptation {response:g} alpha:\n    " + "\n    ".join(lines)
        )
        print(f"teleadapt init-scenario:   did not converge: {_first_failure(lines)}", file=sys.stderr)
    else:
        print(
            "teleadapt init-scenario: the scenario chosen for this robot does not converge, so it was not "
            "written:\n  " + "\n  ".join(failures) + "\n(write it anyway with --no-check and tune it by hand: "
            "docs/architecture.md, 'What init-scenario chooses')",
            file=sys.stderr,
        )
        return 1
    out.write_text(text.replace(_CHECK_MARK + "\n", ""), encoding="utf-8")
    print(f"wrote {out}: run it with  teleadapt reproduce --scenario {out}")
    return 0


def _first_failure(lines: list[str], width: int = 160) -> str:
    """The first line of a check that did not converge, cut to ``width`` characters."""
    line = next((x for x in lines if "failed at" in x or ", not below" in x), lines[0] if lines else "")
    return line if len(line) <= width else line[: width - 3] + "..."


#: Integrator steps the continuous check may take (the catalog's scenarios need 2,000-10,000).
CHECK_MAX_STEPS = 100_000

#: Where the results of :func:`check_scenario_text` go in the written file.
_CHECK_MARK = "# @check@"


def check_scenario_text(text: str, folder: Path) -> tuple[bool, list[str]]:
    """Run the proposed scheme on the scenario ``text`` (robot paths relative to ``folder``) for its whole
    duration, in continuous time and at 1 kHz with 2^20-count encoders and filtered velocities (the file's
    own timing and its counterpart); converged when both runs end with ``||x_m - x_s||`` below the
    settling threshold (1 mm, or 1 px).  The scheme of [6] then runs in the file's own timing, and one
    more line says how far the two differ (:func:`_comparison`).  Returns ``(ok, one line per run)``."""
    import dataclasses
    import tomllib

    from .analysis.metrics import settling_threshold
    from .fast.engine import as_sampled
    from .scenarios.schema import SensorSpec, TimingSpec, parse_scenario
    from .sim.build import resolve_scenario

    sc = parse_scenario(tomllib.loads(text), base_dir=folder)
    if sc.timing.policy == "sampled":
        continuous = dataclasses.replace(
            sc,
            timing=TimingSpec("continuous", 1e-3, 1, sc.timing.velocity_cutoff_hz, sc.timing.acceleration_cutoff_hz),
            simulation=dataclasses.replace(sc.simulation, peer_acceleration="exact"),
        )
        sampled = sc
    else:
        continuous = sc
        # the true plants' friction integrated stably at 1 kHz (one RK4 step per sample without friction)
        resolved = resolve_scenario(sc)
        steps, _ = stable_substeps([(s.robot, s.q0, *s.friction) for s in (resolved.master, resolved.slave)], 1e-3)
        sampled = dataclasses.replace(as_sampled(sc, substeps=steps), sensors=SensorSpec(2**20, 0.0, 0.0, False, 0))
    # a well-tuned scenario takes a few thousand integrator steps: one that needs CHECK_MAX_STEPS is too stiff
    continuous = dataclasses.replace(
        continuous, simulation=dataclasses.replace(continuous.simulation, max_steps=CHECK_MAX_STEPS)
    )
    threshold = settling_threshold(sc.task_unit, sc.settling_threshold)
    cases = {"continuous time": continuous, "1 kHz, 2^20-count encoders": sampled}
    own = "continuous time" if sc.timing.policy == "continuous" else "1 kHz, 2^20-count encoders"
    ok, lines, runs = True, [], {}
    for what, case in cases.items():
        if not ok:  # one timing that does not converge settles it: the other is not run (it costs as much)
            lines.append(f"{what}: not run")
            continue
        runs[what], line = _checked_run(case, "proposed", what, threshold, sc.task_unit)
        lines.append(line)
        ok &= runs[what] is not None and bool(runs[what].position_error[-1] < threshold)
    if ok:
        r6, line = _checked_run(cases[own], "baseline", own, threshold, sc.task_unit)
        lines.append(line.replace("the proposed scheme's", "[6]'s (kinematics not adapted)"))
        if r6 is not None:
            lines.append(_comparison(runs[own], r6, threshold, sc.task_unit))
    return ok, lines


def _checked_run(case, controller: str, what: str, threshold: float, unit: str):
    """``(result or None, one line)`` of one run of the check."""
    from .sim.closed_loop import SimulationError
    from .sim.run import simulate

    try:
        r = simulate(case, controller)
    except SimulationError as exc:
        reason = re.sub(r"^t = [^:]* s: ", "", str(exc).split(": ", 1)[-1])
        return None, f"{what}: failed at t = {exc.time:.3g} s: {reason[:300]}"
    e = r.position_error
    good = bool(e[-1] < threshold)
    return r, (
        f"{what}: the proposed scheme's |x_m - x_s| goes from {e[0]:.3g} to {e[-1]:.3g} {unit} in "
        f"{r.t[-1]:g} s" + ("" if good else f", not below {threshold:g} {unit}")
    )


def _comparison(proposed, baseline, threshold: float, unit: str) -> str:
    """One line on how far the proposed scheme and [6] differ on the same run: the final errors, when
    each settles below ``threshold``, and how far the proposed scheme's kinematic estimates moved against
    their initial error (the master's and the slave's)."""
    from .analysis.metrics import settling_time

    e_p, e_b = proposed.position_error[-1], baseline.position_error[-1]
    t_p, t_b = settling_time(proposed, threshold), settling_time(baseline, threshold)
    moved = []
    for tag in "ms":
        th = proposed[f"theta_hat_{tag}k"]
        true = np.asarray(proposed.meta[f"theta_k_true_{tag}"], float)
        error0 = float(np.linalg.norm(th[0] - true))
        step = float(np.linalg.norm(th[-1] - th[0]))
        moved.append(f"{step / error0:.0%}" if error0 > 0 else f"{step:.3g}")

    def when(t):
        return "never" if t is None else f"at {t:.3g} s"

    ratio = f"{e_b / e_p:.3g}x" if e_p > 0 else "inf x"
    return (
        f"the proposed scheme against [6]: final |x_m - x_s| {e_p:.3g} against {e_b:.3g} {unit} ([6] {ratio} "
        f"the proposed scheme's), below {threshold:g} {unit} {when(t_p)} against {when(t_b)}; the kinematic "
        f"estimates moved by {moved[0]} (master) and {moved[1]} (slave) of their initial error"
    )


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


def _joint_box(desc) -> tuple[np.ndarray, np.ndarray]:
    """Each joint's range [rad]: the URDF's ``<limit>`` where it gives one, else [-pi, pi]."""
    lo, hi = np.full(desc.n, -math.pi), np.full(desc.n, math.pi)
    for j, lim in enumerate(desc.joint_limits):
        if lim.lower is not None and lim.upper is not None and lim.lower < lim.upper:
            lo[j], hi[j] = max(lim.lower, -math.pi), min(lim.upper, math.pi)
    return lo, hi


def _start_pose(model, p, n: int, seed: int, box=None) -> np.ndarray:
    """The best-conditioned of 400 seeded configurations (within the joint limits ``box``, default
    [-pi, pi]) whose tool is at least 0.3 reach from the base."""
    rng = np.random.default_rng(seed)
    lo, hi = box if box is not None else (np.full(n, -math.pi), np.full(n, math.pi))
    qs = rng.uniform(lo, hi, (400, n))
    xs = np.array([model.h(q, p) for q in qs])
    reach = float(np.max(np.linalg.norm(xs, axis=1)))
    best, best_c = None, math.inf
    for q, x in zip(qs, xs, strict=True):
        if np.linalg.norm(x) < 0.3 * reach:
            continue
        s = np.linalg.svd(model.J(q, p), compute_uv=False)
        c = s[0] / s[-1] if s[-1] > 0 else math.inf
        if c < best_c:
            best, best_c = q, c
    if best is None:
        Js = np.array([model.J(q, p) for q in qs[:20]])
        still = [j + 1 for j in range(n) if not np.any(np.abs(Js[:, :, j]) > 1e-12 * max(np.abs(Js).max(), 1e-300))]
        names = ", ".join(str(desc_joint) for desc_joint in still)
        why = (
            f": the tool point lies on the axis of joint {names} (in chain order), which therefore never moves it;"
            " choose a tip link beyond that joint (--tip)"
            if still
            else ": the Jacobian is rank-deficient at every pose drawn (the task axes need more joints)"
        )
        raise ValueError(f"no well-conditioned start pose found{why}")
    return best


def _slave_start(desc, x_s, seed_q, seed: int) -> np.ndarray:
    """The slave's joint angles at ``x_s``: from the master's pose where the joint counts agree, else the
    best-conditioned solution from the slave's own seeded poses (its arm may be built quite differently)."""
    from .models.model import numeric_inverse_kinematics, side_model

    if seed_q is not None:
        return np.array(numeric_inverse_kinematics(desc, x_s, desc.nominal(), seed=seed_q))
    bare = side_model(desc, "environment", active=(False, False, False))
    p = bare.parameter_vector(desc.values())
    rng = np.random.default_rng(seed + 1)
    lo, hi = _joint_box(desc)
    best, best_c = None, math.inf
    for q in rng.uniform(lo, hi, (60, desc.n)):
        try:
            sol = np.array(numeric_inverse_kinematics(desc, x_s, desc.nominal(), seed=q))
        except ValueError:
            continue
        sol = (sol + math.pi) % (2 * math.pi) - math.pi  # the same pose, angles in [-pi, pi)
        if np.any(sol < lo - 1e-9) or np.any(sol > hi + 1e-9):
            continue  # outside the joint limits
        sv = np.linalg.svd(bare.J(sol, p), compute_uv=False)
        c = sv[0] / sv[-1] if sv[-1] > 0 else math.inf
        if c < best_c:
            best, best_c = sol, c
    if best is None:
        raise ValueError(f"{desc.name} cannot reach the master's start {np.round(x_s, 4).tolist()} {desc.task_unit}")
    return best


def _loop_gain(desc, q0):
    """``given -> (J J_hat^+, P)`` at the start ``q0`` [rad], ``P = J M^-1 M_hat J_hat^+`` (both (m, m)), with the
    estimates of the believed values ``given`` (see :func:`_believed`); None where ``M_hat`` is not positive
    definite."""
    from .models.model import side_model

    bare = side_model(desc, "environment", active=(False, False, False))
    q = np.asarray(q0, float)
    p_true = bare.parameter_vector(desc.values())
    J, M = bare.J(q, p_true), bare.M(q, p_true)
    Y_M = bare.Y_M(q)

    def P(given: dict):
        theta_d = bare.theta_d(bare.parameter_vector(desc.values(given)))
        M_hat = np.array([Y_M[j] @ theta_d for j in range(desc.n)]).T
        if np.linalg.eigvalsh(0.5 * (M_hat + M_hat.T))[0] <= 0.0:
            return None
        J_hat_inv = np.linalg.pinv(bare.J_k(q, desc.theta_k_values(given)))
        return J @ J_hat_inv, J @ np.linalg.solve(M, M_hat) @ J_hat_inv

    return P


#: Up to this many uncertain values every combination of signs is tried; above, coordinate descent.
EXHAUSTIVE_SIGNS = 10


def _believed(sides, margin: float) -> list[dict[str, float]]:
    """Believed values of each side ``(desc, q0)``: every non-zero uncertain value ``margin`` (the master)
    or ``margin / 2`` (the slave) above or below its true one, the signs chosen so that the loop gains
    through the peer are as far below one as these margins allow (the same signs on both sides when they
    are the same robot: the sides then believe differently, as in the paper's studies, and the
    kinematic gain of the common motion stays away from one).

    The signs matter (docs/architecture.md, "What init-scenario chooses"): on the sliding manifold the two
    arms' common motion is fed back through the kinematic gain ``J_m J_hat_m^+ J_s J_hat_s^+`` and the
    acceleration loop through ``P_m P_s``, ``P = J M^-1 M_hat J_hat^+``; where an eigenvalue of either
    reaches one the exact loop is singular (a filtered one unstable), and on the way the common motion is
    amplified by ``1 / (1 - lambda)``.  Lighter believed links shrink ``P``, a larger believed Jacobian
    both, but a length enters both (``M`` grows with it), so the signs are searched: the larger spectral
    radius of the two products at the start is minimised over the sign patterns with ``M_hat`` positive
    definite (all of them up to :data:`EXHAUSTIVE_SIGNS` values, coordinate descent from "inertial values
    low, kinematic ones high" above)."""
    import itertools

    (dm, qm), (ds, qs) = sides
    same = dm == ds
    groups = [(dm, (_loop_gain(dm, qm), _loop_gain(ds, qs) if same else None))]
    if not same:
        groups.append((ds, (_loop_gain(ds, qs), None)))
    out = []
    signs_of = []
    for desc, gains in groups:
        # a kinematic value that is zero (a tool offset the URDF does not give) is believed a tenth of the
        # robot's reach times the margin off: a tool of uncertain length on a flange
        tenth = 0.1 * _reach(desc)
        nominal = {
            prm.name: prm.nominal
            for prm in desc.parameters
            if prm.nominal != 0.0 or (prm.name in desc.kinematic and tenth > 0.0)
        }
        scale = {k: v if v != 0.0 else tenth for k, v in nominal.items()}
        names = list(nominal)
        theta_k0 = desc.theta_k_values()

        def values(signs, nominal=nominal, names=names, scale=scale):
            return {k: nominal[k] + sg * margin * scale[k] for k, sg in zip(names, signs, strict=True)}

        def cost(signs, gains=gains, values=values) -> float:
            given = values(signs)
            Pm, Ps = gains[0](given), (gains[1] or gains[0])(given)
            if Pm is None or Ps is None:
                return math.inf
            return max(float(np.max(np.abs(np.linalg.eigvals(a @ b)))) for a, b in zip(Pm, Ps, strict=True))

        start = [
            1.0 if not np.allclose(desc.theta_k_values({k: nominal[k] + margin * scale[k]}), theta_k0) else -1.0
            for k in names
        ]
        if len(names) <= EXHAUSTIVE_SIGNS:
            best = list(min(itertools.product((-1.0, 1.0), repeat=len(names)), key=cost))
        else:
            best, c_best, improved = start, cost(start), True
            while improved:
                improved = False
                for i in range(len(names)):
                    trial = [*best[:i], -best[i], *best[i + 1 :]]
                    c = cost(trial)
                    if c < c_best:
                        best, c_best, improved = trial, c, True
        if not math.isfinite(cost(best)):
            raise ValueError(f"{desc.name}: no believed values {margin:.0%} off keep the estimated inertia positive")
        signs_of.append((values, best))
    out = [values(best) for values, best in signs_of]
    if same:  # the slave: the master's signs, half the margin (values() is linear in the margin)
        values, best = signs_of[0]
        half = values([0.0] * len(best))
        out.append({k: half[k] + 0.5 * (v - half[k]) for k, v in out[0].items()})
    else:
        values, best = signs_of[1]
        half = values([0.0] * len(best))
        out[1] = {k: half[k] + 0.5 * (v - half[k]) for k, v in out[1].items()}
    return out


def friction_rate(desc, q0, viscous, coulomb, v_c: float = 1e-3) -> float:
    """The fastest decay rate [1/s] that joint friction gives the robot ``desc`` at ``q0`` [rad]: the largest
    eigenvalue of ``M(q0)^-1 diag(B_v + F_c / v_c)``, viscous ``B_v`` [N m s/rad] and Coulomb ``F_c`` [N m]
    smoothed over ``v_c`` [rad/s] (:class:`teleadapt.sim.friction.Friction`: its slope at rest)."""
    from .models.model import side_model

    bare = side_model(desc, "environment", active=(False, False, False))
    M = bare.M(np.asarray(q0, float), bare.parameter_vector(desc.values()))
    B = np.diag(np.asarray(viscous, float) + np.asarray(coulomb, float) / v_c)
    return float(np.max(np.linalg.eigvals(np.linalg.solve(M, B)).real))


def _urdf_friction(desc) -> tuple[list[float], list[float]]:
    """The URDF's ``<dynamics>`` of ``desc``'s joints: viscous [N m s/rad] and Coulomb [N m]; zeros without."""
    fr = desc.joint_friction or ()
    if not fr:
        return [0.0] * desc.n, [0.0] * desc.n
    return [float(f.damping) for f in fr], [float(f.friction) for f in fr]


def _friction_lines(desc, choice: str) -> list[str]:
    """The side's ``friction`` entry and its comment: written only where the URDF gives friction."""
    viscous, coulomb = _urdf_friction(desc)
    if not any(viscous) and not any(coulomb):
        return []
    if choice == "urdf":
        return [
            "# the URDF's <dynamics> joint friction, which the controllers do not model (--friction urdf)",
            f"friction = {{ viscous = {_vec(viscous)}, coulomb = {_vec(coulomb)} }}",
        ]
    zero = _vec([0.0] * desc.n)
    return [
        f"# the URDF's <dynamics> joint friction (viscous up to {max(viscous):g} N m s/rad, Coulomb up to "
        f"{max(coulomb):g} N m)",
        "# is left out: the paper's law has no friction term and the arm's own joint controllers compensate it,",
        "# as they do gravity (init-scenario --friction urdf keeps it)",
        f"friction = {{ viscous = {zero}, coulomb = {zero} }}",
    ]


def stable_substeps(sides, dt: float) -> tuple[int, float]:
    """``(substeps, rate)``: the RK4 substeps per sample ``dt`` [s] that integrate the fastest joint-friction
    mode of ``sides`` (``(desc, q0, viscous, coulomb)`` each) stably, ``rate dt / substeps <= RK4_STABLE``,
    and that rate [1/s] (:func:`friction_rate`)."""
    rate = max(friction_rate(desc, q0, vis, cou) for desc, q0, vis, cou in sides)
    return max(1, math.ceil(rate * dt / RK4_STABLE)), rate


def _substeps_for(desc, q0, dt: float, tag: str) -> int:
    """:func:`stable_substeps` of the URDF friction of one side; a ``ValueError`` naming the mode where
    more than :data:`MAX_SUBSTEPS` would be needed."""
    viscous, coulomb = _urdf_friction(desc)
    need, rate = stable_substeps([(desc, q0, viscous, coulomb)], dt)
    if need > MAX_SUBSTEPS:
        raise ValueError(
            f"--friction urdf: the {tag}'s URDF friction (viscous up to {max(viscous):g} N m s/rad, Coulomb up to "
            f"{max(coulomb):g} N m smoothed over 1 mrad/s) makes its fastest mode {rate:.3g} 1/s at the start "
            f"(the lightest joint inertia against that damping): RK4 at {1 / dt:g} Hz would need {need} substeps "
            f"per sample (at most {MAX_SUBSTEPS}); leave the friction out (--friction none, the default)"
        )
    return need


def _kinematic_gain(model, spec, peer, alpha: float, K: float, response: float = KINEMATIC_RESPONSE) -> float:
    """``L_k = response alpha / (K |Y_k(q0, qd_r0)|^2)`` [m^2/(N s) for lengths]: the kinematic
    adaptation's rate ``K L_k |Y_k|^2`` at the reference joint rates ``qd_r0 = J_hat^+ alpha (x_peer - x)``
    the start's error asks for is ``response alpha``, so the estimates move by a share of their
    error while that motion decays at ``alpha`` (a gain sized at unit joint rates, 1/|Y_k(q0, 1)|^2, is
    three orders of magnitude smaller for a 2 % start error, and the estimates then hardly move)."""
    q = np.asarray(spec.q0, float)
    J_hat = model.J_k(q, np.asarray(spec.theta_hat_k0, float))
    qd_r0 = np.linalg.pinv(J_hat) @ (alpha * (np.asarray(peer.x0, float) - np.asarray(spec.x0, float)))
    excitation = float(np.sum(model.Y_k(q, qd_r0) ** 2))
    return response * alpha / max(K * excitation, 1e-300)


def _reach(desc) -> float:
    """Sum of the joint translations [m] of a chain (0 for a robot that is not one)."""
    if desc.chain is None:
        return 0.0
    total = 0.0
    for jt in desc.chain.joints[1:]:
        try:
            total += math.sqrt(sum(float(v) ** 2 for v in jt.xyz))
        except TypeError:  # an uncertain translation: a symbol
            continue
    return total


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
    tip: str | None = None,
    slave_tip: str | None = None,
    margin: float = 0.2,
    friction: str = "none",
    duration: float = 20.0,
    gravity: float = 0.0,
    seed: int = 0,
    folder: Path = Path("."),
    kinematic_response: float = KINEMATIC_RESPONSE,
) -> str:
    """The TOML text of a scenario for ``master`` (and ``slave``, default the same robot); see the module
    docstring for what is chosen.  ``folder`` is where the file will live (robot paths are written
    relative to it).  Raises :class:`~teleadapt.scenarios.errors.ScenarioError` or ``ValueError``."""
    import tomllib

    from .control.tuning import velocity_loop_rate
    from .models.model import side_model
    from .scenarios.robots import robot_description
    from .scenarios.schema import parse_scenario
    from .sim.build import build_sides, resolve_scenario

    folder = Path(folder)
    slave = master if slave is None else slave
    entries = {tag: _robot_entry(spec, folder) for tag, spec in (("master", master), ("slave", slave))}
    descs = {
        tag: robot_description(
            spec,
            f"{tag}.robot",
            Path("."),
            uncertain if spec not in _builtin() else None,
            task_axes if spec not in _builtin() else None,
            tag,
            tip=(slave_tip or tip if tag == "slave" else tip) if spec not in _builtin() else None,
        )
        for tag, spec in (("master", master), ("slave", slave))
    }
    dm, ds = descs["master"], descs["slave"]
    if not dm.gravity_direction:
        gravity = 0.0
    bare = side_model(dm, "environment", active=(False, False, False))
    p_m = bare.parameter_vector(dm.values())
    q_m = _start_pose(bare, p_m, dm.n, seed, _joint_box(dm))
    x_m = bare.h(q_m, p_m)
    reach = max(float(np.linalg.norm(x_m)), 1e-3)
    offset = 0.02 * reach if dm.task_unit == "m" else 20.0
    x_s = x_m + offset
    q_s = _slave_start(ds, x_s, q_m if ds.n == dm.n else None, seed)
    lines: list[str] = []
    add = lines.append
    what = dm.name if dm == ds else f"{dm.name} (master) and {ds.name} (slave)"
    add(f"# {what}: {motion} motion, written by `teleadapt init-scenario` (see its --help for the choices).")
    add("# Every value is in SI units; edit freely: `teleadapt reproduce --scenario THIS_FILE` validates it first.")
    add(_CHECK_MARK)
    add(f'name = "{name}"')
    add(f'title = "{what}, {motion} motion, uncertain kinematics and dynamics"')
    add(f"duration = {_fmt(duration)}                     # s")
    add('controllers = ["proposed", "baseline"]')
    add(f"gravity = {_fmt(gravity)}                      # m/s^2 along the robot's gravity direction")
    if gravity == 0.0 and dm.gravity_direction:
        add("# 0: the robots' own controllers compensate gravity (torque mode, as Panda and UR arms provide). With")
        add("# gravity the adaptive law compensates it, and in free motion with nobody holding the master nothing in")
        add("# (17)-(29) restores the arms' common motion: the estimate's gravity error accelerates both arms alike")
        add("# (docs/architecture.md, 'Gravity and the common motion').")
    add('parameterization = "base"           # the identifiable combinations of the uncertain inertial values')
    sides = {}
    believed_all = _believed(((dm, q_m), (ds, q_s)), margin)
    sides_info = (("master", dm, q_m, x_m, believed_all[0]), ("slave", ds, q_s, x_s, believed_all[1]))
    substeps = 1
    for tag, desc, q0, x0, believed in sides_info:
        sides[tag] = (desc, q0, x0, believed)
        if friction == "urdf":  # the check runs the file at 1 kHz too, whatever its timing
            substeps = max(substeps, _substeps_for(desc, q0, 1e-3, tag))
        add("")
        add(f"[{tag}]")
        add(f'robot = "{entries[tag]}"')
        if uncertain and entries[tag] not in _builtin():
            add("uncertain = [" + ", ".join(f'"{u}"' for u in uncertain) + "]")
        if task_axes is not None and entries[tag] not in _builtin():
            add(f"task_axes = {list(task_axes)}")
        side_tip = (slave_tip or tip) if tag == "slave" else tip
        if side_tip is not None and entries[tag] not in _builtin():
            add(f'tip = "{side_tip}"                     # the link whose origin is the tool point')
        add(f"x0 = {_vec(x0)}          # start [{desc.task_unit}], by inverse kinematics from ik_seed")
        add(f"ik_seed = {_vec(q0)}     # rad")
        lines.extend(_friction_lines(desc, friction))
        side_margin = margin if tag == "master" else margin / 2
        add(f"# what the controller believes: every uncertain value {side_margin:.0%} off its true (file) value, above")
        add("# or below as keeps the loop gains through the peer smallest (teleadapt.init_scenario._believed)")
        add("believed = { " + ", ".join(f"{k} = {_fmt(v)}" for k, v in believed.items()) + " }")
    # gains: first a provisional document to size them from the resolved start
    doc = tomllib.loads(
        "\n".join(lines) + "\n[gains]\nalpha = 1.0\nK_m = 1.0\nK_s = 1.0\nL_md = 1.0\n"
        "L_sd = 1.0\nL_mk = 1.0\nL_sk = 1.0\n"
    )
    sc = resolve_scenario(parse_scenario(doc, base_dir=folder))
    ms = build_sides(sc, "proposed")
    gains = {}
    redundant = dm.m < dm.n or ds.m < ds.n
    # a redundant arm: its null-space motion is held by a null-space term towards the start posture and
    # damped by -k_D s (the law's task feedback does not see it), k_D making those modes decay at
    # NULL_RATE; K then fills the rest of the rate budget
    k_D = 0.0
    if redundant:
        k_D = min(
            NULL_RATE * float(np.linalg.eigvalsh(side.model.M(np.asarray(spec.q0, float), side.p))[0])
            for side, spec in zip(ms, (sc.master, sc.slave), strict=True)
        )
    for side, spec, tag in zip(ms, (sc.master, sc.slave), "ms", strict=True):
        q = np.asarray(spec.q0, float)
        M = side.model.M(q, side.p)
        J_hat = side.model.J_k(q, np.asarray(spec.theta_hat_k0, float))
        gains[f"K_{tag}"] = _gain_for_rate(M, J_hat, k_D, velocity_loop_rate)
        # dynamic adaptation: L ~ 1 / |Y_d|^2 at a unit reference motion, the estimates responding in about
        # a second; kinematic adaptation: from the start's reference motion (_kinematic_gain)
        n = spec.robot.n
        Y_d = side.model.Y_d(q, np.zeros(n), np.ones(n), np.ones(n))
        gains[f"L_{tag}d"] = 1.0 / max(float(np.sum(Y_d**2)), 1e-12)
        peer = sc.slave if tag == "m" else sc.master
        gains[f"L_{tag}k"] = _kinematic_gain(side.model, spec, peer, ALPHA, gains[f"K_{tag}"], kinematic_response)
    add("")
    add("[gains]")
    add(
        f"# K_m, K_s: the fastest velocity-loop rate max eig(M^-1 J_hat^T K J_hat) at the start is {RATE_TARGET:g} 1/s,"
    )
    add("# r_max dt = 0.1 at 1 kHz (the rule r_max dt <= 0.35: teleadapt.control.tuning); alpha: position-error")
    add("# rate [1/s]; L_*d: 1/|Y_d|^2 at the start (unit rates); L_*k: K L_k |Y_k|^2 = " + f"{kinematic_response:g}")
    add("# alpha at the start's reference motion, so that the kinematic estimates move within the run")
    add(f"alpha = {_fmt(ALPHA)}")
    if redundant:
        add("null_space_gain = 1.0                # 1/s: a redundant arm's null-space motion pulled towards q_null")
        if dm.n == ds.n:
            add(f"q_null = {_vec(q_m)}   # rad: the master's start posture")
        else:
            add(f"q_null_m = {_vec(q_m)}   # rad: the master's start posture")
            add(f"q_null_s = {_vec(q_s)}   # rad: the slave's start posture")
        add(f"joint_damping = {k_D:.4g}             # N m s/rad: null-space modes decay at {NULL_RATE:g} 1/s")
    for key in ("K_m", "K_s", "L_md", "L_sd", "L_mk", "L_sk"):
        add(f"{key} = {gains[key]:.4g}")
    add("")
    add("[timing]")
    if timing == "sampled":
        add('policy = "sampled"                # controllers at 1 kHz with zero-order-hold torques')
        add("dt = 0.001                         # s")
        stiff = "" if substeps == 1 else "              # RK4 steps per sample, for the URDF friction's stiffness"
        add(f"substeps = {substeps}{stiff}")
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
