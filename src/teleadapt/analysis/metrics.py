"""Pure metrics of a :class:`~teleadapt.sim.result.Result`.

Sign convention of the forces: ``f_h`` is the force the operator applies to the master (7) and
``f_e`` the force the slave applies to the environment (8); ideal transparency is ``f_h = f_e``, so the
force error is ``f_h - f_e``.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "axis_settling_times",
    "decay_rate",
    "final_position_error",
    "lyapunov_check",
    "peak_torque",
    "rms_force_error",
    "rms_position_error",
    "settling_threshold",
    "settling_time",
    "summary",
]


def rms_position_error(r) -> float:
    """``sqrt(mean ||x_m - x_s||^2)`` over the uniformly spaced samples [m]."""
    return float(np.sqrt(np.mean(r.position_error**2)))


def final_position_error(r) -> float:
    """``||x_m - x_s||`` at the last sample [m]."""
    return float(r.position_error[-1])


def settling_time(r, threshold: float = 1e-3) -> float | None:
    """Earliest sample time after which ``||x_m - x_s||`` stays below ``threshold`` [m]; None if never."""
    above = np.nonzero(r.position_error >= threshold)[0]
    if above.size == 0:
        return float(r.t[0])
    last = above[-1]
    if last == r.t.size - 1:
        return None
    return float(r.t[last + 1])


def axis_settling_times(r, threshold: float = 1e-3) -> list[float | None]:
    """Per task axis, the earliest time after which ``|x_m,i - x_s,i|`` stays below ``threshold`` [s]."""
    e = np.abs(r["x_m"] - r["x_s"])
    out = []
    for i in range(e.shape[1]):
        above = np.nonzero(e[:, i] >= threshold)[0]
        out.append(float(r.t[0]) if above.size == 0 else None if above[-1] == r.t.size - 1 else float(r.t[above[-1] + 1]))
    return out


def decay_rate(r) -> float | None:
    """Exponential rate [1/s] of ``||x_m - x_s||``: least-squares slope of ``-log`` of it over the second
    half of the run; None when the error is not positive there."""
    half = r.t.size // 2
    e = r.position_error[half:]
    if e.size < 2 or np.any(e <= 0.0):
        return None
    slope = np.polyfit(r.t[half:], np.log(e), 1)[0]
    return float(-slope)


def peak_torque(r) -> float:
    """Largest ``|tau|`` over both robots and all joints [N m]."""
    return float(max(np.abs(r["tau_m"]).max(), np.abs(r["tau_s"]).max()))


def rms_force_error(r) -> list[float]:
    """Per task axis, ``sqrt(mean (f_h - f_e)^2)`` [N]."""
    return [float(v) for v in np.sqrt(np.mean((r["f_h"] - r["f_e"]) ** 2, axis=0))]


def lyapunov_check(r, rel_tol: float = 1e-6) -> dict:
    """Is ``V`` of (32)-(34) non-increasing between samples, up to ``rel_tol * V(0)``?

    ``V`` is a Lyapunov function only for the proposed scheme with constant true parameters; the check
    is reported for every run so that its failure elsewhere is visible.
    """
    V = r["V"][:, 0]
    inc = np.diff(V)
    worst = float(inc.max()) if inc.size else 0.0
    return {"non_increasing": bool(worst <= rel_tol * abs(V[0])), "max_increase": worst,
            "V_0": float(V[0]), "V_end": float(V[-1]), "rel_tol": rel_tol}


def settling_threshold(task_unit: str) -> float:
    """The settling threshold in the task unit: 1 mm, or 1 px in image space."""
    return 1e-3 if task_unit == "m" else 1.0


def summary(r) -> dict:
    """All metrics of one run, JSON-ready.

    Task-space quantities are in the robot's task unit (``task_unit``: m, or px in image space); the
    settling threshold is 1 mm, or 1 px in image space (keys keep the ``1mm`` name).
    """
    unit = r.meta.get("task_unit", "m")
    threshold = settling_threshold(unit)
    return {
        "task_unit": unit, "task_labels": r.meta.get("task_labels", ["x", "y"]), "settling_threshold": threshold,
        "theta_k_names": r.meta.get("theta_k_names", []), "theta_k_true_m": r.meta.get("theta_k_true_m"),
        "rms_position_error_m": rms_position_error(r),
        "final_position_error_m": final_position_error(r),
        "settling_time_1mm_s": settling_time(r, threshold),
        "settling_time_axes_1mm_s": axis_settling_times(r, threshold),
        "final_error_axes_m": [float(v) for v in (r["x_m"][-1] - r["x_s"][-1])],
        "decay_rate_1_per_s": decay_rate(r),
        "peak_torque_Nm": peak_torque(r),
        "rms_force_error_N": rms_force_error(r),
        "force_error_sign": "f_h - f_e; f_h: operator on master (7), f_e: slave on environment (8)",
        "lyapunov": lyapunov_check(r),
        "final_theta_hat_mk": [float(v) for v in r["theta_hat_mk"][-1]],
        "final_theta_hat_sk": [float(v) for v in r["theta_hat_sk"][-1]],
        "max_loop_condition": float(np.nanmax(r["loop_cond"])) if np.isfinite(r["loop_cond"]).any() else None,
        "solver": {k: r.meta.get(k) for k in ("timing", "method", "rtol", "atol", "nfev", "wall_s",
                                              "peer_acceleration", "dt")},
    }
