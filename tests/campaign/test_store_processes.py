"""The campaign store across real processes: one writer, readers alongside, kill -9 survival."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.errors import RuntimeFailure

WRITER = Path(__file__).parents[1] / "fixtures" / "store_writer.py"


@pytest.fixture
def store_path(tmp_path: Path) -> Path:
    path = tmp_path / "c.sqlite"
    CampaignStore.create(path, "m5", {"axes": ["M5"]}, "").close()
    return path


def start_writer(path: Path, count: int, pause_s: float, linger_s: float = 0.0):
    proc = subprocess.Popen(
        [sys.executable, str(WRITER), str(path), str(count), str(pause_s), str(linger_s)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None
    return proc


def read_until(proc, predicate) -> list[str]:
    lines = []
    for line in proc.stdout:
        lines.append(line.strip())
        if predicate(lines):
            return lines
    raise AssertionError(f"writer ended early: {lines} {proc.stderr.read()}")


def test_second_writer_process_is_refused_and_readers_still_work(store_path):
    proc = start_writer(store_path, count=3, pause_s=0.0, linger_s=30.0)
    try:
        read_until(proc, lambda lines: lines[-1] == "finished")
        with pytest.raises(RuntimeFailure) as info:
            CampaignStore.open(store_path)
        message = str(info.value)
        assert f"store {store_path} is in use by another taguchi-tune process" in message
        assert f"pid {proc.pid}" in message
        # Read-only opens need no lock and see every committed result while the writer runs.
        with CampaignStore.open(store_path, readonly=True) as reader:
            assert reader.counts()["done"] == 3
            assert [r.y for r in reader.experiments()] == pytest.approx([0.001, 0.002, 0.003])
    finally:
        proc.kill()
        proc.wait()
    # The holder died: its lock went with it, a new writer gets the store.
    CampaignStore.open(store_path).close()


def test_a_writer_in_another_process_is_refused_while_this_one_holds(store_path):
    with CampaignStore.open(store_path):
        proc = subprocess.run(
            [sys.executable, str(WRITER), str(store_path), "1"], capture_output=True, text=True
        )
    assert proc.returncode != 0
    assert f"pid {os.getpid()}" in proc.stderr
    assert "RuntimeFailure" in proc.stderr


def test_kill_9_while_recording_loses_nothing_committed(store_path):
    proc = start_writer(store_path, count=60, pause_s=0.01)
    try:
        lines = read_until(proc, lambda lines: sum(x.startswith("recorded") for x in lines) >= 8)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        proc.stdout.close()
        proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    reported = [line.split(" ", 1)[1] for line in lines if line.startswith("recorded")]

    conn = sqlite3.connect(store_path)  # the raw file first: intact, and no half-written rows
    assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    conn.close()

    with CampaignStore.open(store_path) as store:  # no stale lock, a writer gets it at once
        records = store.experiments()
        assert len(records) == 60
        by_key = {r.key: r for r in records}
        for i, key in enumerate(reported):  # every result the writer saw committed is there
            assert by_key[key].status == "done"
            assert by_key[key].y == pytest.approx(0.001 * (i + 1))
            assert by_key[key].metrics == {"i": i}
        done = [r for r in records if r.status == "done"]
        # At most one more than reported: committed, killed before it printed.
        assert len(reported) <= len(done) <= len(reported) + 1
        for r in done:
            assert r.y is not None and r.finished_at is not None and r.attempts == 1
        assert all(r.status in ("done", "pending") for r in records)
        # The experiment that was running when the process died is pending again, tried once
        # (or not at all, when the kill fell between its claim and its start).
        assert len(store.recovered) <= 1
        for key in store.recovered:
            assert by_key[key].status == "pending" and by_key[key].attempts in (0, 1)
        untouched = [r for r in records if r.status == "pending" and r.key not in store.recovered]
        assert all(r.attempts == 0 for r in untouched)
        assert len(done) + len(store.recovered) + len(untouched) == 60

    # Resuming finishes the plan without running a finished experiment again.
    proc = subprocess.run(
        [sys.executable, str(WRITER), str(store_path), "60", "0"], capture_output=True, text=True
    )
    assert proc.returncode == 0, proc.stderr
    rerun = [line.split(" ", 1)[1] for line in proc.stdout.splitlines()
             if line.startswith("recorded")]
    assert len(rerun) == 60 - len(done)
    assert not set(rerun) & {r.key for r in done}
    with CampaignStore.open(store_path, readonly=True) as store:
        assert store.counts()["done"] == 60
