"""The report's figures (matplotlib, object API, no pyplot state), as inline SVG or PNG files.

One figure per concept of the paper: the final S/N increase and mean-y reduction per axis
(Fig. 14), the S/N response graphs of a stage (Figs. 7 and 9), the position and velocity errors
against time at fixed gains (Figs. 6, 8, 10, 12 and 13) and, for the machine, the tool path with
its tilt and the tool-tip contour error along it (Fig. 11). The trace figures are line charts
written as SVG directly (:class:`~taguchi_tune.report.svgplot.LinePlot`, drawn by matplotlib
only for PNG files: docs/report.md, "Speed"); every other figure is built on a bare
:class:`matplotlib.figure.Figure` (no global figure manager to leak into) in one shared style.
"""

from __future__ import annotations

import contextlib
import io
import re
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from taguchi_tune.backends.traces import TraceNames
from taguchi_tune.report._format import ordered
from taguchi_tune.report.svgplot import Line, LinePlot, Panel

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from taguchi_tune.report.model import AxisResult, StageView, TraceRun

__all__ = [
    "contour_figure",
    "decimate",
    "figure_style",
    "has_contour",
    "has_errors",
    "response_figure",
    "save_png",
    "start_final_figure",
    "summary_figure",
    "svg_text",
    "trace_figure",
]

#: One style for every figure: small, print-friendly, text as paths (no font files needed).
STYLE: dict[str, Any] = {
    "font.size": 8,
    "axes.titlesize": 8,
    "axes.labelsize": 8,
    "legend.fontsize": 7,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "axes.grid": True,
    "axes.grid.axis": "y",
    "grid.alpha": 0.3,
    "lines.linewidth": 1.0,
    "svg.fonttype": "none",  # SVG <text> in the page's own sans-serif: no font files
    "font.family": "sans-serif",
    "xtick.major.size": 2.5,
    "ytick.major.size": 2.5,
    "svg.hashsalt": "taguchi-tune",  # stable element ids: the same report twice is identical
    "figure.dpi": 100,
    # A fixed title position: matplotlib's automatic one measures every tick label of every
    # panel again, which was a third of the drawing time.
    "axes.titley": 1.0,
    "axes.titlepad": 3.0,
}

_COLOURS = ("#4C72B0", "#DD8452", "#55A868", "#C44E52", "#8172B3", "#937860", "#DA8BC3",
            "#8C8C8C", "#CCB974", "#64B5CD")

#: Points per plotted trace line (a 50 ms log of a long path has thousands).
MAX_POINTS = 600

_XML_PROLOGUE = re.compile(r"^.*?(?=<svg)", re.DOTALL)


_depth = [0]


@contextmanager
def _style() -> Iterator[None]:
    # rc_context copies every rcParam: enter it once per report, not once per artist call.
    if _depth[0]:
        yield
        return
    import matplotlib

    _depth[0] += 1
    try:
        with matplotlib.rc_context(STYLE):  # type: ignore[arg-type]
            yield
    finally:
        _depth[0] -= 1


def figure_style() -> contextlib.AbstractContextManager[None]:
    """The report's matplotlib style, for rendering many figures in one go."""
    return _style()


def _figure(width_in: float, height_in: float, **adjust: float) -> Figure:
    from matplotlib.figure import Figure

    # Fixed margins, not constrained layout: the layout solver costs more than the drawing,
    # and every figure of the report has a known, regular grid.
    fig = Figure(figsize=(width_in, height_in))
    margins = {"left": 0.08, "right": 0.98, "bottom": 0.14, "top": 0.86, "wspace": 0.3,
               "hspace": 0.35}
    fig.subplots_adjust(**(margins | adjust))
    return fig


def _few_ticks(*axes: Any) -> None:
    # Each tick is several artists; four or five per axis read as well as nine and draw faster.
    for ax in axes:
        ax.locator_params(nbins=4)


