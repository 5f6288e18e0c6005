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

from ..interaction.forces import (
    FORCE_KINDS,
    ConstantForce,
    ForceProfile,
    OffsetForce,
    PiecewiseLinearForce,
    RaisedCosineForce,
    ZeroForce,
)
from ..models.description import RobotDescription
from ..options import CONTROLLER_NAMES, PARAMETERIZATIONS, PEER_ACCELERATION, burst_minimum
from .errors import ScenarioError
from .robots import robot_description

__all__ = [
    "ScenarioError",
    "Scenario",
    "SideSpec",
    "InteractionSpec",
    "SimulationSpec",
    "TimingSpec",
    "SensorSpec",
    "ProtectionSpec",
    "load_scenario",
    "parse_scenario",
    "INTEGRATORS",
    "TIMING_POLICIES",
    "ChannelSpec",
    "parse_channel",
    "PlantSpec",
    "WallSpec",
    "parse_plant",
    "PLANT_KINDS",
    "read_scenario_text",
    "gain_matrix",
    "IMPEDANCE_NAMES",
    "absolute_robot_paths",
    "check_bounds",
    "whole_samples",
    "with_duration",
]

INTEGRATORS = ("RK45", "DOP853", "Radau", "BDF", "LSODA")
_ELBOWS = ("positive", "negative")
_ANCHORS = ("origin", "initial")
TIMING_POLICIES = ("continuous", "sampled")


@dataclass(frozen=True)
class InteractionSpec:
    """Operator (master side) or environment (slave side): ``M = m S, B = b S, K = k S`` and ``f*(t)``.

    ``S`` is the diagonal 0/1 selection of the task axes ``axes`` along which the impedance acts (a wall
    pushes back along its normal only); None: every axis, ``S = I`` as printed in (7)-(8).
    """

    m: float  # [kg]
    b: float  # [N s/m]
    k: float  # [N/m]
    force: ForceProfile  # f*(t) as given in the scenario
    anchor: str  # "origin": K x as printed in (7)-(8); "initial": K (x - x(0)), the spring at rest at t = 0
    axes: tuple[int, ...] | None = None  # task rows the impedance acts along (sorted); None: all of them

    def selects(self, axis: int) -> bool:
        """Whether the impedance ``(m, b, k)`` acts along task axis ``axis``."""
        return self.axes is None or axis in self.axes

    @property
    def active(self) -> tuple[bool, bool, bool]:
        return (self.m != 0.0, self.b != 0.0, self.k != 0.0)


@dataclass(frozen=True)
class SideSpec:
    """One robot of the scenario, with its operator (master) or environment (slave).

    The start is given either as a task position ``x0`` (joint angles by inverse kinematics on the
    ``elbow`` branch, or from ``ik_seed``) or as joint angles ``q0``; the initial estimates either as
    vectors ``theta_hat_d0`` / ``theta_hat_k0`` or as the physical values the controller ``believes``
    (``theta_hat(0) = theta(believed)``, every value not named at its nominal one).  What the file leaves
    to be derived (``q0`` from ``x0``, ``x0`` from ``q0``, estimates from ``believed``) is filled in by
    :func:`teleadapt.sim.build.resolve_scenario`, which needs the compiled model; until then it is None.
    """

    kind: str  # "operator" (master side) or "environment" (slave side)
    robot: RobotDescription
    parameters: dict[str, float]  # true robot parameters [m, kg]
    x0: tuple[float, ...] | None  # initial task position [task unit]
    elbow: str  # inverse-kinematics branch for x0
    theta_hat_d0: tuple[float, ...] | None
    theta_hat_k0: tuple[float, ...] | None
    interaction: InteractionSpec
    friction: tuple[tuple[float, ...], tuple[float, ...]]  # (viscous [N m s/rad], Coulomb [N m]) per joint
    q0: tuple[float, ...] | None = None  # initial joint angles [rad]
    ik_seed: tuple[float, ...] | None = None  # joint angles [rad] the inverse kinematics starts from
    believed: dict[str, float] | None = None  # values the controller believes (robot and interaction terms)

    @property
    def force(self) -> ForceProfile:
        """The exogenous force the plant sees, with a spring anchored at ``x(0)`` folded in."""
        it = self.interaction
        if it.anchor == "origin":
            return it.force
        if self.x0 is None:
            raise ValueError("the start x0 is derived from q0: resolve the scenario first (sim.build.resolve_scenario)")
        sign = 1.0 if self.kind == "operator" else -1.0
        return OffsetForce(it.force, tuple(sign * it.k * x if it.selects(a) else 0.0 for a, x in enumerate(self.x0)))


@dataclass(frozen=True)
class SimulationSpec:
    method: str
    rtol: float
    atol: float
    output_dt: float  # [s] spacing of recorded samples
    peer_acceleration: str
    filter_time_constant: float  # [s], used by peer_acceleration = "filtered"
    max_steps: int = 1_000_000  # integrator steps a continuous run may take before it stops as failed


@dataclass(frozen=True)
class TimingSpec:
    """``continuous``: solve_ivp of the whole loop; ``sampled``: controllers every ``dt`` [s], ZOH."""

    policy: str
    dt: float
    substeps: int  # RK4 sub-intervals per sample for the plants
    velocity_cutoff_hz: float
    acceleration_cutoff_hz: float


@dataclass(frozen=True)
class SensorSpec:
    encoder_counts: int | None  # counts per revolution; None: exact
    joint_noise_std: float  # [rad]
    task_noise_std: float  # [m]
    measure_velocity: bool
    seed: int


@dataclass(frozen=True)
class ProtectionSpec:
    """Remark 1: box projections ``bounds[tag]`` (tags ``md, mk, sd, sk``), damped inverse
    ``(epsilon, lambda_max)``, per-joint torque limits [N m]."""

    bounds: dict
    damped_inverse: tuple[float, float] | None
    tau_max_m: tuple[float, ...] | None
    tau_max_s: tuple[float, ...] | None


@dataclass(frozen=True)
class ChannelSpec:
    """The ``[channel]`` section: one-way delays [ms] per direction, a sinusoidal variation of both
    (amplitude [ms], period [s]), jitter [ms] (each packet's delay grows by a uniform draw in
    ``[0, jitter_ms)``), the loss probability and, for bursty (Gilbert-Elliott) loss, the mean burst
    length [packets]; ``seed`` seeds jitter and loss (:class:`teleadapt.sim.channel.NetworkChannel`)."""

    delay_ms: float = 0.0  # master -> slave
    delay_ms_slave_to_master: float = 0.0
    variation_ms: float = 0.0
    variation_period_s: float = 10.0
    jitter_ms: float = 0.0
    loss: float = 0.0
    burst: float | None = None
    seed: int = 0

    @property
    def ideal(self) -> bool:
        """True when the channel is the one-sample channel (no delay, jitter or loss)."""
        return not (self.delay_ms or self.delay_ms_slave_to_master or self.variation_ms or self.jitter_ms or self.loss)


