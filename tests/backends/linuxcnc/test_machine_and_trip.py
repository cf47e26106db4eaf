"""Three-axis machine runs and the following-error trip, on real HAL (own mode)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hal_helpers import backend, request

MACHINE_AXES = {"X": {"pid": "pid.x", "stroke": 6.0}, "Y": {"pid": "pid.y", "stroke": 3.0},
                "Z": {"pid": "pid.z", "stroke": 2.0}}


def test_three_axis_machine_run_moves_all_axes_together(tmp_path: Path) -> None:
    b = backend(tmp_path, hal_files=["machine.hal"], axes=MACHINE_AXES, dwell_s=0.1)
    try:
        r = request("m", 3000.0, axes=("X", "Y", "Z"), mode="machine")
        b.check([r])
        o = b.run_batch([r])[0]
        assert o.status == "done", o.message
        assert o.y_axes is not None and set(o.y_axes) == {"X", "Y", "Z"}
        assert o.y == np.mean(list(o.y_axes.values()))
        cmd = {a: o.traces[f"{a}.command"] for a in "XYZ"}
        # One straight line out and back: every axis moves in the same servo periods, in
        # proportion to its stroke.
        moving = {a: np.flatnonzero(np.diff(c)) for a, c in cmd.items()}
        assert np.array_equal(moving["X"], moving["Y"])
        assert np.array_equal(moving["X"], moving["Z"])
        assert np.allclose(cmd["Y"] * 2.0, cmd["X"])
        # The slower, more heavily loaded Z follows worst (machine.hal: 20 ms lag).
        assert o.metrics["Z.max_following_error"] / 2.0 > o.metrics["X.max_following_error"] / 6.0
        assert o.metrics["max_following_error"] == max(
            o.metrics[f"{a}.max_following_error"] for a in "XYZ")
        # Each axis's rest check, and the machine's: the largest swing, any axis not at rest.
        assert o.metrics["rest_swing"] == max(o.metrics[f"{a}.rest_swing"] for a in "XYZ")
        assert o.metrics["not_at_rest"] is any(o.metrics[f"{a}.not_at_rest"] for a in "XYZ")
    finally:
        b.close()


def test_axis_runs_on_the_machine_move_only_their_axis(tmp_path: Path) -> None:
    b = backend(tmp_path, hal_files=["machine.hal"], axes=MACHINE_AXES)
    try:
        o = b.run_batch([request("y", 3000.0, axes=("Y",))])[0]
        assert o.status == "done", o.message
        assert "X.command" not in o.traces
        assert np.ptp(o.traces["Y.command"]) == 3.0
        x_now = b.session.get(["pid.x.command"])["pid.x.command"]
        assert x_now == 0.0
    finally:
        b.close()


def test_following_error_trip_disables_the_output_then_rearms(tmp_path: Path) -> None:
    b = backend(tmp_path)
    try:
        limit = {"following_error_limit": 1.0}
        bad = request("bad", 6000.0, safety=limit, Pgain=2.0, FF1=0.0)
        good = request("good", 6000.0, safety=limit, Pgain=60.0, FF1=1.0)
        tripped = b.run_batch([bad])[0]
        assert tripped.status == "tripped"
        assert "following-error latch tripped" in tripped.message
        assert tripped.metrics["max_following_error"] > 1.0
        # The latch in HAL disabled the pid (output 0) in the servo period of the trip.
        state = b.session.get(["pid.x.enable", "pid.x.output", "tt-trip-X.out"])
        assert state == {"pid.x.enable": 0, "pid.x.output": 0.0, "tt-trip-X.out": 1}
        # Less than 50 periods after the trip, not the whole stroke.
        planned = tripped.metrics["planned_motion_s"] / b.ts_s
        assert tripped.metrics["servo_periods_logged"] < 0.9 * planned
        # What moved is what was logged; the rest of the wall time is overhead, never negative.
        assert tripped.metrics["motion_s"] == tripped.metrics["servo_periods_logged"] * b.ts_s
        assert 0.0 <= tripped.metrics["overhead_s"] < tripped.metrics["wall_s"]
        stopped = b.session.get(["pid.x.feedback"])["pid.x.feedback"]
        after = b.run_batch([good])[0]
        assert after.status == "done", (after.message, after.metrics)
        # The axis was brought back to where the campaign started it before the next stroke.
        assert after.metrics["return_distance"] == pytest.approx(abs(stopped), abs=0.05)
        assert after.traces["X.command"][0] == 0.0
        assert after.traces["X.command"].max() == 5.0
        assert after.metrics["max_following_error"] < 1.0
        assert b.session.get(["pid.x.enable"])["pid.x.enable"] == 1
    finally:
        b.close()


def test_machine_path_follows_the_axes_table_whatever_the_request_order(
        tmp_path: Path) -> None:
    path = [[0.0, 0.0, 0.0], [4.0, 2.0, 0.0], [4.0, 2.0, -1.0]]
    b = backend(tmp_path, hal_files=["machine.hal"], axes=MACHINE_AXES, path=path)
    try:
        o = b.run_batch([request("p", 3000.0, axes=("Z", "X", "Y"), mode="machine")])[0]
        assert o.status == "done", o.message
        peaks = {a: (o.traces[f"{a}.command"].min(), o.traces[f"{a}.command"].max())
                 for a in "XYZ"}
        assert peaks == {"X": (0.0, 4.0), "Y": (0.0, 2.0), "Z": (-1.0, 0.0)}
    finally:
        b.close()
