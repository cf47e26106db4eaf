"""The compiled, batched simulation kernel of servo axes: position loop, drive, motor and load.

One call of :func:`run_lanes` simulates many independent *lanes* in parallel (a thread pool
over lane lists, each thread in this serial ``nogil`` kernel). A lane holds ``n_axes >= 1``
axes that advance together, sample by sample, and may load each other through a coupling
stiffness (the Eclipse machine with its fixed rod connected). A single-axis experiment is a
lane with ``n_axes = 1`` and a zero coupling matrix. Lanes read their path inputs (commands,
segment-wise loads) from shared *tables* (``tables[lane]``), so the lanes of one machine stage
on one path share one copy.

Timeline of one control sample ``k`` (period ``ts``), for every axis of the lane:

1. the encoder is read: ``theta_a = floor(theta_motor * cpr / 2 pi + noise)`` (counts);
2. the position loop of the paper's Fig. 5 (docs/plant-model.md §1) computes the DAC word::

       e = theta_c[k] - theta_a;  S = clamp(S + e, -KL, KL)
       u = (KP e + KI S + KD (e - e_prev) + KF (theta_c[k] - theta_c[k-1])) / 2**shift
       dac = clamp(round(u), -32767, 32767)

3. the plant advances ``n_sub`` sub-steps of ``dt = ts / n_sub``; the first ``delay_sub``
   sub-steps still apply the previous DAC word (computation delay: ``delay_sub = n_sub`` is the
   one-sample delay of a DSP controller that writes the DAC at the next interrupt);
4. each sub-step runs the drive's speed PI loop (at ``1/dt``, e.g. 8 kHz) with its torque
   limit, evaluates the nonlinear torques (friction with its slow variation, rolling-element
   fluctuation and steps along the stroke, cogging, ripple, run-out, gravity) at the start of
   the sub-step and holds them, then advances the linear two-mass
   plant (motor inertia - spring/damper - load inertia, viscous friction, current-loop lag) by
   its *exact* zero-order-hold discretisation ``x <- Phi x + Gamma u``. ``Phi`` and ``Gamma``
   are computed (``expm`` of the augmented matrix by scaling and squaring) whenever a segment
   changes an axis's load inertia, in the kernel or once per table for lanes that share one
   (``seg_phi``, ``seg_gam``: bit-identical).

With noise, friction, ripple, quantization, DAC rounding and the limits switched off, the loop
is linear and time invariant at the sub-step, which is what the python-control comparison in
the tests relies on.

States per axis (motor-shaft referred, SI): motor angle and speed, load angle and speed,
motor torque (current-loop lag). Segment-wise inputs (``segment_steps`` control samples per
segment): load inertia multiplier, external load torque (gravity; positive in the + direction
of the axis) and the lane's coupling matrices: the torque on the load side of axis ``a`` is
``-sum_b K[a, b] (theta_load_b - theta_cmd_b) - sum_b C[a, b] (w_load_b - w_cmd_b)`` (N·m, rad,
rad/s), evaluated once per control sample from the deviation predicted at mid-sample
(``d + ts/2 * d_dot``) and held over its sub-steps, so internal forces vanish when every axis
tracks its command exactly. The structural modes it drives are 10-60 Hz (at most 0.4 rad per
sample), so the held mid-sample value is second-order accurate (docs/plant-model.md §7).

Safety as on a real drive: a following error beyond ``FE_LIMIT`` (code 1), an overspeed
(code 2), an I²t overload (code 3), a non-finite state (code 4) or a sustained oscillation of
the speed reference beyond ``VIB_LEVEL`` (code 5, vibration alarm) trips the lane (all its axes);
data up to and including the trip sample are kept.

Noise comes from a per-lane xorshift64* generator seeded from ``seeds[lane]`` (splitmix64), so
results are identical for any number of threads.

Layout (docs/plant-model.md §7): each thread advances a *block* of lanes together, one column
per axis of a lane, in the structure-of-arrays rows of :mod:`taguchi_tune.plant._block`, whose
passes over the columns LLVM vectorises; the scalar code here does what is per lane or
irregular (noise draws, segment changes, coupling, logs, trips). A lane that trips or ends
leaves the block at once and the next lane of the thread's list takes its place; when none is
left the block shrinks, so a finished lane costs no more time. Every column does exactly the
arithmetic of the one-lane-at-a-time kernel it replaced, in the same order (no FMA
contraction: ``fastmath=False``), so every lane's outputs are bit-identical to it and to the C
port in ``bench/c_axis`` (``tests/plant/test_kernel_reference.py``).
"""

