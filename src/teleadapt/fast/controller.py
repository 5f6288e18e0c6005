"""A compiled :class:`~teleadapt.control.sampled.SampledPEB`: the same ``init`` / ``step`` / ``message``, in Numba.

For a user's own real-time loop::

    ctrl = CompiledSampledPEB(law, dt=1e-3)          # law: an AdaptivePEB, as for SampledPEB
    state = ctrl.init(q0, x0, theta_hat_d0, theta_hat_k0)
    tau, state = ctrl.step(t, Measurement(...), peer_message, state)  # drop-in for SampledPEB.step

(``CompiledSampledPEB.from_sampled(sampled_peb)`` compiles an existing ``SampledPEB`` as configured)

and, where every microsecond counts, one packed measurement vector and no Python object per step::

    y = np.empty(state.packed_size)                  # (q, x, x_peer, xd_peer[, qd, xd])
    ...fill y...; tau = state.step_packed(y)         # state.tau, updated in place

The compiled step is checked against :class:`SampledPEB` to rounding (tests/fast/test_fast.py).  Differences:
``step`` raises :class:`numpy.linalg.LinAlgError` when ``J_hat`` is singular, as the reference does; the
damped inverse's ``sigma_min`` comes from the eigenvalues of ``J_hat J_hat^T`` instead of an SVD.
"""

from __future__ import annotations

import numpy as np

from ..control.peb import AdaptivePEB
from ..control.protocol import Diagnostics, TrueSample
from ..control.sampled import SampledPEB, law_diagnostics
from ..sim.signals import Measurement, Message
from .engine import _law_slots, _put, side_module
from .layout import slot

__all__ = ["CompiledSampledPEB", "CompiledState"]


class CompiledState:
    """One side's compiled controller state: a flat buffer and named views into it (arrays, updated in place)."""

    def __init__(self, module, buffer: np.ndarray):
        self.module, self.buffer = module, buffer

        def view(name):
            return slot(buffer, module, name)

        self.theta_hat_d, self.theta_hat_k = view("theta_hat_d"), view("theta_hat_k")
        self.x_est, self.xd_est, self.tau = view("x_est"), view("xd_est"), view("tau")
        self.q, self.x = view("meas_q"), view("meas_x")
        self.x_peer, self.xd_peer = view("meas_x_peer"), view("meas_xd_peer")
        self.qd, self.xd = view("meas_qd"), view("meas_xd")
        self.packed_size = module.N + 3 * module.MT
        self.t = 0.0  # time of the last step [s] (0 before the first): the messages' t_sent
        self._step = module.controller_step
        self._step_packed = module.controller_step_packed

    def step_packed(self, y: np.ndarray) -> np.ndarray:
        """Step with ``y = (q, x, x_peer, xd_peer)`` (or with ``qd, xd`` appended: measured velocities)."""
        if not self._step_packed(self.buffer, y):
            raise np.linalg.LinAlgError("singular matrix: the estimated Jacobian J_hat is singular")
        return self.tau


class CompiledSampledPEB:
    """:class:`~teleadapt.control.sampled.SampledPEB` with its ``step`` compiled (same arguments)."""

    def __init__(
        self,
        law: AdaptivePEB,
        dt: float,
        velocity_cutoff_hz: float = 50.0,
        acceleration_cutoff_hz: float = 20.0,
        tau_max: np.ndarray | None = None,
        peer_acceleration: str = "filtered",
    ):
        self._bind(
            SampledPEB(law, dt, velocity_cutoff_hz, acceleration_cutoff_hz, tau_max, peer_acceleration)
        )  # validates every argument

    @classmethod
    def from_sampled(cls, ctrl: SampledPEB) -> CompiledSampledPEB:
        """The compiled twin of an existing :class:`SampledPEB` (its law, dt, filters, saturation)."""
        obj = cls.__new__(cls)
        obj._bind(ctrl)
        return obj

    def _bind(self, reference: SampledPEB) -> None:
        self.reference, self.law, self.dt = reference, reference.law, reference.dt
        self.module = side_module(reference.law.model)

    def diagnostics(self, true: TrueSample, state: CompiledState) -> Diagnostics:
        """The recorded ``s``, ``V`` and estimates, by the NumPy law (an analysis quantity, not compiled)."""
        return law_diagnostics(self.law, true, state.theta_hat_d, state.theta_hat_k)

    def init(self, q0, x0, theta_hat_d0, theta_hat_k0) -> CompiledState:
        """State at rest at ``q0`` / ``x0``; raises ``ValueError`` if an estimate is outside its box."""
        ref, mod = self.reference, self.module
        ref.init(q0, x0, theta_hat_d0, theta_hat_k0)  # the same checks as the reference
        b = np.zeros(mod.SIZE)
        _law_slots(mod, b, self.law)
        for name, value in (
            ("a_v", ref.a_v),
            ("a_a", ref.a_a),
            ("dt", ref.dt),
            ("peer_filtered", float(ref.peer_acceleration == "filtered")),
            ("saturate", float(ref.tau_max is not None)),
            ("tau_max", np.zeros(mod.N) if ref.tau_max is None else ref.tau_max),
            ("theta_hat_d", theta_hat_d0),
            ("theta_hat_k", theta_hat_k0),
            ("meas_q", q0),
            ("meas_x", x0),
        ):
            _put(mod, b, name, value)
        mod.controller_init(b)
        return CompiledState(mod, b)

    @staticmethod
    def message(state: CompiledState) -> Message:
        """The task position and velocity to send to the peer (copies of the state's views)."""
        return Message(x=state.x_est.copy(), xd=state.xd_est.copy(), t_sent=state.t)

    def step(
        self, t: float, meas: Measurement, received: Message, state: CompiledState
    ) -> tuple[np.ndarray, CompiledState]:
        """Torque to hold over the next ``dt`` [N m] (``state.tau``) and the state, advanced in place."""
        b, mod = state.buffer, self.module
        state.t = t
        state.q[:] = meas.q
        state.x[:] = meas.x
        state.x_peer[:] = received.x
        state.xd_peer[:] = received.xd
        measured = meas.qd is not None
        if measured != (meas.xd is not None):
            raise ValueError("a measurement gives both qd and xd or neither")
        if measured:
            state.qd[:] = meas.qd
            state.xd[:] = meas.xd
        b[mod.MEAS_VEL] = float(measured)
        if not state._step(b):
            raise np.linalg.LinAlgError("singular matrix: the estimated Jacobian J_hat is singular")
        return state.tau, state
