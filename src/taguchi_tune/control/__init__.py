"""Generic control: a PID filter's gains, command trajectories and tracking metrics (index y).

Positions are in the backend's units (encoder counts for the simulator), speeds in those units
per second; the paper's encoder units and their conversions live in
:mod:`taguchi_tune.plant.units` (docs/design.md §1).
"""

from taguchi_tune.control.gains import Gains, parse_gains
from taguchi_tune.control.metrics import (
    following_error_stats,
    index_y,
    reversal_metrics,
    sn_smaller,
)
from taguchi_tune.control.trajectory import PROFILES, Trajectory, from_samples, stroke_up_down

__all__ = [
    "Gains", "parse_gains", "index_y", "following_error_stats", "reversal_metrics",
    "sn_smaller", "Trajectory", "stroke_up_down", "from_samples", "PROFILES",
]
