"""The one study loop (docs/campaigns.md, "Studies and strategies"): what a campaign, a
comparison task and the strategies' tests all go through — the key scheme, the safety limits,
retries, the bounds and grid check, the budget — and the engine on either store."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from paper_campaign import analytic_paper_text
from strategy_study import SPEC, START, PlantBackend, plant, strategy

from taguchi_tune.backends.base import ExperimentBackend, ExperimentOutcome
from taguchi_tune.campaign.config import campaign_from_dict
from taguchi_tune.campaign.engine import CampaignEngine
from taguchi_tune.campaign.loop import LoopSettings, StudyLoop
from taguchi_tune.campaign.memory_store import InMemoryStore
from taguchi_tune.campaign.procedure import Study
from taguchi_tune.campaign.session import make_backend, start_campaign
from taguchi_tune.errors import RuntimeFailure
from taguchi_tune.tuning.base import Batch, Candidate, History, Proposal, Strategy


def study(s: Strategy) -> Study:
    return Study(SPEC, START, "S start", "s/initial", s)


class Traced(PlantBackend):
    """The plant, logging one trace per run (its feedrate, so each key's trace is its own)."""

    def iter_results(self, requests):
        for i, o in super().iter_results(requests):
            yield i, ExperimentOutcome(o.status, y=o.y, message=o.message,
                                       traces={"t": np.arange(3.0),
                                               "X.command": np.full(3, requests[i].noise[
                                                   "feedrate"])})


def test_keys_safety_and_traces_of_every_experiment():
    store = InMemoryStore()
    settings = LoopSettings(safety={"following_error_limit": 3.0}, key_prefix="rep2/")
    outcome = StudyLoop(store, Traced(), settings).run_study(study(strategy(max_stages=1)))
    history = outcome.history
    assert history.start_keys == ("rep2/s/initial/n1", "rep2/s/initial/n2", "rep2/s/initial/n3")
    stage, confirmation = history.batches
    assert stage.keys[:4] == ("rep2/s/s1/r1/n1", "rep2/s/s1/r1/n2", "rep2/s/s1/r1/n3",
                              "rep2/s/s1/r2/n1")
    assert len(stage.keys) == 27 and len(confirmation.keys) == 3
    records = store.experiments()
    assert [r.key for r in records] == [*history.start_keys, *stage.keys, *confirmation.keys]
    assert all(r.request.safety == {"following_error_limit": 3.0} for r in records)
    # Measured.y is the stored response, in the order of its keys.
    assert stage.y["X"].ravel().tolist() == [store.experiment(k).y for k in stage.keys]
    trace = history.traces("rep2/s/s1/r2/n3")
    np.testing.assert_array_equal(trace["X.command"], np.full(3, SPEC.noise_levels[2]))


class FailsOnce(PlantBackend):
    """Every experiment fails on its first attempt and runs on its second."""

    def __init__(self) -> None:
        super().__init__(plant)
        self.seen: set[str] = set()

    def iter_results(self, requests):
        for i, r in enumerate(requests):
            if r.key not in self.seen:
                self.seen.add(r.key)
                yield i, ExperimentOutcome.failed("drive not ready")
            else:
                yield i, ExperimentOutcome("done", y=plant(r.gains["X"], r.noise["feedrate"]))


@pytest.mark.parametrize(("retries", "status", "attempts"), [(1, "done", 2), (0, "failed", 1)])
def test_failed_experiments_are_retried_up_to_the_campaigns_retries(retries, status, attempts):
    store = InMemoryStore()
    loop = StudyLoop(store, FailsOnce(), LoopSettings(retries=retries))
    batch = Batch("stage", "S stage 1", "s/s1", (Candidate(START, "r1"),))
    if status == "failed":
        with pytest.raises(RuntimeFailure, match="no experiment gave a measurement"):
            loop.measure(SPEC, batch)
    else:
        loop.measure(SPEC, batch)
    assert {(r.status, r.attempts) for r in store.experiments()} == {(status, attempts)}


class OffGrid(Strategy):
    def propose(self, history: History) -> Proposal:
        gains = {"X": dict(START["X"], Pgain=30.25)}  # Pgain's resolution is 0.5
        return Proposal(Batch("stage", "S stage 1", "s/s1", (Candidate(gains, "r1"),)))

    def result(self, history):
        return history.start


def test_a_candidate_off_its_grid_never_reaches_the_backend():
    store = InMemoryStore()
    with pytest.raises(RuntimeFailure, match="X.Pgain = 30.25 is outside its bounds or grid"):
        StudyLoop(store, PlantBackend()).run_study(study(OffGrid()))
    assert [r.key for r in store.experiments()] == ["s/initial/n1", "s/initial/n2",
                                                    "s/initial/n3"]


def test_the_budget_stops_a_study_before_a_batch_that_would_exceed_it():
    # Baseline 3 + stage 27 + confirmation 3 + stage 27 = 60; its confirmation would make 63.
    store = InMemoryStore()
    loop = StudyLoop(store, PlantBackend(), LoopSettings(budget=62))
    outcome = loop.run_study(study(strategy(max_stages=4, min_gain_db=0.0)))
    assert outcome.stop_reason == "study budget reached"
    assert outcome.machine_runs == 57 and len(outcome.history.batches) == 3
    assert len(store.experiments()) == 60


def test_the_engine_runs_on_either_store_with_the_same_result(tmp_path: Path):
    path = tmp_path / "c.toml"
    path.write_text(analytic_paper_text(**{"max_stages = 4": "max_stages = 2",
                                           'mode = "both"': 'mode = "paper"',
                                           "stages = 2": "stages = 1"}))
    on_file = start_campaign(path, tmp_path / "c.sqlite")
    config = campaign_from_dict(tomllib.loads(path.read_text()))
    backend: ExperimentBackend = make_backend(config, tmp_path / "m.sqlite")
    memory = InMemoryStore(config.name, config.model_dump(mode="json"))
    in_memory = CampaignEngine(config, memory, backend).run()
    assert memory.campaign().status == "complete"
    drop = {"elapsed_s"}
    assert {k: v for k, v in in_memory.items() if k not in drop} == \
        {k: v for k, v in on_file.items() if k not in drop}
