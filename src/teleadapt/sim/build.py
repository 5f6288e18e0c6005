"""Turn a validated :class:`~teleadapt.scenarios.schema.Scenario` into a closed loop and its initial state.

:func:`resolve_scenario` first derives what the file leaves open and checks what needs the compiled
model — the start pose (``q0`` by inverse kinematics from ``x0``, or ``x0 = h(q0)``), the initial estimates
from the ``believed`` values, the count of ``theta_hat_d0`` and its gains and bounds, the Jacobians at the
start — raising a :class:`~teleadapt.scenarios.schema.ScenarioError` that names the field, before
anything runs.  Validation (:mod:`teleadapt.scenarios.schema`) derives nothing; this is where derivation
starts.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..control.peb import PEBGains, make_controller
from ..control.robust import BoxProjection, DampedInverse
from ..control.sampled import SampledPEB
from ..interaction.forces import ZeroForce
from ..models.model import SideModel, UncertainSelectionError, numeric_inverse_kinematics, side_model
from ..models.regressor import ParameterizationError
from ..scenarios.schema import IMPEDANCE_NAMES, ScenarioError, check_bounds, gain_matrix
from .closed_loop import ClosedLoop, Side
from .contact import PenaltyWall
from .diagnosis import condition_number
from .friction import Friction
from .plant import Plant, SensorModel

__all__ = [
    "side_models",
    "build_sides",
    "build_loop",
    "build_sampled",
    "initial_state",
    "resolve_scenario",
    "START_JACOBIAN_CONDITION",
]

#: Largest condition number of the Jacobian at the start pose, true ``J(q0)`` or estimated
#: ``J(q0, theta_hat_k0)``: 1e8 ~ 1/sqrt(machine epsilon), beyond which the controller's ``J_hat^-1``
#: loses more than half of the 16 significant digits, i.e. the pose is singular to working precision.
#: Poses merely close to a singularity pass (the built-in ones have at most 2.8); if the loop then fails,
#: the run-time diagnosis names the ill-conditioned Jacobian.
START_JACOBIAN_CONDITION = 1e8


def side_models(sc) -> tuple[SideModel, SideModel]:
    """Compiled master/operator and slave/environment models for a scenario."""
    out = []
    wall = sc.plant.wall
    for name, spec in (("master", sc.master), ("slave", sc.slave)):
        # a wall the controllers do not model: the slave's model is the robot's alone
        unmodeled = spec.kind == "environment" and wall is not None and not wall.modeled
        try:
            out.append(
                side_model(
                    spec.robot,
                    spec.kind,
                    gravity=sc.gravity,
                    active=(False, False, False) if unmodeled else spec.interaction.active,
                    force_axes=() if unmodeled else spec.force.axes,
                    parameterization=sc.parameterization,
                    impedance_axes=None if unmodeled else spec.interaction.axes,
                )
            )
        except UncertainSelectionError as exc:
            raise ScenarioError(f"{name}.uncertain", str(exc)) from None
        except ParameterizationError as exc:
            raise ScenarioError("parameterization", f"{exc}; 'grouped' derives a vector that fits") from None
    return out[0], out[1]


def resolve_scenario(sc):
    """``sc`` with its start pose and initial estimates derived and checked (see the module docstring).

    Returns a scenario whose sides all have ``q0``, ``x0``, ``theta_hat_d0`` and ``theta_hat_k0``, whose
    ``L_*d`` gains are matrices; a scenario already resolved is returned as is.
    """
    if sc.resolved:
        return sc
    sc = dataclasses.replace(sc, master=_resolve_start(sc.master, "master"), slave=_resolve_start(sc.slave, "slave"))
    models = side_models(sc)
    gains = dict(sc.gains)
    bounds = dict(sc.protection.bounds)
    sides = []
    for spec, model, tag, name in zip((sc.master, sc.slave), models, "ms", ("master", "slave"), strict=True):
        th_k = spec.theta_hat_k0
        if th_k is None:
            th_k = tuple(float(v) for v in spec.robot.theta_k_values(_robot_given(spec, spec.believed)))
        th_d = spec.theta_hat_d0
        if th_d is None:
            p_hat = model.parameter_vector(_side_values(spec, _robot_values(spec, spec.believed), spec.believed))
            f0 = _believed_force(spec)
            for axis, idx in enumerate(model.force_index):
                if idx >= 0:
                    p_hat[idx] = f0[axis]
            th_d = tuple(float(v) for v in model.theta_d(p_hat))
        elif len(th_d) != model.p_d:
            raise ScenarioError(
                f"{name}.theta_hat_d0",
                f"must have {model.p_d} entries, one per parameter {list(model.theta_d_names)}, got {len(th_d)}",
            )
        gains[f"L_{tag}d"] = gain_matrix(gains[f"L_{tag}d"], model.p_d, f"gains.L_{tag}d")
        for kind, initial in (("d", th_d), ("k", th_k)):
            if bounds[f"{tag}{kind}"] is not None:
                check_bounds(bounds[f"{tag}{kind}"], initial, f"protection.theta_hat_{tag}{kind}_bounds")
        _check_start_jacobians(spec.robot, name, spec.x0, spec.q0, spec.parameters, th_k)
        sides.append(dataclasses.replace(spec, theta_hat_d0=th_d, theta_hat_k0=th_k))
    return dataclasses.replace(sc, master=sides[0], slave=sides[1], gains=gains, resolved=True)


def _believed_force(spec) -> np.ndarray:
    """``f*(0)`` as the controller believes it: the exogenous force as it is, a spring anchored at ``x(0)``
    folded in with the believed stiffness (``K_believed x(0)``, the offset the believed spring cancels
    at the start: with the true ``K`` there, a believed ``K`` that differs would leave a force of
    ``(K - K_believed) x(0)`` at rest)."""
    it = spec.interaction
    k = float((spec.believed or {}).get(IMPEDANCE_NAMES[spec.kind][2], it.k))
    return np.asarray(dataclasses.replace(spec, interaction=dataclasses.replace(it, k=k)).force(0.0), float)


def _robot_given(spec, given: dict | None) -> dict:
    """The robot parameters among ``given`` (believed values may also name interaction terms)."""
    names = set(spec.robot.parameter_names)
    return {k: v for k, v in (given or {}).items() if k in names}


def _robot_values(spec, given: dict | None) -> dict:
    """Robot parameter values and derived quantities: the nominal (file or datasheet) ones, with ``given``
    overriding them."""
    return spec.robot.values(_robot_given(spec, given))


def _side_values(spec, robot: dict, interaction: dict | None = None) -> dict:
    """Every value of the side model's ``p``: the ``robot`` values and the operator or environment terms
    present (terms that are zero in the scenario are not parameters of the model at all), from
    ``interaction`` where it names them, else the scenario's own."""
    it = spec.interaction
    values = dict(robot)
    for key, v in zip(IMPEDANCE_NAMES[spec.kind], (it.m, it.b, it.k), strict=True):
        if v != 0.0:
            values[key] = (interaction or {}).get(key, v)
    return values


