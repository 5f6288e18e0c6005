"""The sampled-data master-slave loop in compiled form, one run or a batch of runs.

A *template* (see :mod:`teleadapt.fast.codegen`): the generated module imports the master side's module
as ``SM`` and the slave side's as ``SS`` (both made from :mod:`teleadapt.fast.side_template`) and pastes
the text below the marker.  The timing is that of :mod:`teleadapt.sim.sampled`: at sample ``k`` both
plants are read, each controller steps with the newest peer message delivered by then, the torques are
held while each plant takes ``substeps`` RK4 steps.

Channel: ``d_m[k]``, ``d_s[k]`` are the delivery offsets [samples] of the message each side sends at
sample ``k`` (>= 1, or -1: lost), from :meth:`teleadapt.sim.channel.NetworkChannel.schedule`; empty
arrays mean the one-sample channel (every offset 1).  As :class:`~teleadapt.sim.channel.Channel`, a
receiver keeps the newest message by send time and holds it until a newer one arrives; a ring of the last
``max offset + 1`` messages per sender holds those still in flight.

Streaming metrics (``METRICS``, :data:`teleadapt.fast.layout.BATCH_METRICS`, written at the indices
``I_<NAME>`` the generated module defines) are accumulated at every sample from the true task positions, so a batch
run needs no recorded signals.
"""

# SM, SS, METRICS and the I_* indices are defined by the generated module (ruff: F821 is ignored for the
# templates in pyproject.toml)
import math

import numpy as np
from numba import prange

# --- template ---
#: Status codes of :func:`run`.
OK, SINGULAR, NONFINITE = 0, 1, 2
#: Small functions Numba inlines into their callers.
INLINE = ("_copy", "_accumulate")


def _copy(src, o_src, dst, o_dst, size):
    for i in range(size):
        dst[o_dst + i] = src[o_src + i]


def _max_offset(d):
    out = 1
    for k in range(d.size):
        out = max(out, d[k])
    return out


def _arrive(d, k, arrivals, steps):
    """Note that the message sent at sample ``k`` arrives at ``k + d[k]`` (unless lost or after the end)."""
    off = d[k] if d.size else 1
    if off >= 0 and k + off <= steps:
        arrivals[k + off] = max(arrivals[k + off], k)


def _step_controllers(bm, bs, msg_m, msg_s):
    """Both controllers step with the peer message each holds (``msg_s``: the slave's, read by the master);
    False if an estimated Jacobian is singular."""
    _copy(msg_s, 0, bm, SM.M_XP, SM.MT)
    _copy(msg_s, SS.MT, bm, SM.M_XDP, SM.MT)
    _copy(msg_m, 0, bs, SS.M_XP, SS.MT)
    _copy(msg_m, SM.MT, bs, SS.M_XDP, SS.MT)
    return SM.controller_step(bm) and SS.controller_step(bs)


