"""The compiled engine (teleadapt.fast) against the NumPy reference (sim.sampled, control.sampled)."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from checks import kernel_records
from teleadapt.analysis import metrics
from teleadapt.fast import BATCH_METRICS, as_sampled, run_batch, simulate_compiled
from teleadapt.fast.codegen import KERNELS, side_module_source
from teleadapt.fast.controller import CompiledSampledPEB
from teleadapt.models.kernel import Kernel
from teleadapt.models.model import side_model
from teleadapt.scenarios.catalog import builtin_path
from teleadapt.scenarios.schema import load_scenario
from teleadapt.sim.build import build_sampled, initial_state
from teleadapt.sim.closed_loop import SimulationError
from teleadapt.sim.run import simulate
from teleadapt.sim.signals import Measurement, Message


def _scenario(name: str, **timing):
    sc = as_sampled(load_scenario(builtin_path(name)))
    if timing:
        sc = dataclasses.replace(sc, timing=dataclasses.replace(sc.timing, **timing))
    return sc


def _worst_relative(ref, fast) -> dict[str, float]:
    """Per signal: largest |difference| over the signal's largest magnitude (1 where it is zero)."""
    out = {}
    for key, a in ref.signals.items():
        b = fast.signals[key]
        assert a.shape == b.shape, key
        if np.all(np.isnan(a)):
            assert np.all(np.isnan(b)), key
            continue
        out[key] = float(np.max(np.abs(a - b)) / max(np.max(np.abs(a)), 1.0))
    return out


# The paper's three studies: contact and free motion (continuous in the paper, here at 1 kHz with the
# filtered peer acceleration) and the rehabilitation replica (encoders, task-sensor noise, friction,
# projection, damped inverse and torque saturation in the frictionless variant).
PAPER_RUNS = [
    ("contact_motion", "proposed"),
    ("contact_motion", "baseline"),
    ("free_motion", "proposed"),
    ("rehab_experiment", "proposed"),
    ("rehab_experiment", "baseline_nominal"),
    ("rehab_experiment_frictionless", "proposed"),
]


@pytest.mark.parametrize("name,controller", PAPER_RUNS)
def test_compiled_loop_agrees_with_numpy_reference(name, controller):
    """The engines agree to rounding: within 1e-10, or, where the closed loop itself amplifies rounding beyond
    that over the 2 s, within 4x of what the NumPy engine gives when its initial kinematic estimates move by
    4e-16 (two ulp).  The frictionless rehabilitation run amplifies that to 1.4e-10 (NumPy 2.4, where the
    engines' first-sample ulp differences end 2.2e-10 apart; with earlier BLAS builds both stayed below 1e-10)."""
    sc = _scenario(name)
    ref = simulate(sc, controller, duration=2.0)
    fast = simulate_compiled(sc, controller, duration=2.0)
    np.testing.assert_array_equal(ref.t, fast.t)
    worst = _worst_relative(ref, fast)
    ulps = dataclasses.replace(
        sc, master=dataclasses.replace(sc.master, theta_hat_k0=tuple(v * (1 + 4e-16) for v in sc.master.theta_hat_k0))
    )
    rounding = max(_worst_relative(ref, simulate(ulps, controller, duration=2.0)).values())
    assert rounding < 1e-9  # the run is not chaotic: two ulp stay two ulp's worth, so the bound stays sharp
    bound = max(1e-10, 4 * rounding)
    assert max(worst.values()) < bound, (bound, sorted(worst.items(), key=lambda kv: -kv[1])[:3])
    assert fast.meta["engine"] == "numba" and ref.meta["engine"] == "numpy"


def test_agreement_check_detects_a_tiny_change():
    """The comparison above is sharp: initial kinematic estimates changed by 1e-9 (relative) fail it."""
    sc = _scenario("contact_motion")
    ref = simulate(sc, "proposed", duration=1.0)
    shifted = dataclasses.replace(
        sc, master=dataclasses.replace(sc.master, theta_hat_k0=tuple(v * (1 + 1e-9) for v in sc.master.theta_hat_k0))
    )
    fast = simulate_compiled(shifted, "proposed", duration=1.0)
    assert max(_worst_relative(ref, fast).values()) > 1e-10


