"""The twin's scalar kernel, one lane at a time: the reference the lane-blocked kernel replaced.

This is ``taguchi_tune/twin/_kernel.py`` as of commit 01d6e3d, kept unchanged apart from this
docstring so that ``bench/twin_kernel.py`` can time the blocked kernel against it and check
the two bit for bit in the same run (the stored digests of
``tests/twin/test_kernel_reference.py`` were written by it). Timeline and semantics:
docs/twin.md §3 and :mod:`taguchi_tune.twin._kernel`.
"""


from __future__ import annotations

import math

import numba
import numpy as np

from taguchi_tune.twin.laws import N_LAW_STATE, law_reset, law_step
from taguchi_tune.twin.model import MAX_HARMONICS, PERIOD_INDEX

__all__ = ["run_twin_kernel"]


@numba.njit(cache=True, inline="always")
def _measure(x: float, q: float) -> float:
    # A millionth of a count of tolerance: a count scaled to mm (0.001) is not exact in
    # binary, and x / q of a position on a count must not floor to the one below.
    return math.floor(x / q + 1e-6) * q if q > 0.0 else x


@numba.njit(cache=True, inline="always")
def _dead(r: float, db: float) -> float:
    """A dead band of half-width ``db``: 0 within it, ``r ∓ db`` beyond."""
    if r > db:
        return r - db
    if r < -db:
        return r + db
    return 0.0


@numba.njit(cache=True, inline="always")
def _ripple(mp: np.ndarray, x: float, direction: float) -> float:
    """The position-periodic disturbance at position ``x``, moving in ``direction`` (±1, 0)."""
    lam = mp[PERIOD_INDEX]
    if lam <= 0.0:
        return 0.0
    th = 2.0 * math.pi * x / lam
    s1, c1 = math.sin(th), math.cos(th)
    s, c = s1, c1
    out = 0.0
    for h in range(MAX_HARMONICS):
        j = PERIOD_INDEX + 1 + 4 * h
        a, b, cs, ds = mp[j], mp[j + 1], mp[j + 2], mp[j + 3]
        if a != 0.0 or b != 0.0 or cs != 0.0 or ds != 0.0:
            out += a * s + b * c + direction * (cs * s + ds * c)
        s, c = s * c1 + c * s1, c * c1 - s * s1  # angle addition: the next harmonic
    return out


