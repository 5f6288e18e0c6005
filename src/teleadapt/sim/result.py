"""The result of one run: time, named signals with units, and what produced them."""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Result", "SIGNAL_UNITS", "CSV_SIGNALS", "force_unit", "signal_units"]


def force_unit(task_unit: str) -> str:
    """Unit of a task-space force, the conjugate of the task unit (work ``f . dx`` in J): N for a task in
    metres, ``N m/<unit>`` otherwise (N m/px in image space)."""
    return "N" if task_unit == "m" else f"N m/{task_unit}"


def signal_units(task_unit: str = "m") -> dict[str, str]:
    """Units of every recorded signal (``_m``: master side, ``_s``: slave side) for a task in ``task_unit``
    (``Result.meta["task_unit"]``: m, or px in image space)."""
    u, f = task_unit, force_unit(task_unit)
    return {
        "x_m": u, "x_s": u, "xd_m": f"{u}/s", "xd_s": f"{u}/s", "xdd_m": f"{u}/s^2", "xdd_s": f"{u}/s^2",
        "q_m": "rad", "q_s": "rad", "qd_m": "rad/s", "qd_s": "rad/s", "qdd_m": "rad/s^2", "qdd_s": "rad/s^2",
        "tau_m": "N m", "tau_s": "N m",
        "f_h": f"{f} (force of the operator on the master, (1), (7))",
        "f_e": f"{f} (force of the slave on the environment, (2), (8); the environment applies -f_e to the slave)",
        "s_m": "rad/s", "s_s": "rad/s",
        "theta_hat_md": "see theta_d_names", "theta_hat_sd": "see theta_d_names",
        "theta_md": "true value", "theta_sd": "true value",
        "theta_hat_mk": u, "theta_hat_sk": u,
        "V": "J (Lyapunov function (32))", "V_m": "J (33)", "V_s": "J (34)",
        "loop_cond": "condition number of the q_ddot algebraic loop (nan: not solved)",
    }


#: Units of every recorded signal of a task in metres (:func:`signal_units` for other task units).
SIGNAL_UNITS = signal_units("m")

#: Columns written to CSV, in order.
CSV_SIGNALS = ("x_m", "x_s", "f_h", "f_e", "xd_m", "xd_s", "q_m", "q_s", "qd_m", "qd_s", "tau_m", "tau_s",
               "theta_hat_md", "theta_hat_mk", "theta_hat_sd", "theta_hat_sk", "V", "V_m", "V_s", "loop_cond")


@dataclass(frozen=True)
class Result:
    """``t`` has shape ``(T,)``; ``signals[name]`` has shape ``(T, k)``.

    ``meta`` records the scenario, controller, parameter names and solver statistics.
    """

    t: np.ndarray
    signals: dict[str, np.ndarray]
    meta: dict = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]

    @property
    def position_error(self) -> np.ndarray:
        """``||x_m - x_s||`` [task unit], shape ``(T,)``."""
        return np.linalg.norm(self.signals["x_m"] - self.signals["x_s"], axis=1)

    @property
    def units(self) -> dict[str, str]:
        """Units of the signals, in this run's task unit (``meta["task_unit"]``, m when absent)."""
        return signal_units(self.meta.get("task_unit", "m"))

    def columns(self) -> tuple[list[str], np.ndarray]:
        """Flat column names (``x_m_1``, ``x_m_2``, ..., scalars unsuffixed) and the data matrix."""
        names, blocks = ["t"], [self.t[:, None]]
        for key in CSV_SIGNALS:
            data = self.signals[key]
            names += [key] if data.shape[1] == 1 else [f"{key}_{i + 1}" for i in range(data.shape[1])]
            blocks.append(data)
        return names, np.hstack(blocks)

    def to_csv(self, path: str | Path) -> Path:
        """Write all :data:`CSV_SIGNALS` atomically (a temporary file renamed into place)."""
        path = Path(path)
        names, data = self.columns()
        tmp = path.with_name(f".{path.name}.partial")
        with open(tmp, "w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(names)
            for row in data:
                writer.writerow([repr(float(v)) for v in row])
        os.replace(tmp, path)
        return path
