"""The delay study (issue 13): ``teleadapt reproduce --scenario delay_study``.

Free motion (``delay_free_motion``, 40 s) and contact motion (``contact_motion`` as its 1 kHz sampled
counterpart, 60 s; once as it is, once with Remark 1's projection of the kinematic estimates onto
:data:`THETA_K_BOX`, once with a constant operator force :data:`CONSTANT_FORCE_N`) over a channel with
one-way delay 0, 10, 20, 50, 100, 200 and 500 ms (both directions), 0-50 ms jitter with 5 % Bernoulli loss,
and a time-varying delay (100 ms +- 50 ms, period 2 s), under the paper's law (``proposed``), the
dynamics-only ``baseline`` and ``delay_robust``, on the compiled engine, each under both readings of the
peer's acceleration in ``qdd_r`` (:data:`READINGS`: a filtered difference of the late velocity, or the term
left out; ``--peer-acceleration`` chooses).  Where the paper's law stops converging depends on the reading
(docs/delay.md), so every run, table row, verdict and figure line names its reading.
Per run: final, RMS and largest task error, settling time (below the scenario's threshold and staying), peak
torque, the RMS force transparency error in contact, the largest age of a message stepped with, and, for a
run that diverges, when (the engines stop with "the state became non-finite").

A diverged run is a measurement here, not an error: the command exits 0 once every run has run (2 on bad
input, 130 when interrupted, as ``reproduce``).  The folder holds ``delay_study.json`` (every number),
``report.md`` (the tables and a plain statement of where the paper's law stops converging under each
reading, as measured), ``delay_study_error.png`` (final error against delay) and ``delay_study_200ms.png``
(the error against time at 200 ms).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys

import numpy as np

from .scenarios.schema import ChannelSpec

__all__ = [
    "CASES",
    "CONSTANT_FORCE_N",
    "CONTROLLERS",
    "DELAYS_MS",
    "MOTIONS",
    "NAME",
    "READINGS",
    "READING_LABELS",
    "THETA_K_BOX",
    "run_key",
    "run_study",
    "run_case",
    "study_scenarios",
    "verdict",
    "with_peer_acceleration",
]

#: The name ``reproduce --scenario`` knows the study by.
NAME = "delay_study"
#: One-way delays [ms] of the constant-delay cases.
DELAYS_MS = (0.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0)
#: Every case: label -> channel.
CASES: dict[str, ChannelSpec] = {
    **{f"{d:g} ms": ChannelSpec(delay_ms=d, delay_ms_slave_to_master=d) for d in DELAYS_MS},
    "0-50 ms jitter, 5 % loss": ChannelSpec(jitter_ms=50.0, loss=0.05, seed=1),
    "100 +- 50 ms, period 2 s": ChannelSpec(
        delay_ms=100.0, delay_ms_slave_to_master=100.0, variation_ms=50.0, variation_period_s=2.0
    ),
}
#: Box of Remark 1's projection of both sides' kinematic estimates [m] in the "contact, projected" case
#: (true link lengths 0.5 m, initial estimates 1.0 m).
THETA_K_BOX = (0.25, 1.25)
#: The operator's force of the "contact, constant force" case [N]: constant, so that the paper's
#: parameterisation of contact (f_h1* l_1, f_h1* l_2 in theta_md) is exact and docs/delay.md's
#: Lyapunov-Krasovskii argument covers the run (the scenario's own f_h* = 25 (1 - cos 0.1 t) N is not constant).
CONSTANT_FORCE_N = (10.0, 0.0)
#: Motion -> (built-in scenario, duration [s] (None: the scenario's), project the kinematic estimates,
#: constant operator force [N] replacing the scenario's (None: the scenario's)).
MOTIONS = {
    "free": ("delay_free_motion", 40.0, False, None),
    "contact": ("contact_motion", None, False, None),
    "contact, projected": ("contact_motion", None, True, None),
    "contact, constant force": ("contact_motion", None, False, CONSTANT_FORCE_N),
}
#: The controllers compared (``--controllers`` chooses others).
CONTROLLERS = ("proposed", "baseline", "delay_robust")
#: The readings of the peer's task acceleration ``xdd_peer`` in ``qdd_r`` (docs/architecture.md, "How q̈ᵣ is
#: obtained") every case runs under (``--peer-acceleration`` chooses): ``"filtered"``, a filtered difference of
#: the late velocity (20 Hz; the delay scenarios' default), and ``"zero"``, the term ``M_hat J_hat^-1
#: xdd_peer`` left out (the rehabilitation replica's reading).  ``"exact"`` has no sampled-time form.
READINGS = ("filtered", "zero")
#: How the report and the figures name a reading.
READING_LABELS = {"filtered": "ẍ_peer filtered", "zero": "ẍ_peer zero"}
#: The case whose time plots are drawn.
TIME_PLOT_CASE = "200 ms"


def study_scenarios(duration: float | None = None) -> dict[str, object]:
    """Motion -> its sampled scenario (``duration`` [s] overrides the study's)."""
    from .fast.engine import as_sampled
    from .interaction.forces import ConstantForce
    from .scenarios.catalog import builtin_path
    from .scenarios.schema import load_scenario, with_duration
    from .sim.build import resolve_scenario

    out = {}
    for motion, (name, T, project, force) in MOTIONS.items():
        sc = as_sampled(load_scenario(builtin_path(name)))
        T = duration if duration is not None else T
        if T is not None:
            sc = with_duration(sc, T, field="--duration")
        if project:
            bounds = dict(sc.protection.bounds)
            for tag in ("mk", "sk"):
                bounds[tag] = tuple(THETA_K_BOX for _ in sc.master.robot.kinematic)
            protection = dataclasses.replace(sc.protection, bounds=bounds)
            sc = dataclasses.replace(sc, protection=protection, title=f"{sc.title}, theta_hat_k in {THETA_K_BOX} m")
        if force is not None:
            it = dataclasses.replace(sc.master.interaction, force=ConstantForce(tuple(force)))
            master = dataclasses.replace(sc.master, interaction=it)
            sc = dataclasses.replace(sc, master=master, title=f"{sc.title}, f_h* = {list(force)} N constant")
        out[motion] = resolve_scenario(sc)
    return out


def with_peer_acceleration(sc, reading: str):
    """``sc`` with ``qdd_r``'s peer acceleration read as ``reading`` (one of :data:`READINGS`)."""
    if reading not in READINGS:
        raise ValueError(f"peer_acceleration: unknown reading {reading!r}; choose from {', '.join(READINGS)}")
    return dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, peer_acceleration=reading))


