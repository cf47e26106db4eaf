"""Figure helpers: trace decimation keeps the peaks; SVG ids are prefixed consistently."""

from __future__ import annotations

import re

import numpy as np
from matplotlib.figure import Figure

from taguchi_tune.report.figures import decimate, svg_text


def test_decimate_keeps_extremes_and_bounds_points() -> None:
    rng = np.random.default_rng(7)
    t = np.arange(10_000) * 0.05
    y = rng.normal(size=t.size)
    y[1234], y[8765] = 25.0, -30.0  # isolated spikes a stride would miss
    td, yd = decimate(t, y, max_points=600)
    assert len(td) == len(yd) <= 600
    assert yd.max() == 25.0 and yd.min() == -30.0
    assert np.all(np.diff(td) > 0)  # still a time series
    short_t, short_y = decimate(t[:100], y[:100], max_points=600)
    assert np.array_equal(short_y, y[:100])


def test_svg_ids_are_prefixed_and_resolved() -> None:
    fig = Figure(figsize=(2, 2))
    ax = fig.subplots()
    ax.plot([0, 1], [1, 0])
    ax.set_title("label")
    svg = svg_text(fig, "fig-x")
    assert svg.startswith("<svg") and "<?xml" not in svg and "DOCTYPE" not in svg
    ids = set(re.findall(r'id="([^"]+)"', svg))
    assert ids and all(i.startswith("fig-x-") for i in ids)
    assert set(re.findall(r'(?:url\(#|href="#)([^)"]+)', svg)) <= ids


def _page(store: object) -> str:
    from taguchi_tune.report.document import build_document
    from taguchi_tune.report.html import render_html
    from taguchi_tune.report.model import load_report_model

    return render_html(build_document(load_report_model(store)), "t")


def test_the_same_report_twice_is_the_same_page(traced_store, handmade_store,
                                                monkeypatch) -> None:
    # Stable figure ids and no creation date: a report made again from the same store is
    # byte for byte the same page (diffable, cacheable by the live view).
    monkeypatch.setenv("SOURCE_DATE_EPOCH", "0")
    for store in (traced_store, handmade_store):
        assert _page(store) == _page(store)


def test_the_report_starts_no_process(traced_store, tmp_path, monkeypatch) -> None:
    # A fork of a process whose native threads hold a lock can wait for ever; the report
    # draws its figures in this process, so none is forked, spawned or left behind.
    import multiprocessing
    import os

    from taguchi_tune.report import write_report

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("the report started a process")

    monkeypatch.setattr(os, "fork", refuse)
    monkeypatch.setattr(multiprocessing.process.BaseProcess, "start", refuse)
    write_report(traced_store, tmp_path / "r.html")
    write_report(traced_store, tmp_path / "r.md", format="md")
    assert multiprocessing.active_children() == []
