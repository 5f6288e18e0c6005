"""Pure metrics of a :class:`~teleadapt.sim.result.Result`.

Units: task-space quantities are in the run's task unit (``r.meta["task_unit"]``: m, or px in image
space), forces in the conjugate force unit (N for metres, N m/px for pixels), times in s.

Sign convention of the forces: ``f_h`` is the force the operator applies to the master ((1), (7)) and
``f_e`` the force the slave applies to the environment ((2), (8)); the environment applies
``f_env = -f_e`` to the slave.  The operator feels the environment when the force he applies equals the
force the environment applies, ``f_h = f_env``; the transparency error is ``e_f = f_h - f_env = f_h + f_e``
(zero for perfect force tracking).  ``f_h - f_e`` is not an error: when the operator feels the
environment it is ``2 f_h``.

Every function accepts a short run (one or two samples, e.g. a run that failed early).
"""

from __future__ import annotations

import numpy as np

from ..sim.result import force_unit

__all__ = [
    "CLEARLY_LARGER",
    "contact_events",
    "TRANSPARENCY_ERROR_SIGN",
    "axis_settling_times",
    "decay_rate",
    "display_unit",
    "environment_force",
    "final_position_error",
    "force_tracking_claims",
    "max_position_error",
    "lyapunov_check",
    "peak_torque",
    "RUN_METRICS",
    "rms_per_axis",
    "rms_position_error",
    "settling_threshold",
    "settling_time",
    "summary",
    "transparency_error",
]

#: How ``transparency_error_sign`` of :func:`summary` states the convention.
TRANSPARENCY_ERROR_SIGN = (
    "e_f = f_h - f_env = f_h + f_e; f_h: force of the operator on the master (1), (7); "
    "f_e: force of the slave on the environment (2), (8); f_env = -f_e: force of the "
    "environment on the slave; e_f = 0 is perfect force tracking"
)

#: The scalar metrics of one run, named once: :func:`summary` has them under these keys, and the compiled
#: loop (:mod:`teleadapt.fast`) streams them, in this order, into its batch and sweep results.
#: ``settling_time_s`` [s]; ``rms_position_error``, ``final_position_error``, ``max_position_error`` of
#: ``||x_m - x_s||`` [task unit]; ``peak_torque_Nm``, the largest joint torque of either robot [N m].
RUN_METRICS = (
    "settling_time_s",
    "rms_position_error",
    "final_position_error",
    "max_position_error",
    "peak_torque_Nm",
)

#: One run's error is "clearly larger" than another's when it is at least this many times the other.
CLEARLY_LARGER = 2.0


def rms_position_error(r) -> float:
    """``sqrt(mean ||x_m - x_s||^2)`` over the uniformly spaced samples [task unit]."""
    return float(np.sqrt(np.mean(r.position_error**2)))


def final_position_error(r) -> float:
    """``||x_m - x_s||`` at the last sample [task unit]."""
    return float(r.position_error[-1])


def _settled_after(t: np.ndarray, e: np.ndarray, threshold: float) -> float | None:
    """Earliest sample time after which ``e`` stays below ``threshold``; None if it ends above it."""
    above = np.nonzero(~(e < threshold))[0]  # a non-finite sample counts as above
    if above.size == 0:
        return float(t[0])
    last = above[-1]
    return None if last == t.size - 1 else float(t[last + 1])


def settling_time(r, threshold: float = 1e-3) -> float | None:
    """Earliest sample time [s] after which ``||x_m - x_s||`` stays below ``threshold`` [task unit]; None if
    never."""
    return _settled_after(r.t, r.position_error, threshold)


def axis_settling_times(r, threshold: float = 1e-3) -> list[float | None]:
    """Per task axis, the earliest time [s] after which ``|x_m,i - x_s,i|`` stays below ``threshold``
    [task unit]."""
    e = np.abs(r["x_m"] - r["x_s"])
    return [_settled_after(r.t, e[:, i], threshold) for i in range(e.shape[1])]


