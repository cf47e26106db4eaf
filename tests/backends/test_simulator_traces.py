"""The simulator's servo-period log on the machine path (``servo_traces``, docs/twin.md §7).

Logging changes no result: every machine run's per-axis index is the same bit for bit with the
log on and off. The log is the run itself: at every 50 ms log point, the command minus the
feedback is the logged position error, and the metrics count the periods logged. A tripped
run's log ends where the run stopped.
"""

from __future__ import annotations

import numpy as np

from taguchi_tune.backends.base import ExperimentRequest
from taguchi_tune.backends.simulator import EclipseSimulatorBackend
from taguchi_tune.control.rest import rest_check
from taguchi_tune.plant.eclipse import ACTUATED_AXES

GAINS = {"KP": 100.0, "KI": 3.0, "KL": 800.0, "KF": 300.0}
FEEDRATES = (0.6, 1.2, 2.4)


def _requests(kp_of: dict[str, float] | None = None) -> list[ExperimentRequest]:
    gains = {a: dict(GAINS, KP=(kp_of or {}).get(a, 100.0 + 10.0 * i))
             for i, a in enumerate(ACTUATED_AXES)}
    return [ExperimentRequest(key=f"doe2/t/n{j + 1}", axes=tuple(ACTUATED_AXES), gains=gains,
                              noise={"feedrate_m_per_min": f}, mode="machine")
            for j, f in enumerate(FEEDRATES)]


def test_machine_runs_log_every_axis_each_servo_period_without_changing_a_result() -> None:
    plain = list(EclipseSimulatorBackend(seed=5).iter_results(_requests()))
    logged = list(EclipseSimulatorBackend(seed=5, servo_traces=True).iter_results(_requests()))
    lengths = []
    for (_, a), (_, b) in zip(plain, logged, strict=True):
        assert a.status == b.status == "done"
        assert a.y_axes == b.y_axes  # bit for bit
        n = b.metrics["servo_periods_logged"]
        assert np.isclose(b.metrics["motion_s"], n * 1e-3)
        lengths.append(n)
        for axis in ACTUATED_AXES:
            cmd, fb = b.traces[f"{axis}.command"], b.traces[f"{axis}.feedback"]
            assert cmd.size == fb.size == b.traces[f"{axis}.output"].size == n
            err50 = b.traces[f"{axis}.position_error"]
            idx = np.arange(err50.size) * 50
            idx = idx[idx < n]
            np.testing.assert_array_equal((cmd - fb)[idx], err50[:idx.size])
            # The rest check reads each axis's log (docs/campaigns.md, "Coming to rest").
            assert b.metrics[f"{axis}.rest_swing"] == rest_check(cmd, fb, 1e-3)["rest_swing"]
        assert b.metrics["rest_swing"] == max(b.metrics[f"{a}.rest_swing"] for a in ACTUATED_AXES)
        assert b.metrics["not_at_rest"] is False  # these gains hold every axis
        assert not any("rest" in k for k in a.metrics)  # without the log, no check
    # Each feedrate's path has its own length (a faster path is shorter).
    assert lengths[0] > lengths[1] > lengths[2]


def test_a_tripped_machine_run_logs_up_to_the_trip() -> None:
    requests = _requests({"M3": 1500.0})
    (_, out), *_ = EclipseSimulatorBackend(seed=5, servo_traces=True).iter_results(requests)
    assert out.status == "tripped"
    n = out.metrics["servo_periods_logged"]
    full = EclipseSimulatorBackend(seed=5).model.path(FEEDRATES[0]).counts.shape[0]
    assert 0 < n < full
    for axis in ACTUATED_AXES:
        assert np.isfinite(out.traces[f"{axis}.feedback"]).all()