def svg_text(fig: Figure | LinePlot, ident: str) -> str:
    """The figure as an ``<svg>`` element to inline in HTML (no XML prologue or DOCTYPE).

    ``ident`` prefixes the element ids, so that the figures of one page never share an id.
    A :class:`~taguchi_tune.report.svgplot.LinePlot` writes its own SVG (docs/report.md,
    "Speed").
    """
    if isinstance(fig, LinePlot):
        return fig.svg(ident)
    buffer = io.StringIO()
    with _style():
        fig.savefig(buffer, format="svg")
    text = _XML_PROLOGUE.sub("", buffer.getvalue(), count=1)
    # ids like "p3c1f2a" (clip paths) and "DejaVuSans-41" (glyphs) are made unique per figure;
    # references are "#id" in xlink:href and url(#id).
    text = re.sub(r'id="([^"]+)"', rf'id="{ident}-\1"', text)
    text = re.sub(r'(xlink:href|href)="#([^"]+)"', rf'\1="#{ident}-\2"', text)
    return re.sub(r"url\(#([^)]+)\)", rf"url(#{ident}-\1)", text)


def save_png(fig: Figure | LinePlot, path: Path) -> Path:
    """Write the figure as a PNG file (110 dpi: sharp on screen, quick to write), atomically."""
    from taguchi_tune.io.output import atomic_output

    if isinstance(fig, LinePlot):
        with _style():
            fig = fig.figure()
    with _style(), atomic_output(path, binary=True) as handle:
        fig.savefig(handle, format="png", dpi=110)
    return path


def summary_figure(results: Sequence[AxisResult], averages: Mapping[str, float],
                   paper: Mapping[str, float],
                   paper_axes: Mapping[str, Mapping[str, float]] | None = None) -> Figure:
    """S/N increase (dB) and mean-y reduction (%) per axis and on average (the paper's Fig. 14).

    The measured values are the coloured bars; the paper's per-axis values, where known, narrow
    grey bars beside them, and its averages (8.5 dB and 61.4 %, Section 5) dashed lines.
    """
    paper_axes = paper_axes or {}
    with _style():
        fig = _figure(7.5, 2.6, bottom=0.12, top=0.88, wspace=0.25)
        ax_sn, ax_mean = fig.subplots(1, 2)
        names = [r.axis for r in results] + ["avg"]
        x = np.arange(len(names))
        colours = ["#4C72B0"] * len(results) + ["#DD8452"]
        for ax, key, title in ((ax_sn, "sn_increase_db", "S/N increase (dB)"),
                               (ax_mean, "mean_reduction_pct", "Mean y reduction (%)")):
            values = [getattr(r, key) for r in results] + [averages.get(key, np.nan)]
            theirs = [paper_axes.get(r.axis, {}).get(key, np.nan) for r in results]
            theirs.append(paper.get(key, np.nan))
            shift = 0.18 if any(np.isfinite(theirs[:-1])) else 0.0
            ax.bar(x - shift, values, width=0.8 - 2 * shift if shift else 0.8, color=colours)
            if shift:
                ax.bar(x + shift, theirs, width=0.3, color="0.7")
            if key in paper:
                ax.axhline(paper[key], color="k", linestyle="--", linewidth=0.8)
            ax.set_xticks(x, [text(n) for n in names])
            # Published averages in the titles, not a legend that would hide a bar.
            ax.set_title(f"{title}; dashed: published average {paper[key]:g}" if key in paper
                         else title)
    return fig


