"""The assembled machine: coupling changes y, trips stop all axes, determinism, unit variation."""

import dataclasses

import numpy as np
import pytest

from taguchi_tune.control import Gains
from taguchi_tune.errors import InputError
from taguchi_tune.plant.eclipse import (
    ACTUATED_AXES,
    MachineModel,
    MachineRequest,
    Pose,
    path_from_poses,
    simulate_machine,
    table1_gains,
)

# A short move with a 20-degree tilt keeps the tests quick (about 2 s of machine time).
SHORT = path_from_poses(
    [Pose(-50, 0, 400), Pose(-45, 4, 405, 20), Pose(-35, -4, 405, 20)], 1.2
)


def _request(**changes):
    base = MachineRequest(table1_gains(), 1.2, path=SHORT, seed=3)
    return dataclasses.replace(base, **changes)


# Gains that track tightly, of the size Design of Experiment I finds (the paper's Table 4 for
# group II), below the KP limit the drive train's resonance sets (docs/plant-model.md §5).
TIGHT = {a: Gains(kp=150, ki=1, kl=500, kf=1300) for a in ACTUATED_AXES[:3]}
TIGHT |= {a: Gains(kp=190, ki=3, kl=1000, kf=1200) for a in ACTUATED_AXES[3:6]}
TIGHT |= {a: Gains(kp=100, ki=1, kl=500, kf=1200) for a in ACTUATED_AXES[6:]}


@pytest.fixture(scope="module")
def connected_and_not():
    return simulate_machine([_request(), _request(connected=False),
                             _request(gains=TIGHT), _request(gains=TIGHT, connected=False)])


def test_connected_axes_load_each_other(connected_and_not):
    on, off, tight_on, tight_off = connected_and_not
    assert on.ok and off.ok and tight_on.ok and tight_off.ok
    # Platform inertia, weight and internal forces change every axis's tracking (with the same
    # noise seed, so the difference is the coupling) ...
    assert all(on.y[a] != off.y[a] for a in ACTUATED_AXES)
    assert set(on.status.values()) == {"ok"}
    # ... modestly with the lag-dominated Table 1 gains (the drives commissioned for the heavy
    # end of their inertia range run a stiffer speed loop connected: docs/eclipse-model.md §4),
    # strongly once the gains track tightly (the reason the paper fine-tunes on the assembled
    # machine).
    assert max(abs(on.y[a] / off.y[a] - 1) for a in ACTUATED_AXES) < 0.5
    # With tight gains the carriages sit on their rolling-element friction floor, which the
    # platform's added inertia filters (and its weight and internal forces add to): the change
    # goes both ways, and is large.
    ratio = [tight_on.y[a] / tight_off.y[a] for a in ("M4", "M5", "M6")]
    assert max(abs(np.log(r)) for r in ratio) > 0.15


@pytest.mark.parametrize("feed", [0.6, 1.2, 2.4])
def test_design_of_experiment_one_gains_run_on_the_assembled_machine(feed):
    # The paper's Fig. 12: the gains tuned with the rod disconnected run on the connected
    # machine, somewhat worse, not tripping (they did trip with an under-tuned speed loop).
    on, off = simulate_machine([MachineRequest(TIGHT, feed, seed=1),
                                MachineRequest(TIGHT, feed, seed=1, connected=False)])
    assert on.ok and off.ok
    ratio = np.array([on.y[a] / off.y[a] for a in ACTUATED_AXES])
    assert np.all(ratio < 4.0) and np.max(np.abs(np.log(ratio[3:6]))) > 0.15
    assert on.max_contour_error_mm < 3.0 * off.max_contour_error_mm