@dataclass(frozen=True)
class WallSpec:
    """``[plant.wall]``: the slave's environment as a wall touched through contact.

    MuJoCo plant: a plate whose face is normal to task axis ``axis`` (an index), on the ``side`` (+1 or -1)
    of the slave's start, ``gap`` [m] beyond its tool sphere of radius ``tool_radius`` [m]; it slides along
    the normal on a joint with the environment's ``k``, ``b`` and ``m``.  ``friction``: the surface's Coulomb
    coefficient; ``contact_timeconst`` [s]: MuJoCo's contact ``solref`` time constant; ``modeled``: whether the
    controllers carry the environment's terms (the paper's always-attached (8)) or the robot's alone.

    Analytic plant: a penalty wall (:class:`teleadapt.sim.contact.PenaltyWall`) with the environment's ``k``
    and ``b`` (its ``m`` is not used), its face ``gap`` [m] beyond the slave's start tool point (a point:
    ``tool_radius`` and ``contact_timeconst`` are MuJoCo's only)."""

    axis: int
    side: float = 1.0
    gap: float = 0.0  # [m]
    friction: float = 0.0
    tool_radius: float = 0.01  # [m]
    contact_timeconst: float = 0.002  # [s]
    modeled: bool = True  # False: the controllers' model leaves the environment out (an unknown wall)


@dataclass(frozen=True)
class PlantSpec:
    """``plant``: ``kind = "analytic"`` (the model's own equations, RK4) or ``"mujoco"`` (MuJoCo simulates
    the true robots; ``integrator`` is MuJoCo's, stepping ``timing.dt / timing.substeps``); ``wall``: the
    slave's environment as a wall (a MuJoCo plate, or a penalty wall on the analytic plant), else attached
    as in (8)."""

    kind: str = "analytic"
    integrator: str = "RK4"
    wall: WallSpec | None = None


#: The plants a scenario can run on, and MuJoCo's integrators it may name.
PLANT_KINDS = ("analytic", "mujoco")
MUJOCO_INTEGRATORS = ("RK4", "Euler", "implicit", "implicitfast")
_SIDES = {"positive": 1.0, "negative": -1.0}


#: The largest one-way delay a scenario may ask for [ms].
MAX_DELAY_MS = 10_000.0


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: one robot pair, its operator and environment, gains and solver settings.

    Made by :func:`load_scenario` (a TOML file) or :func:`parse_scenario` (a parsed document); every field
    has been checked, so a ``Scenario`` can be simulated as is (``teleadapt.simulate``).

    Attributes
    ----------
    name, title : str
        Identifier (used in file names) and human-readable title.
    duration : float
        Simulated time [s].
    controllers : tuple of str
        The controllers to run (``"proposed"``, ``"baseline"``, ...).
    robot : str
        The robot's name (``"a+b"`` when master ``a`` and slave ``b`` differ); each side's description is
        ``master.robot`` / ``slave.robot``.
    gravity : float
        Gravitational acceleration [m/s^2] along the robot's gravity direction.
    parameterization : str
        ``"paper"``, ``"grouped"`` or ``"base"``: which ``theta_d`` the controllers estimate.
    master, slave : SideSpec
        Per side: true parameter values (SI units), start point ``x0`` [task unit: m, or px], elbow
        branch, initial estimates, and the operator (master) or environment (slave) impedance
        ``m`` [kg], ``b`` [N s/m], ``k`` [N/m] with its force ``f*(t)`` [N].
    gains : dict
        ``alpha_m``, ``alpha_s`` [1/s] and the gain matrices ``K_m``, ``K_s``, ``L_*`` of (17)-(29).
    simulation, timing, sensors, protection
        Solver settings (``output_dt`` [s], tolerances), continuous or sampled operation (``dt`` [s]),
        sensor models and Remark 1's protections.
    claims : dict of str to str
        What the paper says about this scenario, for the report.
    settling_threshold : float or None
        Error below which a run counts as settled [task unit]; None: 1 mm, or 1 px in image space.
    """

    name: str
    title: str
    duration: float  # [s]
    controllers: tuple[str, ...]
    robot: str
    gravity: float  # [m/s^2]
    parameterization: str
    master: SideSpec
    slave: SideSpec
    gains: dict[str, Any]  # alpha_m, alpha_s (float), K_m, K_s, L_md, L_sd, L_mk, L_sk (np.ndarray)
    simulation: SimulationSpec
    timing: TimingSpec
    sensors: SensorSpec
    protection: ProtectionSpec
    claims: dict[str, str]  # what the paper says about this scenario, for the report
    settling_threshold: float | None = None  # [task unit]; None: 1 mm, or 1 px in image space (analysis.metrics)
    channel: ChannelSpec = ChannelSpec()  # the communication channel (sampled timing only)
    plant: PlantSpec = PlantSpec()  # what simulates the true robots
    resolved: bool = False  # True once sim.build.resolve_scenario has derived the start and the estimates

    @property
    def task_unit(self) -> str:
        """Unit of the task coordinates: ``"m"``, or ``"px"`` for a camera's image space."""
        return self.master.robot.task_unit

    @property
    def task_labels(self) -> tuple[str, ...]:
        return self.master.robot.task_labels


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


def _number(
    value: Any, field: str, *, low: float | None = None, low_open: bool = False, high: float | None = None
) -> float:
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


