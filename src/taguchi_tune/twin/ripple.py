"""Fit the twin's position-periodic disturbance from the residual of its fit (docs/twin.md §4).

A smooth model fits the following error's shape but not what repeats along the stroke (a load
once per screw revolution, friction that varies at the ball-passing period). After the smooth
fit, the residual ``measured − twin`` following error is read against the measured position:

1. **Period.** For every candidate spatial period ``λ`` (log-spaced between a fiftieth and a
   third of the stroke, and long enough that its highest harmonic lasts four control periods
   at the peak speed), per move, a linear regression of the residual on
   ``sin/cos(2πhx/λ)`` and ``sign(v)·sin/cos(2πhx/λ)``, ``h = 1..H``, beside a constant and a
   trend along the stroke per direction, over the moving part of the move; the period that
   explains most of the residual's variance (summed over the fitted moves, each with its own
   phase and gain: the closed loop filters the disturbance differently at each speed) wins,
   refined on a finer grid around the best coarse ones.
   A period the campaign declares skips the scan.
2. **Coefficients.** The closed loop is linear in the disturbance's coefficients up to the
   model's dead band and limits: Gauss-Newton steps on the same residual as the smooth fit,
   the Jacobian from one simulated lane per coefficient and move (finite differences), a
   linear least squares each step. The smooth parameters are not refitted with it, so the
   coefficients absorb what the smooth fit got wrong and can come back biased.
3. **Kept** only when it lowers the fit's residual by :data:`MIN_GAIN` at least and does not
   raise the median NRMSE of the moves held out of the fit (a disturbance that soaks up the
   smooth model's misfit or the noise does not generalise): otherwise the twin has none
   (``period`` 0).

The twin reads nothing but the traces: neither the period nor the harmonics come from the
simulator's parameters.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from taguchi_tune.twin.model import MAX_HARMONICS, TwinModel
from taguchi_tune.twin.traces import Move

__all__ = ["MIN_GAIN", "fit_ripple", "scan_period"]

#: Relative drop of the fit's cost a disturbance must bring to be kept.
MIN_GAIN = 0.05
#: Points per move the period scan reads at most.
_SCAN_POINTS = 400


def _moving(move: Move, residual: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position (the logged feedback: where the axis is, which the disturbance follows),
    direction and residual where the command moves faster than a fifth of its peak (the
    disturbance's response at rest or in a reversal is not periodic)."""
    dc = np.diff(move.command, prepend=move.command[0])
    fast = np.abs(dc) > 0.2 * float(np.max(np.abs(dc)))
    idx = np.flatnonzero(fast)
    if idx.size > _SCAN_POINTS:
        idx = idx[np.linspace(0, idx.size - 1, _SCAN_POINTS).round().astype(int)]
    return move.feedback[idx], np.sign(dc[idx]), residual[idx]


def _explained(parts: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]],
               lams: np.ndarray, harmonics: int) -> np.ndarray:
    """Per candidate period, the fraction of the residuals' variance its harmonics explain,
    each move regressed on its own (batched normal equations over the candidates)."""
    got = np.zeros(lams.size)
    total = 0.0
    for x, sgn, r in parts:
        th = 2.0 * math.pi * x[None, :] / lams[:, None]
        # A constant and a trend along the stroke per direction: what a long period would
        # otherwise absorb (the smooth model's slow misfit is not a disturbance).
        xn = (x - x.mean()) / max(float(np.ptp(x)), 1e-300)
        cols = [np.broadcast_to(c, th.shape) for c in (np.ones_like(x), sgn, xn, sgn * xn)]
        for h in range(1, harmonics + 1):
            s, c = np.sin(h * th), np.cos(h * th)
            cols += [s, c, sgn * s, sgn * c]
        a = np.stack(cols, axis=2)  # [candidate, point, column]
        at = a.transpose(0, 2, 1)
        ata = at @ a + 1e-9 * np.eye(a.shape[2])
        atr = at @ r
        coef = np.linalg.solve(ata, atr[:, :, None])[:, :, 0]
        rc = r - r.mean()
        ss = float(rc @ rc)
        # Explained sum of squares of a least-squares fit: coef·Aᵀr (minus the mean's share).
        total += ss
        got += np.einsum("ki,ki->k", coef, atr) - r.sum() ** 2 / r.size
    return got / max(total, 1e-300)


def scan_period(moves: Sequence[Move], residuals: Sequence[np.ndarray],
                harmonics: int) -> tuple[float, float]:
    """The spatial period whose harmonics explain most of the residuals (step 1 above).

    Returns
    -------
    period, explained
        In the position unit, and the fraction of the residual variance explained (0, 0 when
        the moves are too short to hold a period).
    """
    parts = [_moving(m, r) for m, r in zip(moves, residuals, strict=True)]
    parts = [p for p in parts if p[0].size > 8 * (2 + 4 * harmonics)]
    if not parts:
        return 0.0, 0.0
    span = max(float(np.ptp(m.command)) for m in moves)
    # The highest harmonic must last 4 periods at the peak speed or more: shorter ones alias.
    step = max(float(np.max(np.abs(np.diff(m.command)))) for m in moves)
    low = max(span / 50.0, 4.0 * harmonics * step)
    if span <= 0.0 or low >= span / 3.0:
        return 0.0, 0.0
    coarse = np.exp(np.arange(math.log(low), math.log(span / 3.0), 0.005))
    scores = _explained(parts, coarse, harmonics)
    fine = np.concatenate([coarse[i] * np.exp(np.arange(-0.006, 0.006, 0.0004))
                           for i in np.argsort(scores)[-3:]])
    fine_scores = _explained(parts, fine, harmonics)
    i = int(np.argmax(fine_scores))
    return float(fine[i]), float(fine_scores[i])


#: ``model -> residual vector`` of the smooth fit (the same one its least squares minimises).
Residuals = Callable[[TwinModel], np.ndarray]


def fit_ripple(residuals_of: Residuals, model: TwinModel, period: float, harmonics: int,
               step: float, iterations: int = 2) -> tuple[TwinModel, float, float]:
    """Fit the coefficients of the disturbance of ``period`` (step 2 above).

    Parameters
    ----------
    residuals_of
        The smooth fit's residual of a model.
    model
        The smooth fit's optimum (its own ripple is replaced).
    period, harmonics
        The disturbance's spatial period and harmonics (``<=`` :data:`MAX_HARMONICS`).
    step
        Finite-difference step of a coefficient (in its unit: a speed or an acceleration of
        the order of the disturbance).

    Returns
    -------
    model, cost0, cost
        The model with the fitted disturbance, the cost without and with it.
    """
    harmonics = min(harmonics, MAX_HARMONICS)
    n = 4 * harmonics
    coef = np.zeros(n)
    base = model.with_ripple(0.0, ())
    r0 = residuals_of(base)
    cost0 = float(r0 @ r0)
    cost = cost0
    best = base
    for _ in range(iterations):
        cur = model.with_ripple(period, tuple(coef))
        r = residuals_of(cur)
        cols = []
        for j in range(n):
            dc = coef.copy()
            dc[j] += step
            cols.append((residuals_of(model.with_ripple(period, tuple(dc))) - r) / step)
        jac = np.stack(cols, axis=1)
        delta, *_ = np.linalg.lstsq(jac, -r, rcond=None)
        trial = coef + delta
        cand = model.with_ripple(period, tuple(trial))
        rt = residuals_of(cand)
        c = float(rt @ rt)
        if not c < cost:
            break
        coef, cost, best = trial, c, cand
    return best, cost0, cost
