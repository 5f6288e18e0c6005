"""Force tracking: the transparency error compares the force the operator applies to the master with the
force the environment applies to the slave, ``e_f = f_h - f_env = f_h + f_e`` (f_e: slave on environment)."""

import numpy as np
import pytest

from checks import synthetic_result
from teleadapt.analysis.metrics import (
    CLEARLY_LARGER,
    environment_force,
    force_tracking_claims,
    summary,
    transparency_error,
)
from teleadapt.analysis.plots import force_figure
from teleadapt.sim.run import simulate

T = np.linspace(0.0, 2.0, 201)


def _run(f_h, f_e, **meta):
    x = np.column_stack([0.6 + 0.0 * T, 0.2 + 0.0 * T])
    return synthetic_result(T, x, x.copy(), f_h=f_h, f_e=f_e, **meta)


def _contact(error_x=0.0, error_y=0.0, **meta):
    """The contact-motion forces about the origin springs: the environment pushes the slave with
    ``f_env = -K x_s = -[600, 200] N``; the operator pushes the master with ``f_env + error``."""
    f_env = np.tile([-600.0, -200.0], (T.size, 1))
    error = np.column_stack([error_x * np.sin(T), error_y * np.cos(T)])
    return _run(f_env + error, -f_env, **meta)


def test_perfect_force_tracking_has_zero_transparency_error():
    r = _contact()
    m = summary(r)
    assert m["rms_transparency_error"] == [0.0, 0.0]  # f_h - f_e would be 2 f_h = [-1200, -400] N
    assert m["rms_operator_force"] == pytest.approx([600.0, 200.0])
    assert m["rms_environment_force"] == pytest.approx([600.0, 200.0])
    np.testing.assert_array_equal(environment_force(r), -r["f_e"])
    assert "f_h + f_e" in m["transparency_error_sign"]
    assert not {"rms_force_error_N", "force_error_sign"} & set(m)  # the meaningless f_h - f_e is gone


def test_transparency_error_is_operator_force_minus_environment_force():
    r = _contact(error_x=10.0, error_y=3.0)
    np.testing.assert_allclose(transparency_error(r), np.column_stack([10.0 * np.sin(T), 3.0 * np.cos(T)]), atol=1e-12)
    rms = summary(r)["rms_transparency_error"]
    assert rms == pytest.approx([10.0 * np.sqrt(np.mean(np.sin(T) ** 2)), 3.0 * np.sqrt(np.mean(np.cos(T) ** 2))])


def test_contact_run_starts_with_the_springs_cancelling(contact_motion):
    """At t = 0 the positions agree, the robots are at rest, f_h1*(0) = 0 and K_h = K_e: the springs'
    forces (K x(0) = [600, 200] N) cancel in e_f, which is left with the inertia of the operator and the
    environment only, while f_h - f_e = -2 K x(0) - ... counts them twice."""
    op, env = contact_motion.master.interaction, contact_motion.slave.interaction
    assert op.k == env.k
    r = simulate(contact_motion, "proposed", duration=0.5)
    xdd_m, xdd_s, x0 = r["xdd_m"][0], r["xdd_s"][0], r["x_m"][0]
    np.testing.assert_allclose(transparency_error(r)[0], -op.m * xdd_m + env.m * xdd_s, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose((r["f_h"] - r["f_e"])[0], -2 * op.k * x0 - op.m * xdd_m - env.m * xdd_s, rtol=1e-9)
    m = summary(r)
    assert m["rms_transparency_error"][1] < 0.05 * m["rms_environment_force"][1]  # y tracks within 5 %


def _claims(p_error, b_error):
    p = summary(_contact(*p_error, controller="proposed"))
    b = summary(_contact(*b_error, controller="baseline"))
    return force_tracking_claims(p, b)


def test_y_claim_needs_the_baseline_clearly_worse():
    c = _claims((10.0, 1.0), (20.0, CLEARLY_LARGER * 1.01))
    assert c["y"]["holds"] and c["y"]["ratio"] == pytest.approx(CLEARLY_LARGER * 1.01)
    assert not _claims((10.0, 1.0), (20.0, CLEARLY_LARGER * 0.99))["y"]["holds"]
    assert not _claims((10.0, 0.0), (20.0, 0.0))["y"]["holds"]  # both perfect: [6] tracks too


def test_x_claim_needs_the_proposed_error_smaller():
    assert _claims((10.0, 1.0), (11.0, 5.0))["x"]["holds"]
    c = _claims((11.0, 1.0), (10.0, 5.0))
    assert not c["x"]["holds"] and c["x"]["proposed"] > c["x"]["baseline"]


def test_claims_skip_axes_the_task_does_not_name():
    p = summary(_contact(1.0, 1.0, task_labels=["u", "v"]))
    assert force_tracking_claims(p, p) == {}


def test_force_figure_overlays_operator_and_environment_forces():
    r = _contact(error_x=10.0)
    fig = force_figure(r)
    x_panel, y_panel, error_panel = fig.axes
    f_h_line, f_env_line = x_panel.get_lines()
    np.testing.assert_array_equal(f_h_line.get_ydata(), r["f_h"][:, 0])
    np.testing.assert_array_equal(f_env_line.get_ydata(), -r["f_e"][:, 0])
    np.testing.assert_array_equal(y_panel.get_lines()[0].get_ydata(), y_panel.get_lines()[1].get_ydata())
    assert "-f_e" in f_env_line.get_label() and "environment on slave" in f_env_line.get_label()
    np.testing.assert_allclose(error_panel.get_lines()[0].get_ydata(), 10.0 * np.sin(T), atol=1e-12)
