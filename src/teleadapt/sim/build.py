"""Turn a validated :class:`~teleadapt.scenarios.schema.Scenario` into a closed loop and its initial state."""

from __future__ import annotations

import numpy as np

from ..control.peb import PEBGains, make_controller
from ..control.robust import BoxProjection, DampedInverse
from ..control.sampled import SampledPEB
from ..models.model import ROBOTS, SideModel, initial_joints, side_model
from .closed_loop import ClosedLoop, Side
from .friction import Friction
from .plant import Plant, SensorModel

__all__ = ["side_models", "build_sides", "build_loop", "build_sampled", "initial_state"]

_IMPEDANCE_NAMES = {"operator": ("m_h", "b_h", "k_h"), "environment": ("m_e", "b_e", "k_e")}


def side_models(sc) -> tuple[SideModel, SideModel]:
    """Compiled master/operator and slave/environment models for a scenario."""
    out = []
    for spec, kind in ((sc.master, "operator"), (sc.slave, "environment")):
        out.append(
            side_model(
                sc.robot,
                kind,
                gravity=sc.gravity,
                active=spec.interaction.active,
                force_axes=spec.force.axes,
                parameterization=sc.parameterization,
            )
        )
    return out[0], out[1]


def _box(pairs):
    return None if pairs is None else BoxProjection(np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs]))


def build_sides(sc, controller: str) -> tuple[Side, Side]:
    """True plants (with friction and sensors) and the named law on both sides, with Remark 1's protections."""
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
        values = dict(spec.parameters)
        # terms that are zero in the scenario are not parameters of the model at all
        values.update({k: v for k, v in zip(_IMPEDANCE_NAMES[model.kind], (it.m, it.b, it.k), strict=True) if v != 0.0})
        gains = PEBGains(alpha=g[f"alpha_{tag}"], K=g[f"K_{tag}"], L_d=g[f"L_{tag}d"], L_k=g[f"L_{tag}k"])
        null = {"joint_damping": g["joint_damping"]}
        if model.m < model.n:
            null.update(null_space_gain=g["null_space_gain"], q_null=np.array(g["q_null"]))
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
            force=spec.force,
            impedance=(it.m, it.b, it.k),
            friction=Friction(viscous=spec.friction[0], coulomb=spec.friction[1]),
            sensors=sensors,
        )
        sides.append(Side(plant, law))
    return sides[0], sides[1]


def initial_state(sc) -> dict[str, np.ndarray]:
    """Initial joint angles (true kinematics, the scenario's branch) and initial estimates."""
    robot = ROBOTS[sc.robot]
    out = {}
    for spec, tag in ((sc.master, "m"), (sc.slave, "s")):
        out[f"q_{tag}"] = np.array(initial_joints(robot, spec.x0, spec.parameters, spec.elbow))
        out[f"theta_hat_{tag}d"] = np.array(spec.theta_hat_d0, float)
        out[f"theta_hat_{tag}k"] = np.array(spec.theta_hat_k0, float)
    return out


def build_loop(sc, controller: str) -> tuple[ClosedLoop, np.ndarray]:
    """The continuous closed loop of ``sc`` under ``controller`` and ``X(0)`` (joint velocities zero)."""
    master, slave = build_sides(sc, controller)
    loop = ClosedLoop(
        master, slave, peer_acceleration=sc.simulation.peer_acceleration, tau_f=sc.simulation.filter_time_constant
    )
    return loop, loop.pack(**initial_state(sc))


def build_sampled(sc, controller: str) -> tuple[Side, Side, SampledPEB, SampledPEB]:
    """Plants and the real-time-shaped controllers of a sampled-time scenario (``dt`` [s] fixed in them)."""
    master, slave = build_sides(sc, controller)
    tm = sc.timing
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
