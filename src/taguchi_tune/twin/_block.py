"""The twin kernel's lane block: structure-of-arrays state and the passes LLVM vectorises.

A *block* holds up to :data:`W` lanes, one *column* each. Every per-lane quantity (the law's
and the model's state, their parameters, this period's inputs and outputs) is one *row* of
``W`` float64 values in the flat array ``S`` (``S[ROW * W + c]``), so each pass below is a
loop over the columns ``c`` whose body does, per column, exactly the arithmetic of the scalar
kernel it replaced, in the same order (docs/twin.md §3: the results are bit-identical). The
scalar kernel's branches are selects here (both sides computed, one kept), so the loops have
no control flow and numba's LLVM turns them into packed code (``vmulpd``/``vaddpd``, four or
eight columns an instruction). What is per lane or irregular (the command tables, the
position-periodic disturbance with its libm ``sin``/``cos``, traces, the end of a lane) stays
in the scalar code of :mod:`taguchi_tune.twin._kernel`.

Rounding down is ``np.floor`` (a float) where the scalar kernel had ``math.floor`` (an
integer, converted back, which AVX2 cannot vectorise): the two agree for every finite value
below 2^63 in magnitude. For a NaN the float floor stays NaN, so a lane whose quantised
feedback diverges trips as not finite (the integer floor made it a finite number).

``W`` and the rows are compile-time constants: the distance between two rows is a constant
multiple of ``W``, which lets LLVM prove that loads and stores of different rows do not
overlap (no runtime alias checks, no scalar fallback).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from taguchi_tune.twin.laws import N_LAW_PARAMS, N_LAW_STATE

#: Lanes of a block (the row stride).
W = 8

# --- rows of S -------------------------------------------------------------------------------
# model state
P, XL, VL, V1, V, VM, XI, ACC, U_OLD, MEAS, C_PREV, FB_IN = range(12)
# accumulators of the metrics
E_MAX, E_SQ, Y_POS, Y_VEL, E_FIRST, E_LAST, N_LOG, LOG_LEFT = range(12, 20)
# the law's state (N_LAW_STATE rows from ST)
ST = 20
_IN = ST + N_LAW_STATE
# this period's inputs (the scalar pre-pass) and outputs
CMD, DIST, RES, HAS_RES, U, U_OUT, F, TRIP = range(_IN, _IN + 8)
# model parameters (set when a lane is loaded)
GAIN, OFFSET, A1, A2, DB, DB_AFTER, KPV, KIV, AMAX, COUL, VISC = range(_IN + 8, _IN + 19)
OMAX, OMEGA, ZETA, Q, D_SUB, LOAD = range(_IN + 19, _IN + 25)
# the law's parameters (N_LAW_PARAMS rows from LP), and the MMC filter's 2^shift
LP = _IN + 25
SCALE = LP + N_LAW_PARAMS
N_ROWS = SCALE + 1


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def quantise(x: float, q: float) -> float:
    """The feedback as an encoder reads it: ``floor(x / q + 1e-6)·q`` (a millionth of a count
    of tolerance: a count scaled to mm, 0.001, is not exact in binary, and a position on a
    count must not floor to the one below), ``x`` itself for ``q = 0``."""
    t = np.floor(x / q + 1e-6) * q
    return t if q > 0.0 else x


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def _lim(x: float, m: float) -> float:
    # laws._lim as a select: clamp to ±m, m = 0 meaning no limit.
    t = m if x > m else (-m if x < -m else x)
    return t if m != 0.0 else x


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def _dead(r: float, db: float) -> float:
    # _kernel._dead as a select: 0 within ±db, r ∓ db beyond.
    return r - db if r > db else (r + db if r < -db else 0.0)


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def pid_pass(S: np.ndarray, n: int, ts: float) -> None:
    """LinuxCNC's ``pid`` (laws._pid) for every column: ``S[U_OUT]`` from ``S[CMD]`` and the
    feedback ``S[FB_IN]``."""
    rec = 1.0 / ts
    for c in range(n):
        cmd = S[CMD * W + c]
        fb = S[FB_IN * W + c]
        st0 = S[(ST + 0) * W + c]
        st1 = S[(ST + 1) * W + c]
        st6 = S[(ST + 6) * W + c]
        e = (st0 if S[(LP + 16) * W + c] != 0.0 else cmd) - fb
        e = _lim(e, S[(LP + 9) * W + c])
        e = _dead(e, S[(LP + 8) * W + c])
        i2 = S[(ST + 2) * W + c]
        t = i2 + e * ts
        i2 = t if e * st6 <= 0.0 else i2
        i2 = _lim(i2, S[(LP + 10) * W + c])
        S[(ST + 2) * W + c] = i2
        cmd_v = (cmd - st0) * rec
        error_d = _lim(cmd_v - (fb - st1) * rec, S[(LP + 11) * W + c])
        old_d = S[(ST + 3) * W + c]
        old_dd = S[(ST + 4) * W + c]
        d1 = _lim(cmd_v, S[(LP + 12) * W + c])
        d2 = _lim((d1 - old_d) * rec, S[(LP + 13) * W + c])
        d3 = _lim((d2 - old_dd) * rec, S[(LP + 14) * W + c])
        S[(ST + 3) * W + c] = d1
        S[(ST + 4) * W + c] = d2
        S[(ST + 5) * W + c] = d3
        S[(ST + 0) * W + c] = cmd
        S[(ST + 1) * W + c] = fb
        u = (S[(LP + 3) * W + c] + S[(LP + 0) * W + c] * e + S[(LP + 1) * W + c] * i2
             + S[(LP + 2) * W + c] * error_d + cmd * S[(LP + 4) * W + c]
             + d1 * S[(LP + 5) * W + c] + d2 * S[(LP + 6) * W + c] + d3 * S[(LP + 7) * W + c])
        m = S[(LP + 15) * W + c]
        lim = 1.0 if u > m else (-1.0 if u < -m else 0.0)
        S[(ST + 6) * W + c] = lim if m != 0.0 else st6
        S[U_OUT * W + c] = _lim(u, m)


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def mmc_pass(S: np.ndarray, n: int) -> None:
    """The paper's MMC position filter (laws._mmc) for every column."""
    for c in range(n):
        cmd = S[CMD * W + c]
        fb = S[FB_IN * W + c]
        e = cmd - fb
        kl = S[(LP + 2) * W + c]
        s2 = min(max(S[(ST + 2) * W + c] + e, -kl), kl)
        S[(ST + 2) * W + c] = s2
        scale = S[SCALE * W + c]
        u = ((S[(LP + 0) * W + c] * e + S[(LP + 1) * W + c] * s2
              + S[(LP + 4) * W + c] * (e - S[(ST + 7) * W + c])) / scale
             + S[(LP + 3) * W + c] * (cmd - S[(ST + 0) * W + c]) / scale)
        dm = S[(LP + 6) * W + c]
        t = min(max(np.floor(u + 0.5), -dm), dm)
        S[U_OUT * W + c] = t if S[(LP + 7) * W + c] > 0.0 else u
        S[(ST + 7) * W + c] = e
        S[(ST + 0) * W + c] = cmd
        S[(ST + 1) * W + c] = fb


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def pidf_pass(S: np.ndarray, n: int, ts: float) -> None:
    """The documented PIDF (laws._pidf) for every column."""
    for c in range(n):
        cmd = S[CMD * W + c]
        e = cmd - S[FB_IN * W + c]
        e_prev = S[(ST + 1) * W + c]
        i2 = S[(ST + 2) * W + c]
        t = i2 + S[(LP + 1) * W + c] * e * ts
        i2 = t if e * S[(ST + 6) * W + c] <= 0.0 else i2
        S[(ST + 2) * W + c] = i2
        tf = S[(LP + 3) * W + c]
        d = (tf * S[(ST + 5) * W + c] + S[(LP + 2) * W + c] * (e - e_prev)) / (tf + ts)
        S[(ST + 5) * W + c] = d
        u = S[(LP + 0) * W + c] * e + i2 + d + S[(LP + 4) * W + c] * (cmd - S[(ST + 0) * W + c]
                                                                      ) / ts
        m = S[(LP + 5) * W + c]
        lim = 1.0 if u > m else (-1.0 if u < -m else 0.0)
        S[(ST + 6) * W + c] = lim if m != 0.0 else 0.0
        S[U_OUT * W + c] = _lim(u, m)
        S[(ST + 0) * W + c] = cmd
        S[(ST + 1) * W + c] = e


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def limit_pass(S: np.ndarray, n: int) -> None:
    """The output the model sees: the law's, limited to ``out_max`` (0: none)."""
    for c in range(n):
        u = S[U_OUT * W + c]
        om = S[OMAX * W + c]
        t = min(max(u, -om), om)
        S[U * W + c] = t if om > 0.0 else u


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def _held(S: np.ndarray, c: int, jf: float) -> float:
    # The output applied in sub-step j: still the previous one for the first delay·n_sub
    # sub-steps, a blend in the one the delay ends in.
    d_sub = S[D_SUB * W + c]
    u_old = S[U_OLD * W + c]
    u = S[U * W + c]
    frac = d_sub - jf
    blend = frac * u_old + (1.0 - frac) * u
    return u_old if jf + 1.0 <= d_sub else (blend if jf < d_sub else u)


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def _resonance(S: np.ndarray, c: int, p: float, vm: float, dt: float) -> None:
    # The load the feedback sees: a two-mass mode behind the motor, or the motor itself.
    w = S[OMEGA * W + c]
    xl = S[XL * W + c]
    vl = S[VL * W + c]
    vl_new = vl + (w * w * (p - xl) + 2.0 * S[ZETA * W + c] * w * (vm - vl)) * dt
    xl_new = xl + vl_new * dt
    on = w > 0.0
    S[VL * W + c] = vl_new if on else vl
    S[XL * W + c] = xl_new if on else p


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def _advance(S: np.ndarray, c: int, v: float, vm: float, dt: float) -> None:
    # The sub-step's end: speed v, the motor moving at vm (v in the mass modes, v after its
    # dead band in the velocity mode), the position, the load the feedback sees.
    p = S[P * W + c] + vm * dt
    S[V * W + c] = v
    S[VM * W + c] = vm
    S[P * W + c] = p
    _resonance(S, c, p, vm, dt)


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def velocity_substeps(S: np.ndarray, n: int, n_sub: int, dt: float) -> None:
    """The velocity-mode drive, ``n_sub`` sub-steps of every column: dead band before or
    after one or two lags (docs/twin.md §2)."""
    for j in range(n_sub):
        jf = float(j)
        for c in range(n):
            ub = _held(S, c, jf)
            db = S[DB * W + c]
            after = S[DB_AFTER * W + c] > 0.5
            r = S[GAIN * W + c] * ub + S[OFFSET * W + c] + S[DIST * W + c]
            rd = _dead(r, db)
            r = r if after else rd
            v1 = S[V1 * W + c]
            v1 += S[A1 * W + c] * (r - v1)
            v = S[V * W + c]
            v += S[A2 * W + c] * (v1 - v)
            vd = _dead(v, db)
            S[V1 * W + c] = v1
            _advance(S, c, v, vd if after else v, dt)


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def _mass(S: np.ndarray, c: int, acmd: float, dt: float) -> None:
    # The mass of the speed_pi and torque modes: limited, lagged acceleration, load,
    # disturbance, viscous and Coulomb friction (sticking within one sub-step's decrement).
    amax = S[AMAX * W + c]
    t = min(max(acmd, -amax), amax)
    acmd = t if amax > 0.0 else acmd
    acc = S[ACC * W + c]
    acc += S[A1 * W + c] * (acmd - acc)
    v = S[V * W + c]
    v += (acc + S[LOAD * W + c] + S[DIST * W + c] - S[VISC * W + c] * v) * dt
    fdt = S[COUL * W + c] * dt
    v = v - fdt if v > fdt else (v + fdt if v < -fdt else 0.0)
    S[ACC * W + c] = acc
    _advance(S, c, v, v, dt)


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def mass_substeps(S: np.ndarray, n: int, n_sub: int, dt: float, speed_loop: bool) -> None:
    """The speed_pi mode (``speed_loop``: a speed PI loop, its integrator limited like the
    acceleration, driving the mass) or the torque mode (the output is an acceleration command
    on the mass), ``n_sub`` sub-steps of every column."""
    for j in range(n_sub):
        jf = float(j)
        for c in range(n):
            ub = _held(S, c, jf)
            r = S[GAIN * W + c] * ub + S[OFFSET * W + c] + 0.0
            r = _dead(r, S[DB * W + c])
            ev = r - S[V * W + c]
            xi = S[XI * W + c]
            t = xi + S[KIV * W + c] * ev * dt
            amax = S[AMAX * W + c]
            lim = min(max(t, -amax), amax)
            t = lim if amax > 0.0 else t
            S[XI * W + c] = t if speed_loop else xi
            torque = S[GAIN * W + c] * ub + S[OFFSET * W + c]
            _mass(S, c, S[KPV * W + c] * ev + t if speed_loop else torque, dt)


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def measure_pass(S: np.ndarray, n: int, align: int, fe_limit: float, log_every: float) -> None:
    """The period's end for every column: the feedback measured (quantised), the logged
    feedback and following error with the residual, the metrics' accumulators, the index
    y's log points, and whether the lane trips (``S[TRIP]``)."""
    for c in range(n):
        S[U_OLD * W + c] = S[U * W + c]
        meas = quantise(S[XL * W + c], S[Q * W + c])
        S[MEAS * W + c] = meas
        cmd = S[CMD * W + c]
        f = meas if align == 1 else S[FB_IN * W + c]
        e = cmd - f
        e2 = e + S[RES * W + c]
        f2 = cmd - e2
        res = S[HAS_RES * W + c] != 0.0
        e = e2 if res else e
        f = f2 if res else f
        S[F * W + c] = f
        fin = math.isfinite(e)
        ae = abs(e)
        m = S[E_MAX * W + c]
        S[E_MAX * W + c] = ae if fin & (ae > m) else m
        sq = S[E_SQ * W + c]
        t = sq + e * e
        S[E_SQ * W + c] = t if fin else sq
        left = S[LOG_LEFT * W + c]
        lg = fin & (left == 0.0)
        S[LOG_LEFT * W + c] = log_every - 1.0 if left == 0.0 else left - 1.0
        nl = S[N_LOG * W + c]
        first = nl == 0.0
        later = nl != 0.0
        e_first = S[E_FIRST * W + c]
        e_first = e if lg & first else e_first
        S[E_FIRST * W + c] = e_first
        yv = S[Y_VEL * W + c]
        t = yv + abs(e - S[E_LAST * W + c])
        S[Y_VEL * W + c] = t if lg & later else yv
        yp = S[Y_POS * W + c]
        t = yp + abs(e - e_first)
        S[Y_POS * W + c] = t if lg else yp
        el = S[E_LAST * W + c]
        S[E_LAST * W + c] = e if lg else el
        S[N_LOG * W + c] = nl + 1.0 if lg else nl
        over = (fe_limit > 0.0) & (ae > fe_limit)
        S[TRIP * W + c] = 1.0 if over else (0.0 if fin else 1.0)
