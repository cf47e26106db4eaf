"""The store's locks: readers keep writers from starting under them, nothing is left behind,
and mutual exclusion holds while lock files come and go (docs/store.md)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from taguchi_tune.campaign import _lock
from taguchi_tune.campaign._lock import StoreLock, lock_path
from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.errors import RuntimeFailure


@pytest.fixture
def store_path(tmp_path: Path) -> Path:
    path = tmp_path / "c.sqlite"
    CampaignStore.create(path, "m5", {"axes": ["M5"]}, "").close()
    return path


def test_closing_a_writer_or_a_reader_leaves_no_lock_file(store_path):
    assert not Path(lock_path(str(store_path))).exists()  # create + close
    with CampaignStore.open(store_path):
        assert Path(lock_path(str(store_path))).exists()
    assert not Path(lock_path(str(store_path))).exists()
    with CampaignStore.open(store_path, readonly=True):
        assert Path(lock_path(str(store_path))).exists()  # the readers' lock while it reads
    assert sorted(p.name for p in store_path.parent.iterdir()) == ["c.sqlite"]


def test_a_refused_writer_leaves_the_holders_lock_and_nothing_more(store_path):
    with CampaignStore.open(store_path):
        with pytest.raises(RuntimeFailure, match="in use by another taguchi-tune process"):
            CampaignStore.open(store_path)
        assert Path(lock_path(str(store_path))).exists()
    assert sorted(p.name for p in store_path.parent.iterdir()) == ["c.sqlite"]


def test_the_last_of_two_readers_removes_the_lock_file(store_path):
    first = CampaignStore.open(store_path, readonly=True)
    second = CampaignStore.open(store_path, readonly=True)
    first.close()
    assert Path(lock_path(str(store_path))).exists()  # the second still reads
    second.close()
    assert not Path(lock_path(str(store_path))).exists()


READ_FOR_A_WHILE = """
import sys, time
from taguchi_tune.campaign.store import CampaignStore
with CampaignStore.open(sys.argv[1], readonly=True) as store:
    print(store.counts(), flush=True)
    time.sleep(float(sys.argv[2]))
    closing = time.time()
print(closing, flush=True)
"""


def test_a_writer_waits_for_a_reader_and_then_gets_the_store(store_path):
    reader = subprocess.Popen([sys.executable, "-c", READ_FOR_A_WHILE, str(store_path), "0.6"],
                              stdout=subprocess.PIPE, text=True)
    assert reader.stdout is not None
    reader.stdout.readline()  # the reader holds the store now
    with CampaignStore.open(store_path) as writer:
        got_it = time.time()
        assert not writer.readonly
    closing = float(reader.stdout.readline())
    reader.stdout.close()
    assert reader.wait() == 0
    assert got_it >= closing  # it waited for the read to end, it did not write under it


def test_a_writer_gives_up_on_a_reader_that_stays_with_one_line(store_path):
    with CampaignStore.open(store_path, readonly=True):
        with pytest.raises(RuntimeFailure) as info:
            StoreLock.writer(str(store_path), wait_s=0.2)
    message = str(info.value)
    assert f"store {store_path} is being read by another process" in message
    assert "\n" not in message


def test_a_reader_while_a_writer_runs_takes_no_lock_and_sees_its_commits(store_path):
    with CampaignStore.open(store_path) as writer:
        writer.add_stage(0, "s", "stage", {"windows": {}})
        with CampaignStore.open(store_path, readonly=True) as reader:
            assert [s.name for s in reader.stages()] == ["s"]
        # The reader did not take the lock from the writer, nor remove its file.
        assert Path(lock_path(str(store_path))).exists()
        writer.add_stage(1, "t", "stage", {"windows": {}})


COUNT_UNDER_LOCK = """
import sys, time
from pathlib import Path
from taguchi_tune.campaign._lock import StoreLock
from taguchi_tune.errors import RuntimeFailure
store, counter, rounds = sys.argv[1], Path(sys.argv[2]), int(sys.argv[3])
for _ in range(rounds):
    while True:
        try:
            lock = StoreLock.writer(store, wait_s=0.0)
            break
        except RuntimeFailure:
            time.sleep(0.001)
    try:
        value = int(counter.read_text())
        time.sleep(0.0005)  # widen the window a second holder would need
        counter.write_text(str(value + 1))
    finally:
        lock.release()
"""


def test_mutual_exclusion_holds_while_holders_remove_the_lock_file(tmp_path):
    store = str(tmp_path / "x.sqlite")
    counter = tmp_path / "count"
    counter.write_text("0")
    workers = [subprocess.Popen([sys.executable, "-c", COUNT_UNDER_LOCK, store, str(counter),
                                 "40"]) for _ in range(4)]
    for worker in workers:
        assert worker.wait(120) == 0
    assert int(counter.read_text()) == 160  # no increment lost: never two holders at once
    assert not os.path.exists(lock_path(store))


def test_a_taker_that_opened_a_lock_file_its_holder_then_removed_starts_again(
        store_path, monkeypatch):
    holder = StoreLock.writer(str(store_path))
    real_open = os.open
    opened: list[str] = []

    def open_then_holder_lets_go(path, flags, mode=0o777):
        fd = real_open(path, flags, mode)
        if not opened:
            opened.append(path)
            holder.release()  # between our open and our flock: the file we opened is removed
        return fd

    monkeypatch.setattr(_lock.os, "open", open_then_holder_lets_go)
    taker = StoreLock.writer(str(store_path))
    monkeypatch.undo()
    assert opened and taker.held
    # The taker's lock is on the file in place: a third process is refused, not let in too.
    with pytest.raises(RuntimeFailure, match="in use"):
        StoreLock.writer(str(store_path), wait_s=0.0)
    taker.release()
