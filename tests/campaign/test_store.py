"""The campaign store in one process: state machine, immutability, idempotent planning, files."""

from __future__ import annotations

import csv
import json
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from store_clock import FakeClock

from taguchi_tune.backends import ExperimentOutcome, ExperimentRequest
from taguchi_tune.campaign.store import CampaignStore, StoreStateError
from taguchi_tune.errors import InputError, RuntimeFailure

FIXTURES = Path(__file__).parents[1] / "fixtures"


def request(i: int, feedrate: float = 1350.0, kp: float | None = None) -> ExperimentRequest:
    gains = {"M5": {"KP": 40.0 + i if kp is None else kp, "KI": 1, "KL": 500, "KF": 100}}
    return ExperimentRequest(
        key=f"doe1/M5/s1/r{i}", axes=("M5",), gains=gains, noise={"feedrate": feedrate}
    )




@pytest.fixture
def store(tmp_path: Path):
    s = CampaignStore.create(
        tmp_path / "c.sqlite", "m5", {"axes": ["M5"]}, "axes = ['M5']\n", clock=FakeClock()
    )
    yield s
    s.close()


def planned(store: CampaignStore, n: int = 3):
    stage = store.add_stage(0, "DOE-I M5 stage 1", "doe1", {"array": "L9", "windows": [1, 2]})
    return stage, store.plan_experiments(stage, [request(i) for i in range(n)])


def test_create_keeps_campaign_and_source_text(store):
    campaign = store.campaign()
    assert campaign.name == "m5"
    assert campaign.config == {"axes": ["M5"]}
    assert campaign.source_text == "axes = ['M5']\n"
    assert campaign.status == "running"
    assert campaign.created_at == "2000-01-01T00:00:01+00:00"
    store.set_summary({"sn_increase_db": 8.5})
    store.set_campaign_status("complete")
    assert store.campaign().summary == {"sn_increase_db": 8.5}
    assert store.campaign().status == "complete"
    with pytest.raises(ValueError):
        store.set_campaign_status("paused")


def test_create_refuses_an_existing_file(store, tmp_path):
    with pytest.raises(RuntimeFailure):  # the lock is checked first: the store is open
        CampaignStore.create(store.path, "x", {}, "")
    store.close()
    with pytest.raises(InputError, match="already exists") as info:
        CampaignStore.create(store.path, "x", {}, "")
    # The library names no command; the command line shows the hint after the message.
    assert "taguchi-tune" not in str(info.value)
    assert info.value.hint == f"continue it with `taguchi-tune resume {store.path}` or choose " \
        "another --store"


def test_create_leaves_no_temporary_files(store, tmp_path):
    store.close()
    assert sorted(p.name for p in tmp_path.iterdir() if "creating" in p.name) == []


def test_state_machine_pending_running_done(store):
    _, records = planned(store)
    assert [r.status for r in records] == ["pending"] * 3
    assert [r.attempts for r in records] == [0, 0, 0]
    with pytest.raises(StoreStateError, match="claim it before recording"):
        store.record(records[0].id, ExperimentOutcome("done", y=0.05))
    (claimed,) = store.claim([records[0].id])
    # Claimed (reserved) is not started: attempts and the start time wait for the real start.
    assert (claimed.status, claimed.attempts, claimed.started_at) == ("running", 0, None)
    store.started(records[0].id)
    claimed = store.experiment(records[0].key)
    assert (claimed.status, claimed.attempts) == ("running", 1)
    assert claimed.started_at is not None and claimed.finished_at is None
    with pytest.raises(StoreStateError, match="it is running, not pending"):
        store.claim([records[0].id])
    done = store.record(records[0].id, ExperimentOutcome("done", y=0.052, metrics={"max": 3}))
    assert (done.status, done.y, done.metrics) == ("done", 0.052, {"max": 3})
    assert done.finished and done.finished_at > done.started_at


def test_finished_experiments_are_immutable(store):
    _, records = planned(store)
    ids = [r.id for r in records]
    store.claim(ids)
    store.record(ids[0], ExperimentOutcome("done", y=0.05))
    store.record(ids[1], ExperimentOutcome.failed("timed out after 5 s"))
    store.record(ids[2], ExperimentOutcome("tripped", message="following error"))
    for i in ids:
        with pytest.raises(StoreStateError, match="immutable"):
            store.record(i, ExperimentOutcome("done", y=0.01))
        with pytest.raises(StoreStateError):
            store.claim([i])
        with pytest.raises(StoreStateError):
            store.release([i])
    assert [r.status for r in store.experiments()] == ["done", "failed", "tripped"]
    assert store.experiments()[0].y == 0.05


