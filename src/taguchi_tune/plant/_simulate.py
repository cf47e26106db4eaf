"""``simulate``: single-axis experiments (the paper's Design of Experiment I) in one kernel call.

Each :class:`AxisRequest` becomes one lane with ``n_axes = 1``; the whole batch goes through one
:func:`~taguchi_tune.plant.run_lanes` call (lanes padded to the longest trajectory) and comes
back as :class:`AxisResult` objects with the paper's index y (Lee & Kim 2000, §4) computed on the
50 ms log.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from taguchi_tune.control.gains import Gains
from taguchi_tune.control.metrics import index_y, reversal_metrics
from taguchi_tune.control.rest import rest_check
from taguchi_tune.control.trajectory import Trajectory, stroke_up_down
from taguchi_tune.errors import InputError
from taguchi_tune.plant._catalogue import AxisModel, axis_model, pack_axis
from taguchi_tune.plant._lanes import run_lanes
from taguchi_tune.plant.units import (
    LOG_PERIOD_S,
    counts_per_s_to_pulse50,
    pulse50_to_counts_per_s,
)

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["AxisRequest", "AxisResult", "simulate", "TRIPPED_Y_FLOOR"]

#: y reported for a tripped run is at least this (an error as large as the whole move), so a
#: run cut short can never look better than a complete one.
TRIPPED_Y_FLOOR = 1.0

Array = NDArray[np.float64]


@dataclass(frozen=True)
class AxisRequest:
    """One single-axis experiment: a motor class, gains, a feedrate and a profile.

    Parameters
    ----------
    motor
        ``"CSMG-06"``, ``"CSMG-04"`` or ``"CSMG-02"`` (groups I, II, III).
    gains
        Position-loop gains.
    feedrate
        Cruise speed, pulse/50 ms (the paper's 1350 / 4000 / 6800).
    profile
        ``"trapezoid"`` or ``"scurve"``.
    axis
        Axis label carried into the result (the paper's M1..M8).
    seed
        Seed of the lane's noise generator.
    overrides
        Axis parameters to replace (:class:`~taguchi_tune.plant.AxisModel` field names).
    trajectory
        A custom command (:func:`taguchi_tune.control.from_samples`) instead of the stroke.
    ts_s, n_sub
        Control period and plant sub-steps per period.
    accel_counts_s2
        Acceleration limit of the stroke profile.
    """

    motor: str = "CSMG-04"
    gains: Gains = field(default_factory=lambda: Gains(80.0, 4.0, 800.0, 100.0))
    feedrate: float = 4000.0
    profile: str = "trapezoid"
    axis: str = "M5"
    seed: int = 0
    overrides: Mapping[str, float] | None = None
    trajectory: Trajectory | None = None
    ts_s: float = 1e-3
    n_sub: int = 8
    accel_counts_s2: float = 2.0e6


@dataclass(frozen=True)
class AxisResult:
    """Outcome of one :class:`AxisRequest`.

    Traces at every control sample: ``t_s``, ``command``, ``position`` (encoder), ``following_
    error`` (counts), ``velocity_command`` / ``velocity_actual`` (counts/s), ``dac`` (DAC word),
    ``torque`` (N·m). At the paper's 50 ms log: ``log_t_s``, ``log_command``, ``log_position``
    and ``log_velocity_command`` / ``log_velocity_actual`` (pulse/50 ms). A tripped run keeps
    the samples up to the trip. ``rest_swing`` / ``not_at_rest``: whether the axis comes to rest
    where the command stands still (:mod:`taguchi_tune.control.rest`; ``None`` / ``False``
    for a tripped run or a command without a standstill of 0.1 s).
    """

    request: AxisRequest
    status: str
    trip_reason: str | None
    y: float
    max_following_error: float
    rms_following_error: float
    overshoot: float
    settling_s: float
    rest_swing: float | None
    not_at_rest: bool
    t_s: Array
    command: Array
    position: Array
    following_error: Array
    velocity_command: Array
    velocity_actual: Array
    dac: Array
    torque: Array
    log_t_s: Array
    log_command: Array
    log_position: Array
    log_velocity_command: Array
    log_velocity_actual: Array

    def metrics(self) -> dict[str, Any]:
        """The scalar results as a plain dict (JSON-ready apart from ``inf``)."""
        return {
            "axis": self.request.axis, "motor": self.request.motor,
            "feedrate": self.request.feedrate, "status": self.status,
            "trip_reason": self.trip_reason, "y": self.y,
            "max_following_error": self.max_following_error,
            "rms_following_error": self.rms_following_error,
            "overshoot": self.overshoot, "settling_s": self.settling_s,
            "rest_swing": self.rest_swing, "not_at_rest": self.not_at_rest,
        }

    def to_pandas(self) -> pd.DataFrame:
        """The per-sample traces as a DataFrame indexed by time (s)."""
        import pandas as pd

        return pd.DataFrame({
            "command": self.command, "position": self.position,
            "following_error": self.following_error,
            "velocity_command": self.velocity_command, "velocity_actual": self.velocity_actual,
            "dac": self.dac, "torque": self.torque,
        }, index=pd.Index(self.t_s, name="t_s"))


def _trajectory(req: AxisRequest, stroke: float) -> Trajectory:
    if req.trajectory is not None:
        if req.trajectory.ts_s != req.ts_s:
            raise InputError("the trajectory's ts_s differs from the request's ts_s")
        return req.trajectory
    try:
        return _stroke(pulse50_to_counts_per_s(req.feedrate), stroke, req.profile,
                       req.accel_counts_s2, req.ts_s)
    except TypeError:  # an unhashable argument: stroke_up_down says what is wrong with it
        return stroke_up_down(pulse50_to_counts_per_s(req.feedrate), stroke, profile=req.profile,
                              accel_counts_s2=req.accel_counts_s2, ts_s=req.ts_s)


@lru_cache(maxsize=256)
def _stroke(speed: float, stroke: float, profile: str, accel: float, ts_s: float
            ) -> Trajectory:
    """The stroke at a speed (counts/s), built once: a stage's 27 experiments run three feedrates.

    Only read here (its arrays are copied into the kernel's commands and the results)."""
    return stroke_up_down(speed, stroke, profile=profile, accel_counts_s2=accel, ts_s=ts_s)


def _unit_model(motor: str, overrides: Mapping[str, float] | None) -> AxisModel:
    """The axis model of a request: its motor's, with the unit's overrides (kept: frozen)."""
    items = tuple(overrides.items()) if overrides else ()
    try:
        return _overridden(motor, items)
    except TypeError:  # an unhashable value: with_overrides names it
        model = axis_model(motor)
        return model.with_overrides(**dict(items)) if items else model


@lru_cache(maxsize=256)
def _overridden(motor: str, items: tuple[tuple[str, float], ...]) -> AxisModel:
    model = axis_model(motor)
    return model.with_overrides(**dict(items)) if items else model


def simulate(requests: Sequence[AxisRequest], threads: int | None = None) -> list[AxisResult]:
    """Run single-axis experiments in one compiled kernel call.

    Parameters
    ----------
    requests
        The experiments; they must share ``ts_s`` and ``n_sub``.
    threads
        Cap on the worker threads (default: all).

    Returns
    -------
    list of AxisResult
        In the order of ``requests``. Unstable gains give ``status == "tripped"``, never NaN.
    """
    reqs = list(requests)
    if not reqs:
        return []
    ts_s, n_sub = reqs[0].ts_s, reqs[0].n_sub
    if not (isinstance(ts_s, (int, float)) and ts_s > 0 and math.isfinite(ts_s)):
        raise InputError(f"ts_s must be a positive time, got {ts_s!r}")
    if not (isinstance(n_sub, int) and n_sub >= 1):
        raise InputError(f"n_sub must be an integer >= 1, got {n_sub!r}")
    if any(r.ts_s != ts_s or r.n_sub != n_sub for r in reqs):
        raise InputError("all requests of one batch must share ts_s and n_sub")
    log_every = max(1, int(round(LOG_PERIOD_S / ts_s)))
    models, trajs = [], []
    for req in reqs:
        if not isinstance(req.gains, Gains):
            raise InputError(f"gains must be a Gains, got {type(req.gains).__name__}")
        models.append(_unit_model(req.motor, req.overrides))
        trajs.append(_trajectory(req, models[-1].stroke_counts))
    n_lanes = len(reqs)
    n_max = max(t.n_steps for t in trajs)
    cmd = np.empty((n_lanes, 1, n_max))
    for i, t in enumerate(trajs):
        cmd[i, 0, : t.n_steps] = t.command
        cmd[i, 0, t.n_steps:] = t.command[-1]
    params = np.stack([pack_axis(m, n_sub) for m in models])[:, None, :]
    gains = np.array([r.gains.as_tuple() for r in reqs])[:, None, :]
    ext = np.array([m.gravity_torque for m in models]).reshape(n_lanes, 1, 1)
    raw = run_lanes(cmd, [t.n_steps for t in trajs], params, gains, ext_torque=ext,
                    seeds=[int(r.seed) for r in reqs], ts_s=ts_s, n_sub=n_sub,
                    log_every=log_every, trace_every=1, threads=threads)
    results = []
    for i, (req, traj) in enumerate(zip(reqs, trajs, strict=True)):
        tripped = raw.status[i] != 0
        n_run = int(raw.trip_step[i]) + 1 if tripped else traj.n_steps
        n_log = (n_run - 1) // log_every + 1
        pos = raw.trace[i, 0, :n_run, 0].copy()
        command = traj.command[:n_run].copy()
        log_pos = raw.log_pos[i, 0, :n_log].copy()
        log_cmd = traj.command[: n_run : log_every][:n_log].copy()
        y = index_y(log_pos, log_cmd, traj.distance_counts,
                    counts_per_s_to_pulse50(traj.peak_speed))
        overshoot, settling = reversal_metrics(pos, command, traj.reversal_index,
                                               traj.reversal_end, ts_s)
        # A tripped run is cut short: its standstills say nothing of the gains' rest.
        rest = {} if tripped else rest_check(command, pos, ts_s)
        if tripped:
            y = max(y, TRIPPED_Y_FLOOR)
        n_samples = max(raw.n_samples[i, 0], 1.0)
        results.append(AxisResult(
            request=req, status="tripped" if tripped else "ok",
            trip_reason=raw.status_name(i) if tripped else None, y=y,
            max_following_error=float(raw.max_abs_error[i, 0]),
            rms_following_error=float(math.sqrt(raw.sum_sq_error[i, 0] / n_samples)),
            overshoot=overshoot, settling_s=settling, rest_swing=rest.get("rest_swing"),
            not_at_rest=bool(rest.get("not_at_rest", False)),
            t_s=np.arange(n_run, dtype=np.float64) * ts_s, command=command, position=pos,
            following_error=command - pos,
            velocity_command=np.diff(command, prepend=command[0]) / ts_s,
            velocity_actual=np.diff(pos, prepend=pos[0]) / ts_s,
            dac=raw.trace[i, 0, :n_run, 1].copy(), torque=raw.trace[i, 0, :n_run, 3].copy(),
            log_t_s=np.arange(n_log, dtype=np.float64) * (log_every * ts_s), log_command=log_cmd,
            log_position=log_pos,
            log_velocity_command=np.diff(log_cmd, prepend=log_cmd[0]),
            log_velocity_actual=np.diff(log_pos, prepend=log_pos[0]),
        ))
    return results
