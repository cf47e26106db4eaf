"""What the study loop and the campaign engine ask of a store (docs/store.md, "The Store protocol").

:class:`Store` is the small interface the loop (:mod:`taguchi_tune.campaign.loop`) and the engine
(:mod:`taguchi_tune.campaign.engine`) call, in the manner of Optuna's ``BaseStorage``: plan a
stage's experiments under deterministic keys, claim them, say when they started, commit each
outcome, read records back. Two stores satisfy it and pass one conformance suite
(``tests/campaign/test_store_conformance.py``):

* :class:`~taguchi_tune.campaign.store.CampaignStore`: the crash-proof SQLite file of a campaign;
* :class:`~taguchi_tune.campaign.memory_store.InMemoryStore`: the same contract in memory, for
  runs that need no file (each task of a comparison study, docs/results.md).

The contract both keep: planning is idempotent (an existing key with the same request is
returned untouched, another request is refused); the experiment state machine
``pending -> running -> done | failed | tripped`` is enforced and finished experiments are
immutable; records come back in stage order, then plan order.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from datetime import datetime
from typing import Any, Protocol, runtime_checkable

import numpy as np

from taguchi_tune.backends.base import ExperimentOutcome, ExperimentRequest
from taguchi_tune.campaign._records import CampaignRecord, ExperimentRecord, StageRecord

__all__ = ["Store"]


@runtime_checkable
class Store(Protocol):
    """The store a study loop runs on (docs/store.md).

    Attributes
    ----------
    path : str
        Where the store lives (a file, or a name for an in-memory store); messages name it.
    """

    path: str

    # -------------------------------------------------------------------------- campaign
    def campaign(self) -> CampaignRecord:
        """The campaign: name, configuration, status, summary, elapsed time, backend."""
        ...

    def set_durability(self, level: str) -> None:
        """``"power"`` or ``"process"``: how far each commit is made durable."""
        ...

    def set_campaign_status(self, status: str) -> None:
        """``"running"``, ``"complete"`` or ``"failed"``."""
        ...

    def set_failure(self, reason: str) -> None:
        """Mark the campaign failed with the reason."""
        ...

    def set_backend(self, description: Any) -> None:
        """Keep the backend's description."""
        ...

    def add_elapsed(self, seconds: float) -> None:
        """Add working time to the campaign's elapsed time."""
        ...

    def set_summary(self, document: Any) -> None:
        """Keep the campaign's summary document."""
        ...

    # ---------------------------------------------------------------------------- stages
    def add_stage(self, index: int, name: str, kind: str, plan: Any, *, study: str = "",
                  parent: int | None = None) -> int:
        """Add the stage at ``index`` or find it with the same content; return its id."""
        ...

    def update_stage(self, stage_id: int, *, analysis: Any = None, decision: Any = None,
                     confirmation: Any = None, status: str | None = None) -> StageRecord:
        """Set the given documents and status of a stage (``None`` leaves a field)."""
        ...

    def stage(self, stage_id: int) -> StageRecord:
        """One stage by id (``KeyError`` if none)."""
        ...

    def stage_by_index(self, index: int) -> StageRecord:
        """One stage by its index in the campaign (``KeyError`` if none)."""
        ...

    def stages(self) -> list[StageRecord]:
        """Every stage in index order."""
        ...

    # ----------------------------------------------------------------------- experiments
    def plan_experiments(self, stage_id: int,
                         requests: Sequence[ExperimentRequest]) -> list[ExperimentRecord]:
        """Make sure every request is planned (idempotent); return their records in order."""
        ...

    def experiment(self, key: str) -> ExperimentRecord:
        """One experiment by key (``KeyError`` if none)."""
        ...

    def experiments(self, stage_id: int | None = None,
                    status: str | Sequence[str] | None = None) -> list[ExperimentRecord]:
        """Experiments in stage order, then plan order, optionally of one stage or status."""
        ...

    def counts(self) -> dict[str, int]:
        """Number of experiments in each status (zeros included)."""
        ...

    def claim(self, ids: Sequence[int]) -> list[ExperimentRecord]:
        """Pending -> running, all or nothing."""
        ...

    def release(self, ids: Sequence[int]) -> list[ExperimentRecord]:
        """Running -> pending without a result."""
        ...

    def started_many(self, starts: Mapping[int, datetime]) -> None:
        """Claimed experiments started: ``attempts += 1`` and their start times."""
        ...

    def record(self, experiment_id: int, outcome: ExperimentOutcome) -> ExperimentRecord:
        """Commit the final outcome of a running experiment."""
        ...

    def traces(self, experiment_id: int) -> dict[str, np.ndarray]:
        """The traces recorded with an experiment (empty when none)."""
        ...
