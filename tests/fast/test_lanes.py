"""The vectorised batch (teleadapt.fast.lanes_template, loop_template.batch_lanes) against the scalar path."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from teleadapt.fast import BATCH_METRICS, as_sampled, prepare_batch
from teleadapt.scenarios.catalog import builtin_path
from teleadapt.scenarios.schema import load_scenario

COL = {name: i for i, name in enumerate(BATCH_METRICS)}
STATE = ("q", "qd", "theta_hat_d", "theta_hat_k", "tau")


def _runs(name: str, count: int, seed: int = 1):
    """``count`` runs of a built-in scenario at 1 kHz that differ in the master's kinematic estimate."""
    base = as_sampled(load_scenario(builtin_path(name)))
    rng = np.random.default_rng(seed)
    return [
        dataclasses.replace(
            base,
            master=dataclasses.replace(base.master, theta_hat_k0=tuple(float(v) for v in rng.uniform(0.8, 1.2, 2))),
        )
        for _ in range(count)
    ]


def _slot(mod, rows: np.ndarray, name: str) -> np.ndarray:
    o, n = mod.LAYOUT[name]
    return rows[:, o : o + n]


def test_the_lanes_plant_is_the_scalar_plant_run_by_run():
    """``advance_lanes`` on ``B[slot, run]`` against ``advance`` on each run's own buffer: 37 runs at random
    states and torques, half with Coulomb friction, some with a zero force amplitude, three RK4 substeps."""
    job = prepare_batch(_runs("contact_motion", 1), "proposed", duration=0.01)
    rng = np.random.default_rng(7)
    for mod, row in ((job.loop.SM, job.bm_all[0]), (job.loop.SS, job.bs_all[0])):
        A = np.repeat(row[None, :], 37, axis=0)
        n = mod.N
        A[:, mod.Q : mod.Q + n] = rng.uniform(-np.pi, np.pi, (37, n))
        A[:, mod.QD : mod.QD + n] = rng.normal(0.0, 1.0, (37, n))
        A[:, mod.TAU : mod.TAU + n] = rng.normal(0.0, 20.0, (37, n))
        A[::2, mod.F_COUL : mod.F_COUL + n] = rng.uniform(0.1, 1.0, (19, n))
        A[:, mod.V_C] = 0.05
        A[::5, mod.F_A : mod.F_A + mod.MT] = 0.0
        B = np.ascontiguousarray(A.T)
        for r in range(37):
            assert mod.advance(A[r], 0.37, 1e-3, 3)
        mod.advance_lanes(B, 0.37, 1e-3, 3)
        for name in ("q", "qd", "p_t", "M", "k1v", "k4v"):
            want, got = _slot(mod, A, name), _slot(mod, B.T, name)
            scale = np.max(np.abs(want))
            assert scale > 0.0 and np.max(np.abs(got - want)) <= 1e-15 * scale, (mod.KIND, name)
        assert not np.array_equal(_slot(mod, A, "qd")[::2], _slot(mod, A, "qd")[1::2])  # friction acted


def _agree(job_a, job_b, got_a, got_b, tol: float = 1e-12) -> None:
    """Metrics and final states of two batches of the same runs agree to ``tol`` of each quantity's scale."""
    for name in ("diverged", "samples", "settling_time_s"):
        np.testing.assert_array_equal(got_b[:, COL[name]], got_a[:, COL[name]], err_msg=name)
    ok = got_a[:, COL["diverged"]] == 0.0
    for name in ("rms_position_error", "final_position_error", "max_position_error"):
        # errors are differences of positions of about 1 m: held to tol of a metre
        assert np.max(np.abs(got_b[ok, COL[name]] - got_a[ok, COL[name]])) <= tol, name
    peak = got_a[ok, COL["peak_torque_Nm"]]
    assert np.max(np.abs(got_b[ok, COL["peak_torque_Nm"]] - peak)) <= tol * np.max(peak)
    for mod, a, b in ((job_a.loop.SM, job_a.bm_all, job_b.bm_all), (job_a.loop.SS, job_a.bs_all, job_b.bs_all)):
        for name in STATE:
            want, got = _slot(mod, a[ok], name), _slot(mod, b[ok], name)
            assert np.max(np.abs(got - want)) <= tol * max(np.max(np.abs(want)), 1.0), (mod.KIND, name)


