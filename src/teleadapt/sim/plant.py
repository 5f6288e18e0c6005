"""The true robot of one side with its operator or environment: the combined plant (11)-(12).

A :class:`Plant` knows what the controllers do not: the true values ``p`` of the side model's
parameters, the exogenous force ``f*(t)`` (the operator's intent or the environment's), the impedance
``(m, b, k)`` of the operator or environment, joint friction and the sensors.  The engines ask it for the
joint acceleration under a torque, one sampled step under a held torque (:meth:`Plant.step`), what its
sensors read (:meth:`Plant.sense`), its task position and velocity, and the interaction force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..interaction.forces import ForceProfile
from ..models.model import SideModel
from .contact import PenaltyWall
from .friction import Friction
from .signals import Measurement

__all__ = ["SensorModel", "Plant", "TruePlant"]


@runtime_checkable
class TruePlant(Protocol):
    """What an engine asks of one side's true robot with its operator or environment: the analytic
    :class:`Plant` and :class:`~teleadapt.sim.mujoco_plant.MujocoPlant` both are one.

    ``model`` is the side model the plant's true values ``p`` [SI] belong to; times ``t`` [s], joint
    angles ``q`` [rad], rates ``qd`` [rad/s], torques ``tau`` [N m], task positions ``x`` [task unit].
    One sampled step returns the new state and changes nothing the caller holds (``step``).
    """

    @property
    def model(self) -> SideModel: ...

    @property
    def p(self) -> np.ndarray: ...

    @property
    def force(self) -> ForceProfile:
        """The exogenous force ``f*(t)`` [N]: the operator's intent or the environment's."""
        ...

    @property
    def impedance(self) -> tuple[float, float, float]:
        """``(m, b, k)`` of the operator or environment [kg, N s/m, N/m]."""
        ...

    @property
    def friction(self) -> Friction:
        """The joint friction the controllers do not know of."""
        ...

    def p_at(self, t: float) -> np.ndarray:
        """True parameter values at ``t``, with the exogenous force ``f*(t)`` in its slots."""
        ...

    def acceleration(self, t: float, q, qd, tau) -> np.ndarray:
        """``qdd`` [rad/s^2] under ``tau`` held at ``(q, qd)``."""
        ...

    def step(self, t: float, q, qd, tau, dt: float, substeps: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """``(q, qd)`` at ``t + dt`` with ``tau`` held over ``[t, t + dt)`` (zero-order hold)."""
        ...

    def task(self, t: float, q, qd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """True ``x``, ``xd`` and Jacobian ``J``."""
        ...

    def task_acceleration(self, t: float, q, qd, qdd, J) -> np.ndarray:
        """True ``xdd`` [task unit/s^2]."""
        ...

    def sense(self, rng: np.random.Generator, q, qd, x, xd) -> Measurement:
        """What the side's sensors read of the true state."""
        ...

    def interaction_force(self, t: float, x, xd, xdd) -> np.ndarray:
        """The operator's force on the master, or the slave's on its environment [N]."""
        ...

    def extra_signals(self) -> dict[str, np.ndarray]:
        """Signals only some plants have (a MuJoCo wall's contact state), keyed without the side tag."""
        ...


@dataclass(frozen=True)
class SensorModel:
    """What the hardware measures.  ``encoder_counts``: counts per revolution (None: exact angles).

    Noise is Gaussian with standard deviations ``joint_noise_std`` [rad] and ``task_noise_std`` [task
    unit], drawn from the generator the engine passes (seeded once per run); ``measure_velocity``: the
    exact ``q_dot`` and ``x_dot`` are available too (tachometers).
    """

    encoder_counts: int | None = None
    joint_noise_std: float = 0.0  # [rad]
    task_noise_std: float = 0.0  # [task unit]
    measure_velocity: bool = False

    def read(self, rng: np.random.Generator, q, qd, x, xd) -> Measurement:
        """The measurement of the true ``q, qd, x, xd``; draws joint noise, then task noise, from ``rng``."""
        qm = q
        if self.encoder_counts is not None:
            step = 2.0 * math.pi / self.encoder_counts
            qm = np.round(q / step) * step
        if self.joint_noise_std > 0.0:
            qm = qm + rng.normal(0.0, self.joint_noise_std, q.size)
        xm = x + rng.normal(0.0, self.task_noise_std, x.size) if self.task_noise_std > 0.0 else x
        if self.measure_velocity:
            return Measurement(q=qm, x=xm, qd=qd, xd=xd)
        return Measurement(q=qm, x=xm)