def run_key(motion: str, case: str, controller: str, reading: str) -> str:
    """The key of one run in ``delay_study.json``'s ``runs``: ``motion/case/controller/reading``."""
    return f"{motion}/{case}/{controller}/{reading}"


def run_case(sc, controller: str, channel: ChannelSpec):
    """One run on the compiled engine: ``(metrics dict, Result or None)``; a divergence is a result.  The
    dict names the run's reading of the peer acceleration (``peer_acceleration``)."""
    from .analysis.metrics import (
        peak_torque,
        rms_per_axis,
        rms_position_error,
        settling_threshold,
        settling_time,
        transparency_error,
    )
    from .fast.engine import simulate_compiled
    from .sim.closed_loop import SimulationError

    sc = dataclasses.replace(sc, channel=channel)
    entry: dict = {"status": "ok"}
    try:
        r = simulate_compiled(sc, controller)
    except SimulationError as exc:
        r = exc.result
        entry = {"status": "diverged", "time_s": exc.time, "reason": str(exc)}
    entry["peer_acceleration"] = sc.simulation.peer_acceleration
    if r is None or r.t.size == 0:
        return entry, None
    threshold = settling_threshold(sc.task_unit, sc.settling_threshold)
    peak = peak_torque(r)
    entry["peak_torque_Nm"] = peak if math.isfinite(peak) else None  # a diverged run's last torques may be inf
    entry["max_received_age_s"] = float(max(np.max(r["received_age_m"]), np.max(r["received_age_s"])))
    if entry["status"] == "ok":
        entry["final_position_error"] = float(r.position_error[-1])
        entry["rms_position_error"] = rms_position_error(r)
        entry["max_position_error"] = float(np.max(r.position_error))
        entry["settling_time_s"] = settling_time(r, threshold)
        if any(sc.slave.interaction.active):
            entry["rms_transparency_error"] = rms_per_axis(transparency_error(r))
        entry["final_theta_hat_mk"] = [float(v) for v in r["theta_hat_mk"][-1]]
    return entry, r


