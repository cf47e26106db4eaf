"""The commanded motion of an experiment and the metrics computed from its servo-period log.

Design of Experiment I (Lee & Kim 2000, section 4): one axis strokes up, dwells and comes back
at the noise level's feedrate. A machine run (section 5, Design of Experiment II) moves every
axis together along a path -- by default the straight line to each axis's stroke and back --
at the feedrate as the tangential speed. Both are sampled once per servo period, so the
streamer hands the pid exactly one new command per period, as LinuxCNC's motion controller
would.

From the log (every servo period: command, feedback, output, saturated flag, velocity) come the
paper's index y (decimated to the paper's logging period, computed by
:func:`taguchi_tune.control.metrics.index_y`), the max / RMS following error and the saturation
count.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from taguchi_tune.control.identification import ChirpMove, StepMove, move_command, move_peaks
from taguchi_tune.control.metrics import following_error_stats, index_y
from taguchi_tune.control.trajectory import point_to_point, stroke_up_down
from taguchi_tune.errors import InputError

__all__ = ["Motion", "plan_motion", "identification_motion", "plan_return", "axis_metrics"]


@dataclass(frozen=True)
class Motion:
    """Relative position commands, one row per servo period, one column per moving axis.

    Attributes
    ----------
    commands
        ``(n, axes)``: positions relative to where each axis stands when the run starts.
    ts_s
        Servo period.
    distance
        Per axis, the paper's L: the total commanded travel (position units).
    peak_speed
        Per axis, the paper's |θ̇max|: the commanded maximum speed (position units/s).
    """

    commands: NDArray[np.float64]
    ts_s: float
    distance: NDArray[np.float64]
    peak_speed: NDArray[np.float64]

    @property
    def low(self) -> NDArray[np.float64]:
        """Per axis, the lowest relative position commanded."""
        return np.asarray(self.commands.min(axis=0))

    @property
    def high(self) -> NDArray[np.float64]:
        """Per axis, the highest relative position commanded."""
        return np.asarray(self.commands.max(axis=0))

    @property
    def duration_s(self) -> float:
        """Motion time: servo periods times the period."""
        return float(self.commands.shape[0] * self.ts_s)


def identification_motion(move: StepMove | ChirpMove, ts_s: float) -> Motion:
    """An identification move's command (a request's ``extra["identification"]``,
    :func:`taguchi_tune.backends.base.request_move`) as the motion of its one axis."""
    command = move_command(move, ts_s)
    _, _, speed, _ = move_peaks(command, ts_s)
    return Motion(commands=command[:, None], ts_s=ts_s,
                  distance=np.array([np.abs(np.diff(command)).sum()]),
                  peak_speed=np.array([speed]))


def plan_motion(feedrate_per_min: float, waypoints: Sequence[Sequence[float]], ts_s: float,
                acceleration: float, jerk: float, profile: str, dwell_s: float) -> Motion:
    """Out and back along ``waypoints`` at ``feedrate_per_min`` (tangential).

    Parameters
    ----------
    feedrate_per_min
        The noise level's feedrate, position units per minute.
    waypoints
        Points relative to the start (the first is the start, normally all zeros), one column
        per axis; a single-axis stroke is ``[[0], [stroke]]``.
    ts_s
        Servo period.
    acceleration, jerk, profile, dwell_s
        Path acceleration (units/s^2), S-curve jerk (units/s^3), ``"trapezoid"`` or
        ``"scurve"``, standstill before, at the far end and after.

    Raises
    ------
    InputError
        For a non-positive feedrate or a path that does not move an axis.
    """
    if not (feedrate_per_min > 0 and math.isfinite(feedrate_per_min)):
        raise InputError(f"feedrate must be positive, got {feedrate_per_min!r}")
    points = np.asarray(waypoints, dtype=np.float64)
    segments = np.linalg.norm(np.diff(points, axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(segments)])
    length = float(along[-1])
    if length <= 0:
        raise InputError("the path does not move")
    # The trajectory module works in position units per second: F/min / 60 s.
    s = stroke_up_down(feedrate_per_min / 60.0, length, profile=profile,
                       accel_counts_s2=acceleration, jerk_counts_s3=jerk, dwell_s=dwell_s,
                       ts_s=ts_s).command
    commands = np.column_stack([np.interp(s, along, points[:, j]) - points[0, j]
                                for j in range(points.shape[1])])
    steps = np.abs(np.diff(commands, axis=0))
    distance = steps.sum(axis=0)
    if np.any(distance <= 0):
        still = [j for j in range(points.shape[1]) if distance[j] <= 0]
        raise InputError(f"the path does not move axis column(s) {still}")
    return Motion(commands=commands, ts_s=ts_s, distance=distance,
                  peak_speed=steps.max(axis=0) / ts_s)


def axis_metrics(command: NDArray[np.float64], feedback: NDArray[np.float64], ts_s: float,
                 distance: float, peak_speed: float, log_period_s: float,
                 saturated: NDArray[np.float64] | None = None) -> dict[str, float]:
    """The index y and the usual metrics of one axis from its servo-period log.

    Parameters
    ----------
    command, feedback
        Logged every servo period (position units).
    ts_s
        Servo period.
    distance, peak_speed
        The paper's L and |θ̇max| of the commanded motion (units, units/s).
    log_period_s
        The paper's logging period for y (50 ms): the log is decimated to it, and velocities
        are differences per logging period, as the paper's are.
    saturated
        The pid's ``saturated`` flag per period (optional).
    """
    step = max(1, int(round(log_period_s / ts_s)))
    y = index_y(feedback[::step], command[::step], distance, peak_speed * step * ts_s)
    max_fe, rms_fe = following_error_stats(command - feedback)
    return {
        "y": y,
        "max_following_error": max_fe,
        "rms_following_error": rms_fe,
        "saturation_count": float(np.count_nonzero(saturated)) if saturated is not None
        else 0.0,
    }


def plan_return(start: NDArray[np.float64], target: NDArray[np.float64], speed: float,
                acceleration: float, ts_s: float) -> NDArray[np.float64]:
    """Absolute commands, one row per servo period, of a straight move from ``start`` to
    ``target`` (one column per axis) at ``speed`` along the line; empty when already there.

    After a trip the backend brings the axes back to where the campaign started them with
    this move (docs/backends.md, "One experiment").

    Parameters
    ----------
    start, target
        Absolute positions, one per axis.
    speed, acceleration
        Along the line (position units/s and /s^2), trapezoidal.
    ts_s
        Servo period.
    """
    delta = np.asarray(target, dtype=np.float64) - np.asarray(start, dtype=np.float64)
    length = float(np.linalg.norm(delta))
    if length <= 0:
        return np.empty((0, delta.shape[0]))
    along = point_to_point(length, speed, acceleration, ts_s) / length
    return np.asarray(start, dtype=np.float64) + along[:, None] * delta[None, :]
