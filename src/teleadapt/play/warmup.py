"""Preparing the playground's session while the page is already served: derive, build, compile, time.

The first ``teleadapt play`` on a machine compiles the scenario's loop (about a minute of Numba; cached
on disk after, :mod:`teleadapt.models.cache`), so the command serves the page at once and runs the
:class:`Warmup` in a thread: :attr:`Warmup.STAGES` in turn, each announced on the terminal and, through
:meth:`Warmup.progress`, on every page that is waiting (the server sends it until the session can start).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from ..scenarios.schema import ScenarioError
from .session import LiveSession, PlayError, _playable

__all__ = ["Warmup", "check_pace"]


def check_pace(make_session, samples: int = 2000, stage: Callable[[int], None] = lambda i: None) -> tuple[float, float]:
    """Compile and time a throwaway session: ``(microseconds per sample, dt [s])``.

    ``stage(i)`` is called as stage ``i`` of :attr:`Warmup.STAGES` (1: build, 2: compile, 3: time) begins.
    A session that fails while it is timed has no pace to report: PlayError with its failure."""
    stage(1)
    s = make_session()
    stage(2)
    s.advance(10)  # compiles (or loads the cache)
    stage(3)
    t0 = time.perf_counter()
    s.advance(samples)
    us = (time.perf_counter() - t0) / samples * 1e6
    if s.status != "running":
        raise PlayError("scenario", f"{s.scenario.name} fails as soon as it runs ({s.failure_cause})")
    return us, s.dt


class Warmup:
    """Prepare ``sc`` for the playground in a background thread (:meth:`start`); ``done`` once it is ready
    or has failed (``error``: the message).  ``scenario`` is then the playable scenario (sessions start at
    once from it) and ``pace`` the ``(microseconds per sample, dt [s])`` of :func:`check_pace`.

    ``report(text)`` is told of every stage as it begins (the terminal's lines), ``finished(warmup)`` is
    called (in the thread) once it is done."""

    STAGES = (
        "deriving the models",
        "building the compiled loop",
        "compiling the loop (about a minute the first time; cached after)",
        "timing the loop",
    )

    def __init__(
        self,
        sc,
        report: Callable[[str], None] = lambda text: None,
        finished: Callable[[Warmup], None] = lambda warmup: None,
    ):
        self._source = sc
        self._report, self._finished = report, finished
        self.scenario = None
        self.pace: tuple[float, float] | None = None
        self.error: str | None = None
        self._step = 0
        self._started = self._stage_started = time.monotonic()
        self._done = threading.Event()

    def start(self) -> None:
        self._started = time.monotonic()
        threading.Thread(target=self._run, name="teleadapt-play-warmup", daemon=True).start()

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def make_session(self) -> LiveSession:
        """A new session of the prepared scenario (only once ``done`` without ``error``)."""
        if self.scenario is None:
            raise PlayError("session", self.error or "the model is still being compiled")
        return LiveSession(self.scenario)

    def progress(self) -> dict:
        """Where the preparation is, for a waiting page: the stage, its number, the seconds spent [s]."""
        now = time.monotonic()
        return {
            "stage": self.STAGES[self._step],
            "step": self._step + 1,
            "steps": len(self.STAGES),
            "elapsed_s": now - self._started,
            "stage_s": now - self._stage_started,
        }

    def _stage(self, i: int) -> None:
        self._step, self._stage_started = i, time.monotonic()
        self._report(f"preparing {self._source.name}: {self.STAGES[i]} (step {i + 1} of {len(self.STAGES)})")

    def _run(self) -> None:
        try:
            self._stage(0)
            sc = _playable(self._source)
            self.pace = check_pace(lambda: LiveSession(sc), stage=self._stage)
            self.scenario = sc
        except (ScenarioError, PlayError, ValueError) as exc:  # a scenario the playground cannot run
            self.error = str(exc)
        except Exception as exc:  # a bug: the pages and the terminal say so, the thread's traceback shows it
            self.error = f"{type(exc).__name__}: {exc}"
            raise
        finally:
            self._done.set()
            self._finished(self)
