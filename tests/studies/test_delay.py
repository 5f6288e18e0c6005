"""Communication delay, jitter and loss (issue 13): the channel models, the scenario's ``[channel]``
section, what each side receives and when (``received_age``)."""

import dataclasses

import numpy as np
import pytest

from checks import reproduce_cli, sampled_run
from teleadapt.scenarios.catalog import builtin_path
from teleadapt.scenarios.schema import ChannelSpec, ScenarioError, load_scenario, parse_scenario
from teleadapt.sim.build import build_sides
from teleadapt.sim.channel import NetworkChannel, OneSampleChannel, channel_of
from teleadapt.sim.run import simulate
from teleadapt.sim.signals import Message

DT = 1e-3


def _stream(ch, samples, tag="m"):
    """Send a message per sample from ``tag``; the ``t_sent`` the peer holds at each sample (-1: primed)."""
    ch.reset()
    ch.prime(tag, Message(np.array([-1.0]), np.zeros(1), t_sent=-DT))
    peer = "s" if tag == "m" else "m"
    held = []
    for k in range(samples):
        held.append(ch.receive(k * DT, peer).t_sent)
        ch.send(k * DT, tag, Message(np.array([float(k)]), np.zeros(1), t_sent=k * DT))
    return np.round(np.array(held) / DT).astype(int)


def _expected(offsets):
    """The newest send index delivered by each sample, from a schedule (-1 before anything)."""
    out, best = [], -1
    arrivals: dict[int, int] = {}
    for k, d in enumerate(offsets):
        best = max(best, arrivals.pop(k, -1))
        out.append(best)
        if d >= 0:
            arrivals[k + d] = max(arrivals.get(k + d, -1), k)
    return np.array(out)


@pytest.mark.parametrize(("delay", "samples"), [(0.2, 200), (0.05, 50), (0.0105, 11)])
def test_delay_line_returns_exactly_what_was_sent_T_earlier(delay, samples):
    held = _stream(NetworkChannel(DT, delay=delay), 600)
    k = np.arange(600)
    np.testing.assert_array_equal(held[samples:], k[samples:] - samples)  # T = samples * dt (a part rounds up)
    assert np.all(held[:samples] == -1)  # before: the message the peer made at initialisation


def test_delays_differ_per_direction_and_zero_is_the_one_sample_channel():
    ch = NetworkChannel(DT, delay=0.03, delay_slave_to_master=0.1)
    assert np.all(ch.schedule(50, "m") == 30) and np.all(ch.schedule(50, "s") == 100)
    np.testing.assert_array_equal(_stream(NetworkChannel(DT), 100), _stream(OneSampleChannel(DT), 100))


def test_loss_holds_the_last_packet_received():
    ch = NetworkChannel(DT, delay=0.005, loss=0.3, seed=4)
    offsets = ch.schedule(2000, "m")
    lost = offsets < 0
    assert 0.25 < lost.mean() < 0.35
    held = _stream(ch, 2000)
    np.testing.assert_array_equal(held, _expected(offsets))
    k = np.flatnonzero(lost)[5]
    assert held[k + 5] < k  # where the lost packet would have arrived, an older one is held


def test_an_out_of_order_packet_never_replaces_a_newer_one():
    ch = NetworkChannel(DT, delay=0.0, jitter=0.05, loss=0.05, seed=1)
    offsets = ch.schedule(3000, "s")
    k = np.arange(3000)
    assert np.any(np.diff(k + offsets) < 0)  # packets do overtake each other
    held = _stream(ch, 3000, tag="s")
    assert np.all(np.diff(held) >= 0)  # the newest by send time is kept
    np.testing.assert_array_equal(held, _expected(offsets))


