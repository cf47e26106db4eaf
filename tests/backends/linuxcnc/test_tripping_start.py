"""A LinuxCNC campaign whose starting gains trip at one feedrate, on real HAL (own mode), and
its report's trace figures (command against feedback, following error, from the sampler).

The simulated axis of ``examples/linuxcnc/axis.hal`` with Pgain 20 and FF1 0.5 follows within
about 1.2 mm at 3000 mm/min and 1.6 mm at 6000 mm/min, so a 1.4 mm following-error limit
trips the start at 6000 only; the first windows (FF1 0.9-1.0) hold the axis everywhere.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hal_helpers import EXAMPLES

import taguchi_tune as tt
from taguchi_tune.cli import main

CAMPAIGN = """
name = "LinuxCNC pid, tripping start"
[backend]
kind = "linuxcnc"
hal_files = ["{hal}"]
lock_file = "{lock}"
dwell_s = 0.05
acceleration = 2000.0
[backend.axes.X]
pid = "pid.x"
stroke = 5.0
[units]
feedrate = "mm/min"
[factors.Pgain]
integer = false
bounds = [1.0, 80.0]
resolution = 0.5
[factors.FF1]
integer = false
bounds = [0.0, 1.2]
resolution = 0.01
[axes.X]
initial = {{Pgain = 20.0, FF1 = 0.5}}
windows = {{Pgain = [20.0, 30.0, 40.0], FF1 = [0.9, 0.95, 1.0]}}
[doe1]
noise = {{feedrate = [3000.0, 6000.0]}}
max_stages = 1
[safety]
following_error_limit = 1.4
"""


def test_a_start_that_trips_at_one_feedrate_is_penalised_and_named(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    campaign = tmp_path / "campaign.toml"
    campaign.write_text(CAMPAIGN.format(hal=EXAMPLES / "axis.hal", lock=tmp_path / "hal.lock"))
    store = tmp_path / "c.sqlite"
    result = tt.tune(campaign, store=store)
    x = result.axes["X"]
    assert math.isfinite(x.sn_initial) and math.isfinite(x.sn_increase_db)
    assert x.initial_penalised == 1
    (trip,) = x.initial_trips
    assert trip.noise == {"feedrate": 6000.0} and "following-error latch" in trip.message
    assert x.final_penalised == 0 and x.sn_final > x.sn_initial
    frame = result.to_pandas()
    assert {"metric.max_following_error", "metric.rms_following_error"} <= set(frame.columns)

    assert main(["status", str(store)]) == 0
    out = capsys.readouterr().out
    assert "1 of 2 tripped: feedrate 6000 mm/min (axis X: following-error latch" in out
    for word in ("inf", "nan", "None"):
        assert word not in out
    assert main(["status", str(store), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["axes"]["X"]["initial_trips"][0]["key"] == "doe1/X/initial/n2"
    assert main(["report", str(store), "-o", str(tmp_path / "r.html")]) == 0
    html = (tmp_path / "r.html").read_text()
    assert "(penalised)" in html and "following-error latch tripped" in html
    # The traces LinuxCNC stores (X.command/feedback/velocity/output, every servo period) are
    # plotted: the starting gains, each stage's chosen gains, start against final gains.
    assert "No traces stored" not in html and "hold no command" not in html
    for figure in ('id="fig-m0-doe-i-x-initial-gains-errors"',
                   'id="fig-start-final-0-doe-i-x"', '-confirm-errors"'):
        assert figure in html
    assert "command (dashed) and feedback (mm)" in html and "following error (mm)" in html
    assert "time (s)" in html and "feedrate 6000 mm/min" in html
    assert main(["report", str(store), "-o", str(tmp_path / "r.md")]) == 0
    pngs = {p.name for p in (tmp_path / "r_files").iterdir()}
    assert {"m0-doe-i-x-initial-gains-errors.png", "start-final-0-doe-i-x.png"} <= pngs
    assert tt.resume(store).axes["X"].sn_initial == x.sn_initial


def test_a_start_that_trips_at_every_feedrate_stops_naming_both_runs(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    campaign = tmp_path / "campaign.toml"
    campaign.write_text(CAMPAIGN.format(hal=EXAMPLES / "axis.hal", lock=tmp_path / "hal.lock")
                        .replace("initial = {Pgain = 20.0, FF1 = 0.5}",
                                 "initial = {Pgain = 5.0, FF1 = 0.0}"))
    store = tmp_path / "c.sqlite"
    assert main(["run", str(campaign), "--store", str(store)]) == 1
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "DOE-I X initial gains: every experiment tripped" in line
    assert "feedrate 3000 mm/min (axis X: following-error latch" in line
    assert "feedrate 6000 mm/min (axis X: following-error latch" in line
    assert main(["status", str(store)]) == 0
    out = capsys.readouterr().out
    assert "2 of 2 tripped" in out and "nothing to retry" in out and "None" not in out
    assert main(["report", str(store), "-o", str(tmp_path / "r.html")]) == 0
    assert "every experiment tripped" in (tmp_path / "r.html").read_text()
