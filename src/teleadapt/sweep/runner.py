"""Running the chunks of a sweep on Dask: an embedded local cluster, or an existing one.

A task is one chunk: the worker builds each run's scenario from the base TOML document and the varied
values (only :mod:`teleadapt` needs to be importable there), calls
:func:`teleadapt.sweep.evaluate.evaluate` once per controller for the whole chunk, and returns the rows.
The client writes each chunk's part as soon as its task finishes, so an interrupted sweep keeps every
finished chunk.

Test hook: the environment variable ``TELEADAPT_SWEEP_TEST_DELAY_S`` (seconds, default 0) makes every
chunk task sleep that long after evaluating, so that a test can interrupt a sweep midway reliably.
It is meant for tests only.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

from .evaluate import METRICS, evaluate
from .spec import SweepError, Vary, apply_values, check_scheduler_address

__all__ = ["CONNECT_TIMEOUT_S", "TEST_DELAY_ENV", "SchedulerLost", "dask_client", "evaluate_chunk", "run_chunks"]

#: How long to try to reach a ``--scheduler`` [s].
CONNECT_TIMEOUT_S = 5
TEST_DELAY_ENV = "TELEADAPT_SWEEP_TEST_DELAY_S"


class SchedulerLost(RuntimeError):
    """The client lost its connection to the Dask scheduler at ``address`` while chunks were running."""

    def __init__(self, address: str):
        super().__init__(f"lost the Dask scheduler at {address}")
        self.address = address


@contextmanager
def _quiet_distributed() -> Iterator[None]:
    """``distributed``'s loggers at CRITICAL for the duration: every failure reaches the sweep as an exception,
    which it reports in one line (:class:`SchedulerLost` for a lost scheduler); without this a scheduler killed
    midway also printed the client's reconnection attempts as two tracebacks logged at ERROR."""
    names = [n for n in logging.root.manager.loggerDict if n == "distributed" or n.startswith("distributed.")]
    loggers = [logging.getLogger(n) for n in names]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)


@contextmanager
def dask_client(scheduler: str | None = None, n_workers: int | None = None) -> Iterator:
    """A ``distributed.Client``: of the cluster at ``scheduler``, or of an embedded ``LocalCluster`` with
    ``n_workers`` single-threaded worker processes (default ``min(2, os.cpu_count())``).

    Raises
    ------
    SweepError
        If ``scheduler`` is not an address (:func:`~teleadapt.sweep.spec.check_scheduler_address`), cannot be
        reached within :data:`CONNECT_TIMEOUT_S` seconds, or refuses the connection.
    """
    import dask
    from distributed import Client, LocalCluster

    if scheduler is not None:
        check_scheduler_address(scheduler)
        try:
            with dask.config.set({"distributed.comm.timeouts.connect": f"{CONNECT_TIMEOUT_S}s"}):
                client = _connect(Client, scheduler)
        except OSError as exc:  # a timeout
            raise SweepError(
                f"cannot reach the Dask scheduler at {scheduler} within {CONNECT_TIMEOUT_S} s: {exc}"
            ) from None
        except (ValueError, TypeError) as exc:  # e.g. tls:// without a TLS configuration, ucx:// without UCX
            raise SweepError(f"cannot connect to the Dask scheduler at {scheduler}: {exc}") from None
        with _quiet_distributed():  # up to the client's close: a lost scheduler's reconnection logs there too
            try:
                if not client.scheduler_info().get("workers"):
                    print(
                        f"teleadapt sweep: the scheduler at {scheduler} has no workers yet; the runs wait for some",
                        file=sys.stderr,
                    )
                yield client
            finally:
                client.close()
        return
    n = n_workers or min(2, os.cpu_count() or 1)
    # Ctrl-C is for this process, which stops the workers itself: they start with SIGINT ignored.
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main_thread else None
    try:
        cluster = LocalCluster(
            n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=logging.CRITICAL
        )
    finally:
        if main_thread and previous is not None:
            signal.signal(signal.SIGINT, previous)
    try:
        client = Client(cluster, set_as_default=False)
        with _quiet_distributed():
            try:
                yield client
            finally:
                client.close()
    finally:
        cluster.close()


def _connect(Client, scheduler: str):
    """``Client(scheduler)``; when that fails, its event loop is released here.  Otherwise the half-made
    client is closed again by the garbage collector, which waits 2 x the timeout and prints a traceback
    ("Exception ignored in Client.__del__") after the error has been reported."""

    class _Client(Client):
        def __init__(self, *args, **kwargs):
            try:
                super().__init__(*args, **kwargs)
            except BaseException:
                try:
                    self.status = "closed"  # nothing to close: the connection was never made
                    self._loop_runner.stop()
                except Exception:  # the original error is the one to report
                    pass
                raise

    return _Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)


def evaluate_chunk(
    base: dict, varies: tuple[Vary, ...], run_ids: list[int], values: np.ndarray, controllers: tuple[str, ...]
) -> list[dict]:
    """The rows of one chunk (runs ``run_ids``, varied ``values[i]``): one per (run, controller)."""
    from ..scenarios.schema import parse_scenario

    scenarios = [parse_scenario(apply_values(base, varies, v)) for v in values]
    rows = []
    results = {}
    for controller in controllers:
        out = evaluate(scenarios, controller)
        if len(out) != len(scenarios) or any(set(m) != set(METRICS) for m in out):
            raise RuntimeError(
                f"evaluate returned {len(out)} results for {len(scenarios)} scenarios, or keys other than {METRICS}"
            )
        results[controller] = out
    for i, run_id in enumerate(run_ids):
        for controller in controllers:
            rows.append(
                {
                    "run_id": int(run_id),
                    "controller": controller,
                    **{v.name: float(x) for v, x in zip(varies, values[i], strict=True)},
                    **{k: float(results[controller][i][k]) for k in METRICS},
                }
            )
    delay = float(os.environ.get(TEST_DELAY_ENV, "0") or 0)
    if delay > 0:
        time.sleep(delay)
    return rows


def run_chunks(
    client,
    base: dict,
    varies: tuple[Vary, ...],
    values: np.ndarray,
    chunks: dict[int, range],
    controllers: tuple[str, ...],
    on_chunk: Callable[[int, list[dict]], None],
) -> None:
    """Submit one task per chunk ``{index: runs}`` and call ``on_chunk(index, rows)`` as each finishes
    (in completion order).  On any failure the remaining tasks are cancelled and the error is raised."""
    from distributed import as_completed

    token = uuid.uuid4().hex
    futures = {}
    for k, runs in chunks.items():
        fut = client.submit(
            evaluate_chunk,
            base,
            varies,
            list(runs),
            values[runs.start : runs.stop],
            controllers,
            pure=False,
            key=f"teleadapt-sweep-{token}-chunk-{k}",
        )
        futures[fut] = k
    try:
        for fut in as_completed(futures, loop=client.loop):
            on_chunk(futures[fut], fut.result())
    except Exception:
        if client.status != "running":  # not a run's failure: the connection to the scheduler is gone
            raise SchedulerLost(str(getattr(client.scheduler, "address", None) or "(unknown address)")) from None
        raise
    finally:
        pending = [f for f in futures if not f.done()]
        if pending and client.status == "running":
            client.cancel(pending)
