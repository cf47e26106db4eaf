"""A store whose decisions a newer release wrote still shows: status, its JSON and the report.

Decisions are typed records with a version (docs/store.md); a reader of an older release
cannot type a newer record, but it only shows decisions (a strategy rebuilds its own from the
history), so the record is kept as stored and says so, instead of a traceback.
"""

from __future__ import annotations

import json
import sqlite3

from strategy_conformance import register_examples

from taguchi_tune.cli import main
from taguchi_tune.tuning.base import OtherDecision, read_decision

CAMPAIGN = """
name = "bowl rig"
[backend]
kind = "bowl"
target = { Pgain = 42.0 }
[factors.Pgain]
integer = false
bounds = [1, 300]
resolution = 0.5
[axes.X]
initial = { Pgain = 40 }
windows = { Pgain = [20, 40, 60] }
[doe1]
noise = { feedrate = [1000, 2000] }
max_stages = 1
"""


def test_a_newer_record_is_kept_as_stored():
    record = read_decision({"kind": "taguchi-stage", "version": 9, "stage": 1})
    assert isinstance(record, OtherDecision)
    assert "version 9, written by a newer release" in record.describe()
    assert record.to_json()["version"] == 9
    broken = read_decision({"kind": "taguchi-stage", "version": 1})
    assert isinstance(broken, OtherDecision) and "unreadable (KeyError" in broken.describe()


def test_status_and_report_of_a_store_with_a_newer_decision(tmp_path, capsys):
    register_examples()  # the bowl backend of docs/extending.md
    campaign = tmp_path / "c.toml"
    campaign.write_text(CAMPAIGN)
    store = tmp_path / "c.sqlite"
    assert main(["run", str(campaign), "--store", str(store), "--quiet"]) == 0
    with sqlite3.connect(store) as db:
        (text,) = db.execute("SELECT decision_json FROM stage WHERE decision_json IS NOT NULL"
                             " ORDER BY idx LIMIT 1").fetchone()
        doc = json.loads(text)
        doc["version"] = 9
        db.execute("UPDATE stage SET decision_json = ? WHERE decision_json = ?",
                   (json.dumps(doc), text))
    capsys.readouterr()
    assert main(["status", str(store)]) == 0
    out = capsys.readouterr().out
    assert "decision of kind taguchi-stage (version 9, written by a newer release" in out
    assert main(["status", str(store), "--json"]) == 0
    stages = json.loads(capsys.readouterr().out)["stages"]
    assert sum(s["decision_as_stored"] for s in stages) == 1
    assert main(["report", str(store), "--out", str(tmp_path / "r.html")]) == 0
    assert "written by a newer release" in (tmp_path / "r.html").read_text()
