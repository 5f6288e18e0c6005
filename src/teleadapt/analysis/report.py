"""``report.md``: our measured numbers beside what the paper claims."""

from __future__ import annotations

__all__ = ["render_report", "parameter_table"]


def _fmt(v, unit="", scale=1.0, digits=3):
    if v is None:
        return "never"
    return f"{v * scale:.{digits}g}{unit}"


def _solver(sv) -> str:
    if sv.get("timing") == "sampled":
        return (f"sampled dt = {sv['dt'] * 1e3:g} ms, plants {sv['method']}, peer acceleration: "
                f"{sv['peer_acceleration']}, {sv['wall_s']:.1f} s")
    return (f"{sv['method']} rtol={sv['rtol']:g} atol={sv['atol']:g}, q̈ᵣ: {sv['peer_acceleration']}, "
            f"{sv['nfev']} RHS evaluations, {sv['wall_s']:.1f} s")


def parameter_table(sc) -> list[str]:
    """Markdown rows: each true theta_d entry derived from the scenario's physical values, beside the
    value printed in the paper (only for the paper's parameterization of the built-in two-link arm)."""
    import numpy as np

    from ..interaction.forces import RaisedCosineForce
    from ..models.model import ROBOTS
    from ..sim.build import build_sides

    printed_by_case = ROBOTS[sc.robot].printed_theta_d
    if sc.parameterization != "paper" or printed_by_case is None:
        return []
    master, slave = build_sides(sc, sc.controllers[0])
    rows = ["| side | entry | derived from the physical values | printed in the paper | agree |", "|---|---|---|---|---|"]
    for side in (master, slave):
        mdl = side.model
        motion = "free" if mdl.symbolic.interaction.is_free else "contact"
        printed = printed_by_case.get((mdl.kind, motion))
        static = mdl.theta_d(side.p)  # f* = 0
        moving = None
        if isinstance(side.force, RaisedCosineForce):
            p1 = side.p.copy()
            for axis, idx in enumerate(mdl.force_index):
                if idx >= 0:
                    p1[idx] = side.force.amplitude[axis]
            moving = mdl.theta_d(p1) - static  # coefficient of (1 - cos omega t)
        for j, name in enumerate(mdl.theta_d_names):
            if moving is not None and moving[j] != 0.0:
                ours = f"{moving[j]:.6g}·(1 − cos {side.force.omega:g}t)"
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


def render_report(metrics: dict, scenarios: dict, figures: dict[str, list[str]]) -> str:
    """Markdown report from ``metrics`` (``"scenario/controller" -> summary``), the scenarios run
    (name -> Scenario) and the figure files written per run."""
    lines = ["# teleadapt reproduction of Liu, Tao, Tavakoli — Section 5", ""]
    lines += [
        "Simulation of both closed loops, in continuous time (Section 5.1) or sampled at 1 kHz (the replica "
        "of Section 5.2); integrator, tolerances and the way q̈ᵣ is obtained are listed per run. Sign convention: `f_h` is the force of the operator on the master "
        "(7), `f_e` the force of the slave on the environment (8); the force error is `f_h − f_e`.", "",
        "| run | RMS ‖x_m−x_s‖ | final ‖x_m−x_s‖ | stays < 1 mm after | peak torque | RMS force error x, y "
        "| V non-increasing | max ΔV | solver |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key, m in metrics.items():
        fe = m["rms_force_error_N"]
        lv = m["lyapunov"]
        sv = m["solver"]
        lines.append(
            f"| {key} | {_fmt(m['rms_position_error_m'], ' mm', 1e3)} | {_fmt(m['final_position_error_m'], ' mm', 1e3)} "
            f"| {_fmt(m['settling_time_1mm_s'], ' s')} | {_fmt(m['peak_torque_Nm'], ' N m')} "
            f"| {fe[0]:.3g} N, {fe[1]:.3g} N | {'yes' if lv['non_increasing'] else 'no'} | {lv['max_increase']:.2e} J "
            f"| {_solver(sv)} |")
    lines += ["", "## Beside the paper's claims", ""]
    for name, sc in scenarios.items():
        lines += [f"### {sc.title}", ""]
        for topic, claim in sc.claims.items():
            lines.append(f"- **Paper ({topic}):** {claim}")
        runs = [(c, metrics[f"{name}/{c}"]) for c in sc.controllers if f"{name}/{c}" in metrics]
        if runs:
            unit, labels = runs[0][1].get("task_unit", "m"), runs[0][1].get("task_labels", ["x", "y"])
            scale, shown = (1e3, "mm") if unit == "m" else (1.0, unit)
            axes = ", ".join(labels)
            lines += ["", f"| controller | ‖Δx‖ < 1 {shown} after | {axes}: \\|Δx_i\\| < 1 {shown} after | final Δ{axes} "
                          f"| RMS ‖Δx‖ | decay rate of ‖Δx‖ | RMS force error {axes} | final θ̂_k (master; slave) |",
                      "|---|---|---|---|---|---|---|---|"]
            for c, m in runs:
                rate = m["decay_rate_1_per_s"]
                lines.append(
                    f"| {c} | {_fmt(m['settling_time_1mm_s'], ' s')} "
                    f"| {', '.join(_fmt(v, ' s') for v in m['settling_time_axes_1mm_s'])} "
                    f"| {', '.join(f'{v * scale:+.3g} {shown}' for v in m['final_error_axes_m'])} "
                    f"| {_fmt(m['rms_position_error_m'], ' ' + shown, scale)} "
                    f"| {'n/a' if rate is None else f'{rate:.3g} 1/s'} "
                    f"| {', '.join(f'{v:.3g} N' for v in m['rms_force_error_N'])} "
                    f"| {', '.join('%.4g' % v for v in m['final_theta_hat_mk'])}; "
                    f"{', '.join('%.4g' % v for v in m['final_theta_hat_sk'])} |")
            true_k = runs[0][1].get("theta_k_true_m")
            names = runs[0][1].get("theta_k_names", [])
            lines += ["", f"α = {sc.gains['alpha_m']:g} 1/s (master), {sc.gains['alpha_s']:g} 1/s (slave)"
                      + (f"; true θ_k ({', '.join(names)}) = {', '.join('%.4g' % v for v in true_k)} (master; Remark 2: "
                         "the estimates need not converge to them)." if true_k else ".")]
        table = parameter_table(sc)
        if table:
            lines += ["", "True dynamic parameters (the scenario's physical values put into the derived vector):",
                      ""] + table
        lines.append("")
    lines += ["## Figures", ""]
    for key, files in figures.items():
        lines.append(f"- {key}: " + ", ".join(f"[{f}]({f})" for f in files))
    lines += ["", "Lyapunov function: V of (32)–(34) is guaranteed non-increasing only for the proposed scheme "
              "with constant true parameters (free motion). In contact motion θ_md contains f_h1*(t)·l1 and "
              "f_h1*(t)·l2, which vary with time, so (35) does not apply; for the baseline V omits the "
              "kinematic term and is not a Lyapunov function.", ""]
    return "\n".join(lines)
