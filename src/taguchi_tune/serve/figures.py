"""The live view's own figures: S/N per axis against experiments, and the latest experiment.

They are drawn like the report's (:mod:`taguchi_tune.report.figures`: its style, colours,
min-max decimation and literal-text escaping), on bare matplotlib figures, and shown as inline
SVG. Everything else the live page draws is the report's own figures.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from taguchi_tune.report.figures import decimate, figure_style, text

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from taguchi_tune.backends.traces import TraceNames

__all__ = ["SnPoint", "sn_history_figure",
           "latest_trace_figure"]

_COLOURS = ("#4C72B0", "#DD8452", "#55A868", "#C44E52", "#8172B3", "#937860", "#DA8BC3",
            "#8C8C8C", "#CCB974", "#64B5CD")


@dataclass(frozen=True)
class SnPoint:
    """The S/N of one gain set of one axis, once all its noise levels finished.

    ``experiment`` is how many experiments had finished when its last one did (the x of the
    figure); ``measurement`` marks a baseline or confirmation (a gain set the strategy adopted
    or checked) as opposed to one row of an array.
    """

    axis: str
    experiment: int
    sn: float
    measurement: bool


def _figure(width_in: float, height_in: float) -> Figure:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in))
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.16, top=0.86, hspace=0.35)
    return fig


def sn_history_figure(points: Sequence[SnPoint], axes: Sequence[str], budget: int | None
                      ) -> Figure:
    """Every gain set's S/N against the experiments run, one colour per axis, with the best
    so far as a step line (as optimisation dashboards plot a study's history)."""
    with figure_style():
        fig = _figure(7.5, 2.6)
        ax = fig.subplots()
        for i, axis in enumerate(axes):
            mine = [p for p in points if p.axis == axis]
            if not mine:
                continue
            colour = _COLOURS[i % len(_COLOURS)]
            rows = [p for p in mine if not p.measurement]
            ax.plot([p.experiment for p in rows], [p.sn for p in rows], "o", markersize=2.5,
                    color=colour, alpha=0.45, linestyle="none")
            marks = [p for p in mine if p.measurement]
            ax.plot([p.experiment for p in marks], [p.sn for p in marks], "D", markersize=4,
                    color=colour, linestyle="none")
            x = np.array([p.experiment for p in mine], float)
            best = np.maximum.accumulate(np.array([p.sn for p in mine], float))
            ax.step(x, best, where="post", color=colour, linewidth=1.0, label=text(axis))
        if budget:
            ax.set_xlim(0, max(budget, max((p.experiment for p in points), default=0)) * 1.01)
        ax.set_xlabel("experiments finished")
        ax.set_ylabel("S/N (dB)")
        ax.locator_params(nbins=5)
        if points:
            ax.legend(loc="lower right", ncols=min(len(axes), 8), frameon=False)
        fig.suptitle("S/N per axis against experiments", x=0.08, ha="left")
    return fig


def latest_trace_figure(title: str, arrays: Mapping[str, np.ndarray], axes: Sequence[str],
                        units: Mapping[str, str], names: TraceNames) -> Figure:
    """Command and feedback (top) and following error (bottom) of one experiment's axes.

    ``names`` (the backend's :class:`~taguchi_tune.backends.traces.TraceNames`, as the report
    reads them) says which stored trace is which and gives the time axis: the logged time in
    seconds, else the backend's sample period, else the sample number.
    """
    unit = units.get("position", "")
    suffix = f" ({unit})" if unit else ""
    with figure_style():
        fig = _figure(7.5, 3.6)
        top, bottom = fig.subplots(2, 1, sharex=True)
        seconds = True
        for i, axis in enumerate(axes[:8]):
            cmd, fb, err = (names.signal(arrays, axis, role)
                            for role in ("command", "feedback", "following_error"))
            colour = _COLOURS[i % len(_COLOURS)]
            for series, where, style in ((cmd, top, {"linewidth": 0.9}),
                                         (fb, top, {"linewidth": 0.9, "linestyle": "--"}),
                                         (err, bottom, {"linewidth": 0.8, "label": text(axis)})):
                if series is None:
                    continue
                # Each trace on its own time base: a servo-period trace beside a 50 ms log.
                t, in_s = names.time(arrays, len(series))
                seconds = seconds and in_s
                where.plot(*decimate(t, series), color=colour, **style)
        top.set_ylabel(f"position{suffix}")
        bottom.set_ylabel(f"following error{suffix}")
        bottom.set_xlabel("time (s)" if seconds else "sample")
        top.set_title("command (solid) and feedback (dashed)", loc="left")
        bottom.legend(loc="upper right", ncols=min(len(axes), 8), frameon=False)
        for ax in (top, bottom):
            ax.locator_params(nbins=5)
        fig.suptitle(text(title), x=0.08, ha="left")
    return fig