def _fmt(v, scale=1.0, digits=3) -> str:
    if v is None:
        return "—"
    if isinstance(v, float) and not math.isfinite(v):
        return "nan"
    return f"{v * scale:#.{digits}g}"


#: What each reading is, in the report (``{hz}``: the scenarios' acceleration cut-offs).
_READING_TEXT = {
    "filtered": "a filtered difference ({hz} Hz) of the late peer velocity, fed forward through `M̂ Ĵ⁻¹`",
    "zero": "the term `M̂ Ĵ⁻¹ ẍ_peer` left out",
}
#: The line style of a reading in the figures.
_READING_STYLE = {"filtered": "-", "zero": "--"}


def _cell(e: dict, contact: bool) -> str:
    if e["status"] != "ok":
        return f"diverged at {e['time_s']:.3g} s (peak τ before: {_fmt(e.get('peak_torque_Nm'))} N m)"
    settle = "never" if e["settling_time_s"] is None else f"{e['settling_time_s']:.3g} s"
    parts = [
        f"final {_fmt(e['final_position_error'], 1e3)} mm",
        f"RMS {_fmt(e['rms_position_error'], 1e3)} mm",
        f"largest {_fmt(e.get('max_position_error'), 1e3)} mm",
        f"settles {settle}",
        f"peak τ {_fmt(e['peak_torque_Nm'])} N m",
    ]
    if contact and "rms_transparency_error" in e:
        parts.append("e_f RMS " + "/".join(_fmt(v) for v in e["rms_transparency_error"]) + " N")
    return "; ".join(parts)


def verdict(results: dict, motion: str, controller: str = "proposed", reading: str = "filtered") -> str:
    """A plain sentence: at which constant delays ``controller``, with the peer acceleration read as
    ``reading``, converged (settled and stayed), at which it settled not or diverged."""
    conv, bad = [], []
    for d in DELAYS_MS:
        e = results.get(run_key(motion, f"{d:g} ms", controller, reading))
        if e is None:
            continue
        if e["status"] == "ok" and e["settling_time_s"] is not None:
            conv.append(f"{d:g}")
        elif e["status"] == "ok":
            bad.append(f"{d:g} ms (bounded, not settled: final {_fmt(e['final_position_error'], 1e3)} mm)")
        else:
            bad.append(f"{d:g} ms (diverged at {e['time_s']:.3g} s)")
    who = f"{controller}, {READING_LABELS[reading]}, {motion} motion"
    if not conv and not bad:
        return f"- {who}: not run."
    good = f"settles below the threshold and stays there at {', '.join(conv)} ms" if conv else "settles at no delay"
    return f"- **{who}**: {good}; " + (f"does not at {', '.join(bad)}." if bad else "that is every one-way delay run.")


def _columns(controllers, readings) -> list[tuple[str, str]]:
    """(controller, reading) pairs, a controller's readings side by side."""
    return [(c, a) for c in controllers for a in readings]


