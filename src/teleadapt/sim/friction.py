"""Joint friction of a plant, which the paper's model leaves out and the controllers know nothing about.

``tau_f = -B_v qd - F_c tanh(qd / v_c)``: viscous ``B_v`` [N m s/rad] and Coulomb ``F_c`` [N m] per joint,
the Coulomb term smoothed over ``v_c`` [rad/s] (1 mrad/s) so that the ODE stays Lipschitz.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Friction"]


@dataclass(frozen=True)
class Friction:
    """Joint friction of a plant; zeros by default."""

    viscous: tuple[float, ...] = (0.0, 0.0)  # [N m s/rad]
    coulomb: tuple[float, ...] = (0.0, 0.0)  # [N m]
    v_c: float = 1e-3  # [rad/s]

    def torque(self, qd: np.ndarray) -> np.ndarray:
        return -np.asarray(self.viscous) * qd - np.asarray(self.coulomb) * np.tanh(qd / self.v_c)

    @property
    def active(self) -> bool:
        return any(self.viscous) or any(self.coulomb)
