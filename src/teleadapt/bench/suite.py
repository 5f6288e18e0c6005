"""The benchmark suite of ``teleadapt bench``: compiled paths against the NumPy reference, in one run.

Every figure is reported as a ratio against the plain NumPy/SciPy implementation of the same computation,
measured in the same process just before (the reference is the library's own NumPy code:
:class:`~teleadapt.control.sampled.SampledPEB` for a controller step and
:func:`~teleadapt.sim.sampled.simulate_sampled` for a run), plus the absolute time on this machine as
context.  Timings are the median of several repeats; warm-up (Numba compilation, or loading it from
Numba's cache) is measured separately and never enters a steady-state figure.

Units
    A *closed-loop step* advances one master-slave pair by one control period: both controllers (law,
    both update laws, projection where configured) and both plants (RK4 with the scenario's substeps).
"""

from __future__ import annotations

import itertools
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from typing import Any

import numpy as np

__all__ = ["TARGETS", "run_suite"]

#: The issue's targets: (key, description, limit, "max" if the figure must stay below it else "min").
TARGETS = (
    ("step_2dof_us", "2-DOF controller step callable from Python [us]", 1.0, "max"),
    ("step_6dof_us", "6-DOF controller step callable from Python [us]", 5.0, "max"),
    ("contact_40s_ms", "40 s contact motion at 1 kHz after warm-up [ms]", 10.0, "max"),
    ("contact_40s_ratio", "40 s contact motion, speed-up over NumPy in the same run", 100.0, "min"),
    # issue 5 asked for 2e7 robot-steps/s; a closed-loop step advances two robots, so 1e7 closed-loop steps/s
    ("batch_steps_per_s", "2-DOF closed-loop batch throughput [closed-loop steps/s = 2 robot-steps/s]", 1e7, "min"),
    ("step_6dof_vs_pinocchio", "6-DOF step, speed-up over the Pinocchio peer called from Python", 4.0, "min"),
)


def _per_call_us(fn, calls: int, repeats: int = 5) -> float:
    """Median over ``repeats`` of the mean time of one call [us]."""
    fn()
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(calls):
            fn()
        out.append((time.perf_counter() - t) / calls * 1e6)
    return statistics.median(out)


def _wall(fn, repeats: int) -> float:
    """Median wall time of ``fn()`` [s] over ``repeats``."""
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return statistics.median(out)


def _cycle(items: list):
    """A function returning the next of ``items`` at every call, round and round."""
    it = itertools.cycle(items)
    return lambda: next(it)


def _moving_samples(q0: np.ndarray, x0: np.ndarray, dt: float, count: int = 1000) -> list:
    """``count`` samples ``(Measurement, Message)`` of a slow motion about ``q0``: every joint swings 0.05 rad
    at 0.5 Hz, the task reading and the peer's message move 1 cm; velocities are not measured."""
    from ..sim.signals import Measurement, Message

    n, m = q0.size, x0.size
    out = []
    for k in range(count):
        s, c = math.sin(math.pi * k * dt), math.cos(math.pi * k * dt)
        meas = Measurement(q=q0 + 0.05 * s * np.linspace(1.0, 0.5, n), x=x0 + 0.01 * s)
        out.append((meas, Message(x=x0 + 0.01 * c, xd=np.full(m, -0.01 * math.pi * s))))
    return out


def _peer_us(description, values: dict, gravity: float, samples: list, calls: int) -> float | None:
    """The Pinocchio peer's step (:mod:`teleadapt.bench.peer`) on the same robot and samples [us], with the
    joint velocity of the samples' motion; None without Pinocchio."""
    from .peer import PinocchioSlotineLi, pinocchio_model

    try:
        model = pinocchio_model(description, values, gravity)
    except (ImportError, ValueError):
        return None
    S, _ = description.chain.task_map(values)
    peer = PinocchioSlotineLi(model, S)
    states = []
    for (meas, msg), (after, _) in zip(samples, samples[1:] + samples[:1], strict=True):
        states.append((meas.q, (after.q - meas.q) * 1e3, msg.x[: len(S)], msg.xd[: len(S)]))
    nxt = _cycle(states)
    return _per_call_us(lambda: peer.step(*nxt()), calls)


