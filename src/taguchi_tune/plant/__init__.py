"""Servo axis models: motor catalogue, drive and load, and the compiled batched kernel.

Public API: :func:`simulate` for single-axis experiments (:class:`AxisRequest` ->
:class:`AxisResult`), :func:`run_lanes` for the multi-axis kernel the Eclipse machine uses,
:class:`AxisModel` / :func:`axis_model` / :func:`pack_axis` for the parameters,
:data:`POSITION_LOOP` for the factors of the simulated controller (the paper's Fig. 5).
"""

from taguchi_tune.control.gains import Gains

# Table 1 lives with the paper's other numbers; the plant's users find it here as before.
from taguchi_tune.paper import TABLE1_GAINS
from taguchi_tune.plant._catalogue import (
    MOTOR_NAMES,
    AxisModel,
    axis_model,
    pack_axis,
)
from taguchi_tune.plant._kernel import STATUS_NAMES
from taguchi_tune.plant._lanes import LaneTraces, run_lanes
from taguchi_tune.plant._simulate import TRIPPED_Y_FLOOR, AxisRequest, AxisResult, simulate
from taguchi_tune.plant.loop import POSITION_LOOP

__all__ = [
    "Gains", "AxisRequest", "AxisResult", "simulate", "AxisModel", "axis_model", "pack_axis",
    "MOTOR_NAMES", "TABLE1_GAINS", "STATUS_NAMES", "LaneTraces", "run_lanes", "TRIPPED_Y_FLOOR",
    "DEFAULT_AXIS", "POSITION_LOOP",
]

#: The paper's representative axis of each motor class (Design of Experiment I).
DEFAULT_AXIS = {"CSMG-06": "M2", "CSMG-04": "M5", "CSMG-02": "M7"}
