"""``report.md``: our measured numbers beside what the paper claims.

Task-space values are shown in the run's task unit (mm for a task in metres, px in image space), forces
in N (N m/px in image space).  A run whose metrics say ``"status": "failed"`` is marked FAILED with when
and why, and no claim is judged on it; a run missing from ``metrics`` (interrupted) is listed as not run.
"""

from __future__ import annotations

from typing import TypeGuard

from .metrics import CLEARLY_LARGER, display_unit, force_tracking_claims

__all__ = ["render_report", "parameter_table"]

#: Meaning of the transparency error, as the report states it.
TRANSPARENCY_TEXT = (
    "Forces: `f_h` is the force of the operator on the master ((1), (7)), `f_e` the force of the "
    "slave on the environment ((2), (8)), so the environment applies `f_env = −f_e` to the slave. "
    "The transparency error is `e_f = f_h − f_env = f_h + f_e`, the force the operator applies "
    "minus the force the environment applies; it is zero when the operator feels the "
    "environment (docs/paper-errata.md, entry 10)."
)


def _fmt(v, unit="", scale=1.0, digits=3):
    if v is None:
        return "never"
    return f"{v * scale:.{digits}g}{unit}"


#: How the report names the engine a run's ``meta["engine"]`` records.
_ENGINE_NAMES = {"numpy": "NumPy", "numba": "compiled", "compiled": "compiled"}


def _solver(sv) -> str:
    """The integrator of a run; entries the run did not record are left out."""

    def given(fmt: str, *keys: str) -> list[str]:
        return [fmt.format(*(sv[k] for k in keys))] if all(sv.get(k) is not None for k in keys) else []

    if sv.get("timing") == "sampled":
        dt_ms = [f"dt = {sv['dt'] * 1e3:g} ms"] if sv.get("dt") is not None else []  # the run records dt in s
        parts = ["sampled"] + dt_ms + given("plants {}", "method")
        parts += given("peer acceleration: {}", "peer_acceleration")
        parts += [f"{_ENGINE_NAMES.get(sv['engine'], sv['engine'])} engine"] if sv.get("engine") else []
    else:
        parts = given("{}", "method") + given("rtol={:g} atol={:g}", "rtol", "atol")
        parts += given("q̈ᵣ: {}", "peer_acceleration") + given("{} RHS evaluations", "nfev")
    return ", ".join(parts + given("{:.1f} s", "wall_s")) or "—"


def _failed(m: dict) -> bool:
    return m.get("status") == "failed"


def _failure_text(m: dict) -> str:
    """``FAILED at t = … s: reason`` of a failed run's metrics."""
    f = m.get("failure") or {}
    when = "at an unknown time" if f.get("time_s") is None else f"at t = {f['time_s']:.4g} s"
    reason = str(f.get("reason") or "no reason recorded").replace("|", "\\|").replace("\n", " ")
    return f"**FAILED** {when}: {reason}"


def _threshold_text(m: dict) -> str:
    """``1 mm`` or ``1 px``: the run's settling threshold in its display unit."""
    scale, shown = display_unit(m.get("task_unit", "m"))
    return f"{m['settling_threshold'] * scale:g} {shown}"


def _has_force(m: dict) -> bool:
    return any(v > 0.0 for v in m["rms_operator_force"] + m["rms_environment_force"])


def _forces(values, m: dict) -> str:
    return ", ".join(f"{v:#.3g} {m.get('force_unit', 'N')}" for v in values)


