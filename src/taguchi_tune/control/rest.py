"""Whether an axis comes to rest: its following error while the command stands still.

The paper's index y (docs/design.md §3.3) reads the position once per 50 ms log period, and its
velocity term differences consecutive logged points: an oscillation near 20 Hz (the log's rate)
or a multiple of it is sampled at nearly the same phase every time, so y hardly sees it. A gain
set that holds the axis in such a limit cycle can score a high S/N (docs/results.md, "M2's
best-known is a limit cycle": 27.61 dB with the error swinging 1480 counts at rest). The
servo-period traces do show it, wherever the command stands still:

- ``rest_swing``: in every standstill of the command at least :data:`REST_WINDOW_S` long, the
  peak-to-peak following error over the standstill's second half (the first half is the stop's
  own transient); the largest over the standstills, in position units;
- ``not_at_rest``: what oscillates in those halves (their peak-to-peak about their
  least-squares line: a stop still creeping in monotonically is not a swing, and y's position
  term sees it) is at least :data:`REST_FRACTION` of the run's largest following error and more
  than :data:`REST_QUANTA` steps of the feedback's resolution (an encoder dithering by a few
  counts is at rest).

On the built-in simulator what oscillates at rest is at most 6 % of the largest error for the
final gains of every method that hold the axis still, 110-220 % for the limit cycles: the
quarter sits far from both (docs/campaigns.md, "Coming to rest").
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["REST_FRACTION", "REST_QUANTA", "REST_WINDOW_S", "feedback_resolution",
           "rest_check", "rest_metrics", "rest_swing"]

#: The shortest standstill of the command that is read (s): its second half, 50 ms, holds a
#: whole period of an oscillation at 20 Hz.
REST_WINDOW_S = 0.1
#: An oscillation at rest (about the tail's least-squares line) of at least this fraction of
#: the run's largest following error is a limit cycle (or a ringing that has not died out in
#: half the standstill), not noise.
REST_FRACTION = 0.25
#: An oscillation at rest of at most this many feedback resolution steps is the encoder's
#: dither.
REST_QUANTA = 10


def _standstills(command: np.ndarray, samples: int) -> list[tuple[int, int]]:
    """``(first, end)`` sample ranges where the command does not change (by more than a part in
    10^9 of its largest magnitude: a program's arithmetic), at least ``samples`` long."""
    tolerance = 1e-9 * float(np.max(np.abs(command)))
    still = np.concatenate([[False], np.abs(np.diff(command)) <= tolerance, [False]])
    # still[k] says command[k] == command[k - 1]: a run of them from k = j + 1 to m spans the
    # samples j .. m.
    edges = np.flatnonzero(np.diff(still.astype(np.int8)))
    return [(int(j), int(m) + 1) for j, m in zip(edges[::2], edges[1::2], strict=True)
            if int(m) + 1 - int(j) >= samples]


def _tails(command: ArrayLike, feedback: ArrayLike, ts_s: float, window_s: float
           ) -> tuple[list[np.ndarray], np.ndarray, np.ndarray] | None:
    """The following error over the second half of every standstill at least ``window_s``
    long, and the command and feedback; ``None`` for no sample, a NaN or an infinity."""
    c = np.asarray(command, dtype=np.float64)
    f = np.asarray(feedback, dtype=np.float64)
    n = min(c.size, f.size)
    c, f = c[:n], f[:n]
    if n == 0 or not ts_s > 0 or not (np.isfinite(c).all() and np.isfinite(f).all()):
        return None
    error = c - f
    return ([error[first + (end - first) // 2: end]
             for first, end in _standstills(c, max(4, int(round(window_s / ts_s))))], c, f)


def _oscillating(error: np.ndarray) -> float:
    """Peak-to-peak of ``error`` about its least-squares line: what oscillates, not a stop
    still creeping in (a slow settle is in y's own position term; an oscillation near the log's
    rate is not)."""
    t = np.arange(error.size, dtype=np.float64)
    slope, offset = np.polyfit(t, error, 1)
    return float(np.ptp(error - (slope * t + offset)))


def rest_swing(command: ArrayLike, feedback: ArrayLike, ts_s: float,
               window_s: float = REST_WINDOW_S) -> float | None:
    """Largest peak-to-peak following error over the second half of the command's standstills.

    Parameters
    ----------
    command, feedback
        Positions at every servo period (position units).
    ts_s
        Servo period (s).
    window_s
        Shortest standstill read.

    Returns
    -------
    float or None
        In position units; ``None`` when the command never stands still that long (the check
        cannot be made: a move without a dwell, or a run cut short) or a trace holds a NaN or
        an infinity.
    """
    found = _tails(command, feedback, ts_s, window_s)
    if found is None or not found[0]:
        return None
    return max(float(np.ptp(tail)) for tail in found[0])


def feedback_resolution(feedback: ArrayLike) -> float:
    """The smallest step the feedback takes between two servo periods (an encoder's count);
    0 when it never moves or moves continuously below a part in 10^12 of its range."""
    f = np.asarray(feedback, dtype=np.float64)
    steps = np.abs(np.diff(f))
    floor = 1e-12 * max(float(np.max(np.abs(f))) if f.size else 0.0, 1.0)
    steps = steps[steps > floor]
    return float(steps.min()) if steps.size else 0.0


def rest_check(command: ArrayLike, feedback: ArrayLike, ts_s: float) -> dict[str, Any]:
    """``{"rest_swing": s, "not_at_rest": bool}`` of one axis's run, ``{}`` when the command
    never stands still for :data:`REST_WINDOW_S` (see the module docstring)."""
    found = _tails(command, feedback, ts_s, REST_WINDOW_S)
    if found is None or not found[0]:
        return {}
    tails, c, f = found
    swing = max(float(np.ptp(tail)) for tail in tails)
    oscillating = max(_oscillating(tail) for tail in tails)
    largest = float(np.max(np.abs(c - f)))
    restless = (oscillating >= REST_FRACTION * largest
                and oscillating > REST_QUANTA * feedback_resolution(f) and oscillating > 0)
    return {"rest_swing": swing, "not_at_rest": bool(restless)}


def rest_metrics(axes: Mapping[str, tuple[ArrayLike, ArrayLike]], ts_s: float
                 ) -> dict[str, Any]:
    """An experiment's rest metrics from each axis's ``(command, feedback)`` servo-period log.

    One axis gives ``rest_swing`` and ``not_at_rest``; several give them per axis
    (``"X.rest_swing"``, ``"X.not_at_rest"``) and over the machine (the largest swing, any axis
    not at rest). Axes whose command never stands still for :data:`REST_WINDOW_S` are left out;
    ``{}`` when none is checked.
    """
    checked = {a: r for a, (c, f) in axes.items() if (r := rest_check(c, f, ts_s))}
    if len(axes) == 1:
        return next(iter(checked.values()), {})
    out: dict[str, Any] = {f"{a}.{k}": v for a, r in checked.items() for k, v in r.items()}
    if checked:
        out["rest_swing"] = max(r["rest_swing"] for r in checked.values())
        out["not_at_rest"] = any(r["not_at_rest"] for r in checked.values())
    return out
