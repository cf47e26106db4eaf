"""One conformance suite for every :class:`~taguchi_tune.campaign.storage.Store` (docs/store.md).

After Optuna's storage tests (``tests/storages_tests/test_storages.py``: every test parametrised
over the storage modes), each test here runs on the SQLite store and on the in-memory store:
the contract the study loop relies on, identical for both. What only the file can do (locks,
recovery after a crash, triggers, schema versions) stays in ``test_store*.py``.
"""

from __future__ import annotations

from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
from store_clock import FakeClock

from taguchi_tune.backends import ExperimentOutcome, ExperimentRequest
from taguchi_tune.campaign.memory_store import InMemoryStore
from taguchi_tune.campaign.storage import Store
from taguchi_tune.campaign.store import CampaignStore, StoreStateError
from taguchi_tune.errors import InputError

STORE_MODES = ["sqlite", "memory"]




@pytest.fixture(params=STORE_MODES)
def store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Store]:
    config = {"axes": ["M5"], "seed": 3}
    if request.param == "sqlite":
        s = CampaignStore.create(tmp_path / "c.sqlite", "m5", config, "seed = 3\n",
                                 clock=FakeClock())
        yield s
        s.close()
    else:
        yield InMemoryStore("m5", config, "seed = 3\n", clock=FakeClock())


def request_(i: int, kp: float = 40.0, feedrate: float = 1350.0) -> ExperimentRequest:
    return ExperimentRequest(key=f"doe1/M5/s1/r{i}/n1", axes=("M5",),
                             gains={"M5": {"KP": kp + i, "KI": 1.0}},
                             noise={"feedrate": feedrate}, safety={"following_error_limit": 3.0})


def planned(store: Store, n: int = 3):
    stage = store.add_stage(0, "DOE-I M5 stage 1", "stage", {"array": "L9", "windows": [1, 2]},
                            study="doe1/M5")
    return stage, store.plan_experiments(stage, [request_(i) for i in range(n)])


def test_both_satisfy_the_protocol(store):
    assert isinstance(store, Store)


def test_the_campaign_record(store):
    c = store.campaign()
    assert (c.name, c.config, c.source_text, c.status) == ("m5", {"axes": ["M5"], "seed": 3},
                                                           "seed = 3\n", "running")
    assert (c.summary, c.failure, c.elapsed_s, c.backend) == (None, None, 0.0, None)
    store.add_elapsed(1.5)
    store.add_elapsed(-4)  # a clock that went back adds nothing
    store.add_elapsed(2.0)
    store.set_backend({"name": "simulator", "units": ("counts",)})
    store.set_summary({"complete": True, "sn": np.float64(31.5)})
    c = store.campaign()
    assert c.elapsed_s == 3.5
    assert c.backend == {"name": "simulator", "units": ["counts"]}  # as JSON gives it back
    assert c.summary == {"complete": True, "sn": 31.5}
    assert c.updated_at > c.created_at
    store.set_failure("doe1/M5/s1/r1/n1: drive fault")
    assert (store.campaign().status, store.campaign().failure) == ("failed",
                                                                   "doe1/M5/s1/r1/n1: drive fault")
    store.set_campaign_status("complete")
    assert store.campaign().status == "complete"
    with pytest.raises(ValueError, match="campaign status"):
        store.set_campaign_status("finished")
    store.set_durability("process")
    with pytest.raises(ValueError, match="durability"):
        store.set_durability("fast")


def test_stages_are_planned_once_and_a_changed_one_is_refused(store):
    first = store.add_stage(0, "DOE-I M5 initial gains", "baseline", {"gains": {"KP": 1}},
                            study="doe1/M5")
    second = store.add_stage(1, "DOE-I M5 stage 1", "stage", {"array": "L9"}, study="doe1/M5",
                             parent=None)
    third = store.add_stage(2, "DOE-I M5 stage 1 confirmation", "confirmation", {},
                            study="doe1/M5", parent=1)
    assert len({first, second, third}) == 3
    assert store.add_stage(1, "DOE-I M5 stage 1", "stage", {"array": "L9"},
                           study="doe1/M5") == second
    with pytest.raises(InputError, match="stage 1 was planned as 'DOE-I M5 stage 1'"):
        store.add_stage(1, "DOE-I M5 stage 1", "stage", {"array": "L27"})
    assert [s.index for s in store.stages()] == [0, 1, 2]
    s = store.stage_by_index(2)
    assert (s.id, s.name, s.kind, s.study, s.parent, s.plan, s.status) == (
        third, "DOE-I M5 stage 1 confirmation", "confirmation", "doe1/M5", 1, {}, "planned")
    assert store.stage(second).plan == {"array": "L9"}
    with pytest.raises(KeyError):
        store.stage_by_index(7)
    with pytest.raises(KeyError):
        store.stage(999)


