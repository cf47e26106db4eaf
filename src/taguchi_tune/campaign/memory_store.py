"""A store in memory: the :class:`~taguchi_tune.campaign.storage.Store` contract without a file.

For runs that keep nothing (each task of a comparison study, docs/results.md; the strategies'
own tests), so that they go through the very loop a campaign runs (keys, safety limits, retries,
the reading of the response; :mod:`taguchi_tune.campaign.loop`). It keeps what the SQLite store
keeps, in the same form: requests, metrics and documents go through the same JSON encoding
(:func:`~taguchi_tune.campaign._records.dump_json`) and traces as the arrays of the same trace
document (:func:`~taguchi_tune.campaign._records.trace_arrays`: what the SQLite store's
compressed document decodes to, kept uncompressed here because a study's tasks write thousands
and read few), so a record read back is the record the SQLite store would give (tested by
one conformance suite over both, ``tests/campaign/test_store_conformance.py``). Nothing
survives the process: there is no crash recovery and no lock, and it is for one thread.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import replace
from datetime import UTC, datetime
from typing import Any

import numpy as np

from taguchi_tune import __version__
from taguchi_tune.backends.base import ExperimentOutcome, ExperimentRequest
from taguchi_tune.campaign import _schema
from taguchi_tune.campaign._records import (
    CampaignRecord,
    ExperimentRecord,
    StageRecord,
    dump_json,
    load_json,
    trace_arrays,
)
from taguchi_tune.campaign.store import StoreStateError
from taguchi_tune.errors import InputError

__all__ = ["InMemoryStore"]


def _utc_now() -> datetime:
    return datetime.now(UTC)


def _json(value: Any) -> Any:
    """``value`` as the SQLite store gives it back (through its JSON text)."""
    return None if value is None else load_json(dump_json(value))


class InMemoryStore:
    """A campaign store in memory (the :class:`~taguchi_tune.campaign.storage.Store` protocol).

    Parameters
    ----------
    name, config, source_text
        The campaign's name, configuration (JSON-serialisable) and the text it came from.
    path
        How messages name the store.
    clock
        Returns the current time (UTC) for the timestamps.
    """

    def __init__(self, name: str = "campaign", config: Mapping[str, Any] | None = None,
                 source_text: str = "", *, path: str = "<memory>",
                 clock: Callable[[], datetime] | None = None) -> None:
        self.path = path
        self.readonly = False
        self._clock = clock or _utc_now
        now = self._now()
        self._campaign = CampaignRecord(name=name, config=_json(dict(config or {})),
                                        source_text=source_text, created_at=now,
                                        updated_at=now, status="running", summary=None,
                                        writer=__version__)
        self._stages: dict[int, StageRecord] = {}
        self._experiments: dict[int, ExperimentRecord] = {}
        self._by_key: dict[str, int] = {}
        self._requests: dict[int, str] = {}  # id -> the request's JSON text (the planning key)
        self._plans: dict[int, str] = {}  # stage id -> its plan's JSON text
        self._traces: dict[int, dict[str, np.ndarray]] = {}

    def _now(self) -> str:
        return self._clock().isoformat()

    # -------------------------------------------------------------------------- campaign
    def campaign(self) -> CampaignRecord:
        """The campaign."""
        return self._campaign

    def _update(self, **changes: Any) -> None:
        self._campaign = replace(self._campaign, updated_at=self._now(), **changes)

    def set_durability(self, level: str) -> None:
        """Accepted for the protocol; nothing in memory is durable."""
        if level not in ("power", "process"):
            raise ValueError(f"durability must be 'power' or 'process', got {level!r}")

    def set_campaign_status(self, status: str) -> None:
        """Set the campaign status."""
        if status not in _schema.CAMPAIGN_STATUSES:
            raise ValueError(f"campaign status must be one of {_schema.CAMPAIGN_STATUSES}")
        self._update(status=status)

    def set_failure(self, reason: str) -> None:
        """Mark the campaign failed, with the reason."""
        self._update(status="failed", failure=reason)

    def set_backend(self, description: Any) -> None:
        """Keep the backend's description."""
        self._update(backend=_json(description))

    def add_elapsed(self, seconds: float) -> None:
        """Add working time to the campaign's elapsed time."""
        self._update(elapsed_s=self._campaign.elapsed_s + max(float(seconds), 0.0))

    def set_summary(self, document: Any) -> None:
        """Keep the summary document."""
        self._update(summary=_json(document))

    # ---------------------------------------------------------------------------- stages
    def add_stage(self, index: int, name: str, kind: str, plan: Any, *, study: str = "",
                  parent: int | None = None) -> int:
        """Add the stage at ``index`` (or find it with the same content); return its id.

        Raises
        ------
        InputError
            When a stage with this index exists with another name, kind or plan.
        """
        plan_json = dump_json(plan)
        for stage in self._stages.values():
            if stage.index == index:
                if (stage.name, stage.kind, self._plans[stage.id]) != (name, kind, plan_json):
                    raise InputError(
                        f"store {self.path}: stage {index} was planned as {stage.name!r} with "
                        "another plan; the campaign changed since the store was written, start "
                        "a new store")
                return stage.id
        now = self._now()
        stage_id = len(self._stages) + 1
        self._plans[stage_id] = plan_json
        self._stages[stage_id] = StageRecord(
            id=stage_id, index=index, name=name, kind=kind, plan=load_json(plan_json),
            study=study, parent=parent, analysis=None, decision=None, confirmation=None,
            status="planned", created_at=now, updated_at=now)
        return stage_id

    def update_stage(self, stage_id: int, *, analysis: Any = None, decision: Any = None,
                     confirmation: Any = None, status: str | None = None) -> StageRecord:
        """Set the given documents / status of a stage; ``None`` leaves a field unchanged."""
        if status is not None and status not in _schema.STAGE_STATUSES:
            raise ValueError(f"stage status must be one of {_schema.STAGE_STATUSES}")
        stage = self.stage(stage_id)
        given = {k: _json(v) for k, v in (("analysis", analysis), ("decision", decision),
                                          ("confirmation", confirmation)) if v is not None}
        if status is not None:
            given["status"] = status
        self._stages[stage_id] = replace(stage, updated_at=self._now(), **given)
        return self._stages[stage_id]

    def stage(self, stage_id: int) -> StageRecord:
        """One stage by id (``KeyError`` if there is none)."""
        try:
            return self._stages[stage_id]
        except KeyError:
            raise KeyError(f"no stage with id {stage_id} in {self.path}") from None

    def stage_by_index(self, index: int) -> StageRecord:
        """One stage by its index (``KeyError`` if there is none)."""
        for stage in self._stages.values():
            if stage.index == index:
                return stage
        raise KeyError(f"no stage with index {index} in {self.path}")

    def stages(self) -> list[StageRecord]:
        """All stages in index order."""
        return sorted(self._stages.values(), key=lambda s: s.index)

    # ----------------------------------------------------------------------- experiments
    def plan_experiments(self, stage_id: int,
                         requests: Sequence[ExperimentRequest]) -> list[ExperimentRecord]:
        """Make sure every request of a stage is planned; return their records in order.

        Raises
        ------
        InputError
            When a key exists with a different request or in another stage.
        ValueError
            When ``requests`` repeats a key.
        """
        keys = [r.key for r in requests]
        if len(set(keys)) != len(keys):
            raise ValueError("plan_experiments: duplicate experiment keys")
        self.stage(stage_id)
        texts = [dump_json(r.to_dict(), ordered=True) for r in requests]
        for request, text in zip(requests, texts, strict=True):  # all or nothing: check first
            eid = self._by_key.get(request.key)
            if eid is not None and (self._experiments[eid].stage_id != stage_id
                                    or self._requests[eid] != text):
                raise InputError(
                    f"store {self.path}: experiment {request.key} was planned with a "
                    "different request; the campaign changed since the store was written, "
                    "start a new store")
        now = self._now()
        for seq, (request, text) in enumerate(zip(requests, texts, strict=True)):
            if request.key in self._by_key:
                continue
            eid = len(self._experiments) + 1
            self._experiments[eid] = ExperimentRecord(
                id=eid, stage_id=stage_id, seq=seq, key=request.key,
                request=ExperimentRequest.from_dict(load_json(text)), status="pending",
                y=None, y_axes=None, metrics={}, message="", attempts=0, has_traces=False,
                created_at=now, started_at=None, finished_at=None)
            self._by_key[request.key] = eid
            self._requests[eid] = text
        return [self.experiment(k) for k in keys]

    def _get(self, experiment_id: int) -> ExperimentRecord:
        try:
            return self._experiments[experiment_id]
        except KeyError:
            raise KeyError(f"no experiment with id {experiment_id} in {self.path}") from None

    def experiment(self, key: str) -> ExperimentRecord:
        """One experiment by key (``KeyError`` if there is none)."""
        eid = self._by_key.get(key)
        if eid is None:
            raise KeyError(f"no experiment {key!r} in {self.path}")
        return self._experiments[eid]

    def experiments(self, stage_id: int | None = None,
                    status: str | Sequence[str] | None = None) -> list[ExperimentRecord]:
        """Experiments in stage order, then plan order."""
        wanted = None if status is None else ({status} if isinstance(status, str)
                                              else set(status))
        out = [e for e in self._experiments.values()
               if (stage_id is None or e.stage_id == stage_id)
               and (wanted is None or e.status in wanted)]
        return sorted(out, key=lambda e: (self._stages[e.stage_id].index, e.seq))

    def counts(self) -> dict[str, int]:
        """Number of experiments in each status (every status present, zeros included)."""
        counts = dict.fromkeys(_schema.EXPERIMENT_STATUSES, 0)
        for e in self._experiments.values():
            counts[e.status] += 1
        return counts

    def _move(self, ids: Sequence[int], old: str, new: str, verb: str) -> list[ExperimentRecord]:
        for eid in ids:  # all or nothing
            e = self._get(eid)
            if e.status != old:
                raise StoreStateError(f"cannot {verb} experiment {e.key}: it is {e.status}, "
                                      f"not {old}")
        for eid in ids:
            e = self._experiments[eid]
            self._experiments[eid] = (replace(e, status="running", started_at=None)
                                      if new == "running" else replace(e, status=new))
        return [self._experiments[eid] for eid in ids]

    def claim(self, ids: Sequence[int]) -> list[ExperimentRecord]:
        """Mark pending experiments *running* (all or nothing)."""
        return self._move(ids, "pending", "running", "claim")

    def release(self, ids: Sequence[int]) -> list[ExperimentRecord]:
        """Return running experiments to *pending* without a result."""
        return self._move(ids, "running", "pending", "release")

    def started_many(self, starts: Mapping[int, datetime]) -> None:
        """Claimed experiments started: ``attempts += 1`` and their start times."""
        for eid in starts:
            e = self._get(eid)
            if e.status != "running":
                raise StoreStateError(f"experiment {e.key} is {e.status}; claim it before it "
                                      "starts")
        for eid, at in starts.items():
            e = self._experiments[eid]
            self._experiments[eid] = replace(e, attempts=e.attempts + 1,
                                             started_at=at.isoformat())

    def record(self, experiment_id: int, outcome: ExperimentOutcome) -> ExperimentRecord:
        """Commit the outcome of a running experiment; it is final.

        Raises
        ------
        StoreStateError
            When the experiment is finished already or was not claimed.
        """
        e = self._get(experiment_id)
        if e.status in _schema.FINISHED:
            raise StoreStateError(f"experiment {e.key} is {e.status} already; finished "
                                  "experiments are immutable")
        if e.status != "running":
            raise StoreStateError(f"experiment {e.key} is {e.status}; claim it before recording")
        now = self._now()
        if e.started_at is None:
            e = replace(e, attempts=e.attempts + 1, started_at=now)
        arrays = trace_arrays(outcome.traces)
        if arrays is not None:  # the store's own copy: the caller may reuse its arrays
            self._traces[experiment_id] = {name: a.copy() for name, a in arrays.items()}
        self._experiments[experiment_id] = replace(
            e, status=outcome.status, y=None if outcome.y is None else float(outcome.y),
            y_axes=_json(outcome.y_axes), metrics=_json(outcome.metrics) or {},
            message=outcome.message, has_traces=arrays is not None, finished_at=now)
        return self._experiments[experiment_id]

    def traces(self, experiment_id: int) -> dict[str, np.ndarray]:
        """The traces recorded with an experiment (empty dict when there are none)."""
        self._get(experiment_id)
        return {name: a.copy() for name, a in self._traces.get(experiment_id, {}).items()}