def test_triggers_guard_the_file_even_without_the_api(store):
    _, records = planned(store, 1)
    store.claim([records[0].id])
    store.record(records[0].id, ExperimentOutcome("done", y=0.05))
    store.close()
    conn = sqlite3.connect(store.path)
    with pytest.raises(sqlite3.IntegrityError, match="immutable"):
        conn.execute("UPDATE experiment SET y = 1.0")
    with pytest.raises(sqlite3.IntegrityError, match="immutable"):
        conn.execute("DELETE FROM experiment")
    conn.execute(
        "INSERT INTO experiment (stage_id, seq, key, request_json, status, created_at) "
        "VALUES (1, 9, 'x', '{}', 'pending', 'now')"
    )
    with pytest.raises(sqlite3.IntegrityError, match="illegal experiment state transition"):
        conn.execute("UPDATE experiment SET status = 'done', y = 1, finished_at = 'now' "
                     "WHERE key = 'x'")
    conn.execute("UPDATE experiment SET status = 'running' WHERE key = 'x'")
    with pytest.raises(sqlite3.IntegrityError, match="CHECK"):  # done without y
        conn.execute("UPDATE experiment SET status = 'done', finished_at = 'now' WHERE key = 'x'")
    with pytest.raises(sqlite3.IntegrityError, match="CHECK"):  # finished without a time
        conn.execute("UPDATE experiment SET status = 'failed' WHERE key = 'x'")
    with pytest.raises(sqlite3.IntegrityError, match="illegal experiment state transition"):
        conn.execute("UPDATE experiment SET status = 'nonsense' WHERE key = 'x'")
    conn.rollback()
    conn.close()


def test_a_failed_transaction_changes_nothing(store):
    _, records = planned(store)
    store.claim([records[1].id])
    with pytest.raises(StoreStateError):
        store.claim([records[0].id, records[1].id])  # the second is running: all refused
    assert store.experiment(records[0].key).status == "pending"


def test_plan_is_idempotent_and_keeps_order(store):
    stage, first = planned(store, 3)
    store.claim([first[1].id])
    store.record(first[1].id, ExperimentOutcome("done", y=0.04))
    again = store.plan_experiments(stage, [request(i) for i in range(5)])
    assert [r.key for r in again] == [f"doe1/M5/s1/r{i}" for i in range(5)]
    assert [r.id for r in again[:3]] == [r.id for r in first]
    assert [r.status for r in again] == ["pending", "done", "pending", "pending", "pending"]
    assert again[1].y == 0.04
    assert len(store.experiments()) == 5
    assert store.add_stage(0, "DOE-I M5 stage 1", "doe1", {"array": "L9", "windows": [1, 2]}) \
        == stage


def test_a_changed_request_or_stage_is_an_error(store):
    stage, _ = planned(store, 2)
    with pytest.raises(InputError, match="different request; the campaign changed"):
        store.plan_experiments(stage, [request(0), request(1, kp=99.0)])
    with pytest.raises(InputError, match="stage 0 was planned as 'DOE-I M5 stage 1'"):
        store.add_stage(0, "DOE-I M5 stage 1", "doe1", {"array": "L27"})
    other = store.add_stage(1, "DOE-I M5 stage 2", "doe1", {})
    with pytest.raises(InputError):  # same key, other stage
        store.plan_experiments(other, [request(0)])
    with pytest.raises(ValueError, match="duplicate"):
        store.plan_experiments(other, [request(7), request(7)])


def test_stages_and_updates(store):
    a = store.add_stage(1, "DOE-I M5 stage 2", "doe1", {"n": 2})
    b = store.add_stage(0, "DOE-I M5 stage 1", "doe1", {"n": 1})
    assert [s.index for s in store.stages()] == [0, 1]
    assert [s.id for s in store.stages()] == [b, a]
    updated = store.update_stage(b, analysis={"sn": [23.7]}, status="running")
    assert (updated.analysis, updated.decision, updated.status) == ({"sn": [23.7]}, None, "running")
    updated = store.update_stage(b, decision={"KP": 3}, confirmation={"sn": 30.1}, status="done")
    assert updated.analysis == {"sn": [23.7]}  # None leaves a field unchanged
    assert (updated.decision, updated.confirmation) == ({"KP": 3}, {"sn": 30.1})
    with pytest.raises(ValueError):
        store.update_stage(b, status="finished")
    with pytest.raises(KeyError):
        store.update_stage(999, status="done")


