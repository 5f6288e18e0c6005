"""The playground's web server: an ASGI app (Starlette) serving the page and one live run per tab.

``GET /`` is the page, ``/static/*`` its scripts and styles (all shipped in the package: no CDN), and
``/ws`` a WebSocket per tab.  Each tab gets its own :class:`~teleadapt.play.session.LiveSession` (up to
``max_sessions``; beyond that the tab is told so and the socket closed).  A session advances in real time:
at every frame (``frame_hz``, 60 by default) it runs the samples that the wall clock says are due, at most
``max_catch_up`` s of them (so a stall never snowballs), and sends the frame.  Its achieved rate (samples
per wall-clock second over the last second) and its load (compute time per wall time) go out with every
frame, with ``realtime: false`` when it falls behind.

Messages from the page (JSON objects, field ``type``): ``hand`` (``x``: the hand's task position),
``set`` (``field``, ``value``: see :meth:`LiveSession.apply`), ``reset``, ``pause`` (``value``: bool),
``ping`` (echoed as ``pong`` for the round-trip time).  Anything malformed is answered with
``{"type": "error", "field": ..., "message": ...}``; nothing a page sends can stop the server.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from importlib import resources
from typing import Any

from .session import LiveSession, PlayError

__all__ = ["create_app", "PlayServer"]

_STATIC = resources.files("teleadapt.play") / "static"


def _page(name: str) -> bytes:
    return (_STATIC / name).read_bytes()


class PlayServer:
    """The sessions of one server: a factory of :class:`LiveSession` and the real-time pacing."""

    def __init__(self, make_session, max_sessions: int = 4, frame_hz: float = 60.0, max_catch_up: float = 0.1):
        self.make_session = make_session
        self.max_sessions = int(max_sessions)
        self.frame_period = 1.0 / float(frame_hz)
        self.max_catch_up = float(max_catch_up)
        self.active = 0

    async def serve(self, ws) -> None:
        """One tab: hello, then frames until the tab goes away."""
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
            try:
                session = await asyncio.to_thread(self.make_session)
            except Exception as exc:  # a scenario the server cannot run: say so on the page
                await _send(ws, _error("session", f"cannot start a session: {exc}"))
                await ws.close()
                return
            await _send(ws, {"type": "hello", **session.describe()})
            await self._run(ws, session)
        except _Gone:
            pass
        finally:
            self.active -= 1

    async def _run(self, ws, session: LiveSession) -> None:
        inbox: asyncio.Queue = asyncio.Queue()
        reader = asyncio.create_task(_read(ws, inbox))
        try:
            await self._pace(ws, session, inbox, reader)
        finally:
            reader.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await reader

    async def _pace(self, ws, session: LiveSession, inbox: asyncio.Queue, reader: asyncio.Task) -> None:
        dt = session.dt
        origin, origin_k = time.perf_counter(), session.k  # wall clock and sample at the last (re)start
        paused = False
        window: list[tuple[float, int, float]] = []  # (wall time, samples, compute seconds) of the last second
        while True:
            if reader.done():
                raise _Gone
            while not inbox.empty():
                msg = inbox.get_nowait()
                reply, restart, paused = _handle(session, msg, paused)
                if reply is not None:
                    await _send(ws, reply)
                if restart:
                    origin, origin_k, window = time.perf_counter(), session.k, []
            now = time.perf_counter()
            done, compute = 0, 0.0
            if not paused and session.status == "running":
                due = int((now - origin) / dt) - (session.k - origin_k)
                cap = max(1, int(self.max_catch_up / dt))
                if due > cap:  # behind by more than max_catch_up: drop the backlog, say so in the rate
                    origin_k += due - cap
                    due = cap
                t0 = time.perf_counter()
                done = session.advance(due)
                compute = time.perf_counter() - t0
            window.append((now, done, compute))
            while window and window[0][0] < now - 1.0:
                window.pop(0)
            span = max(now - window[0][0], self.frame_period) if len(window) > 1 else self.frame_period
            samples = sum(w[1] for w in window[1:]) if len(window) > 1 else done
            rate = samples / span if len(window) > 1 else 0.0
            load = sum(w[2] for w in window) / max(span, 1e-9)
            frame = session.frame()
            frame.update(
                type="frame",
                paused=paused,
                rate_hz=rate,
                load=load,
                realtime=bool(paused or session.status != "running" or len(window) < 10 or rate >= 0.98 / dt),
            )
            await _send(ws, frame)
            await asyncio.sleep(max(0.0, self.frame_period - (time.perf_counter() - now)))


class _Gone(Exception):
    """The tab closed its socket."""


async def _send(ws, obj: dict) -> None:
    try:
        await ws.send_text(json.dumps(obj, allow_nan=False))
    except Exception as exc:  # the socket closed under us
        raise _Gone from exc


async def _read(ws, inbox: asyncio.Queue) -> None:
    """Put every message of the tab into ``inbox`` (raw text) until it closes."""
    while True:
        msg = await ws.receive()
        if msg["type"] == "websocket.disconnect":
            return
        text = msg.get("text")
        if text is None and msg.get("bytes") is not None:
            text = msg["bytes"].decode("utf-8", "replace")
        await inbox.put(text or "")


def _error(field: str, message: str) -> dict:
    return {"type": "error", "field": field, "message": message}


def _handle(session: LiveSession, text: str, paused: bool) -> tuple[dict | None, bool, bool]:
    """Apply one message from the page: ``(reply or None, restart the clock, paused)``; never raises."""
    try:
        msg: Any = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError):
        return _error("message", "must be a JSON object"), False, paused
    if not isinstance(msg, dict) or not isinstance(msg.get("type"), str):
        return _error("message", "must be a JSON object with a 'type'"), False, paused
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
                return _error("pause", f"value must be true or false, got {value!r}"), False, paused
            return {"type": "ok", "field": "pause", "value": value}, True, value
        if kind == "ping":
            return {"type": "pong", "id": msg.get("id"), "t": msg.get("t")}, False, paused
    except PlayError as exc:
        return _error(exc.field, exc.message), False, paused
    return _error("type", f"unknown message type {kind!r}; one of hand, set, reset, pause, ping"), False, paused


def create_app(make_session, max_sessions: int = 4, frame_hz: float = 60.0):
    """The Starlette app: ``make_session()`` returns a new :class:`LiveSession` for each tab."""
    from starlette.applications import Starlette
    from starlette.responses import Response
    from starlette.routing import Route, WebSocketRoute

    server = PlayServer(make_session, max_sessions=max_sessions, frame_hz=frame_hz)
    types = {
        ".html": "text/html; charset=utf-8",
        ".js": "text/javascript; charset=utf-8",
        ".css": "text/css; charset=utf-8",
    }

    async def index(request):
        return Response(_page("index.html"), media_type=types[".html"])

    async def static(request):
        name = request.path_params["name"]
        suffix = name[name.rfind(".") :] if "." in name else ""
        if "/" in name or name.startswith(".") or suffix not in types or not (_STATIC / name).is_file():
            return Response("not found", status_code=404, media_type="text/plain")
        return Response(_page(name), media_type=types[suffix])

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
