"""A live ``teleadapt play`` for the tests: the real command in a subprocess, its log, and raw tabs.

:class:`LiveServer` starts ``python -m teleadapt.cli play --port 0 ...`` and collects everything it prints
(a thread reads its output, so a test can look for a line or for a traceback at any time).  :class:`Tab`
is a WebSocket client that speaks the page's protocol (it acknowledges every frame it reads, as the page
does) without a browser, so that a test can read slowly, flood, or send what no page would.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time

from websockets.sync.client import connect

#: Seconds to wait for the session to be ready: a cold cache compiles the loop first (about a minute).
COMPILE_S = 300


class LiveServer:
    """The real ``teleadapt play`` on a free port; ``url`` once it has printed its address."""

    def __init__(self, *extra: str, env: dict | None = None):
        self.started = time.monotonic()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "teleadapt.cli", "play", "--port", "0", *extra],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env={**os.environ, **(env or {})},
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # a background runner may ignore it
        )
        self.lines: list[str] = []
        self._ended = False  # its output has closed
        self._seen = threading.Condition()
        threading.Thread(target=self._collect, daemon=True).start()
        self.url = self.wait_for(r"open (http://\S+/)", 60).group(1)
        self.url_after = time.monotonic() - self.started  # [s] from the start to the printed address

    def _collect(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._seen:
                self.lines.append(line)
                self._seen.notify_all()
        with self._seen:
            self._ended = True
            self._seen.notify_all()

    @property
    def log(self) -> str:
        with self._seen:
            return "".join(self.lines)

    def wait_for(self, pattern: str, timeout: float) -> re.Match:
        """The first match of ``pattern`` in the log, waiting up to ``timeout`` [s] for it."""
        deadline = time.monotonic() + timeout
        with self._seen:
            while True:
                m = re.search(pattern, "".join(self.lines))
                if m:
                    return m
                left = deadline - time.monotonic()
                if left <= 0 or self._ended:
                    raise AssertionError(f"teleadapt play printed no {pattern!r}:\n" + "".join(self.lines))
                self._seen.wait(min(left, 0.5))

    def wait_ready(self) -> None:
        """Until the session is compiled and timed (``ready`` on the terminal)."""
        self.wait_for(r"us of compute per .* keeps pace", COMPILE_S)

    @property
    def ws_url(self) -> str:
        return self.url.replace("http://", "ws://", 1) + "ws"

    def stop(self) -> str:
        """Ctrl-C, then its whole output."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise
        return self.log


class Tab:
    """A tab without a browser: ``recv`` returns the next message (and acknowledges a frame, as the page)."""

    def __init__(self, server: LiveServer, origin: str | None = None, ack: bool = True, **kwargs):
        self._exit = contextlib.ExitStack()
        self.ws = self._exit.enter_context(connect(server.ws_url, origin=origin, open_timeout=10, **kwargs))
        self.ack = ack

    def recv(self, timeout: float = 10.0) -> dict:
        msg = json.loads(self.ws.recv(timeout=timeout))
        if msg["type"] == "frame" and self.ack:
            self.send({"type": "ack", "seq": msg.get("seq")})
        return msg

    def next(self, kind: str, timeout: float = 10.0) -> dict:
        """The next message of type ``kind`` (frames and others before it are read and dropped)."""
        deadline = time.monotonic() + timeout
        while True:
            msg = self.recv(timeout=max(0.01, deadline - time.monotonic()))
            if msg["type"] == kind:
                return msg

    def hello(self) -> dict:
        """The session's hello, once the server has compiled it."""
        return self.next("hello", timeout=COMPILE_S)

    def send(self, obj) -> None:
        self.ws.send(obj if isinstance(obj, str) else json.dumps(obj))

    def close(self) -> None:
        self._exit.close()

    def __enter__(self) -> Tab:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