def render(results: dict, controllers, scenarios: dict, figures: list[str], readings=READINGS) -> str:
    columns = _columns(controllers, readings)
    agree = "delay_robust" in controllers and len(readings) > 1
    hz = "/".join(f"{f:g}" for f in sorted({sc.timing.acceleration_cutoff_hz for sc in scenarios.values()}))
    lines = [
        "# Delay study (issue 13)",
        "",
        "Each run on the compiled engine at 1 kHz; the channel is `teleadapt.sim.channel.NetworkChannel` "
        "(docs/delay.md). Task error `‖x_m − x_s‖`; settling: below the threshold (1 mm) and staying there; "
        "e_f: RMS force transparency error `f_h + f_e` per axis. Delays are one-way, both directions.",
        "",
        "Every case runs under each reading of the peer's acceleration `ẍ_peer` in `q̈ᵣ` named here: "
        + "; ".join(f"`{READING_LABELS[a]}`: {_READING_TEXT[a].format(hz=hz)}" for a in readings)
        + "."
        + (" `delay_robust` feeds no peer acceleration forward: its readings agree." if agree else ""),
        "",
        "## Where the paper's law stops converging (as measured)",
        "",
    ]
    for motion in MOTIONS:
        for c, a in columns:
            lines.append(verdict(results, motion, c, a))
    for motion, sc in scenarios.items():
        lines += ["", f"## {motion.capitalize()} motion — {sc.title}, {sc.duration:g} s", ""]
        lines.append("| channel | " + " | ".join(f"{c}, {READING_LABELS[a]}" for c, a in columns) + " |")
        lines.append("|---|" + "---|" * len(columns))
        for case in CASES:
            cells = []
            for c, a in columns:
                e = results.get(run_key(motion, case, c, a))
                cells.append("not run" if e is None else _cell(e, motion.startswith("contact")))
            lines.append(f"| {case} | " + " | ".join(cells) + " |")
    lines += ["", "## Figures", ""] + [f"![{f}]({f})" for f in figures]
    return "\n".join(lines) + "\n"


def error_figure(results: dict, controllers, readings=READINGS):
    import matplotlib.pyplot as plt

    from .analysis.plots import fit_title

    fig, axs = plt.subplots(1, len(MOTIONS), figsize=(17, 3.8), constrained_layout=True, squeeze=False)
    x = np.arange(len(DELAYS_MS))
    colors = {c: f"C{i}" for i, c in enumerate(controllers)}
    for ax, motion in zip(axs[0], MOTIONS, strict=True):
        for c, a in _columns(controllers, readings):
            ok, div = [], []
            for i, d in enumerate(DELAYS_MS):
                e = results.get(run_key(motion, f"{d:g} ms", c, a))
                if e is None:
                    continue
                if e["status"] == "ok":
                    ok.append((i, max(e["final_position_error"], 1e-12)))
                else:
                    div.append(i)
            label = f"{c}, {READING_LABELS[a]}"
            if ok:
                ax.semilogy(
                    [p[0] for p in ok], [p[1] for p in ok], "o" + _READING_STYLE[a], color=colors[c], label=label
                )
            if div:  # the readings' markers side by side, not on top of each other
                shift = 0.15 * (readings.index(a) - (len(readings) - 1) / 2)
                marker = "x" if a == "filtered" else "+"
                ax.semilogy(
                    [i + shift for i in div],
                    [1.0] * len(div),
                    marker,
                    ms=10,
                    mew=2,
                    color=colors[c],
                    label=f"{label}: diverged",
                )
        ax.axhline(1e-3, color="k", lw=0.8, ls=":", label="1 mm")
        ax.set_xticks(x, [f"{d:g}" for d in DELAYS_MS])
        ax.set_xlabel("one-way delay [ms]")
        ax.set_ylabel("final $||x_m - x_s||$ [m]")
        ax.set_title(f"{motion} motion")
        ax.grid(True, alpha=0.3, which="both")
    axs[0][0].legend(loc="best", fontsize=8)
    fit_title(
        fig,
        "Final task error against one-way delay (x, + at 1 m: the run diverged; solid: ẍ_peer filtered, dashed: zero)",
    )
    return fig


