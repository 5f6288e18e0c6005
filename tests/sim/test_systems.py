"""The seams of one sample (issue 11, item 1): typed signals, the plant, the channel, the controller
protocol, timing objects and the one entry point ``simulate(..., engine=...)``."""

from __future__ import annotations

import numpy as np
import pytest

from checks import sampled_run
from teleadapt.control.protocol import SampledController
from teleadapt.fast import as_sampled
from teleadapt.fast.controller import CompiledSampledPEB
from teleadapt.scenarios.catalog import builtin_path
from teleadapt.scenarios.schema import load_scenario
from teleadapt.sim.build import build_sampled, initial_state
from teleadapt.sim.channel import Channel, IdealChannel, OneSampleChannel
from teleadapt.sim.run import simulate
from teleadapt.sim.signals import Measurement, Message, signal_key
from teleadapt.sim.timing import ContinuousTiming, SampledTiming, timing_of


def _msg(t: float, value: float = 0.0) -> Message:
    return Message(x=np.array([t, value]), xd=np.zeros(2), t_sent=t)


# -- channels ---------------------------------------------------------------------------------------
def test_one_sample_channel_delivers_sample_k_at_k_plus_1():
    dt = 1e-3
    ch = OneSampleChannel(dt)
    assert ch.receive(0.0, "s") is None  # nothing sent, nothing primed
    init = _msg(0.0, -1.0)
    ch.prime("m", init)
    sent = init
    for k in range(2000):  # k dt + dt and (k + 1) dt differ by rounding: still delivered at k + 1
        t = k * dt
        got = ch.receive(t, "s")
        assert got is sent, k  # the message of sample k - 1 (at k = 0: the one made at init)
        sent = _msg(t)
        ch.send(t, "m", sent)
        assert ch.receive(t, "s") is got  # not at the sample it was sent
        assert ch.receive(t, "m") is None  # a side never receives its own messages


def test_ideal_channel_delivers_at_once_and_keeps_the_newest():
    ch = IdealChannel()
    first, second = _msg(0.1), _msg(0.2)
    ch.send(0.1, "s", first)
    assert ch.receive(0.1, "m") is first
    ch.send(0.2, "s", second)
    assert ch.receive(0.2, "m") is second
    assert ch.receive(0.5, "m") is second  # held until a newer one arrives
    ch.reset()
    assert ch.receive(0.5, "m") is None


def test_channel_keeps_the_newest_sent_when_deliveries_reorder():
    class Reordering(Channel):  # the first message takes 3 ms, later ones 1 ms
        def delivery_time(self, t, sender_tag):
            return t + (3e-3 if t == 0.0 else 1e-3)

    ch = Reordering()
    a, b = _msg(0.0), _msg(1e-3)
    ch.send(0.0, "m", a)
    ch.send(1e-3, "m", b)
    assert ch.receive(1e-3, "s") is None
    assert ch.receive(2e-3, "s") is b
    assert ch.receive(3e-3, "s") is b  # a arrives now, but b is newer

    class Lossy(Channel):
        def delivery_time(self, t, sender_tag):
            return None

    lossy = Lossy()
    lossy.send(0.0, "m", a)
    assert lossy.receive(1.0, "s") is None


# -- the plant --------------------------------------------------------------------------------------
def _old_rk4(plant, t, q, qd, tau, h):
    """The RK4 of sim.sampled before the Plant existed (its arithmetic, verbatim)."""

    def rhs(t, q, qd):
        mdl, p = plant.model, plant.p_at(t)
        r = tau - mdl.C(q, qd, p) @ qd - mdl.G(q, p) + plant.friction.torque(qd)
        return qd, np.linalg.solve(mdl.M(q, p), r)

    k1q, k1v = rhs(t, q, qd)
    k2q, k2v = rhs(t + h / 2, q + h / 2 * k1q, qd + h / 2 * k1v)
    k3q, k3v = rhs(t + h / 2, q + h / 2 * k2q, qd + h / 2 * k2v)
    k4q, k4v = rhs(t + h, q + h * k3q, qd + h * k3v)
    return q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q), qd + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)


@pytest.mark.parametrize("substeps", [1, 2, 3])
def test_plant_step_is_the_old_rk4_bit_for_bit(substeps):
    sc = load_scenario(builtin_path("rehab_experiment"))  # friction on
    master, *_ = build_sampled(sc, "proposed")
    plant = master.plant
    rng = np.random.default_rng(1)
    q, qd = initial_state(sc)["q_m"], rng.normal(0.0, 0.5, 2)
    tau, dt, t = rng.normal(0.0, 2.0, 2), 1e-3, 0.37
    new = plant.step(t, q, qd, tau, dt, substeps)
    h = dt / substeps
    old = (q, qd)
    for i in range(substeps):
        old = _old_rk4(plant, t + i * h, *old, tau, h)
    np.testing.assert_array_equal(new[0], old[0])
    np.testing.assert_array_equal(new[1], old[1])


def test_plant_senses_with_encoders_and_seeded_noise():
    sc = load_scenario(builtin_path("rehab_experiment"))
    master, *_ = build_sampled(sc, "proposed")
    plant = master.plant
    q = initial_state(sc)["q_m"] + 1e-5
    x, xd, _ = plant.task(0.0, q, np.zeros(2))
    a = plant.sense(np.random.default_rng(4), q, np.zeros(2), x, xd)
    b = plant.sense(np.random.default_rng(4), q, np.zeros(2), x, xd)
    assert isinstance(a, Measurement) and a.qd is None
    step = 2 * np.pi / sc.sensors.encoder_counts
    np.testing.assert_allclose(a.q / step, np.round(a.q / step), atol=1e-9)  # quantised (no joint noise)
    np.testing.assert_array_equal(a.x, b.x)  # the same seed, the same noise
    assert not np.array_equal(a.x, x)