@pytest.mark.parametrize("scenario", ["contact_motion", "free_motion"])
def test_a_vectorised_batch_agrees_with_the_scalar_batch(scenario):
    """21 runs, 0.3 s at 1 kHz, in blocks of 7 (lanes=8) over two threads: metrics and final states of each run
    as in the scalar batch to 1e-12 of their scale; the runs differ from each other far more."""
    runs = _runs(scenario, 21)
    scalar, vector = (prepare_batch(runs, "proposed", duration=0.3) for _ in range(2))
    a = scalar.run(threads=2)
    b = vector.run(threads=2, vectorised=True, lanes=8)
    assert vector.why_not_vectorised() is None
    _agree(scalar, vector, a, b)
    spread = np.ptp(a[:, COL["final_position_error"]])
    assert spread > 1e-6  # the runs really differ: 1e-12 is a sharp test
    assert np.all(a[:, COL["samples"]] == 301)


def test_runs_that_stop_stop_alone_at_the_scalar_batchs_sample():
    """Of five runs, one has gains 1e7 times too high (its state stops being finite) and one an estimated link
    length of zero, put into its buffer (its estimated Jacobian is singular at once): each stops at the same
    sample as in the scalar batch, its metrics NaN; the other three go on to the end and agree."""
    runs = _runs("free_motion", 5)
    wild = runs[2]
    runs[2] = dataclasses.replace(
        wild, gains={**wild.gains, "K_m": wild.gains["K_m"] * 1e7, "K_s": wild.gains["K_s"] * 1e7}
    )
    scalar, vector = (prepare_batch(runs, "proposed", duration=0.5) for _ in range(2))
    for job in (scalar, vector):
        o, _ = job.loop.SM.LAYOUT["theta_hat_k"]
        job.bm_all[4, o + 1] = 0.0
    a = scalar.run(threads=1)
    b = vector.run(threads=1, vectorised=True, lanes=5)
    assert a[2, COL["diverged"]] == 1.0 and 2 < a[2, COL["samples"]] < 501
    assert a[4, COL["diverged"]] == 1.0 and a[4, COL["samples"]] == 1
    assert np.all(np.isnan(b[[2, 4], COL["rms_position_error"]]))
    assert np.all(a[[0, 1, 3], COL["samples"]] == 501)
    _agree(scalar, vector, a, b)


def test_a_plant_the_lanes_do_not_cover_is_refused_by_name():
    runs = _runs("contact_motion", 3)
    job = prepare_batch(runs, "proposed", duration=0.01)
    job.bs_all[1, job.loop.SS.WALL_ON] = 1.0
    assert "wall" in job.why_not_vectorised()
    with pytest.raises(ValueError, match="slave side of some run has a wall"):
        job.run(vectorised=True)
    for lanes in (0, 5000, 2.5, True):
        with pytest.raises(ValueError, match=r"lanes must be an integer in \[1, 4096\]"):
            prepare_batch(runs, "proposed", duration=0.01).run(vectorised=True, lanes=lanes)
    noisy = prepare_batch([as_sampled(load_scenario(builtin_path("rehab_experiment")))], "proposed", duration=0.01)
    with pytest.raises(ValueError, match="sensor noise"):
        noisy.run(vectorised=True)
    chain = prepare_batch([load_scenario(builtin_path("panda_ur5"))], "proposed", duration=0.01)
    with pytest.raises(ValueError, match="recursive Newton-Euler"):
        chain.run(vectorised=True)


def test_a_side_module_with_lanes_is_renamed_when_vector_math_changes():
    """The lanes kernels have vector_math compiled in, and Numba's cache notices changes of the generated
    file only: its text carries the hash of vector_math's source (a stale cache once kept the old sin/cos)."""
    import hashlib
    from pathlib import Path

    from teleadapt.fast import vector_math
    from teleadapt.fast.codegen import module_name, side_module_source
    from teleadapt.sim.build import side_models

    side = side_models(_runs("contact_motion", 1)[0])[1]
    text = side_module_source(side)
    digest = hashlib.sha256(Path(vector_math.__file__).read_bytes()).hexdigest()[:16]
    assert f"# teleadapt.fast.vector_math {digest}" in text and "LANES = True" in text
    assert module_name("side", text.replace(digest, "0" * 16)) != module_name("side", text)
