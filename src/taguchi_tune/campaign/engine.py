"""The campaign engine: plan -> claim -> run -> record, for any strategy (docs/campaigns.md).

The engine runs the procedure the campaign file describes (:mod:`taguchi_tune.campaign.procedure`:
Design of Experiment I on each group's representative axis, then optionally Design of
Experiment II on all axes together, Sections 4 and 5 of the paper). Each *study* starts with a
baseline measurement and then asks its strategy (:mod:`taguchi_tune.tuning`) for batch after
batch until it says stop. The engine never knows which strategy runs: it turns a batch into
experiment requests (every candidate at every noise level, with the campaign's safety limits),
plans them in the store under deterministic keys, runs those not done, commits each result as
it arrives, retries failed ones, and hands the measurements back.

Because every decision is derived from stored results only, running the engine again on the same
store (``resume``) skips what is done, runs what is missing, and on a deterministic backend ends
with exactly the result of an uninterrupted run. A batch that yields no measurement at all stops
the campaign (:class:`CampaignFailed`) with the experiments' own messages: no measurement, no
result.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

import numpy as np

from taguchi_tune.backends.base import ExperimentBackend, ExperimentOutcome, ExperimentRequest
from taguchi_tune.campaign._records import ExperimentRecord
from taguchi_tune.campaign.config import CampaignConfig
from taguchi_tune.campaign.procedure import Study, doe1_studies, doe2_studies
from taguchi_tune.campaign.progress import Progress, QuietProgress
from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.campaign.trips import describe_trips, trips_in
from taguchi_tune.errors import RuntimeFailure
from taguchi_tune.tuning.base import (
    Batch,
    Candidate,
    DecisionRecord,
    History,
    Measured,
    Measurement,
    Stop,
)

__all__ = ["CampaignEngine", "CampaignFailed", "StudyOutcome", "response_of"]


class CampaignFailed(RuntimeFailure):
    """A measurement gave no result: the campaign stops (exit 1), the store says why."""


@dataclass
class StudyOutcome:
    """Where a study ended: its start, the adopted measurement, decisions and size."""

    study: Study
    start: Measurement
    result: Measurement
    stages: list[dict[str, Any]] = field(default_factory=list)
    finest_steps: dict[tuple[str, str], float] = field(default_factory=dict)
    machine_runs: int = 0
    stop_reason: str = ""


def response_of(record: ExperimentRecord, axis: str, response: str) -> float:
    """The quality characteristic of one axis in one experiment (NaN without a measurement).

    ``response`` is ``"y"`` (the index, :meth:`ExperimentRecord.y_of`) or the name of a metric
    the backend returns, per axis (``{"M5": ...}``) or for the whole experiment.
    """
    if record.status != "done":
        return math.nan
    if response == "y":
        value = record.y_of(axis)
    else:
        metric = record.metrics.get(response)
        value = metric.get(axis) if isinstance(metric, Mapping) else metric
    if isinstance(value, bool) or not isinstance(value, int | float):
        return math.nan
    return float(value)


class CampaignEngine:
    """Run (or resume) a campaign on a store with a backend.

    Parameters
    ----------
    config
        The validated campaign.
    store
        The campaign's store, opened for writing.
    backend
        Runs the experiments.
    progress
        Progress reporter (the command line's, or :class:`QuietProgress`).
    """

    def __init__(self, config: CampaignConfig, store: CampaignStore,
                 backend: ExperimentBackend, progress: Progress | None = None) -> None:
        self.config = config
        self.store = store
        self.backend = backend
        if backend.deterministic:
            # A result lost to a power cut is recomputed identically: no disk sync per result.
            store.set_durability("process")
        self.progress = progress or QuietProgress()
        self._index = 0
        self._tick = time.perf_counter()
        self._baselines: dict[str, tuple[Measured, list[ExperimentRecord]]] = {}

    # ------------------------------------------------------------------ running experiments
    def _elapsed(self) -> None:
        now = time.perf_counter()
        self.store.add_elapsed(now - self._tick)
        self._tick = now

    def _requests(self, study: Study, batch: Batch) -> list[ExperimentRequest]:
        spec = study.spec
        safety = self.config.safety.limits()
        factors = {f.name: f for f in spec.factors}
        out = []
        for c in batch.candidates:
            for axis, gains in c.gains.items():
                for name, value in gains.items():
                    f = factors.get(name)
                    if f is not None and not (f.contains(value) and f.round(value) == value):
                        # A strategy bug must never reach a machine.
                        raise RuntimeFailure(f"{batch.name}: {axis}.{name} = {value!r} is "
                                             f"outside its bounds or grid; nothing was run")
            for j, level in enumerate(spec.noise_levels):
                key = f"{batch.key}/{c.label}/n{j + 1}" if c.label else f"{batch.key}/n{j + 1}"
                out.append(ExperimentRequest(key=key, axes=spec.axes, gains=c.gains,
                                             noise={spec.noise_name: float(level)},
                                             mode=spec.mode, safety=safety))
        return out

    def _run(self, batch: Batch, study: Study, parent: int | None,
             requests: Sequence[ExperimentRequest]) -> tuple[int, list[ExperimentRecord]]:
        """Plan a batch's experiments in the store, run those not done, return all records."""
        index = self._index
        self._index += 1
        plan = {**batch.plan, "study_name": study.spec.name}
        stage_id = self.store.add_stage(index, batch.name, batch.role, plan,
                                        study=study.spec.key, parent=parent)
        records = self.store.plan_experiments(stage_id, list(requests))
        todo = [r for r in records if r.status == "pending"]
        self.progress.stage(batch.name, len(records), len(records) - len(todo))
        if todo:
            self.store.update_stage(stage_id, status="running")
            self._execute(todo)
            records = [self.store.experiment(r.key) for r in records]
        return stage_id, records

    def _execute(self, todo: Sequence[ExperimentRecord]) -> None:
        """Run claimed experiments; retry failed ones up to ``retries`` times; commit each."""
        self.store.claim([r.id for r in todo])
        attempts = {r.id: r.attempts for r in todo}
        queue = list(todo)
        main = threading.get_ident()
        starts: dict[int, datetime] = {}
        started: set[int] = set()
        try:
            while queue:
                batch = [r.request for r in queue]
                retry: list[ExperimentRecord] = []
                current = queue

                def on_start(i: int, current: Sequence[ExperimentRecord] = current) -> None:
                    starts[current[i].id] = datetime.now(UTC)
                    if threading.get_ident() == main:
                        flush()

                def flush() -> None:
                    new = {eid: at for eid, at in list(starts.items()) if eid not in started}
                    if new:  # one transaction for all that started since the last flush
                        self.store.started_many(new)
                        for eid in new:
                            attempts[eid] += 1
                        started.update(new)

                def commit(i: int, outcome: ExperimentOutcome,
                           current: Sequence[ExperimentRecord] = current,
                           retry: list[ExperimentRecord] = retry) -> None:
                    rec = current[i]
                    starts.setdefault(rec.id, datetime.now(UTC))
                    flush()
                    if outcome.status == "failed" and attempts[rec.id] <= self.config.retries:
                        retry.append(rec)
                        return
                    self.store.record(rec.id, outcome)
                    self.progress.advance()

                self.backend.run_batch(batch, on_result=commit, on_start=on_start)
                for rec in retry:
                    starts.pop(rec.id, None)
                    started.discard(rec.id)
                queue = retry
        finally:
            # Claimed but not finished (a backend waiting for measurements, an interrupt): back
            # to pending, so that resume runs them.
            left = [r.id for r in todo if self.store.experiment(r.key).status == "running"]
            if left:
                self.store.release(left)

    def measure(self, study: Study, batch: Batch, parent: int | None,
                reference: Mapping[str, np.ndarray] | None = None
                ) -> tuple[int, Measured, list[ExperimentRecord]]:
        """Run one batch of a study; return its stage index, what it measured and its records.

        ``reference`` is, per axis, what a single gain set's missing responses are penalised
        against (a confirmation's stage, a trial's study so far; docs/campaigns.md, "Trips").

        Raises
        ------
        CampaignFailed
            When no experiment of the batch gave a measurement.
        """
        spec = study.spec
        requests = self._requests(study, batch)
        index = self._index
        stage_id, records = self._run(batch, study, parent, requests)
        n_noise = len(spec.noise_levels)
        y = {a: np.array([response_of(r, a, self.config.quality.response) for r in records],
                         dtype=float).reshape(len(batch.candidates), n_noise) for a in spec.axes}
        tripped = sum(r.status == "tripped" for r in records)
        failed = sum(r.status == "failed" for r in records)
        messages = tuple(dict.fromkeys(f"{r.key}: {r.message}" for r in records
                                       if r.status != "done" and r.message))
        # An optimiser's trial or a confirmation that only tripped is an outcome (the worst
        # one, penalised against what was measured before it); a stage or a baseline without
        # any measurement is not: there is nothing to scale a penalty to.
        only_trips = batch.role in ("trial", "confirmation") and failed == 0 and tripped > 0 \
            and reference is not None
        if all(not np.isfinite(v).any() for v in y.values()) and not only_trips:
            if all(r.finished for r in records):
                self.store.update_stage(stage_id, status="done")
            raise CampaignFailed(self._nothing_measured(batch, records, tripped, failed,
                                                        messages))
        measured = Measured(batch, y, tripped=tripped, failed=failed, messages=messages,
                            keys=tuple(r.key for r in records))
        if len(batch.candidates) == 1:
            m = spec.measurement(batch.candidates[0].gains, {a: y[a][0] for a in spec.axes},
                                 penalised=tripped + failed, reference=reference)
            self.store.update_stage(stage_id, confirmation=m.to_dict(), status="done")
        else:
            self.store.update_stage(stage_id, status="done")
        self._elapsed()
        return index, measured, records

    def _nothing_measured(self, batch: Batch, records: Sequence[ExperimentRecord], tripped: int,
                          failed: int, messages: Sequence[str]) -> str:
        """Why a batch stops the campaign, naming its experiments (docs/campaigns.md)."""
        response = self.config.quality.response
        if not (tripped or failed):
            return (f"{batch.name}: no experiment gave a measurement (no {response!r} in the "
                    "results)")
        what = describe_trips(trips_in(records), len(records), self.config.units)
        if failed == 0:
            advice = ("the starting gains cannot hold the axis at any noise level: lower them "
                      "(or check the drive and the safety limit) in the campaign file and run "
                      "it into a new store" if batch.role == "baseline" else
                      "every gain set of the batch tripped: narrow its windows toward gains "
                      "that hold the axis in the campaign file and run it into a new store")
            return f"{batch.name}: every experiment tripped, nothing to score: {what}; {advice}"
        detail = "; ".join(list(messages)[:3])
        return (f"{batch.name}: no experiment gave a measurement ({failed} failed, {tripped} "
                f"tripped)" + (f": {detail}" if detail else ""))

    # ------------------------------------------------------------------------- the studies
    def run_study(self, study: Study) -> StudyOutcome:
        """Baseline, then the strategy's batches until it stops."""
        spec = study.spec
        shared = self._baselines.get(study.baseline_key)
        if shared is None:
            # Studies that start from the same gains share one measurement (the Design of
            # Experiment II layouts all start from the Design of Experiment I gains).
            base_batch = Batch("baseline", study.baseline_name, study.baseline_key,
                               (Candidate(study.baseline, ""),), {"gains": study.baseline})
            _, measured, records = self.measure(study, base_batch, None)
            self._baselines[study.baseline_key] = (measured, records)
        else:
            measured, records = shared
        start = spec.measurement(study.baseline, {a: measured.y[a][0] for a in spec.axes},
                                 penalised=measured.missing)
        self.progress.finish(self._scored("S/N", start, records))
        history = History(spec, start, start_keys=tuple(r.key for r in records),
                          traces=self._traces)
        stage_index: list[int] = []
        runs = 0
        strategy = study.strategy
        while True:
            proposal = strategy.propose(history)
            for d in proposal.decisions:
                self._store_decision(stage_index, history, d.batch, d.record, d.analysis)
                self.progress.note(_decision_note(d.record))
            step = proposal.next
            if isinstance(step, Stop):
                stop_reason = step.reason
                break
            parent = stage_index[step.parent] if step.parent is not None else None
            reference = _reference(history, step)
            index, measured, records = self.measure(study, step, parent, reference)
            stage_index.append(index)
            runs += len(step.candidates) * len(spec.noise_levels)
            history = history.then(measured)
            if len(step.candidates) == 1 and step.role == "confirmation":
                m = spec.measurement(step.candidates[0].gains,
                                     {a: measured.y[a][0] for a in spec.axes},
                                     reference=reference)
                self.progress.finish(self._scored("S/N confirmed", m, records))
            else:
                self.progress.finish(describe_trips(trips_in(records), len(records),
                                                    self.config.units) or "analysed")
        summary = strategy.summary(history)
        return StudyOutcome(study=study, start=start, result=strategy.result(history),
                            stages=list(summary.get("stages", [])),
                            finest_steps=dict(strategy.finest_steps(history)),
                            machine_runs=runs, stop_reason=stop_reason)

    def _traces(self, key: str) -> Mapping[str, np.ndarray] | None:
        """The stored traces of experiment ``key`` (``None`` when the backend logged none)."""
        traces = self.store.traces(self.store.experiment(key).id)
        return traces or None

    def _store_decision(self, stage_index: Sequence[int], history: History, batch: int,
                        record: DecisionRecord, analysis: Mapping[str, Any] | None) -> None:
        stage = self.store.stage_by_index(stage_index[batch])
        confirmation = None
        follow = [i for i, m in enumerate(history.batches) if m.batch.parent == batch]
        if follow:
            m = history.batches[follow[-1]]
            confirmation = history.spec.measurement(
                m.batch.candidates[0].gains, {a: m.y[a][0] for a in history.spec.axes},
                reference=history.batches[batch].y).to_dict()
        self.store.update_stage(stage.id, analysis=analysis, decision=record.to_json(),
                                confirmation=confirmation, status="done")

    def _scored(self, head: str, m: Measurement, records: Sequence[ExperimentRecord]) -> str:
        """``S/N X 31.20 dB (penalised: 1 of 3 tripped: feedrate 4000 (...))``."""
        text = f"{head} " + ", ".join(f"{a} {m.sn[a]:.2f} dB" for a in m.sn)
        trips = describe_trips(trips_in(records), len(records), self.config.units)
        return text + (f" (penalised: {trips})" if trips else "")

    # ----------------------------------------------------------------------------- the run
    def run(self) -> dict[str, Any]:
        """Run the campaign to its end (or continue it); return the summary document.

        Raises
        ------
        CampaignFailed
            When a measurement gave no result (the store is marked failed with the reason).
        """
        from taguchi_tune.campaign.summary import build_summary

        self._index = 0
        self._tick = time.perf_counter()
        self._baselines = {}
        self.store.set_backend(self.backend.describe())
        try:
            doe1 = {s.group: self.run_study(s) for s in doe1_studies(self.config)}
            doe2 = {s.mode_label: self.run_study(s)
                    for s in doe2_studies(self.config, doe1)} if self.config.doe2.enabled else {}
        except CampaignFailed as exc:
            self._elapsed()
            self.store.set_failure(str(exc))
            raise
        except BaseException:
            self._elapsed()
            raise
        self._elapsed()
        summary = build_summary(self.config, doe1, doe2, self.store,
                                backend=self.backend.describe())
        self.store.set_summary(summary)
        self.store.set_campaign_status("complete")
        self.progress.close()
        return summary


def _reference(history: History, step: Batch) -> dict[str, np.ndarray] | None:
    """What a single gain set's missing responses are penalised against (docs/campaigns.md).

    A confirmation: the stage it confirms; an optimiser's trial: every response of the study so
    far (the peers' rule, :mod:`taguchi_tune.tuning._search`); anything else: its own.
    """
    if step.parent is not None:
        return {a: np.asarray(v, float) for a, v in history.batches[step.parent].y.items()}
    if step.role == "trial":
        return {a: np.concatenate([np.asarray(history.start.y[a], float).ravel(),
                                   *(np.asarray(m.y[a], float).ravel()
                                     for m in history.batches)])
                for a in history.spec.axes}
    return None


def _decision_note(record: DecisionRecord) -> str:
    return record.describe()