def response_figure(stage: StageView) -> LinePlot | None:
    """Level averages of the S/N per factor (the paper's response graphs, Figs. 7 and 9).

    Taguchi's layout: the factors side by side on one chart, each with its levels, one line
    per axis (Design of Experiment II tunes every axis at once, each in its own window). The
    tick labels give the level values of a single axis, else the level numbers; the preferred
    level is circled. ``None`` when the stage has not been analysed yet. A
    :class:`~taguchi_tune.report.svgplot.LinePlot` (written as SVG directly).
    """
    if not stage.analysis:
        return None
    axes = [a for a in stage.axes if a in stage.analysis]
    factors = ordered(stage.analysis[axes[0]]["factors"])
    single = len(axes) == 1
    first = stage.analysis[axes[0]]
    n_levels = [len(first["response_table"]["sn"].get(f, [])) for f in factors]
    starts = np.concatenate([[0], np.cumsum(np.asarray(n_levels) + 1)])[:-1]
    panel = Panel(ylabel="mean S/N (dB)", ybins=5)
    ticks_: list[tuple[float, str]] = []
    legend: list[tuple[str, str, bool, float]] = []
    rings: list[Line] = []
    for i, axis in enumerate(axes):
        doc = stage.analysis[axis]
        table = doc["response_table"]["sn"]
        values = doc.get("level_values") or {}
        best = doc["optimum"]["levels"]
        colour = _COLOURS[i % len(_COLOURS)]
        drawn = False
        for factor, x0 in zip(factors, starts, strict=True):
            means = np.asarray(table.get(factor, []), dtype=float)
            if means.size == 0 or factor not in best:
                continue  # a factor this axis did not have (a store from another tool)
            x = x0 + np.arange(len(means), dtype=float)
            panel.lines.append(Line(x, means, colour, width=1.0, marker=3.0))
            drawn = True
            k = int(best[factor]) - 1
            rings.append(Line(x[k:k + 1], means[k:k + 1], "#C44E52", marker=8.0, hollow=True,
                              joined=False))
            if i == 0:
                level_values = values.get(factor) if single else None
                ticks_ += [(float(xi), f"{_plain(factor)}\n{v:g}" if level_values is not None
                            else f"{_plain(factor)}{j + 1}")
                           for j, (xi, v) in enumerate(zip(
                               x, level_values or range(len(means)), strict=False))]
        if drawn and not single:
            legend.append((_plain(axis), colour, False, 1.0))
    panel.lines += rings  # the circles over the lines
    panel.xticks = tuple(ticks_)
    panel.xlim = (-0.5, float(starts[-1] + n_levels[-1] - 0.5))
    panel.vlines = tuple(float(x0 - 1) for x0 in starts[1:])
    margins = {"left": 0.08, "right": 0.98, "bottom": 0.2, "top": 0.82, "wspace": 0.3,
               "hspace": 0.35}
    return LinePlot(7.5, 2.5, [[panel]], margins,
                    title=_plain(f"{stage.name}: S/N response (circled: preferred level)"),
                    title_x=0.08, title_y=0.99, legend=legend, legend_loc="upper center",
                    legend_cols=8)


def text(value: str) -> str:
    """A user string as literal matplotlib text (:func:`taguchi_tune.io.names.plot_text`).

    ``$`` would start mathtext, and a control character would reach the terminal inside
    matplotlib's missing-glyph warning: both are escaped.
    """
    from taguchi_tune.io.names import plot_text

    return plot_text(value)


def _label(noise: Mapping[str, float], units: Mapping[str, str] | None = None) -> str:
    units = units or {}
    return text(", ".join(f"{k} {v:g}" + (f" {units[k]}" if units.get(k) else "")
                          for k, v in noise.items())) or "run"


def has_errors(runs: Sequence[TraceRun], axes: Sequence[str],
               names: TraceNames | None = None) -> bool:
    """Whether any run logged a following error (stored or derived) for one of ``axes``."""
    names = names or TraceNames.of(None)
    return any(names.has(r.arrays, a) for r in runs for a in axes)


#: The traces the machine's contour figure needs.
CONTOUR_TRACES = frozenset({"tool.x", "tool.y", "contour_error_mm"})


def has_contour(run: TraceRun) -> bool:
    """Whether a run logged the machine's tool path and contour error."""
    return CONTOUR_TRACES <= set(run.arrays)


def _third(runs: Sequence[TraceRun], axes: Sequence[str], names: TraceNames) -> str | None:
    """The third signal worth a panel: the velocity error, else the controller's output."""
    for role in ("velocity_error", "output"):
        if any(names.signal(r.arrays, a, role) is not None for r in runs for a in axes):
            return role
    return None


@dataclass(frozen=True)
class _LargestError:
    """The largest |following error| over a machine's axes at each sample."""

    names: TraceNames
    axes: tuple[str, ...]

    def signal(self, arrays: Mapping[str, np.ndarray]) -> np.ndarray | None:
        errors = [e for a in self.axes
                  if (e := self.names.signal(arrays, a, "following_error")) is not None]
        if not errors:
            return None
        n = min(len(e) for e in errors)
        return np.max(np.abs(np.stack([e[:n] for e in errors])), axis=0)


