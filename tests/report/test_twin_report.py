"""The report's Twin section (docs/report.md, "Twin") on a store tuned with the twin strategy.

The store (``twin_report_stores``) holds known candidates: their gains, the twin's predicted
S/N in each batch's plan and decision, and the machine's runs (one tripped). The section must
list every candidate with exactly those values (the measured S/N recomputed here from the
stored y values with the paper's smaller-the-better formula, not read from the report), say
which fall within the prediction's interval, show the fit quality of the twin that
``taguchi_tune.fit_twin`` fits to the same store, and be absent from any other campaign's
report.
"""

from __future__ import annotations

import math
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from twin_report_stores import BATCHES, HALF_WIDTH, TRIPPED, add_batch, write_twin_store

from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.report import write_report


class _Tables(HTMLParser):
    """Tables by class (cell texts) and figure classes of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[str]]] = {}
        self.figures: list[str] = []
        self.ids: list[str] = []
        self._rows: list[list[str]] | None = None
        self._cell: list[str] | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if a.get("id"):
            self.ids.append(a["id"] or "")
        if tag == "table":
            self._rows = self.tables.setdefault(a.get("class") or "", [])
        elif tag == "tr" and self._rows is not None:
            self._rows.append([])
        elif tag == "td":
            self._cell = []
        elif tag == "figure":
            self.figures.append(a.get("class") or "")

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)

    def handle_endtag(self, tag: str) -> None:
        if tag == "td" and self._cell is not None and self._rows is not None:
            self._rows[-1].append("".join(self._cell))
            self._cell = None
        elif tag == "table":
            self._rows = None


def _read(path: Path) -> _Tables:
    page = _Tables()
    page.feed(path.read_text(encoding="utf-8"))
    return page


@pytest.fixture(scope="module")
def twin_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_twin_store(tmp_path_factory.mktemp("twin"))


def _measured_sn(store: Path) -> dict[tuple[int, str], float]:
    """S/N = -10 log10(mean y^2) of each candidate's runs (-inf when one tripped)."""
    out: dict[tuple[int, str], list[Any]] = {}
    with CampaignStore.open(store, readonly=True) as s:
        for e in s.experiments():
            parts = e.key.split("/")
            if parts[2].startswith("w"):
                out.setdefault((int(parts[2][1:]), parts[3]), []).append(e.y)
    return {k: (-math.inf if any(v is None for v in ys)
                else -10 * math.log10(float(np.mean(np.square(ys))))) for k, ys in out.items()}


def test_every_candidate_with_its_prediction_measurement_and_interval(twin_store: Path,
                                                                        tmp_path: Path) -> None:
    page = _read(write_report(twin_store, tmp_path / "r.html"))
    assert "twin" in page.ids
    rows = page.tables["twin-candidates"][1:]
    measured = _measured_sn(twin_store)
    expected = []
    for b, batch in enumerate(BATCHES):
        for label, (gains, predicted) in batch.items():
            sn = measured[(b + 1, label)]
            within = ("tripped" if (b, label) in TRIPPED
                      else "yes" if abs(sn - predicted) <= HALF_WIDTH else "no")
            expected.append([str(b + 1), label, " ".join(f"{k}={v:g}" for k, v in gains.items()),
                             f"{predicted:.2f}", f"{HALF_WIDTH:.2f}",
                             "-inf (tripped)" if sn == -math.inf else f"{sn:.2f}", within])
    assert rows == expected
    assert {r[-1] for r in rows} == {"yes", "no", "tripped"}  # the store covers all three
    decisions = page.tables["twin-batches"][1:]
    assert [r[0] for r in decisions] == ["DOE-I X twin 1", "DOE-I X twin 2"]
    assert all(r[1].startswith("twin batch") and "NRMSE" in r[3] for r in decisions)
    assert {"twin-sn", "twin-overlays"} <= set(page.figures)


def test_the_fit_quality_is_the_fitted_twins(twin_store: Path, tmp_path: Path) -> None:
    import taguchi_tune as tt

    page = _read(write_report(twin_store, tmp_path / "r.html"))
    twin = tt.fit_twin(twin_store, max_nrmse=0.25, max_fit_moves=6)  # the campaign's options
    rows = page.tables["twin-fit"][1:]
    assert [(r[0], r[2], r[3]) for r in rows] == [
        (m.key, "fitted" if m.in_fit else "held out", f"{100 * m.nrmse:.1f}")
        for m in twin.quality.moves]
    assert any(r[2] == "held out" for r in rows)
    params = {r[0]: r[1] for r in page.tables["twin-parameters"][1:]}
    assert params["tau1"] == f"{twin.model.tau1:.6g}"


def test_a_batch_being_measured_and_a_record_with_fewer_fields(tmp_path: Path,
                                                                monkeypatch) -> None:
    from taguchi_tune.tuning.twin import TwinDecision

    store = write_twin_store(tmp_path, batches=1)
    add_batch(store, 1, decide=False, finish=3)  # c1 measured at every level, c2 not yet
    # A record with fewer fields (an older version's): what it lacks comes from the batch's
    # plan, or shows as a dash.
    fields = TwinDecision.fields
    monkeypatch.setattr(TwinDecision, "fields", lambda self: {
        k: v for k, v in fields(self).items() if k not in ("half_width_db", "measured_sn")})
    page = _read(write_report(store, tmp_path / "r.html"))
    rows = page.tables["twin-candidates"][1:]
    assert [r[:2] for r in rows] == [["1", "c1"], ["1", "c2"], ["1", "c3"], ["2", "c1"],
                                     ["2", "c2"]]
    assert [r[3] for r in rows] == ["19.50", "19.30", "22.00", "19.60", "20.50"]
    assert {r[4] for r in rows} == {"0.50"}  # the plans' interval
    assert [r[5:] for r in rows] == [["\u2014", "\u2014"]] * 4 + [["\u2014", "pending"]]
    decisions = page.tables["twin-batches"][1:]
    assert decisions[-1][1:3] == ["pending", "\u2014"]  # batch 2: no decision yet


def test_other_campaigns_have_no_twin_section(traced_html: Path) -> None:
    page = _read(traced_html)
    assert "twin" not in page.ids and "twin-candidates" not in page.tables
