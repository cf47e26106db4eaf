"""The LinuxCNC campaign end to end through the command line: run, kill -9, resume."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

from hal_helpers import EXAMPLES

from taguchi_tune.backends.linuxcnc._rtapi import rtapi_running

CAMPAIGN = """
name = "LinuxCNC pid, end to end"
[backend]
kind = "linuxcnc"
hal_files = ["{hal}"]
lock_file = "{lock}"
dwell_s = 0.05
acceleration = 2000.0
[backend.axes.X]
pid = "pid.x"
stroke = 5.0
[factors.Pgain]
integer = false
bounds = [1.0, 80.0]
resolution = 0.5
unit = "1/s"
[factors.{ff}]
integer = false
bounds = [0.0, 1.2]
resolution = 0.01
[axes.X]
initial = {{Pgain = 20.0, {ff} = 0.9}}
windows = {{Pgain = [20.0, 30.0, 40.0], {ff} = [0.9, 0.95, 1.0]}}
[doe1]
noise = {{feedrate = [3000.0, 6000.0]}}
max_stages = 1
[safety]
following_error_limit = 2.0
"""


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "taguchi_tune", *args], capture_output=True,
                          text=True, timeout=300)


def _campaign(tmp_path: Path, ff: str = "FF1") -> Path:
    path = tmp_path / "campaign.toml"
    path.write_text(CAMPAIGN.format(hal=EXAMPLES / "axis.hal", lock=tmp_path / "hal.lock",
                                    ff=ff))
    return path


def _done(store: Path) -> int:
    if not store.exists():  # connecting would create it, and `run` refuses an existing store
        return 0
    try:
        with sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=1) as db:
            return int(db.execute("select count(*) from experiment where status = 'done'")
                       .fetchone()[0])
    except sqlite3.Error:
        return 0


def test_run_kill_9_resume(tmp_path: Path) -> None:
    campaign, store = _campaign(tmp_path), tmp_path / "campaign.sqlite"
    run = subprocess.Popen([sys.executable, "-m", "taguchi_tune", "run", str(campaign),
                            "--store", str(store)], stdout=subprocess.DEVNULL,
                           stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while _done(store) < 6 and time.monotonic() < deadline and run.poll() is None:
        time.sleep(0.1)
    assert run.poll() is None, ("the campaign ended before it could be killed",
                                run.communicate()[1])
    run.kill()
    run.wait()
    before = _done(store)
    # The agent unloads HAL when the pipe from its killed parent closes; on a loaded machine
    # (the other test worker compiling) halrun's unload has taken over 10 s.
    deadline = time.monotonic() + 30
    while rtapi_running() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not rtapi_running(), "kill -9 of taguchi-tune left HAL loaded"
    resumed = _cli("resume", str(store), "--json")
    assert resumed.returncode == 0, resumed.stderr
    status = json.loads(_cli("status", str(store), "--json").stdout)
    assert status["complete"] is True
    final = status["doe1"]["X"]["final_gains"]
    assert set(final) == {"Pgain", "FF1"} and 1.0 <= final["Pgain"] <= 80.0
    assert _done(store) > before
    assert not rtapi_running()


def test_a_campaign_the_backend_cannot_run_is_one_line_and_writes_nothing(
        tmp_path: Path) -> None:
    campaign, store = _campaign(tmp_path, ff="Kv"), tmp_path / "bad.sqlite"
    result = _cli("run", str(campaign), "--store", str(store))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "factor Kv maps to no pid parameter of pid.x" in lines[0]
    assert not store.exists()
    assert not rtapi_running()


def test_trip_on_not_at_rest_with_short_dwells_is_refused_at_the_door(tmp_path: Path) -> None:
    """This campaign's 0.05 s dwells cannot hold the rest check's 0.1 s: a rule that trips
    what does not come to rest could not keep its promise (docs/campaigns.md)."""
    campaign, store = _campaign(tmp_path), tmp_path / "trip.sqlite"
    campaign.write_text(campaign.read_text().replace(
        "[safety]\n", '[safety]\nnot_at_rest = "trip"\n'))
    result = _cli("run", str(campaign), "--store", str(store))
    assert result.returncode == 2
    (line,) = result.stderr.strip().splitlines()
    assert "key 'safety.not_at_rest'" in line
    assert "the moves' dwells ([backend] dwell_s = 0.05) are shorter than the 0.1 s" in line
    assert not store.exists()
    assert not rtapi_running()


def test_the_twin_tunes_on_the_hal_traces(tmp_path: Path) -> None:
    # LinuxCNC logs no 50 ms time trace: the twin reads the servo period from the
    # experiments' metrics (it fell back to the Taguchi rule on every LinuxCNC campaign
    # before). Two feedrates give the baseline two moves, one short of a fit: one row of the
    # first array is measured for its traces, then the twin's batches, each decided in one
    # line, until the budget.
    campaign = _campaign(tmp_path)
    text = campaign.read_text().replace(
        "max_stages = 1\n", 'strategy = "twin"\n[doe1.options]\nbudget = 6\nsamples = 300\n')
    campaign.write_text(text)
    store = tmp_path / "twin.sqlite"
    result = _cli("run", str(campaign), "--store", str(store))
    assert result.returncode == 0, result.stderr
    out = result.stdout + result.stderr
    assert "twin not used" not in out, out
    assert "identification on 1 of the Taguchi rule's first array's rows" in out, out
    assert "twin batch 2:" in out and "twin batch 3:" in out, out
    assert "budget of 6 experiments spent" in out, out
    status = json.loads(_cli("status", str(store), "--json").stdout)
    assert status["complete"] is True
    assert not rtapi_running()
