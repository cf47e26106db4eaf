"""Crash-proof campaigns: kill -9 a real `taguchi-tune run`, resume, get the same result."""

import os
import signal
import sqlite3
import subprocess
import time

import pytest
from cli_runs import CLI, done_count, paced_cli, run_json

from taguchi_tune.campaign.session import campaign_status

VOLATILE = {"elapsed_s", "stages", "counts"}


def strip(doc):
    return {k: v for k, v in doc.items() if k not in VOLATILE}


@pytest.mark.parametrize(
    ("campaign", "kill_after"),
    [("analytic_campaign", 40), ("analytic_campaign", 300), ("small_simulator_campaign", 100)],
)
def test_kill_nine_then_resume_equals_uninterrupted(request, tmp_path, campaign, kill_after):
    campaign_file = request.getfixturevalue(campaign)
    reference = run_json("run", str(campaign_file), "--store", str(tmp_path / "ref.sqlite"),
                         "--json")
    store = tmp_path / "killed.sqlite"
    proc = subprocess.Popen([*CLI, "run", str(campaign_file), "--store", str(store),
                             "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while done_count(store) < kill_after and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    assert proc.poll() is None, "the campaign finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    interrupted = campaign_status(store)
    assert interrupted["complete"] is False and interrupted["stopped_in"]
    before = done_count(store)
    assert before >= kill_after

    resumed = run_json("resume", str(store), "--json")
    assert strip(resumed) == strip(reference)
    # Nothing lost, nothing run twice: the same experiments, each finished once.
    with sqlite3.connect(store) as conn:
        rows = conn.execute("SELECT key, status, attempts FROM experiment").fetchall()
    with sqlite3.connect(tmp_path / "ref.sqlite") as conn:
        ref_keys = {r[0] for r in conn.execute("SELECT key FROM experiment")}
    assert {r[0] for r in rows} == ref_keys
    assert all(r[1] in ("done", "tripped", "failed") for r in rows)
    assert all(r[2] in (1, 2) for r in rows)
    # status --json on the resumed store gives the same document.
    assert strip(run_json("status", str(store), "--json")) == strip(reference)


def test_second_writer_is_refused(analytic_campaign, tmp_path):
    store = tmp_path / "busy.sqlite"
    # Paced, so that the writer is still running when the second process has started.
    proc = subprocess.Popen([*paced_cli(0.05), "run", str(analytic_campaign), "--store",
                             str(store), "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while done_count(store) < 5:
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.01)
        second = subprocess.run([*CLI, "resume", str(store)], capture_output=True, text=True,
                                timeout=60)
        assert second.returncode == 1
        assert "Traceback" not in second.stderr
        assert str(proc.pid) in second.stderr and len(second.stderr.strip().splitlines()) == 1
        # A reader is not refused while the writer runs.
        status = subprocess.run([*CLI, "status", str(store)], capture_output=True, text=True,
                                timeout=60)
        assert status.returncode == 0, status.stderr
    finally:
        proc.kill()
        proc.wait()