def time_figure(runs: dict, controllers, readings=READINGS):
    import matplotlib.pyplot as plt

    from .analysis.plots import fit_title

    fig, axs = plt.subplots(1, len(MOTIONS), figsize=(17, 3.8), constrained_layout=True, squeeze=False)
    colors = {c: f"C{i}" for i, c in enumerate(controllers)}
    for ax, motion in zip(axs[0], MOTIONS, strict=True):
        for c, a in _columns(controllers, readings):
            r = runs.get((motion, c, a))
            if r is not None:
                error = np.maximum(r.position_error, 1e-12)
                ax.semilogy(r.t, error, _READING_STYLE[a], color=colors[c], label=f"{c}, {READING_LABELS[a]}")
        ax.axhline(1e-3, color="k", lw=0.8, ls=":", label="1 mm")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("$||x_m - x_s||$ [m]")
        ax.set_title(f"{motion} motion")
        ax.grid(True, alpha=0.3, which="both")
    axs[0][0].legend(loc="best", fontsize=8)
    fit_title(fig, f"Task error at {TIME_PLOT_CASE} one-way delay (solid: ẍ_peer filtered, dashed: zero)")
    return fig


def run_study(
    folder, scenarios: dict, controllers: tuple[str, ...], quiet: bool = False, readings: tuple[str, ...] = READINGS
) -> int:
    """Run every case into ``folder`` (a :class:`teleadapt.reproduce.ResultsFolder`, opened and locked by the
    caller) for the ``scenarios`` of :func:`study_scenarios`, under each of ``readings`` (of
    :data:`READINGS`); 0 when every run ran, 130 when interrupted."""
    from tqdm import tqdm

    results: dict[str, dict] = {}
    time_runs: dict = {}
    figures = ["delay_study_error.png", "delay_study_200ms.png"]

    def publish(status: str) -> None:
        doc = {
            "study": NAME,
            "controllers": list(controllers),
            "peer_acceleration": list(readings),
            "cases": {k: dataclasses.asdict(v) for k, v in CASES.items()},
            "durations_s": {m: sc.duration for m, sc in scenarios.items()},
            "theta_k_box_m": list(THETA_K_BOX),
            "runs": results,
        }
        folder.write_text("delay_study.json", json.dumps(doc, indent=2))
        folder.write_text("report.md", render(results, controllers, scenarios, figures, readings))
        folder.set_status(status)

    variants = {(m, a): with_peer_acceleration(sc, a) for m, sc in scenarios.items() for a in readings}
    work = [(m, case, c, a) for m in scenarios for case in CASES for c, a in _columns(controllers, readings)]
    try:
        for motion, case, c, a in tqdm(work, desc=NAME, unit="run", disable=quiet):
            entry, r = run_case(variants[(motion, a)], c, CASES[case])
            results[run_key(motion, case, c, a)] = entry
            if case == TIME_PLOT_CASE and r is not None:
                time_runs[(motion, c, a)] = r
            publish("running")
    except KeyboardInterrupt:
        publish("interrupted")
        folder.remove_partials()
        print(f"\nteleadapt: interrupted; {len(results)} of {len(work)} runs are kept", file=sys.stderr)
        return 130
    folder.save_figure(figures[0], error_figure(results, controllers, readings))
    folder.save_figure(figures[1], time_figure(time_runs, controllers, readings))
    publish("complete")
    diverged = [k for k, e in results.items() if e["status"] != "ok"]
    if not quiet:
        print(
            f"teleadapt: wrote the delay study ({len(work)} runs, {len(diverged)} diverged) to {folder.path}",
            file=sys.stderr,
        )
    return 0
