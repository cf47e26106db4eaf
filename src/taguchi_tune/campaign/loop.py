"""The study loop: baseline -> propose -> measure until the strategy stops (docs/campaigns.md).

The one loop every study runs through — a campaign's (:class:`~taguchi_tune.campaign.engine.
CampaignEngine`), each task of a comparison study (:mod:`taguchi_tune.study.runner`) and the
strategies' own tests. A study starts with a baseline measurement of its starting gains, then
asks its strategy (:mod:`taguchi_tune.tuning`) for batch after batch until it says stop (or the
study's budget would be exceeded). Each batch becomes experiment requests here and only here:

* every candidate is checked against its factors' bounds and grid (a strategy bug never
  reaches a machine) and goes out at every noise level with the campaign's safety limits;
* one key scheme, ``{batch.key}/{label}/n{j}`` (``{batch.key}/n{j}`` for an unlabelled single
  candidate), after an optional prefix (a comparison study's repetition, ``rep3/``);
* the experiments are planned in a :class:`~taguchi_tune.campaign.storage.Store` (idempotent,
  so a resumed campaign skips what is done), claimed, run, committed one by one as they arrive,
  failed ones retried up to ``retries`` times;
* the response is read by :func:`response_of`, the one reading of y (docs/campaigns.md,
  "Quality"), and a missing one is penalised by :func:`taguchi_tune.tuning.penalty.penalise`
  (through :meth:`~taguchi_tune.tuning.base.StudySpec.measurement`).

A batch that yields no measurement stops the study (:class:`CampaignFailed`) with the
experiments' own messages: no measurement, no result.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime

import numpy as np

from taguchi_tune.backends.base import (
    ExperimentBackend,
    ExperimentOutcome,
    ExperimentRequest,
    check_identification,
)
from taguchi_tune.backends.traces import servo_period_s
from taguchi_tune.campaign._records import ExperimentRecord
from taguchi_tune.campaign.procedure import Study, StudyOutcome
from taguchi_tune.campaign.progress import Progress, QuietProgress
from taguchi_tune.campaign.requests import (
    baseline_batch,
    batch_requests,
    experiment_key,
    identification_requests,
)
from taguchi_tune.campaign.rest import rest_trip
from taguchi_tune.campaign.storage import Store
from taguchi_tune.campaign.trips import describe_trips, trips_in
from taguchi_tune.errors import InputError, RuntimeFailure
from taguchi_tune.tuning.base import (
    Batch,
    Decision,
    History,
    Measured,
    Measurement,
    Stop,
    StudySpec,
)

__all__ = ["CampaignFailed", "LoopSettings", "StudyLoop", "experiment_key", "response_of"]

#: What the loop calls with each decision a strategy makes: the store indexes of the study's
#: batches so far, the history it was made on, and the decision (the engine stores it).
DecisionHook = Callable[[Sequence[int], History, Decision], None]


class CampaignFailed(RuntimeFailure):
    """A measurement gave no result: the campaign stops (exit 1), the store says why."""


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


@dataclass(frozen=True)
class LoopSettings:
    """What the loop applies to every experiment of a study.

    Parameters
    ----------
    safety
        The safety limits sent with every request (``[safety]``).
    retries
        Failed (not tripped) experiments are run again up to this many times.
    response
        The quality characteristic (``[quality] response``, :func:`response_of`).
    units
        Display units for the trip messages.
    key_prefix
        Put before every experiment key (a comparison study's repetition, ``"rep3/"``).
    budget
        Experiments per study, its baseline included: a batch that would exceed it is not run
        and the study stops (``"study budget reached"``); ``None``: the strategy decides.
    rest_trips
        An experiment whose axis did not come to rest is stored as tripped (``[safety]
        not_at_rest = "trip"``, :func:`rest_trip`).
    """

    safety: Mapping[str, float] = field(default_factory=dict)
    retries: int = 1
    response: str = "y"
    units: Mapping[str, str] = field(default_factory=dict)
    key_prefix: str = ""
    budget: int | None = None
    rest_trips: bool = False


class StudyLoop:
    """Run studies on a store with a backend (one per campaign run, or per comparison task).

    Parameters
    ----------
    store
        Any :class:`~taguchi_tune.campaign.storage.Store` (the SQLite file, or in memory).
    backend
        Runs the experiments.
    settings
        Safety limits, retries, response, key prefix, budget.
    progress
        Progress reporter.
    on_decision
        Called with every decision a strategy makes (the engine stores them); default none.
    """

    def __init__(self, store: Store, backend: ExperimentBackend,
                 settings: LoopSettings | None = None, progress: Progress | None = None,
                 on_decision: DecisionHook | None = None) -> None:
        self.store = store
        self.backend = backend
        self.settings = settings or LoopSettings()
        self.progress = progress or QuietProgress()
        self.on_decision = on_decision
        self._index = 0
        self._tick = time.perf_counter()
        # Studies that start from the same gains share one measurement (the Design of
        # Experiment II layouts all start from the Design of Experiment I gains).
        self._baselines: dict[str, tuple[Measured, list[ExperimentRecord]]] = {}

    # ------------------------------------------------------------------ running experiments
    def elapsed(self) -> None:
        """Add the time since the last call to the store's elapsed time."""
        now = time.perf_counter()
        self.store.add_elapsed(now - self._tick)
        self._tick = now

    def requests(self, spec: StudySpec, batch: Batch) -> list[ExperimentRequest]:
        """A batch's experiments: the bounds and grid check, keys, noise and safety limits
        (:func:`taguchi_tune.campaign.requests.batch_requests`, with this loop's settings).

        Raises
        ------
        RuntimeFailure
            When a candidate lies outside its factors' bounds or grid (nothing is run).
        """
        return batch_requests(spec, batch, self.settings.safety, self.settings.key_prefix)

    def run(self, spec: StudySpec, batch: Batch, parent: int | None = None
            ) -> tuple[int, list[ExperimentRecord]]:
        """Plan a batch as the next stage, run what is not done; its store id and records.

        No reading of the results: :meth:`measure` reads them for a study, a re-evaluation
        reads its own (:func:`taguchi_tune.study.runner.heldout_sn`).
        """
        return self._run(batch, spec, parent, self.requests(spec, batch))

    def _run(self, batch: Batch, spec: StudySpec, parent: int | None,
             requests: Sequence[ExperimentRequest]) -> tuple[int, list[ExperimentRecord]]:
        """Plan a batch's experiments in the store, run those not done, return all records."""
        index = self._index
        self._index += 1
        plan = {**batch.plan, "study_name": spec.name}
        stage_id = self.store.add_stage(index, batch.name, batch.role, plan,
                                        study=spec.key, parent=parent)
        records = self.store.plan_experiments(stage_id, list(requests))
        todo = [r for r in records if r.status == "pending"]
        if batch.note:
            self.progress.note(batch.note)
        self.progress.stage(batch.name, len(records), len(records) - len(todo))
        if todo:
            self.store.update_stage(stage_id, status="running")
            self._execute(todo)
            records = [self.store.experiment(r.key) for r in records]
        return stage_id, records

    def _execute(self, todo: Sequence[ExperimentRecord]) -> None:
        """Run claimed experiments; retry failed ones up to ``retries`` times; commit each."""
        store = self.store
        store.claim([r.id for r in todo])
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
                        store.started_many(new)
                        for eid in new:
                            attempts[eid] += 1
                        started.update(new)

                def commit(i: int, outcome: ExperimentOutcome,
                           current: Sequence[ExperimentRecord] = current,
                           retry: list[ExperimentRecord] = retry) -> None:
                    rec = current[i]
                    starts.setdefault(rec.id, datetime.now(UTC))
                    flush()
                    if outcome.status == "failed" and attempts[rec.id] <= self.settings.retries:
                        retry.append(rec)
                        return
                    if self.settings.rest_trips:
                        outcome = rest_trip(outcome, rec.request.axes,
                                            self.settings.units.get("position", ""))
                    store.record(rec.id, outcome)
                    self.progress.advance()

                self.backend.run_batch(batch, on_result=commit, on_start=on_start)
                for rec in retry:
                    starts.pop(rec.id, None)
                    started.discard(rec.id)
                queue = retry
        finally:
            # Claimed but not finished (a backend waiting for measurements, an interrupt): back
            # to pending, so that resume runs them.
            left = [r.id for r in todo if store.experiment(r.key).status == "running"]
            if left:
                store.release(left)

    def measure(self, spec: StudySpec, batch: Batch, parent: int | None = None,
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
        requests = self.requests(spec, batch)
        index = self._index
        stage_id, records = self._run(batch, spec, parent, requests)
        n_noise = len(spec.noise_levels)
        response = self.settings.response
        y = {a: np.array([response_of(r, a, response) for r in records],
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
        self.elapsed()
        return index, measured, records

    def _nothing_measured(self, batch: Batch, records: Sequence[ExperimentRecord], tripped: int,
                          failed: int, messages: Sequence[str]) -> str:
        """Why a batch stops the campaign, naming its experiments (docs/campaigns.md)."""
        response = self.settings.response
        if not (tripped or failed):
            return (f"{batch.name}: no experiment gave a measurement (no {response!r} in the "
                    "results)")
        what = describe_trips(trips_in(records), len(records), self.settings.units)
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

    # -------------------------------------------------------------------------- the study
    def run_study(self, study: Study) -> StudyOutcome:
        """Baseline, then the strategy's batches until it stops (or the budget is reached)."""
        spec = study.spec
        shared = self._baselines.get(study.baseline_key)
        if shared is None:
            base_batch = baseline_batch(study.baseline_name, study.baseline_key,
                                        study.baseline)
            _, base, records = self.measure(spec, base_batch, None)
            self._baselines[study.baseline_key] = (base, records)
        else:
            base, records = shared
        start = spec.measurement(study.baseline, {a: base.y[a][0] for a in spec.axes},
                                 penalised=base.missing)
        self.progress.finish(self.scored("S/N", start, records))
        identified, runs = self.identify(study, base)
        history = History(spec, start, start_keys=tuple(r.key for r in records),
                          traces=self._traces, identification_keys=identified,
                          identification_runs=runs)
        stage_index: list[int] = []
        decisions: list[Decision] = []
        budget = self.settings.budget
        strategy = study.strategy
        while True:
            proposal = strategy.propose(history)
            for d in proposal.decisions:
                decisions.append(d)
                if self.on_decision is not None:
                    self.on_decision(stage_index, history, d)
            step = proposal.next
            if isinstance(step, Stop):
                stop_reason = step.reason
                # Why the study ends, unless it is a measurement alone or a decision just
                # printed says so already.
                if strategy.name != "measure" and not any(
                        step.reason in d.record.describe() for d in proposal.decisions):
                    self.progress.note(f"stop: {step.reason}")
                break
            cost = len(step.candidates) * len(spec.noise_levels)
            if budget is not None and len(spec.noise_levels) + runs + cost > budget:
                stop_reason = "study budget reached"
                break
            parent = stage_index[step.parent] if step.parent is not None else None
            reference = _reference(history, step)
            index, measured, records = self.measure(spec, step, parent, reference)
            stage_index.append(index)
            runs += cost
            history = history.then(measured)
            if len(step.candidates) == 1 and step.role == "confirmation":
                m = spec.measurement(step.candidates[0].gains,
                                     {a: measured.y[a][0] for a in spec.axes},
                                     reference=reference)
                self.progress.finish(self.scored("S/N confirmed", m, records))
            else:
                self.progress.finish(describe_trips(trips_in(records), len(records),
                                                    self.settings.units) or "analysed")
        summary = strategy.summary(history)
        return StudyOutcome(study=study, start=start, result=strategy.result(history),
                            stages=list(summary.get("stages", [])),
                            finest_steps=dict(strategy.finest_steps(history)),
                            machine_runs=runs, stop_reason=stop_reason, history=history,
                            decisions=tuple(decisions), baseline=base)

    def identify(self, study: Study, base: Measured) -> tuple[tuple[str, ...], int]:
        """Run the study's identification moves at its starting gains, after its baseline.

        Returns the keys of the moves that ran to the end (their traces are the twin's,
        docs/twin.md §6) and the experiments they all cost. The moves are skipped, with a
        note, when the baseline did not hold the axis at every noise level: "gains that hold
        the axis" is what the baseline has just shown, or not.

        Raises
        ------
        RuntimeFailure
            A move of a kind the backend does not run (the campaign's check refuses it before
            anything runs; this guard keeps it off a backend given in Python).
        """
        batch = study.identification_batch()
        if batch is None:
            return (), 0
        spec = study.spec
        held = all(np.isfinite(np.asarray(base.y[a], float)).all() for a in spec.axes)
        if not held:
            self.progress.note(f"{batch.name} skipped: the starting gains did not hold the "
                               "axis at every noise level")
            return (), 0
        requests = identification_requests(spec, batch, self.settings.safety,
                                           self.settings.key_prefix)
        try:
            check_identification(self.backend, requests)
        except InputError as exc:
            raise RuntimeFailure(f"{exc.detail}; nothing was run") from None
        stage_id, records = self._run(batch, spec, None, requests)
        if all(r.finished for r in records):
            self.store.update_stage(stage_id, status="done")
        ran = tuple(r.key for r in records if r.status == "done")
        trips = describe_trips(trips_in(records), len(records), self.settings.units)
        self.progress.finish(trips or f"{len(ran)} of {len(records)} moves logged")
        self.elapsed()
        return ran, len(records)

    def _traces(self, key: str) -> Mapping[str, np.ndarray] | None:
        """The stored traces of experiment ``key`` (``None`` when the backend logged none),
        with its servo period where its metrics tell it (:data:`~taguchi_tune.tuning.base.
        TraceSource`)."""
        record = self.store.experiment(key)
        traces = self.store.traces(record.id)
        if not traces:
            return None
        period = servo_period_s(record.metrics) if record.status == "done" else None
        if period is not None:
            traces = dict(traces) | {"servo_period_s": np.array([period])}
        return traces

    def scored(self, head: str, m: Measurement, records: Sequence[ExperimentRecord]) -> str:
        """``S/N X 31.20 dB (penalised: 1 of 3 tripped: feedrate 2000 (...))``."""
        text = f"{head} " + ", ".join(f"{a} {m.sn[a]:.2f} dB" for a in m.sn)
        trips = describe_trips(trips_in(records), len(records), self.settings.units)
        return text + (f" (penalised: {trips})" if trips else "")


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