def run(bm, bs, steps, dt, substeps, every, rec, noise, draw, seed, threshold, metrics, d_m, d_s):
    """Advance one master-slave run ``steps`` samples of ``dt`` [s]; returns ``(status, sample)``.

    ``bm``, ``bs``: the side buffers, with plant state ``Q, QD``, estimates ``TH_D, TH_K`` and every
    configuration slot filled.  ``every > 0``: signals are recorded every ``every`` samples, and at the last
    one, into ``rec`` (:data:`SM.RECORD` of the master, then of the slave, then ``V``, then the ages [s]
    of the messages the master and the slave stepped with).  ``d_m``, ``d_s``: the channel's delivery
    offsets (module docstring).  Sensor noise: ``draw = False`` reads standard normal draws from ``noise``
    in order (NumPy's stream, for agreement with ``sim.sampled``); ``draw = True`` draws them here from
    Numba's generator seeded with ``seed`` (a batch).
    ``metrics`` receives :data:`METRICS`; errors are those of the true task positions ``||x_m - x_s||``.
    """
    per_m, per_s = SM.noise_per_sample(bm), SS.noise_per_sample(bs)
    fresh = np.empty(per_m + per_s)
    if draw:
        np.random.seed(seed)
    msg_m, msg_s = np.empty(2 * SM.MT), np.empty(2 * SS.MT)
    live_init(bm, bs, msg_m, msg_s)
    # the channel: what each receiver holds (msg_m: the master's message the slave holds), the send sample
    # of it (-1: the one primed at initialisation), rings of messages in flight, and arrivals per sample
    ring_len_m, ring_len_s = _max_offset(d_m) + 1, _max_offset(d_s) + 1
    ring_m, ring_s = np.empty((ring_len_m, 2 * SM.MT)), np.empty((ring_len_s, 2 * SS.MT))
    arr_m, arr_s = np.full(steps + 1, -1, np.int64), np.full(steps + 1, -1, np.int64)
    held_m, held_s = -1, -1
    w_rec = SM.RECORD_WIDTH + SS.RECORD_WIDTH
    acc = np.zeros(ACC_SIZE)
    acc[ACC_LAST_ABOVE] = -1.0
    status, k, row, o_noise = OK, 0, 0, 0
    for k in range(steps + 1):
        t = k * dt
        SM.true_task(bm, t)
        SS.true_task(bs, t)
        if draw:
            for i in range(per_m + per_s):
                fresh[i] = np.random.standard_normal()
            SS.sense(bs, fresh, SM.sense(bm, fresh, 0))
        else:
            o_noise = SS.sense(bs, noise, SM.sense(bm, noise, o_noise))
        if arr_m[k] > held_m:  # the newest of the master's messages delivered now
            held_m = arr_m[k]
            _copy(ring_m[held_m % ring_len_m], 0, msg_m, 0, 2 * SM.MT)
        if arr_s[k] > held_s:
            held_s = arr_s[k]
            _copy(ring_s[held_s % ring_len_s], 0, msg_s, 0, 2 * SS.MT)
        if not _step_controllers(bm, bs, msg_m, msg_s):
            status = SINGULAR
            break
        _accumulate(bm, bs, acc, k, threshold)
        if every > 0 and (k % every == 0 or k == steps):  # the end point is always recorded
            _copy(bs, SS.X_T, bm, SM.M_XP, SM.MT)  # the peer's true task signals, for V
            _copy(bs, SS.XD_T, bm, SM.M_XDP, SM.MT)
            _copy(bm, SM.X_T, bs, SS.M_XP, SS.MT)
            _copy(bm, SM.XD_T, bs, SS.M_XDP, SS.MT)
            v = SM.record(bm, t, SM.M_XP, SM.M_XDP, rec, row, 0)
            v += SS.record(bs, t, SS.M_XP, SS.M_XDP, rec, row, SM.RECORD_WIDTH)
            rec[row, w_rec] = v
            rec[row, w_rec + 1] = t - max(held_s, 0) * dt  # the master stepped with the slave's message
            rec[row, w_rec + 2] = t - max(held_m, 0) * dt
            row += 1
        _copy(bm, SM.X_EST, ring_m[k % ring_len_m], 0, 2 * SM.MT)  # send
        _copy(bs, SS.X_EST, ring_s[k % ring_len_s], 0, 2 * SS.MT)
        _arrive(d_m, k, arr_m, steps)
        _arrive(d_s, k, arr_s, steps)
        if k == steps:
            break
        if not (SM.advance(bm, t, dt, substeps) and SS.advance(bs, t, dt, substeps)):
            status = NONFINITE
            break
    _write_metrics(metrics, acc, status, k, steps, dt)
    return status, k


#: The streaming sums of :func:`_accumulate`, in one small array per run.
ACC_SUM_SQ, ACC_E_MAX, ACC_E, ACC_PEAK, ACC_LAST_ABOVE, ACC_SIZE = 0, 1, 2, 3, 4, 5


def _accumulate(bm, bs, acc, k, threshold):
    """Add sample ``k`` to the streaming metrics: ``e = ||x_m - x_s||`` of the true task positions, its
    squares' sum, its largest value, the last sample with ``e >= threshold``, and the largest ``|tau|``."""
    e2 = 0.0
    for i in range(SM.MT):
        d = bm[SM.X_T + i] - bs[SS.X_T + i]
        e2 += d * d
    e = math.sqrt(e2)
    acc[ACC_E] = e
    acc[ACC_SUM_SQ] += e2
    acc[ACC_E_MAX] = max(acc[ACC_E_MAX], e)
    if e >= threshold:
        acc[ACC_LAST_ABOVE] = k
    peak = acc[ACC_PEAK]
    for i in range(SM.N):
        peak = max(peak, abs(bm[SM.TAU + i]))
    for i in range(SS.N):
        peak = max(peak, abs(bs[SS.TAU + i]))
    acc[ACC_PEAK] = peak


