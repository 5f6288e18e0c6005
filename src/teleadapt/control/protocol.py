"""What a sampled-time controller offers an engine (or a user's real-time loop).

Implemented by :class:`~teleadapt.control.sampled.SampledPEB` (NumPy),
:class:`~teleadapt.fast.controller.CompiledSampledPEB` (Numba), and by any controller a user writes: the
protocol asks for nothing of the adaptive law.  The sample period ``dt`` [s] is fixed at construction.
One sample::

    tau, state = ctrl.step(t, measurement, received, state)   # own sensors, the peer's latest message
    channel.send(t, tag, ctrl.message(state))                  # what the peer will receive

A controller that has a sliding variable, a Lyapunov term or estimates to record also implements
:class:`Diagnosable`: the recorder then calls :meth:`Diagnosable.diagnostics` with the true values of the
sample (:class:`TrueSample`), which a controller never sees while it runs.  For one that does not, the
recorded ``s`` and ``V`` are NaN and its estimates have no entry.

:func:`~teleadapt.sim.run.simulate` runs a user's controller from a :data:`ControllerFactory`: a callable
that is given each side's :class:`SideContext` and returns that side's controller.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, TypeVar, runtime_checkable

import numpy as np

from ..sim.signals import Measurement, Message

if TYPE_CHECKING:
    from ..models.model import SideModel

__all__ = ["SampledController", "Diagnosable", "Diagnostics", "TrueSample", "SideContext", "ControllerFactory"]

S = TypeVar("S")
S_contra = TypeVar("S_contra", contravariant=True)


@runtime_checkable
class SampledController(Protocol[S]):
    """A fixed-rate controller of one side: ``init`` / ``step`` / ``message`` on a state of type ``S``."""

    dt: float  # sample period [s]

    def init(self, q0, x0, theta_hat_d0, theta_hat_k0) -> S:
        """The state at rest at joint angles ``q0`` [rad] and task position ``x0`` with initial estimates
        (a controller that estimates nothing ignores the last two)."""
        ...

    def step(self, t: float, measurement: Measurement, received: Message, state: S) -> tuple[np.ndarray, S]:
        """The torque [N m] to hold over ``[t, t + dt)`` and the advanced state."""
        ...

    def message(self, state: S) -> Message:
        """What to send the peer now (a copy: it stays valid after the next step)."""
        ...


@dataclass(frozen=True)
class TrueSample:
    """The true values at one sample, for a recorder (never for the control law itself).

    Joint angles ``q`` [rad] and rates ``qd`` [rad/s]; this side's task position ``x`` and velocity ``xd``
    and the peer's, ``x_peer`` and ``xd_peer`` [task unit, /s], all exact; the combined inertia ``M``
    (n, n) and the true parameters ``theta_d``, ``theta_k`` at this instant.
    """

    q: np.ndarray
    qd: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    x_peer: np.ndarray
    xd_peer: np.ndarray
    M: np.ndarray
    theta_d: np.ndarray
    theta_k: np.ndarray


@dataclass(frozen=True)
class Diagnostics:
    """What a recorder keeps of a controller's state at one sample: its sliding variable ``s`` [rad/s] on
    the true state, its Lyapunov term ``V`` [J] and its estimates ``theta_hat_d``, ``theta_hat_k``."""

    s: np.ndarray
    V: float
    theta_hat_d: np.ndarray
    theta_hat_k: np.ndarray


@runtime_checkable
class Diagnosable(Protocol[S_contra]):
    """A controller whose sliding variable, Lyapunov term and estimates can be recorded."""

    def diagnostics(self, true: TrueSample, state: S_contra) -> Diagnostics:
        """``s``, ``V`` and the estimates of ``state`` evaluated on the true values ``true`` (copies)."""
        ...


@dataclass(frozen=True)
class SideContext:
    """What a :data:`ControllerFactory` is told of the side it makes a controller for.

    ``tag`` is ``"m"`` (master, ``kind = "operator"``) or ``"s"`` (slave, ``"environment"``); ``dt`` [s] the
    sample period the controller must have; ``n`` joints, ``m`` task coordinates.  ``model`` is the side's
    :class:`~teleadapt.models.model.SideModel`: its controller kernels take estimates, never true values
    (``h_k(q, theta_k)`` and ``J_k(q, theta_k)`` the task map and Jacobian at a kinematic estimate,
    ``Y_d(q, qd, qdr, qddr) @ theta_d`` the dynamics).  ``theta_hat_d0``, ``theta_hat_k0`` are the
    scenario's initial estimates (what the side believes), ``tau_max`` [N m] its torque limits, or None.
    """

    tag: str
    kind: str
    dt: float
    n: int
    m: int
    model: SideModel
    theta_hat_d0: np.ndarray
    theta_hat_k0: np.ndarray
    tau_max: np.ndarray | None


#: Makes one side's controller from its :class:`SideContext`: ``factory(side) -> SampledController``.
ControllerFactory = Callable[[SideContext], Any]
