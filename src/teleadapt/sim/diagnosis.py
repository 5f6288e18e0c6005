"""Why the closed loop stopped: the diagnosis a :class:`~teleadapt.sim.closed_loop.SimulationError` carries.

When the exact master-slave loop matrix becomes singular, or a side's ``J_hat`` cannot be inverted, the
message names the cause found at that instant: a diverged state, estimates that reproduce both plants, an
ill-conditioned true or estimated Jacobian (a singular pose), ill-scaled inertia, or estimates that moved
the loop gain to one (gains too large when they change faster than a 1 kHz period).  The functions read the
per-side :class:`~teleadapt.sim.closed_loop.SideEval` that :meth:`~teleadapt.sim.closed_loop.ClosedLoop._evaluate`
builds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "condition_number",
    "diagnose_loop",
    "diagnose_jacobian",
    "diagnose_divergence",
    "plant_fastest_mode",
    "LastSample",
    "RK4_LIMIT",
    "JACOBIAN_CONDITION",
    "EXACT_LOOP_GAIN",
    "FAST_ADAPTATION",
]

#: Condition number above which a Jacobian (true ``J`` or estimated ``J_hat``) is named as the cause of a
#: failure: ten times that of the built-in scenarios' start poses (at most 2.8).  The two-link runs that
#: failed near the workspace boundary had 25 (``|x0| = 0.995 (l1 + l2)``) to 177 (``0.9999 (l1 + l2)``),
#: those with huge gains at most 2.2.
JACOBIAN_CONDITION = 10.0
#: ``|P - I|`` below which a side's loop gain ``P = J_c M^-1 M_hat J_hat^-1`` counts as the identity, i.e.
#: its estimates reproduce its plant (``P = I`` exactly when ``M_hat = M`` and ``J_hat = J``).
EXACT_LOOP_GAIN = 1e-3
#: Time scale ``|theta_hat| / |d theta_hat/dt|`` [s] below which estimates count as driven by gains too
#: large: a 1 kHz controller's period.  Observed at the failure: 2.4e-14 s with alpha = 2.5e5 1/s and
#: 2.9e-6 s with alpha = 25 1/s (free_motion), 3.4e-3 s with L_d = 2000 and 0.035 s with the paper's gains
#: (planar3_free_motion without joint damping, whose null-space drift keeps theta_hat_d moving).
FAST_ADAPTATION = 1e-3
#: ``|lambda| h`` beyond which classical RK4 does not integrate a decaying real mode ``-lambda`` stably
#: (where its stability region meets the negative real axis: ``1 + z + z^2/2 + z^3/6 + z^4/24 = 1``).
RK4_LIMIT = 2.785
#: ``r dt`` beyond which a velocity loop of rate ``r`` [1/s] closed through a zero-order hold of period ``dt``
#: [s] is unstable (the forward-Euler boundary ``|1 - r dt| = 1``; :mod:`teleadapt.control.tuning` keeps
#: ``r dt <= 0.35`` for a margin).
SAMPLED_LOOP_LIMIT = 2.0
_SIDE_NAMES = {"m": "master", "s": "slave"}


def condition_number(A) -> float:
    """2-norm condition number of ``A`` (rectangular: of its rows), ``inf`` when singular or not finite."""
    A = np.asarray(A, dtype=float)
    if not np.all(np.isfinite(A)):
        return np.inf
    sv = np.linalg.svd(A, compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0.0 else np.inf


def _rel(A, B) -> float:
    """``|A - B| / |B|`` in the 2-norm (singular values: no overflow for entries near 1e300)."""
    scale = np.linalg.norm(B, 2)
    return float(np.linalg.norm(np.asarray(A) - B, 2) / scale) if scale > 0.0 else np.inf


def _vec(v) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in np.ravel(v)) + "]"


def _facts(e) -> dict:
    """What the diagnosis compares on one side: conditioning of ``J``, ``J_hat``, ``M`` and the estimates
    against the truth, from the side's :class:`~teleadapt.sim.closed_loop.SideEval`."""
    side, tag = e.side, e.tag
    mdl = side.model
    th_d, th_k = e.theta_hat_d, e.theta_hat_k
    f = dict(
        tag=tag,
        name=_SIDE_NAMES[tag],
        side=side,
        q=e.q,
        qd=e.qd,
        th_k=th_k,
        th_d=th_d,
        finite=all(np.all(np.isfinite(v)) for v in (e.q, e.qd, th_d, th_k)),
    )
    if not f["finite"]:
        return f
    J_hat = mdl.J_k(e.q, th_k)
    M_hat = (mdl.Y_M(e.q) @ th_d).T
    f.update(
        x=e.x,
        M=e.M,
        cond_J=condition_number(e.J),
        cond_J_hat=condition_number(J_hat),
        theta_k=mdl.theta_k(e.p),
        err_M=_rel(M_hat, e.M),
        err_J=_rel(J_hat, e.J),
        P=None,
        gain_error=np.inf,
        prep=getattr(e, "prep", None),  # not yet set when this side's own prepare failed
    )
    if f["prep"] is not None:  # the loop gain P = J_c M^-1 A, A = M_hat J_hat^-1
        try:
            f["P"] = e.J_c @ np.linalg.solve(e.M, f["prep"].A)
            f["gain_error"] = float(np.linalg.norm(f["P"] - np.eye(f["P"].shape[0]), 2))
        except np.linalg.LinAlgError:
            pass
    return f


