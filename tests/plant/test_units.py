"""The plant's encoder units: the paper's pulse/50 ms against counts/s, rpm and SI."""

from __future__ import annotations

import math

import pytest

from taguchi_tune.plant.units import (
    counts_per_s_to_pulse50,
    counts_per_s_to_rpm,
    counts_to_m,
    counts_to_rad,
    m_per_min_to_counts_per_s,
    pulse50_to_counts_per_s,
)


def test_units_pulse_per_50ms() -> None:
    # 1350 pulses every 50 ms are 27000 pulses a second; 6800 / 50 ms on 8192 counts a
    # revolution is 136000 / 8192 * 60 = 996.09 rpm.
    assert pulse50_to_counts_per_s(1350) == pytest.approx(27000)
    assert counts_per_s_to_pulse50(136000) == pytest.approx(6800)
    assert counts_per_s_to_rpm(pulse50_to_counts_per_s(6800)) == pytest.approx(996.09, abs=0.01)


def test_units_si() -> None:
    # A quarter revolution of the 8192-count encoder; one revolution on a 10 mm lead.
    assert counts_to_rad(2048) == pytest.approx(math.pi / 2)
    assert counts_to_m(8192, 0.010) == pytest.approx(0.010)
    # 0.6 m/min on a 10 mm lead: 1 rev/s, 8192 counts/s.
    assert m_per_min_to_counts_per_s(0.6, 0.010) == pytest.approx(8192)
