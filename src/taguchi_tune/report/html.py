"""The report as one self-contained HTML page: inline CSS and SVG, no script, no network.

Every text of a block goes through :func:`html.escape` (campaign, axis and factor names and
backend messages are user input); the only markup not made here is the SVG matplotlib writes,
whose SVG writer escapes the text it puts in ``<text>`` elements (a stage name with
``<script>`` in a figure title is tested), and the page's Content-Security-Policy forbids
scripts and fetching anything in any case.
The page prints: a print stylesheet drops the colours of the screen, keeps tables and figures
from breaking across pages and shows the figures at the page width.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from html import escape as _html_escape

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
from taguchi_tune.report.figures import figure_style, svg_text

__all__ = ["render_block", "render_html", "CSP", "CSS"]


def escape(text: str) -> str:
    """``text`` for HTML: control characters shown as escapes (``\\x1b``), then ``& < > "``."""
    return _html_escape(terminal_text(text, multiline=True))


#: The page loads nothing and runs nothing: the browser enforces it (defence in depth against a
#: string that escaped escaping, and proof that the page needs no network).
CSP = "default-src 'none'; style-src 'unsafe-inline'; img-src data:"

#: The page's only stylesheet (system fonts, so nothing is fetched).
CSS = """
:root { --ink: #1b1f24; --muted: #5b6470; --line: #d0d5db; --head: #eef1f4; --warn: #fff4d6;
        --warn-line: #d9a400; --accent: #2f5d8a; }
* { box-sizing: border-box; }
body { font: 14px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, "DejaVu Sans", sans-serif;
       color: var(--ink); margin: 0 auto; max-width: 1180px; padding: 16px 24px 48px; }
h1 { font-size: 24px; margin: 8px 0 4px; }
h2 { font-size: 19px; margin: 28px 0 8px; border-bottom: 2px solid var(--accent);
     padding-bottom: 2px; }
h3 { font-size: 16px; margin: 22px 0 6px; color: var(--accent); }
nav ul { columns: 3; margin: 4px 0 12px; padding-left: 18px; }
nav a { color: var(--accent); text-decoration: none; }
table { border-collapse: collapse; margin: 8px 0 14px; font-size: 12.5px; max-width: 100%; }
caption { text-align: left; font-weight: 600; padding: 2px 0 4px; }
th, td { border: 1px solid var(--line); padding: 2px 7px; vertical-align: top; }
th { background: var(--head); font-weight: 600; text-align: left; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
td.bold { font-weight: 700; }
table.overview td:first-child { color: var(--muted); }
table.final td, table.measurement td, table.prediction td { white-space: nowrap; }
.scroll { overflow-x: auto; }
figure { margin: 10px 0 18px; }
figure svg { width: 100%; height: auto; max-width: 900px; display: block; }
figcaption { color: var(--muted); font-size: 12.5px; }
.notice { border-left: 4px solid var(--warn-line); background: var(--warn); padding: 6px 10px;
          margin: 10px 0; }
.notice.info { border-color: var(--accent); background: var(--head); }
ul.items { font-size: 12.5px; color: var(--muted); margin: 4px 0 12px; }
footer { color: var(--muted); font-size: 12px; margin-top: 32px; }
@media print {
  @page { size: A4; margin: 14mm 12mm; }
  body { max-width: none; padding: 0; font-size: 10.5pt; }
  nav { display: none; }
  h2 { break-after: avoid; page-break-after: avoid; }
  h3 { break-after: avoid; page-break-after: avoid; }
  table, figure { break-inside: avoid; page-break-inside: avoid; }
  .scroll { overflow: visible; }
  table { font-size: 8.5pt; }
  table.final td, table.measurement td, table.prediction td { white-space: normal; }
  th { background: none; }
  .notice { background: none; }
  figure svg { max-width: 100%; }
}
"""


