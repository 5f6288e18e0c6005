"""Scenario files: TOML whose keys map one-to-one onto these typed, validated fields.

Every check names the offending field with its dotted path (``master.parameters.m1``) and the allowed
range, and happens at load time, before anything runs or is written.  See
``src/teleadapt/scenarios/data/*.toml`` for complete examples.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..control.peb import CONTROLLERS
from ..interaction.forces import (FORCE_KINDS, ConstantForce, ForceProfile, OffsetForce, RaisedCosineForce,
                                  ZeroForce)
from ..models.model import PARAMETERIZATIONS, ROBOTS
from ..models.regressor import ParameterizationError
from ..sim.closed_loop import PEER_ACCELERATION

__all__ = ["ScenarioError", "Scenario", "SideSpec", "InteractionSpec", "SimulationSpec", "load_scenario",
           "parse_scenario", "INTEGRATORS"]

INTEGRATORS = ("RK45", "DOP853", "Radau", "BDF", "LSODA")
_ELBOWS = ("positive", "negative")
_ANCHORS = ("origin", "initial")


class ScenarioError(ValueError):
    """A scenario field is missing, of the wrong type, or out of range; ``field`` is its dotted path."""

    def __init__(self, field: str, message: str):
        self.field = field
        super().__init__(f"{field}: {message}")


@dataclass(frozen=True)
class InteractionSpec:
    """Operator (master side) or environment (slave side): ``M = m I, B = b I, K = k I`` and ``f*(t)``."""

    m: float  # [kg]
    b: float  # [N s/m]
    k: float  # [N/m]
    force: ForceProfile  # f*(t) as given in the scenario
    anchor: str  # "origin": K x as printed in (7)-(8); "initial": K (x - x(0)), the spring at rest at t = 0

    @property
    def active(self) -> tuple[bool, bool, bool]:
        return (self.m != 0.0, self.b != 0.0, self.k != 0.0)


@dataclass(frozen=True)
class SideSpec:
    """One robot of the scenario, with its operator (master) or environment (slave)."""

    kind: str  # "operator" (master side) or "environment" (slave side)
    parameters: dict[str, float]  # true robot parameters [m, kg]
    x0: tuple[float, ...]  # initial task position [m]
    elbow: str  # inverse-kinematics branch for x0
    theta_hat_d0: tuple[float, ...]
    theta_hat_k0: tuple[float, ...]
    interaction: InteractionSpec

    @property
    def force(self) -> ForceProfile:
        """The exogenous force the plant sees, with a spring anchored at ``x(0)`` folded in."""
        it = self.interaction
        if it.anchor == "origin":
            return it.force
        sign = 1.0 if self.kind == "operator" else -1.0
        return OffsetForce(it.force, tuple(sign * it.k * x for x in self.x0))


@dataclass(frozen=True)
class SimulationSpec:
    method: str
    rtol: float
    atol: float
    output_dt: float  # [s] spacing of recorded samples
    peer_acceleration: str
    filter_time_constant: float  # [s], used by peer_acceleration = "filtered"


@dataclass(frozen=True)
class Scenario:
    name: str
    title: str
    duration: float  # [s]
    controllers: tuple[str, ...]
    robot: str
    gravity: float  # [m/s^2]
    parameterization: str
    master: SideSpec
    slave: SideSpec
    gains: dict[str, Any]  # alpha (float), K_m, K_s, L_md, L_sd, L_mk, L_sk (np.ndarray)
    simulation: SimulationSpec
    claims: dict[str, str]  # what the paper says about this scenario, for the report


# -- small typed readers ---------------------------------------------------------------------------
def _take(table: dict, key: str, path: str, default: Any = ...):
    if key in table:
        return table[key]
    if default is ...:
        raise ScenarioError(f"{path}.{key}".lstrip("."), "is required but missing")
    return default


def _no_extra(table: dict, allowed: set[str], path: str) -> None:
    extra = sorted(set(table) - allowed)
    if extra:
        where = f"{path}.{extra[0]}".lstrip(".")
        raise ScenarioError(where, f"unknown field; allowed fields here are {sorted(allowed)}")


def _number(value: Any, field: str, *, low: float | None = None, low_open: bool = False,
            high: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(field, f"must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ScenarioError(field, f"must be finite, got {value!r}")
    if low is not None and (v <= low if low_open else v < low):
        raise ScenarioError(field, f"must be {'>' if low_open else '>='} {low:g}, got {value!r}")
    if high is not None and v > high:
        raise ScenarioError(field, f"must be <= {high:g}, got {value!r}")
    return v


def _vector(value: Any, field: str, length: int) -> tuple[float, ...]:
    if not isinstance(value, list) or len(value) != length:
        raise ScenarioError(field, f"must be a list of {length} numbers, got {value!r}")
    return tuple(_number(v, f"{field}[{i}]") for i, v in enumerate(value))


def _choice(value: Any, field: str, allowed) -> str:
    if value not in allowed:
        raise ScenarioError(field, f"must be one of {list(allowed)}, got {value!r}")
    return value


def _spd(value: Any, field: str, size: int) -> np.ndarray:
    """A gain: a positive scalar (times I), a list of positive diagonal entries, or a full SPD matrix."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return _number(value, field, low=0.0, low_open=True) * np.eye(size)
    if isinstance(value, list) and value and all(not isinstance(v, list) for v in value):
        return np.diag([_number(v, f"{field}[{i}]", low=0.0, low_open=True)
                        for i, v in enumerate(_vector(value, field, size))])
    if isinstance(value, list) and len(value) == size:
        mat = np.array([_vector(row, f"{field}[{i}]", size) for i, row in enumerate(value)])
        if not np.allclose(mat, mat.T) or np.linalg.eigvalsh(mat).min() <= 0.0:
            raise ScenarioError(field, "must be symmetric positive definite")
        return mat
    raise ScenarioError(field, f"must be a positive number, a list of {size} positive numbers, "
                               f"or a {size}x{size} symmetric positive definite matrix; got {value!r}")