@numba.njit(cache=True, nogil=True)
def run_twin_kernel(
    lanes: np.ndarray,  # [<= L] the lanes this call runs (a thread's share)
    law_code: int,
    law_par: np.ndarray,  # [L, N_LAW_PARAMS]
    model_par: np.ndarray,  # [L, N_MODEL_PARAMS]
    tables: np.ndarray,  # [L] command table of each lane
    commands: np.ndarray,  # [T, N] command per period
    n_steps: np.ndarray,  # [T] periods of each table
    fb0: np.ndarray,  # [T] feedback at rest before the run
    dist: np.ndarray,  # [T] L of the index y
    vmax: np.ndarray,  # [T] commanded peak per log period
    integ0: np.ndarray,  # [L] the law's integrator state before the run
    fe_limit: float,
    ts: float,
    n_sub: int,
    log_every: int,
    align: int,
    residual: np.ndarray,  # [T, N] following error the model lacks, per period; [T, 0]: none
    disturbance: np.ndarray,  # [T, N] input disturbance per period (as the ripple); [T, 0]: none
    stats: np.ndarray,  # out [L, 5]: max|e|, sum e^2, periods run, y, tripped (0/1)
    trace: np.ndarray,  # out [L, N, 2] feedback as logged, law output; [L, 0, 2] for none
) -> None:
    """Simulate the lanes ``lanes``; results in their rows of ``stats`` and (when it has room)
    ``trace``. Lanes are independent (each its own state), so threads that run disjoint
    ``lanes`` of one call write disjoint rows, and a lane's result does not depend on which
    others share its call."""
    dt = ts / n_sub
    keep = trace.shape[1] > 0
    n_res = residual.shape[1]
    n_dis = disturbance.shape[1]
    st = np.zeros(N_LAW_STATE)
    for lane in lanes:
        t = tables[lane]
        mp = model_par[lane]
        lp = law_par[lane]
        mode = int(mp[0])
        gain, offset, tau1, tau2, db = mp[1], mp[2], mp[3], mp[4], mp[5]
        kpv, kiv, amax, coul, visc = mp[6], mp[7], mp[8], mp[9], mp[10]
        omax, res_hz, zeta, q, delay = mp[11], mp[12], mp[13], mp[14], mp[15]
        load = mp[16]
        db_after = mp[17] > 0.5
        a1 = 1.0 - math.exp(-dt / tau1) if tau1 > 0.0 else 1.0
        a2 = 1.0 - math.exp(-dt / tau2) if tau2 > 0.0 else 1.0
        w = 2.0 * math.pi * res_hz
        d_sub = delay * n_sub
        c0 = commands[t, 0]
        p = fb0[t]
        xl = p
        vl = 0.0
        v1 = 0.0
        v = 0.0
        vm = 0.0
        xi = 0.0
        acc = 0.0
        u_old = 0.0
        meas = _measure(p, q)
        law_reset(law_code, st, c0, meas)
        st[2] = integ0[lane]
        # The output that held the axis at rest before the run: the law's output at rest.
        u_old = law_step(law_code, lp, st.copy(), c0, meas, ts)
        e_max = 0.0
        e_sq = 0.0
        y_pos = 0.0
        y_vel = 0.0
        e_first = 0.0
        e_last = 0.0
        n_log = 0
        tripped = 0.0
        n_run = 0
        c_prev = c0
        for k in range(n_steps[t]):
            c = commands[t, k]
            fb_in = meas
            u = law_step(law_code, lp, st, c, fb_in, ts)
            dc = c - c_prev
            c_prev = c
            dist_k = _ripple(mp, p, 1.0 if dc > 0.0 else (-1.0 if dc < 0.0 else 0.0))
            if k < n_dis:
                dist_k += disturbance[t, k]
            u_out = u
            if omax > 0.0:
                u = min(max(u, -omax), omax)
            for j in range(n_sub):
                if j + 1 <= d_sub:
                    ub = u_old
                elif j < d_sub:
                    frac = d_sub - j
                    ub = frac * u_old + (1.0 - frac) * u
                else:
                    ub = u
                if mode == 2:
                    acmd = gain * ub + offset
                else:
                    r = gain * ub + offset + (dist_k if mode == 0 else 0.0)
                    if not (mode == 0 and db_after):
                        r = _dead(r, db)
                    if mode == 0:
                        v1 += a1 * (r - v1)
                        v += a2 * (v1 - v)
                        # The dead band on the lagged speed (deadband_after): the motor's
                        # droop, not the drive's input's; the lag's state is not dropped.
                        vm = _dead(v, db) if db_after else v
                        p += vm * dt
                        acmd = 0.0
                    else:
                        ev = r - v
                        xi += kiv * ev * dt
                        if amax > 0.0:
                            xi = min(max(xi, -amax), amax)
                        acmd = kpv * ev + xi
                if mode != 0:
                    if amax > 0.0:
                        acmd = min(max(acmd, -amax), amax)
                    acc += a1 * (acmd - acc)
                    v += (acc + load + dist_k - visc * v) * dt
                    fdt = coul * dt
                    if v > fdt:
                        v -= fdt
                    elif v < -fdt:
                        v += fdt
                    else:
                        v = 0.0
                    p += v * dt
                    vm = v
                if w > 0.0:
                    vl += (w * w * (p - xl) + 2.0 * zeta * w * (vm - vl)) * dt
                    xl += vl * dt
                else:
                    xl = p
            u_old = u
            meas = _measure(xl, q)
            f = meas if align == 1 else fb_in
            e = c - f
            if k < n_res:
                # The machine's error the family does not model, as measured (docs/twin.md
                # §4): in the metrics and the trip check, not fed back to the law.
                e += residual[t, k]
                f = c - e
            n_run = k + 1
            if keep:
                trace[lane, k, 0] = f
                trace[lane, k, 1] = u_out
            if not math.isfinite(e):
                tripped = 1.0
                break
            ae = abs(e)
            if ae > e_max:
                e_max = ae
            e_sq += e * e
            if k % log_every == 0:
                if n_log == 0:
                    e_first = e
                else:
                    y_vel += abs(e - e_last)
                y_pos += abs(e - e_first)
                e_last = e
                n_log += 1
            if fe_limit > 0.0 and ae > fe_limit:
                tripped = 1.0
                break
        stats[lane, 0] = e_max
        stats[lane, 1] = e_sq
        stats[lane, 2] = n_run
        stats[lane, 3] = (y_pos / dist[t] + y_vel / vmax[t]) / max(n_log, 1)
        stats[lane, 4] = tripped
        if keep:
            for k in range(n_run, trace.shape[1]):
                trace[lane, k, 0] = np.nan
                trace[lane, k, 1] = np.nan