def test_batch_metrics_equal_single_runs_and_reference_metrics():
    sc = _scenario("free_motion")
    runs = []
    for scale in (1.0, 0.9, 1.2):
        master = dataclasses.replace(sc.master, theta_hat_k0=tuple(v * scale for v in sc.master.theta_hat_k0))
        runs.append(
            dataclasses.replace(sc, master=master, simulation=dataclasses.replace(sc.simulation, output_dt=1e-3))
        )
    got = run_batch(runs, "proposed", duration=25.0, threads=2)  # long enough to settle (about 20 s)
    assert got.shape == (3, len(BATCH_METRICS))
    col = {name: i for i, name in enumerate(BATCH_METRICS)}
    for row, run in zip(got, runs, strict=True):
        r = simulate_compiled(run, "proposed", duration=25.0)  # every sample recorded
        assert row[col["diverged"]] == 0.0 and row[col["samples"]] == 25001
        reference = metrics.summary(r)  # the metric names are defined once (analysis.metrics.RUN_METRICS)
        for name in metrics.RUN_METRICS:
            assert row[col[name]] == pytest.approx(reference[name], rel=1e-12, abs=1e-12), name
        settle = reference["settling_time_s"]
        assert settle is not None and 5.0 < settle < 25.0  # a real crossing of 1 mm, not the first sample
    assert len({float(v) for v in got[:, col["rms_position_error"]]}) == 3  # the runs really differ


def test_batch_rejects_mixed_structures():
    a = _scenario("free_motion")
    b = _scenario("rehab_experiment")
    with pytest.raises(ValueError, match="batch"):
        run_batch([a, b], "proposed", duration=0.01)


def test_batch_reports_divergence_instead_of_raising():
    sc = _scenario("free_motion")
    wild = dataclasses.replace(sc, gains={**sc.gains, "K_m": sc.gains["K_m"] * 1e7, "K_s": sc.gains["K_s"] * 1e7})
    got = run_batch([sc, wild], "proposed", duration=0.5, threads=1)
    col = {name: i for i, name in enumerate(BATCH_METRICS)}
    assert got[0, col["diverged"]] == 0.0 and got[1, col["diverged"]] == 1.0
    assert np.isnan(got[1, col["rms_position_error"]]) and got[1, col["samples"]] < 501
    with pytest.raises(SimulationError, match="non-finite"):
        simulate_compiled(wild, "proposed", duration=0.5)


def test_continuous_scenario_is_refused_with_a_pointer():
    sc = load_scenario(builtin_path("contact_motion"))
    with pytest.raises(ValueError, match="timing.policy"):
        simulate_compiled(sc, "proposed", duration=0.1)
    with pytest.raises(ValueError, match="whole number of samples"):
        simulate_compiled(as_sampled(sc), "proposed", duration=0.0105)


# -- the compiled controller step against SampledPEB.step ---------------------------------------------
def _random_measurements(rng, n, m, steps, q0, x0, measured):
    q, x = np.array(q0, float), np.array(x0, float)
    for _ in range(steps):
        q = q + rng.normal(0.0, 2e-3, n)
        x = x + rng.normal(0.0, 1e-3, m)
        peer = Message(x=x + rng.normal(0.0, 1e-2, m), xd=rng.normal(0.0, 0.1, m))
        meas = Measurement(
            q=q.copy(),
            x=x.copy(),
            qd=rng.normal(0.0, 0.3, n) if measured else None,
            xd=rng.normal(0.0, 0.1, m) if measured else None,
        )
        yield meas, peer


def _master_steps(sc, controller: str):
    """The master's sampled controller and its compiled twin, each initialised at the scenario's start:
    ``(master, ctrl, fast, st_ref, st_fast, q0, h0)``."""
    master, _, ctrl, _ = build_sampled(sc, controller)
    fast = CompiledSampledPEB.from_sampled(ctrl)
    x0 = initial_state(sc)
    q0 = x0["q_m"]
    h0 = master.model.h(q0, master.p)
    st_ref = ctrl.init(q0, h0, x0["theta_hat_md"], x0["theta_hat_mk"])
    st_fast = fast.init(q0, h0, x0["theta_hat_md"], x0["theta_hat_mk"])
    return master, ctrl, fast, st_ref, st_fast, q0, h0


