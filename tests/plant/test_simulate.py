"""The single-axis front: result objects, traces, custom commands, profiles and seeds."""

from __future__ import annotations

import numpy as np
import pytest

from taguchi_tune.control import from_samples, index_y, stroke_up_down
from taguchi_tune.errors import InputError
from taguchi_tune.plant import AxisRequest, Gains, simulate
from taguchi_tune.plant.units import pulse50_to_counts_per_s

FINAL = Gains(200, 1, 500, 1300)


def test_result_object_traces_and_views() -> None:
    r, = simulate([AxisRequest(gains=FINAL, feedrate=4000)])
    assert r.status == "ok" and r.trip_reason is None
    n = r.t_s.size
    for trace in (r.command, r.position, r.following_error, r.velocity_command,
                  r.velocity_actual, r.dac, r.torque):
        assert trace.shape == (n,) and np.all(np.isfinite(trace))
    np.testing.assert_array_equal(r.following_error, r.command - r.position)
    assert r.max_following_error == pytest.approx(np.max(np.abs(r.following_error)))
    assert r.log_t_s[1] == pytest.approx(0.05)
    np.testing.assert_array_equal(r.log_position, r.position[::50])
    # the paper's y from the 50 ms log, recomputed from the published definition's inputs
    t = stroke_up_down(pulse50_to_counts_per_s(4000), 81920)
    assert r.y == pytest.approx(
        index_y(r.log_position, t.command[::50], t.distance_counts, 4000.0), rel=1e-12)
    assert np.max(np.abs(r.log_velocity_command)) == pytest.approx(4000, rel=1e-9)
    frame = r.to_pandas()
    assert len(frame) == n and "following_error" in frame.columns
    m = r.metrics()
    assert m["axis"] == "M5" and m["status"] == "ok" and m["y"] == r.y
    assert 0 <= r.overshoot < 100 and 0 <= r.settling_s < 0.3


def test_seeds_profiles_and_custom_commands() -> None:
    reqs = [AxisRequest(gains=FINAL, seed=1), AxisRequest(gains=FINAL, seed=1),
            AxisRequest(gains=FINAL, seed=2), AxisRequest(gains=FINAL, profile="scurve")]
    a, b, c, s = simulate(reqs)
    np.testing.assert_array_equal(a.position, b.position)
    assert not np.array_equal(a.position, c.position)
    assert s.t_s.size > a.t_s.size  # the jerk limit lengthens the move
    ramp = np.concatenate([np.zeros(100), np.linspace(0, 20000, 1001), np.full(300, 20000.0)])
    custom, = simulate([AxisRequest(gains=FINAL, trajectory=from_samples(ramp))])
    assert custom.status == "ok" and custom.command.size == ramp.size
    # at rest within the rolling-element friction's holding error (docs/plant-model.md §2)
    assert abs(custom.position[-1] - 20000) < 40


def test_batch_rules() -> None:
    assert simulate([]) == []
    with pytest.raises(InputError, match="share"):
        simulate([AxisRequest(), AxisRequest(n_sub=10)])
    with pytest.raises(InputError, match="Gains"):
        simulate([AxisRequest(gains=(1, 2, 3, 4))])  # type: ignore[arg-type]