def test_bursty_loss_has_its_rate_and_burst_length():
    offsets = NetworkChannel(DT, loss=0.05, burst=8.0, seed=2).schedule(200_000, "m")
    lost = offsets < 0
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, lost.astype(int), 0])))[::2]
    assert lost.mean() == pytest.approx(0.05, rel=0.15)
    assert runs.mean() == pytest.approx(8.0, rel=0.15)
    bern = NetworkChannel(DT, loss=0.05, seed=2).schedule(200_000, "m") < 0
    runs_b = np.diff(np.flatnonzero(np.diff(np.r_[0, bern.astype(int), 0])))[::2]
    assert runs_b.mean() < 1.2


@pytest.mark.parametrize("burst", [50.0, 1e6])
def test_a_burst_longer_than_the_run_still_loses_the_loss_rate(burst):
    """The chain starts in its stationary state (bad with probability loss), so every packet is lost with
    probability loss, however short the run; it started good, and with burst 1e6 a 100-sample run lost
    nothing."""
    lost = np.array([NetworkChannel(DT, loss=0.2, burst=burst, seed=s).schedule(100, "m") < 0 for s in range(2000)])
    assert lost.mean() == pytest.approx(0.2, abs=0.05)  # 2000 runs: the standard error is below 0.01
    assert lost[:, 0].mean() == pytest.approx(0.2, abs=0.05)  # the first packet too


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"burst": 4.0}, r"burst \(4\) is the mean length of a run of lost packets: it needs loss > 0"),
        ({"loss": 0.9, "burst": 2.0}, r"burst must be >= loss / \(1 - loss\) = 9 packets with loss = 0.9"),
    ],
)
def test_a_burst_the_chain_cannot_honour_is_refused(kw, message):
    with pytest.raises(ValueError, match=message):
        NetworkChannel(DT, **kw)


def test_schedules_are_seeded_and_do_not_depend_on_the_run_length():
    a = NetworkChannel(DT, delay=0.01, jitter=0.02, loss=0.1, burst=3.0, seed=7)
    b = NetworkChannel(DT, delay=0.01, jitter=0.02, loss=0.1, burst=3.0, seed=7)
    np.testing.assert_array_equal(a.schedule(500, "m"), b.schedule(2000, "m")[:500])
    assert not np.array_equal(a.schedule(500, "m"), a.schedule(500, "s"))
    c = NetworkChannel(DT, delay=0.01, jitter=0.02, loss=0.1, burst=3.0, seed=8)
    assert not np.array_equal(a.schedule(500, "m"), c.schedule(500, "m"))


def test_time_varying_delay_is_bounded_and_follows_its_sinusoid():
    ch = NetworkChannel(DT, delay=0.1, variation=0.05, variation_period=2.0)
    d = ch.schedule(4000, "m") * DT
    t = np.arange(4000) * DT
    assert np.all(np.abs(d - (0.1 + 0.05 * np.sin(np.pi * t))) < DT + 1e-12)
    with pytest.raises(ValueError, match="rate"):
        NetworkChannel(DT, delay=0.5, variation=0.5, variation_period=1.0)


def _run(sc, channel, duration=0.3):
    return sampled_run(sc, channel, duration, seed=sc.sensors.seed)


def test_zero_delay_reproduces_todays_results():
    sc = load_scenario(builtin_path("rehab_experiment"))
    ref = _run(sc, OneSampleChannel(sc.timing.dt))
    net = _run(sc, NetworkChannel(sc.timing.dt))
    for key, value in ref.signals.items():
        np.testing.assert_allclose(net.signals[key], value, rtol=0, atol=1e-12, err_msg=key)
    entry = simulate(sc, "proposed", duration=0.3)  # the scenario's (absent) [channel]: the same run
    for key, value in ref.signals.items():
        np.testing.assert_allclose(entry.signals[key], value, rtol=0, atol=1e-12, err_msg=key)


