"""The Lyapunov-Krasovskii functional of the delay-robust law along a run (docs/delay.md).

For a run of the ``delay_robust`` controller over a constant one-way delay ``T_ms`` (master to slave) and
``T_sm`` (slave to master), :func:`krasovskii` evaluates, at the recorded samples,

    L = sum_i [ 1/2 s_i^T M_i s_i + 1/2 |theta_tilde_id|^2_{L_id^-1} + 1/2 |theta_tilde_ik|^2_{L_ik^-1} ]
        + alpha |x_m - x_s|_K^2
        + alpha sum_j int_{t - T_j}^{t} (sigma - t + T_j) |xd_j(sigma)|_K^2 d sigma

with ``s_i = qd_i - J_hat_i^-1 (-alpha e_i)``, ``e_i = x_i - x_j(t - T_j)`` (the peer's position as it
arrives), and the bound of its derivative

    dL/dt <= -(1 - alpha (T_ms + T_sm)) sum_i |xd_i|_K^2 - alpha^2 sum_i |e_i|_K^2 - sum_i |Y_ik theta_tilde_ik|_K^2.

With ``delay_robust``'s kinematic update on the local prediction error (``theta_hat_k_dot = 2 L_k Y_k^T K
(xd - J_hat qd)``, ``law.kinematic_update == "prediction"``) the functional weights the kinematic term by
``beta = 1`` and the coupling and Krasovskii terms by ``c = 1/2`` (Young's inequality with weight 1/2 on the
uncancelled cross term ``2 v^T K Y_k theta_tilde_k``), and the bound is ``c`` times the first two terms
above plus ``-(2 beta - 1) sum_i |Y_ik theta_tilde_ik|_K^2``; with the paper's coupled update (28)
``beta = c = 1`` and the bound is the one above.

The true state comes from the recorded signals (true ``q``, ``qd``, ``x``, ``xd``); the peer's delayed
position and velocity from the same record ``T_j`` earlier (before ``T_j`` it is the peer's initial
position at rest, the message primed at the start).  The delays must be whole multiples of the record
spacing.  An analysis quantity: it uses the true inertia and parameters, which the controller never sees.
"""

from __future__ import annotations

import numpy as np

__all__ = ["krasovskii"]


def _delayed(a: np.ndarray, shift: int, rest: bool) -> np.ndarray:
    """``a`` shifted ``shift`` samples later; before that its first value (``rest``: zeros)."""
    out = np.empty_like(a)
    out[:shift] = 0.0 if rest else a[0]
    out[shift:] = a[: a.shape[0] - shift]
    return out


def krasovskii(sc, r, T_ms: float, T_sm: float) -> dict[str, np.ndarray]:
    """``L`` (its three parts) and the right-hand side of the bound on ``dL/dt`` at each recorded sample.

    ``sc``: the scenario run (the same gains on both sides), ``r`` its ``delay_robust`` result, ``T_ms``,
    ``T_sm`` [s] the one-way delays.  Returns ``t``, ``L``, ``U`` (the Lyapunov part), ``W`` (the
    Krasovskii integrals) and ``bound`` (the right-hand side above, <= 0 when ``alpha (T_ms + T_sm) < 1``).
    """
    from ..sim.build import build_sides

    sides = build_sides(sc, "delay_robust")
    g = sides[0].controller.gains
    # weights of the functional (docs/delay.md, step 1): beta on the kinematic term, c on the rest
    beta, c, c_y = (1.0, 0.5, 1.0) if sides[0].controller.kinematic_update == "prediction" else (1.0, 1.0, 1.0)
    alpha, K = g.alpha, g.K
    dt = float(r.t[1] - r.t[0])
    delay = {"m": T_ms, "s": T_sm}  # of the messages each side sends
    shift = {tag: round(T / dt) for tag, T in delay.items()}
    for tag, T in delay.items():
        if abs(shift[tag] * dt - T) > 1e-9:
            raise ValueError(f"the delay {T:g} s must be a whole number of record spacings {dt:g} s")
    n = r.t.size
    U = np.zeros(n)
    bound = np.zeros(n)
    xd_norm = {}
    for tag, peer, side in (("m", "s", sides[0]), ("s", "m", sides[1])):
        law, plant = side.controller, side.plant
        mdl = plant.model
        x_p = _delayed(r[f"x_{peer}"], shift[peer], rest=False)
        xd_p = _delayed(r[f"xd_{peer}"], shift[peer], rest=True)
        gi = law.gains
        if not (gi.alpha == alpha and np.array_equal(gi.K, K)):
            raise ValueError("krasovskii: the functional is stated for the same alpha and K on both sides")
        L_d_inv, L_k_inv = np.linalg.inv(gi.L_d), np.linalg.inv(gi.L_k)
        ws = law.workspace()
        for k in range(n):
            q, qd, x, xd = (r[f"{name}_{tag}"][k] for name in ("q", "qd", "x", "xd"))
            th_d, th_k = r[f"theta_hat_{tag}d"][k], r[f"theta_hat_{tag}k"][k]
            law.prepare(q, qd, x, xd, x_p[k], xd_p[k], th_d, th_k, ws=ws)
            p = plant.p_at(float(r.t[k]))
            d_d = mdl.theta_d(p) - th_d
            d_k = mdl.theta_k(p) - th_k
            U[k] += 0.5 * ws.s @ mdl.M(q, p) @ ws.s + 0.5 * d_d @ L_d_inv @ d_d + 0.5 * beta * d_k @ L_k_inv @ d_k
            yk = mdl.Y_k(q, qd) @ d_k
            bound[k] -= c * alpha**2 * ws.dx @ K @ ws.dx + c_y * yk @ K @ yk
        xd_norm[tag] = np.einsum("ij,jk,ik->i", r[f"xd_{tag}"], K, r[f"xd_{tag}"])
    dx = r["x_m"] - r["x_s"]
    U += c * alpha * np.einsum("ij,jk,ik->i", dx, K, dx)
    W = np.zeros(n)
    for tag in ("m", "s"):  # int_{t-T}^t (sigma - t + T) |xd(sigma)|^2, trapezoid; xd = 0 before the start
        T_j, w, f = delay[tag], shift[tag], xd_norm[tag]
        for k in range(n):
            lo = max(0, k - w)
            sig = r.t[lo : k + 1]
            W[k] += c * alpha * np.trapezoid((sig - r.t[k] + T_j) * f[lo : k + 1], sig) if k > lo else 0.0
    bound -= c * (1.0 - alpha * (T_ms + T_sm)) * (xd_norm["m"] + xd_norm["s"])
    return {"t": r.t.copy(), "L": U + W, "U": U, "W": W, "bound": bound}
