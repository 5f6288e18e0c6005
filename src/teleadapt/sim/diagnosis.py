"""Why the closed loop stopped: the diagnosis a :class:`~teleadapt.sim.closed_loop.SimulationError` carries.

When the exact master-slave loop matrix becomes singular, or a side's ``J_hat`` cannot be inverted, the
message names the cause found at that instant: a diverged state, estimates that reproduce both plants, an
ill-conditioned true or estimated Jacobian (a singular pose), ill-scaled inertia, or estimates that moved
the loop gain to one (gains too large when they change faster than a 1 kHz period).  The functions read the
per-side :class:`~teleadapt.sim.closed_loop.SideEval` that :meth:`~teleadapt.sim.closed_loop.ClosedLoop._evaluate`
builds.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "condition_number",
    "diagnose_loop",
    "diagnose_jacobian",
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
