"""Helpers shared by the test modules: tolerance-checked comparisons, finite differences, scenario edits."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from teleadapt.scenarios.catalog import builtin_path
from teleadapt.scenarios.schema import ScenarioError, parse_scenario


def assert_close(actual, expected, scale, tol, what=""):
    """``max |actual - expected| <= tol * scale``, with equal shapes."""
    actual = np.asarray(actual, dtype=float)
    expected = np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape, f"{what}: shape {actual.shape} != {expected.shape}"
    assert scale > 0
    err = float(np.max(np.abs(actual - expected)))
    assert err <= tol * scale, f"{what}: max error {err:.3e} > {tol:.0e} * scale {scale:.3e}"


def d5(f, h=1e-3):
    """Five-point central difference of ``f(eps)`` at ``eps = 0`` (truncation error O(h^4))."""
    return (-f(2 * h) + 8 * f(h) - 8 * f(-h) + f(-2 * h)) / (12 * h)


def along(fn, x, v):
    """``d/deps fn(x + eps v)`` at 0, five-point."""
    return d5(lambda e: np.asarray(fn(x + e * v), dtype=float))


def raw_scenario(name: str) -> dict:
    """A built-in scenario as parsed TOML, to be edited by a test."""
    return tomllib.loads(builtin_path(name).read_text())


def expect_scenario_error(data: dict, field: str, fragment: str) -> None:
    """The scenario ``data`` is refused on ``field`` with a message containing ``fragment``: by validation
    (``parse_scenario``) or by the checks that need the derived model (``resolve_scenario``), both before
    anything runs."""
    from teleadapt.sim.build import resolve_scenario

    with pytest.raises(ScenarioError) as info:
        resolve_scenario(parse_scenario(data))
    assert info.value.field == field, str(info.value)
    assert fragment in str(info.value)


def synthetic_result(t, x_m, x_s, f_h=None, f_e=None, **meta):
    """A :class:`~teleadapt.sim.result.Result` with given task positions (and forces, zero by default),
    every other signal the metrics and figures read filled in, and ``meta`` (title, controller, task unit
    and labels defaulted)."""
    from teleadapt.sim.result import Result

    t = np.asarray(t, dtype=float)
    x_m, x_s = np.asarray(x_m, dtype=float), np.asarray(x_s, dtype=float)
    zeros = np.zeros_like(x_m)
    sig = {
        "x_m": x_m,
        "x_s": x_s,
        "f_h": zeros if f_h is None else np.asarray(f_h, dtype=float),
        "f_e": zeros if f_e is None else np.asarray(f_e, dtype=float),
        "tau_m": np.ones((t.size, 2)),
        "tau_s": -np.ones((t.size, 2)),
        "V": np.exp(-t)[:, None],
        "theta_hat_mk": np.ones((t.size, 2)),
        "theta_hat_sk": np.ones((t.size, 2)),
        "loop_cond": np.full((t.size, 1), np.nan),
    }
    info = {
        "title": "synthetic",
        "controller": "proposed",
        "task_unit": "m",
        "task_labels": ["x", "y"],
        "theta_k_names": ["l1", "l2"],
        "timing": "continuous",
        "method": "DOP853",
        "rtol": 1e-8,
        "atol": 1e-10,
        "nfev": 100,
        "wall_s": 0.1,
        "peer_acceleration": "exact",
        **meta,
    }
    return Result(t=t, signals=sig, meta=info)


def sampled_run(sc, channel, duration, **kw):
    """The proposed scheme on ``sc`` in the NumPy sampled engine over ``channel`` for ``duration`` [s]
    (``kw``: further arguments of ``simulate_sampled``, e.g. ``seed``)."""
    from teleadapt.sim.build import build_sampled, initial_state
    from teleadapt.sim.sampled import simulate_sampled
    from teleadapt.sim.timing import timing_of

    master, slave, ctrl_m, ctrl_s = build_sampled(sc, "proposed")
    x0 = initial_state(sc)
    return simulate_sampled(
        (master.plant, slave.plant),
        (ctrl_m, ctrl_s),
        (x0["q_m"], x0["q_s"]),
        ((x0["theta_hat_md"], x0["theta_hat_mk"]), (x0["theta_hat_sd"], x0["theta_hat_sk"])),
        duration,
        timing_of(sc),
        channel=channel,
        **kw,
    )


def reproduce_cli(*args):
    """``teleadapt reproduce --quiet ARGS`` in a process of its own (the completed process)."""
    import subprocess
    import sys

    return subprocess.run(
        [sys.executable, "-m", "teleadapt.cli", "reproduce", "--quiet", *args],
        capture_output=True,
        text=True,
        timeout=600,
    )


def compiled_step_peak_rises(sc, windows: int = 3, steps: int = 1000) -> list[int]:
    """How much ``steps`` calls of the master's compiled real-time step (``CompiledSampledPEB``'s
    ``step_packed``, the proposed scheme on the sampled scenario ``sc``) raise the traced memory peak
    [bytes], one value per window, after a traced warm-up window and with the garbage collector off.

    A step that allocates raises every window; the smallest of them is the measurement (a garbage
    collection or a first traced call inside a window can raise one alone)."""
    import gc
    import tracemalloc

    from teleadapt.fast.controller import CompiledSampledPEB
    from teleadapt.sim.build import build_sampled, initial_state

    master, _, ctrl, _ = build_sampled(sc, "proposed")
    fast = CompiledSampledPEB.from_sampled(ctrl)
    x0 = initial_state(sc)
    q0 = np.asarray(x0["q_m"], dtype=float)
    x = master.model.h(q0, master.p_at(0.0))
    state = fast.init(q0, x, x0["theta_hat_md"], x0["theta_hat_mk"])
    y = np.concatenate([q0, x, x - 0.05, np.zeros(x.size)])  # (q, x, x_peer, xd_peer)
    own = slice(0, q0.size + x.size)  # q and x move, the peer's message stays
    for _ in range(50):  # compiled (or loaded from the cache) and warm
        state.step_packed(y)
    rises = []
    was_enabled = gc.isenabled()
    gc.disable()
    tracemalloc.start()
    try:
        for window in range(windows + 1):
            base = tracemalloc.get_traced_memory()[0]
            tracemalloc.reset_peak()
            for _ in range(steps):
                y[own] += 1e-5
                state.step_packed(y)
            if window > 0:  # the first window is the traced warm-up
                rises.append(tracemalloc.get_traced_memory()[1] - base)
    finally:
        tracemalloc.stop()
        if was_enabled:
            gc.enable()
    assert np.all(np.isfinite(state.tau))
    return rises


def kernel_records():
    """Kernels from compile_function: a vector, a matrix, a stack, a sum split into partial sums (``_xs``),
    and every kernel of the paper's 2-DOF environment side."""
    import sympy as sp

    from teleadapt.models.codegen import compile_function
    from teleadapt.models.model import _KERNELS as KERNELS
    from teleadapt.models.model import side_model

    q1, q2, a = sp.symbols("q1 q2 a")
    x = sp.symbols("x0:130")
    long_sum = sum((xi * sp.sin(q1) ** (i % 3 + 1) for i, xi in enumerate(x)), sp.Integer(0))
    fns = [
        compile_function("v", [("q", (q1, q2)), ("p", (a,))], sp.Matrix([a * sp.cos(q1 + q2), sp.Integer(2)])),
        compile_function("m", [("q", (q1, q2))], sp.Matrix([[sp.cos(q1) ** 2, q2], [q1 * q2, sp.exp(q1)]])),
        compile_function("s", [("q", (q1, q2)), ("p", (a,))], [sp.Matrix([[q1, a]]), sp.Matrix([[a * q2, 1]])]),
        compile_function("long", [("q", (q1,)), ("x", x)], sp.Matrix([long_sum, long_sum * q1])),
    ]
    assert any(t.startswith("_xs") for t, _ in fns[-1].kernel.assignments)
    side = side_model("two_link_planar", "environment")
    fns += [getattr(side, k) for k in KERNELS]
    return fns
