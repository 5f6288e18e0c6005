"""The report: its derived-versus-printed parameter table, its units, failed runs, the paper's force
claims; and the figures' titles and thresholds."""

import re

import numpy as np
import pytest

from checks import synthetic_result
from teleadapt.analysis import plots
from teleadapt.analysis.metrics import summary
from teleadapt.analysis.report import parameter_table, render_report
from teleadapt.scenarios.catalog import builtin_path
from teleadapt.scenarios.schema import load_scenario


def _verdicts(name):
    rows = parameter_table(load_scenario(builtin_path(name)))[2:]
    return [(r.split("|")[2].strip(), r.split("|")[-2].strip()) for r in rows]


def test_contact_table_flags_exactly_the_misprinted_force_entries():
    v = _verdicts("contact_motion")
    assert len(v) == 18
    bad = [name for name, ok in v if ok != "yes"]
    assert bad == ["`f_h1_star*l1`", "`f_h1_star*l2`"]


def test_rehab_table_compares_with_table_3():
    v = _verdicts("rehab_experiment")
    assert [name for name, _ in v] == ["`alpha1`", "`alpha2`", "`alpha3`"] * 2
    assert all(ok == "yes" for _, ok in v)


def test_grouped_scenarios_have_no_printed_counterpart():
    assert parameter_table(load_scenario(builtin_path("contact_motion_anchored"))) == []


T = np.linspace(0.0, 20.0, 2001)


def _converging(scale=1.0, **meta):
    """||x_m - x_s|| = 0.1 scale exp(-0.5 t) along the first axis, with forces ``f_env = f_h + [0, 3 cos t]``."""
    x_m = np.column_stack([0.6 + 0.1 * scale * np.exp(-0.5 * T), 0.2 + 0.0 * T])
    x_s = np.column_stack([0.6 + 0.0 * T, 0.2 + 0.0 * T])
    f_h = np.tile([-600.0, -200.0], (T.size, 1))
    return synthetic_result(T, x_m, x_s, f_h=f_h, f_e=-(f_h - np.column_stack([0 * T, 3 * np.cos(T)])), **meta)


def _ok(r):
    return {"status": "ok", **summary(r)}


def _failed(time_s=0.53, reason="the state became non-finite", r=None):
    entry = {"status": "failed", "failure": {"time_s": time_s, "reason": reason}}
    return entry if r is None else {**entry, **summary(r)}


def _cells(row):
    return re.split(r"(?<!\\)\|", row)  # Markdown cells: split at the pipes that are not escaped


def _table_row(report, key):
    return next(line for line in report.splitlines() if line.startswith(f"| {key} |"))


def test_image_space_run_is_reported_in_pixels():
    sc = load_scenario(builtin_path("camera_free_motion"))
    assert sc.settling_threshold == 1.0
    r = _converging(1000.0, task_unit="px", task_labels=["u", "v"], settling_threshold=sc.settling_threshold)
    report = render_report({"camera_free_motion/proposed": _ok(r)}, {"camera_free_motion": sc}, {})
    row = _table_row(report, "camera_free_motion/proposed")
    assert f"| {100 * np.exp(-10.0):.3g} px |" in row  # final error 4.54e-3 px, not 4.54 "mm"
    assert "(< 1 px)" in row and "mm" not in row
    assert "‖Δx‖ stays < 1 px after" in report and "\\|Δx_i\\| stays < 1 px after" in report
    # 100 exp(-0.5 t) = 1 px at 9.21 s
    assert _table_row(report, "proposed").split("|")[2].strip() == f"{T[T > 2 * np.log(100.0)][0]:.3g} s"


def test_metre_run_is_reported_in_millimetres():
    sc = load_scenario(builtin_path("free_motion"))
    report = render_report({"free_motion/proposed": _ok(_converging())}, {"free_motion": sc}, {})
    row = _table_row(report, "free_motion/proposed")
    assert f"| {100 * np.exp(-10.0):.3g} mm |" in row and "(< 1 mm)" in row
    assert "‖Δx‖ stays < 1 mm after" in report


def test_transparency_error_replaces_f_h_minus_f_e():
    sc = load_scenario(builtin_path("contact_motion"))
    m = _ok(_converging())
    row = _table_row(
        render_report({"contact_motion/proposed": m}, {"contact_motion": sc}, {}), "contact_motion/proposed"
    )
    assert f"| 0.00 N, {3 / np.sqrt(2):#.3g} N |" in row.replace(
        f"{m['rms_transparency_error'][1]:#.3g}", f"{3 / np.sqrt(2):#.3g}"
    )
    assert "1.20e+03" not in row and "1.2e+03" not in row  # f_h - f_e = 2 f_h would be 1200 N in x


def _contact_report(y_errors, x_errors, **overrides):
    """Report of contact_motion with ``e_f`` amplitudes (proposed, baseline) in y and x."""
    sc = load_scenario(builtin_path("contact_motion"))
    metrics = {}
    for c, ey, ex in zip(("proposed", "baseline"), y_errors, x_errors, strict=True):
        f_h = np.tile([-600.0, -200.0], (T.size, 1))
        error = np.column_stack([ex * np.sin(T), ey * np.sin(T)])
        x = np.column_stack([0.6 + 0 * T, 0.2 + 0 * T])
        metrics[f"contact_motion/{c}"] = _ok(synthetic_result(T, x, x, f_h=f_h, f_e=-(f_h - error), controller=c))
    metrics.update(overrides)
    metrics = {k: v for k, v in metrics.items() if v is not None}
    return render_report(metrics, {"contact_motion": sc}, {})