def _inertia_condition(sides) -> float:
    """``cond(diag(M_m, M_s))``: the true inertia of both sides, as the loop matrix holds it (``n_m + n_s``
    square: the two sides may differ in their joint count)."""
    fm, fs = sides
    n_m, n_s = fm["M"].shape[0], fs["M"].shape[0]
    D = np.zeros((n_m + n_s, n_m + n_s))
    D[:n_m, :n_m], D[n_m:, n_m:] = fm["M"], fs["M"]
    return condition_number(D)


def _gains(sides) -> str:
    parts = []
    for f in sides:
        g, t = f["side"].controller.gains, f["tag"]
        parts.append(
            f"alpha_{t} = {g.alpha:.3g} 1/s, |K_{t}| = {np.linalg.norm(g.K, 2):.3g}, "
            f"|L_{t}d| = {np.linalg.norm(g.L_d, 2):.3g}, |L_{t}k| = {np.linalg.norm(g.L_k, 2):.3g}"
        )
    return "; ".join(parts)


def _diverged(sides) -> str | None:
    bad = [f["name"] for f in sides if not f["finite"]]
    if not bad:
        return None
    return (
        f"the state of the {' and '.join(bad)} is not finite (joint angles, velocities or estimates "
        f"overflowed): the loop diverged, most likely because the gains are too large ({_gains(sides)}); "
        "reduce alpha, K or L"
    )


def _jacobian_cause(f: dict) -> str | None:
    """(a) the true or the estimated Jacobian is ill-conditioned at this pose."""
    t = f["tag"]
    where = f"q_{t} = {_vec(f['q'])} rad, x_{t} = {_vec(f['x'])}"
    if f["cond_J"] > JACOBIAN_CONDITION:
        return (
            f"the true Jacobian J_{t} of the {f['name']} is ill-conditioned at this pose (condition number "
            f"{f['cond_J']:.3g} > {JACOBIAN_CONDITION:g} at {where}): a singular or nearly singular "
            f"configuration (the arm stretched to the workspace boundary or folded onto its base); keep it "
            f"away from there: move {f['name']}.x0 away from the workspace boundary and the base"
        )
    if f["cond_J_hat"] > JACOBIAN_CONDITION:
        return (
            f"the estimated Jacobian J_hat_{t} = J(q_{t}, theta_hat_{t}k = {_vec(f['th_k'])}) of the "
            f"{f['name']} is ill-conditioned (condition number {f['cond_J_hat']:.3g} > {JACOBIAN_CONDITION:g} "
            f"at {where}) though the true one is not ({f['cond_J']:.3g}, theta_{t}k = {_vec(f['theta_k'])}): "
            f"the kinematic estimate is singular at this pose; start from another {f['name']}.theta_hat_k0, "
            f"bound it (protection.theta_hat_{t}k_bounds) or use protection.damped_inverse"
        )
    return None


def _inertia_cause(sides, max_loop_condition: float) -> str | None:
    """(b) the true inertia of the two sides, ``diag(M_m, M_s)``, holds half or more of the limit's decades."""
    fm, fs = sides
    cond_D, limit = _inertia_condition(sides), np.sqrt(max_loop_condition)
    if not cond_D >= limit:
        return None
    name, value, owner = max(
        ((nm, v, f["name"]) for f in sides for nm, v in _robot_parameters(f["side"])), key=lambda e: abs(e[1])
    )
    return (
        f"the true inertia is ill-conditioned or ill-scaled: cond(diag(M_m, M_s)) = {cond_D:.3g} >= "
        f"sqrt(max_loop_condition) = {limit:.3g}, half or more of the limit's decades "
        f"(|M_m| = {np.linalg.norm(fm['M'], 2):.3g}, |M_s| = {np.linalg.norm(fs['M'], 2):.3g}); the largest "
        f"parameter is {owner}.parameters.{name} = {value:.3g}: check the parameters' values and units"
    )


