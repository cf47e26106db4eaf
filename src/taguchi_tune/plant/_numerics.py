"""Numerical building blocks of the kernel: fast sine, per-lane PRNG, exact ZOH discretisation.

All are numba-compiled (``cache=True``) and called from :mod:`taguchi_tune.plant._kernel`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from taguchi_tune.plant import _layout as P

__all__ = ["discretize", "discretize_segments", "fast_sin", "gauss", "splitmix"]

_TWO_PI = 2.0 * math.pi


_INV_TWO_PI = 1.0 / _TWO_PI
# Taylor coefficients of sin up to x**13 (|error| < 6e-10 on [-pi/2, pi/2]).
_S3 = -1.0 / 6.0
_S5 = 1.0 / 120.0
_S7 = -1.0 / 5040.0
_S9 = 1.0 / 362880.0
_S11 = -1.0 / 39916800.0
_S13 = 1.0 / 6227020800.0


@numba.njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def fast_sin(x: float) -> float:
    # Branch-free range reduction to [-pi, pi], folding to [-pi/2, pi/2] (sin(pi - r) = sin r)
    # and a Horner polynomial: |error| < 1e-9, several times cheaper than libm; used for the
    # disturbance harmonics and noise, where that accuracy is ample. np.floor (a float) rather
    # than math.floor (an int64 and back), so that loops over lanes vectorise (plant/_block.py).
    r = x - np.floor(x * _INV_TWO_PI + 0.5) * _TWO_PI
    r = max(min(r, math.pi - r), -math.pi - r)
    r2 = r * r
    return r * (1.0 + r2 * (_S3 + r2 * (_S5 + r2 * (_S7 + r2 * (_S9 + r2 * (
        _S11 + r2 * _S13))))))


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def splitmix(seed: np.uint64) -> np.uint64:
    z = seed + np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    if z == np.uint64(0):
        z = np.uint64(1)
    return z


@numba.njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def _next_uniform(state: np.ndarray) -> float:
    # xorshift64* (Vigna 2016): one generator per lane, state[0]; result in (0, 1].
    x = state[0]
    x ^= x >> np.uint64(12)
    x ^= x << np.uint64(25)
    x ^= x >> np.uint64(27)
    state[0] = x
    r = x * np.uint64(2685821657736338717)
    return (float(r >> np.uint64(11)) + 1.0) * (1.0 / 9007199254740992.0)


@numba.njit(cache=True, fastmath=False, error_model="numpy", inline="always")
def gauss(state: np.ndarray) -> float:
    # Irwin-Hall: the sum of four uniforms, scaled to unit variance. Much cheaper than
    # Box-Muller (no log); the tails are bounded at +-3.46 sigma, as sensor noise is.
    s = (_next_uniform(state) + _next_uniform(state) + _next_uniform(state)
         + _next_uniform(state))
    return (s - 2.0) * 1.7320508075688772


@numba.njit(cache=True, fastmath=False, error_model="numpy")
def discretize(p: np.ndarray, jscale: float, dt: float, phi: np.ndarray, gam: np.ndarray) -> None:
    """Exact ZOH discretisation of the linear two-mass plant into ``phi`` (5x5), ``gam`` (5x3).

    States ``[theta_m, w_m, theta_l, w_l, tau_m]``, inputs ``[tau_cmd, tau_motor_dist,
    tau_load_dist]``; ``expm`` of the augmented 8x8 matrix by scaling and squaring with a
    degree-16 Taylor polynomial (``||M|| <= 1/4`` after scaling: truncation below 1e-20).
    """
    jm = p[P.J_MOTOR]
    jl = p[P.J_LOAD] * jscale
    k = p[P.K_SHAFT]
    c = p[P.C_SHAFT]
    ti = p[P.TAU_CURRENT]
    m = np.zeros((8, 8))
    m[0, 1] = 1.0
    m[1, 0] = -k / jm
    m[1, 1] = -(c + p[P.B_MOTOR]) / jm
    m[1, 2] = k / jm
    m[1, 3] = c / jm
    m[1, 6] = 1.0 / jm
    m[2, 3] = 1.0
    m[3, 0] = k / jl
    m[3, 1] = c / jl
    m[3, 2] = -k / jl
    m[3, 3] = -(c + p[P.B_LOAD]) / jl
    m[3, 7] = 1.0 / jl
    if ti > 0.0:
        m[1, 4] = 1.0 / jm
        m[4, 4] = -1.0 / ti
        m[4, 5] = 1.0 / ti
    else:
        m[1, 5] = 1.0 / jm
    m *= dt
    norm = 0.0
    for i in range(8):
        s = 0.0
        for j in range(8):
            s += abs(m[i, j])
        norm = max(norm, s)
    squarings = 0
    while norm > 0.25:
        norm *= 0.5
        squarings += 1
    m *= 1.0 / (2.0**squarings)
    eye = np.eye(8)
    e = eye.copy()
    for order in range(16, 0, -1):
        e = eye + (m @ e) / order
    for _ in range(squarings):
        e = e @ e
    phi[:, :] = e[:5, :5]
    gam[:, :] = e[:5, 5:]


@numba.njit(cache=True, fastmath=False, error_model="numpy", nogil=True)
def discretize_segments(
    params: np.ndarray, inertia_scale: np.ndarray, dt: float, phi: np.ndarray, gam: np.ndarray
) -> None:
    """:func:`discretize` of every axis ``[A, N_PARAMS]`` at every segment ``[A, S]``.

    Fills ``phi`` ``[A, S, 5, 5]`` and ``gam`` ``[A, S, 5, 3]``, discretising only where an
    axis's inertia factor changes (copying otherwise), as the kernel does per lane: lanes that
    share a path and parameters then share one set of plant matrices.
    """
    n_axes, n_seg = inertia_scale.shape
    for a in range(n_axes):
        prev = -1.0
        for s in range(n_seg):
            js = inertia_scale[a, s]
            if js != prev:
                discretize(params[a], js, dt, phi[a, s], gam[a, s])
                prev = js
            else:
                phi[a, s] = phi[a, s - 1]
                gam[a, s] = gam[a, s - 1]
