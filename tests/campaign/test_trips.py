"""A start that trips is a normal case: every command and the Python API on such a store.

The starting gains trip the axis at one, at two and at every noise level, on the built-in
simulator (KP 320 / 400 / 1000 on the CSMG-04 class at 1350, 4000 and 6800 pulse/50 ms: found
with ``taguchi-tune simulate``) and on the example rig behind the external backend (Pgain 20 /
10 / 2 without feed-forward at 1000, 2000 and 4000 mm/min, past its 3 mm limit). Whatever
trips, the score is finite and penalised, and every output names the tripped runs, their noise
level and their reason (docs/campaigns.md, "Trips").
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from paper_campaign import PAPER_FACTORS

import taguchi_tune as tt
from taguchi_tune.campaign import CampaignFailed
from taguchi_tune.cli import main
from taguchi_tune.tuning.penalty import PENALTY_FACTOR

RIG = Path(__file__).resolve().parents[2] / "examples" / "pid_rig" / "rig.py"

SIMULATOR = """
name = "tripping start, simulator"
seed = 3
[backend]
kind = "simulator"
""" + PAPER_FACTORS + """[axes.Z]
motor = "CSMG-04"
initial = {{KP = {start}, KI = 4, KL = 800, KF = 100}}
windows = {{KP = [40, 70, 100], KI = [1, 3, 5], KL = [500, 1000, 1500], KF = [100, 200, 300]}}
[doe1]
max_stages = 1
"""

EXTERNAL = """
name = "tripping start, rig"
[backend]
kind = "external"
command = "{python} {rig}"
[units]
position = "mm"
feedrate = "mm/min"
[factors.Pgain]
integer = false
bounds = [1, 300]
resolution = 0.5
[factors.FF1]
integer = false
bounds = [0, 1.5]
resolution = 0.01
[axes.X]
initial = {{Pgain = {start}, FF1 = 0}}
windows = {{Pgain = [20, 40, 60], FF1 = [0.0, 0.5, 1.0]}}
[doe1]
noise = {{feedrate = [1000, 2000, 4000]}}
max_stages = 1
[safety]
following_error_limit = 3.0
"""

#: backend -> (axis, noise levels, {levels tripped by the start: start gain}).
CASES: dict[str, tuple[str, tuple[float, ...], dict[int, float]]] = {
    "simulator": ("Z", (1350.0, 4000.0, 6800.0), {1: 320, 2: 400, 3: 1000}),
    "external": ("X", (1000.0, 2000.0, 4000.0), {1: 20, 2: 10, 3: 2}),
}


def _campaign(tmp_path: Path, backend: str, tripped: int) -> Path:
    import sys

    start = CASES[backend][2][tripped]
    text = (SIMULATOR.format(start=start) if backend == "simulator" else
            EXTERNAL.format(start=start, python=sys.executable, rig=RIG))
    path = tmp_path / f"{backend}-{tripped}.toml"
    path.write_text(text)
    return path


def _cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def _no_undefined(text: str) -> None:
    """No number an engineer cannot use: no inf, nan, None where a value belongs."""
    for word in ("inf dB", "-inf", " nan", "None", "Traceback"):
        assert word not in text, (word, text)


def _tripped_levels(backend: str, tripped: int) -> list[float]:
    # Every case trips at the highest levels (a faster stroke needs a stiffer axis).
    return list(CASES[backend][1][-tripped:])


def _check_store(capsys: pytest.CaptureFixture[str], store: Path, backend: str,
                 tripped: int, tmp_path: Path) -> None:
    """status (text, JSON), report (HTML, Markdown), export (CSV, JSON), resume."""
    axis, _levels, _ = CASES[backend]
    levels = _tripped_levels(backend, tripped)
    code, out, err = _cli(capsys, "status", str(store))
    assert code == 0, err
    _no_undefined(out)
    assert f"{tripped} of 3 tripped" in out
    assert all(f"feedrate {v:g}" in out for v in levels)

    code, out, err = _cli(capsys, "status", str(store), "--json")
    assert code == 0, err
    doc = json.loads(out)
    row = doc["axes"][axis]
    assert math.isfinite(row["sn_initial"]) and math.isfinite(row["sn_increase_db"])
    assert math.isfinite(row["mean_reduction_pct"])
    assert row["initial_penalised"] == tripped
    assert sorted(t["noise"]["feedrate"] for t in row["initial_trips"]) == levels
    assert all(t["status"] == "tripped" and t["message"] for t in row["initial_trips"])
    baseline_keys = {t["key"] for t in row["initial_trips"]}
    assert baseline_keys <= {p["key"] for p in doc["problems"]}
    # The penalty is the documented one: the S/N of the start counts each tripped level as
    # 10 x the worst response measured at its other levels (smaller-the-better).
    y = [e["y"] for e in _exported(capsys, store, tmp_path) if e["key"].startswith(
        f"doe1/{axis}/initial/")]
    measured = [v for v in y if v is not None]
    scored = measured + [PENALTY_FACTOR * max(measured)] * tripped
    assert row["sn_initial"] == pytest.approx(-10 * np.log10(np.mean(np.square(scored))))
    # The adopted gains hold the axis at every level (the strategy moved away from the trip).
    assert row["final_penalised"] == 0 and row["sn_final"] > row["sn_initial"]

    for name in ("report.html", "report.md"):
        code, _, err = _cli(capsys, "report", str(store), "-o", str(tmp_path / name))
        assert code == 0, err
        text = (tmp_path / name).read_text()
        assert "(penalised)" in text
        assert all(f"feedrate {v:g}" in text for v in levels)
        assert all(t["message"].split(" at ")[0].replace(">", "&gt;") in text
                   for t in row["initial_trips"])

    code, out, err = _cli(capsys, "resume", str(store), "--json")
    assert code == 0, err
    assert json.loads(out)["axes"][axis]["sn_initial"] == row["sn_initial"]


def _exported(capsys: pytest.CaptureFixture[str], store: Path, tmp_path: Path
              ) -> list[dict[str, Any]]:
    code, _, err = _cli(capsys, "export", str(store), "-o", str(tmp_path / "x.csv"))
    assert code == 0, err
    with open(tmp_path / "x.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    code, _, err = _cli(capsys, "export", str(store), "-o", str(tmp_path / "x.json"))
    assert code == 0, err
    experiments = json.loads((tmp_path / "x.json").read_text())["experiments"]
    assert [r["key"] for r in rows] == [e["key"] for e in experiments]
    assert [r["status"] for r in rows] == [e["status"] for e in experiments]
    return experiments


@pytest.mark.parametrize("backend", list(CASES))
@pytest.mark.parametrize("tripped", [1, 2])
def test_a_start_that_trips_is_scored_and_named_everywhere(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], backend: str, tripped: int) -> None:
    axis = CASES[backend][0]
    campaign, store = _campaign(tmp_path, backend, tripped), tmp_path / "c.sqlite"
    if tripped == 1:  # the command line's own run once per backend
        code, out, err = _cli(capsys, "run", str(campaign), "--store", str(store))
        assert code == 0, err
        _no_undefined(out + err)
        assert "(penalised: 1 of 3 tripped: feedrate" in out + err
        result = tt.resume(store)
    else:
        result = tt.tune(campaign, store=store)
    outcome = result.axes[axis]
    assert math.isfinite(outcome.sn_initial) and outcome.initial_penalised == tripped
    assert sorted(t.noise["feedrate"] for t in outcome.initial_trips) == \
        _tripped_levels(backend, tripped)
    assert result.average_sn_increase_db is not None
    assert math.isfinite(result.average_sn_increase_db)
    frame = result.to_pandas()
    assert "metric.max_following_error" in frame.columns
    start = frame[frame["key"].str.startswith(f"doe1/{axis}/initial/")]
    assert list(start["status"]).count("tripped") == tripped
    assert start["y"].isna().sum() == tripped
    _check_store(capsys, store, backend, tripped, tmp_path)


@pytest.mark.parametrize("backend", list(CASES))
def test_a_start_that_trips_everywhere_stops_and_names_every_run(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], backend: str) -> None:
    campaign, store = _campaign(tmp_path, backend, 3), tmp_path / "c.sqlite"
    code, out, err = _cli(capsys, "run", str(campaign), "--store", str(store))
    assert code == 1
    (line,) = err.strip().splitlines()
    levels = CASES[backend][1]
    assert "initial gains: every experiment tripped" in line and "3 of 3 tripped" in line
    assert all(f"feedrate {v:g}" in line for v in levels)
    assert "lower them" in line

    code, out, err = _cli(capsys, "status", str(store))
    assert code == 0, err
    _no_undefined(out)
    assert "failed: " in out and "nothing to retry" in out and "best gains so far: " in out
    code, out, err = _cli(capsys, "status", str(store), "--json")
    doc = json.loads(out)
    assert doc["status"] == "failed" and len(doc["problems"]) == 3
    assert doc["best_gains_so_far"]  # the starting gains, never null
    for name in ("r.html", "r.md"):
        assert _cli(capsys, "report", str(store), "-o", str(tmp_path / name))[0] == 0
        text = (tmp_path / name).read_text()
        assert "every experiment tripped" in text
        assert all(f"feedrate {v:g}" in text for v in levels)
    assert len(_exported(capsys, store, tmp_path)) == 3
    code, _, err = _cli(capsys, "resume", str(store))
    assert code == 1 and "every experiment tripped" in err
    with pytest.raises(CampaignFailed, match="every experiment tripped"):
        tt.tune(campaign, store=tmp_path / "api.sqlite")
    with pytest.raises(CampaignFailed, match="every experiment tripped"):
        tt.resume(tmp_path / "api.sqlite")
    frame = tt.CampaignResult.from_store(store).to_pandas()
    assert list(frame["status"]) == ["tripped"] * 3
    # A tripped run keeps the metrics its backend logged up to the trip.
    assert frame["metric.max_following_error"].notna().all()


def test_status_after_ctrl_c_names_the_starting_gains_as_best_so_far(
        analytic_campaign: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from taguchi_tune.backends.analytic import AnalyticBackend
    from taguchi_tune.backends.base import ExperimentOutcome, ExperimentRequest

    class CtrlC(AnalyticBackend):
        """Interrupted by the user in the first stage, after the baseline."""

        def run_one(self, request: ExperimentRequest) -> ExperimentOutcome:
            if "/s1/" in request.key:
                raise KeyboardInterrupt
            return super().run_one(request)

    store = tmp_path / "c.sqlite"
    with pytest.raises(KeyboardInterrupt):
        tt.tune(analytic_campaign, store=store, backend=CtrlC())
    config = tt.load_campaign(analytic_campaign)
    first = next(iter(config.all_groups.values()))
    code, out, _ = _cli(capsys, "status", str(store))
    assert code == 0 and "None" not in out
    (line,) = [x for x in out.splitlines() if x.startswith("best gains so far: ")]
    doc = json.loads(_cli(capsys, "status", str(store), "--json")[1])
    best = doc["best_gains_so_far"]
    assert best == {first.representative: {k: float(v) for k, v in first.initial.items()}}
    assert line == "best gains so far: " + "; ".join(
        f"{a} " + " ".join(f"{k}={v:g}" for k, v in g.items()) for a, g in best.items())


def test_a_store_written_before_trips_were_penalised_still_reads(
        analytic_campaign: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Earlier releases stored null for the S/N of a tripping start (and the averages)."""
    from taguchi_tune.campaign.store import CampaignStore

    store = tmp_path / "old.sqlite"
    tt.tune(analytic_campaign, store=store)
    with CampaignStore.open(store) as writer:
        doc = dict(writer.campaign().summary)
        axis = next(iter(doc["axes"]))
        new = {"initial_penalised", "final_penalised", "initial_trips", "final_trips", "noise"}
        doc["axes"] = {**doc["axes"], axis: {
            k: v for k, v in doc["axes"][axis].items() if k not in new}
            | {"sn_initial": None, "sn_increase_db": None, "mean_reduction_pct": None}}
        doc["average_sn_increase_db"] = None
        writer.set_summary(doc)
    code, out, err = _cli(capsys, "status", str(store))
    assert code == 0, err
    row = next(line for line in out.splitlines() if line.startswith(axis + " ")).split()
    assert row.count("-") == 3 and "None" not in out  # S/N initial, increase, mean -%
    assert _cli(capsys, "report", str(store), "-o", str(tmp_path / "r.html"))[0] == 0
    result = tt.resume(store)
    assert math.isnan(result.axes[axis].sn_initial) and result.axes[axis].initial_trips == ()