from __future__ import annotations

import numba
import numpy as np

from taguchi_tune.plant import _block as B
from taguchi_tune.plant._block import W
from taguchi_tune.plant._lane import coupling_torque, load_lane, new_segment
from taguchi_tune.plant._numerics import discretize, splitmix

__all__ = ["run_kernel", "STATUS_NAMES", "discretize", "MAX_AXES", "BLOCK_COLUMNS"]

STATUS_NAMES = ("ok", "following_error", "overspeed", "overload", "non_finite", "vibration")

#: Most axes per lane (the block's row stride).
MAX_AXES = W
#: Columns a block aims at: lanes per block = max(1, BLOCK_COLUMNS // axes).
BLOCK_COLUMNS = 16

@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)
def _move_group(
    S: np.ndarray, H: np.ndarray, src: int, dst: int, n_axes: int, n_sub: int,
    gint: np.ndarray, rngs: np.ndarray,
) -> None:
    """Compaction: group ``src`` (the last one in use) takes the place of ``dst``."""
    for a in range(n_axes):
        cs = src * n_axes + a
        cd = dst * n_axes + a
        for r in range(B.N_ROWS):
            S[r * W + cd] = S[r * W + cs]
        for j in range(2 * n_sub):
            H[j * W + cd] = H[j * W + cs]
    gint[dst, :] = gint[src, :]
    rngs[dst] = rngs[src]


