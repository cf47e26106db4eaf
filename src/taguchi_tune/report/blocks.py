"""The report as a sequence of format-neutral blocks: headings, paragraphs, tables, figures.

:mod:`taguchi_tune.report.document` decides *what* the report says; the HTML and Markdown
renderers decide only how it looks. Every string in a block is plain text (user-provided names
and backend messages included): the renderers escape it, so no block can inject markup.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from taguchi_tune.report.svgplot import LinePlot

__all__ = ["Block", "Cell", "FigureBlock", "Heading", "ItemList", "Notice", "Paragraph",
           "Table", "cell"]


_NUMBER = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


@dataclass(frozen=True)
class Heading:
    """A section heading; ``anchor`` is a stable id for links (made of safe characters)."""

    level: int
    text: str
    anchor: str = ""


@dataclass(frozen=True)
class Paragraph:
    """A paragraph of plain text."""

    text: str


@dataclass(frozen=True)
class Notice:
    """A highlighted paragraph: ``kind`` is ``"warning"`` (unfinished, failures) or ``"info"``."""

    kind: str
    text: str


@dataclass(frozen=True)
class ItemList:
    """A bulleted list of plain-text items."""

    items: tuple[str, ...]


@dataclass(frozen=True)
class Cell:
    """A table cell: text, shown bold when ``bold`` (the preferred level, as in Tables 4-5)."""

    text: str
    bold: bool = False
    numeric: bool = False


def cell(value: object, bold: bool = False) -> Cell:
    """A cell from a value: numbers are right-aligned, ``None`` shows as an em dash."""
    if value is None:
        return Cell("\u2014")
    if isinstance(value, Cell):
        return value
    if isinstance(value, (int, float)):
        return Cell(str(value), bold, True)
    text = str(value)
    return Cell(text, bold, _NUMBER.fullmatch(text) is not None)


@dataclass(frozen=True)
class Table:
    """A table with a caption, one header row and body rows of cells."""

    caption: str
    header: tuple[str, ...]
    rows: tuple[tuple[Cell, ...], ...]
    kind: str = ""  # a CSS hook / test hook: "windows", "runs", "anova", ...


@dataclass(frozen=True)
class FigureBlock:
    """A figure, built only when rendered (``build`` returns a matplotlib Figure, or a line
    chart that writes its own SVG, :class:`~taguchi_tune.report.svgplot.LinePlot`).

    ``name`` is a stable, file-safe identifier (the PNG file name in Markdown, the id prefix of
    the inline SVG in HTML); ``kind`` names the figure type for tests and styling.
    """

    name: str
    caption: str
    build: Callable[[], Figure | LinePlot] = field(compare=False)
    kind: str = ""


Block = Heading | Paragraph | Notice | ItemList | Table | FigureBlock
