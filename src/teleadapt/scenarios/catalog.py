"""The scenarios shipped with teleadapt (the paper's studies)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["builtin_scenarios", "builtin_path"]

#: In the order ``teleadapt reproduce`` runs them.
PAPER_SCENARIOS = ("contact_motion", "free_motion")


def builtin_path(name: str) -> Path:
    """Path of a built-in scenario file by name."""
    if name not in PAPER_SCENARIOS:
        raise ValueError(f"built-in scenario must be one of {list(PAPER_SCENARIOS)}, got {name!r}")
    return Path(str(resources.files("teleadapt.scenarios") / "data" / f"{name}.toml"))


def builtin_scenarios() -> list[Path]:
    return [builtin_path(n) for n in PAPER_SCENARIOS]
