"""From an experiment's servo-period log to its outcome: y, metrics, traces, status.

The log holds every servo period from when the sampler was enabled: rows before the move's
first sample index (the wait for the queue) and after it (a trip keeps logging briefly). The
move's own rows give y and the metrics (docs/backends.md, "One experiment", step 6); a trip
is reported with the largest following error of the whole log and of the wait before it, so a
trip that fired before the move's first sample still shows the error that caused it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from taguchi_tune.backends.base import ExperimentOutcome
from taguchi_tune.backends.linuxcnc._motion import Motion, axis_metrics
from taguchi_tune.backends.linuxcnc._options import LinuxCNCOptions
from taguchi_tune.backends.linuxcnc._rest import Settled
from taguchi_tune.backends.linuxcnc._wiring import Layout
from taguchi_tune.control.rest import rest_metrics

__all__ = ["Limits", "measure", "settle_metrics", "trip_message"]

#: Each axis's following-error limit and where it comes from ("" for the campaign's [safety]).
Limits = dict[str, tuple[float, str] | None]


def settle_metrics(settled: Settled) -> dict[str, Any]:
    """``settle_s`` (time waited), ``settle_capped`` (the wait ended at ``settle_s`` with an
    axis still moving) and ``settle_moving`` (its last feedback change per poll period)."""
    return {"settle_s": settled.waited_s, "settle_capped": settled.capped,
            "settle_moving": settled.moving}


def trip_message(why: str, limits: Limits, unit: str) -> str:
    """``"axis X: following error 2.1 (limit 2 mm, [JOINT_0]FERROR in mill.ini); output
    disabled"``."""
    axis = why.split(":", 1)[0].removeprefix("axis ").strip()
    given = limits.get(axis)
    if given is None:
        return why
    source = f", {given[1]}" if given[1] else ""
    return f"{why} (limit {given[0]:g} {unit}{source}); output disabled"


def measure(reply: dict[str, Any], logged: NDArray[np.float64], layout: Layout,
            options: LinuxCNCOptions, base: float, n: int, motion: Motion, axes: list[str],
            wall_s: float, limits: Limits, settled: Settled,
            extra: dict[str, Any]) -> ExperimentOutcome:
    """The outcome of one streamed move.

    Parameters
    ----------
    reply, logged
        The agent's reply and the logged rows (sampler columns).
    layout, options
        Stream columns and the backend's options.
    base, n
        The move's sample indices are ``base + 1 ... base + n``.
    motion, axes
        The commanded move and its axes (motion columns).
    wall_s
        Wall time of the streamed run.
    limits
        Following-error limits (for a trip's message).
    settled
        How the wait before the move ended.
    extra
        More metrics (e.g. ``return_distance``).
    """
    ts_s = layout.period_ns * 1e-9
    idx = logged[:, layout.index] if logged.size else np.empty(0)
    run_rows = logged[(idx >= base + 1) & (idx <= base + n)]
    last = np.flatnonzero(run_rows[:, layout.index] == base + n)
    if last.size:  # the streamer holds its last sample: what follows is no underrun
        run_rows = run_rows[:last[0] + 1]
    keep = np.concatenate([[True], np.diff(run_rows[:, layout.index]) != 0]) \
        if run_rows.shape[0] else np.empty(0, dtype=bool)
    rows = run_rows[keep]
    underruns = int(run_rows.shape[0] - rows.shape[0])
    steps = np.diff(rows[:, layout.index]) if rows.shape[0] else np.empty(0)
    gaps = int(np.sum(steps[steps > 1] - 1))  # index jumps: the log lost those periods
    # motion_s is the time the axes really moved (servo periods of the move that ran: all of
    # them, or those up to a trip); the overhead is the rest of the wall time. The wall clock
    # and the servo thread's clock drift apart by a few periods at most, never below zero.
    moved_s = float(run_rows.shape[0]) * ts_s
    metrics: dict[str, Any] = {
        "sampler_overruns": max(int(reply.get("missing", 0)), gaps),
        "stream_underruns": underruns,
        "servo_periods_logged": int(rows.shape[0]),
        "motion_s": moved_s,
        "planned_motion_s": motion.duration_s,
        "wall_s": wall_s,
        "overhead_s": max(0.0, wall_s - moved_s),
        **settle_metrics(settled),
        **extra,
    }
    if layout.period_col is not None and run_rows.size:
        periods = run_rows[:, layout.period_col]
        metrics["late_servo_periods"] = int(np.count_nonzero(periods > 1.5 * layout.period_ns))
        metrics["max_servo_period_s"] = float(periods.max() * 1e-9)
    traces: dict[str, NDArray[np.float64]] = {}
    y_axes: dict[str, float] = {}
    at_rest: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
    for j, axis in enumerate(axes):
        cols = layout.axes[axis]
        cmd, fb = rows[:, cols.command], rows[:, cols.feedback]
        traces[f"{axis}.command"] = cmd
        traces[f"{axis}.feedback"] = fb
        traces[f"{axis}.velocity"] = rows[:, cols.velocity] if cols.velocity is not None \
            else np.diff(fb, prepend=fb[:1]) / ts_s
        if cols.output is not None:
            traces[f"{axis}.output"] = rows[:, cols.output]
        if reply["status"] != "done" or rows.shape[0] != n:
            continue
        sat = rows[:, cols.saturated] if cols.saturated is not None else None
        m = axis_metrics(cmd, fb, ts_s, float(motion.distance[j]), float(motion.peak_speed[j]),
                         options.log_period_s, sat)
        y_axes[axis] = m.pop("y")
        for key, value in m.items():
            metrics[f"{axis}.{key}" if len(axes) > 1 else key] = value
        at_rest[axis] = (cmd, fb)
    if len(axes) > 1 and y_axes:
        for key in ("max_following_error", "rms_following_error", "saturation_count"):
            values = [metrics[f"{a}.{key}"] for a in axes]
            metrics[key] = max(values) if key.startswith("max") else (
                math.sqrt(sum(v * v for v in values) / len(values))
                if key.startswith("rms") else sum(values))
    # Whether each axis comes to rest in the move's dwells (dwell_s of at least 0.1 s).
    metrics |= rest_metrics(at_rest, ts_s)
    status = reply["status"]
    if status == "tripped":
        # The whole log: a trip may have fired before the move's first sample was logged.
        errors = [settled.max_error] + [
            float(np.max(np.abs(logged[:, layout.axes[a].command]
                                - logged[:, layout.axes[a].feedback])))
            for a in axes if logged.size]
        metrics["max_following_error"] = max(errors)
        return ExperimentOutcome(status="tripped", metrics=metrics, traces=traces,
                                 message=trip_message(reply["why"], limits,
                                                      options.position_unit))
    if status != "done":
        return ExperimentOutcome(status="failed", metrics=metrics, traces=traces,
                                 message=f"timed out: {reply['why']}"
                                 if status == "timeout" else reply["why"])
    if metrics["sampler_overruns"] > options.max_lost_samples:
        return ExperimentOutcome(status="failed", metrics=metrics, traces=traces,
                                 message=f"sampler lost {metrics['sampler_overruns']} log "
                                 "rows (overruns)")
    if rows.shape[0] != n:
        return ExperimentOutcome.failed(f"logged {rows.shape[0]} of {n} servo periods",
                                        **metrics)
    message = ""
    if underruns:
        message = f"{underruns} servo periods without a new command (streamer underruns)"
    return ExperimentOutcome(status="done", y=None if len(axes) > 1 else y_axes[axes[0]],
                             y_axes=y_axes if len(axes) > 1 else None, metrics=metrics,
                             traces=traces, message=message)
