"""``report.md``: our measured numbers beside what the paper claims."""

from __future__ import annotations

__all__ = ["render_report"]


def _fmt(v, unit="", scale=1.0, digits=3):
    if v is None:
        return "never"
    return f"{v * scale:.{digits}g}{unit}"


def _settle(metrics, scen, ctrl):
    m = metrics.get(f"{scen}/{ctrl}")
    return None if m is None else m["settling_time_1mm_s"]


def _ratio(a, b):
    return "n/a" if (a is None or b is None or a == 0) else f"{b / a:.3g}"


def render_report(metrics: dict, scenarios: dict, figures: dict[str, list[str]]) -> str:
    """Markdown report from ``metrics`` (``"scenario/controller" -> summary``), the scenarios run
    (name -> Scenario) and the figure files written per run."""
    lines = ["# teleadapt reproduction of Liu, Tao, Tavakoli — Section 5.1", ""]
    lines += [
        "Continuous-time simulation of both closed loops; integrator, tolerances and the way q̈ᵣ is "
        "obtained are listed per run. Sign convention: `f_h` is the force of the operator on the master "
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
            f"| {sv['method']} rtol={sv['rtol']:g} atol={sv['atol']:g}, q̈ᵣ: {sv['peer_acceleration']}, "
            f"{sv['nfev']} RHS evaluations, {sv['wall_s']:.1f} s |")
    lines += ["", "## Beside the paper's claims", ""]
    for name, sc in scenarios.items():
        lines += [f"### {sc.title}", ""]
        for topic, claim in sc.claims.items():
            lines.append(f"- **Paper ({topic}):** {claim}")
        p, b = metrics.get(f"{name}/proposed"), metrics.get(f"{name}/baseline")
        if p and b:
            lines.append(
                f"- **Measured:** ‖x_m−x_s‖ stays below 1 mm after {_fmt(_settle(metrics, name, 'proposed'), ' s')} "
                f"(proposed) vs {_fmt(_settle(metrics, name, 'baseline'), ' s')} (baseline [6]); RMS position error "
                f"{_fmt(p['rms_position_error_m'], ' mm', 1e3)} vs {_fmt(b['rms_position_error_m'], ' mm', 1e3)} "
                f"(baseline/proposed = {_ratio(p['rms_position_error_m'], b['rms_position_error_m'])}).")
            pr, br = p["decay_rate_1_per_s"], b["decay_rate_1_per_s"]
            if pr is not None and br is not None:
                lines.append(
                    f"- **Measured decay rate of ‖x_m−x_s‖ (second half of the run):** {pr:.3g} 1/s (proposed) vs "
                    f"{br:.3g} 1/s (baseline); α = {sc.gains['alpha']:g} 1/s.")
            pf, bf = p["rms_force_error_N"], b["rms_force_error_N"]
            if max(pf + bf) > 0:
                lines.append(
                    f"- **Measured force error (RMS, f_h − f_e):** x {pf[0]:.3g} N vs {bf[0]:.3g} N, "
                    f"y {pf[1]:.3g} N vs {bf[1]:.3g} N (proposed vs baseline).")
            lines.append(
                f"- **Kinematic estimates at the end:** master {['%.4g' % v for v in p['final_theta_hat_mk']]}, "
                f"slave {['%.4g' % v for v in p['final_theta_hat_sk']]} m (true l1, l2 = "
                f"{sc.master.parameters['l1']}, {sc.master.parameters['l2']} m; Remark 2: convergence of the "
                "estimates to the true values is not required).")
        lines.append("")
    lines += ["## Figures", ""]
    for key, files in figures.items():
        lines.append(f"- {key}: " + ", ".join(f"[{f}]({f})" for f in files))
    lines += ["", "Lyapunov function: V of (32)–(34) is guaranteed non-increasing only for the proposed scheme "
              "with constant true parameters (free motion). In contact motion θ_md contains f_h1*(t)·l1 and "
              "f_h1*(t)·l2, which vary with time, so (35) does not apply; for the baseline V omits the "
              "kinematic term and is not a Lyapunov function.", ""]
    return "\n".join(lines)