@pytest.mark.parametrize(
    "name,controller,measured",
    [
        ("contact_motion", "proposed", False),
        ("contact_motion", "baseline", True),
        ("rehab_experiment_frictionless", "proposed", False),  # projection, damped inverse, saturation
        ("rehab_experiment", "baseline_nominal", False),
        ("planar3_free_motion", "proposed", False),  # m < n
    ],
)
def test_compiled_step_agrees_with_sampled_peb(name, controller, measured):
    master, ctrl, fast, st_ref, st_fast, q0, h0 = _master_steps(_scenario(name), controller)
    rng = np.random.default_rng(3)
    samples = _random_measurements(rng, master.model.n, master.model.m, 200, q0, h0, measured)
    for k, (meas, peer) in enumerate(samples):
        tau_ref = ctrl.step(k * ctrl.dt, meas, peer, st_ref)[0].copy()
        if k % 2:
            tau_fast, st_fast = fast.step(k * ctrl.dt, meas, peer, st_fast)
        else:
            y = np.concatenate([meas.q, meas.x, peer.x, peer.xd] + ([meas.qd, meas.xd] if measured else []))
            tau_fast = st_fast.step_packed(y)
        scale = max(1.0, np.max(np.abs(tau_ref)))
        assert np.max(np.abs(tau_fast - tau_ref)) / scale < 1e-11, k
    np.testing.assert_allclose(st_fast.theta_hat_d, st_ref.theta_hat_d, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(st_fast.theta_hat_k, st_ref.theta_hat_k, rtol=1e-11, atol=1e-13)
    np.testing.assert_allclose(fast.message(st_fast).x, ctrl.message(st_ref).x, rtol=1e-12, atol=1e-14)
    assert fast.message(st_fast).t_sent == ctrl.message(st_ref).t_sent == 199 * ctrl.dt


def test_compiled_step_projects_like_sampled_peb_when_the_boxes_bind():
    """Boxes so tight that every estimate sits on a bound: clipping is exercised at every step."""
    from teleadapt.control.robust import BoxProjection

    sc = _scenario("rehab_experiment_frictionless")
    master, _, ctrl, _ = build_sampled(sc, "proposed")
    x0 = initial_state(sc)
    th_d, th_k = x0["theta_hat_md"], x0["theta_hat_mk"]
    ctrl.law.projection_d = BoxProjection(th_d - 1e-9, th_d + 1e-9)
    ctrl.law.projection_k = BoxProjection(th_k - 1e-9, th_k + 1e-9)
    fast = CompiledSampledPEB.from_sampled(ctrl)
    q0 = x0["q_m"]
    h0 = master.model.h(q0, master.p)
    st_ref, st_fast = ctrl.init(q0, h0, th_d, th_k), fast.init(q0, h0, th_d, th_k)
    on_bound = 0
    for k, (meas, peer) in enumerate(_random_measurements(np.random.default_rng(5), 2, 2, 100, q0, h0, False)):
        ctrl.step(k * ctrl.dt, meas, peer, st_ref)
        fast.step(k * ctrl.dt, meas, peer, st_fast)
        np.testing.assert_array_equal(st_fast.theta_hat_k, st_ref.theta_hat_k)
        np.testing.assert_allclose(st_fast.theta_hat_d, st_ref.theta_hat_d, rtol=0, atol=1e-15)
        box = ctrl.law.projection_k
        on_bound += int(np.any((st_ref.theta_hat_k == box.low) | (st_ref.theta_hat_k == box.high)))
    assert on_bound > 50  # the boxes really bind


def test_a_sensor_at_rest_leaves_no_subnormal_numbers_in_either_step():
    """An encoder at rest repeats its reading exactly: the filtered velocities decay to zero, not into
    the subnormal numbers (where, rounded, they stayed at 5e-324 and made every step several times slower)."""
    _, ctrl, fast, st_ref, st_fast, q0, h0 = _master_steps(_scenario("contact_motion"), "proposed")
    meas = Measurement(q=q0 + 1e-3, x=h0 + 1e-3)  # one step away from the initial reading, then at rest
    peer = Message(x=h0, xd=np.full(2, 0.01))
    for k in range(3000):  # 0.73 ** 2400 < 5e-324: without the flush, the decay ends subnormal
        ctrl.step(k * ctrl.dt, meas, peer, st_ref)
        fast.step(k * ctrl.dt, meas, peer, st_fast)
    tiny = np.finfo(float).tiny  # the smallest normal number
    for name, v in (("NumPy qd_est", st_ref.qd_est), ("NumPy xd_sensor", st_ref.xd_sensor)):
        assert np.all(v == 0.0), (name, v)
    subnormal = (st_fast.buffer != 0.0) & (np.abs(st_fast.buffer) < tiny)
    assert not np.any(subnormal), [k for k, (o, n) in st_fast.module.LAYOUT.items() if np.any(subnormal[o : o + n])]
    np.testing.assert_allclose(st_fast.tau, st_ref.tau, rtol=1e-11, atol=1e-13)


def test_compiled_step_raises_on_singular_jacobian_estimate():
    sc = _scenario("contact_motion")
    _, _, ctrl, _ = build_sampled(sc, "proposed")
    fast = CompiledSampledPEB(ctrl.law, ctrl.dt)
    st = fast.init([0.3, 0.0], [1.0, 0.0], sc.master.theta_hat_d0, sc.master.theta_hat_k0)  # q2 = 0: stretched
    with pytest.raises(np.linalg.LinAlgError):
        st.step_packed(np.array([0.3, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0]))


def test_compiled_step_validates_like_the_reference():
    sc = _scenario("contact_motion")
    _, _, ctrl, _ = build_sampled(sc, "proposed")
    with pytest.raises(ValueError, match="velocity_cutoff_hz"):
        CompiledSampledPEB(ctrl.law, 1e-3, velocity_cutoff_hz=900.0)


# -- generated kernels and the on-disk cache ----------------------------------------------------------
def test_kernel_record_prints_python_and_flat_buffer_forms():
    """A record prints the Python kernel and its Numba form on one flat buffer (row-major output)."""
    kernel = Kernel(
        name="Y_M",
        args=(("q", ("q1", "q2")), ("p", ())),
        shape=(2, 2, 3),
        assignments=(("_x0", "math.cos(q2)"),),
        stores=(((1, 0, 2), "_x0*q1"),),
    )
    assert kernel.python_source() == textwrap.dedent("""\
        def Y_M(q, p, out=None):
            q1, q2, = q
            if out is None:
                out = np.empty((2, 2, 3))
            _x0 = math.cos(q2)
            out[1, 0, 2] = _x0*q1
            return out
        """)
    assert kernel.numba_source() == textwrap.dedent("""\
        def k_Y_M(_b, _o_q, _o_p, _o_out):
            q1 = _b[_o_q + 0]
            q2 = _b[_o_q + 1]
            _x0 = math.cos(q2)
            _b[_o_out + 8] = _x0*q1
        """)  # (1, 0, 2) in shape (2, 2, 3): 1*6 + 0*3 + 2
    empty = Kernel(name="theta_k", args=(("p", ()),), shape=(0,), assignments=(), stores=())
    assert empty.numba_source(prefix="f_") == "def f_theta_k(_b, _o_p, _o_out):\n    pass\n"


@pytest.mark.parametrize(
    "field,value,match",
    [
        ("stores", (((2, 0, 0), "q1"),), "outside the shape"),
        ("stores", (((1, 0), "q1"),), "does not fit"),
        ("stores", (((0, 0, 0), "q1\n    import os"),), "one line"),
        ("assignments", (("_x0 = 1; y", "q1"),), "identifier"),
        ("args", (("q", ("q1", "q-2")),), "identifier"),
        ("shape", (2, -1, 3), "non-negative"),
    ],
)
def test_kernel_record_refuses_what_it_cannot_print(field, value, match):
    good = {"name": "Y_M", "args": (("q", ("q1", "q2")),), "shape": (2, 2, 3), "assignments": (), "stores": ()}
    Kernel(**good)
    with pytest.raises(ValueError, match=match):
        Kernel(**{**good, field: value})


def test_kernel_record_round_trips_through_json_and_both_forms_agree():
    """A record read back from JSON is equal and prints the same texts; its Numba text, executed as
    plain Python on a flat buffer, computes what the Python kernel returns, and writes nothing else."""
    rng = np.random.default_rng(7)
    for fn in kernel_records():
        kernel = fn.kernel
        assert fn.source == kernel.python_source()
        back = Kernel.from_json(json.loads(json.dumps(kernel.to_json())))
        assert back == kernel, kernel.name
        assert back.python_source() == kernel.python_source()
        assert back.numba_source() == kernel.numba_source()
        namespace = {"math": math, "np": np}
        exec(kernel.numba_source(), namespace)
        flat_fn = namespace[f"k_{kernel.name}"]
        inputs = [rng.uniform(0.2, 1.5, len(scalars)) for _, scalars in kernel.args]
        offsets, at = [], 3  # a gap before each block: offsets are honoured
        for x in inputs:
            offsets.append(at)
            at += len(x) + 2
        buf = rng.uniform(-1.0, 1.0, at + kernel.size + 4)
        for o, x in zip(offsets, inputs, strict=True):
            buf[o : o + len(x)] = x
        before = buf.copy()
        flat_fn(buf, *offsets, at)
        expected = np.asarray(fn(*inputs)).reshape(-1)
        assert expected.shape == (kernel.size,), kernel.name
        np.testing.assert_array_equal(buf[at : at + kernel.size], expected, err_msg=kernel.name)
        untouched = np.ones(len(buf), bool)
        untouched[at : at + kernel.size] = False
        assert np.array_equal(buf[untouched], before[untouched]), kernel.name


def test_kernel_record_from_json_refuses_malformed_records():
    kernel = kernel_records()[0].kernel
    good = kernel.to_json()
    for bad, error in [
        ({**good, "stores": None}, TypeError),
        ({**good, "shape": "2"}, TypeError),
        ({**good, "args": [["q", "q1q2"]]}, TypeError),  # a string is not a list of names
        ({**good, "assignments": [["_x0"]]}, ValueError),
        ({**good, "extra": 1}, ValueError),
        ({k: v for k, v in good.items() if k != "stores"}, KeyError),
        ([good], TypeError),
    ]:
        with pytest.raises(error):
            Kernel.from_json(bad)


def test_side_module_needs_kernelkernel_records():
    """A symbolic side's module is printed from its records; a kernel without one is named, not rewritten."""
    side = side_model("two_link_planar", "environment")
    text = side_module_source(side)
    for k in KERNELS:
        assert getattr(side, k).kernel.numba_source() in text
    stripped = dataclasses.replace(side, Y_d=lambda *a, **kw: None)
    with pytest.raises(TypeError, match="Y_d has no record"):
        side_module_source(stripped)


def test_second_process_loads_compiled_code_from_cache():
    """A fresh process that runs an already compiled loop compiles nothing: Numba loads it from disk."""
    code = textwrap.dedent("""
        import json
        from teleadapt.fast import as_sampled, simulate_compiled
        from teleadapt.fast.engine import _prepare
        from teleadapt.scenarios.catalog import builtin_path
        from teleadapt.scenarios.schema import load_scenario
        sc = as_sampled(load_scenario(builtin_path("free_motion")))
        simulate_compiled(sc, "proposed", duration=0.01)
        loop = _prepare(sc, "proposed")[0]
        print(json.dumps({"hits": sum(loop.run.stats.cache_hits.values()),
                          "misses": sum(loop.run.stats.cache_misses.values())}))
        """)
    outs = [
        json.loads(
            subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, timeout=600)
            .stdout.strip()
            .splitlines()[-1]
        )
        for _ in range(2)
    ]
    assert outs[0]["hits"] + outs[0]["misses"] == 1  # the first may compile (a cold cache) or load
    assert outs[1] == {"hits": 1, "misses": 0}


