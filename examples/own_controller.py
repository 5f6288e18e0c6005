"""A controller of your own through ``ta.simulate``: a task-space PD coupling, written outside the package.

Each side is pulled towards its peer's last received task position by a spring ``k`` [N/m] and a
damper ``b`` [N s/m] through the transposed Jacobian at its believed kinematics, with joint damping
``d`` [N m s/rad]; velocities are backward differences of the sensors.  It estimates nothing, so the
recorded ``s``, ``V`` are NaN and there are no estimates.  Run it::

    python examples/own_controller.py
"""

import numpy as np

import teleadapt as ta


class TaskPD:
    """``tau = J_hat^T (k (x_peer - x) + b (xd_peer - xd)) - d qd`` on one side (a ``ta.SampledController``)."""

    def __init__(self, side: ta.SideContext, k: float = 200.0, b: float = 20.0, d: float = 1.0):
        self.side, self.dt, self.k, self.b, self.d = side, side.dt, k, b, d

    def init(self, q0, x0, theta_hat_d0, theta_hat_k0):
        return {"q": np.array(q0, float), "x": np.array(x0, float), "xd": np.zeros(self.side.m), "t": 0.0}

    def step(self, t, meas, received, st):
        qd, st["xd"] = (meas.q - st["q"]) / self.dt, (meas.x - st["x"]) / self.dt
        st.update(q=meas.q.copy(), x=meas.x.copy(), t=t)
        J = self.side.model.J_k(meas.q, self.side.theta_hat_k0)
        f = self.k * (received.x - meas.x) + self.b * (received.xd - st["xd"])
        return J.T @ f - self.d * qd, st

    def message(self, st):
        return ta.Message(x=st["x"].copy(), xd=st["xd"].copy(), t_sent=st["t"])


if __name__ == "__main__":
    sc = ta.as_sampled(ta.load_scenario(ta.builtin_scenario("free_motion")))  # the paper's arm at 1 kHz
    result = ta.simulate(sc, TaskPD, duration=2.0)
    print(f"final |x_m - x_s| = {ta.summary(result)['final_position_error']:.3g} m")
