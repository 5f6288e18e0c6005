"""``teleadapt init-scenario`` on every arm URDF that example-robot-data ships: the table of
docs/published-arms.md.

    python examples/published_arms.py [--duration 20] [--jobs 2] > docs/published-arms-table.md

Each arm runs in its own process, exactly as a user types it (``--timing sampled``, the tip a user would
pick where the file leaves it ambiguous); a row says the chain init-scenario modelled (joints, tip and
the rule that chose it), whether the check converged or the one-line reason it refused, the final
``|x_m - x_s|`` in continuous time and at 1 kHz, and how far the proposed scheme and [6] differ.
``tests/cli/test_published_arms.py`` runs the same over a shorter duration.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import re
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROBOTS = Path(
    str(
        importlib.metadata.distribution("example-robot-data").locate_file(
            "cmeel.prefix/share/example-robot-data/robots"
        )
    )
)

#: Every fixed-base arm URDF of example-robot-data (humanoids, quadrupeds, hands and flying bases left
#: out), with the options a user would add: the task axes of a planar arm, and the tip where the file
#: has two equally long chains and no SRDF to choose (the UR arms: ``ee_link`` and ``tool0``; ``tool0``
#: is ROS-Industrial's tool flange).
ARMS: dict[str, tuple[str, ...]] = {
    "asr_twodof_description/urdf/TwoDofs.urdf": ("--task-axes", "xy"),
    "double_pendulum_description/urdf/double_pendulum.urdf": ("--task-axes", "yz"),
    "double_pendulum_description/urdf/double_pendulum_continuous.urdf": ("--task-axes", "yz"),
    "double_pendulum_description/urdf/double_pendulum_simple.urdf": ("--task-axes", "yz"),
    "finger_edu_description/robots/finger_edu.urdf": (),
    "kinova_description/robots/kinova.urdf": (),
    "panda_description/urdf/panda.urdf": (),
    "panda_description/urdf/panda_collision.urdf": (),
    "so_arm_description/urdf/so100.urdf": (),
    "so_arm_description/urdf/so101.urdf": (),
    "talos_data/robots/talos_left_arm.urdf": (),
    "ur_description/urdf/ur3.urdf": (),
    "ur_description/urdf/ur3_robot.urdf": ("--tip", "tool0"),
    "ur_description/urdf/ur3_joint_limited_robot.urdf": ("--tip", "tool0"),
    "ur_description/urdf/ur3_gripper.urdf": ("--tip", "tool0"),
    "ur_description/urdf/ur5_robot.urdf": ("--tip", "tool0"),
    "ur_description/urdf/ur5_joint_limited_robot.urdf": ("--tip", "tool0"),
    "ur_description/urdf/ur5_gripper.urdf": ("--tip", "tool0"),
    "ur_description/urdf/ur10_robot.urdf": ("--tip", "tool0"),
    "ur_description/urdf/ur10_joint_limited_robot.urdf": ("--tip", "tool0"),
    "xarm_description/urdf/xarm7.urdf": (),
    "z1_description/urdf/z1.urdf": (),
}


@dataclass(frozen=True)
class ArmRun:
    """What init-scenario did with one arm: its exit status, the chain it modelled (None where the URDF
    is refused), the ``# checked:`` lines it wrote, or its one-line refusal (``stderr``)."""

    file: str
    code: int
    joints: int | None
    tip: str | None
    tip_source: str | None
    checked: tuple[str, ...]
    stderr: str

    def final_errors(self) -> list[float]:
        """The proposed scheme's final ``|x_m - x_s|`` [m], continuous then 1 kHz."""
        return [
            float(m)
            for m in re.findall(r"the proposed scheme's \|x_m - x_s\| goes from \S+ to (\S+) m", " ".join(self.checked))
        ]


def run_arm(file: str, duration: float, folder: Path) -> ArmRun:
    """``teleadapt init-scenario ROBOTS/file --timing sampled --duration duration`` in a fresh process."""
    from teleadapt.models.urdf import URDFError, load_urdf

    extra = ARMS[file]
    out = folder / (Path(file).stem + ".toml")
    cmd = [sys.executable, "-m", "teleadapt.cli", "init-scenario", str(ROBOTS / file), "--timing", "sampled"]
    cmd += ["--duration", f"{duration:g}", "--force", "--out", str(out), *extra]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    tip = dict(zip(extra[::2], extra[1::2], strict=True)).get("--tip")
    try:
        ch = load_urdf(ROBOTS / file, tip=tip)
        joints, tip, source = len(ch.joints), ch.tip, ch.tip_source
    except URDFError:
        joints, source = None, None
    checked = (
        tuple(ln[len("# checked: ") :] for ln in out.read_text().splitlines() if ln.startswith("# checked: "))
        if out.exists()
        else ()
    )
    lines = [ln for ln in proc.stderr.splitlines() if not ln.startswith("teleadapt init-scenario: running")]
    return ArmRun(file, proc.returncode, joints, tip, source, checked, "\n".join(lines))


def run_all(duration: float, jobs: int) -> list[ArmRun]:
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(lambda f: run_arm(f, duration, Path(tmp)), ARMS))


def table(runs: list[ArmRun]) -> str:
    rows = [
        "| robot (URDF) | joints | tip (chosen by) | converged | final error, continuous / 1 kHz | "
        "proposed against [6] |",
        "|---|---|---|---|---|---|",
    ]
    for r in runs:
        chain = f"`{r.tip}` ({r.tip_source})" if r.tip else "—"
        if r.code == 0:
            e = r.final_errors()
            versus = next(
                (c.split(": ", 1)[1] for c in r.checked if c.startswith("the proposed scheme against [6]")), ""
            )
            rows.append(f"| `{r.file}` | {r.joints} | {chain} | yes | {e[0]:.2g} m / {e[1]:.2g} m | {versus} |")
        else:
            reason = r.stderr.replace("teleadapt init-scenario: ", "").replace("\n", " ").replace("|", "/")
            rows.append(f"| `{r.file}` | {r.joints or '—'} | {chain} | no: {reason[:400]} | — | — |")
    return "\n".join(rows)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--duration", type=float, default=20.0, help="simulated time [s] of each check (default 20)")
    p.add_argument("--jobs", type=int, default=2, help="arms run at once (default 2)")
    args = p.parse_args(argv)
    print(table(run_all(args.duration, args.jobs)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
