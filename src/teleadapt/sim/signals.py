"""Typed signals between the parts of one sample: sensors, controllers, the channel and the recorder.

A side's controller reads its own sensors (:class:`Measurement`) and the latest :class:`Message` its peer
sent over the channel; it never sees the peer's sensors.  What the engines record per side and sample is
a :class:`SideRecord`; :func:`signal_key` is the one map from its fields to the public
:class:`~teleadapt.sim.result.Result` signal names (``x_m``, ``theta_hat_md``, ``f_h`` / ``f_e``, ...),
used by the NumPy engines and the compiled one alike.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

__all__ = ["Measurement", "Message", "SideRecord", "PEER", "signal_key", "record_signals"]

#: The other side of each side tag: ``"m"`` (master) and ``"s"`` (slave).
PEER = {"m": "s", "s": "m"}


@dataclass
class Measurement:
    """One sample of what a side's own sensors read (SI units; the task unit is m or px).

    ``qd`` and ``xd`` are None unless the hardware measures velocities (tachometers); the controller then
    estimates them by filtered differences.
    """

    q: np.ndarray  # encoder angles [rad]
    x: np.ndarray  # task-space sensor position [task unit]
    qd: np.ndarray | None = None  # measured joint velocity [rad/s], if available
    xd: np.ndarray | None = None  # measured task velocity [task unit/s], if available


@dataclass
class Message:
    """What a side sends its peer: its task position ``x`` [task unit] and velocity ``xd`` [task unit/s],
    made at ``t_sent`` [s] (the sender's clock)."""

    x: np.ndarray
    xd: np.ndarray
    t_sent: float = 0.0


@dataclass
class SideRecord:
    """One side's recorded signals at one sample (true plant values unless named an estimate).

    ``f`` [N] is the interaction force: of the operator on the master (7), or of the slave on the
    environment (8).  ``V`` is this side's Lyapunov function term, ``s`` its sliding variable.
    """

    f: np.ndarray  # [N]
    q: np.ndarray  # [rad]
    qd: np.ndarray  # [rad/s]
    qdd: np.ndarray  # [rad/s^2]
    x: np.ndarray  # [task unit]
    xd: np.ndarray  # [task unit/s]
    xdd: np.ndarray  # [task unit/s^2]
    tau: np.ndarray  # [N m]
    s: np.ndarray  # [rad/s]
    V: np.ndarray  # shape (1,)
    theta_hat_d: np.ndarray
    theta_hat_k: np.ndarray
    theta_d: np.ndarray  # the true dynamic parameters at this instant


def signal_key(field: str, tag: str, kind: str) -> str:
    """Public signal name of record field ``field`` on side ``tag`` (``"m"``/``"s"``) of ``kind``
    (``"operator"``/``"environment"``): ``q`` -> ``q_m``, ``theta_hat_d`` -> ``theta_hat_md``,
    ``theta_d`` -> ``theta_md``, ``f`` -> ``f_h`` (operator) or ``f_e`` (environment)."""
    if field == "f":
        return "f_h" if kind == "operator" else "f_e"
    if field in ("theta_hat_d", "theta_hat_k"):
        return f"theta_hat_{tag}{field[-1]}"
    if field == "theta_d":
        return f"theta_{tag}d"
    return f"{field}_{tag}"


_FIELDS = tuple(f.name for f in dataclasses.fields(SideRecord))


def record_signals(sides, loop_cond: float = np.nan) -> dict[str, np.ndarray]:
    """The signals of one sample: ``sides`` is ``((tag, kind, SideRecord), ...)``, master first.

    Adds ``loop_cond`` (the exact loop's condition number, NaN where there is none) and the total
    ``V = V_m + V_s``.
    """
    out: dict[str, np.ndarray] = {"loop_cond": np.array([loop_cond])}
    V = 0.0
    for tag, kind, rec in sides:
        for name in _FIELDS:
            out[signal_key(name, tag, kind)] = getattr(rec, name)
        V += rec.V[0]
    out["V"] = np.array([V])
    return out
