"""Sampled-data operation: controllers every ``dt`` with zero-order-hold torques, plants in between.

Timing of one sample ``k`` (``t_k = k dt``):

1. the sensors read each plant (encoder quantization, seeded Gaussian noise, task-space sensor);
2. each controller steps with its own measurement and the peer's message of the previous sample
   (an ideal channel with one sample of transport delay, as in a real two-computer set-up);
3. the torques are held constant over ``[t_k, t_k + dt)`` while each plant is integrated with the
   classical fourth-order Runge-Kutta method on ``substeps`` equal sub-intervals.  Given the torques,
   master and slave are independent, so each plant is integrated on its own.

The plant may have joint friction the controllers know nothing about (:mod:`teleadapt.sim.friction`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..control.sampled import Measurement, SampledPEB
from .closed_loop import Side, SimulationError
from .friction import Friction
from .result import Result

__all__ = ["SensorModel", "simulate_sampled"]


@dataclass(frozen=True)
class SensorModel:
    """What the hardware measures.  ``encoder_counts``: counts per revolution (None: exact angles)."""

    encoder_counts: int | None = None
    joint_noise_std: float = 0.0  # [rad]
    task_noise_std: float = 0.0  # [m]
    measure_velocity: bool = False  # True: exact q_dot and x_dot are available (tachometers)
    seed: int = 0

    def read(self, rng, q, qd, x, xd):
        qm = q
        if self.encoder_counts is not None:
            step = 2.0 * math.pi / self.encoder_counts
            qm = np.round(q / step) * step
        if self.joint_noise_std > 0.0:
            qm = qm + rng.normal(0.0, self.joint_noise_std, q.size)
        xm = x + rng.normal(0.0, self.task_noise_std, x.size) if self.task_noise_std > 0.0 else x
        if self.measure_velocity:
            return qm, xm, qd, xd
        return qm, xm, None, None


def _plant_rhs(side: Side, friction: Friction, t: float, q, qd, tau):
    mdl = side.model
    p = side.p_at(t)
    rhs = tau - mdl.C(q, qd, p) @ qd - mdl.G(q, p) + friction.torque(qd)
    return qd, np.linalg.solve(mdl.M(q, p), rhs)


def _rk4(side, friction, t, q, qd, tau, h):
    k1q, k1v = _plant_rhs(side, friction, t, q, qd, tau)
    k2q, k2v = _plant_rhs(side, friction, t + h / 2, q + h / 2 * k1q, qd + h / 2 * k1v, tau)
    k3q, k3v = _plant_rhs(side, friction, t + h / 2, q + h / 2 * k2q, qd + h / 2 * k2v, tau)
    k4q, k4v = _plant_rhs(side, friction, t + h, q + h * k3q, qd + h * k3v, tau)
    return (q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q), qd + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v))


def simulate_sampled(
    master: Side,
    slave: Side,
    ctrl_m: SampledPEB,
    ctrl_s: SampledPEB,
    q0_m,
    q0_s,
    theta0: dict,
    duration: float,
    dt: float,
    *,
    substeps: int = 2,
    sensors: SensorModel = SensorModel(),
    output_every: int = 1,
    progress=None,
    meta: dict | None = None,
) -> Result:
    """Run the sampled loop for ``duration`` [s]; ``duration / dt`` must be an integer."""
    steps = round(duration / dt)
    if not dt > 0.0 or abs(steps * dt - duration) > 1e-9 * max(1.0, duration):
        raise ValueError(f"dt must be > 0 and divide the duration {duration:g} s, got {dt!r}")
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps!r}")
    rng = np.random.default_rng(sensors.seed)
    sides = [(master, ctrl_m, master.friction, "m"), (slave, ctrl_s, slave.friction, "s")]
    q = {"m": np.array(q0_m, float), "s": np.array(q0_s, float)}
    qd = {"m": np.zeros_like(q["m"]), "s": np.zeros_like(q["s"])}
    state = {}
    for side, ctrl, _, tag in sides:
        p = side.p_at(0.0)
        state[tag] = ctrl.init(
            q[tag], side.model.h(q[tag], p), theta0[f"theta_hat_{tag}d"], theta0[f"theta_hat_{tag}k"]
        )
    msg = {tag: tuple(a.copy() for a in SampledPEB.message(state[tag])) for tag in ("m", "s")}
    records: list[dict] = []
    times: list[float] = []
    h = dt / substeps
    failure = None
    for k in range(steps + 1):
        t = k * dt
        try:
            with np.errstate(all="ignore"):  # finiteness is checked explicitly
                taus, new_msg, true = _sample(sides, sensors, rng, q, qd, msg, state, t, dt)
                if k % output_every == 0 or k == steps:
                    record = _record(sides, q, qd, true, taus, state, msg, t)
                    times.append(t)
                    records.append(record)
        except (SimulationError, np.linalg.LinAlgError) as exc:
            failure = (
                t,
                f"t = {t:.6g} s: the estimated Jacobian is singular ({exc})"
                if isinstance(exc, np.linalg.LinAlgError)
                else str(exc),
            )
            break
        msg = new_msg
        if k == steps:
            break
        for side, _ctrl, fr, tag in sides:
            try:
                with np.errstate(all="ignore"):  # finiteness is checked explicitly below
                    for i in range(substeps):
                        q[tag], qd[tag] = _rk4(side, fr, t + i * h, q[tag], qd[tag], taus[tag], h)
            except (ValueError, OverflowError):  # math.cos(inf) in a generated kernel
                q[tag] = np.full_like(q[tag], np.nan)
            if not (np.all(np.isfinite(q[tag])) and np.all(np.isfinite(qd[tag]))):
                failure = (t + dt, f"t = {t + dt:.6g} s: the state of side '{tag}' became non-finite")
        if failure is not None:
            break
        if progress is not None:
            progress(t + dt)
    result = Result(t=np.array(times), signals=stack_records(records), meta=dict(meta or {}))
    if failure is not None:
        result.meta.update(status="failed", failure={"time_s": float(failure[0]), "reason": failure[1]})
        raise SimulationError(failure[1], time=float(failure[0]), result=result if records else None)
    return result


def stack_records(records: list[dict]) -> dict[str, np.ndarray]:
    """Per-sample dicts of signals stacked into ``(T, k)`` arrays (empty when nothing was recorded)."""
    return {key: np.array([r[key] for r in records]) for key in records[0]} if records else {}


def _sample(sides, sensors, rng, q, qd, msg, state, t, dt):
    """Step 2 of the timing above: every controller reads its sensors and the peer's last message."""
    true = {}
    for side, _ctrl, _fr, tag in sides:
        p = side.p_at(t)
        J = side.model.J(q[tag], p)
        true[tag] = (p, side.model.h(q[tag], p), J @ qd[tag], J)
    taus, new_msg = {}, {}
    for _side, ctrl, _fr, tag in sides:
        peer = "s" if tag == "m" else "m"
        qm, xm, qdm, xdm = sensors.read(rng, q[tag], qd[tag], true[tag][1], true[tag][2])
        meas = Measurement(q=qm, x=xm, x_peer=msg[peer][0], xd_peer=msg[peer][1], qd=qdm, xd=xdm)
        taus[tag] = ctrl.step(t, dt, meas, state[tag]).copy()
        new_msg[tag] = tuple(a.copy() for a in SampledPEB.message(state[tag]))
    return taus, new_msg, true


