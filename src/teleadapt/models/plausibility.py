"""Plausible ranges of physical values by unit: the check shared by robot descriptions, URDF loading and
scenario files (a module of its own so that :mod:`.description` and :mod:`.urdf` need not import each
other for it)."""

from __future__ import annotations

__all__ = ["PLAUSIBLE_RANGES", "implausible"]

#: Plausible range ``(kind, low, high)`` of a physical value by its SI unit: what a manipulator's datasheet
#: can hold, with decades of margin (the heaviest industrial arms weigh about 1e4 kg, the longest reach
#: about 1e2 m).  A value outside is a typo or a unit mistake that would otherwise surface only as an
#: ill-conditioned loop (a 1e300 kg link makes the mass matrix's condition number 1e299).
PLAUSIBLE_RANGES = {
    "m": ("length", 1e-6, 1e3),
    "kg": ("mass", 1e-9, 1e6),
    "kg m^2": ("moment of inertia", 1e-15, 1e6),
    "px/m": ("image scale", 1.0, 1e12),
}


def implausible(value: float, unit: str, *, lower: bool = True) -> str | None:
    """Why ``value`` [``unit``] lies outside :data:`PLAUSIBLE_RANGES` (only above it with ``lower=False``),
    or None (also for a unit without a range)."""
    if unit not in PLAUSIBLE_RANGES:
        return None
    kind, low, high = PLAUSIBLE_RANGES[unit]
    if value > high:
        bound = f"must be <= {high:g} {unit}"
    elif lower and value < low:
        bound = f"must be >= {low:g} {unit}"
    else:
        return None
    span = f"the plausible range of a {kind} being [{low:g}, {high:g}] {unit}" if lower else f"a plausible {kind}"
    return f"{bound} ({span}), got {value:g} {unit}"
