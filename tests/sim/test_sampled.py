"""Sampled-data operation, the measurement model, the rehabilitation-robot replica and Remark 1."""

import dataclasses as dc

import numpy as np
import pytest

from checks import compiled_step_peak_rises, expect_scenario_error, raw_scenario
from teleadapt.control.peb import make_controller
from teleadapt.control.robust import BoxProjection, DampedInverse
from teleadapt.control.sampled import Measurement, Message, SampledPEB
from teleadapt.scenarios.catalog import builtin_path
from teleadapt.scenarios.schema import load_scenario
from teleadapt.sim.closed_loop import SimulationError
from teleadapt.sim.run import simulate


@pytest.fixture(scope="module")
def rehab():
    return load_scenario(builtin_path("rehab_experiment"))


def _sampled(sc, dt, **sensors):
    tm = dc.replace(
        sc.timing, policy="sampled", dt=dt, substeps=2, velocity_cutoff_hz=0.2 / dt, acceleration_cutoff_hz=0.1 / dt
    )
    sim = dc.replace(sc.simulation, peer_acceleration="filtered", output_dt=0.01)
    return dc.replace(sc, timing=tm, simulation=sim, sensors=dc.replace(sc.sensors, **sensors))


def test_sampled_approaches_continuous_as_dt_shrinks(free_motion):
    """Noise off: the 1 kHz loop follows the continuous one, and halving dt halves the gap (O(dt))."""
    exact = dc.replace(free_motion, simulation=dc.replace(free_motion.simulation, rtol=1e-10, atol=1e-12))
    ref = simulate(exact, "proposed", duration=2.0)
    gaps = []
    for dt in (2e-3, 1e-3):
        r = simulate(_sampled(free_motion, dt, measure_velocity=True), "proposed", duration=2.0)
        np.testing.assert_allclose(r.t, ref.t, atol=1e-12)
        gaps.append(np.abs(r["x_m"] - ref["x_m"]).max())
    assert gaps[1] < 2.5e-4  # m, against an initial error of 141 mm
    assert gaps[1] < 0.65 * gaps[0]


def test_estimated_velocities_also_approach_continuous(free_motion):
    ref = simulate(free_motion, "proposed", duration=1.0)
    r = simulate(_sampled(free_motion, 5e-4), "proposed", duration=1.0)  # filtered differences
    assert np.abs(r["x_s"] - ref["x_s"]).max() < 5e-4


def test_rehab_replica_with_quantized_noisy_sensors_converges(rehab):
    """Section 5.2 replica (20000 counts/rev, 10 um task noise, 1 kHz): the proposed scheme converges."""
    assert rehab.sensors.encoder_counts and rehab.sensors.task_noise_std > 0
    r = simulate(rehab, "proposed", engine="compiled")  # the engines agree on it, noise and all (tests/fast)
    e = r["x_m"] - r["x_s"]
    assert np.all(np.isfinite(e)) and np.abs(e[0]).max() > 0.05
    assert np.abs(e[-1]).max() < 1e-3  # both x and y errors below 1 mm at 10 s
    assert np.abs(e[r.t >= 5.0]).max() < 2e-3


def test_baseline_with_nominal_kinematics_never_converges(rehab):
    """[6] computing x from its wrong link lengths keeps a true position error (Fig 11)."""
    r = simulate(rehab, "baseline_nominal", duration=5.0, engine="compiled")  # agreement: tests/fast
    e = r["x_m"] - r["x_s"]
    assert np.linalg.norm(e[-1]) > 0.03
    assert np.abs(e[-1] - e[-200]).max() < 1e-3  # stationary: it has stopped converging


