"""The robot of one scenario side: a built-in name, a URDF file, or inline Denavit-Hartenberg rows.

A scenario names its robot once for both sides (``robot = ...`` at the top) or per side
(``master.robot``, ``slave.robot``), in one of three forms::

    robot = "planar_three_link"            # a built-in datasheet (teleadapt.models.catalog)
    robot = "arms/my_arm.urdf"             # a URDF file, relative to the scenario file's folder
    [master.robot]                         # inline standard DH rows, T_i = Rz(q_i) Tz(d) Tx(a) Rx(alpha)
    name = "my_arm"
    dh = [ { d = 0.1, a = 0.0, alpha = 1.5708, mass = 0.3, com = [0, 0, -0.05], inertia = [...] }, ... ]

A URDF or DH robot may add ``uncertain = ["inertial", "joint3.x", "tool.x", ...]`` (which values the
controllers estimate, groups or names such as ``link2.mass``; default: every link's inertial values and
the tool offset; every value the dynamics depend on must be among them, see
:func:`teleadapt.models.description.urdf_description`) and ``task_axes = [0, 1]`` (tool coordinates
forming the task; default x, y, z).  A URDF robot may add ``tip = "LINK"``: the link whose origin is the
tool point, the chain running from the root to it (default: the end of the longest chain of revolute
joints; fixed joints are merged and branches off the chain locked, see
:func:`teleadapt.models.urdf.load_urdf`).  DH rows are written as a URDF (``link0 .. linkn``, ``joint1 ..
jointn``, ``tool``) and read back, so their values have the same names as a URDF's: ``link2_mass``,
``joint3_x``.  Reading a robot parses its file; nothing is derived here.
"""

from __future__ import annotations

import math
from functools import lru_cache
from pathlib import Path
from typing import Any

from ..models.catalog import ROBOTS
from ..models.description import DescriptionError, RobotDescription, urdf_description
from .errors import ScenarioError

__all__ = ["robot_description", "DH_ROW_FIELDS"]

#: Fields of one inline DH row: lengths [m], angle [rad], mass [kg], centre of mass [m] and inertia about
#: it [kg m^2] (ixx, ixy, ixz, iyy, iyz, izz) in the row's frame ``i``.
DH_ROW_FIELDS = ("d", "a", "alpha", "mass", "com", "inertia")


def robot_description(
    value: Any,
    field: str,
    base_dir: Path | None,
    uncertain: Any = None,
    task_axes: Any = None,
    side: str = "",
    *,
    tip: Any = None,
) -> RobotDescription:
    """The description of a side's ``robot`` entry (``field`` is its dotted path, e.g. ``master.robot``).

    ``base_dir`` is the scenario file's folder (relative URDF paths are read from there; None: the
    current folder).  ``uncertain`` and ``task_axes`` are the side's entries of the same names (None when
    absent), ``side`` the table holding them (``master``); ``tip`` the side's ``tip`` (a URDF link name).
    Every problem is a :class:`ScenarioError` naming the field.
    """
    side = side or field.rpartition(".")[0]
    where = f"{side}." if side else ""
    unc = None if uncertain is None else _names(uncertain, f"{where}uncertain")
    axes = None if task_axes is None else _axes(task_axes, f"{where}task_axes")
    if tip is not None and not isinstance(tip, str):
        raise ScenarioError(f"{where}tip", f"must be the name of a URDF link, got {tip!r}")
    if tip is not None and not (isinstance(value, str) and value not in ROBOTS):
        raise ScenarioError(f"{where}tip", 'is for URDF robots (robot = "my_arm.urdf"), whose tool point is a link')
    if isinstance(value, str) and value in ROBOTS:
        for name, given in (("uncertain", unc), ("task_axes", axes)):
            if given is not None:
                raise ScenarioError(
                    f"{where}{name}",
                    f"{value} is a built-in robot whose datasheet fixes its uncertain values and task "
                    f"({list(ROBOTS[value].parameter_names)}); {name} is for URDF and DH robots",
                )
        return ROBOTS[value]
    try:
        if isinstance(value, str):
            path = Path(value)
            if not path.is_absolute() and base_dir is not None:
                path = base_dir / path
            try:
                is_file = path.is_file()
            except OSError as exc:  # a name the file system refuses (too long, ...)
                raise ScenarioError(field, f"cannot use the path {path}: {exc.strerror or exc}") from None
            if path.suffix.lower() != ".urdf" and not is_file:
                raise ScenarioError(
                    field,
                    f"{value!r} is neither a built-in robot ({', '.join(sorted(ROBOTS))}) nor a URDF file "
                    "(a path ending in .urdf, relative to the scenario file's folder)",
                )
            if not is_file:
                raise ScenarioError(
                    field, f"URDF file not found: {path} (a relative path is read from the scenario's folder)"
                )
            stat = path.stat()
            return _urdf(str(path.resolve()), stat.st_mtime_ns, stat.st_size, unc, axes, tip)
        if isinstance(value, dict):
            return _dh(value, field, unc, axes)
    except ScenarioError:
        raise
    except DescriptionError as exc:
        target = _field(exc.field, field, where)
        raise ScenarioError(target, str(exc) if target == field else str(exc).partition(": ")[2]) from None
    except ValueError as exc:  # URDFError: a file that is not a serial chain (or a tip that is not a link)
        raise ScenarioError(
            f"{where}tip" if tip is not None and str(exc).startswith("tip link") else field, str(exc)
        ) from None
    raise ScenarioError(
        field,
        f"must be a built-in robot name ({', '.join(sorted(ROBOTS))}), a URDF path or a table of DH rows "
        f"(dh = [...]), got {value!r}",
    )


