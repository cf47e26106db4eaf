"""Motor classes: datasheet figures, the gain-scaling derivation, overrides and bad values."""

from __future__ import annotations

import math

import pytest

from taguchi_tune.errors import InputError
from taguchi_tune.plant import MOTOR_NAMES, TABLE1_GAINS, AxisRequest, Gains, axis_model, simulate


def test_datasheet_figures_of_the_comparable_motors() -> None:
    # Yaskawa SGMAH-04A and SGMAH-02A catalogue figures (rated / peak torque, rotor inertia).
    m4 = axis_model("CSMG-04")
    assert (m4.torque_rated, m4.torque_peak, m4.j_motor) == (1.27, 3.82, 0.173e-4)
    m2 = axis_model("CSMG-02")
    assert (m2.torque_rated, m2.torque_peak, m2.j_motor) == (0.637, 1.91, 0.106e-4)
    m6 = axis_model("CSMG-06")
    assert m6.torque_rated == pytest.approx(600.0 / (3000 * 2 * math.pi / 60), rel=1e-3)
    assert MOTOR_NAMES == ("CSMG-06", "CSMG-04", "CSMG-02")


@pytest.mark.parametrize("motor", MOTOR_NAMES)
def test_gain_scaling_makes_the_papers_gains_physical(motor: str) -> None:
    m = axis_model(motor)
    # 10 V <-> 5000 rpm at 8192 counts/rev is 682.7 counts/ms; with shift 5, full velocity
    # feed-forward is KF = 32 * 32767 / 682.7 = 1536 (docs/design.md §3.1), so the paper's final
    # KF = 1300 is 85 % feed-forward.
    assert m.counts_per_ms_full_scale == pytest.approx(5000 / 60 * 8192 / 1000)
    assert m.full_feedforward_kf == pytest.approx(1536, abs=1)
    # Position-loop gain of KP: KP / 2**shift DAC words per count, times counts/s per word.
    kv = lambda kp: kp / 2**m.shift * m.counts_per_ms_full_scale * 1000 / m.dac_max  # noqa: E731
    assert 25 < kv(50) < 40 and 120 < kv(200) < 150
    assert 50 <= m.resonance_hz <= 150


def test_overrides_replace_and_validate() -> None:
    m = axis_model("CSMG-04").with_overrides(j_load=2e-4, fc_pos=0.3)
    assert m.j_load == 2e-4 and m.fc_pos == 0.3 and m.motor == "CSMG-04"
    with pytest.raises(InputError, match="unknown axis parameter 'jload'"):
        axis_model("CSMG-04").with_overrides(jload=1.0)
    with pytest.raises(InputError, match="j_load"):
        axis_model("CSMG-04").with_overrides(j_load=-1e-4)
    with pytest.raises(InputError, match="j_motor"):
        axis_model("CSMG-04").with_overrides(j_motor=0.0)


def test_bad_requests_are_input_errors() -> None:
    with pytest.raises(InputError, match="unknown motor 'CSMG-99'"):
        simulate([AxisRequest(motor="CSMG-99")])
    with pytest.raises(InputError, match="ts_s"):
        simulate([AxisRequest(ts_s=0.0)])
    with pytest.raises(InputError, match="j_load"):
        simulate([AxisRequest(overrides={"j_load": -1.0})])
    with pytest.raises(InputError, match="KL"):
        Gains(1, 1, -5, 1)
    with pytest.raises(InputError, match="profile"):
        simulate([AxisRequest(profile="sine")])


def test_table1_gains_are_the_papers() -> None:
    assert TABLE1_GAINS == {"CSMG-06": (50, 3, 1000, 100), "CSMG-04": (80, 4, 800, 100),
                            "CSMG-02": (60, 2, 1000, 3)}