def _spd(value: Any, field: str, size: int | None) -> Any:
    """A gain: a positive scalar (times I), a list of positive diagonal entries, or a full SPD matrix.

    ``size`` None (not known before the model is derived): a scalar is returned as a float, a list of
    entries as its diagonal matrix, a matrix as is; :func:`gain_matrix` sizes them later."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        v = _number(value, field, low=0.0, low_open=True)
        return v if size is None else v * np.eye(size)
    if isinstance(value, list) and value and all(not isinstance(v, list) for v in value):
        entries = _vector(value, field, len(value) if size is None else size)
        return np.diag([_number(v, f"{field}[{i}]", low=0.0, low_open=True) for i, v in enumerate(entries)])
    if size is None and isinstance(value, list) and value:
        size = len(value)
    if isinstance(value, list) and len(value) == size:
        mat = np.array([_vector(row, f"{field}[{i}]", size) for i, row in enumerate(value)])
        if not np.allclose(mat, mat.T) or np.linalg.eigvalsh(mat).min() <= 0.0:
            raise ScenarioError(field, "must be symmetric positive definite")
        return mat
    raise ScenarioError(
        field,
        f"must be a positive number, a list of {size} positive numbers, "
        f"or a {size}x{size} symmetric positive definite matrix; got {value!r}",
    )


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
    if kind == "piecewise":
        _no_extra(value, {"kind", "times", "values"}, field)
        times = _take(value, "times", field)
        rows = _take(value, "values", field)
        if not isinstance(times, list) or len(times) < 2:
            raise ScenarioError(f"{field}.times", f"must be a list of at least 2 times [s], got {times!r}")
        ts = tuple(_number(t, f"{field}.times[{i}]", low=0.0) for i, t in enumerate(times))
        bad = [i for i in range(1, len(ts)) if not ts[i] > ts[i - 1]]
        if bad:
            raise ScenarioError(
                f"{field}.times[{bad[0]}]", f"must be > the time before it ({ts[bad[0] - 1]:g} s): times increase"
            )
        if not isinstance(rows, list) or len(rows) != len(ts):
            raise ScenarioError(f"{field}.values", f"must be a list of {len(ts)} forces, one per time, got {rows!r}")
        vals = tuple(_vector(r, f"{field}.values[{i}]", dim) for i, r in enumerate(rows))
        return PiecewiseLinearForce(ts, vals)
    _no_extra(value, {"kind", "amplitude", "omega"}, field)
    return RaisedCosineForce(
        _vector(_take(value, "amplitude", field), f"{field}.amplitude", dim),
        _number(_take(value, "omega", field), f"{field}.omega", low=0.0),
    )


def _impedance_axes(value: Any, field: str, labels: tuple[str, ...]) -> tuple[int, ...] | None:
    """Task-axis names (the robot's ``task_labels``) as sorted task rows; all of them: None (``S = I``)."""
    if value is None:
        return None
    if not isinstance(value, list) or not value:
        raise ScenarioError(field, f"must be a non-empty list of task-axis names from {list(labels)}, got {value!r}")
    bad = [v for v in value if v not in labels]
    if bad:
        raise ScenarioError(field, f"names task axes {bad} this side does not have; allowed names are {list(labels)}")
    if len(set(value)) != len(value):
        raise ScenarioError(field, f"must name each task axis at most once, got {value!r}")
    rows = tuple(sorted(labels.index(v) for v in value))
    return None if len(rows) == len(labels) else rows


def _interaction(table: Any, field: str, dim: int, labels: tuple[str, ...] = ()) -> InteractionSpec:
    if table is None:
        return InteractionSpec(0.0, 0.0, 0.0, ZeroForce(dim), "origin")
    if not isinstance(table, dict):
        raise ScenarioError(field, "must be a table with fields m, b, k, force, anchor, axes")
    _no_extra(table, {"m", "b", "k", "force", "anchor", "axes"}, field)
    labels = labels or tuple(f"x{i + 1}" for i in range(dim))
    return InteractionSpec(
        m=_number(_take(table, "m", field, 0.0), f"{field}.m", low=0.0),
        b=_number(_take(table, "b", field, 0.0), f"{field}.b", low=0.0),
        k=_number(_take(table, "k", field, 0.0), f"{field}.k", low=0.0),
        force=_force(_take(table, "force", field, {"kind": "zero"}), f"{field}.force", dim),
        anchor=_choice(_take(table, "anchor", field, "origin"), f"{field}.anchor", _ANCHORS),
        axes=_impedance_axes(table.get("axes"), f"{field}.axes", labels),
    )


_SIDE_FIELDS = {
    "robot",
    "uncertain",
    "task_axes",
    "tip",
    "parameters",
    "x0",
    "q0",
    "elbow",
    "ik_seed",
    "theta_hat_d0",
    "theta_hat_k0",
    "believed",
    "friction",
}


def _side(table: Any, tag: str, robot: Any, base_dir: Path | None) -> SideSpec:
    """One side; vector lengths follow its robot: ``x0`` has m entries, ``q0`` n, ``theta_hat_k0`` one per
    kinematic parameter.  ``robot`` is the top-level robot entry (None if absent)."""
    if not isinstance(table, dict):
        raise ScenarioError(tag, "must be a table")
    contact = "operator" if tag == "master" else "environment"
    _no_extra(table, _SIDE_FIELDS | {contact}, tag)
    if "robot" in table:
        desc = robot_description(
            table["robot"],
            f"{tag}.robot",
            base_dir,
            table.get("uncertain"),
            table.get("task_axes"),
            tip=table.get("tip"),
        )
    elif robot is not None:
        desc = robot_description(
            robot, "robot", base_dir, table.get("uncertain"), table.get("task_axes"), tag, tip=table.get("tip")
        )
    else:
        raise ScenarioError("robot", f"is required (or {tag}.robot): a built-in name, a URDF path or DH rows")
    params_t = _take(table, "parameters", tag, {})
    if not isinstance(params_t, dict):
        raise ScenarioError(f"{tag}.parameters", "must be a table of parameter values")
    names = desc.parameter_names
    _no_extra(params_t, set(names), f"{tag}.parameters")
    params = {}
    for p in desc.parameters:  # values not given are the datasheet's nominal ones
        field = f"{tag}.parameters.{p.name}"
        params[p.name] = _parameter(p, params_t.get(p.name, p.nominal), field, signed=not _builtin(desc))
    _check_derived(desc, params, f"{tag}.parameters")
    if ("x0" in table) == ("q0" in table):
        raise ScenarioError(
            f"{tag}.x0", "is required (or q0): give the start as a task position x0 or as joint angles q0, one of them"
        )
    x0 = _vector(table["x0"], f"{tag}.x0", desc.m) if "x0" in table else None
    q0 = _vector(table["q0"], f"{tag}.q0", desc.n) if "q0" in table else None
    elbow = _choice(_take(table, "elbow", tag, "positive"), f"{tag}.elbow", _ELBOWS)
    seed = _vector(table["ik_seed"], f"{tag}.ik_seed", desc.n) if "ik_seed" in table else None
    if seed is not None and x0 is None:
        raise ScenarioError(f"{tag}.ik_seed", "seeds the inverse kinematics of x0; with q0 there is none")
    interaction = _interaction(table.get(contact), f"{tag}.{contact}", desc.m, desc.task_labels)
    believed = None
    if "believed" in table:
        believed = _believed(table["believed"], f"{tag}.believed", desc, contact)
    th_d = table.get("theta_hat_d0")
    if th_d is not None and (not isinstance(th_d, list) or not th_d):
        raise ScenarioError(f"{tag}.theta_hat_d0", f"must be a non-empty list of numbers, got {th_d!r}")
    th_k = table.get("theta_hat_k0")
    th_k = None if th_k is None else _vector(th_k, f"{tag}.theta_hat_k0", len(desc.kinematic))
    if believed is None and (th_d is None or th_k is None):
        missing = "theta_hat_d0" if th_d is None else "theta_hat_k0"
        raise ScenarioError(
            f"{tag}.{missing}",
            "is required unless the side gives `believed`, the physical values its controller believes "
            "(e.g. believed = { link2_mass = 0.8 }; every value not named at its nominal one)",
        )
    return SideSpec(
        kind=contact,
        robot=desc,
        parameters=params,
        x0=x0,
        elbow=elbow,
        theta_hat_d0=None if th_d is None else _vector(th_d, f"{tag}.theta_hat_d0", len(th_d)),
        theta_hat_k0=th_k,
        interaction=interaction,
        friction=_friction(table.get("friction"), f"{tag}.friction", desc.n, desc.joint_friction),
        q0=q0,
        ik_seed=seed,
        believed=believed,
    )


def _builtin(desc: RobotDescription) -> bool:
    """Whether ``desc`` is one of the built-in datasheets (not a URDF or DH robot)."""
    from ..models.catalog import ROBOTS

    return desc.name in ROBOTS and ROBOTS[desc.name] is desc


def _check_derived(desc: RobotDescription, params: dict, field: str) -> None:
    for name, value in desc.values(params).items():
        if not math.isfinite(value):
            raise ScenarioError(field, f"the derived quantity {name} is not finite with these values")


#: Parameter names of the operator's (7) and the environment's (8) mass, damping and stiffness.
IMPEDANCE_NAMES = {"operator": ("m_h", "b_h", "k_h"), "environment": ("m_e", "b_e", "k_e")}


def _believed(table: Any, field: str, desc: RobotDescription, contact: str) -> dict[str, float]:
    """Believed values: robot parameters (checked as true values are) and the operator or environment terms."""
    if not isinstance(table, dict):
        raise ScenarioError(field, "must be a table of values, e.g. { link2_mass = 0.8 }")
    _no_extra(table, set(desc.parameter_names) | set(IMPEDANCE_NAMES[contact]), field)
    out = {}
    by_name = {p.name: p for p in desc.parameters}
    for name, value in table.items():
        if name in by_name:
            out[name] = _parameter(by_name[name], value, f"{field}.{name}", signed=not _builtin(desc))
        else:
            out[name] = _number(value, f"{field}.{name}", low=0.0)
    _check_derived(desc, {k: v for k, v in out.items() if k in by_name}, field)
    return out


def _parameter(p, value: Any, field: str, signed: bool = False) -> float:
    """A robot parameter: a finite number inside the plausible range of its unit
    (:data:`~teleadapt.models.plausibility.PLAUSIBLE_RANGES`: lengths 1e-6..1e3 m, masses 1e-9..1e6 kg, ...).

    A built-in datasheet's lengths and masses are > 0 (angles any sign).  A URDF or DH robot's values
    (``signed``) are coordinates — joint offsets, first moments ``m c``, products of inertia — of either sign:
    only their magnitude is bounded above, and a mass must still be > 0."""
    from ..models.plausibility import implausible

    if p.unit == "rad":
        return _number(value, field)
    if signed and p.unit != "kg":
        v = _number(value, field)
        why = implausible(abs(v), p.unit, lower=False)
    else:
        v = _number(value, field, low=0.0, low_open=True)
        why = implausible(v, p.unit)
    if why:
        raise ScenarioError(field, why)
    return v


def _check_pair(master: RobotDescription, slave: RobotDescription) -> None:
    """Master and slave share one task space (dimension, unit); their joint counts may differ."""
    if master.m != slave.m or master.task_unit != slave.task_unit:
        raise ScenarioError(
            "slave.robot",
            f"{slave.name}'s task ({slave.m} axes in {slave.task_unit}) differs from the master {master.name}'s "
            f"({master.m} in {master.task_unit}): both sides must share one task space (choose task_axes)",
        )


def parse_scenario(data: dict, *, base_dir: str | Path | None = None) -> Scenario:
    """Validate a scenario given as a parsed TOML document (a ``dict``, e.g. from ``tomllib.loads``).

    Parameters
    ----------
    data : dict
        The document: ``name``, ``duration`` [s], ``robot``, ``master``, ``slave``, ``gains``, ... in SI
        units (lengths [m], masses [kg], stiffness [N/m], damping [N s/m], times [s]), as in the files
        under ``teleadapt/scenarios/data/``.
    base_dir : str or pathlib.Path, optional
        The folder relative robot paths (``robot = "arms/my_arm.urdf"``) are read from: the scenario
        file's folder (:func:`load_scenario` passes it); default the current folder.

    Returns
    -------
    Scenario

    Raises
    ------
    ScenarioError
        A field is missing, unknown, of the wrong type or out of range; ``exc.field`` is its dotted path
        (``master.parameters.m1``).
    """
    top = {
        "name",
        "title",
        "duration",
        "controllers",
        "robot",
        "gravity",
        "parameterization",
        "master",
        "slave",
        "gains",
        "simulation",
        "timing",
        "sensors",
        "protection",
        "claims",
        "settling_threshold",
        "channel",
        "plant",
    }
    _no_extra(data, top, "")
    name = _take(data, "name", "")
    if not isinstance(name, str) or not name.isidentifier():
        raise ScenarioError("name", f"must be an identifier-like string (letters, digits, _), got {name!r}")
    duration = _number(_take(data, "duration", ""), "duration", low=0.0, low_open=True)
    ctrls = _take(data, "controllers", "")
    if not isinstance(ctrls, list) or not ctrls:
        raise ScenarioError("controllers", f"must be a non-empty list of names from {sorted(CONTROLLER_NAMES)}")
    controllers = tuple(_choice(c, f"controllers[{i}]", sorted(CONTROLLER_NAMES)) for i, c in enumerate(ctrls))
    for i, c in enumerate(controllers):
        if c in controllers[:i]:
            first = controllers.index(c)
            raise ScenarioError(
                f"controllers[{i}]", f"{c!r} is listed twice (also controllers[{first}]); list each controller once"
            )
    gravity = _number(_take(data, "gravity", "", 0.0), "gravity", low=0.0)
    base = None if base_dir is None else Path(base_dir)
    master = _side(_take(data, "master", ""), "master", data.get("robot"), base)
    slave = _side(_take(data, "slave", ""), "slave", data.get("robot"), base)
    _check_pair(master.robot, slave.robot)
    paper = all(side.robot.paper_theta_d is not None for side in (master, slave))
    parameterization = _choice(
        _take(data, "parameterization", "", "paper" if paper else "base"), "parameterization", PARAMETERIZATIONS
    )
    if parameterization == "paper" and not paper:
        raise ScenarioError(
            "parameterization",
            "the paper prints a parameter vector only for its own robots (two_link_planar and its tool and "
            "camera variants, rehab_robot); use 'base' or 'grouped'",
        )
    gains = _gains(_take(data, "gains", ""), master, slave)

    s = data.get("simulation", {})
    if not isinstance(s, dict):
        raise ScenarioError("simulation", "must be a table")
    _no_extra(
        s,
        {"method", "rtol", "atol", "output_dt", "peer_acceleration", "filter_time_constant", "max_steps"},
        "simulation",
    )
    max_steps = s.get("max_steps", SimulationSpec.max_steps)
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 1:
        raise ScenarioError("simulation.max_steps", f"must be an integer >= 1 (integrator steps), got {max_steps!r}")
    sim = SimulationSpec(
        method=_choice(s.get("method", "DOP853"), "simulation.method", INTEGRATORS),
        rtol=_number(s.get("rtol", 1e-8), "simulation.rtol", low=0.0, low_open=True, high=0.1),
        atol=_number(s.get("atol", 1e-10), "simulation.atol", low=0.0, low_open=True),
        output_dt=_number(s.get("output_dt", 0.01), "simulation.output_dt", low=0.0, low_open=True, high=duration),
        peer_acceleration=_choice(
            s.get("peer_acceleration", "exact"), "simulation.peer_acceleration", PEER_ACCELERATION
        ),
        filter_time_constant=_number(
            s.get("filter_time_constant", 0.01), "simulation.filter_time_constant", low=0.0, low_open=True
        ),
        max_steps=max_steps,
    )
    timing = _timing(data.get("timing", {}), duration)
    if timing.policy == "sampled":
        every = sim.output_dt / timing.dt
        if abs(every - round(every)) > 1e-9 * every:
            raise ScenarioError(
                "simulation.output_dt",
                f"must be a whole number of samples timing.dt = {timing.dt:g} s "
                f"in sampled timing, got {sim.output_dt:g} s",
            )
    if timing.policy == "sampled" and sim.peer_acceleration == "exact":
        raise ScenarioError(
            "simulation.peer_acceleration",
            "a sampled controller has no exact peer acceleration: use 'filtered' or 'zero'",
        )
    claims = data.get("claims", {})
    if not isinstance(claims, dict) or not all(isinstance(v, str) for v in claims.values()):
        raise ScenarioError("claims", "must be a table of strings")
    scenario = Scenario(
        name=name,
        title=str(data.get("title", name)),
        duration=duration,
        controllers=controllers,
        robot=master.robot.name if master.robot == slave.robot else f"{master.robot.name}+{slave.robot.name}",
        gravity=gravity,
        parameterization=parameterization,
        master=master,
        slave=slave,
        gains=gains,
        simulation=sim,
        timing=timing,
        sensors=_sensors(data.get("sensors", {})),
        protection=_protection(data.get("protection", {}), master, slave),
        claims=dict(claims),
        settling_threshold=None
        if "settling_threshold" not in data
        else _number(data["settling_threshold"], "settling_threshold", low=0.0, low_open=True),
        channel=parse_channel(data.get("channel", {})),
        plant=parse_plant(data.get("plant", "analytic"), slave),
    )
    if not scenario.channel.ideal and timing.policy != "sampled":
        raise ScenarioError(
            "channel",
            "delay, jitter and loss need timing.policy = 'sampled' (the channel delivers whole controller "
            "samples); teleadapt reproduce --delay runs a continuous scenario as its 1 kHz sampled counterpart",
        )
    for tag in ("m", "s"):
        if getattr(scenario.protection, f"tau_max_{tag}") is not None and timing.policy != "sampled":
            raise ScenarioError(
                f"protection.tau_max_{tag}",
                "torque saturation needs timing.policy = 'sampled' "
                "(the exact continuous loop is affine in the torques)",
            )
    return scenario


def _gains(g: Any, master: SideSpec, slave: SideSpec) -> dict[str, Any]:
    """Table 2 form (``alpha``, ``K_m``, ``K_s``) or Table 4 form (``K_mv, K_mp, K_sv, K_sp``).

    The Table 4 form is ``K_v dxd + K_p dx = K_v (dxd + alpha dx)`` with ``alpha = K_p / K_v`` per side
    (Section 5.2), so ``K_p`` must be a scalar multiple of ``K_v``.  ``K`` gains are (m, m), ``L_*k``
    (w, w), ``L_*d`` one per dynamic parameter.  A redundant robot (m < n) may add ``null_space_gain``
    [1/s] (>= 0) and ``q_null`` (n joint angles [rad]; ``q_null_m`` / ``q_null_s`` per side when the robots'
    joint counts differ): ``qd_r`` gains ``-k_N (I - J^+ J)(q - q_null)``;
    ``joint_damping`` [N m s/rad] (>= 0, any robot) adds ``-k_D s`` to the torque.
    """
    if not isinstance(g, dict):
        raise ScenarioError("gains", "must be a table")
    m, n = master.robot.m, master.robot.n
    common = {"L_md", "L_sd", "L_mk", "L_sk", "null_space_gain", "q_null", "q_null_m", "q_null_s", "joint_damping"}
    table4 = any(k in g for k in ("K_mv", "K_mp", "K_sv", "K_sp"))
    out: dict[str, Any] = {}
    if table4:
        _no_extra(g, common | {"K_mv", "K_mp", "K_sv", "K_sp"}, "gains")
        for tag in ("m", "s"):
            K_v = _spd(_take(g, f"K_{tag}v", "gains"), f"gains.K_{tag}v", m)
            K_p = _spd(_take(g, f"K_{tag}p", "gains"), f"gains.K_{tag}p", m)
            ratio = K_p[0, 0] / K_v[0, 0]
            if not np.allclose(K_p, ratio * K_v, rtol=1e-12, atol=0.0):
                raise ScenarioError(
                    f"gains.K_{tag}p", f"must be a scalar multiple of gains.K_{tag}v (alpha = K_p / K_v per side)"
                )
            out[f"alpha_{tag}"] = float(ratio)
            out[f"K_{tag}"] = K_v
    else:
        _no_extra(g, common | {"alpha", "alpha_m", "alpha_s", "K_m", "K_s"}, "gains")
        for tag in ("m", "s"):
            key = f"alpha_{tag}" if f"alpha_{tag}" in g else "alpha"
            out[f"alpha_{tag}"] = _number(_take(g, key, "gains"), f"gains.{key}", low=0.0, low_open=True)
            out[f"K_{tag}"] = _spd(_take(g, f"K_{tag}", "gains"), f"gains.K_{tag}", m)
    for key, side in (("L_mk", master), ("L_sk", slave)):
        out[key] = _spd(_take(g, key, "gains"), f"gains.{key}", len(side.robot.kinematic))
    out["null_space_gain"] = _number(g.get("null_space_gain", 0.0), "gains.null_space_gain", low=0.0)
    n_s = slave.robot.n
    if out["null_space_gain"] > 0.0 and m == n and m == n_s:
        raise ScenarioError(
            "gains.null_space_gain", f"needs a redundant robot (task dimension m < n); here m = n = {n}"
        )
    # q_null: one vector for two robots of one joint count, or q_null_m / q_null_s, one per side
    if "q_null" in g and n != n_s:
        raise ScenarioError(
            "gains.q_null",
            f"master and slave have {n} and {n_s} joints: give q_null_m ({n} angles) and q_null_s ({n_s}) instead",
        )
    for tag, side in (("m", master), ("s", slave)):
        joints = side.robot.n
        key = f"q_null_{tag}"
        default = g["q_null"] if "q_null" in g else [0.0] * joints
        out[key] = _vector(g.get(key, default), f"gains.{key}" if key in g else "gains.q_null", joints)
    out["joint_damping"] = _number(g.get("joint_damping", 0.0), "gains.joint_damping", low=0.0)
    for key, side in (("L_md", master), ("L_sd", slave)):
        # with `believed` the length of theta_d is known only once the model is derived: a scalar gain
        # stays a float and a list its diagonal, sized (and checked) by sim.build.resolve_scenario
        size = None if side.theta_hat_d0 is None else len(side.theta_hat_d0)
        out[key] = _spd(_take(g, key, "gains"), f"gains.{key}", size)
    return out


def gain_matrix(value: Any, size: int, field: str) -> np.ndarray:
    """A gain of :func:`_spd` with a deferred size as a ``(size, size)`` matrix, or a ScenarioError naming
    ``field`` when its entries do not match ``size`` (e.g. one per dynamic parameter)."""
    if isinstance(value, float):
        return value * np.eye(size)
    mat = np.asarray(value, dtype=float)
    if mat.shape != (size, size):
        raise ScenarioError(
            field, f"must be a scalar, {size} diagonal entries or a {size}x{size} matrix, got {mat.shape[0]} entries"
        )
    return mat


def _timing(t: Any, duration: float) -> TimingSpec:
    if not isinstance(t, dict):
        raise ScenarioError("timing", "must be a table")
    _no_extra(t, {"policy", "dt", "substeps", "velocity_cutoff_hz", "acceleration_cutoff_hz"}, "timing")
    policy = _choice(t.get("policy", "continuous"), "timing.policy", TIMING_POLICIES)
    dt = _number(t.get("dt", 1e-3), "timing.dt", low=0.0, low_open=True, high=duration)
    if not whole_samples(duration, dt):
        raise ScenarioError("timing.dt", f"must divide the duration {duration:g} s into whole samples, got {dt:g} s")
    nyquist = 0.5 / dt
    cut = {}
    for key, default in (("velocity_cutoff_hz", 50.0), ("acceleration_cutoff_hz", 20.0)):
        v = _number(t.get(key, default), f"timing.{key}", low=0.0, low_open=True)
        if policy == "sampled" and v >= nyquist:
            raise ScenarioError(
                f"timing.{key}", f"must be below the Nyquist frequency 1/(2 dt) = {nyquist:g} Hz, got {v:g} Hz"
            )
        cut[key] = v
    substeps = t.get("substeps", 2)
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ScenarioError("timing.substeps", f"must be an integer >= 1, got {substeps!r}")
    return TimingSpec(policy=policy, dt=dt, substeps=substeps, **cut)


def _sensors(t: Any) -> SensorSpec:
    if not isinstance(t, dict):
        raise ScenarioError("sensors", "must be a table")
    _no_extra(t, {"encoder_counts", "joint_noise_std", "task_noise_std", "measure_velocity", "seed"}, "sensors")
    counts = t.get("encoder_counts")
    if counts is not None and (isinstance(counts, bool) or not isinstance(counts, int) or counts < 4):
        raise ScenarioError("sensors.encoder_counts", f"must be an integer >= 4 counts per revolution, got {counts!r}")
    mv = t.get("measure_velocity", False)
    if not isinstance(mv, bool):
        raise ScenarioError("sensors.measure_velocity", f"must be true or false, got {mv!r}")
    seed = t.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError("sensors.seed", f"must be an integer >= 0, got {seed!r}")
    return SensorSpec(
        encoder_counts=counts,
        joint_noise_std=_number(t.get("joint_noise_std", 0.0), "sensors.joint_noise_std", low=0.0),
        task_noise_std=_number(t.get("task_noise_std", 0.0), "sensors.task_noise_std", low=0.0),
        measure_velocity=mv,
        seed=seed,
    )


def _bounds(value: Any, field: str, initial: tuple[float, ...] | None):
    """Box bounds, one ``[low, high]`` pair per estimate; ``initial`` None (estimates from ``believed``, not
    yet derived): the count and the containment are checked by :func:`check_bounds` later."""
    if value is None:
        return None
    if not isinstance(value, list) or (initial is not None and len(value) != len(initial)) or not value:
        count = "" if initial is None else f"{len(initial)} "
        raise ScenarioError(field, f"must be a list of {count}[low, high] pairs, got {value!r}")
    pairs = [_vector(v, f"{field}[{j}]", 2) for j, v in enumerate(value)]
    for j, (lo, hi) in enumerate(pairs):
        if not lo < hi:
            raise ScenarioError(f"{field}[{j}]", f"needs low < high, got [{lo:g}, {hi:g}]")
    if initial is not None:
        check_bounds(tuple(pairs), initial, field)
    return tuple(pairs)


def check_bounds(pairs, initial, field: str) -> None:
    """The box ``pairs`` holds one pair per initial estimate and contains it (ScenarioError naming ``field``)."""
    if len(pairs) != len(initial):
        raise ScenarioError(field, f"must be a list of {len(initial)} [low, high] pairs, got {len(pairs)}")
    for j, (lo, hi) in enumerate(pairs):
        if not lo <= initial[j] <= hi:
            raise ScenarioError(f"{field}[{j}]", f"[{lo:g}, {hi:g}] excludes the initial estimate {initial[j]:g}")


def _protection(t: Any, master: SideSpec, slave: SideSpec) -> ProtectionSpec:
    if not isinstance(t, dict):
        raise ScenarioError("protection", "must be a table")
    keys = {
        "theta_hat_md_bounds",
        "theta_hat_mk_bounds",
        "theta_hat_sd_bounds",
        "theta_hat_sk_bounds",
        "damped_inverse",
        "tau_max_m",
        "tau_max_s",
    }
    _no_extra(t, keys, "protection")
    bounds = {}
    for tag, side in (("m", master), ("s", slave)):
        bounds[f"{tag}d"] = _bounds(
            t.get(f"theta_hat_{tag}d_bounds"), f"protection.theta_hat_{tag}d_bounds", side.theta_hat_d0
        )
        bounds[f"{tag}k"] = _bounds(
            t.get(f"theta_hat_{tag}k_bounds"), f"protection.theta_hat_{tag}k_bounds", side.theta_hat_k0
        )
    dls = t.get("damped_inverse")
    if dls is not None:
        if not isinstance(dls, dict):
            raise ScenarioError("protection.damped_inverse", "must be a table with epsilon and lambda_max")
        _no_extra(dls, {"epsilon", "lambda_max"}, "protection.damped_inverse")
        dls = (
            _number(
                _take(dls, "epsilon", "protection.damped_inverse"),
                "protection.damped_inverse.epsilon",
                low=0.0,
                low_open=True,
            ),
            _number(
                _take(dls, "lambda_max", "protection.damped_inverse"), "protection.damped_inverse.lambda_max", low=0.0
            ),
        )
    tau = {}
    side_n = {"m": master.robot.n, "s": slave.robot.n}
    for tag in ("m", "s"):
        v = t.get(f"tau_max_{tag}")
        if v is not None:
            v = tuple(
                _number(x, f"protection.tau_max_{tag}[{j}]", low=0.0, low_open=True)
                for j, x in enumerate(_vector(v, f"protection.tau_max_{tag}", side_n[tag]))
            )
        tau[tag] = v
    return ProtectionSpec(bounds=bounds, damped_inverse=dls, tau_max_m=tau["m"], tau_max_s=tau["s"])


def parse_channel(t: Any) -> ChannelSpec:
    """A ``[channel]`` table validated into a :class:`ChannelSpec` (ScenarioError naming the field)."""
    if not isinstance(t, dict):
        raise ScenarioError("channel", "must be a table")
    _no_extra(t, set(ChannelSpec.__dataclass_fields__), "channel")

    def ms(key: str, default: float) -> float:
        return _number(t.get(key, default), f"channel.{key}", low=0.0, high=MAX_DELAY_MS)

    delay = ms("delay_ms", 0.0)
    back = ms("delay_ms_slave_to_master", delay)
    variation = ms("variation_ms", 0.0)
    if variation > min(delay, back):
        raise ScenarioError(
            "channel.variation_ms",
            f"must be <= both one-way delays ({delay:g} ms and {back:g} ms): a delay cannot be negative; "
            f"got {variation:g} ms",
        )
    period = _number(t.get("variation_period_s", 10.0), "channel.variation_period_s", low=0.0, low_open=True)
    rate = 2.0 * math.pi * variation / 1000.0 / period
    if not rate < 1.0:
        raise ScenarioError(
            "channel.variation_period_s",
            f"the delay's rate 2 pi variation / period = {rate:.3g} must be < 1: lengthen the period "
            f"(> {2.0 * math.pi * variation / 1000.0:.3g} s) or lower variation_ms",
        )
    jitter = ms("jitter_ms", 0.0)
    loss = _number(t.get("loss", 0.0), "channel.loss", low=0.0)
    if not loss < 1.0:
        raise ScenarioError("channel.loss", f"must lie in [0, 1) (a probability; 1 loses everything), got {loss!r}")
    burst = t.get("burst")
    if burst is not None:
        burst = _number(burst, "channel.burst", low=1.0)
        if loss == 0.0:
            raise ScenarioError(
                "channel.burst",
                f"is given without channel.loss: burst ({burst:g}) is the mean length of a run of lost packets, "
                "so give channel.loss in (0, 1) too (the long-run loss rate), or leave burst out",
            )
        least = burst_minimum(loss)
        if burst < least:
            raise ScenarioError(
                "channel.burst",
                f"must be >= {least:g} packets with channel.loss = {loss:g} (loss / (1 - loss): the runs of good "
                f"packets between bursts, burst (1 - loss) / loss on average, are at least one long), got {burst:g}",
            )
    seed = t.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ScenarioError("channel.seed", f"must be an integer >= 0, got {seed!r}")
    return ChannelSpec(delay, back, variation, period, jitter, loss, burst, seed)


def parse_plant(t: Any, slave: SideSpec | None = None) -> PlantSpec:
    """``plant = "mujoco"`` or a ``[plant]`` table validated into a :class:`PlantSpec` (ScenarioError naming
    the field); ``slave`` (its task axes and environment) is needed for a wall."""
    if isinstance(t, str):
        t = {"kind": t}
    if not isinstance(t, dict):
        raise ScenarioError("plant", f"must be one of {list(PLANT_KINDS)} or a table with kind, integrator, wall")
    _no_extra(t, {"kind", "integrator", "wall"}, "plant")
    kind = _choice(t.get("kind", "analytic"), "plant.kind", PLANT_KINDS)
    integrator = _choice(t.get("integrator", "RK4"), "plant.integrator", MUJOCO_INTEGRATORS)
    w = t.get("wall")
    if w is None:
        return PlantSpec(kind, integrator)
    if not isinstance(w, dict):
        raise ScenarioError("plant.wall", "must be a table with axis, side, gap, friction, tool_radius")
    _no_extra(w, {"axis", "side", "gap", "friction", "tool_radius", "contact_timeconst", "modeled"}, "plant.wall")
    modeled = w.get("modeled", True)
    if not isinstance(modeled, bool):
        raise ScenarioError("plant.wall.modeled", f"must be true or false, got {modeled!r}")
    labels = slave.robot.task_labels if slave is not None else ()
    axis = _choice(_take(w, "axis", "plant.wall"), "plant.wall.axis", labels)
    if kind == "mujoco" and slave is not None and not slave.interaction.m > 0.0:
        raise ScenarioError(
            "slave.environment.m",
            f"a wall is a plate of the environment's mass: must be > 0 kg with [plant.wall], "
            f"got {slave.interaction.m:g}",
        )
    return PlantSpec(
        kind,
        integrator,
        WallSpec(
            axis=labels.index(axis),
            side=_SIDES[_choice(w.get("side", "positive"), "plant.wall.side", list(_SIDES))],
            gap=_number(w.get("gap", 0.0), "plant.wall.gap", low=0.0, high=10.0),
            friction=_number(w.get("friction", 0.0), "plant.wall.friction", low=0.0, high=10.0),
            tool_radius=_number(w.get("tool_radius", 0.01), "plant.wall.tool_radius", low=0.0, low_open=True, high=1.0),
            contact_timeconst=_number(
                w.get("contact_timeconst", 0.002), "plant.wall.contact_timeconst", low=0.0, low_open=True, high=1.0
            ),
            modeled=modeled,
        ),
    )


def _friction(t: Any, field: str, n: int, urdf=()) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The true plant's joint friction: the table's, else the URDF's ``<dynamics>`` (``damping`` viscous
    [N m s/rad], ``friction`` Coulomb [N m]), else none."""
    if t is None:
        if urdf:
            return tuple(float(f.damping) for f in urdf), tuple(float(f.friction) for f in urdf)
        return (0.0,) * n, (0.0,) * n
    if not isinstance(t, dict):
        raise ScenarioError(field, "must be a table with viscous and coulomb")
    _no_extra(t, {"viscous", "coulomb"}, field)
    vis = tuple(
        _number(v, f"{field}.viscous[{j}]", low=0.0)
        for j, v in enumerate(_vector(t.get("viscous", [0.0] * n), f"{field}.viscous", n))
    )
    cou = tuple(
        _number(v, f"{field}.coulomb[{j}]", low=0.0)
        for j, v in enumerate(_vector(t.get("coulomb", [0.0] * n), f"{field}.coulomb", n))
    )
    return vis, cou


def whole_samples(duration: float, dt: float) -> bool:
    """Whether ``duration`` [s] is a whole number (>= 1) of samples ``dt`` [s], to 1e-9 relative."""
    ratio = duration / dt
    if not math.isfinite(ratio):  # e.g. 1e308 s in 1 ms samples
        return False
    steps = round(ratio)
    return steps >= 1 and abs(steps * dt - duration) <= 1e-9 * duration


def with_duration(sc: Scenario, duration: Any, field: str = "duration") -> Scenario:
    """``sc`` with its duration [s] replaced, checked as a scenario file's ``duration`` is (a finite number
    > 0, a whole number of samples ``timing.dt``, at least ``simulation.output_dt``); a
    :class:`ScenarioError` names ``field`` (e.g. ``"--duration"``) otherwise."""
    import dataclasses

    T = _number(duration, field, low=0.0, low_open=True)
    dt = sc.timing.dt
    if not whole_samples(T, dt):
        ratio = T / dt
        near = f"; e.g. {max(1, round(ratio)) * dt:g} s" if math.isfinite(ratio) else ""
        raise ScenarioError(
            field,
            f"must be a whole number of samples timing.dt = {dt:g} s of {sc.name}, got "
            f"{T:g} s ({ratio:.6g} samples{near})",
        )
    if sc.simulation.output_dt > T:
        raise ScenarioError(
            field,
            f"must be at least the recording interval simulation.output_dt = "
            f"{sc.simulation.output_dt:g} s of {sc.name}, got {T:g} s",
        )
    return dataclasses.replace(sc, duration=T)


#: A scenario file larger than this is refused unread [B].
MAX_SCENARIO_BYTES = 16 * 2**20


def read_scenario_text(path: str | Path) -> str:
    """The text of a scenario file; a :class:`ScenarioError` (field ``scenario``) with a one-line reason for a
    file that is missing, a folder, unreadable, binary, not UTF-8 or too large to be a scenario."""
    path = Path(path)
    try:
        if path.is_dir():
            raise ScenarioError("scenario", f"{path} is a folder, not a scenario file")
        with open(path, "rb") as fh:
            raw = fh.read(MAX_SCENARIO_BYTES + 1)
    except FileNotFoundError:
        raise ScenarioError("scenario", f"file not found: {path}") from None
    except PermissionError:
        raise ScenarioError("scenario", f"cannot read {path}: permission denied") from None
    except OSError as exc:
        raise ScenarioError("scenario", f"cannot read {path}: {exc.strerror or exc}") from None
    if len(raw) > MAX_SCENARIO_BYTES:
        raise ScenarioError(
            "scenario",
            f"{path} is larger than {MAX_SCENARIO_BYTES // 2**20} MiB: not a scenario file (a TOML text file)",
        )
    if b"\x00" in raw:
        raise ScenarioError("scenario", f"{path} is a binary file, not a scenario (a TOML text file)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            "scenario",
            f"{path} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
            f"{exc.start}); a scenario is a TOML file in UTF-8",
        ) from None


def absolute_robot_paths(doc: dict, base_dir: str | Path) -> dict:
    """A copy of the document ``doc`` with its robot files (``robot``, ``master.robot``, ``slave.robot``
    naming a file rather than a built-in robot) made absolute against ``base_dir``."""
    import copy

    from ..models.catalog import ROBOTS

    out = copy.deepcopy(doc)
    tables = [out] + [out[k] for k in ("master", "slave") if isinstance(out.get(k), dict)]
    for table in tables:
        value = table.get("robot")
        if isinstance(value, str) and value not in ROBOTS and not Path(value).is_absolute():
            table["robot"] = str((Path(base_dir) / value).resolve())
    return out


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Parameters
    ----------
    path : str or pathlib.Path
        A TOML scenario file (UTF-8), e.g. ``teleadapt.builtin_scenario("free_motion")``.  Its quantities
        are in SI units: times [s], lengths [m], masses [kg], stiffness [N/m], damping [N s/m], forces [N].

    Returns
    -------
    Scenario
        The validated scenario, ready for ``teleadapt.simulate``.

    Raises
    ------
    ScenarioError
        The file is unreadable, not TOML, or a field is bad; ``exc.field`` names it.
    """
    path = Path(path)
    text = read_scenario_text(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError("scenario", f"{path} is not valid TOML: {exc}") from None
    return parse_scenario(data, base_dir=path.parent)