def test_update_stage_sets_only_what_is_given(store):
    stage, _ = planned(store)
    store.update_stage(stage, analysis={"sn": [1.0, 2.0]}, status="running")
    store.update_stage(stage, decision={"adopted": True, "levels": (1, 2)})
    s = store.update_stage(stage, status="done")
    assert (s.analysis, s.decision, s.confirmation, s.status) == (
        {"sn": [1.0, 2.0]}, {"adopted": True, "levels": [1, 2]}, None, "done")
    with pytest.raises(ValueError, match="stage status"):
        store.update_stage(stage, status="finished")
    with pytest.raises(KeyError):
        store.update_stage(999, status="done")


def test_planning_is_idempotent_keeps_order_and_refuses_changes(store):
    stage, records = planned(store)
    assert [r.key for r in records] == [f"doe1/M5/s1/r{i}/n1" for i in range(3)]
    assert [r.seq for r in records] == [0, 1, 2]
    assert records[1].request == request_(1)
    assert [(r.status, r.attempts, r.has_traces) for r in records] == [("pending", 0, False)] * 3
    again = store.plan_experiments(stage, [request_(i) for i in range(4)])
    assert [r.id for r in again[:3]] == [r.id for r in records]
    assert again[3].seq == 3 and again[3].status == "pending"
    with pytest.raises(InputError, match="r1/n1 was planned with a different request"):
        store.plan_experiments(stage, [request_(0), request_(1, kp=60.0)])
    other = store.add_stage(1, "DOE-I M5 stage 2", "stage", {})
    with pytest.raises(InputError, match="different request"):
        store.plan_experiments(other, [request_(0)])
    with pytest.raises(ValueError, match="duplicate"):
        store.plan_experiments(other, [request_(9), request_(9)])
    assert len(store.experiments()) == 4  # nothing half-planned


def test_the_state_machine_and_immutable_results(store):
    _, records = planned(store)
    ids = [r.id for r in records]
    with pytest.raises(StoreStateError, match="claim it before recording"):
        store.record(ids[0], ExperimentOutcome("done", y=0.05))
    with pytest.raises(StoreStateError, match="claim it before it starts"):
        store.started_many({ids[0]: datetime(2001, 1, 1, tzinfo=UTC)})
    claimed = store.claim(ids)
    assert [(r.status, r.attempts, r.started_at) for r in claimed] == [("running", 0, None)] * 3
    with pytest.raises(StoreStateError, match="it is running, not pending"):
        store.claim([ids[0]])
    store.started_many({ids[0]: datetime(2001, 1, 1, tzinfo=UTC)})
    r0 = store.experiment(records[0].key)
    assert (r0.attempts, r0.started_at) == (1, "2001-01-01T00:00:00+00:00")
    store.record(ids[0], ExperimentOutcome("done", y=0.05))
    store.record(ids[1], ExperimentOutcome.failed("timed out after 5 s"))
    r2 = store.record(ids[2], ExperimentOutcome("tripped", message="following error 3.1 > 3"))
    # Nobody said when it started: it started when its result came.
    assert r2.attempts == 1 and r2.started_at is not None and r2.finished_at is not None
    for i in ids:
        with pytest.raises(StoreStateError, match="immutable"):
            store.record(i, ExperimentOutcome("done", y=0.01))
        with pytest.raises(StoreStateError):
            store.claim([i])
        with pytest.raises(StoreStateError):
            store.release([i])
    assert [(r.status, r.y, r.message) for r in store.experiments()] == [
        ("done", 0.05, ""), ("failed", None, "timed out after 5 s"),
        ("tripped", None, "following error 3.1 > 3")]
    assert all(r.finished for r in store.experiments())


