"""Gains and the sample rate: how large ``K`` (and ``joint_damping``) may be for a controller period ``dt``.

The feedback of (24) is ``-J_hat^T K (J_hat qd - xd_r) = -J_hat^T K J_hat s`` (plus ``-k_D s`` with joint
damping), so the sliding variable of one side obeys ``M s_dot = -(J_hat^T K J_hat + k_D I) s + ...``.  Its
modes decay at the rates

    r = eig(M^-1 (J_hat^T K J_hat + k_D I))      [1/s],

and the fastest, ``r_max``, is what the sample rate has to resolve: ``K`` is a task-space gain, so a light
arm (small ``M``) or a long one (large ``J_hat``) turns the same ``K`` into a much faster loop.  In
continuous time any ``r_max`` is stable; a 1 kHz controller that estimates ``qd`` by a filtered backward
difference (``control/sampled.py``) diverges once ``r_max dt`` is of order one half, and with encoder
quantization the kinematic estimates start to drift already at about a third (measured in
docs/architecture.md, "Gains and the sample rate").  The rule::

    r_max * dt <= RATE_DT_LIMIT = 0.35

evaluated with the true inertia at the initial configuration and the initial kinematic estimates.
:func:`max_stable_gain_scale` gives the factor by which ``K`` and ``k_D`` (both enter ``r`` linearly) must
be scaled to meet it; :func:`sample_rate_check` applies the rule to a scenario.
"""

from __future__ import annotations

from .loop_rate import velocity_loop_rate

__all__ = ["RATE_DT_LIMIT", "max_stable_gain_scale", "sample_rate_check", "velocity_loop_rate"]

#: Largest ``r_max * dt`` the rule accepts (see the module docstring and docs/architecture.md).
RATE_DT_LIMIT = 0.35


def max_stable_gain_scale(rate: float, dt: float, limit: float = RATE_DT_LIMIT) -> float:
    """Factor ``<= 1`` by which ``K`` and ``k_D`` must be multiplied so that ``rate * dt <= limit``."""
    if not dt > 0.0:
        raise ValueError(f"dt must be > 0 s, got {dt!r}")
    return min(1.0, limit / (float(rate) * dt)) if rate > 0.0 else 1.0


def sample_rate_check(sc, dt: float | None = None, limit: float = RATE_DT_LIMIT) -> dict:
    """The rule applied to scenario ``sc`` at controller period ``dt`` (default: the scenario's, 1 ms
    for a continuous one).

    Returns ``{"dt", "limit", "rates": {"m": r, "s": r}, "rate_dt": {...}, "ok": bool,
    "gain_scale": factor}`` — ``gain_scale`` is what ``K_m, K_s`` and ``joint_damping`` must be multiplied
    by (1 when the rule holds).  The baseline's loop is the same, so one check covers both controllers.
    """
    from ..sim.build import build_sides, initial_state

    dt = float(sc.timing.dt if dt is None else dt)
    sides = build_sides(sc, sc.controllers[0])
    x0 = initial_state(sc)
    kd = float(sc.gains.get("joint_damping") or 0.0)
    rates = {}
    for side, tag in zip(sides, ("m", "s"), strict=True):
        q = x0[f"q_{tag}"]
        M = side.model.M(q, side.p)
        J_hat = side.model.J_k(q, x0[f"theta_hat_{tag}k"])
        rates[tag] = velocity_loop_rate(M, J_hat, sc.gains[f"K_{tag}"], kd)
    worst = max(rates.values())
    return {
        "dt": dt,
        "limit": limit,
        "rates": rates,
        "rate_dt": {k: v * dt for k, v in rates.items()},
        "ok": worst * dt <= limit,
        "gain_scale": max_stable_gain_scale(worst, dt, limit),
    }