def test_the_side_buffer_layout_is_declared_in_python_and_the_module_uses_it():
    """teleadapt.fast.layout declares every slot once; the generated module's constants are its offsets."""
    from teleadapt.fast import layout
    from teleadapt.fast.engine import side_module

    constants = [c for c, _, _ in layout.SLOTS]
    names = [n for _, n, _ in layout.SLOTS]
    assert len(set(constants)) == len(constants) and len(set(names)) == len(names)
    master, slave, _, _ = build_sampled(_scenario("planar3_free_motion"), "proposed")  # m < n: both inverses
    for model in (master.model, slave.model):
        mod = side_module(model)
        dims = layout.dimensions(model.n, model.m, model.p_d, model.w, len(model.parameter_names))
        slots = layout.side_layout(dims)
        assert mod.LAYOUT == slots
        end = 0
        for constant, name, _ in layout.SLOTS:  # contiguous, in declaration order
            assert getattr(mod, constant) == slots[name][0] == end, name
            end += slots[name][1]
        assert mod.SIZE == end
        assert slots["inv_work"][1] == (max(model.n, model.m) + 1) * 2 * max(model.n, model.m) == 24
        assert slots["Y_M"][1] == model.n * model.n * model.p_d
        assert slots["rnea_work"][1] == 0  # the RNEA path's scratch; symbolic models have none
