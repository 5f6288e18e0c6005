"""Figures in the spirit of Figs 5-8: position tracking, force tracking, kinematic estimates, V.

Each function takes results and returns a :class:`matplotlib.figure.Figure`; saving is the caller's.
Values are in the run's task unit (``meta["task_unit"]``: m, or px in image space); titles are wrapped to
the figure's width.  Every function accepts a short run (one or two samples, e.g. a run that failed) and any
finite or infinite data: values beyond :data:`PLOT_LIMIT` are drawn at it, and the panel says so.
"""

from __future__ import annotations

import textwrap

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from ..sim.result import force_unit
from .metrics import contact_events, display_unit, environment_force, settling_threshold, transparency_error

__all__ = [
    "position_figure",
    "force_figure",
    "estimates_figure",
    "comparison_figure",
    "contact_figure",
    "fit_title",
    "PLOT_LIMIT",
    "CLIPPED_NOTE",
]

#: Part of the figure width a title may take.
_TITLE_WIDTH = 0.95

#: Largest magnitude drawn, in the signal's own unit; a value beyond it (or infinite) is drawn at it and the
#: panel notes it.  Matplotlib's tick and layout arithmetic overflows on finite data far below float64's
#: 1.8e308: a log axis from 1 to 1e250 (``OverflowError``), a linear one near 1e308 (``ValueError``).  Only a
#: run that has diverged gets there, and its numbers stay exact in its data files.
PLOT_LIMIT = 1e100
#: Smallest value drawn on a log axis (``V``): zero and anything below are drawn at it.
LOG_FLOOR = 1e-100
#: The note on a panel with clipped values.
CLIPPED_NOTE = f"values beyond ±{PLOT_LIMIT:g} clipped"


def _plottable(ax, data, floor: float | None = None) -> np.ndarray:
    """``data`` within ``[-PLOT_LIMIT, PLOT_LIMIT]`` (``[floor, PLOT_LIMIT]`` for a log axis), NaN kept; a
    value clipped at the top gets :data:`CLIPPED_NOTE` on ``ax`` (once)."""
    data = np.asarray(data, dtype=float)
    low = -PLOT_LIMIT if floor is None else floor
    with np.errstate(invalid="ignore"):
        beyond = bool(np.any(np.abs(data) > PLOT_LIMIT))
    if beyond and not any(t.get_text() == CLIPPED_NOTE for t in ax.texts):
        ax.text(0.01, 0.97, CLIPPED_NOTE, transform=ax.transAxes, va="top", fontsize="small", color="C3")
    return np.clip(data, low, PLOT_LIMIT)


def fit_title(fig, text: str):
    """``fig.suptitle(text)``, wrapped at word boundaries into as few lines as fit the figure's width."""
    title = fig.suptitle(text)
    renderer = fig.canvas.get_renderer()
    limit = _TITLE_WIDTH * fig.bbox.width
    width = len(text)
    while width > 1 and title.get_window_extent(renderer).width > limit:
        width -= 1
        title.set_text(textwrap.fill(text, width=width, break_long_words=False))
    return title


def _run_title(r, what: str) -> str:
    return f"{what} — {r.meta['title']}, {r.meta['controller']}"


def _unit(r) -> str:
    return r.meta.get("task_unit", "m")


def _stacked(n: int):
    """A figure of ``n`` panels above each other sharing the time axis."""
    fig, axs = plt.subplots(n, 1, figsize=(7, 2.5 * n), sharex=True, constrained_layout=True, squeeze=False)
    return fig, axs[:, 0]


def _task_names(r, m: int) -> list[str]:
    return list(r.meta.get("task_labels") or [f"x{i + 1}" for i in range(m)])


def _per_axis(axs, r, curves, quantity: str, unit: str) -> None:
    """On panel ``i``, column ``i`` of each ``(data, style, label)`` curve."""
    names = _task_names(r, curves[0][0].shape[1])
    for i, ax in enumerate(axs):
        for data, style, label in curves:
            ax.plot(r.t, _plottable(ax, data[:, i]), style, label=label)
        ax.set_ylabel(f"{names[i]}{quantity} [{unit}]")
        ax.grid(True, alpha=0.3)
    axs[0].legend(loc="best")


def _finish(fig, axs, title: str) -> None:
    axs[-1].set_xlabel("time [s]")
    fit_title(fig, title)


def position_figure(r):
    """Master and slave task positions per axis (Figs 5a-8, 10a, 11)."""
    curves = [(r["x_m"], "-", "master $x_m$"), (r["x_s"], "--", "slave $x_s$")]
    fig, axs = _stacked(r["x_m"].shape[1])
    _per_axis(axs, r, curves, "", _unit(r))
    _finish(fig, axs, _run_title(r, "Position tracking"))
    return fig