def _robot_parameters(side):
    """``(name, value)`` of a side's true parameters, the exogenous-force slots left out."""
    mdl = side.model
    forces = set(i for i in mdl.force_index if i >= 0)
    return [
        (nm, float(v)) for i, (nm, v) in enumerate(zip(mdl.parameter_names, side.p, strict=True)) if i not in forces
    ]


def _exact_cause(sides) -> str | None:
    """(c) both loop gains are the identity: the estimates reproduce both plants."""
    fm, fs = sides
    if not max(fm["gain_error"], fs["gain_error"]) < EXACT_LOOP_GAIN:
        return None
    return (
        f"each side's loop gain J M^-1 M_hat J_hat^-1 is the identity (|P - I| = {fm['gain_error']:.2g} "
        f"master, {fs['gain_error']:.2g} slave < {EXACT_LOOP_GAIN:g}; |M_hat - M|/|M| = {fm['err_M']:.2g}, "
        f"{fs['err_M']:.2g}; |J_hat - J|/|J| = {fm['err_J']:.2g}, {fs['err_J']:.2g}): the estimates are close "
        "to exact on both sides, which leaves the common acceleration undetermined. "
        "Use peer_acceleration = 'filtered'"
    )


def _adaptation_time(f: dict) -> float:
    """``|theta_hat| / |d theta_hat/dt|`` [s], the shorter of the dynamic and kinematic estimates; the
    dynamic rate is evaluated with the (undetermined) peer acceleration left out."""
    prep, side = f["prep"], f["side"]
    q, qd = f["q"], f["qd"]
    th_d_dot = side.controller.finish(prep, q, qd, np.zeros(side.model.m), f["th_d"])[1]
    times = [
        np.linalg.norm(th) / np.linalg.norm(rate)
        for th, rate in ((f["th_d"], th_d_dot), (f["th_k"], prep.theta_hat_k_dot))
        if np.linalg.norm(rate) > 0.0
    ]
    return float(min(times, default=np.inf))


def _moving_estimates_cause(sides) -> str:
    """(d) nothing ill-conditioned, estimates far from exact: the loop gain reached 1 as the estimates moved;
    gains are named too large when the estimates change faster than :data:`FAST_ADAPTATION`."""
    fm, fs = sides
    lam = np.linalg.eigvals(fm["P"] @ fs["P"])
    cond_J = max(max(f["cond_J"], f["cond_J_hat"]) for f in sides)
    tau = min(_adaptation_time(f) for f in sides)
    if tau < FAST_ADAPTATION:
        remedy = (
            f"shorter than a 1 kHz controller's period ({FAST_ADAPTATION:g} s): the gains are too large for "
            f"the exact loop ({_gains(sides)}): reduce alpha, K or L, or use peer_acceleration = 'filtered'"
        )
    else:
        remedy = (
            f"with gains {_gains(sides)}: adapt more slowly (smaller L) or use peer_acceleration = "
            "'filtered', which has no algebraic loop"
        )
    return (
        f"neither the Jacobians (condition numbers <= {cond_J:.3g}) nor the inertia (cond(diag(M_m, M_s)) = "
        f"{_inertia_condition(sides):.3g}) is ill-conditioned, and the estimates are far from exact (|P - I| = "
        f"{fm['gain_error']:.2g} master, {fs['gain_error']:.2g} slave, P = J M^-1 M_hat J_hat^-1; "
        f"|M_hat - M|/|M| = {fm['err_M']:.2g}, {fs['err_M']:.2g}): the loop gain P_m P_s has reached an "
        f"eigenvalue 1 (|1 - lambda| = {np.min(np.abs(1.0 - lam)):.2g}) as the estimates moved; they change "
        f"on a time scale |theta_hat| / |d theta_hat/dt| of {tau:.2g} s, {remedy}"
    )


