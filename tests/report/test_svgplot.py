"""The trace figures written as SVG directly are faithful charts of the data.

Each chart is read back as a reader reads it: the tick labels and their positions give the
data-to-point scale of each panel, and every drawn line, mapped back through it, must be the
(decimated) trace it stands for. The limits and ticks are those matplotlib itself chooses for
the same data (an Axes autoscaled and given four bins), and the titles, axis labels and legend
name what the data are.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from taguchi_tune.report.figures import decimate, start_final_figure, svg_text, trace_figure
from taguchi_tune.report.svgplot import tick_labels
from taguchi_tune.report.views import TraceRun

NS = {"s": "http://www.w3.org/2000/svg"}
MINUS = "\u2212"


def _runs(axis: str = "M5") -> list[TraceRun]:
    rng = np.random.default_rng(3)
    out = []
    for k, feed in enumerate((1350.0, 4000.0)):
        t = np.arange(1500) * 0.005
        cmd = 1000.0 * (k + 1) * np.sin(t)
        err = rng.normal(0.0, 5.0 + k, t.size)
        err[700] = 90.0  # a peak the decimation must keep and the chart must show
        out.append(TraceRun({"feedrate": feed}, "done", {
            "t": t, f"{axis}.command": cmd, f"{axis}.position_error": err,
            f"{axis}.velocity_error": 0.5 * err}))
    return out


def _number(label: str) -> float:
    return float(label.replace(MINUS, "-"))


def _panels(svg: str) -> list[ET.Element]:
    root = ET.fromstring(svg)
    return root.findall(".//s:g[@class='panel']", NS)


def _scale(panel: ET.Element, cls: str) -> tuple[float, float, list[float]]:
    """(slope, intercept, tick values) of data -> SVG points, read from the tick labels."""
    texts = panel.findall(f"s:text[@class='{cls}']", NS)
    values = [_number(t.text or "") for t in texts]
    pos = [float(t.get("x" if cls == "xtick" else "y", "nan")) for t in texts]
    if cls == "ytick":  # labels sit a third of their height below the tick
        pos = [p - 7 * 0.36 for p in pos]
    slope, intercept = np.polyfit(values, pos, 1)
    return float(slope), float(intercept), values


def _series(panel: ET.Element) -> list[np.ndarray]:
    out = []
    for path in panel.findall(".//s:path[@class='series']", NS):
        d = path.get("d", "")
        pts = [p.split() for p in d.replace("M", "L").split("L") if p]
        out.append(np.asarray(pts, float))
    return out


def test_one_axis_chart_draws_the_data_at_matplotlibs_limits_and_ticks() -> None:
    from matplotlib.figure import Figure

    runs = _runs()
    plot = trace_figure("M5 <initial> $gains$", runs, ["M5"], {"position": "counts"})
    svg = svg_text(plot, "fig-t")
    panels = _panels(svg)
    assert len(panels) == 3  # command/feedback, following error, velocity error
    err_panel = panels[1]
    ax_s, ax_i, xticks = _scale(err_panel, "xtick")
    ay_s, ay_i, yticks = _scale(err_panel, "ytick")
    lines = _series(err_panel)
    assert len(lines) == len(runs)
    for run, drawn in zip(runs, lines, strict=True):
        t, e = decimate(run.arrays["t"], run.arrays["M5.position_error"])
        assert drawn.shape == (t.size, 2)
        # A hundredth of a point of rounding, in data units.
        np.testing.assert_allclose((drawn[:, 0] - ax_i) / ax_s, t, atol=0.011 / abs(ax_s))
        np.testing.assert_allclose((drawn[:, 1] - ay_i) / ay_s, e, atol=0.011 / abs(ay_s))
        assert np.isclose((drawn[:, 1] - ay_i) / ay_s, 90.0, atol=0.02).any()  # the peak
    # The limits and ticks matplotlib gives the same data (autoscale, four bins).
    ax = Figure().subplots()
    for run in runs:
        ax.plot(*decimate(run.arrays["t"], run.arrays["M5.position_error"]))
    ax.locator_params(nbins=4)
    lo, hi = ax.get_ylim()
    assert yticks == pytest.approx([v for v in ax.get_yticks() if lo <= v <= hi])
    assert xticks == pytest.approx([v for v in ax.get_xticks()
                                    if ax.get_xlim()[0] <= v <= ax.get_xlim()[1]])
    frame = err_panel.find("s:rect[@class='frame']", NS)
    assert frame is not None
    top = float(frame.get("y", "0"))
    bottom = top + float(frame.get("height", "0"))
    assert (bottom - ay_i) / ay_s == pytest.approx(lo, rel=1e-3, abs=1e-3)
    assert (top - ay_i) / ay_s == pytest.approx(hi, rel=1e-3, abs=1e-3)
    # Titles, labels, legend: what the data are; user text escaped as XML, `$` literal.
    root = ET.fromstring(svg)
    texts = ["".join(t.itertext()) for t in root.iter("{http://www.w3.org/2000/svg}text")]
    assert "following error (counts)" in texts and "time (s)" in texts
    assert "M5 <initial> $gains$" in texts and "<initial>" not in svg
    legend = [t.text for t in root.findall(".//s:g[@class='legend']/s:text", NS)]
    assert legend == ["feedrate 1350", "feedrate 4000"]
    # The command dashed, the feedback solid, in each run's colour.
    cmd_paths = panels[0].findall(".//s:path[@class='series']", NS)
    assert [p.get("stroke-dasharray") is not None for p in cmd_paths] == [True, False] * 2


def test_shared_axes_label_only_the_outer_panels_and_share_limits() -> None:
    start, final = _runs(), _runs()
    final = [TraceRun(r.noise, "done", {**r.arrays, "M5.position_error":
                                        0.1 * r.arrays["M5.position_error"]}) for r in final]
    svg = svg_text(start_final_figure("M5", start, final, ["M5"]), "fig-sf")
    panels = _panels(svg)
    assert len(panels) == 4  # 2 rows (command, error) x 2 noise levels
    counts = [(len(p.findall("s:text[@class='xtick']", NS)),
               len(p.findall("s:text[@class='ytick']", NS))) for p in panels]
    assert [c > 0 for c, _ in counts] == [False, False, True, True]  # bottom row only
    assert [c > 0 for _, c in counts] == [True, False, True, False]  # first column only
    # The error row's two panels share one y scale: the largest error of both is in range.
    frames = [p.find("s:rect[@class='frame']", NS) for p in panels[2:]]
    assert frames[0] is not None and frames[1] is not None
    assert frames[0].get("y") == frames[1].get("y")
    ay_s, ay_i, _ = _scale(panels[2], "ytick")
    for panel in panels[2:]:
        for drawn in _series(panel):
            y = (drawn[:, 1] - ay_i) / ay_s
            assert y.max() <= 90.0 * 1.06 and y.min() >= -90.0 * 1.06


def test_tick_labels_state_each_tick_with_the_fewest_digits() -> None:
    assert tick_labels(np.array([0.0, 0.25, 0.5])) == ["0.00", "0.25", "0.50"]
    assert tick_labels(np.array([-2000.0, 0.0, 2000.0])) == [f"{MINUS}2000", "0", "2000"]
    assert tick_labels(np.array([0.0, 2e-5, 4e-5])) == ["0", "2", "4"]  # and "1e-5" above


def test_the_markdown_png_is_drawn_by_matplotlib_from_the_same_chart(tmp_path) -> None:
    from taguchi_tune.report.figures import save_png

    path = save_png(trace_figure("x", _runs(), ["M5"]), tmp_path / "f.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    fig = trace_figure("x", _runs(), ["M5"]).figure()
    ax = fig.axes[1]
    assert [t.get_text() for t in ax.get_yticklabels()] == tick_labels(ax.get_yticks())


def test_ids_are_prefixed_and_every_reference_resolves() -> None:
    import re

    svg = svg_text(start_final_figure("M5", _runs(), _runs(), ["M5"]), "fig-q")
    ids = set(re.findall(r'id="([^"]+)"', svg))
    assert ids and all(i.startswith("fig-q-") for i in ids)
    assert set(re.findall(r"url\(#([^)]+)\)", svg)) == ids  # every clip path used, none amiss


def test_the_response_chart_draws_each_level_mean_and_circles_the_preferred(
        traced_store) -> None:
    from taguchi_tune.report.figures import response_figure
    from taguchi_tune.report.model import load_report_model

    stage = next(s for s in load_report_model(traced_store).stages if s.analysis)
    axis = stage.axes[0]
    doc = stage.analysis[axis]
    svg = svg_text(response_figure(stage), "fig-r")
    (panel,) = _panels(svg)
    ay_s, ay_i, _ = _scale(panel, "ytick")
    groups = panel.findall(".//s:g[@class='markers']", NS)
    dots = [g for g in groups if g.get("fill") != "none"]
    rings = [g for g in groups if g.get("fill") == "none"]
    factors = [f for f in doc["response_table"]["sn"] if f in doc["optimum"]["levels"]]
    assert len(dots) == len(rings) == len(factors)
    labels = [t.text for t in panel.findall("s:text[@class='xtick']", NS)]
    for factor, group, ring in zip(sorted(factors, key=labels.index), dots, rings,
                                   strict=True):
        means = doc["response_table"]["sn"][factor]
        ys = [(float(c.get("cy", "nan")) - ay_i) / ay_s for c in group]
        np.testing.assert_allclose(ys, means, atol=0.011 / abs(ay_s))
        best = int(doc["optimum"]["levels"][factor]) - 1
        (c,) = list(ring)
        assert (float(c.get("cy", "nan")) - ay_i) / ay_s == pytest.approx(means[best],
                                                                         abs=0.011 / abs(ay_s))
        assert c.get("cx") == list(group)[best].get("cx")