def _robot_alone(desc, side: str) -> SideModel:
    """The compiled model of ``desc`` alone (no operator or environment terms), as the inverse kinematics and
    the start checks use it; a ScenarioError naming ``<side>.uncertain`` when its uncertain values leave a part
    of the model that no parameter carries."""
    try:
        return side_model(desc, "environment", active=(False, False, False))
    except UncertainSelectionError as exc:
        raise ScenarioError(f"{side}.uncertain", str(exc)) from None


def _resolve_start(spec, name: str):
    """The side with both ``q0`` [rad] and ``x0`` [task unit]: inverse kinematics of ``x0`` with the true
    values (the ``elbow`` branch, or from ``ik_seed``), or the task map at ``q0``."""
    desc = spec.robot
    if spec.q0 is not None and spec.x0 is not None:
        return spec
    mdl = _robot_alone(desc, name)
    p = mdl.parameter_vector(desc.values(spec.parameters))
    if spec.q0 is not None:
        x0 = tuple(float(v) for v in mdl.h(np.asarray(spec.q0, float), p))
        return dataclasses.replace(spec, x0=x0)
    try:
        if spec.ik_seed is None and desc.ik is not None:
            q0 = tuple(float(v) for v in desc.ik(spec.x0, spec.parameters, spec.elbow))
        else:
            q0 = numeric_inverse_kinematics(desc, spec.x0, spec.parameters, spec.elbow, seed=spec.ik_seed)
    except ValueError as exc:
        raise ScenarioError(f"{name}.x0", str(exc)) from None
    return dataclasses.replace(spec, q0=q0)


