"""Experiment backends: one small interface, several ways to run an experiment (docs/design.md 4).

See ``docs/backends.md`` for the contract, the external-program protocol and the run-sheet flow.
The simulator backend lives in :mod:`taguchi_tune.backends.simulator` (imported on demand: it
pulls in the compiled plant).
"""

from taguchi_tune.backends.analytic import AnalyticBackend, AnalyticModel
from taguchi_tune.backends.base import (
    ExperimentBackend,
    ExperimentOutcome,
    ExperimentRequest,
    Mode,
    OutcomeStatus,
    SingleRunBackend,
    iter_parallel,
)
from taguchi_tune.backends.external import ExternalProgramBackend, parse_reply
from taguchi_tune.backends.manual import (
    ManualBackend,
    MeasurementsNeeded,
    read_measurements,
    write_sheet,
)

__all__ = [
    "AnalyticBackend",
    "AnalyticModel",
    "ExperimentBackend",
    "ExperimentOutcome",
    "ExperimentRequest",
    "ExternalProgramBackend",
    "ManualBackend",
    "MeasurementsNeeded",
    "Mode",
    "OutcomeStatus",
    "SingleRunBackend",
    "iter_parallel",
    "parse_reply",
    "read_measurements",
    "write_sheet",
]
