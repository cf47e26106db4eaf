"""The twin's compiled kernel: law + model closed loop, batched over lanes (docs/twin.md §3).

One call simulates ``L`` lanes, each a gain set (law parameters) and a model parameter set on
one of ``T`` command tables (the logged commands of the campaign's noise levels), the way
``plant/_lanes.py`` batches the simulator. Timeline of period ``k`` of a lane:

1. the law reads the command ``c[k]`` and the feedback measured at the start of the period and
   computes its output (:func:`taguchi_tune.twin.laws.law_step`), limited to ``out_max``;
2. the model advances ``n_sub`` sub-steps (:mod:`taguchi_tune.twin.model`), the first
   ``delay·n_sub`` of them still on the previous output;
3. the feedback is measured at the end of the period.

The following error ``e[k] = c[k] − f[k]`` uses the feedback the backend logs with period
``k``: the one the law read (``align = 0``: the simulator's encoder at the sample) or the one
measured after it (``align = 1``: LinuxCNC's sampler, last in the servo thread). The kernel
adds the position-periodic disturbance (:mod:`taguchi_tune.twin.model`), evaluated at the
start of each period at the model's position and commanded direction. The kernel adds the
stroke's input **disturbance** per period (when given) to the ripple's, and the stroke's
**residual** (when given: the following error the family does not model, as measured at one
gain set, :meth:`taguchi_tune.twin.twin.Twin.with_residual`) to ``e[k]``; the logged feedback
then reads ``c[k] − e[k]``. It accumulates max |e| and Σe² over every period, and the paper's
index y (docs/design.md §3.3) on every ``log_every``-th period, in the form
:func:`taguchi_tune.control.metrics.index_y`
computes it: ``(Σ|e_i − e_0| / L + Σ|e_i − e_{i−1}| / v_max) / n``. A lane whose |e| exceeds
``fe_limit`` (0: none) or whose state is not finite trips and stops there.

Layout (docs/twin.md §3): a thread advances a *block* of up to :data:`W` lanes of one model
mode together, one column each, in the structure-of-arrays rows of
:mod:`taguchi_tune.twin._block`, whose passes LLVM vectorises; the scalar code here does what
is per lane or irregular (the command tables, the position-periodic disturbance, traces, the
end of a lane). A lane that trips or ends leaves the block at once and the next lane of the
thread's list takes its column; when none is left the block shrinks, so a finished lane costs
no more time. Every column does the arithmetic of the one-lane-at-a-time kernel it replaced,
in the same order (``fastmath=False``: no FMA contraction), so every lane's outputs are
bit-identical to it (``tests/twin/test_kernel_reference.py``; ``bench/twin_kernel.py`` keeps
that kernel and times the two).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from taguchi_tune.twin import _block as B
from taguchi_tune.twin._block import W
from taguchi_tune.twin.laws import N_LAW_PARAMS, N_LAW_STATE, law_reset, law_step
from taguchi_tune.twin.model import MAX_HARMONICS, PERIOD_INDEX

__all__ = ["run_twin_kernel", "W"]


@numba.njit(cache=True, fastmath=False, error_model="numpy", inline="always")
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


# Per-column integers (gint[c, :]): the lane, its command table, the period k, periods to run.
_LANE, _TAB, _K, _N = range(4)


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)
def _load(S: np.ndarray, c: int, lane: int, law_code: int, law_par: np.ndarray,
          model_par: np.ndarray, c0: float, fb0: float, integ0: float, ts: float, n_sub: int,
          st: np.ndarray) -> None:
    """Column ``c`` takes ``lane``: its parameters, and its state at rest before the run."""
    mp = model_par[lane]
    lp = law_par[lane]
    dt = ts / n_sub
    tau1, tau2 = mp[3], mp[4]
    S[B.GAIN * W + c] = mp[1]
    S[B.OFFSET * W + c] = mp[2]
    S[B.A1 * W + c] = 1.0 - math.exp(-dt / tau1) if tau1 > 0.0 else 1.0
    S[B.A2 * W + c] = 1.0 - math.exp(-dt / tau2) if tau2 > 0.0 else 1.0
    S[B.DB * W + c] = mp[5]
    S[B.KPV * W + c] = mp[6]
    S[B.KIV * W + c] = mp[7]
    S[B.AMAX * W + c] = mp[8]
    S[B.COUL * W + c] = mp[9]
    S[B.VISC * W + c] = mp[10]
    S[B.OMAX * W + c] = mp[11]
    S[B.OMEGA * W + c] = 2.0 * math.pi * mp[12]
    S[B.ZETA * W + c] = mp[13]
    S[B.Q * W + c] = mp[14]
    S[B.D_SUB * W + c] = mp[15] * n_sub
    S[B.LOAD * W + c] = mp[16]
    S[B.DB_AFTER * W + c] = 1.0 if mp[17] > 0.5 else 0.0
    for i in range(N_LAW_PARAMS):
        S[(B.LP + i) * W + c] = lp[i]
    S[B.SCALE * W + c] = 2.0 ** lp[5] if law_code == 1 else 1.0
    for r in (B.VL, B.V1, B.V, B.VM, B.XI, B.ACC, B.E_MAX, B.E_SQ, B.Y_POS, B.Y_VEL,
              B.E_FIRST, B.E_LAST, B.N_LOG, B.LOG_LEFT, B.DIST, B.RES, B.HAS_RES):
        S[r * W + c] = 0.0
    S[B.P * W + c] = fb0
    S[B.XL * W + c] = fb0
    meas = B.quantise(fb0, mp[14])
    S[B.MEAS * W + c] = meas
    S[B.C_PREV * W + c] = c0
    law_reset(law_code, st, c0, meas)
    st[2] = integ0
    # The output that held the axis at rest before the run: the law's output at rest.
    S[B.U_OLD * W + c] = law_step(law_code, lp, st.copy(), c0, meas, ts)
    for i in range(N_LAW_STATE):
        S[(B.ST + i) * W + c] = st[i]


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)
def _move(S: np.ndarray, gint: np.ndarray, src: int, dst: int) -> None:
    """Compaction: column ``src`` (the last one in use) takes the place of ``dst``."""
    for r in range(B.N_ROWS):
        S[r * W + dst] = S[r * W + src]
    gint[dst, :] = gint[src, :]


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)
def _finish(S: np.ndarray, c: int, lane: int, t: int, n_run: int, tripped: float,
            dist: np.ndarray, vmax: np.ndarray, stats: np.ndarray, trace: np.ndarray) -> None:
    """The lane of column ``c`` ends after ``n_run`` periods: its results."""
    stats[lane, 0] = S[B.E_MAX * W + c]
    stats[lane, 1] = S[B.E_SQ * W + c]
    stats[lane, 2] = n_run
    stats[lane, 3] = ((S[B.Y_POS * W + c] / dist[t] + S[B.Y_VEL * W + c] / vmax[t])
                      / max(S[B.N_LOG * W + c], 1.0))
    stats[lane, 4] = tripped
    if trace.shape[1] > 0:
        for k in range(n_run, trace.shape[1]):
            trace[lane, k, 0] = np.nan
            trace[lane, k, 1] = np.nan


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)
def _run_mode(
    lanes: np.ndarray, mode: int, law_code: int, law_par: np.ndarray, model_par: np.ndarray,
    tables: np.ndarray, commands: np.ndarray, n_steps: np.ndarray, fb0: np.ndarray,
    dist: np.ndarray, vmax: np.ndarray, integ0: np.ndarray, fe_limit: float, ts: float,
    n_sub: int, log_every: int, align: int, residual: np.ndarray, disturbance: np.ndarray,
    stats: np.ndarray, trace: np.ndarray,
) -> None:
    """The lanes ``lanes``, all of model mode ``mode``, a block at a time."""
    dt = ts / n_sub
    keep = trace.shape[1] > 0
    n_res = residual.shape[1]
    n_dis = disturbance.shape[1]
    S = np.zeros(B.N_ROWS * W)
    gint = np.zeros((W, 4), dtype=np.int64)
    st = np.zeros(N_LAW_STATE)
    n_lanes = lanes.size
    nxt = 0
    n_act = 0
    ripple = False  # some column has a position-periodic disturbance
    while True:
        # --- refill the block from the lane list, compact it when the list is done ---
        c = 0
        changed = False
        while c < W:
            if c < n_act and gint[c, _LANE] >= 0:
                c += 1
            elif nxt < n_lanes:
                lane = lanes[nxt]
                nxt += 1
                t = tables[lane]
                _load(S, c, lane, law_code, law_par, model_par, commands[t, 0], fb0[t],
                      integ0[lane], ts, n_sub, st)
                gint[c, _LANE] = lane
                gint[c, _TAB] = t
                gint[c, _K] = 0
                gint[c, _N] = n_steps[t]
                changed = True
                if c >= n_act:
                    n_act = c + 1
                c += 1
            elif c < n_act:  # done, nothing to refill with: the last column moves here
                n_act -= 1
                changed = True
                if c != n_act:
                    _move(S, gint, n_act, c)
            else:
                break
        if n_act == 0:
            break
        if changed:
            ripple = False
            for c in range(n_act):
                if model_par[gint[c, _LANE], PERIOD_INDEX] > 0.0:
                    ripple = True
        # --- per column: this period's command, disturbance and residual ---
        for c in range(n_act):
            t = gint[c, _TAB]
            k = gint[c, _K]
            cmd = commands[t, k]
            S[B.CMD * W + c] = cmd
            S[B.FB_IN * W + c] = S[B.MEAS * W + c]
            dc = cmd - S[B.C_PREV * W + c]
            S[B.C_PREV * W + c] = cmd
            d = 0.0
            if ripple:
                d = _ripple(model_par[gint[c, _LANE]], S[B.P * W + c],
                            1.0 if dc > 0.0 else (-1.0 if dc < 0.0 else 0.0))
            if k < n_dis:
                d += disturbance[t, k]
            S[B.DIST * W + c] = d
            if k < n_res:
                S[B.RES * W + c] = residual[t, k]
                S[B.HAS_RES * W + c] = 1.0
            else:
                S[B.HAS_RES * W + c] = 0.0
        # --- the law, the model's sub-steps, the measurement: every column ---
        if law_code == 0:
            B.pid_pass(S, n_act, ts)
        elif law_code == 1:
            B.mmc_pass(S, n_act)
        else:
            B.pidf_pass(S, n_act, ts)
        B.limit_pass(S, n_act)
        if mode == 0:
            B.velocity_substeps(S, n_act, n_sub, dt)
        else:
            B.mass_substeps(S, n_act, n_sub, dt, mode == 1)
        B.measure_pass(S, n_act, align, fe_limit, float(log_every))
        # --- per column: trace, the end of a lane ---
        for c in range(n_act):
            lane = gint[c, _LANE]
            k = gint[c, _K]
            if keep:
                trace[lane, k, 0] = S[B.F * W + c]
                trace[lane, k, 1] = S[B.U_OUT * W + c]
            tripped = S[B.TRIP * W + c]
            if tripped != 0.0 or k + 1 >= gint[c, _N]:
                _finish(S, c, lane, gint[c, _TAB], k + 1, tripped, dist, vmax, stats, trace)
                gint[c, _LANE] = -1
            else:
                gint[c, _K] = k + 1


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)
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
    others share its call or its block. The lanes of each model mode run in blocks of their
    own (a block's sub-step pass is one mode's), in the order given."""
    modes = model_par[lanes, 0]
    for mode in range(3):
        part = lanes[modes == mode]
        if part.size:
            _run_mode(part, mode, law_code, law_par, model_par, tables, commands, n_steps,
                      fb0, dist, vmax, integ0, fe_limit, ts, n_sub, log_every, align,
                      residual, disturbance, stats, trace)
