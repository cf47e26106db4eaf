"""The per-lane scalar work of the kernel's lane block: loading a lane, its segments, its coupling.

:func:`taguchi_tune.plant._kernel.run_kernel` calls these for one *group* of columns (the
axes of one lane, docs/plant-model.md §7) where the work is per lane or irregular and so stays
scalar; the per-column passes that LLVM vectorises are in :mod:`taguchi_tune.plant._block`.
The arithmetic is the one-lane kernel's, in the same order.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from taguchi_tune.plant import _block as B
from taguchi_tune.plant import _layout as P
from taguchi_tune.plant._block import W
from taguchi_tune.plant._numerics import discretize

__all__ = ["load_lane", "new_segment", "coupling_torque"]

_TWO_PI = 2.0 * math.pi


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)
def load_lane(
    S: np.ndarray, H: np.ndarray, gi: int, lane: int, tab: int, n_axes: int, params: np.ndarray,
    gains: np.ndarray, commands: np.ndarray, ext_torque: np.ndarray, ts: float, dt: float,
    n_sub: int,
) -> None:
    """Put ``lane`` into group ``gi`` of the block: its parameters, gains, initial state."""
    for a in range(n_axes):
        c = gi * n_axes + a
        for r in range(B.N_ROWS):
            S[r * W + c] = 0.0
        for j in range(2 * n_sub):
            H[j * W + c] = 0.0
        p = params[lane, a]
        g = gains[lane, a]
        rpc = _TWO_PI / p[P.COUNTS_PER_REV]
        S[B.RPC * W + c] = rpc
        S[B.FRIC_K * W + c] = _TWO_PI / p[P.FRIC_PERIOD]
        if p[P.FRIC_STEP_PERIOD] > 0.0:
            S[B.STEP_K * W + c] = 1.0 / p[P.FRIC_STEP_PERIOD]
        S[B.W_SCALE * W + c] = p[P.W_FULL] / p[P.DAC_MAX]
        S[B.TPK * W + c] = p[P.TORQUE_PEAK]
        S[B.KIS * W + c] = p[P.KI_SPEED] * dt
        S[B.KPS * W + c] = p[P.KP_SPEED]
        S[B.LAG * W + c] = 1.0 if p[P.TAU_CURRENT] > 0.0 else 0.0
        S[B.RATED * W + c] = p[P.TORQUE_RATED]
        S[B.RIP * W + c] = p[P.RIPPLE_AMP]
        S[B.FCP * W + c] = p[P.FC_POS]
        S[B.FCN * W + c] = p[P.FC_NEG]
        S[B.WS * W + c] = p[P.W_STRIBECK]
        S[B.STIC * W + c] = p[P.STICTION_RATIO] - 1.0
        S[B.DELAY * W + c] = p[P.DELAY_SUB]
        S[B.OFFSET * W + c] = p[P.OFFSET_W]
        S[B.VNW * W + c] = p[P.VNOISE_W]
        S[B.ENC * W + c] = p[P.ENC_NOISE]
        S[B.QUANT * W + c] = p[P.QUANTIZE]
        S[B.DROUND * W + c] = p[P.DAC_ROUND]
        S[B.DMAX * W + c] = p[P.DAC_MAX]
        S[B.SHDIV * W + c] = 2.0 ** p[P.SHIFT]
        S[B.KP * W + c] = g[0]
        S[B.KI * W + c] = g[1]
        S[B.KL * W + c] = g[2]
        S[B.KFF * W + c] = g[3]
        S[B.KD * W + c] = g[4]
        S[B.VIBL * W + c] = p[P.VIB_LEVEL]
        S[B.VIBL2 * W + c] = p[P.VIB_LEVEL] ** 2
        S[B.VIBK * W + c] = min(ts / p[P.VIB_TAU], 1.0)
        S[B.FEL * W + c] = p[P.FE_LIMIT]
        S[B.OVS * W + c] = p[P.OVERSPEED_W]
        S[B.OVL * W + c] = p[P.OVERLOAD_S] * ((p[P.TORQUE_PEAK] / p[P.TORQUE_RATED]) ** 2 - 1.0)
        S[B.FVAR * W + c] = p[P.FRIC_VAR]
        S[B.FPH * W + c] = p[P.FRIC_PHASE]
        S[B.BAMP * W + c] = p[P.BALL_AMP]
        S[B.BPR * W + c] = p[P.BALL_PER_REV]
        S[B.BPH * W + c] = p[P.BALL_PHASE]
        S[B.FSTEP * W + c] = p[P.FRIC_STEP]
        S[B.SAMP * W + c] = p[P.SCREW_AMP]
        S[B.SPH * W + c] = p[P.SCREW_PHASE]
        S[B.NRIP * W + c] = p[P.RIPPLE_PER_REV]
        S[B.NCOG * W + c] = p[P.COG_PER_REV]
        S[B.CAMP * W + c] = p[P.COG_AMP]
        S[B.TRIPLE * W + c] = 1.0 if p[P.COG_PER_REV] == 3.0 * p[P.RIPPLE_PER_REV] else 0.0
        S[B.HARM * W + c] = 1.0 if (p[P.RIPPLE_AMP] != 0.0 or p[P.COG_AMP] != 0.0) else 0.0
        S[B.JCUR * W + c] = -1.0
        # Servo-on at rest: the encoder reads the first command, the drive's integrator
        # already holds the static load, which winds the compliant train up (load lags).
        hold = -ext_torque[tab, a, 0]
        x0 = commands[tab, a, 0] * rpc
        S[B.X0 * W + c] = x0
        S[B.X2 * W + c] = x0 - hold / p[P.K_SHAFT]
        S[B.X4 * W + c] = hold
        S[B.INTEG * W + c] = hold
        S[B.C_PREV * W + c] = commands[tab, a, 0]


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def new_segment(
    S: np.ndarray, gi: int, lane: int, tab: int, lane_plant: int, seg: int, n_axes: int,
    params: np.ndarray, inertia_scale: np.ndarray, ext_torque: np.ndarray,
    seg_phi: np.ndarray, seg_gam: np.ndarray, dt: float, phi: np.ndarray, gam: np.ndarray,
) -> None:
    """A new segment for group ``gi``: load torque, and the plant matrices where the load
    inertia changed (shared per path, or discretised here). No views of the shared inputs on
    the common path: a view counts a reference on the parent array, an atomic operation on a
    cache line that the other threads' kernels touch as well."""
    for a in range(n_axes):
        c = gi * n_axes + a
        S[B.EXT_T * W + c] = ext_torque[tab, a, seg]
        js = inertia_scale[tab, a, seg]
        if js != S[B.JCUR * W + c]:
            S[B.JCUR * W + c] = js
            if lane_plant >= 0:  # discretised once for all lanes of the path
                for i in range(5):
                    for q in range(5):
                        S[(B.PHI + 5 * i + q) * W + c] = seg_phi[lane_plant, a, seg, i, q]
                    for q in range(3):
                        S[(B.GAM + 3 * i + q) * W + c] = seg_gam[lane_plant, a, seg, i, q]
            else:
                discretize(params[lane, a], js, dt, phi, gam)
                for i in range(5):
                    for q in range(5):
                        S[(B.PHI + 5 * i + q) * W + c] = phi[i, q]
                    for q in range(3):
                        S[(B.GAM + 3 * i + q) * W + c] = gam[i, q]
            fs = max(params[lane, a, P.FC_POS], params[lane, a, P.FC_NEG]) * max(
                params[lane, a, P.STICTION_RATIO], 1.0)
            # A regularised sign(w) is a steep damper near w = 0; keep that damper stable
            # under the explicit sub-step (slope * dt / J below 1).
            S[B.W_EPS * W + c] = max(params[lane, a, P.W_EPS],
                                     1.5 * fs * dt / (params[lane, a, P.J_LOAD] * js))


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True, inline="always")
def coupling_torque(
    S: np.ndarray, gi: int, tab: int, seg: int, k: int, n: int, n_axes: int,
    commands: np.ndarray, coupling_k: np.ndarray, coupling_c: np.ndarray, ts: float,
    th_cmd: np.ndarray, w_cmd: np.ndarray,
) -> None:
    """Internal forces of group ``gi``'s closed loop, once per sample and held over its
    sub-steps: the structural modes they excite lie far below the sample rate
    (docs/eclipse-model.md), and the deviation is taken at mid-sample (start + Ts/2 * rate),
    so holding it adds no half-sample lag."""
    k1 = min(k + 1, n - 1)
    for a in range(n_axes):
        c = gi * n_axes + a
        rpc = S[B.RPC * W + c]
        w_cmd[a] = S[B.X3 * W + c] - (commands[tab, a, k1] - commands[tab, a, k]) * rpc / ts
        th_cmd[a] = S[B.X2 * W + c] - commands[tab, a, k] * rpc + 0.5 * ts * w_cmd[a]
    for a in range(n_axes):
        tq = 0.0
        for b in range(n_axes):
            tq -= (coupling_k[tab, seg, a, b] * th_cmd[b] + coupling_c[tab, seg, a, b] * w_cmd[b])
        S[B.TDL * W + gi * n_axes + a] = tq
