"""Line charts written as SVG directly: the report's trace figures and S/N response graphs
(docs/report.md, "Speed").

A trace figure is a grid of panels with a few polylines each, ticks, labels, titles and a
legend; a response graph one panel of level means with markers and named ticks. Drawn
through matplotlib's SVG backend, most of a demo report's time went to laying out and
drawing the tick artists of such figures; here the same chart is computed once:
the limits as matplotlib's autoscaling sets them (the data's range plus 5 % margins, shared by
a column or a row where the panels share an axis), the ticks from matplotlib's own
:class:`~matplotlib.ticker.MaxNLocator` (four bins by default), and the SVG
written in one pass. :meth:`LinePlot.figure` draws the very same chart (limits, ticks, lines,
labels) with matplotlib, for the Markdown report's PNG files.

Every text is plain text (control characters already shown as escapes by the caller) and is
XML-escaped here; no mathtext is involved, so ``$`` needs no escape in the SVG (it gets one
in :meth:`LinePlot.figure`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from html import escape
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["Line", "LinePlot", "Panel", "tick_labels", "ticks"]

#: Points per inch (the SVG's user unit is the point, as matplotlib's).
_PT = 72.0
_FONT = "'DejaVu Sans', 'Bitstream Vera Sans', Arial, Helvetica, sans-serif"
#: Mean advance of a character of a sans-serif font, in ems (for the legend's layout only).
_EM = 0.58
_MINUS = "\u2212"


@dataclass(frozen=True)
class Line:
    """One polyline of a panel.

    Attributes
    ----------
    x, y
        The data (already decimated); a non-finite point breaks the line.
    colour
        An SVG colour (``#4C72B0``).
    dashed, alpha, width
        Dashed or solid, its opacity and its width in points.
    label
        Its legend label (``None``: not in the legend; the figure's legend lists entries).
    marker, hollow, joined
        A circle of this diameter in points at each point (0: none), drawn as a ring when
        ``hollow``; whether the points are joined by the line.
    """

    x: np.ndarray
    y: np.ndarray
    colour: str
    dashed: bool = False
    alpha: float = 1.0
    width: float = 0.8
    label: str | None = None
    marker: float = 0.0
    hollow: bool = False
    joined: bool = True


@dataclass
class Panel:
    """One chart of the grid.

    Attributes
    ----------
    lines
        Its polylines, drawn in order.
    title, xlabel, ylabel
        Its title above and its axis labels (each may hold newlines).
    xticks, xlim
        Named x ticks ``(value, label)`` (labels may hold newlines) and fixed x limits,
        instead of the automatic ones (``None``).
    vlines
        Vertical separators (light grey, the panel's full height) at these x.
    ybins
        The y locator's bins (matplotlib's ``nbins``).
    """

    lines: list[Line] = field(default_factory=list)
    title: str = ""
    xlabel: str = ""
    ylabel: str = ""
    xticks: tuple[tuple[float, str], ...] | None = None
    xlim: tuple[float, float] | None = None
    vlines: tuple[float, ...] = ()
    ybins: int = 4


@dataclass
class LinePlot:
    """A grid of line charts with a figure title and a figure legend.

    Attributes
    ----------
    width_in, height_in
        The figure's size in inches.
    panels
        ``rows`` x ``cols`` panels (row-major lists).
    margins
        matplotlib's ``subplots_adjust`` fractions: left, right, bottom, top, wspace, hspace.
    sharex, sharey
        Panels of a column share the x limits (tick labels on the bottom row only); panels of
        a row share the y limits (tick labels on the first column only).
    title, title_x, title_y
        The figure's title, left-aligned at ``title_x``, its top at ``title_y`` (fractions
        of the width and height).
    legend, legend_loc, legend_cols
        ``(label, colour, dashed, alpha)`` entries, in order; where the legend goes
        (``"upper right"`` or ``"lower center"`` of the figure, ``"upper center"``: just
        above the panels, ``"below title"``: right-aligned in a row under the title) and its
        number of columns.
    """

    width_in: float
    height_in: float
    panels: list[list[Panel]]
    margins: dict[str, float]
    sharex: bool = False
    sharey: bool = False
    title: str = ""
    title_x: float = 0.07
    title_y: float = 0.98
    legend: list[tuple[str, str, bool, float]] = field(default_factory=list)
    legend_loc: str = "upper right"
    legend_cols: int = 1

    # ------------------------------------------------------------------ geometry
    @property
    def rows(self) -> int:
        """Rows of panels."""
        return len(self.panels)

    @property
    def cols(self) -> int:
        """Columns of panels."""
        return len(self.panels[0]) if self.panels else 0

    def boxes(self) -> list[list[tuple[float, float, float, float]]]:
        """Each panel's ``(x0, y0, x1, y1)`` in SVG points (y down), as ``subplots_adjust``
        places a grid: ``wspace``/``hspace`` are fractions of the mean panel width/height."""
        w, h = self.width_in * _PT, self.height_in * _PT
        m = self.margins
        cw = (m["right"] - m["left"]) * w / (self.cols + m["wspace"] * (self.cols - 1))
        ch = (m["top"] - m["bottom"]) * h / (self.rows + m["hspace"] * (self.rows - 1))
        out = []
        for i in range(self.rows):
            top = (1 - m["top"]) * h + i * ch * (1 + m["hspace"])
            out.append([(m["left"] * w + j * cw * (1 + m["wspace"]), top,
                         m["left"] * w + j * cw * (1 + m["wspace"]) + cw, top + ch)
                        for j in range(self.cols)])
        return out

    def limits(self) -> list[list[tuple[tuple[float, float], tuple[float, float]]]]:
        """Each panel's ``((xmin, xmax), (ymin, ymax))``: the data range plus 5 % on each
        side (matplotlib's ``axes.xmargin``/``ymargin``), shared per column/row as asked."""
        xr = [[_range([ln.x for ln in p.lines]) for p in row] for row in self.panels]
        yr = [[_range([ln.y for ln in p.lines]) for p in row] for row in self.panels]
        if self.sharex:
            for j in range(self.cols):
                joint = _join([xr[i][j] for i in range(self.rows)])
                for i in range(self.rows):
                    xr[i][j] = joint
        if self.sharey:
            for i in range(self.rows):
                joint = _join(yr[i])
                yr[i] = [joint] * self.cols
        return [[(self.panels[i][j].xlim or _margin(xr[i][j]), _margin(yr[i][j]))
                 for j in range(self.cols)] for i in range(self.rows)]

    # ----------------------------------------------------------------------- SVG
    def svg(self, ident: str) -> str:
        """The chart as one ``<svg>`` element; element ids start with ``ident``."""
        w, h = self.width_in * _PT, self.height_in * _PT
        out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{_n(w)}pt" height="{_n(h)}pt" '
               f'viewBox="0 0 {_n(w)} {_n(h)}" version="1.1">',
               f'<g font-family="{_FONT}" stroke-linejoin="round">',
               f'<rect x="0" y="0" width="{_n(w)}" height="{_n(h)}" fill="#ffffff"/>']
        boxes, limits = self.boxes(), self.limits()
        for i, row in enumerate(self.panels):
            for j, panel in enumerate(row):
                out.append(self._panel(panel, boxes[i][j], limits[i][j], f"{ident}-c{i}-{j}",
                                       xtick_labels=not self.sharex or i == self.rows - 1,
                                       ytick_labels=not self.sharey or j == 0))
        if self.title:
            out.append(_text(self.title_x * w, (1 - self.title_y) * h + 9.6 * 0.8, self.title,
                             9.6, "start"))
        out.append(self._legend(w, h))
        out.append("</g></svg>")
        return "".join(out)

    def _panel(self, p: Panel, box: tuple[float, float, float, float],
               lim: tuple[tuple[float, float], tuple[float, float]], clip: str,
               xtick_labels: bool, ytick_labels: bool) -> str:
        x0, y0, x1, y1 = box
        (xa, xb), (ya, yb) = lim

        def px(v: np.ndarray) -> np.ndarray:
            return x0 + (np.asarray(v, float) - xa) * ((x1 - x0) / (xb - xa))

        def py(v: np.ndarray) -> np.ndarray:
            return y1 - (np.asarray(v, float) - ya) * ((y1 - y0) / (yb - ya))

        out = [f'<g class="panel"><clipPath id="{clip}"><rect x="{_n(x0)}" y="{_n(y0)}" '
               f'width="{_n(x1 - x0)}" height="{_n(y1 - y0)}"/></clipPath>'
               f'<rect class="frame" x="{_n(x0)}" y="{_n(y0)}" width="{_n(x1 - x0)}" '
               f'height="{_n(y1 - y0)}" fill="#ffffff"/>']
        xt, yt = _xticks(p, xa, xb), ticks(ya, yb, p.ybins)
        # The y grid (axes.grid.axis = "y", alpha 0.3) under the data.
        grid = "".join(f"M{_n(x0)} {_n(float(y))}H{_n(x1)}" for y in py(yt))
        if grid:
            out.append(f'<path d="{grid}" stroke="#b0b0b0" stroke-opacity="0.3" '
                       'stroke-width="0.8" fill="none"/>')
        if p.vlines:
            d = "".join(f"M{_n(float(x))} {_n(y0)}V{_n(y1)}" for x in px(np.array(p.vlines)))
            out.append(f'<path d="{d}" stroke="#cccccc" stroke-width="0.8" fill="none"/>')
        out.append(f'<g clip-path="url(#{clip})" fill="none" stroke-linecap="butt">')
        for ln in p.lines:
            if ln.marker:
                out.append(_markers(px(ln.x), py(ln.y), ln))
            d = _path(px(ln.x), py(ln.y)) if ln.joined else ""
            if not d:
                continue
            dash = (f' stroke-dasharray="{_n(3.7 * ln.width)},{_n(1.6 * ln.width)}"'
                    if ln.dashed else "")
            alpha = f' stroke-opacity="{ln.alpha:g}"' if ln.alpha < 1 else ""
            out.append(f'<path class="series" d="{d}" stroke="{ln.colour}" '
                       f'stroke-width="{ln.width:g}"{dash}{alpha}/>')
        out.append("</g>")
        ticks_d = "".join(f"M{_n(float(x))} {_n(y1)}v2.5" for x in px(xt))
        ticks_d += "".join(f"M{_n(x0)} {_n(float(y))}h-2.5" for y in py(yt))
        out.append(f'<path d="{ticks_d}M{_n(x0)} {_n(y0)}H{_n(x1)}V{_n(y1)}H{_n(x0)}Z" '
                   'stroke="#000000" stroke-width="0.8" fill="none" stroke-linecap="square"/>')
        label_w = 0.0
        if xtick_labels:
            names = [lab for _, lab in p.xticks] if p.xticks is not None else tick_labels(xt)
            for x, label in zip(px(xt), names, strict=True):
                for k, part in enumerate(label.split("\n")):
                    out.append(_text(float(x), y1 + 2.5 + 3.5 + 7 * 0.76 + k * 7 * 1.2, part,
                                     7, "middle", "xtick"))
        if ytick_labels:
            labels = tick_labels(yt)
            for y, label in zip(py(yt), labels, strict=True):
                out.append(_text(x0 - 6.0, float(y) + 7 * 0.36, label, 7, "end", "ytick"))
            label_w = max((len(s) for s in labels), default=0) * 7 * _EM
            offset = _offset(yt)
            if offset:
                out.append(_text(x0, y0 - 2.0, offset, 7, "start"))
        if p.xlabel:
            below = y1 + 2.5 + 3.5 + (7 * 0.95 if xtick_labels else 0) + 4 + 8 * 0.76
            out.append(_text((x0 + x1) / 2, below, p.xlabel, 8, "middle"))
        if p.ylabel:
            left = x0 - 6.0 - label_w - 4.0 - 8 * 0.24
            lines = p.ylabel.split("\n")
            centre = (y0 + y1) / 2
            # Rotated a quarter turn: the last line nearest the axis, as matplotlib stacks them.
            for k, line in enumerate(lines):
                x = left - (len(lines) - 1 - k) * 8 * 1.2
                out.append(f'<text x="{_n(x)}" y="{_n(centre)}" font-size="8" '
                           f'text-anchor="middle" transform="rotate(-90 {_n(x)} {_n(centre)})">'
                           f"{escape(line)}</text>")
        if p.title:
            lines = p.title.split("\n")
            for k, line in enumerate(lines):
                y = y0 - 3.0 - 8 * 0.24 - (len(lines) - 1 - k) * 8 * 1.2
                out.append(_text((x0 + x1) / 2, y, line, 8, "middle", "title"))
        out.append("</g>")
        return "".join(out)

    def _legend(self, w: float, h: float) -> str:
        if not self.legend:
            return ""
        fs = 7.0
        n = len(self.legend)
        cols = max(1, min(self.legend_cols, n))
        per_col = math.ceil(n / cols)
        columns = [self.legend[k * per_col:(k + 1) * per_col] for k in range(cols)]
        columns = [c for c in columns if c]
        handle, gap, spacing = 2.0 * fs, 0.8 * fs, 2.0 * fs
        widths = [handle + gap + max(len(e[0]) for e in c) * fs * _EM for c in columns]
        total = sum(widths) + spacing * (len(columns) - 1)
        row_h = fs * 1.5
        height = per_col * row_h
        pad = 0.5 * fs + 0.4 * fs
        right = self.legend_loc in ("upper right", "below title")
        left = (w - pad - total) if right else (w - total) / 2
        top = {"upper right": pad, "lower center": h - pad - height,
               "upper center": (1 - self.margins["top"]) * h - height - 2.0,
               # A row of its own under the title: beside it, a long title ran into it.
               "below title": (1 - self.title_y) * h + 9.6 * 1.2}[self.legend_loc]
        out = ['<g class="legend">']
        x = left
        for c, col in zip(widths, columns, strict=True):
            for k, (label, colour, dashed, alpha) in enumerate(col):
                y = top + (k + 0.5) * row_h
                dash = ' stroke-dasharray="2.96,1.28"' if dashed else ""
                op = f' stroke-opacity="{alpha:g}"' if alpha < 1 else ""
                out.append(f'<path d="M{_n(x)} {_n(y)}h{_n(handle)}" stroke="{colour}" '
                           f'stroke-width="0.8"{dash}{op}/>')
                out.append(_text(x + handle + gap, y + fs * 0.36, label, fs, "start",
                                 "legend-label"))
            x += c + spacing
        out.append("</g>")
        return "".join(out)

    # --------------------------------------------------------------- matplotlib
    def figure(self) -> Figure:
        """The same chart drawn by matplotlib (limits, ticks, lines, labels, legend)."""
        from matplotlib.figure import Figure
        from matplotlib.lines import Line2D
        from matplotlib.ticker import FixedFormatter, FixedLocator

        def mpl(s: str) -> str:
            return s.replace("$", r"\$")

        fig = Figure(figsize=(self.width_in, self.height_in))
        fig.subplots_adjust(**self.margins)
        axs = np.asarray(fig.subplots(self.rows, self.cols, squeeze=False))
        limits = self.limits()
        for i, row in enumerate(self.panels):
            for j, p in enumerate(row):
                ax = axs[i, j]
                for ln in p.lines:
                    ax.plot(ln.x, ln.y, color=ln.colour, alpha=ln.alpha, linewidth=ln.width,
                            linestyle=("--" if ln.dashed else "-") if ln.joined else "none",
                            marker="o" if ln.marker else None, markersize=ln.marker,
                            markerfacecolor="none" if ln.hollow else ln.colour,
                            markeredgecolor=ln.colour)
                for x in p.vlines:
                    ax.axvline(x, color="0.8", linewidth=0.8)
                (xa, xb), (ya, yb) = limits[i][j]
                ax.set_xlim(xa, xb)
                ax.set_ylim(ya, yb)
                xt, yt = _xticks(p, xa, xb), ticks(ya, yb, p.ybins)
                ax.xaxis.set_major_locator(FixedLocator(xt.tolist()))
                ax.yaxis.set_major_locator(FixedLocator(yt.tolist()))
                show_x = not self.sharex or i == self.rows - 1
                show_y = not self.sharey or j == 0
                names = [lab for _, lab in p.xticks] if p.xticks is not None else tick_labels(xt)
                ax.xaxis.set_major_formatter(FixedFormatter(
                    [mpl(n) for n in names] if show_x else [""] * len(xt)))
                ax.yaxis.set_major_formatter(FixedFormatter(
                    tick_labels(yt) if show_y else [""] * len(yt)))
                if show_y and _offset(yt):
                    ax.text(0, 1.01, _offset(yt), transform=ax.transAxes, fontsize=7)
                ax.set_title(mpl(p.title))
                ax.set_xlabel(mpl(p.xlabel))
                ax.set_ylabel(mpl(p.ylabel))
        if self.legend:
            handles = [Line2D([], [], color=c, linestyle="--" if d else "-", alpha=a,
                              linewidth=0.8) for _, c, d, a in self.legend]
            where: dict[str, Any] = {"loc": self.legend_loc}
            if self.legend_loc == "upper center":  # just above the panels, as in the SVG
                where = {"loc": "lower center", "bbox_to_anchor": (0.5, self.margins["top"])}
            elif self.legend_loc == "below title":
                below = self.title_y - 9.6 * 1.2 / (self.height_in * _PT)
                where = {"loc": "upper right", "bbox_to_anchor": (1.0, below)}
            fig.legend(handles, [mpl(e[0]) for e in self.legend], ncols=self.legend_cols,
                       frameon=False, **where)
        if self.title:
            fig.suptitle(mpl(self.title), x=self.title_x, y=self.title_y, ha="left")
        return fig


# ------------------------------------------------------------------------- helpers
def _range(arrays: Sequence[np.ndarray]) -> tuple[float, float] | None:
    lo, hi = math.inf, -math.inf
    for a in arrays:
        a = np.asarray(a, float)
        a = a[np.isfinite(a)]
        if a.size:
            lo, hi = min(lo, float(a.min())), max(hi, float(a.max()))
    return (lo, hi) if lo <= hi else None


def _join(ranges: Sequence[tuple[float, float] | None]) -> tuple[float, float] | None:
    known = [r for r in ranges if r is not None]
    if not known:
        return None
    return min(r[0] for r in known), max(r[1] for r in known)


def _margin(r: tuple[float, float] | None) -> tuple[float, float]:
    if r is None:
        return 0.0, 1.0  # an empty panel, as matplotlib's
    lo, hi = r
    span = hi - lo
    lo, hi = lo - 0.05 * span, hi + 0.05 * span
    # A constant line: widened by 5 % of its value (or +-0.05 at zero), as matplotlib's
    # nonsingular limits.
    big = max(abs(lo), abs(hi))
    if big < 1e-300:
        return -0.05, 0.05
    if hi - lo <= big * 1e-15:
        return lo - 0.05 * abs(lo), hi + 0.05 * abs(hi)
    return lo, hi


def ticks(lo: float, hi: float, nbins: int = 4) -> np.ndarray:
    """The major ticks inside an axis's limits: matplotlib's default locator, four bins.

    Parameters
    ----------
    lo, hi
        The axis's limits.
    nbins
        The locator's bins.

    Returns
    -------
    numpy.ndarray
        The tick values between them.
    """
    from matplotlib.ticker import MaxNLocator

    values = MaxNLocator(nbins=nbins, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi)
    tol = 1e-10 * max(abs(hi - lo), 1e-300)
    return np.asarray([v for v in values if lo - tol <= v <= hi + tol], float)


def _xticks(p: Panel, lo: float, hi: float) -> np.ndarray:
    if p.xticks is not None:
        return np.asarray([v for v, _ in p.xticks], float)
    return ticks(lo, hi)


def _markers(x: np.ndarray, y: np.ndarray, ln: Line) -> str:
    # matplotlib's marker size is the diameter; its edge (1 pt) is drawn around it.
    r = _n(ln.marker / 2)
    fill = "none" if ln.hollow else ln.colour
    dots = "".join(f'<circle cx="{_n(float(a))}" cy="{_n(float(b))}" r="{r}"/>'
                   for a, b in zip(x, y, strict=True) if math.isfinite(a) and math.isfinite(b))
    return f'<g class="markers" fill="{fill}" stroke="{ln.colour}" stroke-width="1">{dots}</g>'


def _scale(values: np.ndarray) -> int:
    # A power of ten factored out of the labels (shown once, as matplotlib's offset text).
    big = float(np.max(np.abs(values))) if values.size else 0.0
    if big == 0.0 or 1e-3 <= big < 1e5:
        return 0
    return math.floor(math.log10(big))


def _offset(values: np.ndarray) -> str:
    e = _scale(values)
    return f"1e{e}".replace("-", _MINUS) if e else ""


def tick_labels(values: np.ndarray) -> list[str]:
    """The tick labels: the fewest decimals that state every tick exactly, divided by the
    power of ten that :func:`_offset` shows (beyond 1e-3 ... 1e5), minus signs typeset."""
    e = _scale(values)
    v = np.asarray(values, float) / 10.0 ** e
    if v.size == 0:
        return []
    step = float(np.min(np.abs(np.diff(v)))) if v.size > 1 else max(abs(float(v[0])), 1.0)
    for d in range(0, 10):
        labels = [f"{x:.{d}f}" for x in v]
        if all(abs(float(s) - x) <= 1e-6 * step for s, x in zip(labels, v, strict=True)):
            break
    return [(s.lstrip("-") if float(s) == 0 else s).replace("-", _MINUS) for s in labels]


def _path(x: np.ndarray, y: np.ndarray) -> str:
    # Points in SVG units, two decimals (a hundredth of a point); non-finite points break it.
    ok = np.isfinite(x) & np.isfinite(y)
    parts: list[str] = []
    pen = False
    for xi, yi, good in zip(np.round(x, 2).tolist(), np.round(y, 2).tolist(), ok.tolist(),
                            strict=True):
        if not good:
            pen = False
            continue
        parts.append(f"{'L' if pen else 'M'}{xi:g} {yi:g}")
        pen = True
    return "".join(parts)


def _n(v: float) -> str:
    return f"{v:.2f}".rstrip("0").rstrip(".")


def _text(x: float, y: float, s: str, size: float, anchor: str, cls: str = "") -> str:
    c = f' class="{cls}"' if cls else ""
    return (f'<text{c} x="{_n(x)}" y="{_n(y)}" font-size="{size:g}" text-anchor="{anchor}">'
            f"{escape(s)}</text>")
