"""The campaign engine: a campaign's studies, one after another, on one store (docs/campaigns.md).

The engine runs the procedure the campaign file describes (:mod:`taguchi_tune.campaign.procedure`:
Design of Experiment I on each group's representative axis, then optionally Design of
Experiment II on all axes together, Sections 4 and 5 of the paper). Each study goes through the
one study loop (:class:`~taguchi_tune.campaign.loop.StudyLoop`: a baseline measurement, then
batch after batch from its strategy until it says stop; the keys, the safety limits, the bounds
and grid check, retries and the reading of the response are the loop's). The engine never knows
which strategy runs: it stores each decision on the batch it concludes, and at the end the
summary.

The store is any :class:`~taguchi_tune.campaign.storage.Store`: the campaign's SQLite file, or
an :class:`~taguchi_tune.campaign.memory_store.InMemoryStore`. Because every decision is derived
from stored results only, running the engine again on the same store (``resume``) skips what is
done, runs what is missing, and on a deterministic backend ends with exactly the result of an
uninterrupted run. A batch that yields no measurement at all stops the campaign
(:class:`CampaignFailed`) with the experiments' own messages: no measurement, no result.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from taguchi_tune.backends.base import ExperimentBackend
from taguchi_tune.campaign._records import ExperimentRecord
from taguchi_tune.campaign.config import CampaignConfig
from taguchi_tune.campaign.loop import (
    CampaignFailed,
    LoopSettings,
    StudyLoop,
    response_of,
)
from taguchi_tune.campaign.procedure import Study, StudyOutcome, run_procedure
from taguchi_tune.campaign.progress import Progress, QuietProgress
from taguchi_tune.campaign.storage import Store
from taguchi_tune.campaign.summary import build_summary
from taguchi_tune.tuning.base import Batch, Decision, DecisionRecord, History, Measured

__all__ = ["CampaignEngine", "CampaignFailed", "StudyOutcome", "loop_settings", "response_of"]


def loop_settings(config: CampaignConfig, **more: Any) -> LoopSettings:
    """The loop's settings from a campaign: its safety limits, retries, response and units."""
    return LoopSettings(safety=config.safety.limits(), retries=config.retries,
                        response=config.quality.response, units=dict(config.units),
                        rest_trips=config.safety.not_at_rest == "trip", **more)


class CampaignEngine:
    """Run (or resume) a campaign on a store with a backend.

    Parameters
    ----------
    config
        The validated campaign.
    store
        The campaign's store, opened for writing: the SQLite file
        (:class:`~taguchi_tune.campaign.store.CampaignStore`) or one in memory.
    backend
        Runs the experiments.
    progress
        Progress reporter (the command line's, or :class:`QuietProgress`).
    """

    def __init__(self, config: CampaignConfig, store: Store,
                 backend: ExperimentBackend, progress: Progress | None = None) -> None:
        self.config = config
        self.store = store
        self.backend = backend
        if backend.deterministic:
            # A result lost to a power cut is recomputed identically: no disk sync per result.
            store.set_durability("process")
        self.progress = progress or QuietProgress()
        self.loop = self._new_loop()

    def _new_loop(self) -> StudyLoop:
        return StudyLoop(self.store, self.backend, loop_settings(self.config), self.progress,
                         on_decision=self._decided)

    def _decided(self, stage_index: Sequence[int], history: History, d: Decision) -> None:
        self._store_decision(stage_index, history, d.batch, d.record, d.analysis)
        self.progress.note(d.record.describe())

    def measure(self, study: Study, batch: Batch, parent: int | None,
                reference: Mapping[str, np.ndarray] | None = None
                ) -> tuple[int, Measured, list[ExperimentRecord]]:
        """Run one batch of a study (:meth:`StudyLoop.measure`)."""
        return self.loop.measure(study.spec, batch, parent, reference)

    def run_study(self, study: Study) -> StudyOutcome:
        """Baseline, then the strategy's batches until it stops (:meth:`StudyLoop.run_study`)."""
        return self.loop.run_study(study)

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

    # ----------------------------------------------------------------------------- the run
    def run(self) -> dict[str, Any]:
        """Run the campaign to its end (or continue it); return the summary document.

        Raises
        ------
        CampaignFailed
            When a measurement gave no result (the store is marked failed with the reason).
        """
        self.loop = self._new_loop()
        self.store.set_backend(self.backend.describe())
        try:
            done = run_procedure(self.config, self.run_study)
            doe1, doe2 = done["doe1"], done["doe2"]
        except CampaignFailed as exc:
            self.loop.elapsed()
            self.store.set_failure(str(exc))
            raise
        except BaseException:
            self.loop.elapsed()
            raise
        self.loop.elapsed()
        summary = build_summary(self.config, doe1, doe2, self.store,
                                backend=self.backend.describe())
        self.store.set_summary(summary)
        self.store.set_campaign_status("complete")
        self.progress.close()
        return summary