def test_rehab_replica_without_friction_needs_the_protections(rehab):
    """With the printed (frictionless) model the common motion runs into the singular stretched pose."""
    fr = ((0.0, 0.0), (0.0, 0.0))
    bare = dc.replace(rehab, master=dc.replace(rehab.master, friction=fr), slave=dc.replace(rehab.slave, friction=fr))
    with pytest.raises(SimulationError, match="became non-finite"):
        simulate(bare, "proposed", duration=2.0)
    protected = load_scenario(builtin_path("rehab_experiment_frictionless"))
    r = simulate(protected, "proposed", duration=2.0)
    assert all(np.all(np.isfinite(r[k])) for k in ("x_m", "x_s", "tau_m", "tau_s"))
    assert np.abs(r["tau_m"]).max() <= 2.0 + 1e-12
    q = r["q_s"]
    assert np.abs(np.cos(q[:, 0] - q[:, 1])).min() < 0.2  # it did pass close to the singularity


def test_projection_keeps_estimates_in_their_box(free_motion):
    """A kinematic gain 100x the paper's pushes l_hat out of [0.9, 1.1] m unless projection is on."""
    gains = dict(free_motion.gains, L_mk=1000.0 * np.eye(2), L_sk=1000.0 * np.eye(2))
    box = ((0.9, 1.1), (0.9, 1.1))
    base = dc.replace(_sampled(free_motion, 1e-3, measure_velocity=True), gains=gains)
    free = simulate(base, "proposed", duration=1.0)
    assert free["theta_hat_mk"].min() < 0.85  # without projection the estimate leaves the box
    prot = dc.replace(base.protection, bounds=dict(base.protection.bounds, mk=box, sk=box))
    r = simulate(dc.replace(base, protection=prot), "proposed", duration=1.0)
    for key in ("theta_hat_mk", "theta_hat_sk"):
        assert r[key].min() >= 0.9 - 1e-15 and r[key].max() <= 1.1 + 1e-15
    assert np.isclose(r["theta_hat_mk"].min(), 0.9)  # it is pushed onto the boundary


def test_continuous_projection_is_the_standard_operator():
    box = BoxProjection(np.array([0.0, 0.0]), np.array([1.0, 1.0]))
    theta = np.array([1.0, 0.5])
    np.testing.assert_array_equal(box.rate(theta, np.array([2.0, -3.0])), [0.0, -3.0])
    np.testing.assert_array_equal(box.rate(theta, np.array([-2.0, 3.0])), [-2.0, 3.0])
    np.testing.assert_array_equal(box.rate(np.array([0.0, 0.0]), np.array([-1.0, -1.0])), [0.0, 0.0])


def test_damped_inverse_is_exact_away_from_singularities_and_bounded_near_them():
    dls = DampedInverse(epsilon=0.02, lambda_max=0.05)
    J = np.array([[0.3, 0.1], [0.0, 0.2]])
    np.testing.assert_allclose(dls(J), np.linalg.inv(J), rtol=1e-14)
    for s in (1e-3, 1e-6, 0.0):
        Js = np.array([[0.3, 0.0], [0.0, s]])
        assert np.linalg.norm(dls(Js), 2) <= 1.0 / (2 * 0.05 * np.sqrt(1 - (s / 0.02) ** 2)) + 1e-9


@pytest.mark.parametrize(
    "dt, fragment", [(0.0, "must be > 0"), (-1e-3, "must be > 0"), (0.0007, "must divide the duration 10 s")]
)
def test_bad_sample_time_is_named(dt, fragment):
    d = raw_scenario("rehab_experiment")
    d["timing"]["dt"] = dt
    expect_scenario_error(d, "timing.dt", fragment)


def test_cutoff_above_nyquist_is_named():
    d = raw_scenario("rehab_experiment")
    d["timing"]["velocity_cutoff_hz"] = 600.0
    expect_scenario_error(d, "timing.velocity_cutoff_hz", "Nyquist frequency 1/(2 dt) = 500 Hz")


def test_projection_set_excluding_initial_estimate_is_named():
    d = raw_scenario("rehab_experiment_frictionless")
    d["protection"]["theta_hat_mk_bounds"] = [[0.25, 0.30], [0.20, 0.30]]
    expect_scenario_error(d, "protection.theta_hat_mk_bounds[0]", "excludes the initial estimate 0.2286")