def test_outputs_are_complete_and_finite(connected_and_not):
    on = connected_and_not[0]
    n = on.time_s.size
    assert on.command_counts.shape == (8, n) and on.actual_counts.shape == (8, n)
    assert np.all(np.isfinite(on.actual_counts))
    assert np.all(np.isfinite(on.contour_error_mm)) and np.all(on.contour_error_mm >= 0)
    assert 0 < on.max_contour_error_mm < 5.0
    for a in ACTUATED_AXES:
        assert on.y[a] > 0
        assert on.max_following_error[a] >= on.rms_following_error[a] > 0
    rows = on.summary()
    assert [r["axis"] for r in rows] == list(ACTUATED_AXES)
    frame = on.to_pandas()
    assert {"time_s", "M1_command", "M8_error", "contour_error_mm"} <= set(frame.columns)
    assert len(frame) == n


def test_same_seed_same_result(connected_and_not):
    again = simulate_machine([_request()])[0]
    np.testing.assert_array_equal(again.actual_counts, connected_and_not[0].actual_counts)


def test_results_and_contour_errors_are_the_same_for_any_thread_count():
    # The contour error's forward kinematics is split over the threads; every point is
    # computed on its own (fixed Gauss-Newton steps), so the split cannot change a bit.
    requests = [_request(), _request(gains=TIGHT), _request(gains=TIGHT, seed=4)]
    one, two, three = (simulate_machine(requests, threads=n) for n in (1, 2, 3))
    for a, b, c in zip(one, two, three, strict=True):
        assert a.contour_error_mm.size > 10
        np.testing.assert_array_equal(a.contour_error_mm, b.contour_error_mm)
        np.testing.assert_array_equal(a.contour_error_mm, c.contour_error_mm)
        np.testing.assert_array_equal(a.actual_counts, c.actual_counts)
        assert a.y == b.y == c.y


def test_kept_path_inputs_give_every_call_its_own_model_and_paths():
    # The path inputs of recent table lists are kept between calls (_machine._path_tables):
    # a call on another machine, on other paths or in another order must not get them.
    from taguchi_tune.plant.eclipse import _machine

    other = MachineModel(unit_seed=7)
    longer = path_from_poses([Pose(-50, 0, 400), Pose(-40, 6, 410, 25), Pose(-30, -6, 405, 10)],
                             1.2)
    calls = [([_request()], None), ([_request()], other), ([_request(path=longer)], None),
             ([_request(path=longer), _request()], None), ([_request(connected=False)], None)]
    kept = [simulate_machine(reqs, model) for reqs, model in calls]
    for (reqs, model), first in zip(calls, kept, strict=True):
        _machine._TABLES.clear()
        fresh = simulate_machine(reqs, model)
        for a, b in zip(first, fresh, strict=True):
            np.testing.assert_array_equal(a.actual_counts, b.actual_counts)
            np.testing.assert_array_equal(a.contour_error_mm, b.contour_error_mm)
            assert a.y == b.y
    # ... and the machines differ (unit variation), so the kept inputs were not shared.
    assert kept[0][0].y != kept[1][0].y


def test_one_tripped_axis_trips_the_machine():
    wild = dict(table1_gains())
    wild["M5"] = Gains(kp=60000, ki=0, kl=0, kf=0)
    result = simulate_machine([_request(gains=wild)])[0]
    assert not result.ok
    assert set(result.status.values()) == {"tripped"}
    assert result.trip_reason in ("following_error", "overspeed", "overload", "non_finite",
                                  "vibration")
    assert result.trip_axis is not None
    assert result.time_s.size < SHORT.time_s.size // 50 + 1
    assert all(np.isfinite(v) and v >= 1.0 for v in result.y.values())


def test_identical_motors_differ_unit_to_unit():
    models = MachineModel().axis_models()
    m4, m5, m6 = models[3:6]
    assert m4.motor == m5.motor == m6.motor == "CSMG-04"
    assert len({m4.j_load, m5.j_load, m6.j_load}) == 3
    for a, b in ((m4, m5), (m5, m6)):
        assert abs(a.j_motor / b.j_motor - 1) < 0.2
    # Fixed per machine: the same seed gives the same units, another seed other ones.
    assert MachineModel().axis_models() == models
    assert MachineModel(unit_seed=1).axis_models()[4] != m5