def _points(role: str, n_axes: int) -> int:
    """Points per line: a command or feedback is a smooth move (a third of the points draw it);
    the errors keep their peaks, halved when every axis of a machine has its own panel."""
    if role in ("command", "feedback"):
        return MAX_POINTS // 3
    return MAX_POINTS if n_axes == 1 else MAX_POINTS // 2


_TITLES = {"following_error": ("following error", "position"),
           "largest_error": ("largest |following error|", "position"),
           "velocity_error": ("velocity error", "velocity"), "output": ("output", "output"),
           "command": ("command and feedback", "position")}


def _plain(value: str) -> str:
    # A user string for a chart written as SVG directly (no mathtext: only control
    # characters need showing as escapes; the SVG writer XML-escapes).
    from taguchi_tune.io.names import terminal_text

    return terminal_text(value)


def _plain_label(noise: Mapping[str, float], units: Mapping[str, str] | None = None) -> str:
    units = units or {}
    return _plain(", ".join(f"{k} {v:g}" + (f" {units[k]}" if units.get(k) else "")
                            for k, v in noise.items())) or "run"


def _plain_unit(units: Mapping[str, str], quantity: str, label: str) -> str:
    unit = units.get(quantity)
    return f"{label} ({_plain(unit)})" if unit else label


def trace_figure(title: str, runs: Sequence[TraceRun], axes: Sequence[str],
                 units: Mapping[str, str] | None = None,
                 names: TraceNames | None = None) -> LinePlot:
    """Command against feedback, the following error and the velocity error (or the output)
    against time at fixed gains, in the campaign's units, for any backend's traces.

    One axis (Design of Experiment I, Figs. 6, 8, 10): one panel per signal, one colour per
    noise level (the command dashed under the feedback). Several axes (Design of Experiment II,
    Figs. 12 and 13): one column per noise level, a row per signal, one line per axis. The
    backend's :class:`~taguchi_tune.backends.traces.TraceNames` say which stored trace is
    which (docs/backends.md). The chart is a :class:`~taguchi_tune.report.svgplot.LinePlot`
    (written as SVG directly; ``.figure()`` for matplotlib, docs/report.md "Speed").
    """
    names = names or TraceNames.of(None)
    units = units or {}
    third = _third(runs, axes, names)
    one = len(axes) == 1
    if one:
        signals = ["command", "following_error", *([third] if third else [])]
    else:
        signals = ["following_error", *([third] if third else [])]
    n_rows, n_cols = (1, len(signals)) if one else (len(signals), len(runs))
    panels = [[Panel() for _ in range(n_cols)] for _ in range(n_rows)]
    legend: dict[str, tuple[str, str, bool, float]] = {}
    seconds = True
    if not one:
        for j, run in enumerate(runs):
            panels[0][j].title = (run.label or _plain_label(run.noise, units)) + _status(run)
    for j, run in enumerate(runs):
        for k, axis in enumerate(axes):
            colour = _COLOURS[(k if not one else j) % len(_COLOURS)]
            label = _plain(axis) if not one else (run.label or _plain_label(run.noise, units)
                                                   ) + _status(run)
            for i, role in enumerate(signals):
                panel = panels[0][i] if one else panels[i][j]
                parts = ([("command", True, 0.6), ("feedback", False, 1.0)]
                         if role == "command" else [(role, False, 1.0)])
                for part, dashed, alpha in parts:
                    data = names.signal(run.arrays, axis, part)
                    if data is None or len(data) == 0:
                        continue
                    t, in_s = names.time(run.arrays, len(data))
                    seconds = seconds and in_s
                    x, y = decimate(t, data, _points(part, len(axes)))
                    panel.lines.append(Line(x, y, colour, dashed, alpha))
                    if not dashed and i == 0:
                        legend.setdefault(label, (label, colour, False, 1.0))
    xlabel = "time (s)" if seconds else "sample"
    for i, role in enumerate(signals):
        head, quantity = _TITLES[role]
        if role == "command":
            head = "command (dashed) and feedback"
        if one:
            panels[0][i].title = _plain_unit(units, quantity, head)
            panels[0][i].xlabel = xlabel
        else:
            panels[i][0].ylabel = _plain_unit(units, quantity, head).replace(" (", "\n(")
    if one:
        # The legend in a row under the title, the panels' titles under it.
        size, margins = (7.5, 2.8), {"left": 0.08, "right": 0.98, "bottom": 0.15,
                                     "top": 0.77, "wspace": 0.3, "hspace": 0.35}
        cols = min(len(runs), 4)
    else:
        for j in range(n_cols):
            panels[-1][j].xlabel = xlabel
        size = (7.5, 1.9 * len(signals) + 0.4)
        margins = {"left": 0.13, "right": 0.98, "bottom": 0.1, "top": 0.88, "wspace": 0.3,
                   "hspace": 0.3}
        cols = min(len(axes), 8)
    return LinePlot(size[0], size[1], panels, margins, sharex=not one, sharey=not one,
                    title=_plain(title), legend=list(legend.values()), legend_cols=cols,
                    legend_loc="below title" if one else "upper right")