def test_received_age_per_side():
    sc = load_scenario(builtin_path("rehab_experiment"))
    sc = dataclasses.replace(sc, channel=ChannelSpec(delay_ms=20.0, delay_ms_slave_to_master=50.0))
    r = simulate(sc, "proposed", duration=0.3)
    age_m, age_s, t = r["received_age_m"][:, 0], r["received_age_s"][:, 0], r.t
    np.testing.assert_allclose(age_s[t >= 0.02], 0.02, atol=1e-12)  # the slave hears the master 20 ms late
    np.testing.assert_allclose(age_m[t >= 0.05], 0.05, atol=1e-12)
    np.testing.assert_allclose(age_m[t < 0.05], t[t < 0.05], atol=1e-12)  # the primed message, made at 0
    assert r.meta["channel"]["delay_ms_slave_to_master"] == 50.0
    assert isinstance(channel_of(sc.channel, sc.timing.dt), NetworkChannel)


def _doc(name="rehab_experiment"):
    import tomllib

    return tomllib.loads(builtin_path(name).read_text())


@pytest.mark.parametrize(
    ("channel", "field", "message"),
    [
        ({"delay": 5}, "channel.delay", "unknown field"),
        ({"delay_ms": -1}, "channel.delay_ms", ">= 0"),
        ({"delay_ms": 2e4}, "channel.delay_ms", "<= 10000"),
        ({"loss": 1.0}, "channel.loss", r"\[0, 1\)"),
        ({"burst": 0.5, "loss": 0.1}, "channel.burst", ">= 1"),
        ({"burst": 4}, "channel.burst", "is given without channel.loss"),
        ({"burst": 4, "loss": 0.0}, "channel.burst", "is given without channel.loss"),
        ({"burst": 2, "loss": 0.9}, "channel.burst", "must be >= 9 packets with channel.loss = 0.9"),
        ({"delay_ms": 10, "variation_ms": 20}, "channel.variation_ms", "cannot be negative"),
        ({"delay_ms": 500, "variation_ms": 500, "variation_period_s": 1}, "channel.variation_period_s", "rate"),
        ({"seed": -1}, "channel.seed", "integer >= 0"),
    ],
)
def test_channel_section_errors_name_the_field(channel, field, message):
    doc = _doc()
    doc["channel"] = channel
    with pytest.raises(ScenarioError, match=message) as exc:
        parse_scenario(doc)
    assert exc.value.field == field


def test_channel_section_needs_sampled_timing():
    doc = _doc("free_motion")
    doc["channel"] = {"delay_ms": 100}
    with pytest.raises(ScenarioError, match="timing.policy = 'sampled'") as exc:
        parse_scenario(doc)
    assert exc.value.field == "channel"
    doc = _doc()
    doc["channel"] = {"delay_ms": 100, "jitter_ms": 10, "loss": 0.05, "burst": 4}
    sc = parse_scenario(doc)
    assert sc.channel == ChannelSpec(100.0, 100.0, 0.0, 10.0, 10.0, 0.05, 4.0, 0)


def _reproduce(*args):
    return reproduce_cli(*args)