def parameter_table(sc) -> list[str]:
    """Markdown rows: each true theta_d entry derived from the scenario's physical values, beside the
    value printed in the paper (only for the paper's parameterization of the built-in two-link arm)."""
    import numpy as np

    from ..interaction.forces import RaisedCosineForce
    from ..sim.build import build_sides

    printed_by_case = sc.master.robot.printed_theta_d
    if sc.parameterization != "paper" or printed_by_case is None:
        return []
    master, slave = build_sides(sc, sc.controllers[0])
    rows = [
        "| side | entry | derived from the physical values | printed in the paper | agree |",
        "|---|---|---|---|---|",
    ]
    for side in (master, slave):
        mdl = side.model
        motion = "free" if mdl.is_free else "contact"
        printed = printed_by_case.get((mdl.kind, motion))
        static = mdl.theta_d(side.p)  # f* = 0
        moving, omega = None, 0.0
        if isinstance(side.force, RaisedCosineForce):
            omega = side.force.omega
            p1 = side.p.copy()
            for axis, idx in enumerate(mdl.force_index):
                if idx >= 0:
                    p1[idx] = side.force.amplitude[axis]
            moving = mdl.theta_d(p1) - static  # coefficient of (1 - cos omega t)
        for j, name in enumerate(mdl.theta_d_names):
            if moving is not None and moving[j] != 0.0:
                ours = f"{moving[j]:.6g}·(1 − cos {omega:g}t)"
                ref = printed[j] if printed else None
                ok = isinstance(ref, tuple) and np.isclose(ref[0], moving[j])
                ref_s = f"{ref[0]:g}·{ref[1]}" if isinstance(ref, tuple) else "—"
            else:
                ours = f"{static[j]:.6g}"
                ref = printed[j] if printed and j < len(printed) else None
                ok = isinstance(ref, float) and np.isclose(ref, static[j])
                ref_s = "—" if ref is None else f"{ref:g}" if isinstance(ref, float) else f"{ref[0]:g}·{ref[1]}"
            rows.append(f"| {mdl.kind} | `{name}` | {ours} | {ref_s} | {'yes' if ok else '**no**'} |")
    return rows


def _has_result(m: dict | None) -> TypeGuard[dict]:
    """Did the run finish with metrics (not failed, not missing)?"""
    return m is not None and not _failed(m) and "rms_position_error" in m


def _no_result_text(m: dict | None) -> str:
    """What the tables say of a run without a result."""
    if m is None:
        return "not run (interrupted)"
    return _failure_text(m) if _failed(m) else "no result"


def _transparency_cell(m: dict) -> str:
    return _forces(m["rms_transparency_error"], m) if _has_force(m) else "— (no contact)"


def _run_row(key: str, m: dict) -> str:
    """One row of the per-run table."""
    if not _has_result(m):
        return f"| {key} | {_no_result_text(m)} |" + " — |" * 8
    scale, shown = display_unit(m.get("task_unit", "m"))
    lv = m["lyapunov"]
    return (
        f"| {key} | ok | {_fmt(m['rms_position_error'], ' ' + shown, scale)} "
        f"| {_fmt(m['final_position_error'], ' ' + shown, scale)} "
        f"| {_fmt(m['settling_time_s'], ' s')} (< {_threshold_text(m)}) | {_fmt(m['peak_torque_Nm'], ' N m')} "
        f"| {_transparency_cell(m)} | {_lyapunov_cells(lv)} "
        f"| {_solver(m['solver'])} |"
    )


def _lyapunov_cells(lv: dict) -> str:
    """The two Lyapunov cells of a run's row: non-increasing or not, and the largest increase [J]."""
    if lv["non_increasing"] is None:  # a controller that records no V
        return "not recorded | —"
    return f"{'yes' if lv['non_increasing'] else 'no'} | {lv['max_increase']:.2e} J"


def _controller_row(c: str, m: dict | None, scale: float, shown: str) -> str:
    """One row of a scenario's table."""
    if not _has_result(m):
        return f"| {c} | {_no_result_text(m)} |" + " — |" * 6
    rate = m["decay_rate_1_per_s"]
    return (
        f"| {c} | {_fmt(m['settling_time_s'], ' s')} "
        f"| {', '.join(_fmt(v, ' s') for v in m['settling_time_axes_s'])} "
        f"| {', '.join(f'{v * scale:+.3g} {shown}' for v in m['final_error_axes'])} "
        f"| {_fmt(m['rms_position_error'], ' ' + shown, scale)} "
        f"| {'n/a' if rate is None else f'{rate:.3g} 1/s'} | {_transparency_cell(m)} "
        f"| {_estimates_cell(m)} |"
    )


def _estimates_cell(m: dict) -> str:
    """The final kinematic estimates, master's then slave's; a dash for a controller that estimates none."""
    if not m["final_theta_hat_mk"] and not m["final_theta_hat_sk"]:
        return "— (estimates none)"
    return (
        f"{', '.join(f'{v:.4g}' for v in m['final_theta_hat_mk'])}; "
        f"{', '.join(f'{v:.4g}' for v in m['final_theta_hat_sk'])}"
    )


