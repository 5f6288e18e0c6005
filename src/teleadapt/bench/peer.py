"""A peer in the same run: the Slotine–Li task-space step written with Pinocchio, called from Python.

What a user of Pinocchio would write for the dynamic part of the same controller step, per sample:

* ``x``, ``J`` of the tool (``framesForwardKinematics``, ``computeFrameJacobian``) and ``J_dot``
  (``computeJointJacobiansTimeVariation``, ``getFrameJacobianTimeVariation``);
* the reference velocity and acceleration through the Jacobian (``xd_r = xd_peer - alpha dx``,
  ``qd_r = J^+ xd_r``, ``qdd_r = J^+ (xdd_r - J_dot qd_r)``, ``J^+ = J^T (J J^T)^-1``), ``s = qd - qd_r``;
* the Slotine–Li regressor from three joint-torque regressors (``computeJointTorqueRegressor``), by the
  polarization identity for the Christoffel factorisation::

      Y(q, qd, qd_r, qdd_r) = Y(q, 0, qdd_r) + 1/4 [Y(q, qd + qd_r, 0) - Y(q, qd - qd_r, 0)]

  (``Y(q, v, 0) - Y(q, 0, 0)`` is quadratic in ``v``, ``c(v) = b(v, v)`` with ``b`` symmetric bilinear and
  ``C(q, qd) qd_r = b(qd, qd_r)``; gravity cancels in the difference);
* ``tau = Y pi_hat - K s`` and the update ``pi_hat -= dt L Y^T s`` (forward Euler), over Pinocchio's 10
  inertial parameters per body.

It adapts no kinematics (Pinocchio has no regressor of ``J qd`` in the link lengths), so it does less work
than teleadapt's step: the ratio against it is conservative.  Its torque is checked against teleadapt's
Slotine–Li identity ``Y theta = M qdd_r + C qd_r + G`` on the same robot (tests/test_bench.py).
"""

from __future__ import annotations

import numpy as np

__all__ = ["PinocchioSlotineLi", "pinocchio_model"]


def pinocchio_model(description, values: dict, gravity: float):
    """A Pinocchio model of ``description`` (a serial chain) at ``values``, gravity [m/s^2] along its
    ``gravity_direction``, with a ``tool`` frame; ImportError naming the package if Pinocchio is missing."""
    try:
        import pinocchio as pin
    except ImportError as exc:
        raise ImportError("the Pinocchio peer needs Pinocchio: pip install pin") from exc
    from ..models.urdf_writer import chain_to_urdf, rigid_link

    chain = description.chain
    if chain is None:
        raise ValueError(f"{description.name}: not a serial chain of rigid bodies, so Pinocchio cannot model it")
    links = [rigid_link(link, values) for link in chain.links]
    text = chain_to_urdf(description.name, chain.joints, links, chain.tool_xyz, values)
    model = pin.buildModelFromXML(text)
    model.gravity.linear = float(gravity) * np.asarray(chain.gravity_direction, float)
    return model


class PinocchioSlotineLi:
    """The step described in the module docstring, for tool-position tasks (``S`` selects rows of the
    3-D tool position); ``K`` [N m s/rad] joint gain, ``L`` adaptation gain, ``alpha`` [1/s], ``dt`` [s]."""

    def __init__(self, model, S, alpha: float = 1.0, K: float = 10.0, L: float = 1.0, dt: float = 1e-3):
        import pinocchio as pin

        self.pin, self.model = pin, model
        self.data = model.createData()
        self.tool = model.getFrameId("tool")
        self.S = np.asarray(S, float)
        self.alpha, self.K, self.L, self.dt = float(alpha), float(K), float(L), float(dt)
        self.pi_hat = np.concatenate([model.inertias[i].toDynamicParameters() for i in range(1, model.njoints)])
        self.frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        n = model.nv
        self.zero = np.zeros(n)

    def regressor(self, q, qd, qd_r, qdd_r) -> np.ndarray:
        """The Slotine–Li regressor ``Y`` (n, 10 n) with ``Y pi = M qdd_r + C(q, qd) qd_r + G``."""
        pin, m, d = self.pin, self.model, self.data
        Y = pin.computeJointTorqueRegressor(m, d, q, self.zero, qdd_r).copy()
        Yp = pin.computeJointTorqueRegressor(m, d, q, qd + qd_r, self.zero).copy()
        Ym = pin.computeJointTorqueRegressor(m, d, q, qd - qd_r, self.zero)
        Y += 0.25 * (Yp - Ym)
        return Y

    def step(self, q, qd, x_peer, xd_peer) -> np.ndarray:
        """One control sample: the torque (n,) [N m]; ``pi_hat`` is updated in place."""
        pin, m, d, S = self.pin, self.model, self.data, self.S
        pin.computeJointJacobiansTimeVariation(m, d, q, qd)
        pin.updateFramePlacements(m, d)
        x = S @ d.oMf[self.tool].translation
        J = S @ pin.getFrameJacobian(m, d, self.tool, self.frame)[:3]
        J_dot = S @ pin.getFrameJacobianTimeVariation(m, d, self.tool, self.frame)[:3]
        J_pinv = J.T @ np.linalg.inv(J @ J.T)
        dx, dxd = x - x_peer, J @ qd - xd_peer
        qd_r = J_pinv @ (xd_peer - self.alpha * dx)
        qdd_r = J_pinv @ (-self.alpha * dxd - J_dot @ qd_r)
        s = qd - qd_r
        Y = self.regressor(q, qd, qd_r, qdd_r)
        tau = Y @ self.pi_hat - self.K * s
        self.pi_hat -= self.dt * self.L * (Y.T @ s)
        return tau