def test_claim_is_all_or_nothing_and_release_keeps_attempts(store):
    _, records = planned(store)
    store.claim([records[1].id])
    with pytest.raises(StoreStateError):
        store.claim([records[0].id, records[1].id])
    assert store.experiment(records[0].key).status == "pending"
    store.started_many({records[1].id: datetime(2001, 1, 1, tzinfo=UTC)})
    (back,) = store.release([records[1].id])
    assert (back.status, back.attempts) == ("pending", 1)
    (again,) = store.claim([records[1].id])
    assert (again.status, again.attempts, again.started_at) == ("running", 1, None)


def test_outcomes_round_trip_as_json_and_traces_exactly(store):
    stage = store.add_stage(0, "DOE-II stage 1", "stage", {})
    req = ExperimentRequest(key="doe2/paper/s1/r1/n1", axes=("M1", "M2"), mode="machine",
                            gains={"M1": {"KF": 300, "KP": 70}, "M2": {"KP": 60, "KF": 3}},
                            noise={"feedrate_m_per_min": 0.6}, extra={"path": "fig11"})
    (rec,) = store.plan_experiments(stage, [req])
    assert rec.request == req and list(rec.request.gains["M1"]) == ["KF", "KP"]
    store.claim([rec.id])
    traces = {"t": np.linspace(0, 1, 7), "M1.command": np.arange(7, dtype=np.int32),
              "m": np.ones((2, 3), dtype=np.float32)}
    out = ExperimentOutcome("done", y_axes={"M1": 0.02, "M2": 0.04},
                            metrics={"max": np.float64(1.5), "nan": float("nan"),
                                     "per_axis": {"M1": 1, "M2": 2}}, traces=traces)
    rec = store.record(rec.id, out)
    assert rec.y == pytest.approx(0.03) and rec.y_axes == {"M1": 0.02, "M2": 0.04}
    assert rec.y_of("M2") == 0.04 and rec.y_of("M3") is None
    assert rec.metrics == {"max": 1.5, "nan": None, "per_axis": {"M1": 1, "M2": 2}}
    assert rec.has_traces and store.experiment(req.key).has_traces
    back = store.traces(rec.id)
    assert list(back) == list(traces)
    for name, values in traces.items():
        assert back[name].dtype == values.dtype and back[name].shape == values.shape
        np.testing.assert_array_equal(back[name], values)
    # What was recorded is the store's: neither the caller's arrays nor a read alias it.
    kept = {name: values.copy() for name, values in traces.items()}
    traces["t"][0] = 99.0
    back["m"][0, 0] = 99.0
    again = store.traces(rec.id)
    for name, values in kept.items():
        np.testing.assert_array_equal(again[name], values)


def test_experiments_in_stage_then_plan_order_with_filters_and_counts(store):
    late = store.add_stage(1, "DOE-I M5 stage 2", "stage", {})
    early = store.add_stage(0, "DOE-I M5 stage 1", "stage", {})
    b = store.plan_experiments(late, [request_(5), request_(4)])
    a = store.plan_experiments(early, [request_(1), request_(0)])
    assert [r.key for r in store.experiments()] == [r.key for r in (*a, *b)]
    assert [r.key for r in store.experiments(stage_id=late)] == [r.key for r in b]
    store.claim([a[0].id, b[1].id])
    store.record(b[1].id, ExperimentOutcome("done", y=0.1))
    assert [r.key for r in store.experiments(status="pending")] == [a[1].key, b[0].key]
    assert [r.key for r in store.experiments(status=("running", "done"))] == [a[0].key,
                                                                             b[1].key]
    assert store.counts() == {"pending": 2, "running": 1, "done": 1, "failed": 0, "tripped": 0}
    assert store.traces(b[1].id) == {}
    with pytest.raises(KeyError):
        store.experiment("doe1/M5/s9/r1/n1")
    with pytest.raises(KeyError):
        store.traces(999)
