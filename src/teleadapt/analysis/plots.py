"""Figures in the spirit of Figs 5-8: position tracking, force tracking, kinematic estimates, V.

Each function takes results and returns a :class:`matplotlib.figure.Figure`; saving is the caller's.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["position_figure", "force_figure", "estimates_figure", "comparison_figure"]

def _axis_figure(r, signals, labels, quantity, unit, title):
    """One panel per task axis (labels and unit from the robot's description)."""
    m = r[signals[0]].shape[1]
    names = r.meta.get("task_labels") or [f"x{i + 1}" for i in range(m)]
    fig, axs = plt.subplots(m, 1, figsize=(7, 2.5 * m), sharex=True, constrained_layout=True, squeeze=False)
    axs = axs[:, 0]
    for i, ax in enumerate(axs):
        for style, key, label in zip(("-", "--"), signals, labels):
            ax.plot(r.t, r[key][:, i], style, label=label)
        ax.set_ylabel(f"{names[i]}{quantity} [{unit}]")
        ax.grid(True, alpha=0.3)
    axs[0].legend(loc="best")
    axs[-1].set_xlabel("time [s]")
    fig.suptitle(f"{title} — {r.meta['title']}, {r.meta['controller']}")
    return fig


def position_figure(r):
    """Master and slave task positions per axis (Figs 5a-8, 10a, 11)."""
    return _axis_figure(r, ("x_m", "x_s"), ("master $x_m$", "slave $x_s$"), "", r.meta.get("task_unit", "m"),
                        "Position tracking")


def force_figure(r):
    """Operator force on the master ``f_h`` and slave force on the environment ``f_e`` (Figs 5b, 6b)."""
    return _axis_figure(r, ("f_h", "f_e"), ("$f_h$ (operator on master)", "$f_e$ (slave on environment)"),
                            " force", "N", "Force tracking")


def estimates_figure(r):
    """Kinematic estimates and the Lyapunov function ``V`` (32)."""
    fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True, constrained_layout=True)
    names = r.meta["theta_k_names"]
    for j, name in enumerate(names):
        axs[0].plot(r.t, r["theta_hat_mk"][:, j], label=f"master $\\hat{{{name}}}$")
        axs[0].plot(r.t, r["theta_hat_sk"][:, j], "--", label=f"slave $\\hat{{{name}}}$")
    axs[0].set_ylabel(f"kinematic estimate [{r.meta.get('task_unit', 'm')}]")
    axs[0].legend(loc="best", ncol=2)
    axs[1].semilogy(r.t, np.maximum(r["V"][:, 0], 1e-300))
    axs[1].set_ylabel("V [J]")
    axs[-1].set_xlabel("time [s]")
    for ax in axs:
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"Estimates — {r.meta['title']}, {r.meta['controller']}")
    return fig


def comparison_figure(results):
    """``||x_m - x_s||`` of several runs of one scenario on a log scale, with the 1 mm line."""
    fig, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
    for r in results:
        ax.semilogy(r.t, np.maximum(r.position_error, 1e-12), label=r.meta["controller"])
    ax.axhline(1e-3, color="k", lw=0.8, ls=":", label="1 mm")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"$||x_m - x_s||$ [{results[0].meta.get('task_unit', 'm')}]")
    ax.grid(True, alpha=0.3, which="both")
    ax.legend(loc="best")
    ax.set_title(f"Position error — {results[0].meta['title']}")
    return fig