def force_figure(r):
    """Force tracking (Figs 5b, 6b): per axis, the force of the operator on the master ``f_h`` and the force
    of the environment on the slave ``f_env = -f_e``, which overlap when the operator feels the environment;
    below them the transparency error ``e_f = f_h - f_env`` of every axis."""
    unit = force_unit(_unit(r))
    m = r["f_h"].shape[1]
    curves = [
        (r["f_h"], "-", "$f_h$: operator on master"),
        (environment_force(r), "--", "$f_{env} = -f_e$: environment on slave"),
    ]
    fig, axs = _stacked(m + 1)
    _per_axis(axs[:m], r, curves, " force", unit)
    e_f = transparency_error(r)
    for name, column in zip(_task_names(r, m), e_f.T, strict=False):
        axs[m].plot(r.t, _plottable(axs[m], column), label=name)
    axs[m].set_ylabel(f"$e_f = f_h - f_{{env}}$ [{unit}]")
    axs[m].grid(True, alpha=0.3)
    axs[m].legend(loc="best")
    _finish(fig, axs, _run_title(r, "Force tracking"))
    return fig


def contact_figure(r):
    """A wall's contact (MuJoCo plant): the slave's and master's positions along each axis, the contact
    force ``f_e`` of the tool on the wall, and the plate's displacement, with the intervals in contact
    shaded and the moments contact closes (solid) and opens (dotted) marked."""
    m = r["x_s"].shape[1]
    fig, axs = _stacked(m + 2)
    curves = [(r["x_m"], "-", "master $x_m$"), (r["x_s"], "--", "slave $x_s$")]
    _per_axis(axs[:m], r, curves, "", _unit(r))
    for name, column in zip(_task_names(r, m), r["f_e"].T, strict=False):
        axs[m].plot(r.t, _plottable(axs[m], column), label=f"$f_e$ {name}")
    axs[m].set_ylabel("contact force [N]")
    axs[m].legend(loc="best")
    axs[m + 1].plot(r.t, _plottable(axs[m + 1], 1e3 * r["wall_x_s"][:, 0]), color="k")
    axs[m + 1].set_ylabel("wall [mm]")
    touching = r["contact_s"][:, 0] > 0.5
    for ax in axs:
        ax.fill_between(r.t, 0, 1, where=touching, transform=ax.get_xaxis_transform(), color="0.85", step="post")
        ax.grid(True, alpha=0.3)
    for ev in contact_events(r):
        for ax in axs:
            ax.axvline(ev["time_s"], color="k", lw=0.6, ls="-" if ev["event"] == "closes" else ":")
    _finish(fig, axs, _run_title(r, "Contact with the wall (shaded: touching)"))
    return fig


def estimates_figure(r):
    """Kinematic estimates and the Lyapunov function ``V`` (32)."""
    fig, axs = _stacked(2)
    names = r.meta["theta_k_names"]
    for j, name in enumerate(names):
        axs[0].plot(r.t, _plottable(axs[0], r["theta_hat_mk"][:, j]), label=f"master $\\hat{{{name}}}$")
        axs[0].plot(r.t, _plottable(axs[0], r["theta_hat_sk"][:, j]), "--", label=f"slave $\\hat{{{name}}}$")
    axs[0].set_ylabel(f"kinematic estimate [{_unit(r)}]")
    axs[0].legend(loc="best", ncol=2)
    axs[1].semilogy(r.t, _plottable(axs[1], r["V"][:, 0], floor=LOG_FLOOR))
    axs[1].set_ylabel("V [J]")
    for ax in axs:
        ax.grid(True, alpha=0.3)
    _finish(fig, axs, _run_title(r, "Estimates"))
    return fig


def comparison_figure(results):
    """``||x_m - x_s||`` of several runs of one scenario on a log scale, with the settling threshold (the
    scenario's ``settling_threshold``, else 1 mm or 1 px) in the task unit."""
    first = results[0]
    unit = _unit(first)
    threshold = settling_threshold(unit, first.meta.get("settling_threshold"))
    fig, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
    for r in results:
        with np.errstate(over="ignore"):  # ||x_m - x_s|| of a diverged run may overflow to inf
            error = r.position_error
        ax.semilogy(r.t, _plottable(ax, error, floor=1e-12), label=r.meta["controller"])
    scale, shown = display_unit(unit)
    ax.axhline(threshold, color="k", lw=0.8, ls=":", label=f"{threshold * scale:g} {shown}")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"$||x_m - x_s||$ [{unit}]")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(loc="best")
    fit_title(fig, f"Position error — {first.meta['title']}")
    return fig