def decay_rate(r) -> float | None:
    """Exponential rate [1/s] of ``||x_m - x_s||``: least-squares slope of ``-log`` of it over the second
    half of the run; None when there are fewer than two samples there or the error is not positive and
    finite there."""
    half = r.t.size // 2
    e = r.position_error[half:]
    if e.size < 2 or not np.all(np.isfinite(e) & (e > 0.0)):
        return None
    slope = np.polyfit(r.t[half:], np.log(e), 1)[0]
    return float(-slope)


def max_position_error(r) -> float:
    """Largest ``||x_m - x_s||`` over the samples [task unit]."""
    return float(np.max(r.position_error))


def peak_torque(r) -> float:
    """Largest ``|tau|`` over both robots and all joints [N m]."""
    return float(max(np.abs(r["tau_m"]).max(), np.abs(r["tau_s"]).max()))


def environment_force(r) -> np.ndarray:
    """``f_env = -f_e``, the force of the environment on the slave [force unit], shape ``(T, m)``."""
    return -r["f_e"]


def transparency_error(r) -> np.ndarray:
    """``e_f = f_h - f_env = f_h + f_e`` [force unit], shape ``(T, m)``: the force the operator applies to
    the master minus the force the environment applies to the slave; zero for perfect force tracking."""
    return r["f_h"] - environment_force(r)


def rms_per_axis(signal: np.ndarray) -> list[float]:
    """Per column, ``sqrt(mean signal_i^2)`` over the samples."""
    return [float(v) for v in np.sqrt(np.mean(signal**2, axis=0))]


def lyapunov_check(r, rel_tol: float = 1e-6) -> dict:
    """Is ``V`` of (32)-(34) non-increasing between samples, up to ``rel_tol * V(0)``?

    ``V`` is a Lyapunov function only for the proposed scheme with constant true parameters; the check
    is reported for every run so that its failure elsewhere is visible.  A single sample passes.  A
    controller that records no ``V`` (NaN: one of the user's own, without diagnostics) gets
    ``non_increasing = None`` and no figures (None): nothing was checked.
    """
    V = r["V"][:, 0]
    if V.size and np.all(np.isnan(V)):
        return {"non_increasing": None, "max_increase": None, "V_0": None, "V_end": None, "rel_tol": rel_tol}
    inc = np.diff(V)
    worst = float(inc.max()) if inc.size else 0.0
    return {
        "non_increasing": bool(worst <= rel_tol * abs(V[0])),
        "max_increase": worst,
        "V_0": float(V[0]),
        "V_end": float(V[-1]),
        "rel_tol": rel_tol,
    }


def settling_threshold(task_unit: str, stated: float | None = None) -> float:
    """The settling threshold in the task unit: ``stated`` (the scenario's ``settling_threshold``) when
    given, else 1 mm for a task in metres and 1 px for any other unit (image space)."""
    if stated is not None:
        return float(stated)
    return 1e-3 if task_unit == "m" else 1.0


def display_unit(task_unit: str) -> tuple[float, str]:
    """How task-space values are shown in tables and labels: ``(scale, unit)``, mm for a task in metres,
    the task unit itself otherwise."""
    return (1e3, "mm") if task_unit == "m" else (1.0, task_unit)


