"""Index y, following error and reversal metrics, trajectories and gain parsing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from taguchi_tune.control import (
    Gains,
    from_samples,
    index_y,
    parse_gains,
    reversal_metrics,
    sn_smaller,
    stroke_up_down,
)
from taguchi_tune.errors import InputError


def test_index_y_by_hand() -> None:
    # command 0, 100, 200, 200; actual 0, 90, 195, 201; L = 200, max speed 100 per log period.
    # position term: (0 + 10 + 5 + 1) / 200 = 0.08; velocity: |90-100| + |105-100| + |6-0| = 21,
    # / 100 = 0.21; y = (0.08 + 0.21) / 4 = 0.0725.
    y = index_y([0, 90, 195, 201], [0, 100, 200, 200], 200.0, 100.0)
    assert y == pytest.approx(0.0725, abs=1e-15)
    # incremental positions: a constant offset of both does not count
    assert index_y([50, 140, 245, 251], [50, 150, 250, 250], 200.0, 100.0) == y
    with pytest.raises(InputError):
        index_y([0, 1], [0, 1, 2], 1.0, 1.0)


def test_sn_smaller_the_better_matches_the_papers_table3() -> None:
    # Table 3, experiment 8: y = 0.037, 0.022, 0.026 -> 30.79 dB (the printed y are rounded to
    # three decimals, hence the 0.1 dB tolerance)
    assert sn_smaller([0.037, 0.022, 0.026]) == pytest.approx(30.79, abs=0.1)
    assert sn_smaller([0.052, 0.063, 0.078]) == pytest.approx(23.69, abs=0.1)


@pytest.mark.parametrize("profile", ["trapezoid", "scurve"])
def test_stroke_up_down(profile: str) -> None:
    t = stroke_up_down(80000, 50000, profile=profile, accel_counts_s2=2e6, dwell_s=0.1)
    inc = np.diff(t.command)
    assert t.distance_counts == 100000
    assert np.max(t.command) == pytest.approx(50000) and t.command[-1] == pytest.approx(0, abs=1e-6)
    assert t.peak_speed == pytest.approx(80000, rel=1e-9)  # counts/s, as commanded
    assert np.sum(np.abs(inc)) == pytest.approx(100000)
    acc = np.diff(inc) / 1e-6  # counts/s^2
    assert np.max(np.abs(acc)) <= 2e6 * (1 + 1e-9)
    assert t.command[t.reversal_index] == pytest.approx(50000)
    if profile == "scurve":
        jerk = np.diff(acc) / 1e-3
        assert np.max(np.abs(jerk)) <= 1.0e8 * 1.01
    else:
        assert np.max(np.abs(np.diff(acc) / 1e-3)) > 1e8


def test_triangular_profile_and_bad_values() -> None:
    # 1000 counts at 1e6 counts/s^2 peak at sqrt(1000 * 1e6) = 31623 counts/s, below 136000.
    t = stroke_up_down(136000, 1000, accel_counts_s2=1e6)
    assert 31000 < t.peak_speed < 32700
    with pytest.raises(InputError, match="feedrate"):
        stroke_up_down(0, 1000)
    with pytest.raises(InputError, match="profile"):
        stroke_up_down(100, 1000, profile="cubic")
    with pytest.raises(InputError, match="ts_s"):
        stroke_up_down(100, 1000, ts_s=0.0)
    samples = from_samples([0, 10, 30, 30])
    assert samples.distance_counts == 30 and samples.peak_speed == pytest.approx(20 / 1e-3)


def test_reversal_metrics_on_a_known_overshoot() -> None:
    cmd = np.concatenate([np.linspace(0, 100, 11), np.full(20, 100.0)])
    act = cmd.copy()
    act[11:] = 100 + 30 * np.exp(-np.arange(20) / 3.0)
    over, settle = reversal_metrics(act, cmd, 11, 31, 1e-3, band_counts=1.0)
    assert over == pytest.approx(30)
    # 30 e^(-i/3) <= 1 from i = 11 on
    assert settle == pytest.approx(11e-3)
    _, never = reversal_metrics(act + 5, cmd, 11, 31, 1e-3, band_counts=1.0)
    assert math.isinf(never)


def test_parse_gains() -> None:
    assert parse_gains("KP=200,KI=1,KL=500,KF=1300") == Gains(200, 1, 500, 1300)
    assert parse_gains("kp=90", Gains(80, 4, 800, 100)) == Gains(90, 4, 800, 100)
    for bad in ("KP=abc", "KQ=1", "KP", "KP=1,KI=2", ""):
        with pytest.raises(InputError):
            parse_gains(bad)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-1e4, 1e4), min_size=2, max_size=30),
       st.floats(0.1, 10.0), st.floats(1.0, 1e5), st.floats(1.0, 1e4))
def test_index_y_invariants(errors, scale, distance, vmax) -> None:
    cmd = np.cumsum(np.linspace(0.0, 100.0, len(errors)))
    act = cmd + np.asarray(errors)
    y = index_y(act, cmd, distance, vmax)
    assert y >= 0.0
    assert index_y(cmd, cmd, distance, vmax) == 0.0
    # y is dimensionless: scaling counts, L and the speed together leaves it unchanged
    assert index_y(act * scale, cmd * scale, distance * scale, vmax * scale) == pytest.approx(
        y, rel=1e-9, abs=1e-12)