def _table(t: Table) -> str:
    head = "".join(f"<th>{escape(h)}</th>" for h in t.header)
    rows = []
    for row in t.rows:
        cells = []
        for c in row:
            classes = " ".join(k for k, on in (("num", c.numeric), ("bold", c.bold)) if on)
            attr = f' class="{classes}"' if classes else ""
            text = f"<b>{escape(c.text)}</b>" if c.bold else escape(c.text)
            cells.append(f"<td{attr}>{text}</td>")
        rows.append(f"<tr>{''.join(cells)}</tr>")
    kind = f' class="{escape(t.kind)}"' if t.kind else ""
    return (f'<div class="scroll"><table{kind}><caption>{escape(t.caption)}</caption>'
            f"<thead><tr>{head}</tr></thead><tbody>{''.join(rows)}</tbody></table></div>")


def _svg(f: FigureBlock) -> str:
    # "fig-" keeps figure ids apart from the section anchors (a section and its figure may
    # share a name, e.g. "summary").
    return svg_text(f.build(), f"fig-{f.name}")


def _figure(f: FigureBlock, svg: str | None = None) -> str:
    svg = _svg(f) if svg is None else svg
    return (f'<figure class="{escape(f.kind)}" id="fig-{escape(f.name)}">{svg}'
            f"<figcaption>{escape(f.caption)}</figcaption></figure>")


def _block(b: Block, svg: str | None = None) -> str:
    if isinstance(b, Heading):
        ident = f' id="{escape(b.anchor)}"' if b.anchor else ""
        return f"<h{b.level}{ident}>{escape(b.text)}</h{b.level}>"
    if isinstance(b, Paragraph):
        return f"<p>{escape(b.text)}</p>"
    if isinstance(b, Notice):
        return f'<p class="notice {escape(b.kind)}">{escape(b.text)}</p>'
    if isinstance(b, ItemList):
        return '<ul class="items">' + "".join(f"<li>{escape(i)}</li>" for i in b.items) + "</ul>"
    if isinstance(b, Table):
        return _table(b)
    return _figure(b, svg)


def _nav(blocks: Sequence[Block]) -> str:
    links = [f'<li><a href="#{escape(b.anchor)}">{escape(b.text)}</a></li>'
             for b in blocks if isinstance(b, Heading) and b.level == 2 and b.anchor]
    return f"<nav><ul>{''.join(links)}</ul></nav>" if links else ""


def render_html(blocks: Sequence[Block], title: str, footer: str = "",
                on_block: Callable[[Block], None] | None = None) -> str:
    """The page for ``blocks``: a complete HTML5 document as text.

    Parameters
    ----------
    blocks
        From :func:`taguchi_tune.report.document.build_document`.
    title
        The page title (plain text; escaped).
    footer
        A plain-text line at the end of the page (escaped).
    on_block
        Called before each block is rendered (progress reporting).
    """
    parts = []
    # Every figure is drawn here, in order, in this process: no worker process to fork (a fork
    # of a process whose native threads hold a lock can wait for ever, bench/report_time.py
    # measured spawned workers slower on a loaded machine), none to leave behind, and a
    # library's warning reaches the caller's handler (docs/report.md, "Speed").
    with figure_style():
        for i, b in enumerate(blocks):
            if on_block is not None:
                on_block(b)
            parts.append(_block(b))
            if i == 0:
                parts.append(_nav(blocks))
    body = "\n".join(parts)
    foot = f"<footer>{escape(footer)}</footer>" if footer else ""
    return (
        "<!DOCTYPE html>\n"
        '<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f'<meta http-equiv="Content-Security-Policy" content="{CSP}">\n'
        f"<title>{escape(title)}</title>\n<style>{CSS}</style>\n</head>\n"
        f"<body>\n{body}\n{foot}\n</body>\n</html>\n"
    )


def render_block(b: Block, svg: str | None = None) -> str:
    """One block as HTML, exactly as :func:`render_html` lays it out (the live view of
    ``taguchi-tune serve`` renders the report's blocks with it, docs/report.md).

    ``svg`` is the figure's SVG when it was rendered already (a figure block is otherwise drawn
    here, inside the report's figure style).
    """
    if isinstance(b, FigureBlock) and svg is None:
        with figure_style():
            return _block(b)
    return _block(b, svg)
