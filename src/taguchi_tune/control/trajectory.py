"""Command trajectories: a full stroke up and down (Design of Experiment I, Lee & Kim §4).

The command is sampled once per control period ``ts_s`` as absolute positions (encoder counts
for the simulator, the machine's position units for a real one), which is what a controller's
trajectory generator hands its position loop every sample. Speeds are in position units per
second, accelerations per second squared; the conversions from the paper's encoder units
are the plant's (:mod:`taguchi_tune.plant.units`). Profiles:

- ``"trapezoid"``: acceleration-limited (constant acceleration, cruise, deceleration);
- ``"scurve"``: jerk-limited, obtained by a moving average of the trapezoid's velocity over
  ``accel / jerk`` seconds. A moving-average (FIR) filter of a trapezoidal velocity is the
  classic jerk-limited interpolator of CNC controllers (e.g. Altintas, *Manufacturing
  Automation*, ch. 6); it keeps the distance exactly and the peak velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from taguchi_tune.errors import InputError

__all__ = ["Trajectory", "stroke_up_down", "point_to_point", "from_samples", "PROFILES"]

PROFILES = ("trapezoid", "scurve")


@dataclass(frozen=True)
class Trajectory:
    """A sampled position command.

    Attributes
    ----------
    command
        Absolute command position per control sample, counts.
    ts_s
        Control period, s.
    distance_counts
        Total moving distance L (up + down), position units: the paper's L.
    peak_speed
        Commanded maximum speed, position units per second: the paper's |θ̇max| (in its
        units per log period once multiplied by that period).
    reversal_index
        Sample at which the up move ends (start of the dwell at the top), or -1.
    reversal_end
        First sample of the down move, or -1.
    """

    command: NDArray[np.float64]
    ts_s: float
    distance_counts: float
    peak_speed: float
    reversal_index: int = -1
    reversal_end: int = -1

    @property
    def n_steps(self) -> int:
        """Number of control samples."""
        return int(self.command.shape[0])


def _move_increments(distance: float, v: float, a: float, ts: float) -> NDArray[np.float64]:
    """Per-sample increments of a trapezoidal move (distance > 0, v counts/s, a counts/s²)."""
    t_acc = v / a
    if v * t_acc >= distance:  # triangular profile: never reaches v
        t_acc = math.sqrt(distance / a)
        v = a * t_acc
    t_cruise = (distance - v * t_acc) / v
    t_total = 2 * t_acc + t_cruise
    n = int(math.ceil(t_total / ts - 1e-9))
    t = np.arange(n + 1) * ts
    t = np.minimum(t, t_total)
    pos = np.where(
        t < t_acc, 0.5 * a * t**2,
        np.where(t < t_acc + t_cruise, 0.5 * a * t_acc**2 + v * (t - t_acc),
                 distance - 0.5 * a * (t_total - t) ** 2))
    pos[-1] = distance
    return np.diff(pos)


def point_to_point(distance: float, speed: float, acceleration: float,
                   ts_s: float) -> NDArray[np.float64]:
    """Positions of a trapezoidal move from 0 to ``distance`` (> 0), one per control period
    after the start (the last one is ``distance``)."""
    return np.cumsum(_move_increments(distance, speed, acceleration, ts_s))


def stroke_up_down(
    speed: float,
    stroke_counts: float,
    *,
    profile: str = "trapezoid",
    accel_counts_s2: float = 2.0e6,
    jerk_counts_s3: float = 1.0e8,
    dwell_s: float = 0.3,
    ts_s: float = 1e-3,
    start_counts: float = 0.0,
) -> Trajectory:
    """Full stroke up, dwell, full stroke down, dwell (the paper's Design of Experiment I path).

    Parameters
    ----------
    speed
        Cruise speed, position units per second (the feedrate of Design of Experiment I).
    stroke_counts
        Length of one stroke, position units; L = 2 · stroke.
    profile
        ``"trapezoid"`` or ``"scurve"``.
    accel_counts_s2, jerk_counts_s3
        Acceleration and (S-curve) jerk limits.
    dwell_s
        Standstill before the move, at the top and at the end.
    ts_s
        Control period.
    start_counts
        Start position.
    """
    if profile not in PROFILES:
        raise InputError(f"unknown profile {profile!r} (known: {', '.join(PROFILES)})")
    for name, value in (("feedrate", speed), ("stroke", stroke_counts),
                        ("acceleration", accel_counts_s2), ("jerk", jerk_counts_s3),
                        ("ts_s", ts_s)):
        if not (value > 0 and math.isfinite(value)):
            raise InputError(f"{name} must be positive, got {value!r}")
    if dwell_s < 0:
        raise InputError(f"dwell_s must be >= 0, got {dwell_s!r}")
    inc = _move_increments(stroke_counts, speed, accel_counts_s2, ts_s)
    if profile == "scurve":
        width = max(1, int(round(accel_counts_s2 / jerk_counts_s3 / ts_s)))
        inc = np.convolve(inc, np.full(width, 1.0 / width))
    dwell = np.zeros(int(round(dwell_s / ts_s)) + 1)
    steps = np.concatenate([dwell, inc, dwell, -inc, dwell])
    command = start_counts + np.cumsum(steps)
    top = dwell.size + inc.size
    peak = float(np.max(np.abs(inc))) / ts_s
    return Trajectory(command=command, ts_s=ts_s, distance_counts=2.0 * stroke_counts,
                      peak_speed=peak, reversal_index=top - 1,
                      reversal_end=top - 1 + dwell.size)


def from_samples(command: NDArray[np.float64] | list[float], ts_s: float = 1e-3) -> Trajectory:
    """A trajectory from any sampled command (absolute positions, one per control sample)."""
    cmd = np.asarray(command, dtype=np.float64).reshape(-1)
    if cmd.size < 2 or not np.all(np.isfinite(cmd)):
        raise InputError("a command needs at least two finite samples")
    if not ts_s > 0:
        raise InputError(f"ts_s must be positive, got {ts_s!r}")
    inc = np.diff(cmd)
    distance = float(np.sum(np.abs(inc)))
    if distance <= 0:
        raise InputError("the command does not move")
    peak = float(np.max(np.abs(inc))) / ts_s
    return Trajectory(command=cmd, ts_s=ts_s, distance_counts=distance, peak_speed=peak)
