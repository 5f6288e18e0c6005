"""``teleadapt play`` in a real browser: Playwright driving Debian's Chromium (no browser download).

The server is the real command (``python -m teleadapt.cli play --port 0``), started here; the browser is
found at ``$TELEADAPT_CHROMIUM``, ``/usr/bin/chromium`` or on the PATH (``.ci/run`` installs Debian's
``chromium`` when it is missing; the README says so).  The tests read what the page shows from its
``window.state`` and drive it with the mouse and the keyboard.  Screenshots go to ``test-output/play/``.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import playwright.sync_api as playwright_api  # the test extra installs it
import pytest

from play_live import LiveServer

_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def chromium_path() -> str:
    for candidate in (os.environ.get("TELEADAPT_CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium"),
                      shutil.which("chromium-browser")):  # fmt: skip
        if candidate and Path(candidate).is_file():
            return candidate
    pytest.fail(
        "the browser tests need Chromium: apt-get install chromium (Debian), or set TELEADAPT_CHROMIUM to its path"
    )


@pytest.fixture(scope="module")
def server():
    srv = LiveServer()
    srv.wait_ready()  # a cold cache compiles the loop first: the page would say so, the tests want it running
    yield srv.url
    log = srv.stop()
    assert srv.proc.returncode == 0 and "Traceback" not in log, log


@pytest.fixture(scope="module")
def browser():
    with playwright_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=chromium_path(), args=_ARGS)
        yield b
        b.close()


@pytest.fixture(scope="module")
def shots(request) -> Path:
    folder = Path(request.config.rootpath) / "test-output" / "play"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


class Page:
    """A tab on the playground, with its console errors collected."""

    def __init__(self, browser, url: str):
        self.page = browser.new_page(viewport={"width": 1300, "height": 960})
        self.errors: list[str] = []
        self.page.on("console", lambda m: self.errors.append(m.text) if m.type == "error" else None)
        self.page.on("pageerror", lambda e: self.errors.append(str(e)))
        self.page.goto(url)
        self.page.wait_for_function("window.state && window.state.frames > 10", timeout=60_000)

    def state(self, expr: str = "window.state.frame"):
        return self.page.evaluate(expr)

    def frame(self) -> dict:
        return self.state()

    def drag(self, dx, seconds: float = 0.4):
        """Press on the hand and move it by ``dx`` [m] in steps over ``seconds``, then let go."""
        f = self.frame()
        a = self.page.evaluate("(x) => window.state.views[0].toPage(x)", f["hand"])
        target = [h + d for h, d in zip(f["hand"], dx, strict=True)]
        b = self.page.evaluate("(x) => window.state.views[0].toPage(x)", target)
        self.page.mouse.move(a["x"], a["y"])
        self.page.mouse.down()
        steps = 20
        for i in range(1, steps + 1):
            self.page.mouse.move(a["x"] + (b["x"] - a["x"]) * i / steps, a["y"] + (b["y"] - a["y"]) * i / steps)
            time.sleep(seconds / steps)
        self.page.mouse.up()
        return target

    def wait_sim(self, seconds: float) -> None:
        """Wait until ``seconds`` more of simulated time have been shown."""
        t0 = self.frame()["t"]
        self.page.wait_for_function(f"window.state.frame.t >= {t0 + seconds}", timeout=int(1000 * (seconds + 30)))

    def close(self):
        self.page.close()


@pytest.fixture()
def tab(browser, server):
    p = Page(browser, server)
    yield p
    p.close()


def test_the_page_loads_without_console_errors_and_keeps_real_time(tab, shots):
    hello = tab.state("window.state.hello")
    assert hello["scenario"] == "playground" and hello["wall"] is not None
    tab.wait_sim(1.5)
    f = tab.frame()
    assert f["status"] == "running"
    assert f["rate_hz"] > 900, f["rate_hz"]  # 1 kHz, measured over the last second on the server
    assert tab.state("window.state.rtt_ms") is not None
    assert tab.page.locator("#pace").inner_text() in ("real time",)
    assert tab.errors == []
    tab.page.screenshot(path=str(shots / "loaded.png"))


def test_a_drag_moves_the_master_within_a_second_and_the_slave_follows(tab, shots):
    f0 = tab.frame()
    target = tab.drag([-0.10, 0.12])
    t_release = tab.frame()["t"]
    for side in ("master", "slave"):  # both arms visibly move (5 cm) within a second of the drag
        x0 = f0[side]["x"]
        tab.page.wait_for_function(
            f"Math.hypot(window.state.frame.{side}.x[0] - {x0[0]}, window.state.frame.{side}.x[1] - {x0[1]}) > 0.05",
            timeout=5000,
        )
        assert tab.frame()["t"] - t_release < 1.0, side  # simulated time runs with the wall clock (first test)
    tab.wait_sim(3.0)
    f = tab.frame()
    assert f["hand"] == pytest.approx(target, abs=2e-3)
    x_m, x_s = f["master"]["x"], f["slave"]["x"]
    assert abs(x_m[0] - target[0]) < 0.01 and abs(x_m[1] - target[1]) < 0.01, (x_m, target)
    assert f["error"] < 5e-3, f["error"]  # the slave is where the master is
    assert x_s[1] - f0["slave"]["x"][1] > 0.1
    tab.page.screenshot(path=str(shots / "dragged.png"))
    assert tab.errors == []


def test_pushing_into_the_wall_holds_the_slave_there_and_shows_the_force(tab, shots):
    wall = tab.state("window.state.hello.wall")
    tab.drag([0.15, 0.0])
    tab.wait_sim(3.0)
    f = tab.frame()
    assert f["contact"] is True
    assert f["f_e"][0] > 5.0, f["f_e"]  # the slave pushes on the wall, the wall back on it
    assert 0.0 < f["slave"]["x"][0] - wall["position"] < 0.01, f["slave"]["x"]
    assert f["master"]["x"][0] > wall["position"] + 0.02  # the master is not stopped by the remote wall
    assert "contact: closed" in tab.page.locator("#status").inner_text()
    tab.page.screenshot(path=str(shots / "wall.png"))
    tab.drag([-0.2, 0.0])
    tab.wait_sim(2.0)
    assert tab.frame()["contact"] is False
    assert tab.errors == []


def _lag(trace, y0) -> float:
    """Simulated time between the master and the slave first moving 2 cm in y."""

    def first(key):
        return next(p["t"] for p in trace if abs(p[key][1] - y0) > 0.02)

    return first("xs") - first("xm")


def test_switching_the_controller_and_the_delay_takes_effect(tab):
    tab.page.select_option("#controller", "delay_robust")
    tab.page.fill("#delay_ms", "150")
    tab.page.press("#delay_ms", "Enter")
    tab.page.wait_for_function(
        "window.state.frame.controller === 'delay_robust' && window.state.frame.settings.delay_ms === 150", timeout=5000
    )
    assert "delay: 150 ms" in tab.page.locator("#status").inner_text()
    y0 = tab.frame()["slave"]["x"][1]
    tab.drag([0.0, 0.1], seconds=0.1)
    tab.wait_sim(2.0)
    lag = _lag(tab.state("window.state.trace"), y0)
    assert lag >= 0.15, lag  # the slave cannot move before the master's message arrives
    tab.page.fill("#delay_ms", "0")
    tab.page.press("#delay_ms", "Enter")
    tab.page.wait_for_function("window.state.frame.settings.delay_ms === 0", timeout=5000)
    y0 = tab.frame()["slave"]["x"][1]
    tab.drag([0.0, -0.1], seconds=0.1)
    tab.wait_sim(2.0)
    assert _lag(tab.state("window.state.trace"), y0) < 0.1
    assert tab.errors == []


def test_a_bad_gain_is_refused_with_a_message(tab, shots):
    before = tab.frame()["settings"]["K"]
    tab.page.fill("#K", "-5")
    tab.page.press("#K", "Enter")
    tab.page.wait_for_function("window.state.error && window.state.error.field === 'K'", timeout=5000)
    message = tab.page.locator("#message").inner_text()
    assert "K" in message and "[1, 2000]" in message, message
    assert "refused" in (tab.page.get_attribute("#K", "class") or "")
    tab.page.fill("#alpha", "lots")
    tab.page.press("#alpha", "Enter")
    tab.page.wait_for_function("window.state.error.field === 'alpha'", timeout=5000)
    tab.wait_sim(0.2)
    assert tab.frame()["settings"]["K"] == before and tab.frame()["status"] == "running"
    tab.page.screenshot(path=str(shots / "refused.png"))
    assert tab.errors == []


def test_pause_reset_and_a_closed_tab(browser, server, tab):
    tab.page.click("#pause")
    tab.page.wait_for_function("window.state.frame.paused === true", timeout=5000)
    t = tab.frame()["t"]
    time.sleep(0.5)
    assert tab.frame()["t"] == t
    tab.page.click("#pause")
    tab.wait_sim(0.5)
    tab.page.click("#reset")
    tab.page.wait_for_function("window.state.frame.t < 0.5", timeout=5000)
    tab.close()  # a closed tab leaves the server running: another one gets a session
    other = Page(browser, server)
    assert other.state("window.state.hello.scenario") == "playground"
    other.close()


def test_ctrl_c_stops_the_server_cleanly():
    srv = LiveServer("--max-sessions", "1")
    out = srv.stop()
    assert srv.proc.returncode == 0, out
    assert "stopped" in out and "Traceback" not in out


def test_a_port_in_use_is_named():
    import socket

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        res = subprocess.run(
            [sys.executable, "-m", "teleadapt.cli", "play", "--port", str(port)],
            capture_output=True,
            text=True,
            timeout=300,
        )
    assert res.returncode == 2, res
    assert f"could not listen on 127.0.0.1:{port}" in res.stderr and "Traceback" not in res.stderr


def test_the_plot_labels_are_readable_and_carry_units(tab, shots):
    """Axis limits in an SI prefix and the unit (the limits 0.000119 and -0.00000881 of a position error
    read 119 µm and -8.81 µm, on one prefix per axis), scientific notation for pixels; the page's plots
    label theirs so."""
    si = "([v, unit, ref]) => window.playFormat.si(v, unit, ref)"
    assert tab.page.evaluate(si, [0.000119, "m", None]) == "119 µm"
    assert tab.page.evaluate(si, [-0.00000881, "m", 0.000119]) == "-8.81 µm"
    assert tab.page.evaluate(si, [1520.0, "N", None]) == "1.52 kN"
    assert tab.page.evaluate(si, [0.0, "m", None]) == "0 m"
    assert tab.page.evaluate(si, [1.19e-4, "N m/px", None]) == "1.19e-4 N m/px"
    assert tab.page.evaluate(si, [480.0, "px", None]) == "480 px"
    tab.drag([0.0, 0.03])
    tab.wait_sim(1.0)
    labels = tab.state("window.state.plots")
    for plot, unit in (("error", "m"), ("force", "N"), ("theta", None)):  # estimates: of mixed units, none
        for label in labels[plot]:
            m = re.fullmatch(r"(-?[\d.]+)(e[+-]\d+)?(?: ([pnµmk]?)(m|N))?", label)
            assert m and m.group(4) == unit, (plot, label)
            assert unit is None or m.group(2) is None, (plot, label)  # metres and newtons: a prefix instead
            digits = m.group(1).lstrip("-").replace(".", "").strip("0")
            assert len(digits) <= 3, (plot, label)  # 3 significant digits at most
    tab.page.screenshot(path=str(shots / "plots.png"))
    assert tab.errors == []


def test_a_cold_start_serves_the_page_at_once_and_shows_the_compile(browser, tmp_path):
    """With nothing compiled yet (a fresh cache folder) the page opens within seconds and says that the
    model is being compiled, with the stage and the seconds spent."""
    srv = LiveServer(env={"TELEADAPT_CACHE_DIR": str(tmp_path)})
    try:
        page = browser.new_page()
        page.goto(srv.url)
        page.wait_for_function("window.state.compiling && window.state.compiling.elapsed_s > 1", timeout=20_000)
        assert page.locator("#pace").inner_text() == "compiling"
        text = page.locator("#message").inner_text()
        assert re.search(r"compiling the model: .+ \(step \d of 4, \d+ s\)", text), text
        page.close()
    finally:
        log = srv.stop()
    assert "Traceback" not in log, log
