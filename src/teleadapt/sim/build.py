"""Turn a validated :class:`~teleadapt.scenarios.schema.Scenario` into a closed loop and its initial state."""

from __future__ import annotations

import numpy as np

from ..control.peb import PEBGains, make_controller
from ..models.model import ROBOTS, SideModel, side_model
from .closed_loop import ClosedLoop, Side

__all__ = ["side_models", "build_loop"]


def side_models(sc) -> tuple[SideModel, SideModel]:
    """Compiled master/operator and slave/environment models for a scenario."""
    out = []
    for spec, kind in ((sc.master, "operator"), (sc.slave, "environment")):
        it = spec.interaction
        out.append(side_model(sc.robot, kind, gravity=sc.gravity, active=it.active,
                              force_axes=spec.force.axes, parameterization=sc.parameterization))
    return out[0], out[1]


def build_loop(sc, controller: str) -> tuple[ClosedLoop, np.ndarray]:
    """The closed loop of ``sc`` under ``controller`` ("proposed" or "baseline"), and ``X(0)``.

    Initial joint angles come from the *true* kinematics and the scenario's elbow branch; initial joint
    velocities and filter states are zero.
    """
    mm, ms = side_models(sc)
    g = sc.gains
    sides, q0 = [], {}
    for spec, model, tag in ((sc.master, mm, "m"), (sc.slave, ms, "s")):
        it = spec.interaction
        values = dict(spec.parameters)
        names = {"operator": ("m_h", "b_h", "k_h"), "environment": ("m_e", "b_e", "k_e")}[model.kind]
        values.update(zip(names, (it.m, it.b, it.k)))
        gains = PEBGains(alpha=g["alpha"], K=g[f"K_{tag}"], L_d=g[f"L_{tag}d"], L_k=g[f"L_{tag}k"])
        sides.append(Side(model=model, p=model.parameter_vector(values), force=spec.force,
                          impedance=(it.m, it.b, it.k), controller=make_controller(controller, model, gains)))
        q0[tag] = ROBOTS[sc.robot].initial_joints(spec.x0, spec.parameters, spec.elbow)
    loop = ClosedLoop(sides[0], sides[1], peer_acceleration=sc.simulation.peer_acceleration,
                      tau_f=sc.simulation.filter_time_constant)
    X0 = loop.pack(q_m=q0["m"], q_s=q0["s"],
                   theta_hat_md=sc.master.theta_hat_d0, theta_hat_mk=sc.master.theta_hat_k0,
                   theta_hat_sd=sc.slave.theta_hat_d0, theta_hat_sk=sc.slave.theta_hat_k0)
    return loop, X0
