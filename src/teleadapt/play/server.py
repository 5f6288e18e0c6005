"""The playground's web server: an ASGI app (Starlette) serving the page and one live run per tab.

``GET /`` is the page, ``/static/*`` its scripts and styles (all shipped in the package: no CDN; any other
name is a 404), and ``/ws`` a WebSocket per tab.  A socket opened by a page of another site (its
``Origin`` neither this server's host nor a loopback name of its port) is refused with 403.  Each tab gets
its own :class:`~teleadapt.play.session.LiveSession` (up to ``max_sessions``; beyond that the tab is told
so and the socket closed); while the model is still being compiled (a :class:`~teleadapt.play.warmup.Warmup`)
the tab is sent ``{"type": "compiling", "stage", "step", "steps", "elapsed_s"}`` twice a second instead.

A session advances in real time: at every frame (``frame_hz``, 60 by default) it runs the samples that the
wall clock says are due, at most ``max_catch_up`` s of them: a longer stall (the server paused, the machine
busy) is dropped, the clock moving on by it, so the run never goes faster than real time to make it up.
Its achieved rate (samples per wall-clock second over the last second) and its load (compute time per
wall time) go out with every frame, with ``realtime: false`` when the rate is off the control rate by
more than 2 % either way.

Flow control, so that every tab stays served whatever the others do: the page acknowledges every frame
it has drawn (``ack``), and a tab is sent a frame only while fewer than ``IN_FLIGHT`` are unacknowledged:
the frame it gets is the newest state (the ones it could not take are never sent, not queued), so what
it shows lags by a few of its own frame times at most.  At most ``PER_FRAME`` messages of a tab are
handled per frame and ``INBOX`` wait (its socket is not read meanwhile), so a tab's flood costs the
others little.  A tab that acknowledges nothing for ``read_timeout`` s, whose socket takes no data for
``SEND_TIMEOUT_S``, or that keeps more than a frame's messages waiting for ``FLOOD_S`` is closed (code
1008 and the reason, which the page shows), freeing its place.

Messages from the page (JSON objects, field ``type``, at most ``MAX_MESSAGE`` characters; the command
has uvicorn close a socket whose frame exceeds 1 MiB, code 1009, before it is read whole): ``hand``
(``x``: the hand's task position), ``set`` (``field``, ``value``: see :meth:`LiveSession.apply`),
``reset``, ``pause`` (``value``: bool), ``ping`` (``id``, ``t``: finite numbers, echoed as ``pong`` for
the round-trip time), ``ack`` (``seq``: the frame's).  Anything malformed is answered with
``{"type": "error", "field": ..., "message": ...}``; nothing a page sends can stop the server.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import time
from collections import deque
from importlib import resources
from typing import Any, NoReturn
from urllib.parse import urlsplit

from .session import LiveSession, PlayError, _shown

__all__ = ["create_app", "origin_allowed", "PlayServer"]

_STATIC = resources.files("teleadapt.play") / "static"

#: Frames a tab may have unacknowledged: the frames the page has not drawn yet, at most.
IN_FLIGHT = 3
#: Messages of one tab handled per frame, and the most that may wait (then its socket is not read).
PER_FRAME, INBOX = 16, 64
#: [s] a tab may keep more than a frame's messages waiting: beyond, it is flooding (a page sends a few a
#: frame; after a stall of the server, its backlog is handled within a few frames).
FLOOD_S = 2.0
#: The longest message a page sends is a few hundred characters.
MAX_MESSAGE = 4096
#: [s] a tab with frames in flight may go without acknowledging one (its page reads nothing: closed).
READ_TIMEOUT_S = 5.0
#: [s] a send may wait for the socket to take it.
SEND_TIMEOUT_S = 2.0
#: [s] between two progress messages to a tab waiting for the compile.
PROGRESS_PERIOD_S = 0.5


def _page(name: str) -> bytes:
    return (_STATIC / name).read_bytes()


def _loopback(hostname: str | None) -> bool:
    return hostname in ("localhost", "::1") or (hostname or "").startswith("127.")


def origin_allowed(origin: str | None, host: str | None, port: int | None) -> bool:
    """Whether a page of ``origin`` (the socket's ``Origin`` header) may open a session on this server, whose
    ``Host`` header is ``host`` and listening port ``port``.

    Browsers always name the page's origin: it must be the playground's own page, an ``http(s)`` origin
    on ``port`` whose host is the one the browser asked for or a loopback name (``localhost`` and
    ``127.0.0.1`` are the same server).  A client that names none (not a browser: a script, the tests)
    is not a web page the user happened to visit, and is let in."""
    if origin is None:
        return True
    try:
        o, h = urlsplit(origin), urlsplit("//" + (host or ""))
        o_port = o.port or {"http": 80, "https": 443}.get(o.scheme)
    except ValueError:  # a port that is not a number
        return False
    if o.scheme not in ("http", "https") or port is None or o_port != port:
        return False
    return o.hostname == h.hostname or _loopback(o.hostname)


class PlayServer:
    """The sessions of one server: a factory of :class:`LiveSession`, the pacing and the flow control.

    ``warmup``: the :class:`~teleadapt.play.warmup.Warmup` preparing the scenario (tabs wait for it), or
    None when ``make_session`` is ready at once."""

    def __init__(
        self,
        make_session,
        max_sessions: int = 4,
        frame_hz: float = 60.0,
        max_catch_up: float = 0.1,
        warmup=None,
        read_timeout: float = READ_TIMEOUT_S,
    ):
        self.make_session = make_session
        self.max_sessions = int(max_sessions)
        self.frame_period = 1.0 / float(frame_hz)
        self.max_catch_up = float(max_catch_up)
        self.warmup = warmup
        self.read_timeout = float(read_timeout)
        self.active = 0

    async def serve(self, ws) -> None:
        """One tab: hello, then frames until the tab goes away (or must)."""
        server = ws.scope.get("server") or (None, None)
        if not origin_allowed(ws.headers.get("origin"), ws.headers.get("host"), server[1]):
            await ws.close(code=1008)  # before the handshake: the HTTP answer is 403 Forbidden
            return
        await ws.accept()
        if self.active >= self.max_sessions:
            await ws.send_json(
                {
                    "type": "full",
                    "message": f"the server runs at most {self.max_sessions} sessions at once; "
                    "close another tab (or start teleadapt play with a larger --max-sessions) and reload",
                }
            )
            await ws.close()
            return
        self.active += 1
        try:
            await _Tab(self, ws).run()
        except _Gone:
            pass
        finally:
            self.active -= 1


class _Gone(Exception):
    """The tab closed its socket, or was closed."""


class _Oversized(int):
    """A message longer than :data:`MAX_MESSAGE`: its length [characters] (the text is dropped)."""


class _Clock:
    """The wall clock a session keeps pace with: the samples due since the last (re)start at sample
    ``origin_k``, at most ``max_catch_up`` [s] of them; a larger backlog is dropped by moving the clock's
    origin on (a stall is time lost, not made up later faster than real time)."""

    def __init__(self, dt: float, max_catch_up: float):
        self.dt = dt
        self.cap = max(1, int(max_catch_up / dt))
        self.origin, self.origin_k = time.perf_counter(), 0

    def restart(self, now: float, k: int) -> None:
        self.origin, self.origin_k = now, k

    def due(self, now: float, k: int) -> int:
        due = int((now - self.origin) / self.dt) - (k - self.origin_k)
        if due > self.cap:
            self.origin += (due - self.cap) * self.dt
            due = self.cap
        return max(due, 0)


class _Meter:
    """The achieved rate [samples/s] and the load (compute time per wall time) over the last second."""

    def __init__(self, frame_period: float):
        self.frame_period = frame_period
        self.window: deque[tuple[float, int, float]] = deque()  # (wall time, samples, compute seconds)

    def reset(self) -> None:
        self.window.clear()

    def add(self, now: float, samples: int, compute: float) -> None:
        self.window.append((now, samples, compute))
        while self.window[0][0] < now - 1.0:
            self.window.popleft()

    def measure(self, now: float) -> tuple[float, float, bool]:
        """``(rate, load, enough)``: ``enough`` once the window holds ten frames or more."""
        w = self.window
        if len(w) < 2:
            return 0.0, sum(x[2] for x in w) / self.frame_period, False
        span = max(now - w[0][0], self.frame_period)
        rate = sum(x[1] for x in list(w)[1:]) / span
        return rate, sum(x[2] for x in w) / span, len(w) >= 10


class _Tab:
    """One tab's connection: its reader and bounded inbox, the frames it has in flight, its session's pace."""

    def __init__(self, server: PlayServer, ws):
        self.server, self.ws = server, ws
        self.inbox: asyncio.Queue = asyncio.Queue(maxsize=INBOX)
        self.seq = 0  # the last frame sent
        self.in_flight: deque[tuple[int, float]] = deque()  # (seq, wall time sent) not acknowledged yet
        self.session: LiveSession | None = None
        self.paused = False
        self.busy_since: float | None = None  # since when more than a frame's messages have been waiting

    async def run(self) -> None:
        reader = asyncio.create_task(self._read())
        try:
            await self._wait_for_warmup(reader)
            await self._start(reader)
        finally:
            reader.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await reader

    # -- the socket ---------------------------------------------------------------------------------
    async def send(self, obj: dict) -> None:
        """``obj`` as JSON, unless the socket takes nothing for :data:`SEND_TIMEOUT_S` (then the tab is gone)."""
        try:
            await asyncio.wait_for(self.ws.send_text(json.dumps(obj, allow_nan=False)), SEND_TIMEOUT_S)
        except Exception as exc:  # closed under us, or not reading
            raise _Gone from exc

    async def close(self, reason: str = "", code: int = 1008) -> NoReturn:
        """Close (by default with 1008, policy violation) and ``reason``, which the page shows; then the
        tab is gone."""
        with contextlib.suppress(Exception):
            await asyncio.wait_for(self.ws.close(code=code, reason=reason[:120]), SEND_TIMEOUT_S)
        raise _Gone

    async def _read(self) -> None:
        """Every message of the tab into the inbox (raw text) until it closes; while the inbox is full,
        the socket is not read (the tab's own messages wait, in its socket)."""
        while True:
            msg = await self.ws.receive()
            if msg["type"] == "websocket.disconnect":
                return
            text = msg.get("text")
            if text is None and msg.get("bytes") is not None:
                text = msg["bytes"].decode("utf-8", "replace")
            text = text or ""
            await self.inbox.put(_Oversized(len(text)) if len(text) > MAX_MESSAGE else text)

    # -- before the session -------------------------------------------------------------------------
    async def _wait_for_warmup(self, reader: asyncio.Task) -> None:
        """Progress to the tab until the model is compiled; if that failed, the tab is told and closed."""
        warmup, told = self.server.warmup, -math.inf
        while warmup is not None and not warmup.done:
            if reader.done():
                raise _Gone
            await self._take_messages()
            if time.perf_counter() - told >= PROGRESS_PERIOD_S:
                await self.send({"type": "compiling", **warmup.progress()})
                told = time.perf_counter()
            await asyncio.sleep(self.server.frame_period)
        if warmup is not None and warmup.error is not None:
            await self.send(_error("session", f"cannot start a session: {warmup.error}"))
            await self.close(code=1000)

    async def _start(self, reader: asyncio.Task) -> None:
        try:
            session = await asyncio.to_thread(self.server.make_session)
        except Exception as exc:  # a scenario the server cannot run: say so on the page
            await self.send(_error("session", f"cannot start a session: {exc}"))
            await self.close(code=1000)
        self.session = session
        await self.send({"type": "hello", **session.describe()})
        await self._pace(reader, session)

    # -- the session ----------------------------------------------------------------------------------
    async def _take_messages(self) -> bool:
        """Handle at most :data:`PER_FRAME` waiting messages; True if the clock must restart.  A tab that
        keeps more waiting for :data:`FLOOD_S` is closed."""
        now = time.perf_counter()
        if self.inbox.qsize() <= PER_FRAME:
            self.busy_since = None
        elif self.busy_since is None:
            self.busy_since = now
        elif now - self.busy_since > FLOOD_S:
            await self.close(f"more than {PER_FRAME} messages a frame for {FLOOD_S:g} s (a page sends a few)")
        restart = False
        for _ in range(min(PER_FRAME, self.inbox.qsize())):
            reply, again = self._handle(self.inbox.get_nowait())
            restart = restart or again
            if reply is not None:
                await self.send(reply)
        return restart

    def _handle(self, text: str) -> tuple[dict | None, bool]:
        """One message: ``(reply or None, restart the clock)``; never raises."""
        msg, err = _parse(text)
        if err is not None:
            return err, False
        kind = msg["type"]
        if kind == "ack":
            return self._ack(msg.get("seq")), False
        if kind == "ping":
            return _pong(msg), False
        if self.session is None:
            return _error(kind, "the model is still being compiled: wait for the page to start"), False
        reply, restart, self.paused = _handle(self.session, msg, self.paused)
        return reply, restart

    def _ack(self, seq) -> dict | None:
        if isinstance(seq, bool) or not isinstance(seq, int) or not (0 <= seq <= self.seq):
            return _error("ack", f"seq must be the number of a frame sent, 0 to {self.seq}, got {_shown(seq)}")
        while self.in_flight and self.in_flight[0][0] <= seq:
            self.in_flight.popleft()
        return None

    async def _pace(self, reader: asyncio.Task, session: LiveSession) -> None:
        server = self.server
        clock, meter = _Clock(session.dt, server.max_catch_up), _Meter(server.frame_period)
        clock.restart(time.perf_counter(), session.k)
        while True:
            if reader.done():
                raise _Gone
            if await self._take_messages():
                clock.restart(time.perf_counter(), session.k)
                meter.reset()
            now = time.perf_counter()
            done, compute = 0, 0.0
            if not self.paused and session.status == "running":
                due = clock.due(now, session.k)
                t0 = time.perf_counter()
                done = session.advance(due)
                compute = time.perf_counter() - t0
            meter.add(now, done, compute)
            if len(self.in_flight) < IN_FLIGHT:
                await self.send(self._frame(session, *meter.measure(now)))
            elif now - self.in_flight[0][1] > server.read_timeout:
                await self.close(f"the page drew no frame for {server.read_timeout:g} s")
            await asyncio.sleep(max(0.0, server.frame_period - (time.perf_counter() - now)))

    def _frame(self, session: LiveSession, rate: float, load: float, enough: bool) -> dict:
        self.seq += 1
        self.in_flight.append((self.seq, time.perf_counter()))
        frame = session.frame()
        on_time = 0.98 <= rate * session.dt <= 1.02  # within 2 % of the control rate, either way
        idle = self.paused or session.status != "running"
        frame.update(type="frame", seq=self.seq, paused=self.paused, rate_hz=rate, load=load,
                     realtime=bool(idle or not enough or on_time))  # fmt: skip
        return frame


def _error(field: str, message: str) -> dict:
    return {"type": "error", "field": field, "message": message}


def _parse(text: str) -> tuple[Any, dict | None]:
    """``(message, None)``, or ``(None, error reply)`` for text that is not a message of the page."""
    if isinstance(text, _Oversized):
        return None, _error("message", f"must be at most {MAX_MESSAGE} characters, got {int(text)}")
    try:
        msg: Any = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None, _error("message", "must be a JSON object")
    except RecursionError:
        return None, _error("message", "is nested too deep to be a JSON object of the page")
    if not isinstance(msg, dict) or not isinstance(msg.get("type"), str):
        return None, _error("message", "must be a JSON object with a 'type'")
    return msg, None


def _finite(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _pong(msg: dict) -> dict:
    """The echo of a ``ping``: its ``id`` and ``t`` (the page's clock [ms]), which must be finite numbers."""
    ident, t = msg.get("id"), msg.get("t")
    if not (_finite(ident) and _finite(t)):
        return _error("ping", f"id and t must be finite numbers, got id = {_shown(ident)}, t = {_shown(t)}")
    return {"type": "pong", "id": ident, "t": t}


def _handle(session: LiveSession, msg: dict, paused: bool) -> tuple[dict | None, bool, bool]:
    """Apply one message of the page to its session: ``(reply or None, restart the clock, paused)``."""
    kind = msg["type"]
    try:
        if kind == "hand":
            session.set_hand(msg.get("x"))
            return None, False, paused
        if kind == "set":
            field = msg.get("field")
            if not isinstance(field, str):
                return _error("set", "needs a 'field' (string) and a 'value'"), False, paused
            session.apply(field, msg.get("value"))
            return {"type": "ok", "field": field, "value": getattr(session.settings, field)}, False, paused
        if kind == "reset":
            session.reset()
            return {"type": "ok", "field": "reset", "value": True}, True, False
        if kind == "pause":
            value = msg.get("value")
            if not isinstance(value, bool):
                return _error("pause", f"value must be true or false, got {_shown(value)}"), False, paused
            return {"type": "ok", "field": "pause", "value": value}, True, value
    except PlayError as exc:
        return _error(exc.field, exc.message), False, paused
    known = "hand, set, reset, pause, ping, ack"
    return _error("type", f"unknown message type {_shown(kind)}; one of {known}"), False, paused


def create_app(make_session, max_sessions: int = 4, frame_hz: float = 60.0, warmup=None,
               read_timeout: float = READ_TIMEOUT_S):  # fmt: skip
    """The Starlette app: ``make_session()`` returns a new :class:`LiveSession` for each tab, once ``warmup``
    (if any) is done."""
    from starlette.applications import Starlette
    from starlette.responses import Response
    from starlette.routing import Route, WebSocketRoute

    server = PlayServer(make_session, max_sessions=max_sessions, frame_hz=frame_hz, warmup=warmup,
                        read_timeout=read_timeout)  # fmt: skip
    types = {
        ".html": "text/html; charset=utf-8",
        ".js": "text/javascript; charset=utf-8",
        ".css": "text/css; charset=utf-8",
    }
    assets = {p.name: p.name[p.name.rfind(".") :] for p in _STATIC.iterdir() if p.is_file()}  # name: suffix

    async def index(request):
        return Response(_page("index.html"), media_type=types[".html"])

    async def static(request):
        name = request.path_params["name"]  # looked up, never handed to the file system
        if assets.get(name) not in types:
            return Response("not found", status_code=404, media_type="text/plain")
        return Response(_page(name), media_type=types[assets[name]])

    async def favicon(request):
        return Response(b"", status_code=204)

    app = Starlette(
        routes=[
            Route("/", index),
            Route("/static/{name}", static),
            Route("/favicon.ico", favicon),
            WebSocketRoute("/ws", server.serve),
        ]
    )
    app.state.play = server
    return app
