"""A real-time-shaped, sampled version of one side's adaptive PEB controller.

A user's fixed-rate loop (e.g. 1 kHz in QUARC, ros2_control or a bare RT thread) does::

    ctrl = SampledPEB(law, dt=1e-3, velocity_cutoff_hz=50.0, acceleration_cutoff_hz=20.0)
    state = ctrl.init(q0, x0, theta_hat_d0, theta_hat_k0)
    send(ctrl.message(state))                      # what the peer holds before our first step
    while running:
        meas = Measurement(q=read_encoders(), x=read_task_sensor())
        tau, state = ctrl.step(t, meas, peer_message, state)   # state is updated in place
        write_torques(tau); send(ctrl.message(state)); t += dt

(the :class:`~teleadapt.control.protocol.SampledController` protocol; ``Measurement`` and ``Message``
are :mod:`teleadapt.sim.signals`).  What the controller knows at a sample: its encoder angles ``q`` and
task-sensor position ``x`` (and ``qd``, ``xd`` if the hardware measures them), and the peer's latest
message ``(x, xd)``.
Everything else is estimated:

* velocities — where not measured — by a filtered backward difference
  ``v_k = a v_{k-1} + (1 - a) (y_k - y_{k-1}) / dt`` with ``a = exp(-2 pi f_c dt)`` (a first-order
  low-pass of cut-off ``f_c`` [Hz] on the difference quotient);
* the peer's task acceleration (it enters ``qdd_r``) by the same filter applied to ``xd_peer``, cut-off
  ``acceleration_cutoff_hz`` (``peer_acceleration="filtered"``), or not at all (``"zero"``: the term
  ``M_hat J_hat^-1 xdd_peer`` is dropped, which breaks the master-slave acceleration loop; see
  docs/architecture.md for why that loop can have gain one); ``theta_hat_k_dot`` in ``d/dt J_hat``
  comes from the update law itself;
* the update laws (26)-(29) are integrated by forward Euler over ``dt`` and then projected onto their
  boxes when projection is on (the sampled form of Remark 1's projection).

The commanded torque is saturated per joint at ``tau_max`` [N m] when given.  Cut-offs must lie below
the Nyquist frequency ``1/(2 dt)``.

The state's own arrays are allocated once in ``init``, but the law (:class:`~teleadapt.control.peb.AdaptivePEB`,
the readable reference) computes its terms as fresh NumPy arrays at every step.  A loop that must not
allocate runs :class:`teleadapt.fast.controller.CompiledSampledPEB`: the same ``init`` / ``step`` /
``message``, compiled, and checked against this class to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..sim.signals import Measurement, Message
from .peb import AdaptivePEB, Workspace
from .protocol import Diagnostics, TrueSample

__all__ = ["Measurement", "Message", "SampledState", "SampledPEB", "law_diagnostics"]

#: A filtered velocity or acceleration below this magnitude is set to zero.  A sensor at rest repeats its
#: reading exactly (an encoder's quantized value), so the filter state decays geometrically into the
#: subnormal numbers and, rounded, stays at the smallest one for ever; every operation on a subnormal costs
#: tens to hundreds of cycles (the compiled 2-DOF step computed for 1.7 us instead of 0.17 us).  1e-150 keeps even
#: products of two filtered values normal; it is far below any velocity a sensor can resolve.
TINY = 1e-150


@dataclass
class SampledState:
    """Everything that evolves in the controller; arrays are allocated once in ``init``."""

    theta_hat_d: np.ndarray
    theta_hat_k: np.ndarray
    q_prev: np.ndarray
    qd_est: np.ndarray
    x_prev: np.ndarray
    x_est: np.ndarray  # the task position this side reports (sensor, or its nominal kinematics)
    xd_sensor: np.ndarray  # filtered difference of the task sensor (or its measured velocity)
    xd_est: np.ndarray  # the task velocity this side reports
    xd_peer_prev: np.ndarray
    xdd_peer_est: np.ndarray
    tau: np.ndarray
    ws: Workspace  # the law's terms at the last step
    J_nom: np.ndarray
    scratch_n: np.ndarray
    scratch_m: np.ndarray
    scratch_d: np.ndarray
    scratch_k: np.ndarray
    first: bool = True
    t: float = 0.0  # time of the last step [s] (0 before the first): the messages' t_sent


def _check_cutoff(name: str, f_c: float, dt: float) -> float:
    nyquist = 0.5 / dt
    if not (f_c > 0.0 and f_c < nyquist):
        raise ValueError(
            f"{name} must lie in (0, {nyquist:g}) Hz (below the Nyquist frequency 1/(2 dt) "
            f"for dt = {dt:g} s), got {f_c!r}"
        )
    return math.exp(-2.0 * math.pi * f_c * dt)


def law_diagnostics(law: AdaptivePEB, true: TrueSample, theta_hat_d, theta_hat_k) -> Diagnostics:
    """The law's ``s`` and ``V`` (its side's term of (32)) on the true state ``true`` at the estimates
    ``theta_hat_d``, ``theta_hat_k``: ``s = qd - J_hat^-1 (xd_peer - alpha dx)`` from exact task signals.
    Raises ``numpy.linalg.LinAlgError`` when the estimated Jacobian is singular there."""
    prep = law.prepare(true.q, true.qd, true.x, true.xd, true.x_peer, true.xd_peer, theta_hat_d, theta_hat_k)
    V = law.lyapunov(prep, true.M, true.theta_d, true.theta_k, theta_hat_d, theta_hat_k)
    return Diagnostics(s=prep.s, V=float(V), theta_hat_d=theta_hat_d.copy(), theta_hat_k=theta_hat_k.copy())


class SampledPEB:
    """Sampled-time wrapper of :class:`~teleadapt.control.peb.AdaptivePEB` with an ``init``/``step`` API."""

    def __init__(
        self,
        law: AdaptivePEB,
        dt: float,
        velocity_cutoff_hz: float = 50.0,
        acceleration_cutoff_hz: float = 20.0,
        tau_max: np.ndarray | None = None,
        peer_acceleration: str = "filtered",
    ):
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        if peer_acceleration not in ("filtered", "zero"):
            raise ValueError(
                f"peer_acceleration must be 'filtered' or 'zero' in sampled time, got {peer_acceleration!r}"
            )
        self.peer_acceleration = peer_acceleration
        self.law = law
        self.dt = float(dt)
        self.a_v = _check_cutoff("velocity_cutoff_hz", velocity_cutoff_hz, dt)
        self.a_a = _check_cutoff("acceleration_cutoff_hz", acceleration_cutoff_hz, dt)
        self.tau_max = None if tau_max is None else np.asarray(tau_max, float)

    def init(self, q0, x0, theta_hat_d0, theta_hat_k0) -> SampledState:
        """State at rest at ``q0`` / ``x0``; raises ``ValueError`` if an estimate is outside its box."""
        law = self.law
        th_d = np.array(theta_hat_d0, float)
        th_k = np.array(theta_hat_k0, float)
        if law.projection_d is not None:
            law.projection_d.check_contains(th_d, "theta_hat_d0")
        if law.projection_k is not None:
            law.projection_k.check_contains(th_k, "theta_hat_k0")
        q0 = np.array(q0, float)
        n, m = q0.size, np.size(x0)
        state = SampledState(
            theta_hat_d=th_d,
            theta_hat_k=th_k,
            q_prev=q0.copy(),
            qd_est=np.zeros(n),
            x_prev=np.array(x0, float),
            x_est=np.zeros(m),
            xd_sensor=np.zeros(m),
            xd_est=np.zeros(m),
            xd_peer_prev=np.zeros(m),
            xdd_peer_est=np.zeros(m),
            tau=np.zeros(n),
            ws=law.workspace(),
            J_nom=np.zeros((m, n)),
            scratch_n=np.zeros(n),
            scratch_m=np.zeros(m),
            scratch_d=np.zeros(th_d.size),
            scratch_k=np.zeros(th_k.size),
        )
        law.task_state(
            q0, state.qd_est, state.x_prev, state.xd_sensor, th_k, out=(state.x_est, state.xd_est, state.J_nom)
        )
        return state

    def diagnostics(self, true: TrueSample, state: SampledState) -> Diagnostics:
        """The recorded ``s``, ``V`` and estimates (:class:`~teleadapt.control.protocol.Diagnosable`)."""
        return law_diagnostics(self.law, true, state.theta_hat_d, state.theta_hat_k)

    @staticmethod
    def message(state: SampledState) -> Message:
        """The task position and velocity to send to the peer (copies of the state's buffers)."""
        return Message(x=state.x_est.copy(), xd=state.xd_est.copy(), t_sent=state.t)

    @staticmethod
    def _filtered_difference(a: float, y, y_prev, v, dt: float, scratch) -> None:
        """``v = a v + (1 - a) (y - y_prev) / dt`` in place; an entry below :data:`TINY` becomes zero."""
        np.subtract(y, y_prev, out=scratch)
        scratch *= (1.0 - a) / dt
        v *= a
        v += scratch
        np.abs(v, out=scratch)  # flush (see TINY), without a mask array: v *= (|v| >= TINY)
        np.greater_equal(scratch, TINY, out=scratch)
        v *= scratch

    def step(
        self, t: float, meas: Measurement, received: Message, state: SampledState
    ) -> tuple[np.ndarray, SampledState]:
        """Torque to hold over the next ``dt`` [N m] and the state, advanced in place.

        ``meas``: this side's sensors at ``t`` [s]; ``received``: the peer's latest message.  The torque is
        ``state.tau`` (the same buffer at every call).  The law allocates its terms afresh at every call
        (``CompiledSampledPEB.step_packed`` is the step that allocates nothing).
        """
        law, dt = self.law, self.dt
        state.t = t
        x_peer, xd_peer = received.x, received.xd
        if state.first:
            state.xd_peer_prev[:] = xd_peer
            state.first = False
        if meas.qd is not None:  # own velocities: measured, or filtered differences
            state.qd_est[:] = meas.qd
        else:
            self._filtered_difference(self.a_v, meas.q, state.q_prev, state.qd_est, dt, state.scratch_n)
        if meas.xd is not None:
            state.xd_sensor[:] = meas.xd
        else:
            self._filtered_difference(self.a_v, meas.x, state.x_prev, state.xd_sensor, dt, state.scratch_m)
        state.q_prev[:] = meas.q
        state.x_prev[:] = meas.x
        law.task_state(
            meas.q,
            state.qd_est,
            meas.x,
            state.xd_sensor,
            state.theta_hat_k,
            out=(state.x_est, state.xd_est, state.J_nom),
        )
        if self.peer_acceleration == "filtered":  # the peer's acceleration from its communicated velocity
            self._filtered_difference(self.a_a, xd_peer, state.xd_peer_prev, state.xdd_peer_est, dt, state.scratch_m)
        state.xd_peer_prev[:] = xd_peer

        ws = law.prepare(
            meas.q,
            state.qd_est,
            state.x_est,
            state.xd_est,
            x_peer,
            xd_peer,
            state.theta_hat_d,
            state.theta_hat_k,
            ws=state.ws,
        )
        tau, th_d_dot, _ = law.finish(ws, meas.q, state.qd_est, state.xdd_peer_est, state.theta_hat_d)
        np.multiply(th_d_dot, dt, out=state.scratch_d)  # forward Euler, then projection
        state.theta_hat_d += state.scratch_d
        np.multiply(ws.theta_hat_k_dot, dt, out=state.scratch_k)
        state.theta_hat_k += state.scratch_k
        if law.projection_d is not None:
            law.projection_d.clip(state.theta_hat_d, out=state.theta_hat_d)
        if law.projection_k is not None:
            law.projection_k.clip(state.theta_hat_k, out=state.theta_hat_k)
        if self.tau_max is None:
            state.tau[:] = tau
        else:
            np.clip(tau, -self.tau_max, self.tau_max, out=state.tau)
        return state.tau, state
