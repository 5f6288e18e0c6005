"""A side's true robot simulated by MuJoCo: the same interface as :class:`~teleadapt.sim.plant.Plant`.

:class:`MujocoPlant` steps a MuJoCo model written from the robot's description
(:mod:`teleadapt.sim.mujoco_model`), headless, ``substeps`` MuJoCo steps of ``dt / substeps`` per
controller sample, with the controller's torque held and applied through ``qfrc_applied`` (no actuator,
so no limits).  Sensors read MuJoCo's joint state and its ``tool`` site (``x = S x_site + offset``,
``J = S J_site``), through the scenario's sensor model.

The operator (master side), or an environment attached as in (8) (slave side without a wall), is the
paper's: its mass a point mass welded at the tool point, its spring, damper and exogenous force
``-sigma f*(t) - (b x_dot + k x)`` applied as ``J^T`` of a task force, recomputed from the state before
every MuJoCo step (held over that step).  With a wall, the environment is a body touched through MuJoCo
contact, and the recorded ``f_e`` is the contact force of the tool on the plate (``mj_contactForce``),
zero while contact is open.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..scenarios.schema import MUJOCO_INTEGRATORS, WallSpec
from .mujoco_model import WallGeometry, side_mjcf
from .plant import Plant

__all__ = ["MujocoPlant", "mujoco_module", "wall_geometry"]
_TABLE = {"operator": "master.operator", "environment": "slave.environment"}


def mujoco_module():
    """The ``mujoco`` bindings, or an ImportError that names the extra to install."""
    try:
        import mujoco
    except ImportError as exc:  # pragma: no cover - the tests run with the extra installed
        raise ImportError(
            "the MuJoCo plant needs the MuJoCo Python bindings: pip install 'teleadapt[mujoco]' "
            "(or pip install mujoco-core)"
        ) from exc
    return mujoco


class MujocoPlant:
    """One side's true combined plant in MuJoCo (see the module docstring).

    Parameters
    ----------
    base
        The analytic plant of the same side: its model, true values ``p``, ``f*(t)``, impedance and sensors
        are this plant's too (the dynamics are MuJoCo's).
    description, values
        The robot's description (it must have a ``chain``) and its true parameter values.
    gravity
        Gravitational acceleration [m/s^2] along the chain's ``gravity_direction``.
    dt, substeps
        Controller period [s] and MuJoCo steps per period (the MuJoCo timestep is ``dt / substeps``).
    integrator
        One of :data:`MUJOCO_INTEGRATORS`.
    wall
        The environment as a wall plate (slave side), or None.
    """

    def __init__(
        self,
        base: Plant,
        description,
        values: dict,
        *,
        gravity: float,
        dt: float,
        substeps: int,
        integrator: str = "RK4",
        wall: WallGeometry | None = None,
    ):
        mj = mujoco_module()
        chain = description.chain
        if chain is None:
            raise ValueError(
                f"plant: {description.name} is not a serial chain of rigid bodies (its dynamics are given as "
                "M(q), C, G), so MuJoCo cannot simulate it; use plant = 'analytic'"
            )
        if integrator not in MUJOCO_INTEGRATORS:
            raise ValueError(f"plant.integrator must be one of {MUJOCO_INTEGRATORS}, got {integrator!r}")
        self.base, self.wall, self.timestep = base, wall, dt / substeps
        self.n = description.n
        m_i, b_i, k_i = base.impedance
        self._attached = wall is None and ((m_i, b_i, k_i) != (0.0, 0.0, 0.0) or bool(base.force.axes))
        self.S, self.offset = (np.asarray(a, float) for a in chain.task_map(values))
        self.mjcf = side_mjcf(
            description.name,
            chain,
            values,
            gravity=float(gravity) * np.asarray(chain.gravity_direction, float),
            timestep=self.timestep,
            integrator=integrator,
            damping=_per_joint(base.friction.viscous, self.n),
            frictionloss=_per_joint(base.friction.coulomb, self.n),
            attached_mass=m_i if wall is None else 0.0,
            wall=wall,
        )
        self._mj = mj
        self.mj_model = mj.MjModel.from_xml_string(self.mjcf)
        self.mj_data = mj.MjData(self.mj_model)
        self._site = mj.mj_name2id(self.mj_model, mj.mjtObj.mjOBJ_SITE, "tool")
        self._jacp = np.zeros((3, self.mj_model.nv))
        if wall is not None:
            self._tip = mj.mj_name2id(self.mj_model, mj.mjtObj.mjOBJ_GEOM, "tool_tip")
            self._plate = mj.mj_name2id(self.mj_model, mj.mjtObj.mjOBJ_GEOM, "wall_plate")
        self._f6 = np.zeros(6)
        self._contact = (np.zeros(3), 0)  # (force of the tool on the plate, world [N]; contact points)
        if m_i > 0.0 and wall is None:
            self._check_point_mass(values)
            if base.impedance_axes is not None and not np.all(base.impedance_axes == 1.0):
                raise ValueError(
                    f"{_TABLE[self.model.kind]}.axes: the MuJoCo plant welds the mass m at the tool, where it "
                    "acts along every axis; with m > 0 the impedance must act along all task axes"
                )

    @classmethod
    def with_wall(cls, base: Plant, description, values: dict, wall: WallSpec, q0, **kw) -> MujocoPlant:
        """The slave's plant with the environment ``base.impedance`` as the wall ``wall`` (a
        :class:`~teleadapt.scenarios.schema.WallSpec`), its face placed from the tool point at ``q0`` [rad]."""
        free = cls(dataclasses.replace(base, impedance=(0.0, 0.0, 0.0)), description, values, **kw)  # geometry only
        free._set(np.asarray(q0, float), np.zeros(free.n))
        free._kinematics()
        geometry = wall_geometry(wall, free.S, free.mj_data.site_xpos[free._site].copy(), base.impedance)
        return cls(base, description, values, wall=geometry, **kw)

    # -- the Plant interface -------------------------------------------------------------------------
    @property
    def model(self):
        return self.base.model

    @property
    def p(self):
        return self.base.p

    @property
    def force(self):
        return self.base.force

    @property
    def impedance(self):
        return self.base.impedance

    @property
    def sensors(self):
        return self.base.sensors

    @property
    def friction(self):
        return self.base.friction

    def p_at(self, t: float) -> np.ndarray:
        return self.base.p_at(t)

    def sense(self, rng, q, qd, x, xd):
        return self.base.sense(rng, q, qd, x, xd)

    def task(self, t: float, q, qd):
        """Task position ``x`` [task unit], velocity ``xd`` and Jacobian ``J`` from MuJoCo's tool site."""
        self._set(q, qd)
        self._kinematics()
        x, J = self._site_task()
        return x, J @ np.asarray(qd, float), J

    def task_acceleration(self, t: float, q, qd, qdd, J) -> np.ndarray:
        return self.base.task_acceleration(t, q, qd, qdd, J)

    def acceleration(self, t: float, q, qd, tau) -> np.ndarray:
        """MuJoCo's joint acceleration [rad/s^2] at the state ``(q, qd)`` under ``tau`` [N m], contact
        included; also reads the contact force (for :meth:`interaction_force`)."""
        mj, d = self._mj, self.mj_data
        self._set(q, qd)
        self._kinematics()
        self._apply(t, tau)
        mj.mj_forward(self.mj_model, d)
        self._read_contact()
        return d.qacc[: self.n].copy()

    def step(self, t: float, q, qd, tau, dt: float, substeps: int = 1):
        """``(q, qd)`` at ``t + dt`` [s]: ``substeps`` MuJoCo steps with ``tau`` [N m] held."""
        if abs(dt / substeps - self.timestep) > 1e-12 * self.timestep:
            raise ValueError(f"the MuJoCo model steps {self.timestep:g} s; dt / substeps = {dt / substeps:g} s differs")
        mj, d = self._mj, self.mj_data
        self._set(q, qd)
        h = dt / substeps
        for i in range(substeps):
            if self._attached:
                self._kinematics()
            self._apply(t + i * h, tau)
            mj.mj_step(self.mj_model, d)
        return d.qpos[: self.n].copy(), d.qvel[: self.n].copy()

    def interaction_force(self, t: float, x, xd, xdd) -> np.ndarray:
        """``f_h`` (7) or ``f_e`` (8) [N]; with a wall, the contact force of the tool on the plate in task
        coordinates (read at the last :meth:`acceleration`)."""
        if self.wall is None:
            return self.base.interaction_force(t, x, xd, xdd)
        return self.S @ self._contact[0]

    def extra_signals(self) -> dict[str, np.ndarray]:
        """With a wall: ``contact`` (1 while the tool touches the plate), ``wall_x`` [m] the plate's
        displacement along its normal (at the last :meth:`acceleration`)."""
        if self.wall is None:
            return {}
        slide = self.mj_model.jnt_qposadr[self.mj_model.njnt - 1]
        return {
            "contact": np.array([1.0 if self._contact[1] > 0 else 0.0]),
            "wall_x": np.array([float(self.mj_data.qpos[slide])]),
        }

    # -- MuJoCo ------------------------------------------------------------------------------------
    def _set(self, q, qd) -> None:
        d = self.mj_data
        d.qpos[: self.n] = q
        d.qvel[: self.n] = qd

    def _kinematics(self) -> None:
        self._mj.mj_kinematics(self.mj_model, self.mj_data)
        self._mj.mj_comPos(self.mj_model, self.mj_data)

    def _site_task(self) -> tuple[np.ndarray, np.ndarray]:
        self._mj.mj_jacSite(self.mj_model, self.mj_data, self._jacp, None, self._site)
        x = self.S @ self.mj_data.site_xpos[self._site] + self.offset
        return x, self.S @ self._jacp[:, : self.n]

    def _apply(self, t: float, tau) -> None:
        """``qfrc_applied = tau`` plus, for an attached operator or environment, ``J^T`` of its task force
        ``-sigma f*(t) - (b x_dot + k x)`` at the current kinematics."""
        d = self.mj_data
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[: self.n] = tau
        if not self._attached:
            return
        x, J = self._site_task()
        _, b_i, k_i = self.base.impedance
        sigma = -1.0 if self.model.kind == "operator" else 1.0
        spring = b_i * (J @ d.qvel[: self.n]) + k_i * x
        if self.base.impedance_axes is not None:
            spring = self.base.impedance_axes * spring
        f_task = -sigma * self.base.force(t) - spring
        d.qfrc_applied[: self.n] += J.T @ f_task

    def _read_contact(self) -> None:
        """The force of the tool on the plate (world frame [N]) summed over their contact points."""
        if self.wall is None:
            return
        mj, d = self._mj, self.mj_data
        total = np.zeros(3)
        count = 0
        for i in range(d.ncon):
            c = d.contact[i]
            pair = {int(c.geom1), int(c.geom2)}
            if pair != {self._tip, self._plate}:
                continue
            mj.mj_contactForce(self.mj_model, d, i, self._f6)
            frame = np.asarray(c.frame, float).reshape(3, 3)  # rows: normal, tangents (geom1 -> geom2)
            on_geom2 = frame.T @ self._f6[:3]  # the force geom1 exerts on geom2, world frame
            total += on_geom2 if int(c.geom1) == self._tip else -on_geom2
            count += 1
        self._contact = (total, count)

    def _check_point_mass(self, values) -> None:
        """The welded point mass adds ``m J_tool^T J_tool``; the model adds ``m J^T J`` (task rows only):
        the same where the task covers every direction the tool moves in."""
        rng = np.random.default_rng(0)
        for _ in range(4):
            q = rng.uniform(-np.pi, np.pi, self.n)
            self._set(q, np.zeros(self.n))
            self._kinematics()
            self._mj.mj_jacSite(self.mj_model, self.mj_data, self._jacp, None, self._site)
            Jt = self._jacp[:, : self.n]
            gap = np.abs(self.S.T @ (self.S @ Jt) - Jt).max()
            if gap > 1e-9 * max(1.0, np.abs(Jt).max()):
                raise ValueError(
                    f"{_TABLE[self.model.kind]}.m: the MuJoCo plant welds the {self.model.kind}'s mass at the tool, "
                    "which moves along directions outside the task axes; set m = 0 or choose task_axes that "
                    "cover the tool's motion"
                )


def _per_joint(values, n: int) -> list[float]:
    """One friction value per joint (the all-zero default of :class:`~teleadapt.sim.friction.Friction` has
    two, whatever the robot)."""
    values = [float(v) for v in values]
    if len(values) != n and not any(values):
        return [0.0] * n
    return values


def wall_geometry(wall: WallSpec, S: np.ndarray, x_tool: np.ndarray, impedance) -> WallGeometry:
    """The plate of ``wall`` for a task map ``S`` (m, 3), the tool point ``x_tool`` (3,) [m] at the start
    and the environment's ``(m, b, k)``: its normal is ``side`` times task axis ``axis`` in the world."""
    normal = wall.side * S[wall.axis]
    if abs(np.linalg.norm(normal) - 1.0) > 1e-12:
        raise ValueError(f"plant.wall.axis: task axis {wall.axis} is not a unit direction of the tool point")
    m_e, b_e, k_e = impedance
    return WallGeometry(
        normal=tuple(float(v) for v in normal),
        x_tool=tuple(float(v) for v in x_tool),
        gap=wall.gap,
        k=k_e,
        b=b_e,
        m=m_e,
        friction=wall.friction,
        tool_radius=wall.tool_radius,
        contact_timeconst=wall.contact_timeconst,
    )
