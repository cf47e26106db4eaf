"""The HTML report: self-contained, escaped, and with the paper's figures and tables."""

from __future__ import annotations

import re
from collections import Counter
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest
from report_stores import EVIL, EVIL_AXIS, EVIL_FACTOR

from taguchi_tune.errors import InputError
from taguchi_tune.report import load_report_model, write_report


class _Page(HTMLParser):
    """Collects what the tests look for: elements with classes, ids, bold cells, resources."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: Counter[str] = Counter()
        self.classes: Counter[tuple[str, str]] = Counter()
        self.ids: Counter[str] = Counter()
        self.resources: list[str] = []
        self.tables: list[dict[str, object]] = []
        self._cell: list[str] | None = None
        self._bold = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        self.tags[tag] += 1
        for c in (a.get("class") or "").split():
            self.classes[(tag, c)] += 1
        if a.get("id"):
            self.ids[a["id"] or ""] += 1
        for key in ("src", "href", "xlink:href"):
            value = a.get(key)
            if value and not value.startswith("#"):
                self.resources.append(value)
        if tag == "table":
            self.tables.append({"class": a.get("class"), "rows": []})
        elif tag == "tr" and self.tables:
            self.tables[-1]["rows"].append([])  # type: ignore[attr-defined]
        elif tag == "td":
            self._cell, self._bold = [], "bold" in (a.get("class") or "")

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)

    def handle_endtag(self, tag: str) -> None:
        if tag == "td" and self._cell is not None:
            self.tables[-1]["rows"][-1].append(("".join(self._cell), self._bold))  # type: ignore[index]
            self._cell = None


def _page(path: Path) -> _Page:
    page = _Page()
    page.feed(path.read_text(encoding="utf-8"))
    return page


def test_demo_like_report_has_the_figures_and_tables(traced_store: Path, traced_html: Path
                                                     ) -> None:
    m = load_report_model(traced_store)
    page = _page(traced_html)
    figures = {c: n for (t, c), n in page.classes.items() if t == "figure"}
    assert figures["summary"] == 1
    assert figures["response"] == len(m.stages)  # Figs. 7 and 9, one per analysed stage
    n_measured = len(m.measurements) + sum(s.confirmation is not None for s in m.stages)
    n_best = sum(bool(s.best_run_traces) for s in m.stages)
    # Figs. 6, 8, 10, 12, 13, and one start-against-final figure per study.
    assert len(m.final_traces) == len({s.study for s in m.stages})
    assert figures["traces"] == n_measured + n_best + len(m.final_traces)
    assert figures["contour"] == 1  # the machining path, all measurements compared
    machine = [v for v in m.measurements if len(v.axes) > 1]
    machine += [s.confirmation for s in m.stages if s.mode == "machine" and s.confirmation]
    tables = Counter(str(t["class"]) for t in page.tables)
    assert tables["overview"] == tables["final"] == 1
    assert tables["windows"] == len({s.study for s in m.stages})  # Tables 4 and 5
    assert tables["runs"] == sum(len(s.axes) for s in m.stages)  # Table 3
    # One ANOVA per axis; one table of contributions for a saturated multi-axis stage.
    assert tables["anova"] == len(m.stages)
    assert tables["prediction"] == len(m.stages)
    (contour,) = [t for t in page.tables if t["class"] == "contour"]
    assert len(contour["rows"]) - 1 == sum(len(v.traces) for v in machine)  # type: ignore
    assert page.tags["svg"] == sum(figures.values())


def test_final_table_shows_every_axis_and_the_paper(traced_store: Path, traced_html: Path
                                                    ) -> None:
    m = load_report_model(traced_store)
    (final,) = [t for t in _page(traced_html).tables if t["class"] == "final"]
    rows = final["rows"][1:]  # type: ignore[index]
    assert [r[0][0] for r in rows] == [*m.axes, "average"]
    for r, result in zip(rows, m.axis_results, strict=False):
        assert float(r[5][0]) == pytest.approx(result.sn_final - result.sn_initial, abs=0.006)
    assert [rows[0][6][0], rows[0][8][0]] == ["5.8", "47.4"]  # the paper's M1 (Fig. 14)
    assert [rows[-1][6][0], rows[-1][8][0]] == ["8.5", "61.4"]


def test_preferred_levels_are_bold(traced_store: Path, traced_html: Path) -> None:
    # Tables 4 and 5: in each stage's three level columns exactly the argmax-S/N one is bold.
    m = load_report_model(traced_store)
    windows = [t for t in _page(traced_html).tables if t["class"] == "windows"]
    studies = list(dict.fromkeys(s.study for s in m.stages))
    for study, table in zip(studies, windows, strict=True):
        stages = [s for s in m.stages if s.study == study]
        for row in table["rows"][1:]:  # type: ignore[index]
            axis, factor = row[0][0], row[1][0]
            for k, stage in enumerate(stages):
                cells = row[2 + 3 * k: 5 + 3 * k]
                assert analysis_of(stage, axis) is not None
                sn = stage.analysis[axis]["response_table"]["sn"][factor]  # type: ignore[index]
                assert [bold for _, bold in cells] == [i == int(np.argmax(sn)) for i in range(3)]
                levels = stage.windows[axis][factor]
                assert [float(text) for text, _ in cells] == pytest.approx(levels)


def analysis_of(stage: object, axis: str) -> object:
    return (getattr(stage, "analysis", None) or {}).get(axis)


def test_self_contained_no_network_no_script(traced_html: Path) -> None:
    text = traced_html.read_text(encoding="utf-8")
    page = _page(traced_html)
    assert page.tags["script"] == page.tags["link"] == page.tags["img"] == 0
    assert page.tags["iframe"] == page.tags["object"] == 0
    # Only in-page references and data: URIs (the colour bar's image), nothing to fetch.
    assert all(r.startswith(("#", "data:")) for r in page.resources)
    assert "@import" not in text and "url(http" not in text
    assert "Content-Security-Policy" in text and "default-src 'none'" in text
    assert "@media print" in text


def test_element_ids_are_unique(traced_html: Path) -> None:
    # Many inline SVGs in one page: matplotlib's clip-path and glyph ids must not collide.
    page = _page(traced_html)
    assert page.ids and max(page.ids.values()) == 1
    text = traced_html.read_text(encoding="utf-8")
    referenced = set(re.findall(r'(?:url\(#|href="#)([^)"]+)', text))
    assert referenced <= set(page.ids)


def test_user_strings_are_escaped(unfinished_store: Path, handmade_store: Path,
                                  tmp_path: Path) -> None:
    for store in (unfinished_store, handmade_store):
        out = write_report(store, tmp_path / f"{store.stem}.html")
        text = out.read_text(encoding="utf-8")
        page = _page(out)
        assert page.tags["script"] == 0 and page.tags["b"] == text.count("<b>")
        assert "<script" not in text and "alert('x')</script>" not in text
        assert "&lt;script&gt;alert(&#x27;x&#x27;)&lt;/script&gt;" in text
    text = (tmp_path / "handmade.html").read_text(encoding="utf-8")
    assert EVIL_FACTOR not in text and EVIL_AXIS not in text and EVIL not in text
    assert "&lt;script&gt;alert(&#x27;factor&#x27;)&lt;/script&gt;" in text
    assert "rig said &lt;script&gt;" in text


def test_unfinished_report_says_where_it_stopped(unfinished_store: Path, tmp_path: Path
                                                 ) -> None:
    m = load_report_model(unfinished_store)
    out = write_report(unfinished_store, tmp_path / "unfinished.html")
    page = _page(out)
    text = out.read_text(encoding="utf-8")
    assert page.classes[("p", "notice")] >= 1
    assert f"stopped in {m.stopped_in}" in text and "taguchi-tune resume" in text
    problems = [t for t in page.tables if t["class"] == "problems"]
    assert len(problems[0]["rows"]) - 1 == len(m.problems)  # type: ignore[arg-type]
    assert page.classes[("table", "best-so-far")] == 1
    runs = [t for t in page.tables if t["class"] == "runs"]
    assert any(c[0] == "pending" for t in runs for r in t["rows"] for c in r)  # type: ignore


def test_no_traces_says_so(plain_store: Path, tmp_path: Path) -> None:
    out = write_report(plain_store, tmp_path / "plain.html")
    page = _page(out)
    assert page.classes[("figure", "traces")] == page.classes[("figure", "contour")] == 0
    assert "No traces stored for these runs" in out.read_text(encoding="utf-8")


def test_bad_inputs(tmp_path: Path, traced_store: Path) -> None:
    with pytest.raises(InputError):
        write_report(tmp_path / "missing.sqlite", tmp_path / "r.html")
    with pytest.raises(InputError):
        write_report(traced_store, tmp_path / "no" / "such" / "r.html")
    with pytest.raises(InputError):
        write_report(traced_store, tmp_path / "r.pdf", format="pdf")  # type: ignore[arg-type]


def test_a_fresh_store_gives_a_report(tmp_path: Path) -> None:
    from taguchi_tune.campaign.store import CampaignStore

    CampaignStore.create(tmp_path / "fresh.sqlite", "fresh", {}, "").close()
    out = write_report(tmp_path / "fresh.sqlite", tmp_path / "fresh.html")
    text = out.read_text(encoding="utf-8")
    assert "no stage has started yet" in text and "<figure" not in text
    md = write_report(tmp_path / "fresh.sqlite", tmp_path / "fresh.md", format="md")
    assert md.read_text(encoding="utf-8").startswith("# Tuning report: fresh")
