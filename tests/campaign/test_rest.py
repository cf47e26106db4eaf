"""Gains that do not let the axis come to rest are named everywhere (docs/campaigns.md,
"Coming to rest"): the run's table, ``status`` (text and JSON), the report, the Python API."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from paper_campaign import PAPER_FACTORS

import taguchi_tune as tt
from taguchi_tune.cli import main

RIG = Path(__file__).resolve().parents[2] / "examples" / "pid_rig" / "rig.py"

#: The simulated M2 with the gains of docs/results.md's limit cycle as the start, and windows
#: that stay in its basin: start and final both swing at rest.
SIMULATOR = """
name = "limit cycle, simulator"
seed = 3
[backend]
kind = "simulator"
""" + PAPER_FACTORS + """[axes.Z]
motor = "CSMG-06"
initial = {KP = 101, KI = 18, KL = 4144, KF = 2250}
windows = {KP = [96, 101, 106], KI = [17, 18, 19], KL = [4044, 4144, 4244], KF = [2200, 2250, 2300]}
[doe1]
max_stages = 1
"""

def _rig(initial: str, windows: str, safety: str = "") -> str:
    """The example rig's own campaign (examples/pid_rig) with other starting gains, windows,
    one stage and ``safety`` keys added; the program run with this interpreter."""
    text = (RIG.parent / "campaign.toml").read_text()
    for old, new in (('command = "python3 rig.py"', f'command = "{sys.executable} {RIG}"'),
                     ("initial = { Pgain = 30, Igain = 0, FF1 = 0, FF2 = 0, maxerrorI = 1 }",
                      f"initial = {{ {initial} }}"),
                     ("windows = { Pgain = [20, 40, 60], Igain = [0, 50, 100], FF1 = [0.0, 0.5, "
                      "1.0], FF2 = [0.0, 0.004, 0.008], maxerrorI = [0.1, 0.5, 1.0] }",
                      f"windows = {{ {windows} }}"),
                     ("max_stages = 4", "max_stages = 1"),
                     ("[safety]\n", f"[safety]\n{safety}")):
        assert old in text, old
        text = text.replace(old, new)
    return text


#: The rig (with its stiction) from gains that hunt at rest: a weak proportional gain under a
#: strong integrator; the stage moves away from them.
HUNTING = ("Pgain = 30, Igain = 2000, FF1 = 1, FF2 = 0, maxerrorI = 5",
           "Pgain = [100, 150, 200], Igain = [0, 200, 400], FF1 = [0.9, 1.0, 1.1], "
           "FF2 = [0, 0.004, 0.008], maxerrorI = [1, 2, 5]")


def _cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_a_final_in_a_limit_cycle_is_named_in_every_output(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    campaign, store = tmp_path / "c.toml", tmp_path / "c.sqlite"
    campaign.write_text(SIMULATOR)
    code, out, err = _cli(capsys, "run", str(campaign), "--store", str(store))
    assert code == 0, err
    assert "! Z initial gains: 3 of 3 experiments do not come to rest" in out
    assert "! Z final gains: 3 of 3 experiments do not come to rest" in out

    code, out, err = _cli(capsys, "status", str(store), "--json")
    assert code == 0, err
    row = json.loads(out)["axes"]["Z"]
    for label in ("initial", "final"):
        rest = row[f"{label}_rest"]
        assert rest["checked"] == rest["not_at_rest"] == 3
        assert rest["largest_swing"] > 1000  # counts: docs/results.md's 1480
    code, out, err = _cli(capsys, "status", str(store))
    assert code == 0 and "Z final gains: 3 of 3 experiments do not come to rest" in out

    report = tmp_path / "r.html"
    code, _, err = _cli(capsys, "report", str(store), "-o", str(report))
    assert code == 0, err
    assert "Not at rest: Z initial gains: 3 of 3" in report.read_text()
    assert tt.CampaignResult.from_store(store).axes["Z"].final_rest["not_at_rest"] == 3
    # The live view's latest experiment says so too.
    from taguchi_tune.serve.reading import look
    from taguchi_tune.serve.views import SvgCache, text_sections

    latest = text_sections(look(str(store)), None, SvgCache())["live-latest"]
    assert "came to rest" in latest and "no: " in latest and "peak-to-peak at standstill" in latest


def test_a_rig_program_whose_current_gains_hunt_is_told_so(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    campaign, store = tmp_path / "rig.toml", tmp_path / "rig.sqlite"
    campaign.write_text(_rig(*HUNTING))
    code, out, err = _cli(capsys, "run", str(campaign), "--store", str(store))
    assert code == 0, err
    assert "! X initial gains: 3 of 3 experiments do not come to rest" in out
    assert " mm with the command standing still" in out
    assert "X final gains" not in out  # the adopted gains hold the carriage still
    code, out, err = _cli(capsys, "status", str(store), "--json")
    row = json.loads(out)["axes"]["X"]
    final, initial = row["final_rest"], row["initial_rest"]
    assert final["checked"] == initial["checked"] == initial["not_at_rest"] == 3
    assert final["not_at_rest"] == 0
    assert final["largest_swing"] < 0.2 * initial["largest_swing"]
    code, out, err = _cli(capsys, "export", str(store), "-o", str(tmp_path / "x.json"))
    assert code == 0, err
    experiments = json.loads((tmp_path / "x.json").read_text())["experiments"]
    flagged = [e for e in experiments if e.get("metric.not_at_rest")]
    assert {e["key"].split("/")[2] for e in flagged} >= {"initial"}
    assert all(isinstance(e.get("metric.rest_swing"), float) for e in experiments
               if e["status"] == "done")


def _ringing_rows(mode: str) -> str:
    """The rig from gains that hold the carriage, with a stage whose weak Pgain under a strong
    Igain rings on at rest in most rows."""
    return _rig("Pgain = 60, Igain = 500, FF1 = 1, FF2 = 0, maxerrorI = 1",
                "Pgain = [10, 30, 60], Igain = [500, 1000, 2000], FF1 = [0.9, 1.0, 1.1], "
                "FF2 = [0, 0.004, 0.008], maxerrorI = [1, 2, 5]", f'not_at_rest = "{mode}"\n')


def test_not_at_rest_as_a_trip_is_scored_as_one(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """``[safety] not_at_rest = "trip"``: the same experiments, stored as trips with their
    swing in the message (and the index in y_partial); "report" keeps them as measurements."""
    stores = {}
    for mode in ("report", "trip"):
        campaign, stores[mode] = tmp_path / f"{mode}.toml", tmp_path / f"{mode}.sqlite"
        campaign.write_text(_ringing_rows(mode))
        code, out, err = _cli(capsys, "run", str(campaign), "--store", str(stores[mode]))
        assert code == 0, err
    frames = {m: tt.CampaignResult.from_store(s).to_pandas().set_index("key")
              for m, s in stores.items()}
    ringing = frames["report"].index[frames["report"]["metric.not_at_rest"] == True]  # noqa: E712
    assert len(ringing) >= 10  # most of the stage's 27 rows
    report = frames["report"]
    tripped = frames["trip"][frames["trip"]["status"] == "tripped"]
    already = set(report.index[report["status"] == "tripped"])  # the rig's own trips
    assert set(tripped.index) == set(ringing) | already
    tripped = tripped.loc[sorted(set(tripped.index) - already)]
    assert tripped["message"].str.startswith("X not at rest: the following error swings").all()
    assert tripped["y"].isna().all()
    assert (tripped["metric.y_partial"] == report.loc[tripped.index, "y"]).all()
    code, out, err = _cli(capsys, "status", str(stores["trip"]))
    assert code == 0 and "X not at rest" in out


def test_a_mistyped_not_at_rest_is_one_line_and_no_store(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    campaign, store = tmp_path / "typo.toml", tmp_path / "typo.sqlite"
    campaign.write_text(_ringing_rows("trips"))
    code, out, err = _cli(capsys, "run", str(campaign), "--store", str(store))
    assert code == 2 and not store.exists()
    line = campaign.read_text().splitlines().index('not_at_rest = "trips"') + 1
    assert err.strip().splitlines() == [
        f"taguchi-tune run: error: {campaign}, line {line}, key 'safety.not_at_rest': Input "
        "should be 'report' or 'trip' (got 'trips')"]


def test_trip_where_the_runs_are_not_checked_is_refused_at_the_door(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A program without a declared law (its traces are not read) and the paper's Design of
    Experiment II on the simulator (its machine runs log no servo period): one line naming the
    key, exit 2, no store."""
    rig = _ringing_rows("trip")
    for old in ('law = "linuxcnc_pid"', "law_settings = { error_previous_target = 0 }",
                "servo_period_s = 0.001", "log_period_s = 0.01"):
        assert old in rig
        rig = rig.replace(old, "")
    from taguchi_tune.paper import campaign_text

    cases = {"rig.toml": (rig, "axis runs", "read only with a declared law"),
             "paper.toml": (campaign_text() + '\n[safety]\nnot_at_rest = "trip"\n',
                            "machine runs", "the simulator's machine runs log no servo-period")}
    for name, (text, runs, why) in cases.items():
        campaign, store = tmp_path / name, tmp_path / f"{name}.sqlite"
        campaign.write_text(text)
        code, out, err = _cli(capsys, "run", str(campaign), "--store", str(store))
        assert code == 2 and not store.exists()
        (line,) = err.strip().splitlines()
        assert "key 'safety.not_at_rest'" in line and runs in line and why in line