def _step_case(label: str, law, dt: float, q0, x0, th_d, th_k, calls: int, say, peer=None) -> dict:
    from ..control.sampled import SampledPEB
    from ..fast.controller import CompiledSampledPEB

    n, m = law.model.n, law.model.m
    ref = SampledPEB(law, dt)
    t = time.perf_counter()
    fast = CompiledSampledPEB.from_sampled(ref)
    st_fast = fast.init(q0, x0, th_d, th_k)
    warm = time.perf_counter() - t
    st_ref = ref.init(q0, x0, th_d, th_k)
    # The arm moves: every call takes the next of a cycle of samples of a slow sinusoid (a sensor at rest
    # would time a different computation: zero velocities), and the estimates evolve by the update laws.
    samples = _moving_samples(np.array(q0, float), np.array(x0, float), dt)
    ys = [np.concatenate([meas.q, meas.x, msg.x, msg.xd]) for meas, msg in samples]
    st_fast.step_packed(ys[0])  # compiles (or loads) step_packed
    nxt_ref, nxt_y, nxt_fast = _cycle(samples), _cycle(ys), _cycle(samples)

    def ref_step():
        meas, msg = nxt_ref()
        ref.step(0.0, meas, msg, st_ref)

    def fast_step():
        meas, msg = nxt_fast()
        fast.step(0.0, meas, msg, st_fast)

    ref_us = _per_call_us(ref_step, max(calls // 20, 200))
    packed_us = _per_call_us(lambda: st_fast.step_packed(nxt_y()), calls)
    step_us = _per_call_us(fast_step, calls)
    peer_us = None
    if peer is not None:
        description, values, gravity = peer
        peer_us = _peer_us(description, values, gravity, samples, max(calls // 10, 200))
    versus = "" if peer_us is None else f" | Pinocchio peer {peer_us:6.1f} us: x{peer_us / packed_us:,.1f}"
    say(
        f"  step {label}: NumPy {ref_us:8.1f} us | compiled {packed_us:6.3f} us packed, {step_us:6.3f} us "
        f"via Measurement | x{ref_us / packed_us:,.0f}{versus}"
    )
    return {
        "model": label,
        "n": n,
        "m": m,
        "p_d": law.model.p_d,
        "w": law.model.w,
        "numpy_us": ref_us,
        "compiled_packed_us": packed_us,
        "compiled_measurement_us": step_us,
        "ratio": ref_us / packed_us,
        "pinocchio_us": peer_us,
        "ratio_pinocchio": None if peer_us is None else peer_us / packed_us,
        "warmup_s": warm,
    }


def _controller_steps(quick: bool, say) -> list[dict]:
    from ..control.peb import AdaptivePEB, PEBGains
    from ..fast import as_sampled
    from ..models.model import side_model
    from ..scenarios.catalog import builtin_path
    from ..scenarios.schema import load_scenario
    from ..sim.build import build_sampled, initial_state

    calls = 2000 if quick else 20000
    out = []
    from .robots import ur5_like

    for label, name in (("2-DOF", "contact_motion"), ("3-DOF", "spatial3_free_motion")):
        sc = as_sampled(load_scenario(builtin_path(name)))
        master, _, ctrl, _ = build_sampled(sc, "proposed")
        x0 = initial_state(sc)
        q0 = x0["q_m"]
        out.append(
            _step_case(
                label,
                ctrl.law,
                1e-3,
                q0,
                master.model.h(q0, master.p),
                x0["theta_hat_md"],
                x0["theta_hat_mk"],
                calls,
                say,
                peer=(sc.master.robot, sc.master.robot.values(sc.master.parameters), sc.gravity),
            )
        )
    if not quick:
        desc = ur5_like()
        say("  6-DOF model: deriving or loading from the kernel cache (minutes on first use)...")
        model = side_model(desc, "operator", gravity=9.81, active=(False, False, False))
        gains = PEBGains(alpha=1.0, K=100.0 * np.eye(3), L_d=np.eye(model.p_d), L_k=np.eye(model.w))
        law = AdaptivePEB(model, gains)
        q0 = np.array(desc.home, float)
        p = model.parameter_vector(desc.values({}))
        th_d, th_k = model.theta_d(p), model.theta_k(p)
        peer = (desc, desc.values({}), 9.81)
        out.append(_step_case("6-DOF", law, 1e-3, q0, model.h(q0, p), th_d, th_k, calls, say, peer=peer))
        out.extend(_urdf_steps(calls, say))
    return out


def _urdf_steps(calls: int, say) -> list[dict]:
    """The published Panda (7 joints) and UR5 (6) of the ``panda_ur5`` scenario, on the numeric RNEA path
    that URDF robots take (how the step grows with the joints on that path)."""
    from ..fast import as_sampled
    from ..scenarios.catalog import builtin_path
    from ..scenarios.schema import load_scenario
    from ..sim.build import build_sampled, initial_state

    sc = as_sampled(load_scenario(builtin_path("panda_ur5")))
    master, slave, ctrl_m, ctrl_s = build_sampled(sc, "proposed")
    x0 = initial_state(sc)
    out = []
    for side, ctrl, tag, spec, label in (
        (master, ctrl_m, "m", sc.master, "7-DOF Panda URDF (RNEA path)"),
        (slave, ctrl_s, "s", sc.slave, "6-DOF UR5 URDF (RNEA path)"),
    ):
        q0 = x0[f"q_{tag}"]
        x = side.model.h(q0, side.plant.p)
        peer = (spec.robot, spec.robot.values(spec.parameters), sc.gravity)
        th_d, th_k = x0[f"theta_hat_{tag}d"], x0[f"theta_hat_{tag}k"]
        out.append(_step_case(label, ctrl.law, sc.timing.dt, q0, x, th_d, th_k, calls // 4, say, peer=peer))
    return out


def _contact_motion(quick: bool, say) -> dict:
    from ..fast import as_sampled, run_batch, simulate_compiled
    from ..scenarios.catalog import builtin_path
    from ..scenarios.schema import load_scenario
    from ..sim.run import simulate

    sc = as_sampled(load_scenario(builtin_path("contact_motion")))
    T = 40.0
    t = time.perf_counter()
    simulate_compiled(sc, "proposed", duration=0.01)
    warm = time.perf_counter() - t
    compiled = _wall(lambda: simulate_compiled(sc, "proposed", duration=T), 3 if quick else 5)
    bare = _wall(lambda: run_batch([sc], "proposed", duration=T, threads=1), 3 if quick else 5)
    T_ref = 4.0 if quick else T
    ref = _wall(lambda: simulate(sc, "proposed", duration=T_ref), 1) * (T / T_ref)
    say(
        f"  contact motion 40 s at 1 kHz: NumPy {ref:.2f} s{' (from a 4 s run)' if quick else ''} | compiled "
        f"{compiled * 1e3:.1f} ms with signals at 100 Hz, {bare * 1e3:.1f} ms metrics only | "
        f"{T / bare:,.0f}x real time | x{ref / compiled:,.0f}"
    )
    return {
        "duration_s": T,
        "dt_s": sc.timing.dt,
        "substeps": sc.timing.substeps,
        "numpy_s": ref,
        "numpy_measured_duration_s": T_ref,
        "compiled_s": compiled,
        "compiled_metrics_only_s": bare,
        "real_time_factor": T / bare,
        "ratio": ref / compiled,
        "ratio_metrics_only": ref / bare,
        "warmup_s": warm,
    }


def _part_loops(mod):
    """Compiled loops that repeat one part of a closed-loop sample of side module ``mod`` ``n`` times."""
    import numba

    @numba.njit
    def controller(b, n):
        for _ in range(n):
            mod.controller_step(b)

    @numba.njit
    def plant(b, n, t, dt, substeps):
        for _ in range(n):
            mod.advance(b, t, dt, substeps)

    @numba.njit
    def signals(b, n, t):
        for _ in range(n):
            mod.true_task(b, t)

    return controller, plant, signals


def _sample_breakdown(contact: dict, say) -> dict:
    """Where one closed-loop sample of the contact motion goes [ns]: each side's controller step, plant
    advance (RK4, the scenario's substeps) and true task signals, each repeated in a compiled loop from the
    state the run has after 1 s (apart, these may sum to more than the sample in the run, which overlaps them)."""
    from ..fast import as_sampled, prepare_batch
    from ..scenarios.catalog import builtin_path
    from ..scenarios.schema import load_scenario

    sc = as_sampled(load_scenario(builtin_path("contact_motion")))
    job = prepare_batch([sc], "proposed", duration=1.0)
    job.run(threads=1)
    dt, sub, reps = sc.timing.dt, sc.timing.substeps, 2000
    parts: dict[str, float] = {}
    for tag, mod, b0 in (("m", job.loop.SM, job.bm_all[0]), ("s", job.loop.SS, job.bs_all[0])):
        controller, plant, signals = _part_loops(mod)
        for name, fn, args in (
            ("controller", controller, ()),
            ("plant", plant, (1.0, dt, sub)),
            ("signals", signals, (1.0,)),
        ):
            fn(b0.copy(), 2, *args)  # compile

            def once(fn=fn, args=args, b0=b0):
                fn(b0.copy(), reps, *args)

            parts[f"{name}_{tag}_ns"] = _wall(once, 5) / reps * 1e9
    sample = contact["compiled_metrics_only_s"] / (round(contact["duration_s"] / contact["dt_s"]) + 1) * 1e9
    parts["parts_ns"] = sum(parts.values())
    parts["sample_ns"] = sample
    say(
        f"  one contact-motion sample: {sample:.0f} ns in the run; apart, controllers {parts['controller_m_ns']:.0f} + "
        f"{parts['controller_s_ns']:.0f} ns, plants (RK4 x {sub}) {parts['plant_m_ns']:.0f} + "
        f"{parts['plant_s_ns']:.0f} ns, true task signals {parts['signals_m_ns']:.0f} + "
        f"{parts['signals_s_ns']:.0f} ns: {parts['parts_ns']:.0f} ns (sensors, channel and metrics not timed)"
    )
    return parts


#: The batch metrics the bench compares between the scalar and the vectorised batch (defined in every run).
_COMPARED = ("rms_position_error", "final_position_error", "max_position_error", "peak_torque_Nm")


def _batch(quick: bool, say) -> list[dict]:
    import dataclasses

    import numba

    from ..fast import BATCH_METRICS, as_sampled, prepare_batch, run_batch
    from ..scenarios.catalog import builtin_path
    from ..scenarios.schema import load_scenario
    from ..sim.run import simulate

    base = as_sampled(load_scenario(builtin_path("contact_motion")))
    compared = [BATCH_METRICS.index(name) for name in _COMPARED]
    T = 0.2 if quick else 1.0
    steps = round(T / base.timing.dt) + 1
    one = dataclasses.replace(base, simulation=dataclasses.replace(base.simulation, output_dt=T))  # no recording
    ref_rate = steps / _wall(lambda: simulate(one, "proposed", duration=T), 1)
    rng = np.random.default_rng(1)
    out = []
    for B in (1, 100, 1000) if quick else (1, 100, 1000, 10000):
        runs = [
            dataclasses.replace(
                base,
                master=dataclasses.replace(base.master, theta_hat_k0=tuple(float(v) for v in rng.uniform(0.8, 1.2, 2))),
            )
            for _ in range(B)
        ]
        run_batch(runs[:1], "proposed", duration=T)  # warm
        run_batch(runs[:1], "proposed", duration=T, vectorised=True)
        t = time.perf_counter()
        job = prepare_batch(runs, "proposed", duration=T)
        setup = time.perf_counter() - t
        lanes = prepare_batch(runs, "proposed", duration=T)
        t = time.perf_counter()
        scalar = job.run()
        wall = time.perf_counter() - t
        t = time.perf_counter()
        vector = lanes.run(vectorised=True)
        wall_v = time.perf_counter() - t
        rate, rate_v = B * steps / wall, B * steps / wall_v
        a, b = scalar[:, compared], vector[:, compared]
        diff = float(np.max(np.abs(b - a) / np.maximum(np.abs(a), 1e-300)))
        say(
            f"  batch {B:>6} runs x {T:g} s: {rate:,.0f} closed-loop steps/s (NumPy {ref_rate:,.0f}) | "
            f"x{rate / ref_rate:,.0f} | {wall:.3f} s, plus {setup:.3f} s packing in Python | vectorised plants "
            f"{rate_v:,.0f} steps/s (x{rate_v / rate:.2f} of scalar, metrics within {diff:.1e} relative)"
        )
        out.append(
            {
                "runs": B,
                "duration_s": T,
                "wall_s": wall,
                "setup_s": setup,
                "steps_per_s": rate,
                "steps_per_s_with_setup": B * steps / (wall + setup),
                "numpy_steps_per_s": ref_rate,
                "ratio": rate / ref_rate,
                "threads": numba.get_num_threads(),
                "vectorised_wall_s": wall_v,
                "vectorised_steps_per_s": rate_v,
                "vectorised_ratio_to_scalar": rate_v / rate,
                "vectorised_max_rel_diff": diff,
            }
        )
    return out


_SECOND_PROCESS = """
import time
t0 = time.perf_counter()
from teleadapt.fast import as_sampled, simulate_compiled
from teleadapt.fast.engine import _prepare
from teleadapt.scenarios.catalog import builtin_path
from teleadapt.scenarios.schema import load_scenario
sc = as_sampled(load_scenario(builtin_path("contact_motion")))
simulate_compiled(sc, "proposed", duration=0.01)
loop = _prepare(sc, "proposed")[0]
print(time.perf_counter() - t0, sum(loop.run.stats.cache_hits.values()), sum(loop.run.stats.cache_misses.values()))
"""


def _second_process(say) -> dict:
    res = subprocess.run(
        [sys.executable, "-c", _SECOND_PROCESS], capture_output=True, text=True, timeout=900, check=False
    )
    if res.returncode != 0:
        return {"error": res.stderr.strip().splitlines()[-1] if res.stderr.strip() else "failed"}
    seconds, hits, misses = res.stdout.split()
    say(
        f"  a second process: import, load and first 10 ms run in {float(seconds):.2f} s "
        f"(Numba cache hits {hits}, misses {misses})"
    )
    return {"start_to_first_run_s": float(seconds), "cache_hits": int(hits), "cache_misses": int(misses)}


def _simd_probe(say) -> dict:
    from .simd import run_probe

    p = run_probe()
    if "error" in p:
        say(f"  SIMD probe failed: {p['error']}")
        return p
    say(
        f"  SIMD probe, plant kernels M, C, G of the 2-DOF arm per run, {p['runs']} runs: scalar "
        f"{p['scalar_ns']:.1f} ns | run index innermost: with libm sin/cos {p['lanes_math_ns']:.1f} ns, "
        f"with vector sin/cos {p['lanes_vector_ns']:.1f} ns (x{p['scalar_ns'] / p['lanes_vector_ns']:.1f}, "
        f"max rel. diff {p['lanes_vector_max_rel_diff']:.1e}), float32 {p['lanes_vector_float32_ns']:.1f} ns "
        f"(max rel. diff {p['lanes_vector_float32_max_rel_diff']:.1e})"
    )
    return p


def _targets(res: dict) -> list[dict]:
    steps = {c["model"]: c["compiled_packed_us"] for c in res["controller_step"]}
    figures = {
        "step_2dof_us": steps.get("2-DOF"),
        "step_6dof_us": steps.get("6-DOF"),
        "contact_40s_ms": res["contact_motion_1khz"]["compiled_metrics_only_s"] * 1e3,
        "contact_40s_ratio": res["contact_motion_1khz"]["ratio_metrics_only"],
        "batch_steps_per_s": max(max(b["steps_per_s"], b["vectorised_steps_per_s"]) for b in res["batch"]),
        "step_6dof_vs_pinocchio": next(
            (c.get("ratio_pinocchio") for c in res["controller_step"] if c["model"] == "6-DOF"), None
        ),
    }
    out = []
    for key, what, limit, sense in TARGETS:
        v = figures[key]
        met = None if v is None else (v <= limit if sense == "max" else v >= limit)
        out.append({"target": key, "what": what, "limit": limit, "value": v, "met": met})
        if met is False and key in _LIMITED_BY:
            out[-1]["limited_by"] = _LIMITED_BY[key](res, limit)
    return out


def _contact_limit(res: dict, limit_ms: float) -> str:
    """What limits the contact motion, from the sample's parts timed in the same run."""
    b, c = res["sample_breakdown"], res["contact_motion_1khz"]
    allowed = limit_ms * 1e6 / round(c["duration_s"] / c["dt_s"])  # ns per sample
    plants, controllers = b["plant_m_ns"] + b["plant_s_ns"], b["controller_m_ns"] + b["controller_s_ns"]
    return (
        f"the target allows {allowed:.0f} ns per sample; timed apart, the two plants (one RK4 step each) take "
        f"{plants:.0f} ns and the two controllers {controllers:.0f} ns"
    )


def _batch_limit(res: dict, limit: float) -> str:
    """What limits the batch: one run per core at the single-run rate measured in the same run."""
    c = res["contact_motion_1khz"]
    single = round(c["duration_s"] / c["dt_s"]) / c["compiled_metrics_only_s"]  # samples/s of one run on one core
    cores = max(b["threads"] for b in res["batch"])
    best = max(res["batch"], key=lambda b: b["vectorised_steps_per_s"])
    why = (
        f"the scalar batch advances one run per core at the single-run rate ({single:.3g} closed-loop steps/s, "
        f"the contact motion): {cores} cores give at most {cores * single:.3g}, so the target needs "
        f"{limit / (cores * single):.1f}x per core; the vectorised batch (plants SIMD across runs, the "
        f"controllers still run by run) gave x{best['vectorised_ratio_to_scalar']:.2f} of the scalar batch "
        f"at {best['runs']} runs: the controllers do not vectorise (docs/architecture.md)"
    )
    p = res.get("simd_probe", {})
    if "lanes_vector_ns" in p:
        why += (
            f"; the SIMD probe of this run: the plant kernels M, C, G with the run index innermost take "
            f"{p['lanes_vector_ns']:.1f} ns per run against {p['scalar_ns']:.1f} ns scalar "
            f"({p['scalar_ns'] / p['lanes_vector_ns']:.1f}x)"
        )
    return why


#: For a target not met, what limits it, from the figures of the same run.
_LIMITED_BY = {"contact_40s_ms": _contact_limit, "batch_steps_per_s": _batch_limit}


def run_suite(quick: bool = False, say=print) -> dict:
    """Run every benchmark; returns the JSON-ready results (``say`` prints progress lines)."""
    import numba

    t0 = time.perf_counter()
    say(
        f"teleadapt bench{' --quick' if quick else ''}: {os.cpu_count()} cores, Numba {numba.__version__}, "
        f"{numba.get_num_threads()} threads"
    )
    res: dict[str, Any] = {
        "meta": {
            "quick": quick,
            "python": platform.python_version(),
            "numpy": np.__version__,
            "numba": numba.__version__,
            "cpu_count": os.cpu_count(),
            "machine": platform.machine(),
            "processor": platform.processor(),
            "commit": _commit(),
            "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        }
    }
    res["controller_step"] = _controller_steps(quick, say)
    res["contact_motion_1khz"] = _contact_motion(quick, say)
    res["sample_breakdown"] = _sample_breakdown(res["contact_motion_1khz"], say)
    res["batch"] = _batch(quick, say)
    res["simd_probe"] = _simd_probe(say)
    res["second_process"] = _second_process(say)
    res["targets"] = _targets(res)
    for t in res["targets"]:
        v = "not measured (--quick)" if t["value"] is None else f"{t['value']:,.3g}"
        mark = "-" if t["met"] is None else ("met" if t["met"] else "NOT met")
        sense = "<=" if t["target"].endswith(("us", "ms")) else ">="
        say(f"  target {t['what']}: {v} ({sense} {t['limit']:g}) {mark}")
        if "limited_by" in t:
            say(f"    limited by: {t['limited_by']}")
    res["meta"]["wall_s"] = time.perf_counter() - t0
    return res


def _commit() -> str | None:
    try:
        return (
            subprocess.run(
                ["git", "rev-parse", "--short", "HEAD"],
                capture_output=True,
                text=True,
                timeout=5,
                check=False,
                cwd=os.path.dirname(__file__),
            ).stdout.strip()
            or None
        )
    except (OSError, subprocess.SubprocessError):
        return None


def write_json(res: dict, path) -> None:
    """Write ``res`` atomically as JSON."""
    tmp = f"{path}.partial"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(res, fh, indent=2)
    os.replace(tmp, path)
