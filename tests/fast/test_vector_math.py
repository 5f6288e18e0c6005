"""Vectorisable ``sin``/``cos`` and kernels printed with the run index innermost (issue 16, item 2).

References: the C library's ``sin``/``cos`` as Numba calls them (what every compiled kernel uses), and
each kernel's flat-buffer form (:meth:`Kernel.numba_source`) run on one run's buffer at a time.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from checks import kernel_records
from teleadapt.bench.simd import run_probe
from teleadapt.fast import vector_math
from teleadapt.models.kernel import Kernel


@njit
def _both(x, s_vec, c_vec, s_lib, c_lib):
    for i in range(x.size):
        s_vec[i] = vector_math.sin(x[i])
        c_vec[i] = vector_math.cos(x[i])
        s_lib[i] = math.sin(x[i])
        c_lib[i] = math.cos(x[i])


@pytest.mark.parametrize("reach", [3.2, 100.0, 1e4, 1e6])
def test_vector_sin_cos_agree_with_the_c_library_to_two_units_in_the_last_place(reach):
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.uniform(-reach, reach, 200_000), np.arange(-2000, 2001) * (np.pi / 2), [1e-300, -0.0]])
    s, c, s_ref, c_ref = (np.empty_like(x) for _ in range(4))
    _both(x, s, c, s_ref, c_ref)
    for got, ref in ((s, s_ref), (c, c_ref)):
        err = np.abs(got - ref)
        assert err.max() <= 2**-52
        away = np.abs(ref) > 1e-3  # near a zero the reduction's absolute error is what counts
        assert np.all(err[away] <= 2 * np.spacing(np.abs(ref[away])))
    assert s[-2] == 1e-300 and c[-1] == 1.0


def test_vector_sin_cos_of_nan_and_infinity_are_nan():
    x = np.array([np.nan, np.inf, -np.inf])
    out = [np.empty(3) for _ in range(4)]
    _both(x, *out[:2], *out[2:])
    assert np.all(np.isnan(out[0])) and np.all(np.isnan(out[1]))


def test_vector_sin_cos_beyond_the_range_stay_bounded_and_finite():
    """A diverging run reaches huge angles: there the values are not libm's, but they stay finite and within
    [-1, 1] (a little more, from the polynomials), so the plant's inertia stays a finite matrix as with libm."""
    rng = np.random.default_rng(2)
    x = np.concatenate(
        [s * 10.0 ** rng.uniform(6.5, 308, 100_000) for s in (1.0, -1.0)] + [[1.7e308, 2.0**63, 2.0**64]]
    )
    out = [np.empty_like(x) for _ in range(4)]
    _both(x, *out[:2], *out[2:])
    for v in out[:2]:
        assert np.all(np.isfinite(v)) and np.max(np.abs(v)) <= 1.0 + 1e-9


def test_lanes_form_with_the_run_index_innermost_computes_each_runs_kernel():
    """``lanes_source`` on ``B[slot, run]``: with math's sin/cos every run's output equals the flat-buffer
    kernel's on that run's own buffer bit for bit; with the vector sin/cos to rounding (relative 1e-15 of
    each output's magnitude over the runs)."""
    rng = np.random.default_rng(3)
    runs = 37
    for fn in kernel_records():
        kernel = fn.kernel
        namespace = {"math": math, "np": np, "vector_math": vector_math}
        exec(kernel.numba_source(), namespace)
        exec(kernel.lanes_source("kl_", "math"), namespace)
        exec(kernel.lanes_source("kv_", "vector"), namespace)
        offsets, at = [], 2
        for _, scalars in kernel.args:
            offsets.append(at)
            at += len(scalars) + 1
        lanes = rng.uniform(-1.0, 1.0, (at + kernel.size + 3, runs))
        for o, (_, scalars) in zip(offsets, kernel.args, strict=True):
            lanes[o : o + len(scalars)] = rng.uniform(0.2, 1.5, (len(scalars), runs))
        rows = np.ascontiguousarray(lanes.T)
        for r in range(runs):
            namespace[f"k_{kernel.name}"](rows[r], *offsets, at)
        with_math, with_vector = lanes.copy(), lanes.copy()
        namespace[f"kl_{kernel.name}"](with_math, *offsets, at)
        namespace[f"kv_{kernel.name}"](with_vector, *offsets, at)
        np.testing.assert_array_equal(with_math, rows.T, err_msg=kernel.name)  # outputs, and nothing else written
        scale = np.maximum(np.abs(rows.T).max(axis=1, keepdims=True), 1e-300)
        assert np.all(np.abs(with_vector - rows.T) <= 1e-15 * scale), kernel.name


def test_lanes_form_refuses_an_unknown_trigonometry():
    kernel = Kernel(name="v", args=(("q", ("q1",)),), shape=(1,), assignments=(), stores=(((0,), "q1"),))
    assert "for _r in range(_B.shape[1]):" in kernel.lanes_source()
    with pytest.raises(ValueError, match="trig must be 'math' or 'vector'"):
        kernel.lanes_source(trig="svml")


def test_simd_probe_compiles_the_lanes_forms_with_numba_and_states_each_forms_error():
    """The bench's probe in its own process (Numba-compiled, LLVM's vectoriser settings on): the libm
    lanes form is bit-equal to the scalar kernels, the vector one within rounding, float32 within its
    precision and not exact.  Its timings are the bench's business, not asserted here."""
    p = run_probe(runs=64, repeats=1, seconds=0.001)
    assert "error" not in p, p
    assert p["lanes_math_max_abs_diff"] == 0.0
    assert p["lanes_vector_max_rel_diff"] <= 1e-15
    assert 1e-9 < p["lanes_vector_float32_max_rel_diff"] <= 2**-22
    assert all(p[f"{k}_ns"] > 0 for k in ("scalar", "lanes_math", "lanes_vector", "lanes_vector_float32"))


@pytest.mark.parametrize("kwargs,match", [({"runs": 0}, "runs must be an integer >= 1"), ({"seconds": 0.0}, "seconds")])
def test_simd_probe_refuses_an_empty_measurement(kwargs, match):
    from teleadapt.bench.simd import probe

    with pytest.raises(ValueError, match=match):
        probe(**kwargs)
