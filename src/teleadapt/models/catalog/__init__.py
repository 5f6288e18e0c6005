"""The built-in robots: one datasheet module each, loaded on first use.

:data:`ROBOTS` maps a robot's name to its :class:`~teleadapt.models.description.RobotDescription`.
Listing the names (``sorted(ROBOTS)``, ``name in ROBOTS``) imports nothing; ``ROBOTS[name]`` imports
that robot's datasheet module (SymPy work for its description) the first time it is asked for.

========================  =============================================================
name                      datasheet module (in this package)
========================  =============================================================
``two_link_planar``       :mod:`.two_link` — Example 1, the two-link planar arm
``two_link_tool``         :mod:`.two_link_tool` — Example 2, a tool of uncertain offset
``two_link_camera``       :mod:`.two_link_camera` — Example 3, a camera's image space
``rehab_quanser``         :mod:`.rehab` — the rehabilitation robot of Section 5
``planar_three_link``     :mod:`.planar_three_link` — a redundant planar chain
``spatial_three_dof``     :mod:`.spatial_three_dof` — a spatial three-joint chain
========================  =============================================================
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Mapping, MutableMapping

__all__ = ["ROBOTS", "MODULES", "RobotCatalog"]

#: Robot name -> datasheet module, relative to this package.  Each module defines ``NAME`` (the key
#: here) and ``DESCRIPTION``.
MODULES: dict[str, str] = {
    "two_link_planar": "two_link",
    "two_link_tool": "two_link_tool",
    "two_link_camera": "two_link_camera",
    "rehab_quanser": "rehab",
    "planar_three_link": "planar_three_link",
    "spatial_three_dof": "spatial_three_dof",
}


class RobotCatalog(MutableMapping):
    """``{name: RobotDescription}`` whose built-in values are imported on first access.

    Keys, ``len`` and ``in`` need no import.  Assigning ``catalog[name] = description`` registers a robot
    of one's own (a test's, a user's) under that name; ``del`` removes it again.
    """

    def __init__(self, modules: Mapping[str, str]):
        self._entries: dict[str, object] = dict(modules)  # name -> module name (not yet loaded) or description

    def __getitem__(self, name: str):
        entry = self._entries[name]  # KeyError for an unknown name
        if isinstance(entry, str):
            module = importlib.import_module(f"{__name__}.{entry}")
            entry = module.DESCRIPTION
            if entry.name != name:  # the registry and the datasheet must agree
                raise RuntimeError(f"{module.__name__} describes {entry.name!r}, registered as {name!r}")
            self._entries[name] = entry
        return entry

    def __setitem__(self, name: str, description) -> None:
        self._entries[name] = description

    def __delitem__(self, name: str) -> None:
        del self._entries[name]

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __repr__(self) -> str:
        return f"RobotCatalog({sorted(self._entries)})"


#: Built-in robots: name -> :class:`~teleadapt.models.description.RobotDescription` (lazy).
ROBOTS = RobotCatalog(MODULES)
