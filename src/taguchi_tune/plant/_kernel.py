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
"""

from __future__ import annotations

import math

import numba
import numpy as np

from taguchi_tune.plant import _layout as P
from taguchi_tune.plant._numerics import discretize, fast_sin, gauss, splitmix

__all__ = ["run_kernel", "STATUS_NAMES", "discretize"]

STATUS_NAMES = ("ok", "following_error", "overspeed", "overload", "non_finite", "vibration")

_TWO_PI = 2.0 * math.pi


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def _substeps(
    pp: np.ndarray, a: int, x: np.ndarray, phi: np.ndarray, gam: np.ndarray, w_old: float,
    w_new: float, integ: float, heat: float, w_eps: float, ext: float, dt: float, n_sub: int,
    fmul: float, s_rip: np.ndarray, cog: np.ndarray,
) -> tuple[float, float, float]:
    """The ``n_sub`` sub-steps of one control sample of axis ``a``: drive, torques, plant.

    Each sub-step runs the speed PI loop on ``w_old`` (the first ``delay_sub`` sub-steps) or
    ``w_new`` with its torque limit and clamped integrator, the I²t state of the overload trip,
    cogging ``cog[j]`` and torque ripple ``ripple_amp * tau * s_rip[j]`` (motor side;
    harmonics from :func:`_harmonics`), Coulomb + Stribeck friction (direction-dependent,
    scaled by ``fmul``, its variation along the stroke) plus ``ext`` (gravity, run-out,
    coupling) on the load side, and then the exact ZOH step ``x <- Phi x + Gamma u``. The
    state is kept in locals over the sub-steps (no store-to-load round trips through
    ``x``). Returns ``(tau_cmd, integ, heat)`` after the last sub-step.
    """
    tpk = pp[a, P.TORQUE_PEAK]
    kis = pp[a, P.KI_SPEED] * dt
    kps = pp[a, P.KP_SPEED]
    lag = pp[a, P.TAU_CURRENT] > 0.0
    rated = pp[a, P.TORQUE_RATED]
    rip = pp[a, P.RIPPLE_AMP]
    fc_pos = pp[a, P.FC_POS]
    fc_neg = pp[a, P.FC_NEG]
    ws = pp[a, P.W_STRIBECK]
    stiction = pp[a, P.STICTION_RATIO] - 1.0
    delay = pp[a, P.DELAY_SUB]
    x0 = x[a, 0]
    x1 = x[a, 1]
    x2 = x[a, 2]
    x3 = x[a, 3]
    x4 = x[a, 4]
    tc = 0.0
    for j in range(n_sub):
        w_in = w_old if j < delay else w_new
        err = w_in - x1
        integ = min(max(integ + kis * err, -tpk), tpk)
        tc = min(max(kps * err + integ, -tpk), tpk)
        tm = x4 if lag else tc
        ratio = tm / rated
        heat = max(heat + dt * (ratio * ratio - 1.0), 0.0)
        u1 = rip * tm * s_rip[j] + cog[j]
        u2 = ext
        fc = fc_pos if x3 > 0.0 else fc_neg
        if fc != 0.0:
            if ws > 0.0 and abs(x3) < 5.0 * ws:
                fc *= 1.0 + stiction * math.exp(-(x3 / ws) ** 2)
            u2 -= fc * fmul * min(max(x3 / w_eps, -1.0), 1.0)
        y0 = (phi[a, 0, 0] * x0 + phi[a, 0, 1] * x1 + phi[a, 0, 2] * x2 + phi[a, 0, 3] * x3
              + phi[a, 0, 4] * x4 + gam[a, 0, 0] * tc + gam[a, 0, 1] * u1 + gam[a, 0, 2] * u2)
        y1 = (phi[a, 1, 0] * x0 + phi[a, 1, 1] * x1 + phi[a, 1, 2] * x2 + phi[a, 1, 3] * x3
              + phi[a, 1, 4] * x4 + gam[a, 1, 0] * tc + gam[a, 1, 1] * u1 + gam[a, 1, 2] * u2)
        y2 = (phi[a, 2, 0] * x0 + phi[a, 2, 1] * x1 + phi[a, 2, 2] * x2 + phi[a, 2, 3] * x3
              + phi[a, 2, 4] * x4 + gam[a, 2, 0] * tc + gam[a, 2, 1] * u1 + gam[a, 2, 2] * u2)
        y3 = (phi[a, 3, 0] * x0 + phi[a, 3, 1] * x1 + phi[a, 3, 2] * x2 + phi[a, 3, 3] * x3
              + phi[a, 3, 4] * x4 + gam[a, 3, 0] * tc + gam[a, 3, 1] * u1 + gam[a, 3, 2] * u2)
        x4 = (phi[a, 4, 0] * x0 + phi[a, 4, 1] * x1 + phi[a, 4, 2] * x2 + phi[a, 4, 3] * x3
              + phi[a, 4, 4] * x4 + gam[a, 4, 0] * tc + gam[a, 4, 1] * u1 + gam[a, 4, 2] * u2)
        x0 = y0
        x1 = y1
        x2 = y2
        x3 = y3
    x[a, 0] = x0
    x[a, 1] = x1
    x[a, 2] = x2
    x[a, 3] = x3
    x[a, 4] = x4
    return tc, integ, heat


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)
def _substeps_interleaved(
    pp: np.ndarray, n_axes: int, x: np.ndarray, phi: np.ndarray, gam: np.ndarray,
    w_old: np.ndarray, w_new: np.ndarray, integ: np.ndarray, heat: np.ndarray,
    w_eps: np.ndarray, ext: np.ndarray, dt: float, n_sub: int, fmul: np.ndarray,
    s_rip: np.ndarray, cog: np.ndarray, tau_cmd: np.ndarray,
) -> None:
    """:func:`_substeps` of every axis of a lane, the axes interleaved sub-step by sub-step.

    The same arithmetic, in the same order, per axis as :func:`_substeps` (bit-identical
    results): the axes are independent within a sample (the coupling torque is held over it),
    so running sub-step ``j`` of all axes before sub-step ``j + 1`` lets one axis's arithmetic
    fill the latency of another's serial recursion. ``integ``, ``heat`` and ``tau_cmd`` are
    updated in place.
    """
    for j in range(n_sub):
        for a in range(n_axes):
            tpk = pp[a, P.TORQUE_PEAK]
            x0 = x[a, 0]
            x1 = x[a, 1]
            x2 = x[a, 2]
            x3 = x[a, 3]
            x4 = x[a, 4]
            w_in = w_old[a] if j < pp[a, P.DELAY_SUB] else w_new[a]
            err = w_in - x1
            ig = min(max(integ[a] + pp[a, P.KI_SPEED] * dt * err, -tpk), tpk)
            integ[a] = ig
            tc = min(max(pp[a, P.KP_SPEED] * err + ig, -tpk), tpk)
            tm = x4 if pp[a, P.TAU_CURRENT] > 0.0 else tc
            ratio = tm / pp[a, P.TORQUE_RATED]
            heat[a] = max(heat[a] + dt * (ratio * ratio - 1.0), 0.0)
            u1 = pp[a, P.RIPPLE_AMP] * tm * s_rip[a, j] + cog[a, j]
            u2 = ext[a]
            fc = pp[a, P.FC_POS] if x3 > 0.0 else pp[a, P.FC_NEG]
            if fc != 0.0:
                ws = pp[a, P.W_STRIBECK]
                if ws > 0.0 and abs(x3) < 5.0 * ws:
                    fc *= 1.0 + (pp[a, P.STICTION_RATIO] - 1.0) * math.exp(-(x3 / ws) ** 2)
                u2 -= fc * fmul[a] * min(max(x3 / w_eps[a], -1.0), 1.0)
            for i in range(5):
                x[a, i] = (phi[a, i, 0] * x0 + phi[a, i, 1] * x1 + phi[a, i, 2] * x2
                           + phi[a, i, 3] * x3 + phi[a, i, 4] * x4 + gam[a, i, 0] * tc
                           + gam[a, i, 1] * u1 + gam[a, i, 2] * u2)
            tau_cmd[a] = tc


@numba.njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _harmonics(
    pp: np.ndarray, a: int, th0: float, w0: float, acc: float, dt: float, n_sub: int,
    s_rip: np.ndarray, cog: np.ndarray,
) -> None:
    """Ripple harmonic ``sin(N_r theta)`` and cogging torque at each sub-step of one sample.

    The motor angle at sub-step ``j`` is predicted to second order from the start of the
    sample (``th0 + w0 t + acc t^2 / 2``, ``acc`` from the last sample's speed change), so the
    sines do not sit on the sub-step recursion's critical path; the angle error is of order
    jerk · Ts³ / 6, micro-radians at these accelerations.
    """
    n_rip = pp[a, P.RIPPLE_PER_REV]
    n_cog = pp[a, P.COG_PER_REV]
    amp = pp[a, P.COG_AMP]
    triple = n_cog == 3.0 * n_rip
    for j in range(n_sub):
        t = j * dt
        th = th0 + (w0 + 0.5 * acc * t) * t
        s1 = fast_sin(n_rip * th)
        s_rip[j] = s1
        if amp == 0.0:
            cog[j] = 0.0
        elif triple:
            # The usual 9-slot/8-pole motor: cogging at 72/rev, ripple (6th electrical
            # harmonic) at 24/rev: sin(3 phi) = sin(phi) (3 - 4 sin^2 phi) saves a sine.
            cog[j] = amp * s1 * (3.0 - 4.0 * s1 * s1)
        else:
            cog[j] = amp * fast_sin(n_cog * th)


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
) -> None:
    """Simulate the lanes ``lanes``; see the module docstring. Outputs are written in place.

    Serial and ``nogil``: :func:`taguchi_tune.plant.run_lanes` runs disjoint lane lists on a
    thread pool. Lanes share nothing (each has its own noise generator), so results do not
    depend on how lanes are split among threads.
    """
    n_axes = commands.shape[1]
    n_seg = inertia_scale.shape[2]
    dt = ts / n_sub
    for lane in lanes:
        pp = params[lane]
        gg = gains[lane]
        tab = tables[lane]
        lane_plant = plant[lane]
        cm = commands[tab]
        x = np.zeros((n_axes, 5))
        phi = np.zeros((n_axes, 5, 5))
        gam = np.zeros((n_axes, 5, 3))
        jcur = np.full(n_axes, -1.0)
        w_eps = np.zeros(n_axes)
        integ = np.zeros(n_axes)
        s_sum = np.zeros(n_axes)
        e_prev = np.zeros(n_axes)
        c_prev = np.zeros(n_axes)
        dac_prev = np.zeros(n_axes)
        dac = np.zeros(n_axes)
        vnoise = np.zeros(n_axes)
        heat = np.zeros(n_axes)
        tau_cmd = np.zeros(n_axes)
        tau_dl = np.zeros(n_axes)
        th_cmd = np.zeros(n_axes)  # coupled lanes: load deviation at mid-sample, rad
        w_cmd = np.zeros(n_axes)  # and its rate, rad/s
        w_scale = np.zeros(n_axes)
        rpc = np.zeros(n_axes)
        fric_k = np.zeros(n_axes)
        step_k = np.zeros(n_axes)
        fb_prev = np.zeros(n_axes)  # feedback part of the DAC word, last two samples
        fb_pp = np.zeros(n_axes)
        vib = np.zeros(n_axes)
        fmul = np.ones(n_axes)
        screw = np.zeros(n_axes)
        w_last = np.zeros(n_axes)
        acc = np.zeros(n_axes)
        s_rip = np.zeros((n_axes, n_sub))
        ext_a = np.zeros(n_axes)
        w_new_a = np.zeros(n_axes)
        w_old_a = np.zeros(n_axes)
        cogt = np.zeros((n_axes, n_sub))
        rng = np.empty(1, dtype=np.uint64)
        rng[0] = splitmix(np.uint64(seeds[lane]))
        code = 0
        last = -1
        bad_axis = -1
        n = n_steps[lane]
        for a in range(n_axes):
            rpc[a] = _TWO_PI / pp[a, P.COUNTS_PER_REV]
            fric_k[a] = _TWO_PI / pp[a, P.FRIC_PERIOD]
            if pp[a, P.FRIC_STEP_PERIOD] > 0.0:
                step_k[a] = 1.0 / pp[a, P.FRIC_STEP_PERIOD]
            w_scale[a] = pp[a, P.W_FULL] / pp[a, P.DAC_MAX]
            hold = -ext_torque[tab, a, 0]
            # Servo-on at rest: the encoder reads the first command, the drive's integrator
            # already holds the static load, which winds the compliant train up (load lags).
            x[a, 0] = cm[a, 0] * rpc[a]
            x[a, 2] = x[a, 0] - hold / pp[a, P.K_SHAFT]
            x[a, 4] = hold
            integ[a] = hold
            c_prev[a] = cm[a, 0]
        seg_prev = -1
        has_coupling = False
        for k in range(n):
            seg = min(k // segment_steps, n_seg - 1)
            if seg != seg_prev:
                seg_prev = seg
                has_coupling = coupled[tab, seg] != 0
                for a in range(n_axes):
                    js = inertia_scale[tab, a, seg]
                    if js != jcur[a]:
                        jcur[a] = js
                        if lane_plant >= 0:  # discretised once for all lanes of the path
                            phi[a] = seg_phi[lane_plant, a, seg]
                            gam[a] = seg_gam[lane_plant, a, seg]
                        else:
                            discretize(pp[a], js, dt, phi[a], gam[a])
                        fs = max(pp[a, P.FC_POS], pp[a, P.FC_NEG]) * max(
                            pp[a, P.STICTION_RATIO], 1.0)
                        # A regularised sign(w) is a steep damper near w = 0; keep that damper
                        # stable under the explicit sub-step (slope * dt / J below 1).
                        w_eps[a] = max(pp[a, P.W_EPS], 1.5 * fs * dt / (pp[a, P.J_LOAD] * js))
            # --- position loop (docs/plant-model.md §1), one sample per axis ---
            for a in range(n_axes):
                g1 = gauss(rng) if pp[a, P.ENC_NOISE] > 0.0 else 0.0
                g2 = gauss(rng) if pp[a, P.VNOISE_W] > 0.0 else 0.0
                # Slow position-dependent load torques (friction varying along the stroke,
                # once-per-revolution run-out) are evaluated once per sample and held: below
                # 3000 rpm they change over >= 20 samples per period.
                fmul[a] = 1.0
                if pp[a, P.FRIC_VAR] != 0.0:
                    fmul[a] += pp[a, P.FRIC_VAR] * fast_sin(x[a, 2] * fric_k[a]
                                                        + pp[a, P.FRIC_PHASE])
                if pp[a, P.BALL_AMP] != 0.0:
                    # Rolling elements entering and leaving the loaded zone of the nut and
                    # the guide blocks: a friction fluctuation at the ball-passing period,
                    # a fraction of a revolution (docs/plant-model.md §2).
                    fmul[a] += pp[a, P.BALL_AMP] * fast_sin(x[a, 2] * pp[a, P.BALL_PER_REV]
                                                        + pp[a, P.BALL_PHASE])
                if pp[a, P.FRIC_STEP] != 0.0:
                    # Tight spots (preload, wipers) at fixed places of the stroke: steps.
                    ph = x[a, 2] * step_k[a]
                    fmul[a] += pp[a, P.FRIC_STEP] if ph - math.floor(ph) < 0.5 else 0.0
                screw[a] = 0.0
                if pp[a, P.SCREW_AMP] != 0.0:
                    screw[a] = pp[a, P.SCREW_AMP] * fast_sin(x[a, 2] + pp[a, P.SCREW_PHASE])
                pos = x[a, 0] / rpc[a] + pp[a, P.ENC_NOISE] * g1
                if pp[a, P.QUANTIZE] > 0.0:
                    pos = math.floor(pos)
                vnoise[a] = pp[a, P.VNOISE_W] * g2
                cmd = cm[a, k]
                e = cmd - pos
                ae = abs(e)
                if ae > stats[lane, a, 0]:
                    stats[lane, a, 0] = ae
                stats[lane, a, 1] += e * e
                stats[lane, a, 2] += 1.0
                if k % log_every == 0:
                    log_pos[lane, a, k // log_every] = pos
                    log_load[lane, a, k // log_every] = x[a, 2] / rpc[a]
                kl = gg[a, 2]
                s_sum[a] = min(max(s_sum[a] + e, -kl), kl)
                fb = (gg[a, 0] * e + gg[a, 1] * s_sum[a] + gg[a, 4] * (e - e_prev[a])
                      ) / 2.0 ** pp[a, P.SHIFT]
                u = fb + gg[a, 3] * (cmd - c_prev[a]) / 2.0 ** pp[a, P.SHIFT]
                if pp[a, P.DAC_ROUND] > 0.0:
                    dm = pp[a, P.DAC_MAX]
                    u = min(max(math.floor(u + 0.5), -dm), dm)
                dac[a] = u
                if pp[a, P.VIB_LEVEL] > 0.0 and k >= 2:
                    # Vibration detection (docs/plant-model.md §2): the mean square second
                    # difference of the feedback part of the speed reference, averaged over
                    # vib_tau. Ramps and the command's own feed-forward do not count; a loop
                    # that chatters does.
                    d2 = fb - 2.0 * fb_prev[a] + fb_pp[a]
                    vib[a] += (d2 * d2 - vib[a]) * min(ts / pp[a, P.VIB_TAU], 1.0)
                fb_pp[a] = fb_prev[a]
                fb_prev[a] = fb
                e_prev[a] = e
                c_prev[a] = cmd
                if trace_every > 0 and k % trace_every == 0:
                    i = k // trace_every
                    trace[lane, a, i, 0] = pos
                    trace[lane, a, i, 1] = u
                    trace[lane, a, i, 2] = x[a, 1] / rpc[a]
                    trace[lane, a, i, 3] = x[a, 4] if pp[a, P.TAU_CURRENT] > 0.0 else tau_cmd[a]
                if code == 0:
                    if not (ae <= pp[a, P.FE_LIMIT]):
                        code = 1 if math.isfinite(e) else 4
                        bad_axis = a
                    elif abs(x[a, 1]) > pp[a, P.OVERSPEED_W]:
                        code = 2
                        bad_axis = a
                    elif heat[a] > pp[a, P.OVERLOAD_S] * (
                        (pp[a, P.TORQUE_PEAK] / pp[a, P.TORQUE_RATED]) ** 2 - 1.0
                    ):
                        code = 3
                        bad_axis = a
                    elif vib[a] > pp[a, P.VIB_LEVEL] ** 2 and pp[a, P.VIB_LEVEL] > 0.0:
                        code = 5
                        bad_axis = a
            last = k
            if code != 0:
                break
            for a in range(n_axes):
                if k > 0:
                    acc[a] = (x[a, 1] - w_last[a]) / ts
                w_last[a] = x[a, 1]
                if pp[a, P.RIPPLE_AMP] != 0.0 or pp[a, P.COG_AMP] != 0.0:
                    _harmonics(pp, a, x[a, 0], x[a, 1], acc[a], dt, n_sub, s_rip[a], cogt[a])
            # --- drive and plant: n_sub sub-steps of dt ---
            k1 = min(k + 1, n - 1)
            if has_coupling:
                # Internal forces of the closed loop, once per sample and held over its
                # sub-steps: the structural modes they excite lie far below the sample rate
                # (docs/eclipse-model.md), and the deviation is taken at mid-sample
                # (start + Ts/2 * rate), so holding it adds no half-sample lag.
                for a in range(n_axes):
                    w_cmd[a] = x[a, 3] - (cm[a, k1] - cm[a, k]) * rpc[a] / ts
                    th_cmd[a] = x[a, 2] - cm[a, k] * rpc[a] + 0.5 * ts * w_cmd[a]
                for a in range(n_axes):
                    tq = 0.0
                    for b in range(n_axes):
                        tq -= (coupling_k[tab, seg, a, b] * th_cmd[b]
                               + coupling_c[tab, seg, a, b] * w_cmd[b])
                    tau_dl[a] = tq
            if n_axes == 1:
                # One axis: its sub-steps with the state in registers.
                ext0 = ext_torque[tab, 0, seg] + screw[0] + (tau_dl[0] if has_coupling else 0.0)
                w_new = dac[0] * w_scale[0] + pp[0, P.OFFSET_W] + vnoise[0]
                w_old = dac_prev[0] * w_scale[0] + pp[0, P.OFFSET_W] + vnoise[0]
                tau_cmd[0], integ[0], heat[0] = _substeps(
                    pp, 0, x, phi, gam, w_old, w_new, integ[0], heat[0], w_eps[0], ext0, dt,
                    n_sub, fmul[0], s_rip[0], cogt[0])
            else:
                # Several axes: interleaved, so their serial recursions overlap.
                for a in range(n_axes):
                    ext_a[a] = (ext_torque[tab, a, seg] + screw[a]
                                + (tau_dl[a] if has_coupling else 0.0))
                    w_new_a[a] = dac[a] * w_scale[a] + pp[a, P.OFFSET_W] + vnoise[a]
                    w_old_a[a] = dac_prev[a] * w_scale[a] + pp[a, P.OFFSET_W] + vnoise[a]
                _substeps_interleaved(pp, n_axes, x, phi, gam, w_old_a, w_new_a, integ, heat,
                                      w_eps, ext_a, dt, n_sub, fmul, s_rip, cogt, tau_cmd)
            for a in range(n_axes):
                dac_prev[a] = dac[a]
                if not (math.isfinite(x[a, 0]) and math.isfinite(x[a, 1])):
                    if code == 0:
                        code = 4
                        bad_axis = a
            if code != 0:
                break
        status[lane] = code
        trip_step[lane] = last if code != 0 else -1
        trip_axis[lane] = bad_axis