def _scenario_table(sc, runs: list[tuple[str, dict | None]]) -> list[str]:
    """The table of a scenario's controllers (``None``: not run) in its task unit, and the gains line."""
    done = [m for _, m in runs if _has_result(m)]
    if not done:
        return ["", "No run of this scenario has a result."]
    first = done[0]
    scale, shown = display_unit(first.get("task_unit", "m"))
    axes, thr = ", ".join(first.get("task_labels", ["x", "y"])), _threshold_text(first)
    lines = [
        "",
        f"| controller | ‖Δx‖ stays < {thr} after | {axes}: \\|Δx_i\\| stays < {thr} after "
        f"| final Δ{axes} | RMS ‖Δx‖ | decay rate of ‖Δx‖ | RMS transparency error e_f {axes} "
        "| final θ̂_k (master; slave) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    lines += [_controller_row(c, m, scale, shown) for c, m in runs]
    true_k, names = first.get("theta_k_true_m"), first.get("theta_k_names", [])
    gains = f"α = {sc.gains['alpha_m']:g} 1/s (master), {sc.gains['alpha_s']:g} 1/s (slave)"
    if true_k:
        gains += (
            f"; true θ_k ({', '.join(names)}) = {', '.join(f'{v:.4g}' for v in true_k)} (master; Remark 2: "
            "the estimates need not converge to them)."
        )
    out = lines + ["", gains if true_k else gains + "."]
    ch = getattr(sc, "channel", None)
    if ch is not None and not ch.ideal:
        out += ["", channel_text(ch)]
    out += plant_lines(sc, runs)
    return out


def plant_lines(sc, runs: list[tuple[str, dict | None]]) -> list[str]:
    """What simulated the true robots (a line for MuJoCo, or for an analytic plant with a penalty wall), and,
    with a MuJoCo wall, when contact closed and opened per run."""
    pl = getattr(sc, "plant", None)
    if pl is None or (pl.kind == "analytic" and pl.wall is None):
        return []
    step_ms = sc.timing.dt / sc.timing.substeps * 1e3
    text = f"Plant: MuJoCo ({pl.integrator}, {sc.timing.substeps} step(s) of {step_ms:g} ms per sample)"
    if pl.kind == "analytic":
        text = "Plant: analytic, the environment's k and b as a penalty wall"
    if pl.wall is not None:
        w = pl.wall
        text += (
            f"; the environment a wall normal to {sc.task_labels[w.axis]}, {w.gap * 1e3:g} mm from the tool at the "
            f"start, surface friction {w.friction:g}, "
            + ("modelled by the controllers as (8)" if w.modeled else "not modelled by the controllers")
        )
    out = ["", text + "."]
    for c, m in runs:
        if _has_result(m) and "contact_events" in m:
            ev = m["contact_events"]
            shown = ", ".join(f"{e['event']} {e['time_s']:.2f} s" for e in ev[:12]) or "no change"
            more = f" (and {len(ev) - 12} more)" if len(ev) > 12 else ""
            out.append(f"- {c}: contact {shown}{more}.")
    return out


def channel_text(ch) -> str:
    """One line on a scenario's ``[channel]`` (docs/delay.md)."""
    parts = [f"one-way delay {ch.delay_ms:g} ms master → slave, {ch.delay_ms_slave_to_master:g} ms slave → master"]
    if ch.variation_ms:
        parts.append(f"± {ch.variation_ms:g} ms sinusoidal, period {ch.variation_period_s:g} s")
    if ch.jitter_ms:
        parts.append(f"jitter 0–{ch.jitter_ms:g} ms (the newest message kept)")
    if ch.loss:
        kind = "Bernoulli" if ch.burst is None else f"Gilbert–Elliott, mean burst {ch.burst:g} packets"
        parts.append(f"loss {ch.loss:g} ({kind}; the last message held)")
    return "Channel: " + "; ".join(parts) + f"; seed {ch.seed} (docs/delay.md)."


_CLAIM_TEXT = {
    "y": "good force tracking in y with the proposed scheme, not with [6]",
    "x": "errors in x with both schemes, smaller overall with the proposed scheme",
}


def _claim_line(axis: str, v: dict, unit: str) -> str:
    nums = f"proposed {v['proposed']:#.3g} {unit}, [6] (baseline) {v['baseline']:#.3g} {unit}"
    if v["ratio"] is not None:
        nums += f", ratio {v['ratio']:#.3g}"
    if axis == "y":
        why = (
            f"the baseline's error is at least {CLEARLY_LARGER:g} times the proposed scheme's"
            if v["holds"]
            else f"the baseline's error is not at least {CLEARLY_LARGER:g} times the proposed scheme's"
        )
    else:
        why = (
            "the proposed scheme's error is the smaller one"
            if v["holds"]
            else "the proposed scheme's error is not smaller than the baseline's"
        )
    verdict = "holds" if v["holds"] else "does not hold"
    return f"- {axis}: {nums}. The paper's claim ({_CLAIM_TEXT[axis]}) **{verdict}** as measured: {why}."


def force_claim_lines(runs: dict[str, dict | None]) -> list[str]:
    """The verdict on the paper's force-tracking claims (Section 5.1.1) from the metrics of the
    ``proposed`` and ``baseline`` runs of one contact scenario (``None``: not run)."""
    lines = [
        "",
        "Force tracking, as measured: RMS over the run of the transparency error "
        "`e_f = f_h − f_env = f_h + f_e` per axis (Figs 5b, 6b; zero is perfect tracking).",
    ]
    proposed, baseline = runs.get("proposed"), runs.get("baseline")
    if not _has_result(proposed):
        return lines + [f"- The force claims cannot be checked: the proposed run: {_no_result_text(proposed)}."]
    if not _has_result(baseline):
        return lines + [f"- The force claims cannot be checked: the baseline run: {_no_result_text(baseline)}."]
    claims = force_tracking_claims(proposed, baseline)
    unit = proposed.get("force_unit", "N")
    return lines + [_claim_line(axis, claims[axis], unit) for axis in ("y", "x") if axis in claims]


def _is_contact(sc) -> bool:
    return any(sc.master.interaction.active) or any(sc.slave.interaction.active)


def _header(metrics: dict, scenarios: dict) -> list[str]:
    """Title, and a warning line when a run failed or was not run."""
    lines = ["# teleadapt reproduction of Liu, Tao, Tavakoli — Section 5", ""]
    failed = [k for k, m in metrics.items() if _failed(m)]
    expected = [f"{name}/{c}" for name, sc in scenarios.items() for c in sc.controllers]
    missing = [k for k in expected if k not in metrics]
    if failed:
        lines += [
            f"**{len(failed)} of {len(expected)} runs FAILED:** {', '.join(failed)}; they are marked in the "
            "tables and no claim is judged on them.",
            "",
        ]
    if missing:
        lines += [f"**{len(missing)} of {len(expected)} runs were not run** (interrupted): {', '.join(missing)}.", ""]
    return lines


def render_report(metrics: dict, scenarios: dict, figures: dict[str, list[str]]) -> str:
    """Markdown report from ``metrics`` (``"scenario/controller" -> summary``, with ``status`` and, for a
    failed run, ``failure``), the scenarios run (name -> Scenario; runs missing from ``metrics`` are listed
    as not run) and the figure files written per run."""
    lines = _header(metrics, scenarios)
    lines += [
        "Simulation of both closed loops, in continuous time (Section 5.1) or sampled at 1 kHz (the replica "
        "of Section 5.2); integrator, tolerances and the way q̈ᵣ is obtained are listed per run. Positions "
        "are in each task's unit (mm, or px in image space). " + TRANSPARENCY_TEXT,
        "",
        "| run | status | RMS ‖x_m−x_s‖ | final ‖x_m−x_s‖ | ‖x_m−x_s‖ stays below the threshold after | peak torque "
        "| RMS transparency error e_f per axis | V non-increasing | max ΔV | solver |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    lines += [_run_row(key, m) for key, m in metrics.items()]
    lines += ["", "## Beside the paper's claims", ""]
    for name, sc in scenarios.items():
        lines += [f"### {sc.title}", ""]
        for topic, claim in sc.claims.items():
            lines.append(f"- **Paper ({topic}):** {claim}")
        runs = [(c, metrics.get(f"{name}/{c}")) for c in sc.controllers]
        lines += _scenario_table(sc, runs)
        if _is_contact(sc) and {"proposed", "baseline"} <= set(sc.controllers):
            lines += force_claim_lines(dict(runs))
        params = parameter_table(sc)
        if params:
            lines += [
                "",
                "True dynamic parameters (the scenario's physical values put into the derived vector):",
                "",
            ] + params
        lines.append("")
    lines += ["## Figures", ""]
    for key, files in figures.items():
        lines.append(f"- {key}: " + ", ".join(f"[{f}]({f})" for f in files))
    lines += [
        "",
        "Lyapunov function: V of (32)–(34) is guaranteed non-increasing only for the proposed scheme "
        "with constant true parameters (free motion). In contact motion θ_md contains f_h1*(t)·l1 and "
        "f_h1*(t)·l2, which vary with time, so (35) does not apply; for the baseline V omits the "
        "kinematic term and is not a Lyapunov function.",
        "",
    ]
    return "\n".join(lines)
