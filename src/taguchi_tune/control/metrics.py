"""Tracking metrics: the paper's index y (Lee & Kim 2000, §4, eq. 1), following error, reversal.

The index y, as docs/design.md §3.3 fixes it::

    y = (1/n) · ( Σ|θa,i − θc,i| / L  +  Σ|θ̇a,i − θ̇c,i| / |θ̇max| )

over the n points logged once per log period (the plant's: docs/plant-model.md); θ are
incremental positions (from the start of the run), θ̇ the differences between consecutive
logged points (position units per log period; the first point's velocity is 0 for both, the
axis starts at rest), L the total moving distance (up + down) and θ̇max the commanded maximum
speed in the same units per log period.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from taguchi_tune.errors import InputError

__all__ = ["index_y", "following_error_stats", "reversal_metrics", "sn_smaller"]


def index_y(
    actual: ArrayLike, command: ArrayLike, distance_counts: float, peak_speed: float
) -> float:
    """The paper's aggregate position and velocity error index y (dimensionless).

    Parameters
    ----------
    actual, command
        Positions logged once per log period, the same n points.
    distance_counts
        L, the total moving distance.
    peak_speed
        |θ̇max|, the commanded maximum speed in position units per log period.
    """
    a = np.asarray(actual, dtype=np.float64)
    c = np.asarray(command, dtype=np.float64)
    if a.shape != c.shape or a.ndim != 1 or a.size < 1:
        raise InputError("actual and command must be 1-D arrays of the same length >= 1")
    if not (distance_counts > 0 and peak_speed > 0):
        raise InputError("L and the maximum speed must be positive")
    a = a - a[0]
    c = c - c[0]
    va = np.diff(a, prepend=a[0])
    vc = np.diff(c, prepend=c[0])
    n = a.size
    return float((np.sum(np.abs(a - c)) / distance_counts
                  + np.sum(np.abs(va - vc)) / abs(peak_speed)) / n)


def following_error_stats(error: ArrayLike) -> tuple[float, float]:
    """``(max |e|, RMS e)`` of a following-error trace (counts)."""
    e = np.asarray(error, dtype=np.float64)
    if e.size == 0:
        return 0.0, 0.0
    return float(np.max(np.abs(e))), float(np.sqrt(np.mean(e * e)))


def reversal_metrics(
    actual: ArrayLike, command: ArrayLike, start: int, end: int, ts_s: float,
    band_counts: float = 10.0,
) -> tuple[float, float]:
    """Overshoot (counts) and settling time (s) at the top of the stroke.

    Parameters
    ----------
    actual, command
        Positions at every control sample (counts).
    start, end
        First sample of the dwell at the top (command at rest) and first sample of the down
        move: the window in which the axis must come to rest.
    ts_s
        Control period.
    band_counts
        Settling band: |e| must stay within it until the end of the window.

    Returns
    -------
    overshoot, settling_s
        Overshoot beyond the final command (>= 0, counts, in the direction of the move) and
        the time from ``start`` until |e| stays within the band (``inf`` if it never does).
    """
    a = np.asarray(actual, dtype=np.float64)
    c = np.asarray(command, dtype=np.float64)
    if start < 1 or end <= start or end > a.size:
        return 0.0, math.inf
    direction = math.copysign(1.0, c[start] - c[0]) if c[start] != c[0] else 1.0
    window = a[start:end] - c[start]
    overshoot = max(0.0, float(np.max(direction * window)))
    outside = np.nonzero(np.abs(window) > band_counts)[0]
    if outside.size == 0:
        return overshoot, 0.0
    last = int(outside[-1])
    if last == window.size - 1:
        return overshoot, math.inf
    return overshoot, (last + 1) * ts_s


def sn_smaller(values: ArrayLike) -> float:
    """Smaller-the-better S/N ratio, −10·log10(mean(y²)) (the paper's eq. 2), dB."""
    y = np.asarray(values, dtype=np.float64)
    if y.size == 0 or not np.all(np.isfinite(y)):
        raise InputError("S/N needs finite values")
    msq = float(np.mean(y * y))
    return math.inf if msq == 0.0 else -10.0 * math.log10(msq)
