"""The live view never keeps a writer waiting, and follows a campaign run from the command line
and resumed by another process."""

from __future__ import annotations

import http.client
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from serve_http import get, live_server
from serve_stores import PACED_CAMPAIGN

from taguchi_tune.campaign._lock import READER_WAIT_S
from taguchi_tune.campaign.store import CampaignStore

CLI = [sys.executable, "-m", "taguchi_tune"]


def _watch(addr: tuple[str, int], name: str) -> http.client.HTTPConnection:
    conn = http.client.HTTPConnection(*addr, timeout=60)
    conn.request("GET", f"/events/c/{name}")  # an open page: the store is polled
    assert conn.getresponse().status == 200
    return conn


def test_a_writer_starting_under_the_polls_waits_milliseconds(finished_store: Path,
                                                              tmp_path: Path) -> None:
    # The worst case for a writer: no campaign runs, so every read holds the readers' lock,
    # and the store "changes" every few milliseconds, so the server reads it back to back.
    store = tmp_path / "quiet.sqlite"
    shutil.copy(finished_store, store)
    stop = threading.Event()

    def touch() -> None:
        ns = time.time_ns()
        while not stop.is_set():
            ns += 1_000_000
            os.utime(store, ns=(ns, ns))
            time.sleep(0.005)

    waits = []
    with live_server(tmp_path, poll_s=0.005, duty=1.0) as addr:
        conn = _watch(addr, "quiet.sqlite")
        toucher = threading.Thread(target=touch, daemon=True)
        toucher.start()
        try:
            time.sleep(0.3)
            for _ in range(30):
                t0 = time.perf_counter()
                CampaignStore.open(store).close()  # a writer: run / resume
                waits.append(time.perf_counter() - t0)
                time.sleep(0.02)
        finally:
            stop.set()
            toucher.join()
        stats = json.loads(get(addr, "/api/c/quiet.sqlite")[2])["stats"]
        conn.close()
    assert stats["reads"] >= 5, stats  # the server was reading all along
    # Each read holds the store for milliseconds, so a writer opening it waits as long. The
    # bounds leave room for a loaded machine (a read once held 0.59 s at load 9); what they
    # rule out is a writer that waits for the readers' lock to time out (READER_WAIT_S).
    assert stats["held_s_max"] < 2.0, stats
    assert sorted(waits)[len(waits) // 2] < 0.25, waits
    assert max(waits) < 5.0 < READER_WAIT_S, waits
    assert sorted(p.name for p in tmp_path.iterdir()) == ["quiet.sqlite"]  # nothing left


def _row(addr: tuple[str, int], name: str) -> dict[str, object]:
    status, _, body = get(addr, f"/api/c/{name}")
    assert status == 200
    return dict(json.loads(body))


def test_a_cli_campaign_killed_and_resumed_by_another_process(tmp_path: Path) -> None:
    campaign = tmp_path / "m5.toml"
    campaign.write_text(PACED_CAMPAIGN)
    store = tmp_path / "m5.sqlite"
    # The command line itself, each experiment paced to 20 ms so that the stop lands mid-run
    # on a fast machine too (about 2 s for the 93 experiments).
    run = subprocess.Popen([sys.executable, str(Path(__file__).with_name("serve_stores.py")),
                            "cli", "0.02", "run", str(campaign), "--store", str(store),
                            "--quiet"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    with live_server(tmp_path, poll_s=0.05, duty=0.5) as addr:
        deadline = time.monotonic() + 120
        while not store.exists():
            assert time.monotonic() < deadline and run.poll() is None
            time.sleep(0.05)
        conn = _watch(addr, "m5.sqlite")
        while int(str(_row(addr, "m5.sqlite").get("finished") or 0)) < 10:
            assert time.monotonic() < deadline, "the campaign made no progress"
            time.sleep(0.05)
        run.send_signal(signal.SIGTERM)  # stopped in the middle, as an operator would
        assert run.wait(60) in (143, 1), run.stderr.read() if run.stderr else ""
        while not str(_row(addr, "m5.sqlite")["status"]).startswith("stopped"):
            assert time.monotonic() < deadline
            time.sleep(0.05)
        stopped = _row(addr, "m5.sqlite")
        assert 10 <= int(str(stopped["finished"])) < 93
        resume = subprocess.run([*CLI, "resume", str(store), "--quiet"], capture_output=True,
                                text=True, timeout=300)  # another process
        assert resume.returncode == 0, resume.stderr
        while _row(addr, "m5.sqlite")["status"] != "complete":
            assert time.monotonic() < deadline + 120
            time.sleep(0.05)
        row = _row(addr, "m5.sqlite")
        conn.close()
    assert row["finished"] == 93 and row["stages"] == 7 and row["remaining_s"] == 0.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m5.sqlite", "m5.toml"]


def test_a_read_that_outlives_its_writer_leaves_nothing(finished_store: Path,
                                                        tmp_path: Path) -> None:
    # A read-only connection open when the writer closes keeps the writer from removing its
    # -wal and -shm, and cannot remove them itself: tidy() does, once the writer has gone.
    from taguchi_tune.serve.reading import look, tidy

    store = tmp_path / "m5.sqlite"
    shutil.copy(finished_store, store)
    writer = CampaignStore.open(store)
    reader = CampaignStore.open(store, readonly=True)
    assert reader.beside_writer
    assert not tidy(str(store))  # the writer runs: its files are left to it
    writer.close()
    reader.close()
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == ["m5.sqlite", "m5.sqlite-shm", "m5.sqlite-wal"]  # what a reader leaves
    before = look(str(store))
    assert tidy(str(store))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m5.sqlite"]
    after = look(str(store))  # the same content, read back from the file alone
    assert after.experiments == before.experiments and after.stages == before.stages
    assert after.campaign == before.campaign


def test_the_server_removes_what_a_read_beside_a_writer_left(finished_store: Path,
                                                            tmp_path: Path) -> None:
    store = tmp_path / "m5.sqlite"
    shutil.copy(finished_store, store)
    writer = CampaignStore.open(store)
    reader = CampaignStore.open(store, readonly=True)
    writer.close()
    reader.close()  # the -wal and -shm a reader beside a closing writer leaves
    with live_server(tmp_path, poll_s=0.05) as addr:
        conn = _watch(addr, "m5.sqlite")
        deadline = time.monotonic() + 30
        while sorted(p.name for p in tmp_path.iterdir()) != ["m5.sqlite"]:
            assert time.monotonic() < deadline, sorted(p.name for p in tmp_path.iterdir())
            time.sleep(0.05)
        assert _row(addr, "m5.sqlite")["status"] == "complete"
        conn.close()


def test_reads_decode_only_the_rows_that_changed(tmp_path: Path) -> None:
    # Each look of a running campaign, with the rows of the previous looks, equals a look
    # decoded from scratch; and the rows decoded in all are about one per experiment and
    # change (pending, running, finished), not one per experiment and look.
    from taguchi_tune.serve.reading import Rows, look
    from taguchi_tune.serve.watch import fingerprint

    campaign = tmp_path / "m5.toml"
    campaign.write_text(PACED_CAMPAIGN)
    store = tmp_path / "m5.sqlite"
    run = subprocess.Popen([sys.executable, str(Path(__file__).with_name("serve_stores.py")),
                            "run", str(campaign), str(store), "0.01"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    rows = Rows()
    looks = 0
    deadline = time.monotonic() + 120
    while True:
        done = run.poll() is not None
        if store.exists():
            before = fingerprint(str(store))
            kept, fresh = look(str(store), rows), look(str(store))
            if fresh.error is None and fingerprint(str(store)) == before:  # the same commit
                assert repr(kept.experiments) == repr(fresh.experiments)  # repr: nan == nan
                assert repr(kept.stages) == repr(fresh.stages)
                looks += 1
        if done:
            break
        assert time.monotonic() < deadline
        time.sleep(0.03)
    assert run.returncode == 0, run.stderr.read() if run.stderr else ""
    final = look(str(store), rows)
    assert len(final.experiments) == 93 and final.counts["done"] == 93
    assert repr(final.experiments) == repr(look(str(store)).experiments)
    assert looks >= 10
    assert rows.decoded < 4 * (93 + 7) < looks * 93 // 2, (rows.decoded, looks)


def test_a_writer_meeting_a_reader_as_it_releases_waits_for_it(tmp_path: Path) -> None:
    # A reader that releases last takes the lock exclusively for a moment to remove the lock
    # file; a writer arriving then must not take it for another writer (no pid in the file).
    import fcntl

    from taguchi_tune.campaign._lock import StoreLock, lock_path

    store = str(tmp_path / "m5.sqlite")
    fd = os.open(lock_path(store), os.O_RDWR | os.O_CREAT, 0o644)
    fcntl.flock(fd, fcntl.LOCK_EX)  # as StoreLock.release() holds it before the unlink

    def release() -> None:
        time.sleep(0.2)
        os.unlink(lock_path(store))
        os.close(fd)

    releasing = threading.Thread(target=release)
    releasing.start()
    lock = StoreLock.writer(store, wait_s=5.0)
    releasing.join()
    assert lock.exclusive
    lock.release()
    assert not os.path.exists(lock_path(store))
