"""Whether an axis comes to rest: the following error while the command stands still."""

from __future__ import annotations

import numpy as np
import pytest

from taguchi_tune.control.rest import (
    REST_WINDOW_S,
    feedback_resolution,
    rest_check,
    rest_metrics,
    rest_swing,
)
from taguchi_tune.plant import AxisRequest, simulate
from taguchi_tune.plant.units import LOG_PERIOD_S

TS = 1e-3


def _move(rest_error, dwell_s: float = 0.3, counts: bool = True):
    """A ramp of 500 counts in 0.5 s, then ``dwell_s`` at rest; the feedback trails the ramp
    by 20 counts (the largest following error) and, at rest, differs from the command by
    ``rest_error(t)`` (t from the stop)."""
    t = np.arange(0.0, 0.5 + dwell_s, TS)
    command = np.minimum(t, 0.5) * 1000.0
    lag = np.where(t < 0.5, 20.0 * np.minimum(t / 0.05, 1.0), 0.0)
    at_rest = np.where(t >= 0.5, rest_error(np.maximum(t - 0.5, 0.0)), 0.0)
    feedback = command - lag - at_rest
    return command, np.round(feedback) if counts else feedback


def test_a_sustained_oscillation_at_rest_is_not_at_rest() -> None:
    # 20 Hz, 100 counts peak-to-peak: the second half of the 0.3 s dwell holds 3 periods.
    command, feedback = _move(lambda t: 50.0 * np.sin(2 * np.pi * 20.0 * t))
    out = rest_check(command, feedback, TS)
    assert out["rest_swing"] == pytest.approx(100.0, abs=2.0)
    assert out["not_at_rest"] is True


def test_a_stop_that_dies_out_in_half_the_dwell_is_at_rest() -> None:
    # The same ringing with a 20 ms time constant: gone (below a count) after 150 ms.
    command, feedback = _move(lambda t: 50.0 * np.sin(2 * np.pi * 20.0 * t) * np.exp(-t / 0.02))
    out = rest_check(command, feedback, TS)
    assert out == {"rest_swing": 0.0, "not_at_rest": False}


def test_a_stop_still_creeping_in_is_not_a_swing() -> None:
    # The 20 counts of lag at the stop pulled in slowly and monotonically (a weak integrator
    # under full feed-forward: the LinuxCNC example's Pgain 15, Igain 40, FF1 1, FF2 0.01
    # goes 30 -> 20 um in the dwell's second half, against 42 um while moving): in the second
    # half of a 0.1 s dwell the error still falls by 37 % of the largest, but it does not
    # oscillate.
    def creep(t):
        return 20.0 - 150.0 * t  # counts, from the stop

    command, feedback = _move(creep, dwell_s=0.1, counts=False)
    out = rest_check(command, feedback, TS)
    assert out["rest_swing"] == pytest.approx(7.5, abs=0.2)  # 37 % of the 20 counts
    assert out["not_at_rest"] is False
    # The same creep with a 25 Hz ringing of a third of the lag on it is told.
    command, feedback = _move(lambda t: creep(t) + 3.5 * np.sin(2 * np.pi * 25.0 * t),
                              dwell_s=0.1, counts=False)
    assert rest_check(command, feedback, TS)["not_at_rest"] is True


def test_the_encoders_dither_is_at_rest() -> None:
    # A slow move (largest error 3 counts) whose feedback dithers by 2 counts at rest: 2/3 of
    # the largest error, but within 10 resolution steps.
    t = np.arange(0.0, 0.8, TS)
    command = np.round(np.minimum(t, 0.5) * 10.0)
    feedback = command - np.where(t < 0.5, 3.0, np.where(np.arange(t.size) % 2, 1.0, -1.0))
    out = rest_check(command, feedback, TS)
    assert out["rest_swing"] == 2.0 and out["not_at_rest"] is False
    assert feedback_resolution(feedback) == 1.0


def test_continuous_feedback_is_judged_on_the_fraction_alone() -> None:
    # An external program's feedback in mm with no quantisation: the resolution is the
    # smallest step it takes, 10 of them far below the swing.
    command, feedback = _move(lambda t: 10.0 * np.sin(2 * np.pi * 35.0 * t), counts=False)
    command, feedback = command / 1000.0, feedback / 1000.0
    assert rest_check(command, feedback, TS)["not_at_rest"] is True