def _check_start_jacobians(desc, tag: str, x0, q0, params: dict, theta_hat_k0) -> None:
    """The true Jacobian at the start pose ``q0`` and the initial estimate ``J(q0, theta_hat_k0)`` must not be
    singular (condition number <= :data:`START_JACOBIAN_CONDITION`).  Uses the compiled model of the robot
    alone, the one the numeric inverse kinematics uses (cached in-process and on disk)."""
    mdl = _robot_alone(desc, tag)
    q = np.asarray(q0, dtype=float)
    p = mdl.parameter_vector(desc.values(params))
    bound = START_JACOBIAN_CONDITION
    c_true = condition_number(mdl.J(q, p))
    start = f"{tag}.x0" if x0 is not None else f"{tag}.q0"
    if not c_true <= bound:
        raise ScenarioError(
            start,
            f"x0 = {list(x0)} is a singular pose of {desc.name} (q0 = "
            f"{np.round(q, 4).tolist()} rad): the Jacobian there has condition number "
            f"{c_true:.3g}, and a start pose needs <= {bound:g}; a stretched or folded "
            "arm: move x0 inside the workspace, away from its boundary and from the base",
        )
    c_hat = condition_number(mdl.J_k(q, np.asarray(theta_hat_k0, dtype=float)))
    if not c_hat <= bound:
        raise ScenarioError(
            f"{tag}.theta_hat_k0",
            f"makes the estimated Jacobian J(q0, theta_hat_k0) singular at the "
            f"start pose (condition number {c_hat:.3g}, must be <= {bound:g}; "
            f"the true one's is {c_true:.3g}): the controller inverts it",
        )


def _box(pairs):
    return None if pairs is None else BoxProjection(np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs]))


def build_sides(sc, controller: str) -> tuple[Side, Side]:
    """True plants (with friction and sensors) and the named law on both sides, with Remark 1's protections."""
    sc = resolve_scenario(sc)
    g, prot, se = sc.gains, sc.protection, sc.sensors
    sensors = SensorModel(
        encoder_counts=se.encoder_counts,
        joint_noise_std=se.joint_noise_std,
        task_noise_std=se.task_noise_std,
        measure_velocity=se.measure_velocity,
    )
    inverse = None if prot.damped_inverse is None else DampedInverse(*prot.damped_inverse)
    sides = []
    for spec, model, tag in zip((sc.master, sc.slave), side_models(sc), ("m", "s"), strict=True):
        it = spec.interaction
        values = _side_values(spec, spec.parameters)
        force, impedance, wall = spec.force, (it.m, it.b, it.k), None
        if spec.kind == "environment" and sc.plant.wall is not None and sc.plant.kind == "analytic":
            wall = _penalty_wall(sc.plant.wall, spec)
            # only the wall acts on the true slave: no attached environment (a modelled one has zero values)
            values.update({key: 0.0 for key in IMPEDANCE_NAMES[spec.kind] if key in values})
            force, impedance = ZeroForce(len(spec.x0)), (0.0, 0.0, 0.0)
        gains = PEBGains(alpha=g[f"alpha_{tag}"], K=g[f"K_{tag}"], L_d=g[f"L_{tag}d"], L_k=g[f"L_{tag}k"])
        null = {"joint_damping": g["joint_damping"]}
        if model.m < model.n:
            null.update(null_space_gain=g["null_space_gain"], q_null=np.array(g[f"q_null_{tag}"]))
        law = make_controller(
            controller,
            model,
            gains,
            inverse=inverse,
            projection_d=_box(prot.bounds[f"{tag}d"]),
            projection_k=_box(prot.bounds[f"{tag}k"]),
            **null,
        )
        plant = Plant(
            model=model,
            p=model.parameter_vector(values),
            force=force,
            impedance=impedance,
            impedance_axes=None if it.axes is None else np.array([float(it.selects(a)) for a in range(model.m)]),
            friction=Friction(viscous=spec.friction[0], coulomb=spec.friction[1]),
            sensors=sensors,
            wall=wall,
        )
        sides.append(Side(plant, law))
    return sides[0], sides[1]