def test_outcome_fields_round_trip(store):
    stage = store.add_stage(0, "DOE-II stage 1", "doe2", {})
    req = ExperimentRequest(
        key="doe2/s1/r1/f1", axes=("M1", "M2"), mode="machine",
        gains={"M1": {"KF": 300, "KP": 70}, "M2": {"KP": 60, "KF": 3}},
        noise={"feedrate_m_per_min": 0.6}, extra={"path": "fig11"},
    )
    (rec,) = store.plan_experiments(stage, [req])
    assert rec.request == req
    assert list(rec.request.gains["M1"]) == ["KF", "KP"]  # the caller's (campaign's) order
    store.claim([rec.id])
    traces = {"t": np.linspace(0, 1, 7), "e": np.arange(7, dtype=np.int32)}
    out = ExperimentOutcome("done", y_axes={"M1": 0.02, "M2": 0.04},
                            metrics={"max": np.float64(1.5), "nan": float("nan")}, traces=traces)
    rec = store.record(rec.id, out)
    assert rec.y == pytest.approx(0.03) and rec.y_axes == {"M1": 0.02, "M2": 0.04}
    assert rec.metrics == {"max": 1.5, "nan": None}
    assert rec.has_traces
    back = store.traces(rec.id)
    np.testing.assert_array_equal(back["t"], traces["t"])
    assert back["e"].dtype == np.int32


def test_experiments_filters_and_counts(store):
    _, records = planned(store, 4)
    store.claim([records[0].id, records[2].id])
    store.record(records[2].id, ExperimentOutcome("done", y=0.1))
    assert [r.key for r in store.experiments(status="pending")] == [records[1].key, records[3].key]
    assert len(store.experiments(status=("running", "done"))) == 2
    assert store.counts() == {"pending": 2, "running": 1, "done": 1, "failed": 0, "tripped": 0}
    assert store.traces(records[2].id) == {}


def test_writable_open_returns_running_to_pending(store):
    _, records = planned(store, 2)
    store.claim([records[0].id, records[1].id])
    store.started(records[0].id)  # the second was queued behind it when the process died
    store.close()
    with CampaignStore.open(store.path) as again:
        assert again.recovered == (records[0].key, records[1].key)
        rec = again.experiment(records[0].key)
        assert (rec.status, rec.attempts) == ("pending", 1)
        assert again.experiment(records[1].key).attempts == 0  # never started
        (rec,) = again.claim([rec.id])
        again.started(rec.id)
        rec = again.experiment(rec.key)
        assert rec.attempts == 2  # the interrupted run is repeated, and that is recorded
    with CampaignStore.open(store.path, readonly=True) as reader:
        assert reader.recovered == ()
        assert reader.experiment(records[0].key).status == "running"  # read-only changes nothing


def test_release_returns_to_pending(store):
    _, records = planned(store, 1)
    store.claim([records[0].id])
    store.started(records[0].id)
    (rec,) = store.release([records[0].id])
    assert (rec.status, rec.attempts) == ("pending", 1)


def test_retry_failed_puts_failed_back_to_pending_and_nothing_else(store):
    _, records = planned(store, 3)
    store.claim([r.id for r in records])
    for r, outcome in zip(records, (ExperimentOutcome("done", y=0.1),
                                    ExperimentOutcome.failed("no reply"),
                                    ExperimentOutcome("tripped", message="FE")), strict=True):
        store.started(r.id)
        store.record(r.id, outcome)
    store.set_failure("DOE-I x initial gains: no experiment gave a measurement")
    assert store.campaign().status == "failed"
    assert store.retry_failed() == [records[1].key]
    assert [store.experiment(r.key).status for r in records] == ["done", "pending", "tripped"]
    assert (store.campaign().status, store.campaign().failure) == ("running", None)
    with pytest.raises(sqlite3.IntegrityError):  # done stays immutable, also by trigger
        store._conn.execute("UPDATE experiment SET status = 'pending' WHERE id = ?",
                            (records[0].id,))


def test_readonly_refuses_writes(store):
    planned(store)
    with CampaignStore.open(store.path, readonly=True) as reader:
        assert len(reader.experiments()) == 3
        with pytest.raises(StoreStateError, match="read-only"):
            reader.set_campaign_status("failed")