def start_final_figure(title: str, start: Sequence[TraceRun], final: Sequence[TraceRun],
                       axes: Sequence[str], units: Mapping[str, str] | None = None,
                       names: TraceNames | None = None, final_label: str = "final gains"
                       ) -> LinePlot:
    """The starting gains (grey) against the final ones (colour), one column per noise level.

    One axis: command and feedback (command dashed) above, the following error below. Several
    axes (a machine study): the largest following error of any axis at each sample, one row
    (each axis's own error is in the stages' figures; eight rows of two lines each were most
    of a demo report's size). A :class:`~taguchi_tune.report.svgplot.LinePlot`.
    """
    names = names or TraceNames.of(None)
    units = units or {}
    levels = list(dict.fromkeys(tuple(sorted(r.noise.items())) for r in (*start, *final)))
    rows: list[tuple[str, str]] = ([(axes[0], "command"), (axes[0], "following_error")]
                                   if len(axes) == 1 else [("", "largest_error")])
    machine = _LargestError(names, tuple(axes))
    panels = [[Panel() for _ in levels] for _ in rows]
    legend: dict[str, tuple[str, str, bool, float]] = {}
    seconds = True
    for j, level in enumerate(levels):
        notes = []
        for runs, colour, label in ((start, "0.55", "starting gains"),
                                    (final, _COLOURS[0], final_label)):
            run = next((r for r in runs if tuple(sorted(r.noise.items())) == level), None)
            if run is None:
                continue
            if run.status != "done":
                notes.append(f"{'start' if runs is start else 'final'} {run.status}"
                             + ("" if run.arrays else ", no trace"))
            svg_colour = "#8c8c8c" if colour == "0.55" else colour
            for i, (axis, role) in enumerate(rows):
                parts = ([("command", True, 0.7), ("feedback", False, 1.0)]
                         if role == "command" else [(role, False, 1.0)])
                for part, dashed, alpha in parts:
                    data = (machine.signal(run.arrays) if part == "largest_error"
                            else names.signal(run.arrays, axis, part))
                    if data is None or len(data) == 0:
                        continue
                    t, in_s = names.time(run.arrays, len(data))
                    seconds = seconds and in_s
                    x, y = decimate(t, data, _points(part, len(axes)))
                    panels[i][j].lines.append(Line(x, y, svg_colour, dashed, alpha))
                    if not dashed and i == 0:
                        plain = _plain(label)
                        legend.setdefault(plain, (plain, svg_colour, False, 1.0))
        panels[0][j].title = (_plain_label(dict(level), units)
                              + (f"\n({_plain('; '.join(notes))})" if notes else ""))
        panels[-1][j].xlabel = "time (s)" if seconds else "sample"
    for i, (_, role) in enumerate(rows):
        head, quantity = _TITLES[role]
        head = ("command (dashed) and feedback" if role == "command" else head)
        panels[i][0].ylabel = _plain_unit(units, quantity, head).replace(" (", "\n(")
    height = 0.8 + 1.6 * len(rows)
    margins = {"left": 0.12, "right": 0.98, "bottom": 0.75 / height, "top": 1 - 0.55 / height,
               "hspace": 0.35, "wspace": 0.25}
    # The legend below the panels: above them it would run into the column titles.
    return LinePlot(7.5, height, panels, margins, sharex=True, sharey=True,
                    title=_plain(title), legend=list(legend.values()),
                    legend_loc="lower center", legend_cols=4)


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS
             ) -> tuple[np.ndarray, np.ndarray]:
    """At most ``max_points`` points per line, keeping each bucket's minimum and maximum so
    that the error peaks an engineer looks for survive (min-max decimation)."""
    n = min(len(t), len(y))
    t, y = np.asarray(t[:n], float), np.asarray(y[:n], float)
    buckets = max_points // 2
    if n <= max_points or buckets < 1:
        return t, y
    edges = np.linspace(0, n, buckets + 1).astype(int)
    idx = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        part = y[lo:hi]
        a, b = lo + int(np.argmin(part)), lo + int(np.argmax(part))
        idx += [min(a, b), max(a, b)]
    keep = np.unique(np.asarray(idx))
    return t[keep], y[keep]


