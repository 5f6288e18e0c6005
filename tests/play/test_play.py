"""The playground's live session and server, without a browser (tests/play/test_play_browser.py drives one).

The live loop is the compiled loop's resumable form, so it is checked against the batch loop itself
(same samples, same numbers), then for what the page relies on: the hand moves the master and the slave
follows, the delay delays, settings are validated, a failed run is reported and can be reset.
"""

from __future__ import annotations

import dataclasses
import json
import re

import numpy as np
import pytest

from teleadapt.fast.engine import simulate_compiled
from teleadapt.play.geometry import ArmDrawing
from teleadapt.play.session import LiveSession, PlayError, default_scenario_path, load_play_scenario
from teleadapt.scenarios.catalog import builtin_path
from teleadapt.scenarios.schema import ScenarioError, load_scenario
from teleadapt.sim.build import resolve_scenario, side_models


@pytest.fixture(scope="module")
def playground():
    return load_scenario(default_scenario_path())


@pytest.fixture()
def session(playground):
    return LiveSession(playground)


@pytest.mark.parametrize("name", ["free_motion", "spatial3_free_motion"])
def test_drawn_tool_point_is_the_true_task_position(name):
    """The arm drawn from the chain ends where the true model's h(q) says the tool is (random poses)."""
    sc = resolve_scenario(load_scenario(builtin_path(name)))
    spec = sc.master
    values = spec.robot.values(spec.parameters)
    drawing = ArmDrawing(spec.robot.chain, values)
    model, _ = side_models(sc)
    from teleadapt.sim.build import _side_values

    p = model.parameter_vector(_side_values(spec, values))
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = rng.uniform(-np.pi, np.pi, spec.robot.n)
        pts = drawing.points(q)
        assert pts.shape == (spec.robot.n + 2, spec.robot.m)
        np.testing.assert_allclose(pts[-1], model.h(q, p), atol=1e-12)