def test_exports(store, tmp_path):
    _, records = planned(store, 2)
    store.claim([records[0].id])
    store.record(records[0].id, ExperimentOutcome("done", y=0.052, metrics={"rms": 2.5}))
    store.export_csv(tmp_path / "e.csv")
    store.export_json(tmp_path / "e.json")
    with (tmp_path / "e.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [r["key"] for r in rows] == [records[0].key, records[1].key]
    assert rows[0]["y"] == "0.052" and rows[1]["y"] == ""
    assert rows[0]["M5.KP"] == "40.0" and rows[0]["noise.feedrate"] == "1350.0"
    assert rows[0]["metric.rms"] == "2.5" and rows[0]["stage_name"] == "DOE-I M5 stage 1"
    doc = json.loads((tmp_path / "e.json").read_text())
    assert doc["campaign"]["name"] == "m5"
    assert doc["stages"][0]["plan"]["array"] == "L9"
    assert doc["experiments"][0]["status"] == "done"


def test_old_schema_fixture_gets_a_clear_message(tmp_path):
    old = tmp_path / "old.sqlite"
    shutil.copy(FIXTURES / "store_schema_v0.sqlite", old)
    for readonly in (True, False):
        with pytest.raises(InputError) as info:
            CampaignStore.open(old, readonly=readonly)
        message = str(info.value)
        assert f"store {old} was written by schema version 0; this taguchi-tune reads version 2" \
            in message
        assert "taguchi-tune run CAMPAIGN.toml --store NEW.sqlite" in (info.value.hint or "")


def test_newer_schema_says_upgrade(store):
    store.close()
    conn = sqlite3.connect(store.path)
    conn.execute("PRAGMA user_version = 7")
    conn.close()
    with pytest.raises(InputError, match="written by schema version 7; .* upgrade taguchi-tune"):
        CampaignStore.open(store.path, readonly=True)


@pytest.mark.parametrize("content", [b"", b"key,y\nk,0.1\n", b"\x00" * 200])
def test_not_a_sqlite_file(tmp_path, content):
    bad = tmp_path / "runs.sqlite"
    bad.write_bytes(content)
    with pytest.raises(InputError, match="is not a taguchi-tune campaign store"):
        CampaignStore.open(bad)


def test_foreign_sqlite_database(tmp_path):
    foreign = tmp_path / "other.sqlite"
    conn = sqlite3.connect(foreign)
    conn.execute("CREATE TABLE t (x)")
    conn.commit()
    conn.close()
    with pytest.raises(InputError, match="a SQLite database but not a taguchi-tune campaign store"):
        CampaignStore.open(foreign, readonly=True)


def test_missing_file_and_directory(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        CampaignStore.open(tmp_path / "nope.sqlite")
    with pytest.raises(InputError, match="is a directory"):
        CampaignStore.open(tmp_path, readonly=True)


def test_second_writer_in_the_same_process_is_refused(store):
    with pytest.raises(RuntimeFailure, match=r"is in use by another taguchi-tune process \(pid"):
        CampaignStore.open(store.path)
    store.close()
    CampaignStore.open(store.path).close()  # the lock went with the close


def test_a_damaged_sqlite_file_is_an_input_error(tmp_path):
    damaged = tmp_path / "damaged.sqlite"
    damaged.write_bytes(b"SQLite format 3\x00" + b"\xff" * 2000)
    with pytest.raises(InputError, match="not a .*taguchi-tune campaign store"):
        CampaignStore.open(damaged, readonly=True)


def test_create_in_a_missing_folder(tmp_path):
    with pytest.raises(InputError, match="folder .* does not exist"):
        CampaignStore.create(tmp_path / "no" / "c.sqlite", "x", {}, "")


def test_traces_keep_names_order_dtypes_and_shapes_and_old_npz_blobs_still_read():
    import io
    import zlib

    from taguchi_tune.campaign._records import decode_traces, encode_traces

    traces = {"M2.position": np.arange(6, dtype=np.float32).reshape(2, 3),
              "M1.velocity": np.array([1.5, -2.0]), "status": np.array([3], dtype=np.int8),
              "empty": np.zeros((0, 4), dtype=np.float64)}
    back = decode_traces(encode_traces(traces))
    assert list(back) == list(traces)
    for name, values in traces.items():
        assert back[name].dtype == values.dtype and back[name].shape == values.shape
        np.testing.assert_array_equal(back[name], values)
    back["M1.velocity"][0] = 9.0  # writable, like np.load's arrays
    # Stores written before this format hold zlib-compressed or zip-compressed .npz blobs.
    for writer in (np.savez, np.savez_compressed):
        buffer = io.BytesIO()
        writer(buffer, a=np.arange(3), b=np.ones(2, dtype=np.float32))
        blob = buffer.getvalue()
        for stored in (blob, zlib.compress(blob)):
            old = decode_traces(stored)
            assert list(old) == ["a", "b"] and old["b"].dtype == np.float32
            np.testing.assert_array_equal(old["a"], np.arange(3))
    truncated = zlib.compress(zlib.decompress(encode_traces(traces))[:-4])
    with pytest.raises(ValueError):
        decode_traces(truncated)
