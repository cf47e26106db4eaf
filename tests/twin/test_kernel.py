"""The twin's model and kernel on cases with known answers (docs/twin.md §2-3)."""

from __future__ import annotations

import numpy as np
import pytest

from taguchi_tune.control.metrics import following_error_stats, index_y
from taguchi_tune.control.trajectory import stroke_up_down
from taguchi_tune.errors import InputError
from taguchi_tune.twin.laws import Law
from taguchi_tune.twin.model import TwinModel
from taguchi_tune.twin.simulate import Stroke, run_lanes

PID = Law("linuxcnc_pid", {"error_previous_target": 0.0})


def stroke(feedrate_per_min: float = 3000.0, accel: float = 500.0) -> Stroke:
    traj = stroke_up_down(feedrate_per_min / 60.0, 10.0, accel_counts_s2=accel,
                          dwell_s=0.1)
    return Stroke({"feedrate": feedrate_per_min}, traj.command, 0.0, 1e-3, 50)


def test_type_one_loop_ramp_error_is_v_over_kv() -> None:
    # Velocity drive without lag: f[k+1] = f[k] + T K P e[k], so at constant speed v the
    # following error settles at v / (K P) (the velocity-error constant of a type-1 loop).
    s = stroke(3000.0, accel=5000.0)  # 50 mm/s for 0.19 s: 7.5 loop time constants
    model = TwinModel(gain=2.0)
    res = run_lanes(PID, [{"Pgain": 20.0}], model, [s], [0], align=0, traces=True)
    assert res.feedback is not None
    e = s.command - res.feedback[0]
    cruise = np.abs(np.diff(s.command) / 1e-3 - 50.0) < 1e-9
    up = np.flatnonzero(cruise[: s.command.size // 2])  # the up move's cruise
    assert up.size > 150
    assert e[up[-1]] == pytest.approx(50.0 / (2.0 * 20.0), rel=1e-3)


def test_metrics_are_the_campaign_metrics() -> None:
    s = stroke()
    res = run_lanes(PID, [{"Pgain": 15.0, "FF1": 0.8}], TwinModel(tau1=0.01, deadband=0.1),
                    [s], [0], align=1, traces=True)
    assert res.feedback is not None
    fb = res.feedback[0]
    mx, rms = following_error_stats(s.command - fb)
    assert res.max_following_error[0] == pytest.approx(mx, rel=1e-12)
    assert res.rms_following_error[0] == pytest.approx(rms, rel=1e-12)
    y = index_y(fb[::50], s.command[::50], s.distance, s.peak_per_log)
    assert res.y[0] == pytest.approx(y, rel=1e-9)


def test_quantisation_trip_and_friction() -> None:
    s = stroke()
    res = run_lanes(PID, [{"Pgain": 20.0}], TwinModel(quantum=0.01), [s], [0], align=0,
                    traces=True)
    assert res.feedback is not None
    q = res.feedback[0] / 0.01
    assert np.allclose(q, np.round(q), atol=1e-6)
    tripped = run_lanes(PID, [{"Pgain": 1.0}], TwinModel(), [s], [0], align=0, fe_limit=0.5)
    assert tripped.tripped[0] and tripped.n_run[0] < s.command.size
    assert tripped.max_following_error[0] > 0.5
    # Torque mode: an output whose acceleration is below the Coulomb level never moves.
    still = run_lanes(Law("pidf", {"Kp": 0.0, "Kff": 0.0}), [{}],
                      TwinModel(mode="torque", gain=1.0, offset=5.0, coulomb=10.0), [s], [0],
                      align=0, traces=True)
    assert still.feedback is not None and np.all(still.feedback[0] == 0.0)
    moves = run_lanes(Law("pidf", {"Kp": 0.0}), [{}],
                      TwinModel(mode="torque", gain=1.0, offset=20.0, coulomb=10.0), [s], [0],
                      align=0, traces=True)
    assert moves.feedback is not None
    t = (s.command.size - 1) * 1e-3
    # Constant net acceleration 10: x = a t^2 / 2 at the end (sub-step integration error).
    assert moves.feedback[0][-1] == pytest.approx(10.0 * t * t / 2, rel=0.01)


def test_speed_pi_and_resonance_track() -> None:
    s = stroke()
    pi = TwinModel(mode="speed_pi", gain=1.0, kpv=300.0, kiv=2e4, tau1=0.001, coulomb=50.0,
                   viscous=1.0, res_hz=80.0, res_zeta=0.2)
    res = run_lanes(PID, [{"Pgain": 30.0, "FF1": 1.0}], pi, [s], [0], align=0, n_sub=8)
    assert not res.tripped[0] and res.max_following_error[0] < 1.0


def test_bounds_are_physical() -> None:
    with pytest.raises(InputError, match="tau1"):
        TwinModel(tau1=-0.001)
    with pytest.raises(InputError, match="delay"):
        TwinModel(delay=1.5)
    with pytest.raises(InputError, match="unknown twin mode"):
        TwinModel(mode="hydraulic")
    with pytest.raises(InputError, match="unknown twin parameter"):
        TwinModel().with_values({"inertia": 1.0})


def test_lanes_give_the_same_results_on_any_number_of_threads() -> None:
    # Independent lanes: a lane's result is the same whichever thread ran it and whatever
    # shared its call, including lanes that trip and lanes of different lengths.
    strokes = [stroke(1000.0), stroke(3000.0), stroke(6000.0, accel=2000.0)]
    rng = np.random.default_rng(4)
    lanes = [{"Pgain": float(rng.uniform(0.5, 60.0)), "Igain": float(rng.uniform(0, 50)),
              "FF1": float(rng.uniform(0, 1.2))} for _ in range(120)]
    tabs = [i % 3 for i in range(120)]
    model = TwinModel(tau1=0.01, deadband=0.05, quantum=0.001)
    from taguchi_tune.twin.simulate import LANES_PER_THREAD

    assert len(lanes) >= 3 * LANES_PER_THREAD  # three threads really run
    runs = [run_lanes(PID, lanes, model, strokes, tabs, align=0, fe_limit=2.0, traces=True,
                      threads=t) for t in (1, 2, 3)]
    assert runs[0].tripped.any() and not runs[0].tripped.all()
    for other in runs[1:]:
        for name in ("max_following_error", "rms_following_error", "y", "tripped", "n_run",
                     "feedback", "output"):
            assert np.array_equal(getattr(runs[0], name), getattr(other, name),
                                  equal_nan=True), name
    alone = run_lanes(PID, lanes[7:8], model, strokes, tabs[7:8], align=0, fe_limit=2.0,
                      threads=1)
    assert alone.y[0] == runs[1].y[7]