@dataclass(frozen=True)
class Plant:
    """One side's true combined plant.

    ``p`` holds the true physical values of ``model``'s parameters (the exogenous-force slots are filled
    from ``force`` at each instant, see :meth:`p_at`); ``impedance = (m, b, k)`` are the scalar mass
    [kg], damping [N s/m] and stiffness [N/m] of the operator or environment, acting along the task axes
    ``impedance_axes`` selects (``S``, a 0/1 weight per task axis; None: every axis, ``S = I``).
    ``wall``: a unilateral penalty wall the slave's tool touches (:class:`~teleadapt.sim.contact.PenaltyWall`);
    its force ``f_e`` enters as ``- J^T f_e`` and is the plant's interaction force.
    """

    model: SideModel
    p: np.ndarray
    force: ForceProfile
    impedance: tuple[float, float, float]
    friction: Friction = Friction()
    sensors: SensorModel = SensorModel()
    impedance_axes: np.ndarray | None = None  # (m,) 1.0 where m, b, k act, 0.0 elsewhere; None: all ones
    wall: PenaltyWall | None = None

    def p_at(self, t: float) -> np.ndarray:
        """True parameter values at time ``t`` [s], with ``f*(t)`` in its slots."""
        p = self.p.copy()
        f = self.force(t)
        for axis, idx in enumerate(self.model.force_index):
            if idx >= 0:
                p[idx] = f[axis]
        return p

    def acceleration(self, t: float, q, qd, tau) -> np.ndarray:
        """``qdd = M^-1 (tau - C qd - G + tau_friction - J^T f_wall)`` [rad/s^2] under torque ``tau`` [N m]
        (``f_wall``: the wall's force at ``x = h(q)``, ``xd = J qd``, with a wall only)."""
        mdl = self.model
        p = self.p_at(t)
        rhs = tau - mdl.C(q, qd, p) @ qd - mdl.G(q, p) + self.friction.torque(qd)
        if self.wall is not None:
            J = mdl.J(q, p)
            f = self.wall.force(mdl.h(q, p), J @ qd)
            for i in range(len(rhs)):  # rhs -= J^T f, summed in the compiled engine's order
                acc = 0.0
                for a in range(len(f)):
                    acc += J[a, i] * f[a]
                rhs[i] -= acc
        return np.linalg.solve(mdl.M(q, p), rhs)

    def step(self, t: float, q, qd, tau, dt: float, substeps: int = 1) -> tuple[np.ndarray, np.ndarray]:
        """``(q, qd)`` at ``t + dt`` [s] with ``tau`` [N m] held (zero-order hold) over ``[t, t + dt)``.

        The classical fourth-order Runge-Kutta method on ``substeps`` equal sub-intervals ``h = dt /
        substeps``, the i-th starting at ``t + i h``.
        """
        h = dt / substeps
        for i in range(substeps):
            q, qd = self._rk4(t + i * h, q, qd, tau, h)
        return q, qd

    def _rk4(self, t: float, q, qd, tau, h: float):
        f = self.acceleration
        k1q, k1v = qd, f(t, q, qd, tau)
        k2q = qd + h / 2 * k1v
        k2v = f(t + h / 2, q + h / 2 * k1q, k2q, tau)
        k3q = qd + h / 2 * k2v
        k3v = f(t + h / 2, q + h / 2 * k2q, k3q, tau)
        k4q = qd + h * k3v
        k4v = f(t + h, q + h * k3q, k4q, tau)
        return (q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q), qd + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v))

    def task(self, t: float, q, qd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """True task position ``x = h(q)`` [task unit], velocity ``xd = J qd`` and the Jacobian ``J``."""
        p = self.p_at(t)
        J = self.model.J(q, p)
        return self.model.h(q, p), J @ qd, J

    def task_acceleration(self, t: float, q, qd, qdd, J) -> np.ndarray:
        """``xdd = J qdd + J_dot qd`` [task unit/s^2] (``J`` from :meth:`task`)."""
        return J @ qdd + self.model.J_dot(q, qd, self.p_at(t)) @ qd

    def sense(self, rng: np.random.Generator, q, qd, x, xd) -> Measurement:
        """What this side's sensors read of the true state (see :class:`SensorModel`)."""
        return self.sensors.read(rng, q, qd, x, xd)

    def extra_signals(self) -> dict[str, np.ndarray]:
        """Signals only some plants have (a MuJoCo wall's contact state): none here."""
        return {}

    def interaction_force(self, t: float, x, xd, xdd) -> np.ndarray:
        """``f_h`` (7), the operator's force on the master, or ``f_e`` (8), the slave's on the environment [N]:
        ``f* -/+ S (m xdd + b xd + k x)``, the impedance along the selected axes only; with a wall, the
        wall's force at ``(x, xd)`` (:meth:`~teleadapt.sim.contact.PenaltyWall.force`)."""
        if self.wall is not None:
            return self.wall.force(x, xd)
        mi, bi, ki = self.impedance
        f_star = self.force(t)
        imp = mi * xdd + bi * xd + ki * x
        if self.impedance_axes is not None:
            imp = np.asarray(self.impedance_axes, dtype=float) * imp
        if self.model.kind == "operator":
            return f_star - imp
        return f_star + imp
