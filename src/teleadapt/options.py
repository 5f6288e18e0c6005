"""Names of the choices a scenario offers, and the ranges both its validation and the simulator apply, in a
module that imports nothing.

The scenario schema validates against these; the modules that implement them (``control.peb``,
``sim.closed_loop``, ``sim.channel``) import them from here, so validating a file needs neither.
"""

from __future__ import annotations

__all__ = ["CONTROLLER_NAMES", "PARAMETERIZATIONS", "PEER_ACCELERATION", "burst_minimum"]

#: The controllers a scenario can run: ``proposed`` (Section 3.3: adapts kinematics and dynamics),
#: ``baseline`` ([6], dynamics only, with a task-space sensor), ``baseline_nominal`` ([6] computing
#: ``x`` from its nominal kinematics) and ``delay_robust`` (both adaptations, the reference velocity
#: ``-alpha (x - x_peer(t - T))`` without the peer's velocity, the kinematic update on the local
#: prediction error ``xd - J_hat qd``: docs/delay.md).
CONTROLLER_NAMES = ("proposed", "baseline", "baseline_nominal", "delay_robust")

#: How a controller gets its peer's task acceleration (see :mod:`teleadapt.sim.closed_loop`).
PEER_ACCELERATION = ("exact", "filtered", "zero")

#: ``paper``: the vectors printed in the paper (Section 5; Example 1 and the rehabilitation robot only);
#: ``grouped``: monomials whose regressor columns are proportional merged; ``base``: a base
#: (identifiable) parameter set, every linear dependence between columns removed.
PARAMETERIZATIONS = ("paper", "grouped", "base")


def burst_minimum(loss: float) -> float:
    """The shortest mean burst [packets] of a Gilbert-Elliott loss chain with long-run loss rate ``loss``
    (``0 <= loss < 1``; :class:`teleadapt.sim.channel.NetworkChannel`): ``max(1, loss / (1 - loss))``, since
    its ``P(good -> bad) = loss / (burst (1 - loss))`` must not exceed 1 (a run of good packets between two
    bursts is at least one packet long)."""
    return max(1.0, loss / (1.0 - loss))
