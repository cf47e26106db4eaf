"""The commanded motion and the metrics of the log (no HAL needed)."""

from __future__ import annotations

import numpy as np
import pytest

from taguchi_tune.backends.linuxcnc._motion import axis_metrics, plan_motion
from taguchi_tune.errors import InputError


def test_stroke_out_and_back_at_the_feedrate() -> None:
    m = plan_motion(3000.0, [[0.0], [10.0]], 1e-3, 1000.0, 5e4, "trapezoid", 0.1)
    cmd = m.commands[:, 0]
    assert cmd[0] == 0.0 and cmd[-1] == pytest.approx(0.0, abs=1e-12)
    assert cmd.max() == pytest.approx(10.0)
    assert m.distance[0] == pytest.approx(20.0)  # the paper's L: up and down
    assert m.peak_speed[0] == pytest.approx(50.0)  # 3000 mm/min
    assert m.duration_s == pytest.approx(m.commands.shape[0] * 1e-3)


def test_machine_path_is_tangential_feedrate_on_a_line() -> None:
    m = plan_motion(600.0, [[0.0, 0.0], [3.0, 4.0]], 1e-3, 500.0, 5e4, "scurve", 0.0)
    speed = np.hypot(*np.diff(m.commands, axis=0).T) / 1e-3
    assert speed.max() == pytest.approx(10.0, rel=1e-6)
    assert m.distance == pytest.approx([6.0, 8.0])
    with pytest.raises(InputError, match="does not move axis"):
        plan_motion(600.0, [[0.0, 0.0], [3.0, 0.0]], 1e-3, 500.0, 5e4, "trapezoid", 0.0)


def test_metrics_of_perfect_and_lagging_tracking() -> None:
    m = plan_motion(3000.0, [[0.0], [10.0]], 1e-3, 1000.0, 5e4, "trapezoid", 0.1)
    cmd = m.commands[:, 0]
    perfect = axis_metrics(cmd, cmd.copy(), 1e-3, m.distance[0], m.peak_speed[0], 0.05)
    assert perfect["y"] == 0.0 and perfect["max_following_error"] == 0.0
    lag = np.concatenate([np.zeros(20), cmd[:-20]])  # 20 ms behind at 50 mm/s: 1 mm
    late = axis_metrics(cmd, lag, 1e-3, m.distance[0], m.peak_speed[0], 0.05,
                        saturated=np.r_[np.ones(7), np.zeros(cmd.size - 7)])
    assert late["max_following_error"] == pytest.approx(1.0, rel=1e-6)
    assert late["saturation_count"] == 7
    assert 0 < late["y"] < 1
