"""Unstable or violent gains trip the axis like a real drive: no NaN, no exception."""

from __future__ import annotations

import math

import numpy as np
import pytest

from taguchi_tune.plant import AxisRequest, Gains, simulate


@pytest.mark.parametrize("gains", [
    Gains(1e6, 1.0, 500.0, 1300.0),
    Gains(-50.0, 1.0, 500.0, 100.0),
    Gains(1e6, 1e6, 1e9, -1e6, 1e6),
])
def test_absurd_gains_trip_with_partial_data(gains: Gains) -> None:
    results = simulate([AxisRequest(gains=gains, feedrate=f) for f in (1350, 6800)])
    for r in results:
        assert r.status == "tripped"
        assert r.trip_reason in ("following_error", "overspeed", "overload", "non_finite",
                                 "vibration")
        assert math.isfinite(r.y) and r.y >= 1.0
        assert math.isfinite(r.max_following_error)
        assert 0 < r.position.size < 5000
        assert np.all(np.isfinite(r.position)) and np.all(np.isfinite(r.log_position))
        assert r.position.size == r.command.size == r.t_s.size


def test_following_error_limit_is_configurable() -> None:
    gains = Gains(40.0, 1.0, 500.0, 100.0)  # ~5000 counts of lag at 6800
    ok, = simulate([AxisRequest(gains=gains, feedrate=6800)])
    assert ok.status == "ok" and ok.max_following_error > 3000
    tight, = simulate([AxisRequest(gains=gains, feedrate=6800, overrides={"fe_limit": 1000})])
    assert tight.status == "tripped" and tight.trip_reason == "following_error"
    assert 1000 < tight.max_following_error < 1100


def test_a_trip_does_not_disturb_other_lanes() -> None:
    good = AxisRequest(gains=Gains(80, 4, 800, 100), feedrate=4000)
    bad = AxisRequest(gains=Gains(-50, 1, 500, 100), feedrate=4000)
    alone, = simulate([good])
    mixed = simulate([bad, good, bad])
    assert mixed[1].status == "ok"
    assert mixed[1].y == alone.y
    np.testing.assert_array_equal(mixed[1].position, alone.position)