def _field(desc_field: str, field: str, where: str) -> str:
    """The scenario field a :class:`DescriptionError`'s field belongs to."""
    head = desc_field.split(".")[0]
    if head in ("uncertain", "task_axes"):
        return f"{where}{head}"
    return field


def _names(value: Any, field: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ScenarioError(field, f'must be a list of value names such as "link2.mass" or "joint2.x", got {value!r}')
    return tuple(value)


def _axes(value: Any, field: str) -> tuple[int, ...]:
    ok = isinstance(value, list) and value and all(isinstance(v, int) and not isinstance(v, bool) for v in value)
    if not ok or not all(0 <= v <= 2 for v in value) or len(set(value)) != len(value):
        raise ScenarioError(field, f"must be a list of distinct tool coordinates 0, 1, 2 (x, y, z), got {value!r}")
    return tuple(value)


@lru_cache(maxsize=64)
def _urdf(path: str, mtime_ns: int, size: int, uncertain, task_axes, tip=None) -> RobotDescription:
    """A URDF description, cached per file version (``mtime_ns``, ``size``) and options."""
    return urdf_description(path, uncertain, task_axes=task_axes, tip=tip)


def _number(row: dict, key: str, field: str, *, positive: bool = False) -> float:
    v = row.get(key, 0.0)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ScenarioError(field, f"must be a finite number, got {v!r}")
    if positive and v < 0.0:
        raise ScenarioError(field, f"must be >= 0, got {v!r}")
    return float(v)


def _triple(row: dict, key: str, field: str, size: int) -> tuple[float, ...]:
    v = row.get(key, [0.0] * size)
    if not isinstance(v, list) or len(v) != size:
        raise ScenarioError(field, f"must be a list of {size} numbers, got {v!r}")
    return tuple(_number({"v": x}, "v", f"{field}[{i}]") for i, x in enumerate(v))


def _dh(table: dict, field: str, uncertain, task_axes) -> RobotDescription:
    from ..models.chain import DHRow, RigidLink, from_dh
    from ..models.urdf_writer import chain_to_urdf

    extra = sorted(set(table) - {"name", "dh"})
    if extra:
        raise ScenarioError(f"{field}.{extra[0]}", "unknown field; a DH robot has 'name' and 'dh' (its rows)")
    name = table.get("name", "dh_robot")
    if not isinstance(name, str) or not name.isidentifier():
        raise ScenarioError(f"{field}.name", f"must be an identifier-like string, got {name!r}")
    rows = table.get("dh")
    if not isinstance(rows, list) or not rows or not all(isinstance(r, dict) for r in rows):
        raise ScenarioError(f"{field}.dh", "must be a non-empty list of rows {d, a, alpha, mass, com, inertia}")
    dh = []
    for i, row in enumerate(rows):
        at = f"{field}.dh[{i}]"
        unknown = sorted(set(row) - set(DH_ROW_FIELDS))
        if unknown:
            raise ScenarioError(f"{at}.{unknown[0]}", f"unknown field; a DH row has {list(DH_ROW_FIELDS)}")
        link = RigidLink(
            _number(row, "mass", f"{at}.mass", positive=True),
            _triple(row, "com", f"{at}.com", 3),
            _triple(row, "inertia", f"{at}.inertia", 6),
        )
        dh.append(
            DHRow(
                _number(row, "d", f"{at}.d"), _number(row, "a", f"{at}.a"), _number(row, "alpha", f"{at}.alpha"), link
            )
        )
    joints, links, tool = from_dh(dh)
    text = chain_to_urdf(name, joints, links, tool)
    return _dh_description(name, text, uncertain, task_axes)


@lru_cache(maxsize=64)
def _dh_description(name: str, text: str, uncertain, task_axes) -> RobotDescription:
    return urdf_description(f"{name}.urdf", uncertain, task_axes=task_axes, text=text)