def test_live_loop_is_the_batch_loop(free_motion):
    """Without the hand, the live loop's samples, in chunks of any size, are the compiled run's: the 1 kHz
    free motion (master and slave start 0.2 m apart) after 1.5 s is the same to rounding (1e-12)."""
    s = LiveSession(free_motion)
    sc = s.scenario  # sampled at 1 kHz, the operator's scripted force left out (the hand replaces it)
    assert np.linalg.norm(np.array(sc.master.x0) - np.array(sc.slave.x0)) > 0.1
    ref = simulate_compiled(sc, "proposed", duration=1.5)
    s.view(s.bm, s.sm, "hand_on")[:] = 0.0  # no hand: the loop the batch runs
    for chunk in (1, 7, 100, 392, 1000):
        s.advance(chunk)
    assert s.k == 1500
    np.testing.assert_allclose(s.view(s.bm, s.sm, "x_true"), ref["x_m"][-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(s.view(s.bs, s.ss, "x_true"), ref["x_s"][-1], rtol=0, atol=1e-12)
    # a run's last row is recorded after the controller's step at its last sample: 1499 here
    ref = simulate_compiled(sc, "proposed", duration=1.499)
    np.testing.assert_allclose(s.view(s.bs, s.ss, "theta_hat_k"), ref["theta_hat_sk"][-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(s.view(s.bm, s.sm, "theta_hat_d"), ref["theta_hat_md"][-1], rtol=0, atol=1e-12)


def test_the_hand_moves_the_master_and_the_slave_follows(session):
    """Rest stays rest; 5 cm of hand in y carries the master to within 2 mm of the hand's line of pull and
    the slave to within 2 mm of the master, in 3 s of simulated time."""
    x0 = session.x0_m.copy()
    session.advance(500)
    f = session.frame()
    assert np.linalg.norm(np.array(f["master"]["x"]) - x0) < 1e-12 and f["error"] < 1e-12
    session.set_hand(x0 + [0.0, 0.05])
    session.advance(3000)
    f = session.frame()
    x_m = np.array(f["master"]["x"])
    assert x_m[1] - x0[1] > 0.045, x_m
    assert f["error"] < 2e-3, f["error"]
    assert np.linalg.norm(np.array(f["f_h"])) < 5.0  # the hand's spring nearly relaxed: the master is there
    assert f["status"] == "running" and f["t"] == pytest.approx(3.5)


def test_the_wall_holds_the_slave_and_pushes_back(session):
    """The playground's wall lies 5 cm beyond the slave's start in +x: a hand 15 cm into it leaves the
    slave at the wall (penetration f/k, a few mm) with a positive contact force, and the master beyond."""
    wall = session.wall
    assert wall is not None and wall["axis"] == 0 and wall["side"] == 1.0
    assert wall["position"] == pytest.approx(session.x0_m[0] + 0.05)
    session.set_hand(session.x0_m + [0.15, 0.0])
    session.advance(4000)
    f = session.frame()
    x_s, x_m = np.array(f["slave"]["x"]), np.array(f["master"]["x"])
    assert f["contact"] is True and f["f_e"][0] > 5.0, f
    penetration = x_s[0] - wall["position"]
    assert 0.0 < penetration < 0.01, penetration
    assert x_m[0] > wall["position"] + 0.01  # the master goes on into the (virtual) wall
    session.set_hand(session.x0_m)  # and leaves it
    session.advance(4000)
    f = session.frame()
    assert f["contact"] is False and f["f_e"] == [0.0, 0.0]


def test_delay_delays_the_slave(playground):
    """With 200 ms each way the slave holds the master's message sent 200 samples ago, and a step of the
    hand reaches the slave later than with no delay."""
    moved = {}
    for delay in (0.0, 200.0):
        s = LiveSession(playground)
        s.apply("controller", "delay_robust")
        s.apply("delay_ms", delay)
        s.advance(100)
        s.set_hand(s.x0_m + [0.0, 0.05])
        s.advance(150)
        moved[delay] = s.frame()["slave"]["x"][1] - s.x0_m[1]
        if delay:
            assert s.delay_samples() == 200
            assert s.held[0] == s.k - 1 - 200  # the message of the sample 200 before the last one stepped
    assert moved[200.0] < 0.2 * moved[0.0], moved


def test_switching_the_controller_keeps_the_state_and_changes_the_law(session):
    """Baseline freezes the kinematic estimates from the moment it is selected; back to proposed they move."""
    session.set_hand(session.x0_m + [-0.05, 0.05])
    session.advance(500)
    session.apply("controller", "baseline")
    frozen = session.frame()["master"]["theta_hat_k"]
    t = session.t
    session.advance(1000)
    assert session.t == pytest.approx(t + 1.0)  # no reset
    assert session.frame()["master"]["theta_hat_k"] == frozen
    session.apply("controller", "proposed")
    session.set_hand(session.x0_m + [0.05, -0.05])
    session.advance(1000)
    assert session.frame()["master"]["theta_hat_k"] != frozen
    assert session.frame()["controller"] == "proposed"


@pytest.mark.parametrize(
    "field, value, words",
    [
        ("alpha", -3, "[0.05, 20]"),
        ("alpha", "abc", "must be a number"),
        ("K", float("nan"), "[1, 2000]"),
        ("delay_ms", 900, "[0, 500]"),
        ("L_k", True, "must be a number"),
        ("controller", "pid", "one of ['proposed', 'baseline', 'delay_robust']"),
        ("gain", 1.0, "unknown setting"),
    ],
)
def test_bad_settings_are_refused_with_the_field_and_range(session, field, value, words):
    before = dataclasses.asdict(session.settings)
    with pytest.raises(PlayError) as err:
        session.apply(field, value)
    assert err.value.field == field and words in err.value.message
    assert dataclasses.asdict(session.settings) == before


@pytest.mark.parametrize("x", [None, [0.1], [0.1, float("inf")], "left", [50.0, 0.0]])
def test_bad_hand_positions_are_refused(session, x):
    with pytest.raises(PlayError) as err:
        session.set_hand(x)
    assert err.value.field == "hand"


def test_good_settings_take_effect_in_the_buffers(session):
    """The scenario's gains stand until the page sets one; then it is value * I on both sides, kept by reset."""
    sc = session.scenario
    np.testing.assert_array_equal(session.view(session.bs, session.ss, "L_k"), np.ravel(sc.gains["L_sk"]))
    session.apply("alpha", "4.5")
    session.apply("K", 120)
    session.apply("L_k", 0)
    assert session.view(session.bm, session.sm, "alpha")[0] == 4.5
    assert session.view(session.bs, session.ss, "K")[0] == 120.0
    assert not session.view(session.bs, session.ss, "L_k").any()
    session.reset()
    assert session.view(session.bm, session.sm, "alpha")[0] == 4.5
    assert not session.view(session.bm, session.sm, "L_k").any()


def test_a_failed_run_is_reported_and_reset(session):
    """A state that is no longer finite stops the run with its time and cause; reset starts again."""
    session.advance(100)
    session.view(session.bs, session.ss, "qd")[:] = np.nan
    session.advance(100)
    f = session.frame()
    assert f["status"] == "failed" and "non-finite" in f["failure"] and "t = 0.1" in f["failure"]
    assert session.advance(100) == 0
    json.dumps(f, allow_nan=False)  # the page still gets a frame it can parse (JSON has no NaN)
    assert None in f["slave"]["theta_hat_k"] or None in f["f_e"] or None in sum(f["slave"]["points"], [])
    session.reset()
    assert session.status == "running" and session.k == 0
    session.advance(100)
    assert session.frame()["error"] < 1e-12


def test_a_scenario_the_playground_cannot_drive_is_named():
    with pytest.raises(ScenarioError) as err:
        load_play_scenario("no_such_scenario")
    assert err.value.field == "--scenario"
    sc = load_play_scenario("spatial3_free_motion")  # 3 task axes: two projections on the page
    s = LiveSession(sc)
    assert len(s.describe()["task_labels"]) == 3


# -- the server, through Starlette's test client (a real browser in test_play_browser.py) ------------------
@pytest.fixture(scope="module")
def client(playground):
    from starlette.testclient import TestClient

    from teleadapt.play.server import create_app

    app = create_app(lambda: LiveSession(playground), max_sessions=2)
    with TestClient(app) as c:
        yield c


def _next(ws, kind):
    """The next message of type ``kind``; every frame read is acknowledged, as the page does."""
    for _ in range(400):
        msg = ws.receive_json()
        if msg["type"] == "frame":
            ws.send_json({"type": "ack", "seq": msg["seq"]})
        if msg["type"] == kind:
            return msg
    raise AssertionError(f"no {kind} message")


def test_the_page_and_its_assets_are_served(client):
    page = client.get("/")
    assert page.status_code == 200 and "/static/play.js" in page.text
    for name, kind in (("play.js", "javascript"), ("play.css", "css")):
        r = client.get(f"/static/{name}")
        assert r.status_code == 200 and kind in r.headers["content-type"]
    for asset in ("/", "/static/play.js", "/static/play.css"):  # nothing fetched from elsewhere (no CDN)
        assert not re.search(r"(https?:)?//[a-z0-9.-]+\.[a-z]{2,}/", client.get(asset).text), asset
    assert client.get("/static/../session.py").status_code == 404
    assert client.get("/static/nothing.js").status_code == 404


def test_a_socket_gets_hello_frames_and_answers(client):
    with client.websocket_connect("/ws") as ws:
        hello = ws.receive_json()
        assert hello["type"] == "hello" and hello["scenario"] == "playground" and hello["wall"] is not None
        frame = _next(ws, "frame")
        assert frame["status"] == "running" and "rate_hz" in frame
        ws.send_text("not json")
        assert _next(ws, "error")["field"] == "message"
        ws.send_json({"type": "set", "field": "K", "value": -1})
        err = _next(ws, "error")
        assert err["field"] == "K" and "[1, 2000]" in err["message"]
        ws.send_json({"type": "set", "field": "delay_ms", "value": 50})
        assert _next(ws, "ok") == {"type": "ok", "field": "delay_ms", "value": 50.0}
        ws.send_json({"type": "ping", "id": 7, "t": 1.5})
        assert _next(ws, "pong") == {"type": "pong", "id": 7, "t": 1.5}
        ws.send_json({"type": "launch"})
        assert "unknown message type" in _next(ws, "error")["message"]
        assert _next(ws, "frame")["settings"]["delay_ms"] == 50.0


def test_sessions_beyond_the_limit_are_told_so(client):
    with client.websocket_connect("/ws") as a, client.websocket_connect("/ws") as b:
        assert a.receive_json()["type"] == "hello" and b.receive_json()["type"] == "hello"
        with client.websocket_connect("/ws") as c:
            msg = c.receive_json()
            assert msg["type"] == "full" and "at most 2 sessions" in msg["message"]
    with client.websocket_connect("/ws") as d:  # closed tabs free their places
        assert d.receive_json()["type"] == "hello"


# -- built-in scenarios the playground must run ---------------------------------------------------------
def test_the_camera_scenario_runs_with_the_hand_a_spring_in_the_arms_plane():
    """Example 3 measures the task in pixels, 806 px per metre of the master's plane (f beta / (z - f)): the
    hand is the same 300 N/m, 10 N s/m spring there, 300 / 806^2 N m/px^2 in image units (300 N m/px^2, a
    spring of 2e8 N/m, made the run non-finite at t = 0.002 s); 40 px (5 cm) of pull moves the master."""
    s = LiveSession(load_play_scenario("camera_free_motion"))
    s.advance(500)
    assert s.status == "running", s.failure
    c = 0.008 * 1.0e5 / (1.0 - 0.008)  # the master's camera: f beta / (z - f) [px/m]
    assert s.hand_k_task == pytest.approx(s.hand_k / c**2, rel=1e-12)
    assert s.hand_b_task == pytest.approx(s.hand_b / c**2, rel=1e-12)
    x0 = s.view(s.bm, s.sm, "x_true").copy()
    s.set_hand(x0 + [0.0, 40.0])
    s.advance(3000)
    f = s.frame()
    assert f["status"] == "running", f["failure"]
    assert f["master"]["x"][1] - x0[1] > 20.0, f["master"]["x"]


def test_contact_motion_keeps_its_parameterization_without_its_scripted_push():
    """The contact study's master estimates f_h1* l1 and f_h1* l2 (10 entries): the playground leaves the
    scripted push out of the plant (the hand is the operator) but keeps the parameters, so the file's own
    theta_hat_d0 stands and the run goes on."""
    sc = load_play_scenario("contact_motion")
    s = LiveSession(sc)
    assert s.view(s.bm, s.sm, "theta_hat_d").tolist() == list(sc.master.theta_hat_d0)
    assert not s.view(s.bm, s.sm, "force_amplitude").any() and not s.view(s.bm, s.sm, "force_constant").any()
    s.advance(1000)
    assert s.status == "running", s.failure


def test_the_pace_check_refuses_a_session_that_fails_at_once(playground):
    """A session that fails as soon as it runs has no pace to report: the check says why it failed."""
    from teleadapt.play.warmup import check_pace

    def failing():
        s = LiveSession(playground)
        s.view(s.bs, s.ss, "qd")[:] = np.nan
        return s

    with pytest.raises(PlayError) as err:
        check_pace(failing)
    assert "non-finite" in err.value.message and "t = 0.0" in err.value.message, err.value.message