def _force(value: Any, field: str, dim: int) -> ForceProfile:
    if not isinstance(value, dict):
        raise ScenarioError(field, f"must be a table with a 'kind' in {list(FORCE_KINDS)}")
    kind = _choice(_take(value, "kind", field), f"{field}.kind", FORCE_KINDS)
    if kind == "zero":
        _no_extra(value, {"kind"}, field)
        return ZeroForce(dim)
    if kind == "constant":
        _no_extra(value, {"kind", "value"}, field)
        return ConstantForce(_vector(_take(value, "value", field), f"{field}.value", dim))
    _no_extra(value, {"kind", "amplitude", "omega"}, field)
    return RaisedCosineForce(_vector(_take(value, "amplitude", field), f"{field}.amplitude", dim),
                             _number(_take(value, "omega", field), f"{field}.omega", low=0.0))


def _interaction(table: Any, field: str, dim: int) -> InteractionSpec:
    if table is None:
        return InteractionSpec(0.0, 0.0, 0.0, ZeroForce(dim), "origin")
    if not isinstance(table, dict):
        raise ScenarioError(field, "must be a table with fields m, b, k, force, anchor")
    _no_extra(table, {"m", "b", "k", "force", "anchor"}, field)
    return InteractionSpec(
        m=_number(_take(table, "m", field, 0.0), f"{field}.m", low=0.0),
        b=_number(_take(table, "b", field, 0.0), f"{field}.b", low=0.0),
        k=_number(_take(table, "k", field, 0.0), f"{field}.k", low=0.0),
        force=_force(_take(table, "force", field, {"kind": "zero"}), f"{field}.force", dim),
        anchor=_choice(_take(table, "anchor", field, "origin"), f"{field}.anchor", _ANCHORS),
    )


def _side(table: Any, tag: str, robot: str) -> SideSpec:
    if not isinstance(table, dict):
        raise ScenarioError(tag, "must be a table")
    contact = "operator" if tag == "master" else "environment"
    _no_extra(table, {"parameters", "x0", "elbow", "theta_hat_d0", "theta_hat_k0", contact}, tag)
    params_t = _take(table, "parameters", tag)
    if not isinstance(params_t, dict):
        raise ScenarioError(f"{tag}.parameters", "must be a table of parameter values")
    names = ROBOTS[robot].PARAMETER_NAMES
    _no_extra(params_t, set(names), f"{tag}.parameters")
    params = {k: _number(_take(params_t, k, f"{tag}.parameters"), f"{tag}.parameters.{k}",
                         low=0.0, low_open=True) for k in names}
    x0 = _vector(_take(table, "x0", tag), f"{tag}.x0", 2)
    elbow = _choice(_take(table, "elbow", tag, "positive"), f"{tag}.elbow", _ELBOWS)
    try:
        ROBOTS[robot].initial_joints(x0, params, elbow)
    except ValueError as exc:
        raise ScenarioError(f"{tag}.x0", str(exc)) from None
    th_d = _take(table, "theta_hat_d0", tag)
    if not isinstance(th_d, list) or not th_d:
        raise ScenarioError(f"{tag}.theta_hat_d0", f"must be a non-empty list of numbers, got {th_d!r}")
    return SideSpec(
        kind=contact,
        parameters=params,
        x0=x0,
        elbow=elbow,
        theta_hat_d0=_vector(th_d, f"{tag}.theta_hat_d0", len(th_d)),
        theta_hat_k0=_vector(_take(table, "theta_hat_k0", tag), f"{tag}.theta_hat_k0", 2),
        interaction=_interaction(table.get(contact), f"{tag}.{contact}", 2),
    )


