"""The report as Markdown (GitHub-flavoured tables) with the figures as PNG files beside it.

For docs and tickets. Text is escaped twice over: HTML's ``& < >`` (Markdown renderers pass raw
HTML through, so a ``<script>`` in a factor name must not become markup) and the characters that
Markdown itself would interpret (``| * _ ` [ ] \\``).
"""

from __future__ import annotations

import html
import re
from collections.abc import Sequence
from pathlib import Path
from urllib.parse import quote

from taguchi_tune.io.names import terminal_text
from taguchi_tune.report.blocks import (
    Block,
    FigureBlock,
    Heading,
    ItemList,
    Notice,
    Paragraph,
    Table,
)
from taguchi_tune.report.figures import figure_style, save_png

__all__ = ["escape_md", "render_markdown"]

_MD_SPECIAL = re.compile(r"([\\`*_\[\]|#])")


def escape_md(text: str) -> str:
    """Plain text made safe for Markdown: HTML-escaped, Markdown specials backslashed."""
    flat = terminal_text(" ".join(text.split()))  # a newline would end a table row
    return _MD_SPECIAL.sub(r"\\\1", html.escape(flat, quote=False))


def _table(t: Table) -> list[str]:
    lines = [f"**{escape_md(t.caption)}**", "",
             "| " + " | ".join(escape_md(h) for h in t.header) + " |",
             "|" + "|".join("---:" if any(r[i].numeric for r in t.rows if i < len(r)) else "---"
                            for i in range(len(t.header))) + "|"]
    for row in t.rows:
        cells = [(f"**{escape_md(c.text)}**" if c.bold and c.text else escape_md(c.text))
                 for c in row]
        lines.append("| " + " | ".join(cells) + " |")
    return [*lines, ""]


def render_markdown(blocks: Sequence[Block], figure_dir: Path, link_prefix: str) -> str:
    """Markdown for ``blocks``; each figure is written as ``figure_dir/<name>.png``.

    Parameters
    ----------
    blocks
        From :func:`taguchi_tune.report.document.build_document`.
    figure_dir
        Folder for the PNG files (created when a figure is written).
    link_prefix
        How the Markdown file refers to that folder (relative, e.g. ``"report_files"``).
    """
    with figure_style():  # each figure is written before the next is built
        return _render(blocks, figure_dir, link_prefix)


def _render(blocks: Sequence[Block], figure_dir: Path, link_prefix: str) -> str:
    lines: list[str] = []
    for b in blocks:
        if isinstance(b, Heading):
            lines += ["#" * b.level + " " + escape_md(b.text), ""]
        elif isinstance(b, Paragraph):
            lines += [escape_md(b.text), ""]
        elif isinstance(b, Notice):
            lines += [f"> **{'Warning' if b.kind == 'warning' else 'Note'}:** "
                      f"{escape_md(b.text)}", ""]
        elif isinstance(b, ItemList):
            lines += [*(f"- {escape_md(i)}" for i in b.items), ""]
        elif isinstance(b, Table):
            lines += _table(b)
        elif isinstance(b, FigureBlock):
            figure_dir.mkdir(parents=True, exist_ok=True)
            save_png(b.build(), figure_dir / f"{b.name}.png")
            lines += [f"![{escape_md(b.caption)}]({quote(link_prefix)}/{b.name}.png)", "",
                      f"*{escape_md(b.caption)}*", ""]
    return "\n".join(lines).rstrip() + "\n"