def diagnose_loop(mm, ss, max_loop_condition: float) -> str:
    """Why the exact master-slave loop matrix is singular, from the sides' :class:`SideEval` (master, slave).

    The first that applies: the state is not finite (diverged); (c) both loop gains
    ``P = J_c M^-1 M_hat J_hat^-1`` are the identity within :data:`EXACT_LOOP_GAIN` (the estimates reproduce
    both plants, which leaves the common acceleration undetermined); (a) a true or estimated Jacobian
    has a condition number above :data:`JACOBIAN_CONDITION` and/or (b) ``cond(diag(M_m, M_s)) >=
    sqrt(max_loop_condition)`` (the true inertia alone holds half the decades of the limit, since
    ``cond(L) <= cond(D) cond(D^-1 L)``); else (d) the estimates, far from exact, moved until ``P_m P_s``
    has an eigenvalue 1 (``det L = det M_m det M_s det(I - P_m P_s)``), and if they change on a time scale
    below :data:`FAST_ADAPTATION` the gains are named too large.
    """
    sides = [_facts(mm), _facts(ss)]
    diverged = _diverged(sides)
    if diverged is not None:
        return diverged
    exact = _exact_cause(sides)
    if exact is not None:
        return exact
    causes = [c for c in (*map(_jacobian_cause, sides), _inertia_cause(sides, max_loop_condition)) if c]
    return "; and ".join(causes) if causes else _moving_estimates_cause(sides)


def diagnose_jacobian(own) -> str:
    """Why one side's ``J_hat`` could not be inverted: a diverged state, a singular pose (the true
    Jacobian ill-conditioned too) or a kinematic estimate singular at a regular pose."""
    f = _facts(own)
    diverged = _diverged([f])  # None while the state is finite
    if diverged is not None:
        return diverged
    cause = _jacobian_cause(f) or (
        f"its condition number is {f['cond_J_hat']:.3g} at q_{f['tag']} = {_vec(f['q'])} rad"
    )
    return f"the estimated Jacobian J_hat_{f['tag']} of the {f['name']} cannot be inverted: {cause}"


# -- a sampled run's state that became non-finite ----------------------------------------------------------
@dataclass(frozen=True)
class LastSample:
    """One side's last finite sample of a sampled run: its true plant and law, the state ``q`` [rad],
    ``qd`` [rad/s], the estimates and the torque ``tau`` [N m] held over the sample that diverged, and
    which of the side's signals were no longer finite after it (``("q_s", "qd_s")``, empty if unknown)."""

    tag: str
    t: float
    plant: Any
    law: Any
    q: np.ndarray
    qd: np.ndarray
    theta_hat_d: np.ndarray
    theta_hat_k: np.ndarray
    tau: np.ndarray
    bad: tuple[str, ...] = ()
    rk4: bool = True  # the plant integrated by classical RK4 (False: MuJoCo's own integrator)


def plant_fastest_mode(plant, t: float, q, qd, tau) -> float:
    """Largest ``|eigenvalue|`` [1/s] of the plant's ODE ``(q, qd)' = (qd, qdd(t, q, qd, tau))`` at the given
    state under the held torque, its Jacobian by central differences (friction, a wall, an attached hand or
    environment: whatever the plant's acceleration contains); ``inf`` where it cannot be evaluated."""
    q, qd = np.asarray(q, float), np.asarray(qd, float)
    n = q.size
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    try:
        with np.errstate(all="ignore"):
            for j in range(2 * n):
                step = 1e-6 * max(1.0, abs(q[j] if j < n else qd[j - n]))
                dq, dv = np.zeros(n), np.zeros(n)
                (dq if j < n else dv)[j % n] = step
                hi = plant.acceleration(t, q + dq, qd + dv, tau)
                lo = plant.acceleration(t, q - dq, qd - dv, tau)
                A[n:, j] = (hi - lo) / (2 * step)
        lam = np.linalg.eigvals(A)
    except (ValueError, np.linalg.LinAlgError, OverflowError):
        return np.inf
    return float(np.max(np.abs(lam))) if np.all(np.isfinite(lam)) else np.inf


def _friction_share(plant, q) -> float:
    """The fastest mode [1/s] of the plant's joint friction alone at rest, ``max eig(M^-1 diag(B_v + F_c /
    v_c))`` (its slope at zero velocity), 0 without friction."""
    fr = getattr(plant, "friction", None)
    if fr is None or not fr.active:
        return 0.0
    D = np.diag(np.asarray(fr.viscous, float) + np.asarray(fr.coulomb, float) / fr.v_c)
    M = plant.model.M(q, plant.p)
    return float(np.max(np.abs(np.linalg.eigvals(np.linalg.solve(M, D)))))


