"""The report model: a campaign store read into frozen records that the renderers lay out.

Everything the report shows is read here, once, from the store (read-only, so a report can be
made while a campaign runs): the campaign and its configuration, every stage with its plan,
analysis and decision (the paper's Tables 3-5, Figs. 7 and 9), the measurements at fixed gains
(initial gains and confirmations, Figs. 6, 8, 10, 12, 13) with their traces, the failed and
tripped experiments and, for an unfinished campaign, where it stopped. The renderers
(:mod:`taguchi_tune.report.html`, :mod:`taguchi_tune.report.markdown`) never open the store.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from datetime import datetime
from typing import Any

import numpy as np

from taguchi_tune.backends.base import NO_MEASUREMENT
from taguchi_tune.backends.traces import TraceNames
from taguchi_tune.campaign._records import ExperimentRecord, StageRecord
from taguchi_tune.campaign.results import axis_outcomes
from taguchi_tune.campaign.settling import settling, settling_line
from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.campaign.trips import trips_in
from taguchi_tune.doe.sn import sn_ratio
from taguchi_tune.report._format import ordered
from taguchi_tune.report.views import (
    AxisResult,
    FinalTraces,
    MeasurementView,
    Problem,
    ReportModel,
    RunRow,
    StageView,
    TraceRun,
)
from taguchi_tune.tuning.base import DecisionRecord, OtherDecision, read_decision
from taguchi_tune.tuning.taguchi import StageDecision

__all__ = [
    "AxisResult",
    "FinalTraces",
    "MeasurementView",
    "Problem",
    "ReportModel",
    "RunRow",
    "StageView",
    "TraceRun",
    "load_report_model",
]

_PAPER_KEYS = ("sn_increase_db", "mean_reduction_pct")
#: Stage roles that measure one gain set (no array): shown as measurements.
_MEASUREMENTS = ("baseline", "confirmation")




def _noise_of(records: list[ExperimentRecord]) -> tuple[str, tuple[float, ...]]:
    name = next((n for r in records for n in r.request.noise), "")
    levels = tuple(float(r.request.noise.get(name, math.nan)) for r in records)
    return name, levels


def _traces(store: CampaignStore, records: list[ExperimentRecord]) -> tuple[TraceRun, ...]:
    return tuple(TraceRun(r.request.noise, r.status, store.traces(r.id))
                 for r in records if r.has_traces)


def _sn(values: list[float], kind: str) -> float | None:
    try:
        return float(sn_ratio(values, kind))
    except ValueError:
        return None


def _measurement(store: CampaignStore, stage: StageRecord,
                 records: list[ExperimentRecord], sn_kind: str) -> MeasurementView:
    axes = records[0].request.axes if records else ()
    noise_name, levels = _noise_of(records)
    y = {a: tuple(r.y_of(a) for r in records) for a in axes}
    conf = stage.confirmation or {}
    stored_sn = conf.get("sn") or {}
    sn: dict[str, float | None] = {}
    for a in axes:
        if a in stored_sn and stored_sn[a] is not None:
            sn[a] = float(stored_sn[a])  # the engine's value, penalty included
        elif y[a] and all(v is not None for v in y[a]):
            sn[a] = _sn([float(v) for v in y[a] if v is not None], sn_kind)
        else:
            sn[a] = None
    gains = (stage.plan or {}).get("gains") or (records[0].request.gains if records else {})
    return MeasurementView(stage.index, stage.name, stage.status, tuple(axes), gains,
                           noise_name, levels, y, sn, _traces(store, records),
                           tuple(r.status for r in records), tuple(trips_in(records)))


def _run_rows(stage: StageRecord, records: list[ExperimentRecord], axes: tuple[str, ...],
              n_noise: int, sn_kind: str) -> dict[str, tuple[RunRow, ...]]:
    # The engine plans every candidate at every noise level in that order, so
    # a record's plan position gives its row and level.
    n_rows = math.ceil(len(records) / n_noise) if n_noise else 0
    analysed = {a: {int(r["run"]): r for r in (stage.analysis or {}).get(a, {}).get("runs", [])}
                for a in axes}
    out: dict[str, tuple[RunRow, ...]] = {}
    for axis in axes:
        rows = []
        for row in range(n_rows):
            cells = [r for r in records if r.seq // n_noise == row]
            cells.sort(key=lambda r: r.seq)
            y = tuple(r.y_of(axis) for r in cells)
            info = analysed[axis].get(row + 1)
            if info is not None and info.get("sn") is not None:
                sn: float | None = float(info["sn"])
            elif y and all(v is not None for v in y):
                sn = _sn([float(v) for v in y if v is not None], sn_kind)
            else:
                sn = None
            values = dict(cells[0].request.gains.get(axis, {})) if cells else {}
            rows.append(RunRow(row + 1, values, y, tuple(r.status for r in cells), sn))
        out[axis] = tuple(rows)
    return out


def _decision(data: Any) -> DecisionRecord | None:
    """The stage's typed decision; a record this version cannot type (written by a version
    with other fields) is kept as stored (:func:`~taguchi_tune.tuning.base.read_decision`)."""
    if data is not None and not isinstance(data, (dict, DecisionRecord)):
        return OtherDecision({"value": data}, "not a JSON object; shown as stored")
    return read_decision(data)


def _stage(store: CampaignStore, stage: StageRecord, records: list[ExperimentRecord],
           confirmation: MeasurementView | None, sn_kind: str) -> StageView:
    plan = stage.plan or {}
    design = plan.get("design", {})
    axes = tuple(design.get("axes") or (records[0].request.axes if records else ()))
    noise = design.get("noise") or {}
    noise_name = next(iter(noise), "")
    levels = tuple(float(v) for v in noise.get(noise_name, []))
    windows: dict[str, dict[str, tuple[float, ...]]] = {a: {} for a in axes}
    for slot, values in (plan.get("windows") or {}).items():
        axis, _, factor = slot.rpartition(".")
        windows.setdefault(axis, {})[factor] = tuple(float(v) for v in values)
    windows = {a: {f: w[f] for f in ordered(w)} for a, w in windows.items()}
    analysis = stage.analysis
    preferred = {a: {f: int(v) for f, v in analysis[a]["optimum"]["levels"].items()}
                 for a in axes if analysis and a in analysis}
    runs = _run_rows(stage, records, axes, max(len(levels), 1), sn_kind)
    decision = _decision(stage.decision)
    best_traces: tuple[TraceRun, ...] = ()
    if isinstance(decision, StageDecision) and decision.chosen == "best-run":
        row = decision.best_run - 1
        best_traces = _traces(store, [r for r in records
                                      if r.seq // max(len(levels), 1) == row])
    moves: tuple[tuple[str, str, float | None], ...] = ()
    move_traces: tuple[TraceRun, ...] = ()
    if stage.kind == "identification":
        # The moves at the starting gains, for the twin: not the campaign's motion, so not
        # runs at noise levels (their request carries the first level for the backend only).
        labels = [str(v) for v in plan.get("labels") or ()]
        named = [f"{r.key.rpartition('/')[2]}: {labels[i] if i < len(labels) else ''}"
                 for i, r in enumerate(records)]
        moves = tuple((n, r.status, _number(r.metrics.get("max_following_error")))
                      for n, r in zip(named, records, strict=True))
        move_traces = tuple(TraceRun({}, r.status, _at_command_rate(store.traces(r.id), axes),
                                     n)
                            for n, r in zip(named, records, strict=True) if r.has_traces)
        runs = {}
    return StageView(stage.index, stage.name, stage.status,
                     str(plan.get("study_name") or stage.study),
                     str(design.get("array", "")), str(design.get("mode", "")), axes,
                     noise_name, levels, windows, preferred, runs, analysis, decision,
                     confirmation, best_traces, tuple(trips_in(records)), stage.kind, moves,
                     move_traces)


def _at_command_rate(arrays: Mapping[str, np.ndarray], axes: tuple[str, ...]
                     ) -> dict[str, np.ndarray]:
    """The traces logged at the rate of the axes' command: a backend that keeps a 50 ms log
    beside its servo-period one (the simulator's ``servo_traces``) would alias a chirp in the
    slower log, and the following error is then derived from the command and the feedback."""
    sizes = {np.asarray(arrays[f"{a}.command"]).size for a in axes if f"{a}.command" in arrays}
    if len(sizes) != 1:
        return dict(arrays)
    (n,) = sizes
    return {k: v for k, v in arrays.items() if np.asarray(v).size == n}


def _number(value: Any) -> float | None:
    return float(value) if isinstance(value, int | float) and math.isfinite(value) else None


def _summary_gains(summary: Mapping[str, Any] | None) -> dict[str, dict[str, Any]]:
    """Study key -> final gains from a complete campaign's summary (for strategies that store
    no decision with gains, e.g. the peers)."""
    out: dict[str, dict[str, Any]] = {}
    for axis, row in ((summary or {}).get("doe1") or {}).items():
        if isinstance(row, Mapping) and row.get("final_gains"):
            out[f"doe1/{axis}"] = {axis: row["final_gains"]}
    for mode, doc in (((summary or {}).get("doe2") or {}).get("modes") or {}).items():
        rows = doc.get("axes") if isinstance(doc, Mapping) else None
        if rows:
            out[f"doe2/{mode}"] = {a: r["final_gains"] for a, r in rows.items()}
    return out


def _final_traces(store: CampaignStore, stages: list[StageRecord],
                  by_stage: Mapping[int, list[ExperimentRecord]],
                  summary: Mapping[str, Any] | None) -> tuple[FinalTraces, ...]:
    """Per study: the runs of its starting gains and of the gains it adopted last (for the
    start-against-final trace figures), one run with traces per noise level each."""
    complete = summary is not None
    from_summary = _summary_gains(summary)
    studies: dict[str, list[StageRecord]] = {}
    for s in stages:
        studies.setdefault(s.study, []).append(s)
    out = []
    baseline: StageRecord | None = None
    for s in stages:
        if s.kind == "baseline":
            baseline = s
        members = studies.get(s.study)
        if not members or members[0] is not s or all(m.kind == "baseline" for m in members):
            continue  # a study of its start alone (Design of Experiment II's) is a measurement
        start_stage = next((m for m in members if m.kind == "baseline"), baseline)
        if start_stage is None:
            continue
        start = by_stage[start_stage.id]
        decided = [d.gains for m in members
                   if (d := _decision(m.decision)) is not None and d.gains]
        start_gains = (start_stage.plan or {}).get("gains") or {}
        final_gains = decided[-1] if decided else from_summary.get(s.study)
        final: list[ExperimentRecord] = []
        if final_gains and final_gains != start_gains:
            pool = [r for m in members for r in by_stage[m.id]]
            final = _one_per_level([r for r in pool if r.finished and r.ran(final_gains)])
        name = str((s.plan or {}).get("study_name") or s.study)
        axes = tuple(start[0].request.axes) if start else ()
        out.append(FinalTraces(name, axes, _runs(store, _one_per_level(
            [r for r in start if r.finished])), _runs(store, final),
            "final gains" if complete else "best gains so far"))
    return tuple(f for f in out if f.start or f.final)


def _runs(store: CampaignStore, records: list[ExperimentRecord]) -> tuple[TraceRun, ...]:
    """Every run given, with its traces (none for a run that stored none: a tripped run of a
    program that logs nothing still says that it tripped)."""
    return tuple(TraceRun(r.request.noise, r.status, store.traces(r.id) if r.has_traces else {})
                 for r in records)


def _one_per_level(records: list[ExperimentRecord]) -> list[ExperimentRecord]:
    """The first run at each noise level (one with traces first, then a measured one)."""
    chosen: dict[tuple[tuple[str, float], ...], ExperimentRecord] = {}
    for r in records:
        level = tuple(sorted(r.request.noise.items()))
        old = chosen.get(level)
        if old is None or (r.has_traces, r.status == "done") > (old.has_traces,
                                                                 old.status == "done"):
            chosen[level] = r
    return sorted(chosen.values(), key=lambda r: tuple(sorted(r.request.noise.items())))


def _axes_of(config: Mapping[str, Any], records: list[ExperimentRecord]) -> tuple[str, ...]:
    axes: list[str] = []
    for group in (config.get("groups") or {}).values():
        axes.extend(a for a in group.get("axes", []) if a not in axes)
    for r in records:
        axes.extend(a for a in r.request.axes if a not in axes)
    return tuple(axes)


def _elapsed(summary: Mapping[str, Any] | None, records: list[ExperimentRecord],
             created: str, worked_s: float = 0.0) -> float | None:
    # The engine's own account (every process that worked on the campaign), else timestamps.
    if summary and summary.get("elapsed_s") is not None:
        return float(summary["elapsed_s"])
    if worked_s > 0:
        return worked_s
    ends = [r.finished_at for r in records if r.finished_at]
    if not ends:
        return None
    return (datetime.fromisoformat(max(ends)) - datetime.fromisoformat(created)).total_seconds()


def load_report_model(store_path: str | os.PathLike[str]) -> ReportModel:
    """Read a campaign store (read-only) into a :class:`ReportModel`.

    Works for complete and unfinished campaigns and for every backend; traces are loaded
    only for measurement stages and for best runs the engine adopted.

    Raises
    ------
    InputError
        When the file is not a taguchi-tune store (from :meth:`CampaignStore.open`).
    """
    from taguchi_tune.campaign.session import campaign_status
    from taguchi_tune.report.twin import twin_views

    with CampaignStore.open(store_path, readonly=True) as store:
        record = store.campaign()
        stage_records = store.stages()
        experiments = store.experiments()
        counts = store.counts()
        by_stage: dict[int, list[ExperimentRecord]] = {s.id: [] for s in stage_records}
        for e in experiments:
            by_stage[e.stage_id].append(e)
        sn_kind = str(((record.config or {}).get("quality") or {}).get("sn", "smaller"))
        measured = {s.index: _measurement(store, s, by_stage[s.id], sn_kind)
                    for s in stage_records if s.kind in _MEASUREMENTS}
        follow_ups = {s.parent: s.index for s in stage_records
                      if s.kind == "confirmation" and s.parent is not None}
        stages = tuple(_stage(store, s, by_stage[s.id],
                              measured.get(follow_ups.get(s.index, -1)), sn_kind)
                       for s in stage_records if s.kind not in _MEASUREMENTS)
        finals = _final_traces(store, stage_records, by_stage,
                               record.summary if record.status == "complete"
                               and isinstance(record.summary, Mapping) else None)
    measurements = tuple(m for index, m in measured.items()
                         if index not in follow_ups.values())
    config = record.config or {}
    described = record.backend if isinstance(record.backend, Mapping) else {}
    summary = record.summary if isinstance(record.summary, Mapping) else None
    complete = record.status == "complete" and summary is not None
    status = {} if complete else campaign_status(str(store_path))
    noise: dict[str, tuple[float, ...]] = {}
    for e in experiments:
        for name, value in e.request.noise.items():
            if value not in noise.setdefault(name, ()):
                noise[name] = (*noise[name], value)
    arrays = tuple(dict.fromkeys(s.array for s in stages if s.array))
    problems = tuple(Problem(e.key, next(s.name for s in stage_records if s.id == e.stage_id),
                             e.status, e.message, e.attempts, e.request.axes, e.request.noise)
                     for e in experiments if e.status in NO_MEASUREMENT)
    axis_results = tuple(axis_outcomes(summary).values())
    averages = ({k: v for k, v in (
        ("sn_increase_db", summary.get("average_sn_increase_db")),
        ("mean_reduction_pct", summary.get("average_mean_reduction_pct")))
        if isinstance(v, int | float)} if summary else {})
    paper: Mapping[str, Any] = (summary or {}).get("reference") or {}
    units = {**dict(described.get("units") or {}), **dict(config.get("units") or {})}
    return ReportModel(
        store_path=str(store_path), name=record.name, status=record.status, complete=complete,
        backend=str((config.get("backend") or {}).get("kind", "unknown")),
        plant=str(described.get("plant", "")),
        units=units,
        factors=tuple({"name": n, **dict(f)} for n, f in (config.get("factors") or {}).items()
                      if isinstance(f, Mapping)),
        details=(*((str(k), str(v)) for k, v in described.get("details") or ()),
                 *((("Waiting for rest", line),)
                   if (line := settling_line(settling(e.metrics for e in experiments)))
                   else ())),
        failure=record.failure, reference=str(paper.get("citation", "")),
        config=config, axes=_axes_of(config, experiments), noise=noise, arrays=arrays,
        experiments=sum(len(e.request.axes) for e in experiments),
        machine_runs=len(experiments), counts=counts,
        elapsed_s=_elapsed(summary, experiments, record.created_at, record.elapsed_s),
        created_at=record.created_at, updated_at=record.updated_at,
        last_result_at=max((e.finished_at for e in experiments if e.finished_at), default=None),
        axis_results=axis_results, averages=averages,
        paper={k: float(v) for k, v in paper.items() if k in _PAPER_KEYS},
        paper_axes={a: {k: float(v) for k, v in r.items()}
                    for a, r in (paper.get("axes") or {}).items()},
        final_from=str((summary or {}).get("final_from", "")),
        doe2_modes=((summary or {}).get("doe2") or {}).get("modes") or {},
        measurements=measurements, stages=stages, problems=problems,
        stopped_in=status.get("stopped_in"), next_step=status.get("next"),
        best_gains_so_far=status.get("best_gains_so_far"),
        traces=TraceNames.of(described), final_traces=finals,
        twin=twin_views(store_path, stage_records, experiments, config),
    )
