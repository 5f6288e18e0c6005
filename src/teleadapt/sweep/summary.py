"""The summary of a finished sweep: ``summary.md`` (also printed) and ``summary.png``.

Per controller: the fraction of runs that *settled* (``||x_m - x_s||`` stayed below the settling
threshold, 1 mm or 1 px, before the end of the run: ``settling_time_s`` is defined), the fraction that
diverged, and the median and 5-95 % range of the settling time [s] (over the settled runs) and of the
RMS position error (over the runs that did not diverge).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["controller_stats", "summary_figure", "summary_text", "write_summary"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _columns(table) -> dict[str, np.ndarray]:
    return {name: np.asarray(table.column(name).to_pylist()) for name in table.column_names}


def controller_stats(table) -> dict[str, dict[str, float]]:
    """Per controller (in table order): runs, settled and diverged fractions, and the median, 5 % and
    95 % points of settling time [s] and RMS position error (NaN where no run qualifies)."""
    cols = _columns(table)
    out = {}
    for ctrl in dict.fromkeys(cols["controller"].tolist()):
        sel = cols["controller"] == ctrl
        settle = cols["settling_time_s"][sel].astype(float)
        rms = cols["rms_position_error"][sel].astype(float)
        diverged = cols["diverged"][sel].astype(float) > 0.5
        stats = {
            "runs": int(sel.sum()),
            "settled": float(np.mean(np.isfinite(settle))),
            "diverged": float(np.mean(diverged)),
        }
        for key, values in (("settling_time_s", settle[np.isfinite(settle)]), ("rms_position_error", rms[~diverged])):
            values = values[np.isfinite(values)]
            q = np.percentile(values, [50, 5, 95]) if values.size else [np.nan] * 3
            stats.update({f"{key}_median": float(q[0]), f"{key}_p5": float(q[1]), f"{key}_p95": float(q[2])})
        out[str(ctrl)] = stats
    return out


def _range(stats: dict, key: str, unit: str) -> str:
    if not np.isfinite(stats[f"{key}_median"]):
        return "none"
    median, p5, p95 = (stats[f"{key}_{q}"] for q in ("median", "p5", "p95"))
    return f"median {median:.4g} {unit}, 5-95 % {p5:.4g} to {p95:.4g} {unit}"


def summary_text(table, info: dict) -> str:
    """A short Markdown summary.  ``info``: ``scenario``, ``n_runs``, ``runs``, ``seed``, ``vary`` (a list
    of ``[name, spec]``), ``duration`` [s] (None: the scenario's), ``task_unit``, ``threshold``."""
    unit = info.get("task_unit", "m")
    duration = "as in the scenario" if info.get("duration") is None else f"{info['duration']:g} s"
    lines = [
        f"# Sweep of {info['scenario']}",
        "",
        f"{info['n_runs']} runs ({info['runs']} per grid point, seed {info['seed']}), duration {duration}; varied:",
        "",
    ]
    lines += [f"- `{name}` = `{spec}`" for name, spec in info["vary"]]
    lines += [
        "",
        f"Settled: the master-slave error stays below {info.get('threshold', 1e-3):g} {unit} before the "
        "end of the run.",
        "",
    ]
    for ctrl, s in controller_stats(table).items():
        lines += [
            f"## {ctrl}",
            "",
            f"- settled {100 * s['settled']:.1f} %, diverged {100 * s['diverged']:.1f} % of {s['runs']} runs",
            f"- settling time: {_range(s, 'settling_time_s', 's')}",
            f"- RMS position error: {_range(s, 'rms_position_error', unit)}",
            "",
        ]
    return "\n".join(lines)


def summary_figure(table, info: dict):
    """Histograms of settling time and RMS position error per controller, and the settled / not settled /
    diverged fractions."""
    plt = _pyplot()
    cols = _columns(table)
    unit = info.get("task_unit", "m")
    ctrls = list(dict.fromkeys(cols["controller"].tolist()))
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2))
    for ax, key, label in (
        (axes[0], "settling_time_s", "settling time [s]"),
        (axes[1], "rms_position_error", f"RMS position error [{unit}]"),
    ):
        data = {c: cols[key][cols["controller"] == c].astype(float) for c in ctrls}
        data = {c: v[np.isfinite(v)] for c, v in data.items()}
        pooled = np.concatenate(list(data.values())) if data else np.array([])
        if pooled.size:
            lo, hi = float(pooled.min()), float(pooled.max())
            log = key == "rms_position_error" and lo > 0 and hi / lo > 100
            bins = np.geomspace(lo, hi, 31) if log else np.linspace(lo, hi if hi > lo else lo + 1.0, 31)
            for c, v in data.items():
                if v.size:
                    ax.hist(v, bins=bins, histtype="step", linewidth=1.5, label=f"{c} ({v.size})")
            if log:
                ax.set_xscale("log")
            ax.legend(fontsize=8)
        else:
            ax.text(0.5, 0.5, "no run qualifies", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
    stats = controller_stats(table)
    x = np.arange(len(ctrls))
    settled = np.array([stats[c]["settled"] for c in ctrls])
    diverged = np.array([stats[c]["diverged"] for c in ctrls])
    axes[2].bar(x, settled, label="settled", color="tab:green")
    axes[2].bar(x, 1 - settled - diverged, bottom=settled, label="not settled", color="tab:orange")
    axes[2].bar(x, diverged, bottom=1 - diverged, label="diverged", color="tab:red")
    axes[2].set_xticks(x, ctrls)
    axes[2].set_ylim(0, 1)
    axes[2].set_ylabel("fraction of runs")
    axes[2].legend(fontsize=8)
    fig.suptitle(f"Sweep of {info['scenario']}: {info['n_runs']} runs")
    fig.tight_layout()
    return fig


def write_summary(root: str | Path, table, info: dict) -> str:
    """Write ``summary.md`` and ``summary.png`` in ``root`` (atomically) and return the text."""
    plt = _pyplot()
    root = Path(root)
    text = summary_text(table, info)
    tmp = root / ".summary.md.partial"
    tmp.write_text(text + "\n", encoding="utf-8")
    os.replace(tmp, root / "summary.md")
    fig = summary_figure(table, info)
    tmp = root / ".summary.png.partial"
    fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    os.replace(tmp, root / "summary.png")
    return text