def _write_metrics(metrics, acc, status, k, steps, dt):
    """:data:`METRICS` of a run that stopped at sample ``k`` with ``status`` (NaN but ``diverged`` unless OK)."""
    nan = math.nan
    if status == OK:
        last_above = acc[ACC_LAST_ABOVE]
        settled = nan if last_above == steps else (last_above + 1) * dt
        metrics[I_SETTLING_TIME_S] = 0.0 if last_above < 0 else settled
        metrics[I_RMS_POSITION_ERROR] = math.sqrt(acc[ACC_SUM_SQ] / (steps + 1))
        metrics[I_FINAL_POSITION_ERROR] = acc[ACC_E]
        metrics[I_MAX_POSITION_ERROR] = acc[ACC_E_MAX]
        metrics[I_PEAK_TORQUE_NM] = acc[ACC_PEAK]
        metrics[I_DIVERGED] = 0.0
    else:
        for i in range(metrics.size):
            metrics[i] = nan
        metrics[I_DIVERGED] = 1.0
    metrics[I_SAMPLES] = k + 1


def live_init(bm, bs, msg_m, msg_s):
    """What :func:`run` does before its first sample (and the start of a live run, :mod:`teleadapt.play`).

    ``msg_m``, ``msg_s`` (``2 MT`` each) receive the messages each receiver holds at the start.
    """
    SM.true_task(bm, 0.0)
    SS.true_task(bs, 0.0)
    _copy(bm, SM.Q, bm, SM.M_Q, SM.N)  # SampledPEB.init(q0, h(q0)) with exact values
    _copy(bm, SM.X_T, bm, SM.M_X, SM.MT)
    _copy(bs, SS.Q, bs, SS.M_Q, SS.N)
    _copy(bs, SS.X_T, bs, SS.M_X, SS.MT)
    SM.controller_init(bm)
    SS.controller_init(bs)
    _copy(bm, SM.X_EST, msg_m, 0, 2 * SM.MT)  # X_EST and XD_EST are adjacent slots
    _copy(bs, SS.X_EST, msg_s, 0, 2 * SS.MT)


def live_advance(bm, bs, k0, steps, dt, substeps, delay_m, delay_s, ring_m, ring_s, msg_m, msg_s, held):
    """Advance a live run from sample ``k0`` by ``steps`` samples; returns ``(status, samples done)``.

    The same sample as :func:`run` (read, deliver, step both controllers, send, hold the torques over
    ``substeps`` RK4 steps), resumable: the state stays in the buffers, the channel in ``ring_m``,
    ``ring_s`` (rows: the messages sent at sample ``j`` in row ``j % rows``), ``msg_m``, ``msg_s`` (what
    each receiver holds) and ``held`` (the send samples of those, -1: the initial one).  The channel is a
    constant delay of ``delay_m``, ``delay_s`` >= 1 samples, which may change between calls; a receiver
    keeps the newest message, so a shorter delay delivers at once and a longer one holds the last.  Rows
    must exceed the delay.  Sensor noise is drawn from Numba's generator.  Afterwards the true task
    signals are those of the state reached (sample ``k0 + done``).
    """
    per_m, per_s = SM.noise_per_sample(bm), SS.noise_per_sample(bs)
    fresh = np.empty(per_m + per_s)
    rows_m, rows_s = ring_m.shape[0], ring_s.shape[0]
    status, done = OK, 0
    for k in range(k0, k0 + steps):
        t = k * dt
        SM.true_task(bm, t)
        SS.true_task(bs, t)
        for i in range(per_m + per_s):
            fresh[i] = np.random.standard_normal()
        SS.sense(bs, fresh, SM.sense(bm, fresh, 0))
        if k - delay_m > held[0]:  # the master's message sent delay_m samples ago arrives now
            held[0] = k - delay_m
            _copy(ring_m[held[0] % rows_m], 0, msg_m, 0, 2 * SM.MT)
        if k - delay_s > held[1]:
            held[1] = k - delay_s
            _copy(ring_s[held[1] % rows_s], 0, msg_s, 0, 2 * SS.MT)
        if not _step_controllers(bm, bs, msg_m, msg_s):
            status = SINGULAR
            break
        _copy(bm, SM.X_EST, ring_m[k % rows_m], 0, 2 * SM.MT)
        _copy(bs, SS.X_EST, ring_s[k % rows_s], 0, 2 * SS.MT)
        if not (SM.advance(bm, t, dt, substeps) and SS.advance(bs, t, dt, substeps)):
            status = NONFINITE
            break
        done += 1
    SM.true_task(bm, (k0 + done) * dt)
    SS.true_task(bs, (k0 + done) * dt)
    return status, done


