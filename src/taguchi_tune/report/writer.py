"""``write_report``: a campaign store in, one report file out (HTML, or Markdown + PNGs)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

from taguchi_tune import __version__
from taguchi_tune.errors import InputError, location
from taguchi_tune.io.output import OUTPUT_KINDS, atomic_output, check_output

__all__ = ["REPORT_FORMATS", "write_report"]

ReportFormat = Literal["html", "md"]

#: The formats :func:`write_report` writes.
REPORT_FORMATS: tuple[str, ...] = ("html", "md")


def write_report(store_path: str | os.PathLike[str], output_path: str | os.PathLike[str],
                 format: ReportFormat = "html", *, force: bool = False) -> Path:
    """Write the report of a campaign store.

    Parameters
    ----------
    store_path
        The campaign store (SQLite), complete or unfinished; it is opened read-only, so this
        works while the campaign runs.
    output_path
        The report file. For ``"md"`` the figures are written as PNG files in the folder
        ``<output stem>_files`` beside it.
    format
        ``"html"``: one self-contained page (inline CSS and SVG, no script, no network);
        ``"md"``: Markdown for docs and tickets.
    force
        Replace an existing output file that is not a report of this format (never the store,
        another store or a folder; :func:`taguchi_tune.io.output.check_output`).

    Returns
    -------
    pathlib.Path
        The report file written.

    Raises
    ------
    InputError
        An unknown format, a store that does not exist or is not a taguchi-tune store, an
        output folder that does not exist, or an output that may not be written (the store
        itself, another store, a file of another kind).
    """
    from taguchi_tune.report.document import build_document
    from taguchi_tune.report.model import load_report_model

    if format not in REPORT_FORMATS:
        raise InputError(f"unknown report format {format!r}; use one of "
                         f"{', '.join(REPORT_FORMATS)}")
    # The extension names the format: an HTML page is not written as notes.txt.
    out = check_output(output_path, format, inputs=[store_path], force=force,
                       suffixes=OUTPUT_KINDS[format][0])
    model = load_report_model(store_path)
    blocks = build_document(model)
    if format == "html":
        from taguchi_tune.report.html import render_html

        footer = f"taguchi-tune {__version__}, report of the campaign store {model.store_path}"
        text = render_html(blocks, f"Tuning report: {model.name}", footer)
    else:
        from taguchi_tune.report.markdown import render_markdown

        folder = f"{out.stem}_files"
        if (out.parent / folder).exists() and not (out.parent / folder).is_dir():
            raise InputError("exists and is not a folder (the report's figures go there)",
                             location(file=str(out.parent / folder)))
        text = render_markdown(blocks, out.parent / folder, folder)
    with atomic_output(out) as handle:  # a reader never sees half a report
        handle.write(text)
    return out