def _loop_rate(e: LastSample) -> float:
    """The side's velocity-loop rate ``max eig(M^-1 (J_hat^T K J_hat + k_D I))`` [1/s] at the sample."""
    from ..control.loop_rate import velocity_loop_rate

    law = e.law
    J_hat = law.model.J_k(e.q, e.theta_hat_k)
    M = e.plant.model.M(e.q, e.plant.p)
    return velocity_loop_rate(M, J_hat, law.gains.K, getattr(law, "joint_damping", 0.0))


def diagnose_divergence(samples: list[LastSample], dt: float, substeps: int, start: Sequence[LastSample] = ()) -> str:
    """Why a sampled run's state became non-finite, from each side's last finite sample (and its first,
    ``start``, where a divergence grew from the beginning): what went non-finite, then the first cause that
    applies on either side at either instant — the plant too stiff for RK4 at ``h = dt / substeps`` (its
    fastest mode ``lambda`` with ``lambda h > RK4_LIMIT``: the continuous engine's stiffness diagnosis, here
    on the plant the sample integrates; joint friction named when it makes the mode), a velocity loop too
    fast for the sample (``r dt > SAMPLED_LOOP_LIMIT``), else the rates found, so that a user sees which
    side, which signal and how far from stable."""
    bad = [b for e in samples for b in e.bad] or [f"the {_SIDE_NAMES[e.tag]}'s state" for e in samples]
    head = f"{', '.join(bad)} became non-finite after the sample at t = {samples[0].t:.6g} s"
    for group in (list(start), list(samples)):
        causes, facts = _divergence_causes(group, dt, substeps) if group else ([], [])
        if causes:
            break
    if not causes:
        causes.append("neither plant is too stiff for RK4 nor either velocity loop too fast for dt there")
    return f"{head}: {'; and '.join(causes)} (at t = {group[0].t:.6g} s: {'; '.join(facts)})"


def _divergence_causes(samples: list[LastSample], dt: float, substeps: int) -> tuple[list[str], list[str]]:
    """``(causes, facts)`` of :func:`diagnose_divergence` at one instant."""
    h = dt / substeps
    facts, causes = [], []
    for e in samples:
        name = _SIDE_NAMES[e.tag]
        lam = plant_fastest_mode(e.plant, e.t, e.q, e.qd, e.tau)
        fric = _friction_share(e.plant, e.q)
        try:
            rate = _loop_rate(e)
        except (ValueError, np.linalg.LinAlgError):
            rate = np.inf
        facts.append(
            f"{name}: |qd| = {np.max(np.abs(e.qd)):.3g} rad/s, |tau| = {np.max(np.abs(e.tau)):.3g} N m, "
            f"plant mode {lam:.3g} 1/s, velocity loop {rate:.3g} 1/s"
        )
        if e.rk4 and np.isfinite(lam) and lam * h > RK4_LIMIT:
            need = int(np.ceil(lam * dt / RK4_LIMIT))
            why = (
                f"its joint friction ({name}.friction: viscous up to {max(e.plant.friction.viscous):.3g} N m s/rad, "
                f"Coulomb up to {max(e.plant.friction.coulomb):.3g} N m, a mode of {fric:.3g} 1/s on its inertia) "
                "makes it stiff"
                if fric >= 0.5 * lam
                else "its dynamics (inertia, friction, contact, hand) are that stiff there"
            )
            causes.append(
                f"the {name}'s plant has a mode of {lam:.3g} 1/s, and RK4 with h = dt / substeps = {h:.3g} s "
                f"integrates only modes below {RK4_LIMIT / h:.3g} 1/s (lambda h = {lam * h:.3g} > {RK4_LIMIT}): "
                f"{why}; raise timing.substeps to at least {need} or make the plant less stiff"
            )
        elif rate * dt > SAMPLED_LOOP_LIMIT:
            causes.append(
                f"the {name}'s velocity loop max eig(M^-1 (J_hat^T K J_hat + k_D I)) = {rate:.3g} 1/s is too fast for "
                f"the sample: r dt = {rate * dt:.3g} > {SAMPLED_LOOP_LIMIT:g} (the rule keeps r dt <= 0.35, "
                f"teleadapt.control.tuning): reduce K_{e.tag} (and joint_damping) or dt"
            )
    return causes, facts