def test_a_move_without_a_standstill_of_a_tenth_of_a_second_is_not_checked() -> None:
    command, feedback = _move(lambda t: 50.0 * np.sin(2 * np.pi * 20.0 * t),
                              dwell_s=REST_WINDOW_S - 0.01)
    # The standstill before the move is one sample; the one after it is 90 ms.
    assert rest_swing(command, feedback, TS) is None
    assert rest_check(command, feedback, TS) == {}
    assert rest_check([], [], TS) == {}


def test_a_programs_rounding_at_rest_is_a_standstill_and_a_nan_no_check() -> None:
    command, feedback = _move(lambda t: 50.0 * np.sin(2 * np.pi * 20.0 * t), counts=False)
    jitter = command + np.where(np.arange(command.size) % 2, 1e-12, -1e-12)
    exact, rounded = rest_check(command, feedback, TS), rest_check(jitter, feedback, TS)
    assert rounded["not_at_rest"] is exact["not_at_rest"] is True
    assert rounded["rest_swing"] == pytest.approx(exact["rest_swing"], abs=1e-9)
    crawl = command + np.arange(command.size) * 1e-3  # 1 count/s: never at rest
    assert rest_check(crawl, feedback, TS) == {}
    bad = feedback.copy()
    bad[100] = np.nan
    assert rest_check(command, bad, TS) == {}


def test_every_standstill_is_read_the_largest_counts() -> None:
    # Rest before, at the top and at the end; the error rings only in the top dwell.
    t = np.arange(0.0, 2.0, TS)
    command = np.interp(t, [0, 0.3, 0.8, 1.1, 1.6, 2.0], [0, 0, 500, 500, 0, 0])
    ring = np.where((t >= 0.8) & (t < 1.1), 40.0 * np.sin(2 * np.pi * 25.0 * t), 0.0)
    feedback = np.round(command - ring)
    assert rest_swing(command, feedback, TS) == pytest.approx(80.0, abs=2.0)


def test_several_axes_report_each_and_the_machine() -> None:
    ringing = _move(lambda t: 50.0 * np.sin(2 * np.pi * 20.0 * t))
    still = _move(lambda t: 0.0 * t)
    short = _move(lambda t: 0.0 * t, dwell_s=0.05)
    out = rest_metrics({"X": ringing, "Y": still, "Z": short}, TS)
    assert out["X.not_at_rest"] is True and out["Y.not_at_rest"] is False
    assert "Z.rest_swing" not in out  # not checked: no standstill long enough
    assert out["not_at_rest"] is True and out["rest_swing"] == out["X.rest_swing"]
    assert rest_metrics({"X": still}, TS) == {"rest_swing": 0.0, "not_at_rest": False}
    assert rest_metrics({"X": short, "Y": short}, TS) == {}


def test_the_index_misses_the_limit_cycle_the_rest_check_finds() -> None:
    """docs/results.md, "M2's best-known is a limit cycle": on the simulated M2 (CSMG-06) the
    gains KP 101, KI 18, KL 4144, KF 2250 score a better index on the paper's 50 ms log than a
    gain set that holds the axis still (KP 190, KI 0, KL 9647, KF 1396), yet their error swings
    by more than its largest value during the move with the command at rest."""
    from taguchi_tune.control.gains import Gains

    cycle, still = Gains(101, 18, 4144, 2250), Gains(190, 0, 9647, 1396)
    runs = simulate([AxisRequest(motor="CSMG-06", gains=g, feedrate=f, axis="M2", seed=1)
                     for g in (cycle, still) for f in (1350.0, 4000.0, 6800.0)])
    assert LOG_PERIOD_S == pytest.approx(0.05)
    assert runs[0].y < runs[3].y  # the index prefers the limit cycle at 1350
    for r in runs[:3]:
        assert r.not_at_rest and r.rest_swing > r.max_following_error
        # an independent read of the same trace: the last 100 ms of the final dwell
        assert np.ptp(r.following_error[-100:]) > 1000
    for r in runs[3:]:
        assert not r.not_at_rest and r.rest_swing <= 10
        assert np.ptp(r.following_error[-100:]) <= 10
        assert r.metrics()["not_at_rest"] is False
