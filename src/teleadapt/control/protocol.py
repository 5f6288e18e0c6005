"""What a sampled-time controller offers an engine (or a user's real-time loop).

Implemented by :class:`~teleadapt.control.sampled.SampledPEB` (NumPy) and
:class:`~teleadapt.fast.controller.CompiledSampledPEB` (Numba).  The sample period ``dt`` [s] is fixed at
construction.  One sample::

    tau, state = ctrl.step(t, measurement, received, state)   # own sensors, the peer's latest message
    channel.send(t, tag, ctrl.message(state))                  # what the peer will receive
"""

from __future__ import annotations

from typing import Protocol, TypeVar, runtime_checkable

import numpy as np

from ..sim.signals import Measurement, Message
from .peb import AdaptivePEB

__all__ = ["SampledController"]

S = TypeVar("S")


@runtime_checkable
class SampledController(Protocol[S]):
    """A fixed-rate controller of one side: ``init`` / ``step`` / ``message`` on a state of type ``S``."""

    dt: float  # sample period [s]
    law: AdaptivePEB  # the control law (the recorders evaluate its s and V on the true state)

    def init(self, q0, x0, theta_hat_d0, theta_hat_k0) -> S:
        """The state at rest at joint angles ``q0`` [rad] and task position ``x0`` with initial estimates."""
        ...

    def step(self, t: float, measurement: Measurement, received: Message, state: S) -> tuple[np.ndarray, S]:
        """The torque [N m] to hold over ``[t, t + dt)`` and the advanced state."""
        ...

    def message(self, state: S) -> Message:
        """What to send the peer now (a copy: it stays valid after the next step)."""
        ...