def _record(sides, q, qd, true, taus, state, msg, t) -> dict:
    out: dict = {"loop_cond": np.array([np.nan])}
    V = 0.0
    for side, ctrl, fr, tag in sides:
        peer = "s" if tag == "m" else "m"
        mdl = side.model
        p, x, xd, J = true[tag]
        _, qdd = _plant_rhs(side, fr, t, q[tag], qd[tag], taus[tag])
        xdd = J @ qdd + mdl.J_dot(q[tag], qd[tag], p) @ qd[tag]
        mi, bi, ki = side.impedance
        f_star = side.force(t)
        if mdl.kind == "operator":
            out["f_h"] = f_star - (mi * xdd + bi * xd + ki * x)
        else:
            out["f_e"] = f_star + mi * xdd + bi * xd + ki * x
        st = state[tag]
        # V with the true state: s = qd - J_hat^-1 (xd_peer - alpha dx) from exact task signals
        law = ctrl.law
        x_peer, xd_peer = true[peer][1], true[peer][2]
        prep = law.prepare(q[tag], qd[tag], x, xd, x_peer, xd_peer, st.theta_hat_d, st.theta_hat_k)
        Vi = law.lyapunov(prep, mdl.M(q[tag], p), mdl.theta_d(p), mdl.theta_k(p), st.theta_hat_d, st.theta_hat_k)
        V += Vi
        out.update(
            {
                f"q_{tag}": q[tag].copy(),
                f"qd_{tag}": qd[tag].copy(),
                f"qdd_{tag}": qdd,
                f"x_{tag}": x,
                f"xd_{tag}": xd,
                f"xdd_{tag}": xdd,
                f"tau_{tag}": taus[tag],
                f"s_{tag}": prep.s,
                f"V_{tag}": np.array([Vi]),
                f"theta_hat_{tag}d": st.theta_hat_d.copy(),
                f"theta_hat_{tag}k": st.theta_hat_k.copy(),
                f"theta_{tag}d": mdl.theta_d(p),
            }
        )
    out["V"] = np.array([V])
    return out