def batch(bm_all, bs_all, steps, dt, substeps, seeds, threshold, metrics):
    """:func:`run` for every row of ``bm_all``, ``bs_all`` (one run each), in parallel over the cores.

    Rows are advanced in place; ``metrics[r]`` receives run ``r``'s :data:`METRICS`.  Sensor noise is
    drawn from Numba's generator seeded with ``seeds[r]`` (a stream of its own, not NumPy's).
    """
    rec = np.empty((1, 1))
    none = np.empty(0)
    one_sample = np.empty(0, np.int64)
    for r in prange(bm_all.shape[0]):
        run(
            bm_all[r],
            bs_all[r],
            steps,
            dt,
            substeps,
            0,
            rec,
            none,
            True,
            seeds[r],
            threshold,
            metrics[r],
            one_sample,
            one_sample,
        )


batch.parallel = True


def batch_lanes(bm_all, bs_all, steps, dt, substeps, threshold, metrics, lanes):
    """:func:`batch` with each plant advanced for ``lanes`` runs at once (``SM.advance_lanes``: SIMD).

    The runs are split into blocks of at most ``lanes``, in parallel over the cores; within a block every
    run takes each sample as :func:`run` does (one-sample channel, no sensor noise: the caller checks),
    then both plants of all its running runs advance together on the transposed buffers.  Each run's
    numbers are :func:`batch`'s but for the last bits of ``sin``/``cos`` in the plant.
    """
    runs = bm_all.shape[0]
    blocks = (runs + lanes - 1) // lanes
    for blk in prange(blocks):
        r0 = blk * lanes
        r1 = min(r0 + lanes, runs)
        _lanes_block(bm_all, bs_all, r0, r1, steps, dt, substeps, threshold, metrics)


batch_lanes.parallel = True


def _lanes_block(bm_all, bs_all, r0, r1, steps, dt, substeps, threshold, metrics):
    """Advance runs ``r0 .. r1 - 1`` to the end (:func:`batch_lanes`); rows are taken whole (C layout)."""
    runs = r1 - r0
    pm, ps = np.ascontiguousarray(bm_all[r0:r1].T), np.ascontiguousarray(bs_all[r0:r1].T)  # B[slot, run]
    msg_m, msg_s = np.empty((runs, 2 * SM.MT)), np.empty((runs, 2 * SS.MT))
    acc = np.zeros((runs, ACC_SIZE))
    status = np.full(runs, -1, np.int64)  # -1: running
    stop = np.zeros(runs, np.int64)  # the sample at which each run stopped
    none = np.empty(0)
    for r in range(runs):
        live_init(bm_all[r0 + r], bs_all[r0 + r], msg_m[r], msg_s[r])
        acc[r, ACC_LAST_ABOVE] = -1.0
    for k in range(steps + 1):
        t = k * dt
        running = 0
        for r in range(runs):
            if status[r] >= 0:
                continue
            bm, bs = bm_all[r0 + r], bs_all[r0 + r]
            SM.true_task(bm, t)
            SS.true_task(bs, t)
            SS.sense(bs, none, SM.sense(bm, none, 0))
            # the one-sample channel: each holds the peer's message of the sample before (the primed one at 0)
            if not _step_controllers(bm, bs, msg_m[r], msg_s[r]):
                status[r], stop[r] = SINGULAR, k
                continue
            _accumulate(bm, bs, acc[r], k, threshold)
            _copy(bm, SM.X_EST, msg_m[r], 0, 2 * SM.MT)  # send
            _copy(bs, SS.X_EST, msg_s[r], 0, 2 * SS.MT)
            if k == steps:
                status[r], stop[r] = OK, k
                continue
            for i in range(SM.N):
                pm[SM.TAU + i, r] = bm[SM.TAU + i]
            for i in range(SS.N):
                ps[SS.TAU + i, r] = bs[SS.TAU + i]
            running += 1
        if running == 0:
            break
        SM.advance_lanes(pm, t, dt, substeps)
        SS.advance_lanes(ps, t, dt, substeps)
        for r in range(runs):
            if status[r] >= 0:
                continue
            ok = _take_state(pm, r, bm_all[r0 + r], SM.Q, SM.QD, SM.N)
            ok &= _take_state(ps, r, bs_all[r0 + r], SS.Q, SS.QD, SS.N)
            if not ok:
                status[r], stop[r] = NONFINITE, k
    for r in range(runs):
        _write_metrics(metrics[r0 + r], acc[r], status[r], stop[r], steps, dt)


def _take_state(B, r, b, o_q, o_qd, n):
    """Copy run ``r``'s plant state ``Q, QD`` from ``B[:, r]`` into its buffer ``b``; False if not finite."""
    ok = True
    for i in range(n):
        b[o_q + i] = B[o_q + i, r]
        b[o_qd + i] = B[o_qd + i, r]
        ok &= math.isfinite(b[o_q + i]) and math.isfinite(b[o_qd + i])
    return ok