def parse_scenario(data: dict) -> Scenario:
    """Validate a scenario given as a parsed TOML document."""
    top = {"name", "title", "duration", "controllers", "robot", "gravity", "parameterization",
           "master", "slave", "gains", "simulation", "claims"}
    _no_extra(data, top, "")
    name = _take(data, "name", "")
    if not isinstance(name, str) or not name.isidentifier():
        raise ScenarioError("name", f"must be an identifier-like string (letters, digits, _), got {name!r}")
    duration = _number(_take(data, "duration", ""), "duration", low=0.0, low_open=True)
    ctrls = _take(data, "controllers", "")
    if not isinstance(ctrls, list) or not ctrls:
        raise ScenarioError("controllers", f"must be a non-empty list of names from {sorted(CONTROLLERS)}")
    controllers = tuple(_choice(c, f"controllers[{i}]", sorted(CONTROLLERS)) for i, c in enumerate(ctrls))
    robot = _choice(_take(data, "robot", ""), "robot", sorted(ROBOTS))
    gravity = _number(_take(data, "gravity", "", 0.0), "gravity", low=0.0)
    parameterization = _choice(_take(data, "parameterization", "", "paper"), "parameterization",
                               PARAMETERIZATIONS)
    master = _side(_take(data, "master", ""), "master", robot)
    slave = _side(_take(data, "slave", ""), "slave", robot)

    g = _take(data, "gains", "")
    if not isinstance(g, dict):
        raise ScenarioError("gains", "must be a table")
    _no_extra(g, {"alpha", "K_m", "K_s", "L_md", "L_sd", "L_mk", "L_sk"}, "gains")
    gains: dict[str, Any] = {"alpha": _number(_take(g, "alpha", "gains"), "gains.alpha", low=0.0, low_open=True)}
    for key in ("K_m", "K_s", "L_mk", "L_sk"):
        gains[key] = _spd(_take(g, key, "gains"), f"gains.{key}", 2)
    for key, side in (("L_md", master), ("L_sd", slave)):
        gains[key] = _spd(_take(g, key, "gains"), f"gains.{key}", len(side.theta_hat_d0))

    s = data.get("simulation", {})
    if not isinstance(s, dict):
        raise ScenarioError("simulation", "must be a table")
    _no_extra(s, {"method", "rtol", "atol", "output_dt", "peer_acceleration", "filter_time_constant"},
              "simulation")
    sim = SimulationSpec(
        method=_choice(s.get("method", "DOP853"), "simulation.method", INTEGRATORS),
        rtol=_number(s.get("rtol", 1e-8), "simulation.rtol", low=0.0, low_open=True, high=0.1),
        atol=_number(s.get("atol", 1e-10), "simulation.atol", low=0.0, low_open=True),
        output_dt=_number(s.get("output_dt", 0.01), "simulation.output_dt", low=0.0, low_open=True,
                          high=duration),
        peer_acceleration=_choice(s.get("peer_acceleration", "exact"), "simulation.peer_acceleration",
                                  PEER_ACCELERATION),
        filter_time_constant=_number(s.get("filter_time_constant", 0.01), "simulation.filter_time_constant",
                                     low=0.0, low_open=True),
    )
    claims = data.get("claims", {})
    if not isinstance(claims, dict) or not all(isinstance(v, str) for v in claims.values()):
        raise ScenarioError("claims", "must be a table of strings")
    scenario = Scenario(
        name=name, title=str(data.get("title", name)), duration=duration, controllers=controllers,
        robot=robot, gravity=gravity, parameterization=parameterization, master=master, slave=slave,
        gains=gains, simulation=sim, claims=dict(claims),
    )
    _check_parameter_counts(scenario)
    return scenario


def _check_parameter_counts(sc: Scenario) -> None:
    """theta_hat_d0 must match the derived parameter vector of each side (derives the models)."""
    from ..sim.build import side_models  # local import: derivation is only needed here

    try:
        models = side_models(sc)
    except ParameterizationError as exc:
        raise ScenarioError("parameterization", f"{exc}; 'grouped' derives a vector that fits") from None
    for tag, model in zip(("master", "slave"), models):
        side = getattr(sc, tag)
        if len(side.theta_hat_d0) != model.p_d:
            raise ScenarioError(
                f"{tag}.theta_hat_d0",
                f"must have {model.p_d} entries, one per parameter {list(model.theta_d_names)}, "
                f"got {len(side.theta_hat_d0)}")


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; a :class:`ScenarioError` names any bad field."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ScenarioError("scenario", f"file not found: {path}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("scenario", f"{path} is not valid TOML: {exc}") from None
    return parse_scenario(data)
