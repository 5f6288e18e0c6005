"""The scenarios shipped with teleadapt (the paper's studies)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = [
    "builtin_scenarios",
    "builtin_path",
    "resolve",
    "PAPER_SCENARIOS",
    "ROBOT_SCENARIOS",
    "URDF_SCENARIOS",
    "DELAY_SCENARIOS",
    "MUJOCO_SCENARIOS",
    "BUILTIN_SCENARIOS",
]

#: The paper's studies, in the order ``teleadapt reproduce`` runs them by default.
PAPER_SCENARIOS = ("contact_motion", "free_motion", "rehab_experiment", "rehab_experiment_frictionless")
#: Every built-in scenario: the paper's studies (and the frictionless replica that shows why friction is
#: modelled), plus variants under the other reading of an ambiguity.
#: Short studies of the other built-in robots (Section 4's examples and robots beyond the paper).
ROBOT_SCENARIOS = ("tool_free_motion", "camera_free_motion", "planar3_free_motion", "spatial3_free_motion")
#: Robots from real URDF files (shipped in ``data/urdf``): a Panda master and a UR5 slave, 7 and 6 joints.
URDF_SCENARIOS = ("panda_ur5",)
#: Studies over a delaying, lossy channel (issue 13, docs/delay.md): the paper's law is not meant to converge
#: there, so they are not among the scenarios every controller must settle.
DELAY_SCENARIOS = ("delay_free_motion",)
#: On the MuJoCo plant (issue 14): a wall always touched, and one touched, slid along and left.
MUJOCO_SCENARIOS = ("contact_wall", "make_break_contact")
BUILTIN_SCENARIOS = (
    PAPER_SCENARIOS
    + ("contact_motion_anchored",)
    + ROBOT_SCENARIOS
    + URDF_SCENARIOS
    + DELAY_SCENARIOS
    + MUJOCO_SCENARIOS
)


def builtin_path(name: str) -> Path:
    """Path of a built-in scenario file by name (``teleadapt.builtin_scenario``).

    Parameters
    ----------
    name : str
        One of :data:`BUILTIN_SCENARIOS`: the paper's studies (``"contact_motion"``, ``"free_motion"``,
        ``"rehab_experiment"``, ``"rehab_experiment_frictionless"``), ``"contact_motion_anchored"`` and
        the robot studies in :data:`ROBOT_SCENARIOS`.

    Returns
    -------
    pathlib.Path
        The TOML file shipped with teleadapt; pass it to ``teleadapt.load_scenario``.

    Raises
    ------
    ValueError
        ``name`` is not a built-in scenario (the message lists them).
    """
    if name not in BUILTIN_SCENARIOS:
        raise ValueError(f"built-in scenario must be one of {list(BUILTIN_SCENARIOS)}, got {name!r}")
    return Path(str(resources.files("teleadapt.scenarios") / "data" / f"{name}.toml"))


def builtin_scenarios() -> list[Path]:
    return [builtin_path(n) for n in PAPER_SCENARIOS]


def resolve(name_or_path: str) -> Path:
    """A built-in scenario name, or a path to a scenario file."""
    return builtin_path(name_or_path) if name_or_path in BUILTIN_SCENARIOS else Path(name_or_path)