def _claim(report, axis):
    return next(line for line in report.splitlines() if line.startswith(f"- {axis}: proposed"))


def test_force_claims_are_judged_from_the_metrics():
    report = _contact_report((1.0, 3.0), (10.0, 20.0))
    assert "**holds**" in _claim(report, "y") and "**holds**" in _claim(report, "x")
    assert "ratio 3.00" in _claim(report, "y")
    report = _contact_report((1.0, 1.5), (20.0, 10.0))
    assert "**does not hold**" in _claim(report, "y") and "**does not hold**" in _claim(report, "x")


def test_failed_run_is_marked_and_no_claim_is_judged_on_it():
    short = _converging()
    short = synthetic_result(short.t[:2], short["x_m"][:2], short["x_s"][:2], controller="baseline")
    for baseline in (_failed(), _failed(r=short), _failed(time_s=None, reason="a|b")):
        report = _contact_report((1.0, 3.0), (10.0, 20.0), **{"contact_motion/baseline": baseline})
        assert report.splitlines()[2].startswith("**1 of 2 runs FAILED:** contact_motion/baseline")
        row = _table_row(report, "contact_motion/baseline")
        assert "**FAILED**" in row and len(_cells(row)) == len(_cells(_table_row(report, "contact_motion/proposed")))
        assert "The force claims cannot be checked: the baseline run: **FAILED**" in report
        assert "- y: proposed" not in report
    assert "at t = 0.53 s: the state became non-finite" in _table_row(
        _contact_report((1.0, 3.0), (10.0, 20.0), **{"contact_motion/baseline": _failed()}), "baseline"
    )


def test_interrupted_scenario_reports_what_exists():
    report = _contact_report((1.0, 3.0), (10.0, 20.0), **{"contact_motion/baseline": None})
    assert "**1 of 2 runs were not run** (interrupted): contact_motion/baseline" in report
    assert "| baseline | not run (interrupted) |" in report
    assert "the baseline run: not run (interrupted)" in report
    sc = load_scenario(builtin_path("free_motion"))
    assert "No run of this scenario has a result." in render_report({}, {"free_motion": sc}, {})


REHAB = load_scenario(builtin_path("rehab_experiment")).title


def _figures(r):
    return [plots.position_figure(r), plots.force_figure(r), plots.estimates_figure(r), plots.comparison_figure([r, r])]


def test_long_titles_fit_inside_every_figure():
    r = _converging(title=REHAB, controller="baseline_nominal")
    for fig in _figures(r):
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        texts = [fig._suptitle] + [ax.title for ax in fig.axes]
        for text in texts:
            if text is not None and text.get_text():
                box = text.get_window_extent(renderer)
                assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1, text.get_text()
                assert fig.bbox.y0 <= box.y0 and box.y1 <= fig.bbox.y1, text.get_text()
        plots.plt.close(fig)


@pytest.mark.parametrize("samples", [1, 2])
def test_figures_of_a_run_that_stopped_early(samples):
    r = _converging()
    r = synthetic_result(r.t[:samples], r["x_m"][:samples], r["x_s"][:samples])
    for fig in _figures(r):
        fig.canvas.draw()
        plots.plt.close(fig)


@pytest.mark.parametrize(
    "meta, level, label",
    [
        ({"task_unit": "px", "settling_threshold": 1.0}, 1.0, "1 px"),
        ({"task_unit": "px", "settling_threshold": 0.25}, 0.25, "0.25 px"),
        ({"task_unit": "m"}, 1e-3, "1 mm"),
    ],
)
def test_comparison_threshold_line_is_in_the_task_unit(meta, level, label):
    fig = plots.comparison_figure([_converging(**meta)])
    line = next(ln for ln in fig.axes[0].get_lines() if ln.get_label() == label)
    assert np.all(np.asarray(line.get_ydata()) == level)
    assert f"[{meta['task_unit']}]" in fig.axes[0].get_ylabel()
    plots.plt.close(fig)


def test_a_sampled_runs_period_is_printed_in_milliseconds():
    from teleadapt.analysis.report import _solver

    line = _solver({"timing": "sampled", "dt": 0.001, "method": "RK4 x1 per sample"})
    assert line.startswith("sampled, dt = 1 ms, plants RK4")


def _blown_up(peak: float):
    """A run whose positions, forces, estimates and V grow geometrically to ``peak`` (finite), as a diverging
    MuJoCo run records them before its state overflows, with a wall's contact signals."""
    t = np.linspace(0.0, 1.0, 60)
    grow = np.geomspace(1.0, peak, t.size)
    x = np.column_stack([grow, -grow])
    r = synthetic_result(t, x, -x, f_h=x, f_e=x)
    r.signals["theta_hat_mk"][:] = x
    r.signals["V"][:, 0] = grow
    r.signals["contact_s"] = (t > 0.5).astype(float)[:, None]
    r.signals["wall_x_s"] = grow[:, None]
    return r


@pytest.mark.parametrize("peak", [1e250, 1e285, 1.7e308])
def test_figures_of_a_finite_blow_up_are_drawn_and_say_they_are_clipped(peak):
    import io

    r = _blown_up(peak)
    figures = [*_figures(r), plots.contact_figure(r)]
    for fig in figures:  # was: OverflowError (1e250, 1e285: the estimates), ValueError (1.7e308)
        fig.savefig(io.BytesIO(), format="png", dpi=40)
    for fig in figures:
        assert plots.CLIPPED_NOTE in [t.get_text() for ax in fig.axes for t in ax.texts]
        plots.plt.close(fig)