def summary(r) -> dict:
    """All metrics of one run, JSON-ready (``teleadapt.summary``).

    Parameters
    ----------
    r : teleadapt.Result
        A run from ``teleadapt.simulate``.

    Returns
    -------
    dict
        Keys are unit-neutral; ``task_unit`` ([m], or [px] in image space) and ``force_unit`` ([N]) say
        which units the values are in.  Among them: ``rms_position_error`` and ``final_position_error``
        ``||x_m - x_s||`` [task unit], ``settling_time_s`` [s] (None if the error never settles),
        ``settling_time_axes_s`` [s] per task axis, ``final_error_axes`` [task unit],
        ``decay_rate_1_per_s`` [1/s], and ``settling_threshold`` [task unit] — from
        ``r.meta["settling_threshold"]`` (the scenario's), else from the unit
        (:func:`settling_threshold`: 1 mm, or 1 px).
    """
    unit = r.meta.get("task_unit", "m")
    threshold = settling_threshold(unit, r.meta.get("settling_threshold"))
    return {
        "task_unit": unit,
        "force_unit": force_unit(unit),
        "task_labels": r.meta.get("task_labels", ["x", "y"]),
        "settling_threshold": threshold,
        "theta_k_names": r.meta.get("theta_k_names", []),
        "theta_k_true_m": r.meta.get("theta_k_true_m"),
        "rms_position_error": rms_position_error(r),
        "final_position_error": final_position_error(r),
        "max_position_error": max_position_error(r),
        "settling_time_s": settling_time(r, threshold),
        "settling_time_axes_s": axis_settling_times(r, threshold),
        "final_error_axes": [float(v) for v in (r["x_m"][-1] - r["x_s"][-1])],
        "decay_rate_1_per_s": decay_rate(r),
        "peak_torque_Nm": peak_torque(r),
        "rms_transparency_error": rms_per_axis(transparency_error(r)),
        "rms_operator_force": rms_per_axis(r["f_h"]),
        "rms_environment_force": rms_per_axis(environment_force(r)),
        "transparency_error_sign": TRANSPARENCY_ERROR_SIGN,
        "lyapunov": lyapunov_check(r),
        "final_theta_hat_mk": [float(v) for v in r["theta_hat_mk"][-1]],
        "final_theta_hat_sk": [float(v) for v in r["theta_hat_sk"][-1]],
        "max_loop_condition": float(np.nanmax(r["loop_cond"])) if np.isfinite(r["loop_cond"]).any() else None,
        "solver": {
            k: r.meta.get(k)
            for k in ("timing", "method", "rtol", "atol", "nfev", "wall_s", "peer_acceleration", "dt", "engine")
        },
        **({"contact_events": contact_events(r)} if "contact_s" in r.signals else {}),
    }


def contact_events(r) -> list[dict]:
    """When a wall's contact closes and opens (a MuJoCo wall, signal ``contact_s``): ``[{"time_s": t,
    "event": "closes" | "opens"}, ...]`` at the first recorded sample of each new state."""
    c = r["contact_s"][:, 0] > 0.5
    change = np.flatnonzero(c[1:] != c[:-1]) + 1
    return [{"time_s": float(r.t[i]), "event": "closes" if c[i] else "opens"} for i in change]


def force_tracking_claims(proposed: dict, baseline: dict) -> dict:
    """The paper's force-tracking claims of Section 5.1.1, judged on two :func:`summary` dicts.

    ``y``: "good force tracking in y with the proposed scheme, not with [6]" holds when the baseline's RMS
    transparency error in y is positive and at least :data:`CLEARLY_LARGER` times the proposed scheme's.  ``x``: "errors
    in both, smaller overall for the proposed scheme" holds when the proposed scheme's RMS transparency
    error in x is smaller than the baseline's and both are positive.  Each entry gives ``proposed`` and
    ``baseline`` [force unit], ``ratio`` (baseline / proposed, None when the proposed one is zero) and
    ``holds``; an axis that the task does not label ``x`` or ``y`` is left out.
    """
    labels = list(proposed.get("task_labels", ["x", "y"]))
    out = {}
    for axis in ("y", "x"):
        if axis not in labels:
            continue
        i = labels.index(axis)
        p, b = proposed["rms_transparency_error"][i], baseline["rms_transparency_error"][i]
        ratio = b / p if p > 0.0 else None
        holds = (0.0 < b and b >= CLEARLY_LARGER * p) if axis == "y" else (0.0 < p < b)
        out[axis] = {"proposed": p, "baseline": b, "ratio": ratio, "holds": bool(holds)}
    return out
