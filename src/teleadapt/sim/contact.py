"""A unilateral wall for the analytic plant: a penalty contact that opens and closes.

:class:`PenaltyWall` is the slave's environment as a flat face normal to one task axis: off the face it
exerts nothing; pressed into it, a spring-damper pushes back along the normal (never pulling) and a
smoothed Coulomb friction resists sliding along the face.  The force is ``f_e`` of (8), the force the
slave's tool exerts *on* the wall: the slave's dynamics get ``- J^T f_e`` (see
:meth:`teleadapt.sim.plant.Plant.acceleration`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PenaltyWall"]


@dataclass(frozen=True)
class PenaltyWall:
    """A penalty wall normal to task axis ``axis`` (an index), lying on its ``side`` (+1.0: the wall occupies
    ``x[axis] > position``, -1.0: ``x[axis] < position``), its face at ``position`` [task unit, m].

    ``k`` [N/m] and ``b`` [N s/m]: stiffness and damping of the penetration; ``friction``: the Coulomb
    coefficient along the face, smoothed by ``tanh(|v_t| / v_c)`` with ``v_c`` [m/s]."""

    axis: int
    side: float
    position: float  # [m]
    k: float  # [N/m]
    b: float  # [N s/m]
    friction: float = 0.0
    v_c: float = 1e-3  # [m/s]

    def force(self, x, xd) -> np.ndarray:
        """``f_e`` [N], shape (MT,): the force the tool at task position ``x`` [m], velocity ``xd`` [m/s] exerts
        on the wall (the robot feels ``-f_e``).

        Penetration ``pen = side (x[axis] - position)``; zero force for ``pen <= 0``.  Otherwise the normal
        force ``f_n = max(0, k pen + b side xd[axis])`` (clamped: the wall never pulls), ``f_e[axis] =
        side f_n``, and along the other axes ``friction f_n tanh(|v_t| / v_c) v_t / |v_t|`` with ``v_t`` the
        tangential velocity: along the sliding, so that the robot's friction ``-f_e`` opposes it."""
        a, side = self.axis, self.side
        f = np.zeros(len(x))
        pen = side * (x[a] - self.position)
        if pen <= 0.0:
            return f
        f_n = max(0.0, self.k * pen + self.b * side * xd[a])
        f[a] = side * f_n
        speed2 = 0.0
        for i in range(len(x)):
            if i != a:
                speed2 += xd[i] * xd[i]
        if self.friction != 0.0 and speed2 > 0.0:
            speed = math.sqrt(speed2)
            g = self.friction * f_n * math.tanh(speed / self.v_c) / speed
            for i in range(len(x)):
                if i != a:
                    f[i] = g * xd[i]
        return f
