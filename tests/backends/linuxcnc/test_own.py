"""Own mode on the simulated velocity-mode axis (examples/linuxcnc/axis.hal), real HAL."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hal_helpers import backend, request

from taguchi_tune.backends.linuxcnc._motion import plan_motion
from taguchi_tune.backends.linuxcnc._rtapi import rtapi_running


def test_own_mode_runs_experiments_and_unloads(tmp_path: Path) -> None:
    b = backend(tmp_path, dwell_s=0.1)
    try:
        assert rtapi_running(), "own mode keeps HAL loaded for the campaign"
        slow, fast = request("slow", 1500.0), request("fast", 6000.0)
        b.check([slow, fast])
        outcomes = b.run_batch([slow, fast])
        for o in outcomes:
            assert o.status == "done", o.message
            assert o.y is not None and 0 < o.y < 1
            assert o.metrics["sampler_overruns"] == 0
            assert o.metrics["servo_periods_logged"] == len(o.traces["X.command"])
            assert 0 < o.metrics["rms_following_error"] <= o.metrics["max_following_error"]
        # Faster feed, larger following error: the pid lags a ramp by about v(1 - FF1 g)/Kp.
        assert outcomes[1].metrics["max_following_error"] > outcomes[0].metrics[
            "max_following_error"]
        for o in outcomes:
            # The move's dwells (dwell_s 0.1 s) are read for the rest check: these gains hold
            # the axis still, within a few counts of the encoder where the last one ends.
            fe = o.traces["X.command"] - o.traces["X.feedback"]
            assert o.metrics["not_at_rest"] is False
            assert float(np.ptp(fe[-40:])) <= o.metrics["rest_swing"]
            assert o.metrics["rest_swing"] < 0.25 * o.metrics["max_following_error"]
        # The commanded stroke is there, logged every servo period.
        cmd = outcomes[0].traces["X.command"]
        assert cmd.max() - cmd.min() == pytest.approx(5.0)
        description = b.describe()
        assert description["units"]["feedrate"] == "mm/min"
        assert ["pid instances", "X: pid.x"] in description["details"]
        # describe() names every trace stored, and the servo period the report's time axis uses.
        named = {n.replace("{axis}", "X") for n in description["traces"]}
        assert set(outcomes[0].traces) <= named
        assert description["trace_period_s"] == pytest.approx(b.ts_s)
    finally:
        b.close()
    assert not rtapi_running(), "closing an own-mode backend unloads HAL"
    assert not (tmp_path / "state" / "linuxcnc-journal.json").exists()


def test_parameters_are_set_and_read_back_at_full_precision(tmp_path: Path) -> None:
    awkward = 0.1 + 0.2 + 33.0  # 33.300000000000004: 17 significant digits
    b = backend(tmp_path)
    try:
        o = b.run_batch([request(Pgain=awkward, FF1=1 / 3)])[0]
        assert o.status == "done", o.message
        values = b.session.get(["pid.x.Pgain", "pid.x.FF1"])
        assert values["pid.x.Pgain"] == awkward  # exact, not 33.3 (halcmd getp's 7 digits)
        assert values["pid.x.FF1"] == 1 / 3
        # The stream and the log are binary doubles: the logged command is the planned one bit
        # for bit, and the feedback carries digits that halsampler's 6 decimals would drop.
        planned = plan_motion(6000.0, [[0.0], [5.0]], b.ts_s, 2000.0, 50000.0, "trapezoid",
                              0.05).commands[:, 0]
        cmd = o.traces["X.command"]
        assert np.array_equal(cmd - cmd[0], planned)
        fb = o.traces["X.feedback"]
        assert np.any(np.abs(fb * 1e6 - np.round(fb * 1e6)) > 1e-3)
    finally:
        b.close()


def test_better_gains_give_a_smaller_index(tmp_path: Path) -> None:
    b = backend(tmp_path)
    try:
        weak, good = b.run_batch([request("weak", Pgain=5.0, FF1=0.0),
                                  request("good", Pgain=60.0, FF1=1.0)])
        assert weak.status == good.status == "done"
        assert weak.y is not None and good.y is not None
        assert good.y < weak.y / 3
        assert math.isfinite(weak.metrics["overhead_s"])
    finally:
        b.close()


def test_integral_limit_and_gain_reach_the_pid(tmp_path: Path) -> None:
    b = backend(tmp_path)
    try:
        o = b.run_batch([request(Pgain=30.0, Igain=120.5, maxerrorI=0.0)])[0]
        assert o.status == "done", o.message
        values = b.session.get(["pid.x.Igain", "pid.x.maxerrorI"])
        assert values == {"pid.x.Igain": 120.5, "pid.x.maxerrorI": 0.0}
    finally:
        b.close()


def test_a_velocity_pin_is_logged_every_servo_period(tmp_path: Path) -> None:
    b = backend(tmp_path, axes={"X": {"pid": "pid.x", "stroke": 5.0,
                                      "velocity_pin": "axis.x.in"}})
    try:
        o = b.run_batch([request()])[0]
        assert o.status == "done", o.message
        v, fb = o.traces["X.velocity"], o.traces["X.feedback"]
        # axis.hal's integrator: position[k] = position[k-1] + velocity[k] * period.
        assert np.allclose(np.diff(fb), v[1:] * b.ts_s, rtol=0, atol=1e-12)
        assert np.abs(v).max() > 90.0  # 6000 mm/min = 100 mm/s
    finally:
        b.close()


def test_gains_that_ring_at_rest_are_told_from_the_dwells(tmp_path: Path) -> None:
    """machine.hal's Z (a 20 ms drive lag): at Pgain 200 the axis rings at about 12 Hz long
    after the stop; the rest check (docs/campaigns.md, "Coming to rest") reads it in the
    move's 0.1 s dwells, and not at Pgain 40. A move with shorter dwells is not checked."""
    axes = {"Z": {"pid": "pid.z", "stroke": 2.0}}
    b = backend(tmp_path, hal_files=["machine.hal"], axes=axes, dwell_s=0.1)
    try:
        ringing, still = (request("ring", 3000.0, axes=("Z",), Pgain=200.0),
                          request("still", 3000.0, axes=("Z",), Pgain=40.0))
        out = dict(zip(("ring", "still"), b.run_batch([ringing, still]), strict=True))
        ring = out["ring"]
        assert ring.metrics["not_at_rest"] is True
        assert ring.metrics["rest_swing"] > 0.25 * ring.metrics["max_following_error"]
        # An independent read: the error still changes sign after the stop's first half.
        fe = ring.traces["Z.command"] - ring.traces["Z.feedback"]
        tail = fe[-50:]
        assert np.count_nonzero(np.diff(np.sign(tail - tail.mean()))) >= 1
        assert out["still"].metrics["not_at_rest"] is False
    finally:
        b.close()
    short = backend(tmp_path, state="short", hal_files=["machine.hal"], axes=axes,
                    dwell_s=0.05)
    try:
        (o,) = short.run_batch([request("ring", 3000.0, axes=("Z",), Pgain=200.0)])
        assert o.status == "done" and "rest_swing" not in o.metrics
    finally:
        short.close()