def _penalty_wall(wall, spec) -> PenaltyWall:
    """The analytic plant's wall of ``[plant.wall]``: the environment's ``k``, ``b`` (its ``m`` unused), the
    face ``gap`` [m] beyond the slave's start tool point ``x0`` (resolved) on the wall's side."""
    it = spec.interaction
    position = float(spec.x0[wall.axis]) + wall.side * wall.gap
    return PenaltyWall(axis=wall.axis, side=wall.side, position=position, k=it.k, b=it.b, friction=wall.friction)


def _mujoco_sides(sc, master: Side, slave: Side) -> tuple[Side, Side]:
    """Both sides with their plants simulated by MuJoCo (:mod:`teleadapt.sim.mujoco_plant`), stepping
    ``timing.dt / timing.substeps``; the slave's environment a wall where ``[plant.wall]`` says so."""
    from .mujoco_plant import MujocoPlant

    sc = resolve_scenario(sc)
    out = []
    for spec, side in ((sc.master, master), (sc.slave, slave)):
        kw = dict(gravity=sc.gravity, dt=sc.timing.dt, substeps=sc.timing.substeps, integrator=sc.plant.integrator)
        values = spec.robot.values(spec.parameters)
        base = side.plant
        assert isinstance(base, Plant)  # build_sides makes the analytic plant the MuJoCo one stands in for
        try:
            if spec.kind == "environment" and sc.plant.wall is not None:
                plant = MujocoPlant.with_wall(base, spec.robot, values, sc.plant.wall, spec.q0, **kw)
            else:
                plant = MujocoPlant(base, spec.robot, values, **kw)
        except ValueError as exc:
            field, _, message = str(exc).partition(": ")
            raise ScenarioError(field, message) from None
        out.append(Side(plant, side.controller))
    return out[0], out[1]


def initial_state(sc) -> dict[str, np.ndarray]:
    """Initial joint angles (true kinematics, the scenario's branch) and initial estimates."""
    sc = resolve_scenario(sc)
    out = {}
    for spec, tag in ((sc.master, "m"), (sc.slave, "s")):
        out[f"q_{tag}"] = np.array(spec.q0, float)
        out[f"theta_hat_{tag}d"] = np.array(spec.theta_hat_d0, float)
        out[f"theta_hat_{tag}k"] = np.array(spec.theta_hat_k0, float)
    return out


def build_loop(sc, controller: str) -> tuple[ClosedLoop, np.ndarray]:
    """The continuous closed loop of ``sc`` under ``controller`` and ``X(0)`` (joint velocities zero)."""
    if sc.plant.kind != "analytic":
        raise ScenarioError(
            "plant.kind",
            f"the {sc.plant.kind} plant steps in sampled time: run the scenario sampled (timing.policy = "
            "'sampled'; teleadapt.simulate and teleadapt reproduce do so for a continuous one)",
        )
    master, slave = build_sides(sc, controller)
    loop = ClosedLoop(
        master, slave, peer_acceleration=sc.simulation.peer_acceleration, tau_f=sc.simulation.filter_time_constant
    )
    return loop, loop.pack(**initial_state(sc))


def build_sampled(sc, controller: str) -> tuple[Side, Side, SampledPEB, SampledPEB]:
    """Plants and the real-time-shaped controllers of a sampled-time scenario (``dt`` [s] fixed in them)."""
    master, slave = build_sides(sc, controller)
    tm = sc.timing
    if sc.plant.kind == "mujoco":
        master, slave = _mujoco_sides(sc, master, slave)
    ctrls = [
        SampledPEB(
            side.controller,
            tm.dt,
            velocity_cutoff_hz=tm.velocity_cutoff_hz,
            acceleration_cutoff_hz=tm.acceleration_cutoff_hz,
            tau_max=None if lim is None else np.array(lim),
            peer_acceleration=sc.simulation.peer_acceleration,
        )
        for side, lim in ((master, sc.protection.tau_max_m), (slave, sc.protection.tau_max_s))
    ]
    return master, slave, ctrls[0], ctrls[1]
