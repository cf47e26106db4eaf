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


def test_report_files_and_terminal_escape_a_stored_unit(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    # A unit with an escape sequence is refused in a campaign file (tests/cli/test_bad_inputs);
    # one that reached a store anyway (a backend's description, an older version) is shown
    # escaped in every output, and matplotlib's missing-glyph warning never prints it raw.
    path = tmp_path / "u.sqlite"
    unit = "m\x1b[31mm"
    with CampaignStore.create(path, "units", {"backend": {"kind": "external"},
                                              "units": {"position": unit}}, "") as store:
        store.set_backend({"name": "external", "units": {"velocity": unit}})
        stage = store.add_stage(0, "baseline", "baseline", {"windows": {}})
        request = ExperimentRequest(key="k1", axes=("M5",), gains={"M5": {"KP": 1.0}},
                                    noise={"feedrate": 1.0})
        (record,) = store.plan_experiments(stage, [request])
        store.claim([record.id])
        t = [0.0, 0.05, 0.1]
        store.record(record.id, ExperimentOutcome(
            status="done", y=1.0, traces={"t": t, "M5.position_error": [0.0, 1.0, 0.5],
                                          "M5.velocity_error": [0.0, 2.0, 1.0]}))
    for name in ("r.html", "r.md"):
        assert main(["report", str(path), "-o", str(tmp_path / name)]) == 0
        text = (tmp_path / name).read_text()
        assert "\x1b" not in text
        if name.endswith(".html"):  # in the SVG's labels (Markdown's figures are images)
            assert "following error (m\\x1b[31mm)" in text
    captured = capsys.readouterr()
    assert "\x1b" not in captured.err + captured.out
    assert "Warning" not in captured.err, captured.err