def test_kv_kp_gains_give_alpha_per_side(rehab):
    assert rehab.gains["alpha_m"] == pytest.approx(20.0 / 3.0)
    assert rehab.gains["alpha_s"] == pytest.approx(35.0 / 3.0)
    np.testing.assert_array_equal(rehab.gains["K_m"], 3.0 * np.eye(2))
    d = raw_scenario("rehab_experiment")
    d["gains"]["K_mp"] = [20.0, 10.0]
    expect_scenario_error(d, "gains.K_mp", "scalar multiple of gains.K_mv")


def test_saturation_requires_sampled_timing():
    d = raw_scenario("free_motion")
    d["protection"] = {"tau_max_m": [5.0, 5.0]}
    expect_scenario_error(d, "protection.tau_max_m", "sampled")


def test_realtime_api_updates_state_in_place(rehab):
    """init/step: the state's arrays are allocated once; step returns the same torque buffer."""
    from teleadapt.sim.build import build_sampled, initial_state

    master, slave, ctrl, _ = build_sampled(rehab, "proposed")
    x0 = initial_state(rehab)
    p = master.p_at(0.0)
    x = master.model.h(x0["q_m"], p)
    state = ctrl.init(x0["q_m"], x, x0["theta_hat_md"], x0["theta_hat_mk"])
    ids = {k: id(v) for k, v in vars(state).items() if isinstance(v, np.ndarray)}
    tau_first = None
    for k in range(20):
        meas = Measurement(q=x0["q_m"] + 1e-4 * k, x=x + 1e-4 * k)
        tau, new_state = ctrl.step(k * 1e-3, meas, Message(x=x - 0.05, xd=np.zeros(2)), state)
        assert new_state is state
        tau_first = tau if tau_first is None else tau_first
        assert tau is tau_first
    assert {k: id(v) for k, v in vars(state).items() if isinstance(v, np.ndarray)} == ids
    assert np.all(np.isfinite(tau)) and np.any(state.theta_hat_k != x0["theta_hat_mk"])


def test_realtime_api_rejects_bad_configuration(rehab):
    from teleadapt.sim.build import build_sides

    master, _ = build_sides(rehab, "proposed")
    with pytest.raises(ValueError, match="velocity_cutoff_hz must lie in"):
        SampledPEB(master.controller, 1e-3, velocity_cutoff_hz=800.0)
    with pytest.raises(ValueError, match="dt must be > 0"):
        SampledPEB(master.controller, 0.0)
    law = make_controller(
        "proposed",
        master.model,
        master.controller.gains,
        projection_k=BoxProjection(np.array([0.3, 0.3]), np.array([0.4, 0.4])),
    )
    with pytest.raises(ValueError, match=r"theta_hat_k0\[0\] = 0.2286 lies outside"):
        SampledPEB(law, 1e-3).init(np.zeros(2), np.zeros(2), rehab.master.theta_hat_d0, rehab.master.theta_hat_k0)


def test_documented_realtime_example_runs():
    import runpy
    from pathlib import Path

    example = Path(__file__).resolve().parents[2] / "examples" / "realtime_loop.py"
    err = runpy.run_path(str(example))["main"](1.5)
    assert err < 0.02  # from 92 mm at t = 0


def test_realtime_compiled_step_allocates_no_arrays(rehab):
    """The real-time step that allocates nothing is the compiled one: 1000 calls of
    ``CompiledSampledPEB``'s ``step_packed`` raise the traced memory peak by < 1 kB.

    This promise moved from ``SampledPEB.step``: the NumPy law (``AdaptivePEB.prepare`` / ``finish``) is
    now the readable reference, one line per equation of the paper, and computes its terms as fresh
    arrays at every step; the compiled controller is checked against it to rounding (tests/fast/test_fast.py).
    Calibration on this machine (smallest of three windows after a traced warm-up, garbage collector off,
    see ``checks.compiled_step_peak_rises``): the compiled step 0.25 kB; ``SampledPEB.step`` 5.7 kB with
    the readable law and 1.2 kB with the former in-place one, which wrote into preallocated buffers.
    """
    rises = compiled_step_peak_rises(rehab)
    assert min(rises) < 1000, rises
