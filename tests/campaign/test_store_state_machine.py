"""Random sequences of store operations against a plain model of the experiment state machine.

Hypothesis drives claim / release / record / reopen / replan in any order; after every step the
store must agree with the model (status, attempts, y), every refusal must be the documented
one, and a refused call must change nothing.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import hypothesis.strategies as st
from hypothesis import HealthCheck, settings
from hypothesis.stateful import RuleBasedStateMachine, invariant, rule

from taguchi_tune.backends import ExperimentOutcome, ExperimentRequest
from taguchi_tune.campaign.store import CampaignStore, StoreStateError

N = 5
FINAL = ("done", "failed", "tripped")


def request(i: int) -> ExperimentRequest:
    return ExperimentRequest(key=f"e{i}", axes=("M5",), gains={"M5": {"KP": 40.0 + i}},
                             noise={"feedrate": 1350.0})


class StoreMachine(RuleBasedStateMachine):
    def __init__(self) -> None:
        super().__init__()
        self.tmp = tempfile.TemporaryDirectory()
        self.path = Path(self.tmp.name) / "s.sqlite"
        self.store = CampaignStore.create(self.path, "sm", {}, "")
        self.stage = self.store.add_stage(0, "s", "doe1", {})
        self.ids = [r.id for r in self.store.plan_experiments(self.stage, [request(i) for i in
                                                                          range(N)])]
        self.status = ["pending"] * N
        self.attempts = [0] * N
        self.y: list[float | None] = [None] * N

    @rule(i=st.integers(0, N - 1))
    def claim(self, i: int) -> None:
        if self.status[i] == "pending":
            self.store.claim([self.ids[i]])
            self.store.started(self.ids[i])  # the engine's sequence: reserve, then start
            self.status[i] = "running"
            self.attempts[i] += 1
        else:
            try:
                self.store.claim([self.ids[i]])
            except StoreStateError:
                return
            raise AssertionError("claimed a non-pending experiment")

    @rule(i=st.integers(0, N - 1))
    def release(self, i: int) -> None:
        try:
            self.store.release([self.ids[i]])
        except StoreStateError:
            assert self.status[i] != "running"
            return
        assert self.status[i] == "running"
        self.status[i] = "pending"

    @rule(i=st.integers(0, N - 1), status=st.sampled_from(FINAL),
          y=st.floats(0.0, 1.0, allow_nan=False))
    def record(self, i: int, status: str, y: float) -> None:
        outcome = ExperimentOutcome(
            status, y=y if status == "done" else None, message="" if status == "done" else "why"
        )
        try:
            self.store.record(self.ids[i], outcome)
        except StoreStateError:
            assert self.status[i] != "running"
            return
        assert self.status[i] == "running"
        self.status[i] = status
        self.y[i] = outcome.y

    @rule()
    def crash_and_reopen(self) -> None:
        # Like kill -9: the connection and lock go away without any cleanup call.
        self.store.close()
        self.store = CampaignStore.open(self.path)
        recovered = [i for i in range(N) if self.status[i] == "running"]
        assert self.store.recovered == tuple(f"e{i}" for i in recovered)
        for i in recovered:
            self.status[i] = "pending"

    @rule()
    def replan(self) -> None:
        records = self.store.plan_experiments(self.stage, [request(i) for i in range(N)])
        assert [r.id for r in records] == self.ids

    @invariant()
    def store_matches_model(self) -> None:
        records = self.store.experiments()
        assert [r.status for r in records] == self.status
        assert [r.attempts for r in records] == self.attempts
        assert [r.y for r in records] == self.y
        for r in records:
            assert (r.finished_at is not None) == (r.status in FINAL)

    def teardown(self) -> None:
        self.store.close()
        self.tmp.cleanup()


StoreMachine.TestCase.settings = settings(
    max_examples=25, stateful_step_count=15, deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
TestStoreStateMachine = StoreMachine.TestCase
