"""Names and messages from a store cannot drive the terminal or a spreadsheet."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from taguchi_tune.backends import ExperimentOutcome, ExperimentRequest
from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.cli import main

NAME = "Rig \x1b[2J\x07 =1+1"
FORMULA = "=HYPERLINK(\"http://x\",\"y\")"


@pytest.fixture
def odd_store(tmp_path: Path) -> Path:
    path = tmp_path / "odd.sqlite"
    with CampaignStore.create(path, NAME, {"backend": {"kind": "external"}}, "") as store:
        stage = store.add_stage(0, f"stage {NAME}", "stage", {"windows": {}})
        request = ExperimentRequest(key="k1", axes=("M5",), gains={"M5": {"KP": 1.0}},
                                    noise={"feedrate": 1.0})
        (record,) = store.plan_experiments(stage, [request])
        store.claim([record.id])
        store.record(record.id, ExperimentOutcome.failed(FORMULA))
    return path


def test_status_text_escapes_control_characters(odd_store: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["status", str(odd_store)]) == 0
    out = capsys.readouterr().out
    assert "\x1b" not in out and "\x07" not in out
    assert "\\x1b[2J" in out


def test_export_csv_defuses_formulas(odd_store: Path, tmp_path: Path) -> None:
    out = tmp_path / "e.csv"
    assert main(["export", str(odd_store), "-o", str(out)]) == 0
    with out.open(newline="") as handle:
        (row,) = list(csv.DictReader(handle))
    assert row["message"] == "'" + FORMULA
    assert row["M5.KP"] == "1.0"
