"""The SIMD probe of ``teleadapt bench``: what vectorising across runs gives on this machine.

The scalar batch advances one run per core at the single-run rate (:mod:`teleadapt.fast.loop_template`'s
``batch``; ``batch_lanes`` vectorises the plants).  This probe measures the best case of the other
layout — the run index innermost — on the part of a sample that suits it best: the plant kernels ``M``,
``C``, ``G`` of the 2-DOF arm (straight-line code from :class:`~teleadapt.models.kernel.Kernel` records),
per run, in four forms timed in one process:

* ``scalar``: :meth:`~teleadapt.models.kernel.Kernel.numba_source` on each run's own buffer, as the
  engine runs them;
* ``lanes_math``: :meth:`~teleadapt.models.kernel.Kernel.lanes_source` on ``B[slot, run]`` with
  :mod:`math`'s ``sin``/``cos`` (one scalar libm call per run: llvmlite has no SVML);
* ``lanes_vector``: the same with :mod:`teleadapt.fast.vector_math`'s ``sin``/``cos``, which LLVM
  vectorises;
* ``lanes_vector_float32``: that kernel on a float32 buffer (the printed constants are float64, so every
  operation is promoted), with its error against float64 stated.

LLVM vectorises a loop over one buffer only after checking at run time that its loads and stores do not
overlap, and by default gives up beyond a handful of such checks (``too many memory checks needed``); the
probe raises those limits (:data:`LLVM_OPTIONS`) and, on a processor with AVX-512, asks for 8 lanes.
These are process-wide LLVM settings, so the probe runs in a process of its own (:func:`run_probe`).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from typing import Any

#: LLVM settings the probe's process compiles with (``llvmlite.binding.set_option``).
LLVM_OPTIONS = ("-runtime-memory-check-threshold=100000", "-vectorize-memory-check-threshold=100000")
KERNELS = ("M", "C", "G")


def _llvm_setup() -> list[str]:
    import llvmlite.binding as llvm  # type: ignore[import-untyped]

    options = list(LLVM_OPTIONS)
    features = llvm.get_host_cpu_features()
    if features.get("avx512f", False):
        options.append("-force-vector-width=8")  # LLVM prefers 256-bit vectors on these processors
    for option in options:
        llvm.set_option("teleadapt-simd-probe", option)
    return options


def _sources(side) -> tuple[str, dict[str, int]]:
    """The module text of the four forms, and the slot offsets (inputs ``q, qd, p``, then the outputs)."""
    records = [getattr(side, name).kernel for name in KERNELS]
    n, n_p = side.n, len(side.parameter_names)
    offsets = {"q": 0, "qd": n, "p": 2 * n}
    at = 2 * n + n_p
    for k in records:
        offsets[k.name] = at
        at += k.size
    offsets["size"] = at

    def call(k, fn, buf):
        args = ", ".join([buf] + [str(offsets[a]) for a, _ in k.args] + [str(offsets[k.name])])
        return f"{fn}{k.name}({args})"

    lines = ["import math", "from numba import njit", "from teleadapt.fast import vector_math", ""]
    for k in records:
        lines += ["@njit(inline='always', error_model='numpy')", k.numba_source()]
        lines += ["@njit(inline='always', error_model='numpy')", k.lanes_source("km_", "math")]
        lines += ["@njit(inline='always', error_model='numpy')", k.lanes_source("kv_", "vector")]
    body = "\n".join(f"            {call(k, 'k_', 'B[r]')}" for k in records)
    lines += [
        "@njit(error_model='numpy')",
        "def scalar(B, reps):",
        "    for _ in range(reps):",
        "        for r in range(B.shape[0]):",
        body,
        "",
    ]
    for name, prefix in (("lanes_math", "km_"), ("lanes_vector", "kv_")):
        lines += ["@njit(error_model='numpy')", f"def {name}(B, reps):", "    for _ in range(reps):"]
        lines += [f"        {call(k, prefix, 'B')}" for k in records] + [""]
    return "\n".join(lines), offsets


def probe(runs: int = 4096, repeats: int = 5, seconds: float = 0.05) -> dict:
    """Time the four forms (module docstring) in this process; ns per run for the three kernels."""
    import numpy as np

    from ..fast import as_sampled
    from ..scenarios.catalog import builtin_path
    from ..scenarios.schema import load_scenario
    from ..sim.build import side_models

    for field, value, low in (("runs", runs, 1), ("repeats", repeats, 1)):
        if not isinstance(value, int) or value < low:
            raise ValueError(f"simd probe: {field} must be an integer >= {low}, got {value!r}")
    if not seconds > 0.0:
        raise ValueError(f"simd probe: seconds must be > 0, got {seconds!r}")
    options = _llvm_setup()
    side = side_models(as_sampled(load_scenario(builtin_path("contact_motion"))))[1]
    text, at = _sources(side)
    space: dict[str, Any] = {}
    exec(compile(text, "<teleadapt simd probe>", "exec"), space)

    rng = np.random.default_rng(0)
    lanes = np.zeros((at["size"], runs))
    n = side.n
    lanes[at["q"] : at["q"] + n] = rng.uniform(-np.pi, np.pi, (n, runs))
    lanes[at["qd"] : at["qd"] + n] = rng.normal(size=(n, runs))
    lanes[at["p"] : at["p"] + len(side.parameter_names)] = rng.uniform(0.5, 2.0, (len(side.parameter_names), runs))
    rows = np.ascontiguousarray(lanes.T)
    cases: dict[str, np.ndarray] = {
        "scalar": rows,
        "lanes_math": lanes,
        "lanes_vector": lanes.copy(),
        "lanes_vector_float32": lanes.astype(np.float32),
    }
    out: dict[str, Any] = {"runs": runs, "llvm_options": options, "robot": side.robot, "kernels": list(KERNELS)}
    for name, buf in cases.items():
        fn = space["lanes_vector" if name == "lanes_vector_float32" else name]
        fn(buf, 1)  # compile
        t = time.perf_counter()
        fn(buf, 1)
        reps = max(1, int(seconds / max(time.perf_counter() - t, 1e-9)))
        best = float("inf")
        for _ in range(repeats):
            t = time.perf_counter()
            fn(buf, reps)
            best = min(best, (time.perf_counter() - t) / reps)
        out[f"{name}_ns"] = best / runs * 1e9
    first = at["M"]
    ref = rows.T[first:]
    for name in ("lanes_math", "lanes_vector", "lanes_vector_float32"):
        got = cases[name][first:].astype(np.float64)
        out[f"{name}_max_abs_diff"] = float(np.max(np.abs(got - ref)))
        scale = np.maximum(np.max(np.abs(ref), axis=1, keepdims=True), 1e-300)  # per output entry
        out[f"{name}_max_rel_diff"] = float(np.max(np.abs(got - ref) / scale))
    return out


def run_probe(timeout_s: float = 600, **kwargs) -> dict:
    """:func:`probe` (with ``kwargs``) in a process of its own (its LLVM settings stay there);
    ``{"error": ...}`` if it fails."""
    code = f"import json; from teleadapt.bench.simd import probe; print(json.dumps(probe(**{kwargs!r})))"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout_s, check=False)
    if res.returncode != 0:
        return {"error": res.stderr.strip().splitlines()[-1] if res.stderr.strip() else "failed"}
    return json.loads(res.stdout.strip().splitlines()[-1])
