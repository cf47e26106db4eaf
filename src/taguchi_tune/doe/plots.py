"""Main-effects plots of a Taguchi analysis, like the paper's response graphs (Fig. 7, Fig. 9).

One panel per factor; the top row shows the level averages of the S/N ratio, the bottom row
the level averages of the means (one row only for ``sn="none"``), with the grand mean dashed.
matplotlib is imported lazily with the non-interactive Agg backend.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from taguchi_tune.errors import InputError, location

if TYPE_CHECKING:
    from taguchi_tune.doe.analysis import TaguchiAnalysis

__all__ = ["PLOT_FORMATS", "check_plot_path", "plot_main_effects"]

#: File extensions the plots can be written as.
PLOT_FORMATS = (".png", ".svg", ".pdf")


def check_plot_path(path: str | Path) -> Path:
    """Return ``path`` as a Path if its extension is a supported format, else InputError."""
    p = Path(path)
    if p.suffix.lower() not in PLOT_FORMATS:
        raise InputError(
            f"unsupported plot format {p.suffix or '(none)'!r}; use {', '.join(PLOT_FORMATS)}",
            location(file=str(path)),
        )
    return p


def plot_main_effects(result: TaguchiAnalysis, path: str | Path, *,
                      inputs: Sequence[str | os.PathLike[str]] = (),
                      force: bool = False) -> Path:
    """Write the main-effects plots of ``result`` to ``path`` (.png, .svg or .pdf).

    Parameters
    ----------
    result
        The analysis to plot.
    path
        Output file; its extension picks the format. Written atomically, under the rules of
        :func:`taguchi_tune.io.output.check_output` (never over an input or a store, never
        over a file of another kind unless ``force``; the folder must exist).
    inputs
        The files the analysis was read from (never written over).
    force
        Replace an existing file of another kind.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    from taguchi_tune.io.names import plot_text
    from taguchi_tune.io.output import check_output, kind_of_suffix, save_figure

    p = check_plot_path(path)
    fmt = kind_of_suffix(p, "png")
    check_output(p, fmt, inputs=inputs, force=force)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tables = [(key, t) for key, t in (("sn", result.response_table["sn"]),
                                      ("mean", result.response_table["mean"])) if t is not None]
    n = len(result.factors)
    fig, axes = plt.subplots(len(tables), n, figsize=(2.6 * n + 1, 2.6 * len(tables) + 0.6),
                             sharey="row", squeeze=False)
    for r, (key, t) in enumerate(tables):
        for c, f in enumerate(result.factors):
            ax = axes[r][c]
            means = t.levels[f]
            xs = list(range(1, len(means) + 1))
            ax.plot(xs, means, "o-", color="tab:blue")
            ax.axhline(t.grand_mean, color="grey", linestyle="--", linewidth=0.8)
            ax.set_xticks(xs)
            if f in result.level_values:
                ax.set_xticklabels([f"{v:g}" for v in result.level_values[f]])
            if r == 0:
                ax.set_title(plot_text(f))
            if r == len(tables) - 1:
                ax.set_xlabel("level")
            if c == 0:
                ax.set_ylabel("mean of S/N (dB)" if key == "sn" else "mean of means")
    fig.suptitle("Main effects plots")
    fig.tight_layout()
    save_figure(fig, p)
    return p
