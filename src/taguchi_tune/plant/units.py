"""The plant's encoder units: the paper's pulse/50 ms, counts/s and SI (docs/plant-model.md).

The paper (Lee & Kim 2000, §4) gives feedrates in encoder pulses per 50 ms, the logging period
of the Samsung MMC controller, on a 2048-line encoder read in quadrature; the simulator works in
counts per control sample and in SI. This module is the one place for those conversions: the
generic layers (:mod:`taguchi_tune.control`, the campaign) speak position units per second, and
only the plant and the simulator's adapter convert from the paper's units
(docs/design.md §1, "Where the paper lives").
"""

from __future__ import annotations

import math

__all__ = [
    "LOG_PERIOD_S", "COUNTS_PER_REV", "pulse50_to_counts_per_s", "counts_per_s_to_pulse50",
    "counts_per_s_to_rad_per_s", "rad_per_s_to_counts_per_s", "counts_to_rad", "rad_to_counts",
    "counts_per_s_to_rpm", "counts_to_m", "m_per_min_to_counts_per_s",
]

#: The paper's logging period: 50 ms.
LOG_PERIOD_S = 0.050
#: 2048-line encoder read in quadrature.
COUNTS_PER_REV = 8192.0


def pulse50_to_counts_per_s(feedrate_pulse50: float) -> float:
    """Feedrate in pulse/50 ms (the paper's 1350 / 4000 / 6800) -> counts/s."""
    return feedrate_pulse50 / LOG_PERIOD_S


def counts_per_s_to_pulse50(counts_per_s: float) -> float:
    """Counts/s -> pulse/50 ms."""
    return counts_per_s * LOG_PERIOD_S


def counts_to_rad(counts: float, counts_per_rev: float = COUNTS_PER_REV) -> float:
    """Encoder counts -> motor radians."""
    return counts * 2.0 * math.pi / counts_per_rev


def rad_to_counts(rad: float, counts_per_rev: float = COUNTS_PER_REV) -> float:
    """Motor radians -> encoder counts."""
    return rad * counts_per_rev / (2.0 * math.pi)


def counts_per_s_to_rad_per_s(counts_per_s: float, counts_per_rev: float = COUNTS_PER_REV) -> float:
    """Counts/s -> motor rad/s."""
    return counts_to_rad(counts_per_s, counts_per_rev)


def rad_per_s_to_counts_per_s(rad_per_s: float, counts_per_rev: float = COUNTS_PER_REV) -> float:
    """Motor rad/s -> counts/s."""
    return rad_to_counts(rad_per_s, counts_per_rev)


def counts_per_s_to_rpm(counts_per_s: float, counts_per_rev: float = COUNTS_PER_REV) -> float:
    """Counts/s -> motor rpm."""
    return counts_per_s / counts_per_rev * 60.0


def counts_to_m(counts: float, lead_m: float, counts_per_rev: float = COUNTS_PER_REV) -> float:
    """Counts -> metres of travel on a drive with ``lead_m`` metres per motor revolution."""
    return counts / counts_per_rev * lead_m


def m_per_min_to_counts_per_s(
    feed_m_per_min: float, lead_m: float, counts_per_rev: float = COUNTS_PER_REV
) -> float:
    """Linear feed (m/min) on a drive with ``lead_m`` m per motor revolution -> counts/s."""
    return feed_m_per_min / 60.0 / lead_m * counts_per_rev
