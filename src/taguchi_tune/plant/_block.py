"""The kernel's lane block: structure-of-arrays state and the passes that LLVM vectorises.

A *block* holds up to :data:`W` *columns*; a column is one axis of one lane (a single-axis
lane is one column, an Eclipse lane eight). Every per-column quantity — state, the axis's
parameters, the plant matrices, this sample's inputs and outputs — is one *row* of ``W``
float64 values in the flat array ``S`` (``S[ROW * W + c]``), so each pass below is a loop over
the columns ``c`` of one block whose body does, per column, exactly the arithmetic of the
scalar kernel, in the same order (docs/plant-model.md §7: the results are bit-identical).
Branches of the scalar kernel are selects here (both sides computed, one kept), so the loops
have no control flow and numba's LLVM turns them into packed AVX2 code (``vmulpd``/``vaddpd``
on ``ymm``, four columns per instruction). The one transcendental of the sub-steps, the
Stribeck ``exp``, has no vector version that rounds like libm's, so it runs in a scalar loop
over only the columns that need it, between two vector passes.

Rounding down is ``np.floor`` (a float, one ``vroundpd`` for four columns) where the scalar
kernel had ``math.floor`` (an integer, converted back: AVX2 has no packed conversion between
float64 and int64, so it cannot be vectorised). The two agree for every finite value below
2^63 in magnitude, far beyond any state a lane reaches before it trips; beyond that, and for
NaN, the float floor is the C port's (``floor`` of ``math.h``).

``W`` and the row numbers are compile-time constants: the distance between any two rows is a
constant multiple of ``W``, which lets LLVM prove that the passes' loads and stores do not
overlap across columns (no runtime alias checks, no scalar fallback).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from taguchi_tune.plant._numerics import fast_sin

#: Columns of a block (the row stride): the most axes one lane may have.
W = 16

# --- rows of S -------------------------------------------------------------------------------
# plant state and drive
X0, X1, X2, X3, X4, INTEG, HEAT, TC = range(8)
# position loop state and accumulators
S_SUM, E_PREV, C_PREV, DAC_PREV, DAC, FB_PREV, FB_PP, VIB, W_LAST, ACC = range(8, 18)
M_ABS, SUM_SQ, N_SAMP, JCUR = range(18, 22)
# this sample's inputs (written by the scalar pre-pass) and derived values
KF, G1, G2, CMD, EXT_T, TDL, FMUL, SCREW, VNOISE, W_OLD, W_NEW, EXT, W_EPS = range(22, 35)
# this sample's outputs and the sub-step temporaries
POS, CODE, NONFIN, FCV, TM, NEED, EXPV = range(35, 42)
# axis parameters (set when a lane is loaded)
TPK, KIS, KPS, LAG, RATED, RIP, FCP, FCN, WS, STIC, DELAY = range(42, 53)
RPC, FRIC_K, STEP_K, W_SCALE, OFFSET, VNW, ENC, QUANT, DROUND, DMAX, SHDIV = range(53, 64)
KP, KI, KL, KFF, KD, VIBL, VIBL2, VIBK, FEL, OVS, OVL = range(64, 75)
FVAR, FPH, BAMP, BPR, BPH, FSTEP, SAMP, SPH, NRIP, NCOG, CAMP, TRIPLE, HARM = range(75, 88)
PHI = 88  # 25 rows: Phi[i, q] at PHI + 5 i + q
GAM = PHI + 25  # 15 rows: Gamma[i, q] at GAM + 3 i + q
N_ROWS = GAM + 15

@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def position_pass(S: np.ndarray, n: int) -> None:
    """One control sample of the position loop of every column (docs/plant-model.md §1).

    The slowly varying load torques (friction variation, rolling-element fluctuation, friction
    steps, run-out), the encoder reading with noise and quantization, the error statistics,
    the PID word with its DAC rounding, the vibration detector, and the trip code of the
    column (0 or 1-5 as :data:`taguchi_tune.plant._kernel.STATUS_NAMES`, in the scalar
    kernel's order of checks) into ``S[CODE]``.
    """
    for c in range(n):
        x0 = S[X0 * W + c]
        x1 = S[X1 * W + c]
        x2 = S[X2 * W + c]
        fmul = 1.0
        fv = S[FVAR * W + c]
        t = fmul + fv * fast_sin(x2 * S[FRIC_K * W + c] + S[FPH * W + c])
        fmul = t if fv != 0.0 else fmul
        ba = S[BAMP * W + c]
        t = fmul + ba * fast_sin(x2 * S[BPR * W + c] + S[BPH * W + c])
        fmul = t if ba != 0.0 else fmul
        fs = S[FSTEP * W + c]
        ph = x2 * S[STEP_K * W + c]
        t = fmul + (fs if ph - np.floor(ph) < 0.5 else 0.0)
        fmul = t if fs != 0.0 else fmul
        S[FMUL * W + c] = fmul
        sa = S[SAMP * W + c]
        t = sa * fast_sin(x2 + S[SPH * W + c])
        S[SCREW * W + c] = t if sa != 0.0 else 0.0
        pos = x0 / S[RPC * W + c] + S[ENC * W + c] * S[G1 * W + c]
        t = np.floor(pos)
        pos = t if S[QUANT * W + c] > 0.0 else pos
        S[POS * W + c] = pos
        S[VNOISE * W + c] = S[VNW * W + c] * S[G2 * W + c]
        cmd = S[CMD * W + c]
        e = cmd - pos
        ae = abs(e)
        m = S[M_ABS * W + c]
        S[M_ABS * W + c] = ae if ae > m else m
        S[SUM_SQ * W + c] += e * e
        S[N_SAMP * W + c] += 1.0
        kl = S[KL * W + c]
        ss = min(max(S[S_SUM * W + c] + e, -kl), kl)
        S[S_SUM * W + c] = ss
        shd = S[SHDIV * W + c]
        fb = (S[KP * W + c] * e + S[KI * W + c] * ss + S[KD * W + c] * (e - S[E_PREV * W + c])
              ) / shd
        u = fb + S[KFF * W + c] * (cmd - S[C_PREV * W + c]) / shd
        dm = S[DMAX * W + c]
        t = min(max(np.floor(u + 0.5), -dm), dm)
        u = t if S[DROUND * W + c] > 0.0 else u
        S[DAC * W + c] = u
        vl = S[VIBL * W + c]
        fbp = S[FB_PREV * W + c]
        d2 = fb - 2.0 * fbp + S[FB_PP * W + c]
        vib = S[VIB * W + c]
        t = vib + (d2 * d2 - vib) * S[VIBK * W + c]
        vib = t if (vl > 0.0) & (S[KF * W + c] >= 2.0) else vib
        S[VIB * W + c] = vib
        S[FB_PP * W + c] = fbp
        S[FB_PREV * W + c] = fb
        S[E_PREV * W + c] = e
        S[C_PREV * W + c] = cmd
        code = 5.0 if (vib > S[VIBL2 * W + c]) & (vl > 0.0) else 0.0
        code = 3.0 if S[HEAT * W + c] > S[OVL * W + c] else code
        code = 2.0 if abs(x1) > S[OVS * W + c] else code
        fe = 1.0 if math.isfinite(e) else 4.0
        S[CODE * W + c] = code if ae <= S[FEL * W + c] else fe


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def _uniform(x: np.uint64) -> tuple[np.uint64, float]:
    # taguchi_tune.plant._numerics._next_uniform on a state value instead of an array cell.
    x ^= x >> np.uint64(12)
    x ^= x << np.uint64(25)
    x ^= x >> np.uint64(27)
    r = x * np.uint64(2685821657736338717)
    return x, (float(r >> np.uint64(11)) + 1.0) * (1.0 / 9007199254740992.0)


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def normal(x: np.uint64) -> tuple[np.uint64, float]:
    # taguchi_tune.plant._numerics.gauss (Irwin-Hall), the same sum in the same order.
    x, u1 = _uniform(x)
    x, u2 = _uniform(x)
    x, u3 = _uniform(x)
    x, u4 = _uniform(x)
    return x, (u1 + u2 + u3 + u4 - 2.0) * 1.7320508075688772


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def noise_pass(S: np.ndarray, rngs: np.ndarray, n: int) -> None:
    """Encoder and command noise of single-axis columns, column ``c`` drawing from its own
    generator ``rngs[c]``: the encoder's normal first, then the command's, each only where
    the axis has that noise (both are computed, the state advances where it is used), so
    every lane's stream is the one-lane kernel's."""
    for c in range(n):
        x = rngs[c]
        enc = S[ENC * W + c] > 0.0
        x1, g1 = normal(x)
        x = x1 if enc else x
        S[G1 * W + c] = g1 if enc else 0.0
        vnw = S[VNW * W + c] > 0.0
        x2, g2 = normal(x)
        rngs[c] = x2 if vnw else x
        S[G2 * W + c] = g2 if vnw else 0.0


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def drive_pass(S: np.ndarray, n: int, ts: float) -> None:
    """The drive's inputs for this sample's sub-steps: speed references before and after the
    new DAC word (computation delay), the held load torque, the motor's acceleration."""
    for c in range(n):
        x1 = S[X1 * W + c]
        t = (x1 - S[W_LAST * W + c]) / ts
        acc = S[ACC * W + c]
        S[ACC * W + c] = t if S[KF * W + c] > 0.0 else acc
        S[W_LAST * W + c] = x1
        sc = S[W_SCALE * W + c]
        off = S[OFFSET * W + c]
        vn = S[VNOISE * W + c]
        S[W_NEW * W + c] = S[DAC * W + c] * sc + off + vn
        S[W_OLD * W + c] = S[DAC_PREV * W + c] * sc + off + vn
        S[EXT * W + c] = S[EXT_T * W + c] + S[SCREW * W + c] + S[TDL * W + c]


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def harmonics_pass(
    S: np.ndarray, H: np.ndarray, n: int, dt: float, n_sub: int, cog_sine: bool
) -> None:
    """Ripple harmonic ``sin(N_r theta)`` and cogging torque at each sub-step (``H[j]``,
    ``H[n_sub + j]``): the motor angle predicted to second order from the start of the
    sample, off the sub-steps' critical path (docs/plant-model.md §2). ``cog_sine``: some
    column's cogging is not the ripple's third harmonic and needs a sine of its own."""
    for j in range(n_sub):
        t = j * dt
        if cog_sine:
            for c in range(n):
                th = S[X0 * W + c] + (S[X1 * W + c] + 0.5 * S[ACC * W + c] * t) * t
                s1 = fast_sin(S[NRIP * W + c] * th)
                amp = S[CAMP * W + c]
                cg = amp * s1 * (3.0 - 4.0 * s1 * s1)
                other = amp * fast_sin(S[NCOG * W + c] * th)
                cg = cg if S[TRIPLE * W + c] != 0.0 else other
                _store_harmonics(S, H, c, j, n_sub, s1, 0.0 if amp == 0.0 else cg)
        else:
            for c in range(n):
                th = S[X0 * W + c] + (S[X1 * W + c] + 0.5 * S[ACC * W + c] * t) * t
                s1 = fast_sin(S[NRIP * W + c] * th)
                amp = S[CAMP * W + c]
                cg = amp * s1 * (3.0 - 4.0 * s1 * s1)
                _store_harmonics(S, H, c, j, n_sub, s1, 0.0 if amp == 0.0 else cg)


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def _store_harmonics(
    S: np.ndarray, H: np.ndarray, c: int, j: int, n_sub: int, s1: float, cg: float
) -> None:
    # Columns without ripple and cogging keep their zeros. Both old values are loaded first:
    # a load inside one side of a select would be a branch, which stops the vectoriser.
    old_s = H[j * W + c]
    old_c = H[(n_sub + j) * W + c]
    harm = S[HARM * W + c] != 0.0
    H[j * W + c] = s1 if harm else old_s
    H[(n_sub + j) * W + c] = cg if harm else old_c


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def _drive_torques(S: np.ndarray, n: int, j: int, dt: float) -> int:
    # Sub-step j, first half: speed PI with torque limit and clamped integrator, I²t state,
    # the Coulomb level of the direction of motion and whether its Stribeck rise applies.
    some = 0
    for c in range(n):
        x1 = S[X1 * W + c]
        x3 = S[X3 * W + c]
        x4 = S[X4 * W + c]
        w_old = S[W_OLD * W + c]
        w_new = S[W_NEW * W + c]
        w_in = w_old if j < S[DELAY * W + c] else w_new
        err = w_in - x1
        tpk = S[TPK * W + c]
        ig = min(max(S[INTEG * W + c] + S[KIS * W + c] * err, -tpk), tpk)
        S[INTEG * W + c] = ig
        tc = min(max(S[KPS * W + c] * err + ig, -tpk), tpk)
        S[TC * W + c] = tc
        tm = x4 if S[LAG * W + c] > 0.0 else tc
        S[TM * W + c] = tm
        ratio = tm / S[RATED * W + c]
        S[HEAT * W + c] = max(S[HEAT * W + c] + dt * (ratio * ratio - 1.0), 0.0)
        fp = S[FCP * W + c]
        fn = S[FCN * W + c]
        fc = fp if x3 > 0.0 else fn
        S[FCV * W + c] = fc
        ws = S[WS * W + c]
        need = (fc != 0.0) & (ws > 0.0) & (abs(x3) < 5.0 * ws)
        S[NEED * W + c] = 1.0 if need else 0.0
        some |= need
    return some


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def _plant_step(S: np.ndarray, H: np.ndarray, n: int, j: int, n_sub: int) -> None:
    # Sub-step j, second half: friction, ripple and cogging, and the exact ZOH step.
    for c in range(n):
        x0 = S[X0 * W + c]
        x1 = S[X1 * W + c]
        x2 = S[X2 * W + c]
        x3 = S[X3 * W + c]
        x4 = S[X4 * W + c]
        fc = S[FCV * W + c]
        t = fc * (1.0 + S[STIC * W + c] * S[EXPV * W + c])
        fc = t if S[NEED * W + c] != 0.0 else fc
        u2 = S[EXT * W + c]
        t = u2 - fc * S[FMUL * W + c] * min(max(x3 / S[W_EPS * W + c], -1.0), 1.0)
        u2 = t if fc != 0.0 else u2
        tc = S[TC * W + c]
        u1 = S[RIP * W + c] * S[TM * W + c] * H[j * W + c] + H[(n_sub + j) * W + c]
        y0 = (S[(PHI + 0) * W + c] * x0 + S[(PHI + 1) * W + c] * x1
              + S[(PHI + 2) * W + c] * x2 + S[(PHI + 3) * W + c] * x3
              + S[(PHI + 4) * W + c] * x4 + S[(GAM + 0) * W + c] * tc
              + S[(GAM + 1) * W + c] * u1 + S[(GAM + 2) * W + c] * u2)
        y1 = (S[(PHI + 5) * W + c] * x0 + S[(PHI + 6) * W + c] * x1
              + S[(PHI + 7) * W + c] * x2 + S[(PHI + 8) * W + c] * x3
              + S[(PHI + 9) * W + c] * x4 + S[(GAM + 3) * W + c] * tc
              + S[(GAM + 4) * W + c] * u1 + S[(GAM + 5) * W + c] * u2)
        y2 = (S[(PHI + 10) * W + c] * x0 + S[(PHI + 11) * W + c] * x1
              + S[(PHI + 12) * W + c] * x2 + S[(PHI + 13) * W + c] * x3
              + S[(PHI + 14) * W + c] * x4 + S[(GAM + 6) * W + c] * tc
              + S[(GAM + 7) * W + c] * u1 + S[(GAM + 8) * W + c] * u2)
        y3 = (S[(PHI + 15) * W + c] * x0 + S[(PHI + 16) * W + c] * x1
              + S[(PHI + 17) * W + c] * x2 + S[(PHI + 18) * W + c] * x3
              + S[(PHI + 19) * W + c] * x4 + S[(GAM + 9) * W + c] * tc
              + S[(GAM + 10) * W + c] * u1 + S[(GAM + 11) * W + c] * u2)
        y4 = (S[(PHI + 20) * W + c] * x0 + S[(PHI + 21) * W + c] * x1
              + S[(PHI + 22) * W + c] * x2 + S[(PHI + 23) * W + c] * x3
              + S[(PHI + 24) * W + c] * x4 + S[(GAM + 12) * W + c] * tc
              + S[(GAM + 13) * W + c] * u1 + S[(GAM + 14) * W + c] * u2)
        S[X0 * W + c] = y0
        S[X1 * W + c] = y1
        S[X2 * W + c] = y2
        S[X3 * W + c] = y3
        S[X4 * W + c] = y4


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def substeps_pass(S: np.ndarray, H: np.ndarray, n: int, dt: float, n_sub: int) -> None:
    """The ``n_sub`` plant sub-steps of every column: drive, torques, exact ZOH step.

    Sub-step by sub-step over the columns (the columns are independent within a sample: the
    coupling torque is held over it), with the Stribeck ``exp`` computed by libm, as in the
    scalar kernel, for the columns near standstill only.
    """
    for j in range(n_sub):
        some = _drive_torques(S, n, j, dt)
        for c in range(n if some else 0):
            if S[NEED * W + c] != 0.0:
                q = S[X3 * W + c] / S[WS * W + c]
                S[EXPV * W + c] = math.exp(-(q * q))
        _plant_step(S, H, n, j, n_sub)


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def finish_pass(S: np.ndarray, n: int) -> None:
    """After the sub-steps: the word just applied becomes the previous one; flag a
    non-finite motor state (``S[NONFIN]``)."""
    for c in range(n):
        S[DAC_PREV * W + c] = S[DAC * W + c]
        ok = math.isfinite(S[X0 * W + c]) & math.isfinite(S[X1 * W + c])
        S[NONFIN * W + c] = 0.0 if ok else 1.0
