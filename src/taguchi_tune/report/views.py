"""The frozen records of the report model (what :func:`~taguchi_tune.report.model.load_report_model`
returns): a campaign, its stages, measurements, traces and failures, as the report shows them."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from taguchi_tune.backends.traces import TraceNames
from taguchi_tune.campaign.results import AxisOutcome
from taguchi_tune.campaign.trips import Trip
from taguchi_tune.tuning.base import DecisionRecord

__all__ = [
    "AxisResult",
    "FinalTraces",
    "MeasurementView",
    "Problem",
    "ReportModel",
    "RunRow",
    "StageView",
    "TraceRun",
]


@dataclass(frozen=True)
class TraceRun:
    """The logged signals of one experiment (one noise level) of a measurement.

    Attributes
    ----------
    noise
        The noise-factor level of the experiment, e.g. ``{"feedrate": 4000.0}``.
    status
        The experiment's status (a tripped run keeps its partial traces).
    arrays
        Signal name -> 1-D array, e.g. ``"t"``, ``"M5.position_error"`` (docs/design.md 3.3).
    label
        What the figures call the run instead of its noise level (an identification move:
        ``"m1: step 400 (...)"``); empty: its noise level.
    """

    noise: Mapping[str, float]
    status: str
    arrays: Mapping[str, np.ndarray]
    label: str = ""


@dataclass(frozen=True)
class MeasurementView:
    """One gain set run at every noise level: an initial-gains or a confirmation measurement.

    Attributes
    ----------
    index, name, status
        The stage's position, name and status in the store.
    axes, gains
        The axes measured and their gains.
    noise_name, noise_levels
        The noise factor and its levels (one experiment each).
    y, sn
        Per axis, the index y at each level (``None`` for a run without a result) and the
        smaller-the-better S/N over the levels (``None`` until every level is measured).
    traces
        The traces of the experiments that stored some (empty for backends that log none).
    statuses
        The status of the experiment at each level (``done``, ``failed``, ``pending``, ...).
    trips
        The experiments that tripped or failed, with their noise level and reason (their
        responses are penalised in ``sn``, docs/campaigns.md).
    """

    index: int
    name: str
    status: str
    axes: tuple[str, ...]
    gains: Mapping[str, Mapping[str, float]]
    noise_name: str
    noise_levels: tuple[float, ...]
    y: Mapping[str, tuple[float | None, ...]]
    sn: Mapping[str, float | None]
    traces: tuple[TraceRun, ...]
    statuses: tuple[str, ...] = ()
    trips: tuple[Trip, ...] = ()


@dataclass(frozen=True)
class RunRow:
    """One row of a stage's inner array for one axis (the paper's Table 3).

    ``y`` holds the measured index at each noise level (``None`` when the experiment tripped,
    failed or has not run; ``status`` says which) and ``sn`` the S/N the analysis used, with
    the penalty for missing values (:func:`taguchi_tune.tuning.penalty.penalise`).
    """

    run: int
    values: Mapping[str, float]
    y: tuple[float | None, ...]
    status: tuple[str, ...]
    sn: float | None


@dataclass(frozen=True)
class StageView:
    """One tuning stage: level windows, runs, analysis and decision.

    Attributes
    ----------
    index, name, status, study
        Position, name and status in the store; ``study`` is the name without its stage number
        (e.g. ``"DOE-I M5"``), grouping the stages of the paper's Table 4 / Table 5.
    array, mode, axes, noise_name, noise_levels
        From the stage plan.
    windows
        ``axis -> factor -> levels`` (physical values).
    preferred
        ``axis -> factor -> preferred level (1-based)`` once analysed, else empty.
    runs
        ``axis -> rows`` of the run table.
    analysis, decision
        The stored ``TaguchiAnalysis.to_dict()`` per axis and the strategy's typed decision
        (:class:`~taguchi_tune.tuning.base.DecisionRecord`; ``None`` until the stage is
        analysed).
    confirmation
        The confirmation measurement at the chosen gains, when it exists.
    best_run_traces
        Traces of the best row, when the engine adopted the best run rather than the optimum.
    trips
        The stage's tripped and failed experiments (noise level, reason).
    kind
        The stage's role (:data:`taguchi_tune.tuning.base.Role`): ``"identification"`` is
        the moves run at the starting gains for the twin, shown as moves, not as runs.
    moves
        An identification stage's moves, in order: label, status, max following error (the
        backend's metric; ``None`` where it reports none) and their traces.
    """

    index: int
    name: str
    status: str
    study: str
    array: str
    mode: str
    axes: tuple[str, ...]
    noise_name: str
    noise_levels: tuple[float, ...]
    windows: Mapping[str, Mapping[str, tuple[float, ...]]]
    preferred: Mapping[str, Mapping[str, int]]
    runs: Mapping[str, tuple[RunRow, ...]]
    analysis: Mapping[str, Any] | None
    decision: DecisionRecord | None
    confirmation: MeasurementView | None
    best_run_traces: tuple[TraceRun, ...]
    trips: tuple[Trip, ...] = ()
    kind: str = "stage"
    moves: tuple[tuple[str, str, float | None], ...] = ()
    move_traces: tuple[TraceRun, ...] = ()


@dataclass(frozen=True)
class FinalTraces:
    """One study's runs at its starting gains and at the gains it ended with.

    Attributes
    ----------
    study, axes
        The study's name (``"DOE-I X"``) and axes.
    start, final
        The runs with traces at each noise level (the final ones empty when the study kept
        its starting gains or has not adopted any yet).
    final_label
        Where the final gains come from (``"final gains"``, ``"best gains so far"``).
    """

    study: str
    axes: tuple[str, ...]
    start: tuple[TraceRun, ...]
    final: tuple[TraceRun, ...]
    final_label: str


@dataclass(frozen=True)
class Problem:
    """A failed or tripped experiment and the reason its backend gave."""

    key: str
    stage: str
    status: str
    message: str
    attempts: int
    axes: tuple[str, ...]
    noise: Mapping[str, float]


#: One row of the final table (the paper's Fig. 14): initial against final gains.
AxisResult = AxisOutcome


@dataclass(frozen=True)
class ReportModel:
    """Everything the report shows, read from one campaign store.

    Attributes
    ----------
    store_path, name, status, complete
        The store, the campaign name, the store status and whether it finished.
    backend, plant
        The backend kind (``simulator``, ``external``, ...) and what it drives (its
        ``describe()["plant"]``).
    units, factors, details
        Display units (``position``, ``velocity``, noise names), the campaign's factor
        definitions (name, unit, ...) and the backend's own details (HAL files, ...).
    failure, reference
        Why a failed campaign stopped; the citation of the published results compared with.
    config
        The validated campaign configuration.
    axes, noise, arrays
        Axes in campaign order, noise factors with their levels, arrays used.
    experiments, machine_runs
        Axis-experiments (y values asked for) and stored experiments (runs of the machine or
        of one axis at one noise level).
    counts
        Experiments by status.
    elapsed_s, created_at, updated_at, last_result_at
        Time taken (the engine's when complete, else from the timestamps), the store's times
        and when the last experiment finished.
    axis_results, averages, paper, paper_axes, final_from, doe2_modes
        The final table and its averages, the paper's averages (8.5 dB, 61.4 %) and its
        per-axis Fig. 14 values (where the summary carries them), where the final gains came
        from and the Design of Experiment II modes compared.
    measurements, stages, problems
        Measurement stages that are not confirmations, tuning stages, failed/tripped runs.
    stopped_in, next_step, best_gains_so_far
        For an unfinished campaign: the stage it stopped in and what ``resume`` does next.
    traces
        Which stored trace is which (the backend's ``describe()``, docs/backends.md).
    final_traces
        Per study, the runs of its starting and of its final gains at each noise level.
    twin
        The studies tuned on a twin (:class:`taguchi_tune.report.twin.TwinView`; empty for
        any other campaign).
    """

    store_path: str
    name: str
    status: str
    complete: bool
    backend: str
    plant: str
    units: Mapping[str, str]
    factors: tuple[Mapping[str, Any], ...]
    details: tuple[tuple[str, str], ...]
    failure: str | None
    reference: str
    config: Mapping[str, Any]
    axes: tuple[str, ...]
    noise: Mapping[str, tuple[float, ...]]
    arrays: tuple[str, ...]
    experiments: int
    machine_runs: int
    counts: Mapping[str, int]
    elapsed_s: float | None
    created_at: str
    updated_at: str
    last_result_at: str | None
    axis_results: tuple[AxisResult, ...]
    averages: Mapping[str, float]
    paper: Mapping[str, float]
    paper_axes: Mapping[str, Mapping[str, float]]
    final_from: str
    doe2_modes: Mapping[str, Mapping[str, Any]]
    measurements: tuple[MeasurementView, ...]
    stages: tuple[StageView, ...]
    problems: tuple[Problem, ...]
    stopped_in: str | None
    next_step: str | None
    best_gains_so_far: Mapping[str, Mapping[str, float]] | None
    traces: TraceNames = field(default_factory=lambda: TraceNames.of(None))
    final_traces: tuple[FinalTraces, ...] = ()
    twin: tuple[Any, ...] = ()
