"""Physical checks of the plant: what bounds the gains on a real axis (docs/plant-model.md §5).

- KP: for every motor class a scan at the tuned KF has one interior optimum, S/N falls beyond
  it up to the trip (the drive train's resonance and the vibration alarm), with no ledge.
- The low-speed floor of the index y: the 1350 pulse/50 ms column of the paper's Table 3 sits
  above the 4000 column for the high-KP rows (runs 7-9), as on the paper's machine.
- The rolling-element friction fluctuation is what sets that floor (ablation).
"""

from __future__ import annotations

import numpy as np
import pytest

from taguchi_tune.control import sn_smaller
from taguchi_tune.plant import MOTOR_NAMES, AxisRequest, Gains, simulate

FEEDS = (1350.0, 4000.0, 6800.0)
KPS = (100, 160, 220, 250, 280, 310, 340, 370, 400, 450, 500, 600)
#: S/N of one run moves by about 0.3 dB with the noise seed; a ledge is a rise beyond that.
LEDGE_DB = 0.5


def _sn(motor: str, gains: list[Gains], overrides: dict[str, float] | None = None):
    reqs = [AxisRequest(motor=motor, gains=g, feedrate=f, overrides=overrides)
            for g in gains for f in FEEDS]
    res = simulate(reqs)
    ys = np.array([r.y for r in res]).reshape(len(gains), 3)
    tripped = np.array([r.status != "ok" for r in res]).reshape(len(gains), 3).any(axis=1)
    return np.array([sn_smaller(row) for row in ys]), tripped, ys


@pytest.mark.parametrize("motor", MOTOR_NAMES)
def test_kp_scan_has_one_interior_optimum_and_no_ledge(motor: str) -> None:
    sn, tripped, _ = _sn(motor, [Gains(kp, 1, 500, 1300) for kp in KPS])
    assert tripped[-1] and not tripped[0]
    first_trip = int(np.argmax(tripped))
    assert np.all(tripped[first_trip:])  # once it trips, higher KP trips too
    ok = sn[:first_trip]
    peak = int(np.argmax(ok))
    assert 0 < peak < first_trip - 1  # interior: KP 160-310 here
    assert 160 <= KPS[peak] <= 340
    assert np.all(np.diff(ok[: peak + 1]) > -LEDGE_DB)  # rising up to the optimum ...
    assert np.all(np.diff(ok[peak:]) < LEDGE_DB)  # ... falling beyond it, no ledge ...
    # ... and by a lot before it trips; on the column (CSMG-06) the friction floor flattens the
    # scan (docs/plant-model.md §3 and §5: 1.6 dB from the optimum to the last KP that runs).
    assert ok[-1] < ok[peak] - (1.0 if motor == "CSMG-06" else 4.0)


def test_low_speed_column_above_middle_for_high_kp_rows() -> None:
    # Table 3 runs 7, 8, 9 (KP 100): the paper's f_L 0.041/0.037/0.049 > f_M 0.024/0.022/0.026.
    rows = [Gains(100, 1, 1500, 200), Gains(100, 3, 500, 300), Gains(100, 5, 1000, 100)]
    _, tripped, ys = _sn("CSMG-04", rows)
    assert not tripped.any()
    assert np.all(ys[:, 0] > ys[:, 1])


def test_rolling_element_friction_sets_the_low_speed_floor() -> None:
    gains = [Gains(100, 3, 500, 300)]  # Table 3 run 8
    _, _, full = _sn("CSMG-04", gains)
    _, _, without = _sn("CSMG-04", gains, {"ball_amp": 0.0})
    assert full[0, 0] > 1.5 * without[0, 0]  # the 1350 column is mostly the floor ...
    assert abs(full[0, 2] / without[0, 2] - 1.0) < 0.2  # ... the 6800 column hardly


def test_vibration_alarm_trips_a_chattering_loop_not_a_healthy_one() -> None:
    sn, tripped, _ = _sn("CSMG-04", [Gains(200, 1, 500, 1300), Gains(600, 1, 500, 1300)])
    assert not tripped[0] and tripped[1]
    wild = [AxisRequest(gains=Gains(600, 1, 500, 1300), feedrate=f) for f in FEEDS]
    res = [r for r in simulate(wild) if r.status != "ok"]
    assert res and all(r.trip_reason in ("vibration", "overload") for r in res)
    off = simulate([AxisRequest(gains=Gains(600, 1, 500, 1300), feedrate=r.request.feedrate,
                                overrides={"vib_level": 0.0}) for r in res])
    # without the alarm the chattering axis runs on for longer
    assert all(o.t_s.size > r.t_s.size for o, r in zip(off, res, strict=True))


def test_stage3_windows_of_table4_peak_inside() -> None:
    # The paper's stage 3 on M5 (Table 4: KP 160/190/220, KF 900/1200/1500): the response
    # graphs peak at the middle levels (Fig. 9), KI and KL matter as much as KF there. The
    # 2 ms torque filter and the 90 Hz resonance put the KP limit there (docs/plant-model.md §2).
    windows = ((160, 190, 220), (1, 3, 5), (500, 1000, 1500), (900, 1200, 1500))
    l9 = ((1, 1, 1, 1), (1, 2, 2, 2), (1, 3, 3, 3), (2, 1, 2, 3), (2, 2, 3, 1), (2, 3, 1, 2),
          (3, 1, 3, 2), (3, 2, 1, 3), (3, 3, 2, 1))
    gains = [Gains(*(float(windows[f][lv - 1]) for f, lv in enumerate(row))) for row in l9]
    sn, tripped, _ = _sn("CSMG-04", gains)
    assert not tripped.any()
    means = [[sn[[i for i, row in enumerate(l9) if row[f] == lv]].mean() for lv in (1, 2, 3)]
             for f in range(4)]
    assert int(np.argmax(means[0])) == 1 and int(np.argmax(means[3])) == 1  # KP 190, KF 1200
    delta = [max(m) - min(m) for m in means]
    assert min(delta[1], delta[2]) > 0.5 * delta[3]  # KI, KL as strong as KF (about)