def _status(run: TraceRun) -> str:
    return "" if run.status == "done" else f" ({run.status})"


def _path_length(arrays: Mapping[str, np.ndarray], n: int) -> np.ndarray:
    x, y = np.asarray(arrays["tool.x"], float)[:n], np.asarray(arrays["tool.y"], float)[:n]
    z = np.asarray(arrays.get("tool.z", np.zeros(n)), float)[:n]
    return np.concatenate([[0.0], np.cumsum(np.sqrt(np.diff(x) ** 2 + np.diff(y) ** 2
                                                    + np.diff(z) ** 2))])


def contour_figure(measurements: Sequence[tuple[str, TraceRun]]) -> Figure:
    """The machining path (the paper's Fig. 11) and the tool-tip contour error along it.

    Left: the commanded tool path in x-y, coloured by the tool tilt. Right: the contour error
    against the distance along the path for each measurement (label, run) given, e.g. the
    initial gains against each stage's chosen gains at one feedrate (as Figs. 12 and 13
    compare the errors).
    """
    from matplotlib.collections import LineCollection

    with _style():
        fig = _figure(7.5, 3.4, left=0.08, right=0.98, bottom=0.3, top=0.86, wspace=0.3)
        ax_path, ax_err = fig.subplots(1, 2, width_ratios=[1, 1.7])
        first = measurements[0][1].arrays
        n = min(len(first["tool.x"]), len(first["tool.y"]))
        stride = max(1, n // MAX_POINTS)  # a colour per segment: a plain stride keeps it even
        x = np.asarray(first["tool.x"], float)[:n:stride]
        y = np.asarray(first["tool.y"], float)[:n:stride]
        points = np.column_stack([x, y]).reshape(-1, 1, 2)
        segments = np.concatenate([points[:-1], points[1:]], axis=1)
        if "tool.tilt_deg" in first and len(first["tool.tilt_deg"]) >= n:
            tilt = np.asarray(first["tool.tilt_deg"], float)[:n:stride]
            lines = LineCollection(list(segments), cmap="viridis", linewidths=2)
            lines.set_array(tilt[:-1])
            fig.colorbar(lines, ax=ax_path, label="tool tilt (deg)", shrink=0.8, pad=0.02)
        else:
            lines = LineCollection(list(segments), colors="#4C72B0", linewidths=2)
        ax_path.add_collection(lines)
        ax_path.autoscale()
        ax_path.set_aspect("equal", adjustable="datalim")
        ax_path.set_xlabel("tool x (mm)")
        ax_path.set_ylabel("tool y (mm)")
        ax_path.set_title("commanded tool path")
        for k, (label, run) in enumerate(measurements):
            err = np.asarray(run.arrays["contour_error_mm"], float)
            m = min(len(err), len(run.arrays["tool.x"]), len(run.arrays["tool.y"]))
            colour = "k" if k == 0 else _COLOURS[(k - 1) % len(_COLOURS)]
            ax_err.plot(*decimate(_path_length(run.arrays, m), err[:m]), color=colour,
                        linewidth=0.8, label=text(label))
        ax_err.set_xlabel("distance along the path (mm)")
        ax_err.set_ylabel("contour error (mm)")
        ax_err.set_title(f"tool-tip contour error, {_label(measurements[0][1].noise)}")
        # Below the chart: inside, the legend would hide the errors it explains.
        ax_err.legend(loc="upper center", bbox_to_anchor=(0.45, -0.18), ncols=2,
                      frameon=False)
        _few_ticks(ax_path, ax_err)
        fig.suptitle("Machining path and contour error", x=0.07, ha="left")
    return fig
