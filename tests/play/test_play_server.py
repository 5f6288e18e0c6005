"""The playground's server under load and abuse: the real ``teleadapt play`` and raw WebSocket tabs.

A page slower than the server, a server paused for 0.3 s, a tab that floods, sockets that never read,
pages of other sites, values no page sends: each must leave the other tabs served in real time with
fresh frames, and the log without a traceback (checked once more when the module's server stops).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request

import pytest
from websockets.exceptions import ConnectionClosed, InvalidStatus

from play_live import COMPILE_S, LiveServer, Tab

COMPILE_WAIT = 30.0  # [s] for a session's hello once the server is ready (it is, in these tests)


@pytest.fixture(scope="module")
def server():
    srv = LiveServer()  # four places (the default --max-sessions)
    srv.wait_ready()
    yield srv
    log = srv.stop()
    assert "Traceback" not in log, log


def _frames_for(tab: Tab, seconds: float) -> list[tuple[float, dict]]:
    """Every frame read in the next ``seconds`` [s], with the wall-clock time it was read."""
    out, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        msg = tab.recv()
        if msg["type"] == "frame":
            out.append((time.monotonic(), msg))
    return out


def test_the_address_comes_at_once_and_the_page_says_it_is_compiling(tmp_path):
    """On a cold cache (a fresh cache folder: a minute of compiling ahead) the address is printed and the
    page served within seconds; a tab is told what is being prepared and for how long; Ctrl-C during the
    compile stops cleanly."""
    srv = LiveServer(env={"TELEADAPT_CACHE_DIR": str(tmp_path)})
    try:
        assert srv.url_after < 15.0, srv.log
        with urllib.request.urlopen(srv.url, timeout=10) as page:
            assert page.status == 200
        with Tab(srv) as tab:
            first, second = tab.recv(), tab.recv()
        for msg in (first, second):
            assert msg["type"] == "compiling", msg
            assert 1 <= msg["step"] <= msg["steps"] == 4 and msg["stage"] and msg["elapsed_s"] >= 0.0
        assert second["elapsed_s"] > first["elapsed_s"]  # progress, not a frozen message
        assert "preparing" in srv.log
    finally:
        log = srv.stop()
    assert "stopped" in log and "Traceback" not in log, log


def test_a_slow_page_gets_fresh_frames_and_prompt_answers(server):
    """A tab that takes 50 ms over every message (the server sends 60 frames a second) gets the newest
    frame, not a queue: its pings come back within 0.5 s and what it shows lags the wall clock by less
    than 0.5 s, after 3 s of reading slowly."""
    with Tab(server) as tab:
        tab.hello()
        t0_wall, f0 = time.monotonic(), tab.next("frame")
        rtts, last, reads = [], f0, 0
        while time.monotonic() < t0_wall + 3.0:
            if reads % 4 == 0:
                tab.send({"type": "ping", "id": reads, "t": time.monotonic() * 1e3})
            msg = tab.recv()
            reads += 1
            if msg["type"] == "pong":
                rtts.append(time.monotonic() * 1e3 - msg["t"])
            elif msg["type"] == "frame":
                last = msg
            time.sleep(0.05)
        lag = (time.monotonic() - t0_wall) - (last["t"] - f0["t"])
    assert len(rtts) >= 10 and max(rtts) < 500.0, rtts
    assert lag < 0.5, lag


def test_a_paused_server_does_not_run_faster_than_real_time_after(server):
    """The server stopped for 0.3 s (SIGSTOP) drops the backlog beyond 0.1 s: over the next 1.5 s the
    simulated time runs with the wall clock (within 10 %), and ``realtime`` is claimed only at 1 kHz +-2 %."""
    with Tab(server) as tab:
        dt = 1.0 / tab.hello()["rate_hz"]
        _frames_for(tab, 0.3)
        os.kill(server.proc.pid, signal.SIGSTOP)
        time.sleep(0.3)
        os.kill(server.proc.pid, signal.SIGCONT)
        _frames_for(tab, 0.2)
        frames = _frames_for(tab, 1.5)
    (w0, f0), (w1, f1) = frames[0], frames[-1]
    pace = (f1["t"] - f0["t"]) / (w1 - w0)
    assert 0.9 < pace < 1.1, pace
    for _, f in frames:
        if f["realtime"]:
            assert abs(f["rate_hz"] * dt - 1.0) <= 0.02, f["rate_hz"]
    assert len(frames) > 60  # 60 frames a second: the tab was served all along


def test_one_tabs_flood_does_not_starve_another(server):
    """While one tab sends 20 000 resets as fast as it can (and reads nothing), another still gets 40
    frames or more a second and runs in real time; the flooding tab is closed (its place freed)."""
    with Tab(server) as calm, Tab(server, ack=False) as flood:
        calm.hello()
        flood.hello()
        calm.next("frame")
        burst = threading.Thread(target=lambda: [flood.send('{"type": "reset"}') for _ in range(20_000)])
        burst.start()
        frames = _frames_for(calm, 1.5)
        burst.join(timeout=30)
        with pytest.raises(ConnectionClosed) as closed:  # its answers, then the server's close
            while True:
                flood.ws.recv(timeout=10)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008, closed.value
    assert "messages a frame" in closed.value.rcvd.reason
    (w0, f0), (w1, f1) = frames[0], frames[-1]
    assert len(frames) / (w1 - w0) >= 40.0, len(frames)
    assert 0.85 < (f1["t"] - f0["t"]) / (w1 - w0) < 1.15
    with Tab(server) as again:  # the flood left no queue behind: a new tab is served at once
        assert again.next("hello", timeout=5)["type"] == "hello"


def test_sockets_that_never_read_do_not_hold_the_places(server):
    """Four sockets that open a session and read nothing hold the four places only until the server's
    read timeout (5 s): a fifth tab is then served."""
    idle = [Tab(server, ack=False) for _ in range(4)]
    try:
        deadline, served = time.monotonic() + 12.0, None
        while served is None and time.monotonic() < deadline:
            with Tab(server) as tab:
                msg = tab.recv(timeout=COMPILE_WAIT)
                if msg["type"] == "hello":
                    served = time.monotonic() - (deadline - 12.0)
                else:
                    assert msg["type"] == "full", msg
            time.sleep(0.5)
        assert served is not None and served < 10.0, served
    finally:
        for t in idle:
            t.close()


@pytest.mark.parametrize(
    "text, words",
    [
        ('{"type": "ping", "id": 1, "t": NaN}', "finite"),
        ('{"type": "ping", "id": Infinity, "t": 1.0}', "finite"),
        (json.dumps({"type": "ping", "id": "x" * 3000, "t": 1.0}), "finite"),
    ],
)
def test_a_ping_that_is_not_two_finite_numbers_is_refused_and_the_tab_stays(server, text, words):
    with Tab(server) as tab:
        tab.hello()
        tab.send(text)
        err = tab.next("error")
        assert err["field"] == "ping" and words in err["message"], err
        assert len(json.dumps(err)) < 300  # nothing of the page's echoed back unbounded
        tab.send({"type": "ping", "id": 2, "t": 3.5})
        assert tab.next("pong") == {"type": "pong", "id": 2, "t": 3.5}


def test_pages_of_other_sites_cannot_open_a_session(server):
    """The browser names the page's origin: another site's (or another local server's) is refused with
    403; the playground's own page, under its loopback names, is served."""
    port = server.url.rsplit(":", 1)[1].strip("/")
    for origin in ("http://evil.example", f"http://localhost:{int(port) + 1}", "null"):
        with pytest.raises(InvalidStatus) as err:
            Tab(server, origin=origin)
        assert err.value.response.status_code == 403, origin
    for origin in (f"http://127.0.0.1:{port}", f"http://localhost:{port}"):
        with Tab(server, origin=origin) as tab:
            assert tab.hello()["type"] == "hello"


def test_malformed_requests_are_clean_errors(server):
    """A static name too long for the file system is a 404; JSON nested 10^5 deep (or merely 2000 deep,
    within the size limit) is an error naming the message; the tab is still served, no traceback."""
    with pytest.raises(urllib.error.HTTPError) as err:
        urllib.request.urlopen(server.url + "static/" + "a" * 300 + ".js", timeout=10)
    assert err.value.code == 404
    with Tab(server) as tab:
        tab.hello()
        tab.send("[" * 100_000 + "]" * 100_000)
        err1 = tab.next("error")
        assert err1["field"] == "message" and "characters" in err1["message"], err1
        tab.send("[" * 2000 + "]" * 2000)
        err2 = tab.next("error")
        assert err2["field"] == "message" and "deep" in err2["message"], err2
        tab.send({"type": "ping", "id": 1, "t": 2.0})
        assert tab.next("pong")["id"] == 1
    time.sleep(0.2)
    assert "Traceback" not in server.log, server.log


def test_a_public_address_is_warned_about_and_its_address_works():
    """``--host 0.0.0.0`` serves every interface: the terminal says so, and prints an address that works."""
    srv = LiveServer("--host", "0.0.0.0")
    try:
        assert "warning" in srv.log and "every network interface" in srv.log, srv.log
        assert "0.0.0.0" not in srv.url
        with urllib.request.urlopen(srv.url, timeout=10) as page:
            assert page.status == 200
    finally:
        log = srv.stop()
    assert "Traceback" not in log, log


def test_a_scenario_that_fails_at_once_ends_the_command_with_its_failure(tmp_path):
    """The playground's own arms, the slave started 1.8 m from the master (the reach is 1 m): the run fails
    at its first sample, so the command prints why and ends with 2 (it printed a pace and served before)."""
    from teleadapt.play.session import default_scenario_path

    text = default_scenario_path().read_text()
    assert text.count("x0 = [0.55, 0.25]") == 2
    master, slave = text.split("x0 = [0.55, 0.25]", 1)
    path = tmp_path / "apart.toml"
    path.write_text(master + "x0 = [0.9, 0.1]" + slave.replace("x0 = [0.55, 0.25]", "x0 = [-0.9, 0.1]", 1))
    res = subprocess.run(
        [sys.executable, "-m", "teleadapt.cli", "play", "--port", "0", "--scenario", str(path)],
        capture_output=True,
        text=True,
        timeout=COMPILE_S,
    )
    assert res.returncode == 2, res
    assert "fails as soon as it runs" in res.stderr and "apart" in res.stderr, res.stderr
    assert "keeps pace" not in res.stdout and "Traceback" not in res.stderr + res.stdout