# Per-group integers (gint[g, :]): the lane, its path table and shared plant, the sample k,
# samples to run, the segment, samples left in it, the log and trace counters, done flag.
_LANE, _TAB, _PLANT, _K, _N, _SEG, _SEG_LEFT, _LOG_I, _LOG_LEFT, _TR_I, _TR_LEFT, _DONE = range(12)


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)
def run_kernel(
    lanes: np.ndarray,  # int64 indices of the lanes this call simulates
    tables: np.ndarray,  # [L] int64: each lane's entry T in the path inputs below
    commands: np.ndarray,  # [T, A, N] command position, counts, one per control sample
    n_steps: np.ndarray,  # [L] samples to run per lane
    params: np.ndarray,  # [L, A, N_PARAMS]
    gains: np.ndarray,  # [L, A, 5]: KP, KI, KL, KF, KD
    inertia_scale: np.ndarray,  # [T, A, S]
    ext_torque: np.ndarray,  # [T, A, S] N·m on the load, + direction
    coupling_k: np.ndarray,  # [T, S, A, A] N·m/rad
    coupling_c: np.ndarray,  # [T, S, A, A] N·m·s/rad
    coupled: np.ndarray,  # [T, S] uint8: segment has a nonzero coupling matrix
    plant: np.ndarray,  # [L] int64: entry of seg_phi / seg_gam holding the lane's plant, or -1
    seg_phi: np.ndarray,  # [P, A, S, 5, 5] ZOH matrices per segment (discretize_segments)
    seg_gam: np.ndarray,  # [P, A, S, 5, 3]
    segment_steps: int,
    seeds: np.ndarray,  # [L] int64
    ts: float,
    n_sub: int,
    log_every: int,
    trace_every: int,
    log_pos: np.ndarray,  # out [L, A, n_log] encoder counts
    log_load: np.ndarray,  # out [L, A, n_log] load position, counts
    trace: np.ndarray,  # out [L, A, n_trace, 4]: counts, dac, motor speed counts/s, torque
    stats: np.ndarray,  # out [L, A, 3]: max |e|, sum e^2, samples
    status: np.ndarray,  # out [L] int64 status code
    trip_step: np.ndarray,  # out [L] int64 (-1 when ok)
    trip_axis: np.ndarray,  # out [L] int64 (-1 when ok)
    block_columns: int,  # columns a block aims at (BLOCK_COLUMNS)
) -> None:
    """Simulate the lanes ``lanes``; see the module docstring. Outputs are written in place.

    Serial and ``nogil``: :func:`taguchi_tune.plant.run_lanes` runs disjoint lane lists on a
    thread pool. Lanes share nothing (each has its own noise generator), so results do not
    depend on how lanes are split among threads or blocks.
    """
    n_axes = commands.shape[1]
    n_seg = inertia_scale.shape[2]
    dt = ts / n_sub
    n_groups = max(1, min(block_columns // n_axes, W // n_axes))
    S = np.zeros(B.N_ROWS * W)
    H = np.zeros(2 * n_sub * W)
    gint = np.zeros((n_groups, 12), dtype=np.int64)
    rngs = np.zeros(n_groups, dtype=np.uint64)
    phi = np.zeros((5, 5))
    gam = np.zeros((5, 3))
    th_cmd = np.zeros(n_axes)
    w_cmd = np.zeros(n_axes)
    n_lanes = lanes.size
    nxt = 0
    n_act = 0
    cols_seen = -1
    loaded_seen = -1
    any_harm = False  # some column has ripple or cogging
    cog_sine = False  # some column's cogging needs a sine of its own
    while True:
        # --- refill the block from the lane list, compact it when the list is done ---
        g = 0
        while g < n_groups:
            if g < n_act and gint[g, _DONE] == 0:
                g += 1
            elif nxt < n_lanes:
                lane = lanes[nxt]
                nxt += 1
                tab = tables[lane]
                load_lane(S, H, g, lane, tab, n_axes, params, gains, commands, ext_torque, ts,
                           dt, n_sub)
                gint[g, :] = 0
                gint[g, _LANE] = lane
                gint[g, _TAB] = tab
                gint[g, _PLANT] = plant[lane]
                gint[g, _N] = n_steps[lane]
                gint[g, _SEG] = -1
                rngs[g] = splitmix(np.uint64(seeds[lane]))
                if g >= n_act:
                    n_act = g + 1
                g += 1
            elif g < n_act:  # done, nothing to refill with: the last group moves here
                n_act -= 1
                if g != n_act:
                    _move_group(S, H, n_act, g, n_axes, n_sub, gint, rngs)
            else:
                break
        if n_act == 0:
            break
        n_cols = n_act * n_axes
        if n_cols != cols_seen or nxt != loaded_seen:  # the block's lanes changed
            cols_seen = n_cols
            loaded_seen = nxt
            any_harm = False
            cog_sine = False
            for c in range(n_cols):
                if S[B.HARM * W + c] != 0.0:
                    any_harm = True
                    if S[B.TRIPLE * W + c] == 0.0 and S[B.CAMP * W + c] != 0.0:
                        cog_sine = True
        # --- per group: segment changes, noise (lane-ordered draws), this sample's command ---
        for g in range(n_act):
            lane = gint[g, _LANE]
            tab = gint[g, _TAB]
            k = gint[g, _K]
            if gint[g, _SEG_LEFT] == 0:
                seg = min(k // segment_steps, n_seg - 1)
                gint[g, _SEG_LEFT] = segment_steps
                if seg != gint[g, _SEG]:
                    gint[g, _SEG] = seg
                    new_segment(S, g, lane, tab, gint[g, _PLANT], seg, n_axes, params,
                             inertia_scale, ext_torque, seg_phi, seg_gam, dt, phi, gam)
                    if coupled[tab, seg] == 0:
                        for a in range(n_axes):
                            S[B.TDL * W + g * n_axes + a] = 0.0
            gint[g, _SEG_LEFT] -= 1
            if n_axes > 1:  # one generator for the lane's axes, drawn in axis order
                x = rngs[g]
                for a in range(n_axes):
                    c = g * n_axes + a
                    if S[B.ENC * W + c] > 0.0:
                        x, S[B.G1 * W + c] = B.normal(x)
                    if S[B.VNW * W + c] > 0.0:
                        x, S[B.G2 * W + c] = B.normal(x)
                rngs[g] = x
            for a in range(n_axes):
                c = g * n_axes + a
                S[B.CMD * W + c] = commands[tab, a, k]
                S[B.KF * W + c] = k
        if n_axes == 1:  # one generator per column
            B.noise_pass(S, rngs, n_cols)
        # --- position loop (docs/plant-model.md §1), every column ---
        B.position_pass(S, n_cols)
        # --- per group: logs, trace, trips ---
        for g in range(n_act):
            lane = gint[g, _LANE]
            k = gint[g, _K]
            if gint[g, _LOG_LEFT] == 0:
                i = gint[g, _LOG_I]
                for a in range(n_axes):
                    c = g * n_axes + a
                    log_pos[lane, a, i] = S[B.POS * W + c]
                    log_load[lane, a, i] = S[B.X2 * W + c] / S[B.RPC * W + c]
                gint[g, _LOG_I] = i + 1
                gint[g, _LOG_LEFT] = log_every
            gint[g, _LOG_LEFT] -= 1
            if trace_every > 0:
                if gint[g, _TR_LEFT] == 0:
                    i = gint[g, _TR_I]
                    for a in range(n_axes):
                        c = g * n_axes + a
                        trace[lane, a, i, 0] = S[B.POS * W + c]
                        trace[lane, a, i, 1] = S[B.DAC * W + c]
                        trace[lane, a, i, 2] = S[B.X1 * W + c] / S[B.RPC * W + c]
                        trace[lane, a, i, 3] = (S[B.X4 * W + c] if S[B.LAG * W + c] > 0.0
                                                else S[B.TC * W + c])
                    gint[g, _TR_I] = i + 1
                    gint[g, _TR_LEFT] = trace_every
                gint[g, _TR_LEFT] -= 1
            for a in range(n_axes):
                code = S[B.CODE * W + g * n_axes + a]
                if code != 0.0:
                    _finish(S, gint, g, n_axes, int(code), k, a, stats, status, trip_step,
                            trip_axis)
                    break
            if gint[g, _DONE] == 0 and coupled[gint[g, _TAB], gint[g, _SEG]] != 0:
                coupling_torque(S, g, gint[g, _TAB], gint[g, _SEG], k, gint[g, _N], n_axes,
                                commands, coupling_k, coupling_c, ts, th_cmd, w_cmd)
        # --- drive and plant: n_sub sub-steps of dt, every column ---
        B.drive_pass(S, n_cols, ts)
        if any_harm:
            B.harmonics_pass(S, H, n_cols, dt, n_sub, cog_sine)
        B.substeps_pass(S, H, n_cols, dt, n_sub)
        B.finish_pass(S, n_cols)
        for g in range(n_act):
            if gint[g, _DONE] != 0:
                continue
            k = gint[g, _K]
            for a in range(n_axes):
                if S[B.NONFIN * W + g * n_axes + a] != 0.0:
                    _finish(S, gint, g, n_axes, 4, k, a, stats, status, trip_step, trip_axis)
                    break
            if gint[g, _DONE] == 0:
                gint[g, _K] = k + 1
                if k + 1 >= gint[g, _N]:
                    _finish(S, gint, g, n_axes, 0, k, -1, stats, status, trip_step,
                            trip_axis)


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)
def _finish(
    S: np.ndarray, gint: np.ndarray, g: int, n_axes: int, code: int, k: int, axis: int,
    stats: np.ndarray, status: np.ndarray, trip_step: np.ndarray, trip_axis: np.ndarray,
) -> None:
    """Lane of group ``g`` ends (``code`` 0: all samples run; else tripped at sample ``k``)."""
    lane = gint[g, _LANE]
    for a in range(n_axes):
        c = g * n_axes + a
        stats[lane, a, 0] = S[B.M_ABS * W + c]
        stats[lane, a, 1] = S[B.SUM_SQ * W + c]
        stats[lane, a, 2] = S[B.N_SAMP * W + c]
    status[lane] = code
    trip_step[lane] = k if code != 0 else -1
    trip_axis[lane] = axis
    gint[g, _DONE] = 1