def test_reproduce_delay_options_override_the_channel(tmp_path):
    import json

    out = tmp_path / "out"
    proc = _reproduce(
        "--out", str(out), "--scenario", "free_motion", "--duration", "0.3", "--delay", "100", "--jitter", "5",
        "--loss", "0.05", "--controllers", "proposed",
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert list(metrics) == ["free_motion/proposed"]
    r = __import__("teleadapt").sim.result.Result.load(out / "free_motion_proposed.csv")
    assert np.max(r["received_age_m"]) >= 0.1 and np.min(r["received_age_m"][r.t >= 0.2]) >= 0.1
    bad = _reproduce("--out", str(tmp_path / "x"), "--scenario", "free_motion", "--loss", "1.5")
    assert bad.returncode == 2 and "--loss: must lie in [0, 1)" in bad.stderr
    bad = _reproduce("--out", str(tmp_path / "x"), "--scenario", "free_motion", "--controllers", "nope")
    assert bad.returncode == 2 and "--controllers: unknown controller 'nope'" in bad.stderr


# -- the delay-robust law on runs (issue 13, item 3) ------------------------------------------------------
def _delay_run(controller, duration=None, **channel):
    """A 20 s run of delay_free_motion over ``channel``, on the compiled engine (it agrees with the NumPy
    one under delay: test_both_engines_agree_under_delay, on the same scenario)."""
    sc = load_scenario(builtin_path("delay_free_motion"))
    if channel:
        sc = dataclasses.replace(sc, channel=ChannelSpec(**channel))
    return simulate(sc, controller, duration=duration, engine="compiled")


def _settles_below_1mm(r):
    """The time from which ``||x_m - x_s||`` stays below 1 mm to the end, None if it is above at the end."""
    above = np.flatnonzero(r.position_error >= 1e-3)
    if above.size and above[-1] == r.t.size - 1:
        return None
    return 0.0 if not above.size else float(r.t[above[-1] + 1])


@pytest.mark.parametrize(
    "channel",
    [
        {"delay_ms": 200.0, "delay_ms_slave_to_master": 200.0},
        {"delay_ms": 500.0, "delay_ms_slave_to_master": 500.0},
        {"jitter_ms": 50.0, "loss": 0.05, "seed": 3},
    ],
    ids=["200ms", "500ms", "jitter50ms_loss5pc"],
)
def test_delay_robust_free_motion_error_falls_below_1mm_and_stays(channel):
    r = _delay_run("delay_robust", **channel)
    t_settle = _settles_below_1mm(r)
    assert t_settle is not None and t_settle < 15.0, t_settle
    assert np.all(np.isfinite(r["tau_m"])) and np.all(np.isfinite(r["tau_s"]))
    assert r.position_error[-1] < 1e-5  # and it goes on falling
    age = r["received_age_m"][:, 0]
    assert age.max() >= channel.get("delay_ms", 0.0) / 1000.0


def test_the_papers_law_under_200ms_delay_stops_with_a_clear_message():
    """Measured (docs/delay.md): the printed law, fed the late peer velocity and its filtered difference as
    the peer acceleration (the scenario's reading), diverges."""
    from teleadapt.sim.closed_loop import SimulationError

    with pytest.raises(SimulationError, match="became non-finite") as exc:
        _delay_run("proposed")
    assert exc.value.result is not None and 5.0 < exc.value.time < 20.0
    early = exc.value.result
    assert np.all(np.isfinite(early["x_m"]))  # what it recorded before the failure is finite


@pytest.mark.parametrize(("T_ms", "T_sm"), [(200.0, 200.0), (100.0, 300.0)])
def test_krasovskii_functional_decreases_along_delay_robust_runs(T_ms, T_sm):
    """docs/delay.md's functional L along a run: non-increasing, and dL within its bound (to the sampled
    loop's discretisation, 1e-3 of L(0))."""
    from teleadapt.analysis.delay import krasovskii

    sc = load_scenario(builtin_path("delay_free_motion"))
    sc = dataclasses.replace(sc, channel=ChannelSpec(delay_ms=T_ms, delay_ms_slave_to_master=T_sm))
    r = simulate(sc, "delay_robust", duration=10.0, engine="compiled")  # the engines agree under delay (below)
    k = krasovskii(sc, r, T_ms / 1000.0, T_sm / 1000.0)
    L, bound = k["L"], k["bound"]
    assert np.all(bound <= 0.0)  # alpha (T_ms + T_sm) = 0.1 < 1
    assert np.max(np.diff(L)) <= 1e-9 * L[0]
    integral = 0.5 * (bound[1:] + bound[:-1]) * np.diff(k["t"])
    assert np.max(np.diff(L) - integral) < 1e-3 * L[0]
    assert L[-1] < 0.05 * L[0] and np.max(k["W"]) > 0.0


def test_the_papers_lyapunov_function_grows_under_delay():
    """Its V of (32) (recorded with the peers' present positions) is not non-increasing once T = 200 ms."""
    from teleadapt.sim.closed_loop import SimulationError

    with pytest.raises(SimulationError) as exc:
        _delay_run("proposed")
    V = exc.value.result["V"][:, 0]
    low = int(np.argmin(V))  # about 10 s: V falls, then grows until the run goes non-finite (16 s)
    assert 0 < low < V.size - 1 and np.max(V[low:]) > 2.0 * V[low]


# -- the compiled engine (issue 13: both engines agree under delay) ---------------------------------------
@pytest.mark.parametrize(
    ("controller", "channel"),
    [
        ("delay_robust", {"delay_ms": 200.0, "delay_ms_slave_to_master": 50.0}),
        ("delay_robust", {"delay_ms": 20.0, "jitter_ms": 50.0, "loss": 0.05, "burst": 3.0, "seed": 5}),
        (
            "proposed",
            {
                "delay_ms": 100.0,
                "delay_ms_slave_to_master": 80.0,
                "variation_ms": 50.0,
                "variation_period_s": 2.0,
                "loss": 0.05,
            },
        ),
        ("proposed", {}),
        ("delay_robust", {"delay_ms": 200.0, "delay_ms_slave_to_master": 200.0, "contact": True}),
    ],
    ids=["asymmetric", "jitter_bursty_loss", "varying_bernoulli", "one_sample", "contact_200ms"],
)
def test_both_engines_agree_under_delay(controller, channel):
    from teleadapt.delay_study import study_scenarios
    from teleadapt.fast.engine import simulate_compiled

    channel = dict(channel)
    if channel.pop("contact", False):
        sc = study_scenarios()["contact"]  # contact_motion at 1 kHz, as the study runs it
    else:
        sc = load_scenario(builtin_path("delay_free_motion"))
    sc = dataclasses.replace(sc, channel=ChannelSpec(**channel) if channel else ChannelSpec())
    ref = simulate(sc, controller, duration=2.0)
    fast = simulate_compiled(sc, controller, duration=2.0)
    assert set(fast.signals) == set(ref.signals)
    np.testing.assert_array_equal(fast["received_age_m"], ref["received_age_m"])
    np.testing.assert_array_equal(fast["received_age_s"], ref["received_age_s"])
    for key in ("x_m", "x_s", "tau_m", "tau_s", "theta_hat_mk", "theta_hat_sd"):
        np.testing.assert_allclose(fast[key], ref[key], rtol=0, atol=1e-9, err_msg=key)


# -- the delay study (issue 13, item 4) --------------------------------------------------------------------
def test_delay_study_writes_its_table_figures_and_verdict(tmp_path):
    import json

    out = tmp_path / "study"
    proc = _reproduce("--out", str(out), "--scenario", "delay_study", "--duration", "1")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads((out / "delay_study.json").read_text())
    from teleadapt.delay_study import CASES, CONTROLLERS, MOTIONS, READINGS

    assert READINGS == ("filtered", "zero") and doc["peer_acceleration"] == list(READINGS)
    expected = {f"{m}/{c}/{k}/{a}" for m in MOTIONS for c in CASES for k in CONTROLLERS for a in READINGS}
    assert set(doc["runs"]) == expected
    assert all(e["peer_acceleration"] == key.rsplit("/", 1)[1] for key, e in doc["runs"].items())
    report = (out / "report.md").read_text()
    assert "## Where the paper's law stops converging (as measured)" in report
    for label in ("proposed, ẍ_peer filtered", "proposed, ẍ_peer zero"):  # each column names its reading
        assert report.count(label) >= len(MOTIONS), label
    assert "delay_study_error.png" in report and (out / "delay_study_error.png").stat().st_size > 0
    assert (out / "delay_study_200ms.png").stat().st_size > 0
    run = doc["runs"]["free/200 ms/delay_robust/zero"]
    assert run["status"] == "ok" and run["max_received_age_s"] == pytest.approx(0.2)
    bad = _reproduce("--out", str(tmp_path / "x"), "--scenario", "delay_study", "--delay", "10")
    assert bad.returncode == 2 and "the delay study sets its own channels" in bad.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ("--scenario", "delay_study", "--peer-acceleration", "exact"),
            "--peer-acceleration: unknown reading 'exact'; choose from filtered, zero",
        ),
        (
            ("--scenario", "delay_study", "--peer-acceleration", "zero,zero"),
            "--peer-acceleration: 'zero' is given twice",
        ),
        (("--scenario", "delay_study", "--peer-acceleration", ","), "--peer-acceleration: give at least one"),
        (("--scenario", "free_motion", "--peer-acceleration", "zero"), "--peer-acceleration: only the delay study"),
    ],
    ids=["unknown", "twice", "empty", "not_the_study"],
)
def test_delay_study_peer_acceleration_option_refuses_bad_readings(tmp_path, args, message, capsys):
    from teleadapt.cli import main

    assert main(["reproduce", "--quiet", "--out", str(tmp_path / "x"), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err  # one line, no traceback
    assert not (tmp_path / "x").exists()


def test_delay_study_runs_the_readings_the_option_names(tmp_path):
    """``--peer-acceleration zero`` runs that reading alone, and the report names no other."""
    import json

    from teleadapt.cli import main

    out = tmp_path / "study"
    argv = ["reproduce", "--quiet", "--out", str(out), "--scenario", "delay_study", "--duration", "0.2"]
    assert main([*argv, "--controllers", "proposed", "--peer-acceleration", "zero"]) == 0
    doc = json.loads((out / "delay_study.json").read_text())
    assert doc["peer_acceleration"] == ["zero"] and doc["runs"]
    assert all(key.endswith("/proposed/zero") and e["peer_acceleration"] == "zero" for key, e in doc["runs"].items())
    report = (out / "report.md").read_text()
    assert "proposed, ẍ_peer zero" in report and "ẍ_peer filtered" not in report.split("## Figures")[0]


def test_papers_law_at_200ms_diverges_with_the_filtered_peer_acceleration_and_settles_without():
    """Issue 26, item 5 (docs/delay.md): "stops converging from 20 ms" belongs to the filtered reading of
    ẍ_peer; with the term left out the same law settles at 200 ms (measured: below 1 mm from 20.3 s, where
    the filtered reading diverges at 16.2 s).  The study's verdict names the reading of each statement."""
    from teleadapt.delay_study import run_case, run_key, study_scenarios, verdict, with_peer_acceleration

    sc = study_scenarios(25.0)["free"]
    channel = ChannelSpec(delay_ms=200.0, delay_ms_slave_to_master=200.0)
    results = {}
    for reading in ("filtered", "zero"):
        entry, _ = run_case(with_peer_acceleration(sc, reading), "proposed", channel)
        assert entry["peer_acceleration"] == reading
        results[run_key("free", "200 ms", "proposed", reading)] = entry
    filtered, zero = results["free/200 ms/proposed/filtered"], results["free/200 ms/proposed/zero"]
    assert filtered["status"] == "diverged" and 10.0 < filtered["time_s"] < 20.0
    assert zero["status"] == "ok" and zero["settling_time_s"] < 25.0 and zero["final_position_error"] < 1e-3
    said = {r: verdict(results, "free", "proposed", r) for r in ("filtered", "zero")}
    assert (
        "ẍ_peer filtered" in said["filtered"] and f"200 ms (diverged at {filtered['time_s']:.3g} s)" in said["filtered"]
    )
    assert "ẍ_peer zero" in said["zero"] and "stays there at 200 ms" in said["zero"]


def test_delay_robust_does_not_read_the_peer_acceleration():
    """``delay_robust`` feeds no peer acceleration forward: its runs are the same under both readings, so
    the study's two columns of it agree (docs/delay.md)."""
    from teleadapt.delay_study import CASES, study_scenarios, with_peer_acceleration
    from teleadapt.fast.engine import simulate_compiled

    sc = dataclasses.replace(study_scenarios(2.0)["free"], channel=CASES["200 ms"])
    a, b = (simulate_compiled(with_peer_acceleration(sc, r), "delay_robust") for r in ("filtered", "zero"))
    for key in ("x_m", "x_s", "tau_m", "tau_s", "theta_hat_mk"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    with pytest.raises(ValueError, match="peer_acceleration: unknown reading 'exact'; choose from filtered, zero"):
        with_peer_acceleration(sc, "exact")


def test_delay_robust_kinematic_update_is_local_and_ignores_the_peer():
    """Its kinematic update is 2 L_k Y_k^T K (xd - J_hat qd): the same whatever the peer's (late) signals,
    zero at the true kinematics, and a descent direction of |theta_tilde_k|^2_{L_k^-1} (docs/delay.md)."""
    sc = load_scenario(builtin_path("contact_motion"))
    master, _ = build_sides(sc, "delay_robust")
    law, mdl = master.controller, master.plant.model
    assert law.kinematic_update == "prediction"
    p = master.plant.p_at(0.0)
    th_k, th_d = mdl.theta_k(p), np.asarray(sc.master.theta_hat_d0, float)
    q, qd = np.array([0.3, 1.2]), np.array([0.4, -0.7])
    x, xd = mdl.h_k(q, th_k), mdl.J_k(q, th_k) @ qd  # true task signals
    th_hat = np.array([1.0, 0.8])
    rates = []
    for x_p, xd_p in ((x, xd), (x + 0.1, xd - 2.0), (np.zeros(2), np.zeros(2))):
        rates.append(law.prepare(q, qd, x, xd, x_p, xd_p, th_d, th_hat).theta_hat_k_dot.copy())
    np.testing.assert_array_equal(rates[1], rates[0])
    np.testing.assert_array_equal(rates[2], rates[0])
    g = law.gains
    assert (th_k - th_hat) @ np.linalg.solve(g.L_k, -rates[0]) < 0.0  # d/dt |theta_tilde|^2 < 0
    np.testing.assert_allclose(law.prepare(q, qd, x, xd, x, xd, th_d, th_k).theta_hat_k_dot, 0.0, atol=1e-12)


@pytest.mark.parametrize(
    "channel",
    [
        ChannelSpec(delay_ms=500.0, delay_ms_slave_to_master=500.0),
        ChannelSpec(jitter_ms=50.0, loss=0.05, seed=1),
    ],
    ids=["500ms", "jitter50ms_loss5pc"],
)
def test_delay_robust_in_contact_stays_bounded_and_tracks(channel):
    """Contact motion (the study's 1 kHz contact_motion, 60 s, no projection): bounded, the task error
    within the measured envelope (docs/delay.md: final 10-11 mm, RMS 14 mm, peak 29-31 mm), the kinematic
    estimates converging to the true link lengths, |theta_tilde_k|_{L_k^-1} non-increasing along the run."""
    from teleadapt.delay_study import run_case, study_scenarios

    sc = study_scenarios()["contact"]
    entry, r = run_case(sc, "delay_robust", channel)
    assert entry["status"] == "ok"
    for key in ("tau_m", "tau_s", "x_m", "x_s"):
        assert np.all(np.isfinite(r[key])), key
    assert entry["final_position_error"] < 0.015 and entry["rms_position_error"] < 0.016
    assert np.max(r.position_error) < 0.035
    for tag, side in zip(("mk", "sk"), build_sides(sc, "delay_robust"), strict=True):
        d = r[f"theta_hat_{tag}"] - 0.5  # true link lengths 0.5 m
        norm = np.einsum("ij,jk,ik->i", d, np.linalg.inv(side.controller.gains.L_k), d)
        assert np.max(np.diff(norm)) <= 1e-6 * norm[0], tag
        assert np.max(np.abs(d[-1])) < 1e-3, tag


@pytest.mark.parametrize("delay_ms", [200.0, 500.0])
def test_delay_robust_in_contact_with_a_constant_force_converges(delay_ms):
    """With a constant f_h* the paper's parameterisation of contact is exact and docs/delay.md's argument
    covers contact: measured, the task error settles below 1 mm (about 10 s) and goes on to zero."""
    from teleadapt.delay_study import run_case, study_scenarios

    sc = study_scenarios()["contact, constant force"]
    entry, r = run_case(sc, "delay_robust", ChannelSpec(delay_ms=delay_ms, delay_ms_slave_to_master=delay_ms))
    assert entry["status"] == "ok" and entry["settling_time_s"] < 15.0
    assert entry["final_position_error"] < 1e-9
    assert np.ptp(r["x_m"][:, 0]) > 0.05  # the operator does push the pair (about 0.1 m along x)


def test_krasovskii_functional_decreases_in_contact_with_a_constant_force():
    """docs/delay.md, "Contact": with a constant f_h* the functional covers contact; along the compiled
    contact run at 500 ms it is non-increasing and within its bound; with the scenario's time-varying force
    it is not monotone (measured: steps up to +7e-4 L(0))."""
    from teleadapt.analysis.delay import krasovskii
    from teleadapt.delay_study import study_scenarios
    from teleadapt.fast.engine import simulate_compiled

    scs = study_scenarios()
    far = ChannelSpec(delay_ms=500.0, delay_ms_slave_to_master=500.0)
    sc = dataclasses.replace(scs["contact, constant force"], channel=far)
    k = krasovskii(sc, simulate_compiled(sc, "delay_robust"), 0.5, 0.5)
    L, bound = k["L"], k["bound"]
    assert np.all(bound <= 0.0) and np.max(np.diff(L)) <= 1e-9 * L[0]
    integral = 0.5 * (bound[1:] + bound[:-1]) * np.diff(k["t"])
    assert np.max(np.diff(L) - integral) < 1e-9 * L[0]
    assert L[-1] < 0.1 * L[0]
    sc = dataclasses.replace(scs["contact"], channel=far)
    L = krasovskii(sc, simulate_compiled(sc, "delay_robust"), 0.5, 0.5)["L"]
    assert np.max(np.diff(L)) > 1e-5 * L[0]


def test_delay_robust_settles_under_time_varying_delay_on_the_compiled_engine():
    from teleadapt.delay_study import CASES, run_case, study_scenarios

    entry, r = run_case(study_scenarios()["free"], "delay_robust", CASES["100 +- 50 ms, period 2 s"])
    assert entry["status"] == "ok" and entry["settling_time_s"] < 15.0 and entry["final_position_error"] < 1e-6
    age = r["received_age_s"][:, 0]
    assert 0.15 <= age.max() <= 0.151 and age[r.t > 1.0].min() <= 0.051  # 100 +- 50 ms, in whole samples


def test_a_channel_at_another_period_is_refused():
    from teleadapt.fast.engine import simulate_compiled

    sc = load_scenario(builtin_path("rehab_experiment"))
    with pytest.raises(ValueError, match="differs from the controllers' timing.dt"):
        _run(sc, NetworkChannel(2 * sc.timing.dt, delay=0.01), duration=0.01)
    with pytest.raises(ValueError, match="differs from timing.dt"):
        simulate_compiled(sc, "proposed", duration=0.01, channel=NetworkChannel(2 * sc.timing.dt))


def test_reproduce_loss_zero_drops_the_scenarios_bursts():
    from types import SimpleNamespace

    from teleadapt.reproduce import _with_channel

    sc = load_scenario(builtin_path("rehab_experiment"))
    sc = dataclasses.replace(sc, channel=ChannelSpec(delay_ms=20.0, delay_ms_slave_to_master=20.0, loss=0.1, burst=4))
    plain = _with_channel(sc, SimpleNamespace(delay=None, jitter=None, loss=0.0)).channel
    assert plain.loss == 0.0 and plain.burst is None and plain.delay_ms == 20.0