def test_request_needs_all_eight_axes():
    gains = dict(table1_gains())
    del gains["M8"]
    with pytest.raises(InputError, match="M8"):
        MachineRequest(gains, 1.2)
    with pytest.raises(InputError):
        MachineRequest(table1_gains(), -1.0)


def test_table1_gains_per_group():
    g = table1_gains()
    assert g["M2"].as_tuple()[:4] == (50, 3, 1000, 100)
    assert g["M5"].as_tuple()[:4] == (80, 4, 800, 100)
    assert g["M7"].as_tuple()[:4] == (60, 2, 1000, 3)


def test_one_unit_runs_alone_on_the_axis_simulator():
    # Fixed rod disconnected (Design of Experiment I): each unit with its own variation runs
    # on the single-axis simulator; identical CSMG-04 units then track differently.
    from taguchi_tune.plant import AxisRequest, simulate

    model = MachineModel()
    gains = table1_gains()["M5"]
    requests = [AxisRequest(motor="CSMG-04", gains=gains, feedrate=6800, axis=a, seed=1,
                            overrides=model.unit_overrides(a)) for a in ("M4", "M5", "M6")]
    ys = [r.y for r in simulate(requests)]
    assert len(set(ys)) == 3
    assert max(ys) / min(ys) < 1.5  # slightly different, not different machines
    with pytest.raises(InputError):
        model.unit_overrides("M9")


def test_csv_path_through_the_cli(tmp_path, capsys):
    import argparse
    import json

    from taguchi_tune.cli._simulate_machine import simulate_cli

    f = tmp_path / "p.csv"
    f.write_text("x,y,z,tilt\n-50,0,400,0\n-45,4,405,20\n")
    args = argparse.Namespace(gains_file=None, feedrate=[1.2], json=True, csv=None, plot=None,
                              path_file=str(f))
    assert simulate_cli(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert len(doc["results"]) == 8


def test_drives_are_commissioned_for_the_inertia_they_drive_connected():
    # The speed loop's crossover Kpv / J_total is the unit's own (60 Hz) at the commissioning
    # posture (the heavy end, 90th percentile, of the platform's share along the path): the
    # gains grow with that share, the rest of the unit is unchanged.
    model = MachineModel()
    own, assembled = model.axis_models(), model.connected_axis_models()
    share = np.percentile(model.loads(model.commissioning_feedrate).added_inertia,
                          model.commissioning_percentile, axis=1)
    for unit, drive, extra in zip(own, assembled, share, strict=True):
        assert extra > 0 and drive.kp_speed > unit.kp_speed
        crossover = drive.kp_speed / (drive.j_motor + drive.j_load + extra)
        assert crossover == pytest.approx(unit.kp_speed / (unit.j_motor + unit.j_load))
        assert drive.ki_speed / drive.kp_speed == pytest.approx(unit.ki_speed / unit.kp_speed)
        assert dataclasses.replace(drive, kp_speed=unit.kp_speed, ki_speed=unit.ki_speed) == unit


def test_index_y_of_all_axes_at_once_is_index_y_bit_for_bit():
    from taguchi_tune.control import index_y
    from taguchi_tune.plant.eclipse._machine import _index_y_axes

    rng = np.random.default_rng(11)
    for n in (1, 2, 7, 8, 9, 130, 1001):
        command = np.cumsum(rng.normal(0, 400, (n, 8)), axis=0).T  # (8, n), Fortran order
        actual = command + rng.normal(0, 30, (8, n))
        scales = [(float(rng.uniform(1, 1e6)), float(rng.uniform(1, 900))) for _ in range(8)]
        expected = [index_y(actual[i], command[i], *scales[i]) for i in range(8)]
        assert _index_y_axes(actual, command, scales) == expected