# -- the controller protocol ------------------------------------------------------------------------
def test_both_controllers_honour_the_protocol_with_identical_torques():
    sc = as_sampled(load_scenario(builtin_path("contact_motion")))
    master, _, ctrl, _ = build_sampled(sc, "proposed")
    fast = CompiledSampledPEB.from_sampled(ctrl)
    x0 = initial_state(sc)
    q0 = x0["q_m"]
    x_start = master.plant.task(0.0, q0, np.zeros(2))[0]
    taus = []
    for c in (ctrl, fast):
        assert isinstance(c, SampledController) and c.dt == sc.timing.dt
        rng = np.random.default_rng(7)
        state = c.init(q0, x_start, x0["theta_hat_md"], x0["theta_hat_mk"])
        assert c.message(state).t_sent == 0.0
        out = []
        for k in range(100):
            meas = Measurement(q=q0 + rng.normal(0.0, 1e-3, 2), x=x_start + rng.normal(0.0, 1e-3, 2))
            peer = Message(x=x_start + 0.01, xd=rng.normal(0.0, 0.1, 2), t_sent=(k - 1) * c.dt)
            tau, state = c.step(k * c.dt, meas, peer, state)
            out.append(tau.copy())
            msg = c.message(state)
            assert msg.t_sent == k * c.dt and msg.x is not c.message(state).x  # copies
        taus.append(np.array(out))
    np.testing.assert_allclose(taus[1], taus[0], rtol=1e-11, atol=1e-11)


# -- timing, the engines and the entry point -------------------------------------------------------
def test_timing_objects_from_the_scenario():
    sc = load_scenario(builtin_path("rehab_experiment"))
    tm = timing_of(sc)
    assert isinstance(tm, SampledTiming) and tm.dt == sc.timing.dt and tm.substeps == sc.timing.substeps
    assert tm.steps(1.0) == round(1.0 / tm.dt)
    with pytest.raises(ValueError, match="divide the duration"):
        tm.steps(1.00005)
    cont = timing_of(load_scenario(builtin_path("free_motion")))
    assert isinstance(cont, ContinuousTiming) and cont.method == "DOP853"
    with pytest.raises(ValueError, match="substeps"):
        SampledTiming(dt=1e-3, substeps=0)


def test_signal_keys_are_the_public_names():
    assert [signal_key(f, "m", "operator") for f in ("q", "f", "theta_hat_d", "theta_hat_k", "theta_d", "V")] == [
        "q_m",
        "f_h",
        "theta_hat_md",
        "theta_hat_mk",
        "theta_md",
        "V_m",
    ]
    assert signal_key("f", "s", "environment") == "f_e"


def _sampled_run(sc, channel):
    return sampled_run(sc, channel, 0.2, seed=sc.sensors.seed)


def test_sampled_engine_takes_a_channel():
    sc = load_scenario(builtin_path("rehab_experiment"))
    ref = simulate(sc, "proposed", duration=0.2)
    one = _sampled_run(sc, OneSampleChannel(sc.timing.dt))
    for key, value in ref.signals.items():
        np.testing.assert_array_equal(one.signals[key], value, err_msg=key)
    ideal = _sampled_run(sc, IdealChannel())  # the slave sees the master's message of the same sample
    assert np.all(np.isfinite(ideal["x_s"])) and not np.array_equal(ideal["x_s"], ref["x_s"])


def test_entry_point_engines():
    sc = as_sampled(load_scenario(builtin_path("contact_motion")))
    numpy_run = simulate(sc, "proposed", duration=0.05)
    seen = []
    compiled = simulate(sc, "proposed", engine="compiled", duration=0.05, progress=seen.append)
    assert seen == [0.05] and compiled.meta["engine"] == "numba"
    assert set(compiled.signals) == set(numpy_run.signals)
    np.testing.assert_allclose(compiled["x_m"], numpy_run["x_m"], rtol=0, atol=1e-10)
    with pytest.raises(ValueError, match=r"engine must be one of \('numpy', 'compiled'\), got 'numba'"):
        simulate(sc, "proposed", engine="numba")
    with pytest.raises(ValueError, match=r"engine='compiled'.*as_sampled"):
        simulate(load_scenario(builtin_path("free_motion")), "proposed", engine="compiled")


def test_compiled_engine_has_the_one_sample_and_network_channels_only():
    from teleadapt.fast.engine import simulate_compiled

    sc = as_sampled(load_scenario(builtin_path("contact_motion")))
    with pytest.raises(
        ValueError, match=r"one-sample channel \(OneSampleChannel\) and NetworkChannel, got IdealChannel"
    ):
        simulate_compiled(sc, "proposed", duration=0.01, channel=IdealChannel())
    r = simulate_compiled(sc, "proposed", duration=0.01, channel=OneSampleChannel(sc.timing.dt))
    assert r.t[-1] == pytest.approx(0.01)


def test_realtime_example_reproduces_the_sampled_engine():
    """examples/realtime_loop.py, written on the public objects, is the engine's loop: the same error."""
    import runpy
    from pathlib import Path

    example = Path(__file__).resolve().parents[2] / "examples" / "realtime_loop.py"
    err = runpy.run_path(str(example))["main"](0.5)
    r = simulate(load_scenario(builtin_path("rehab_experiment")), "proposed", duration=0.5)
    assert err == float(np.linalg.norm(r["x_m"][-1] - r["x_s"][-1]))


def test_realtime_example_runs_a_three_joint_robot():
    import runpy
    from pathlib import Path

    example = Path(__file__).resolve().parents[2] / "examples" / "realtime_loop.py"
    err = runpy.run_path(str(example))["main"](0.1, "spatial3_free_motion")
    assert np.isfinite(err)
