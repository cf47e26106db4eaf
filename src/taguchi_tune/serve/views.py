"""The live page's sections, as HTML fragments made from one :class:`~.reading.Look`.

Tables are the report's :class:`~taguchi_tune.report.blocks.Table` blocks laid out by the
report's own renderer (:func:`taguchi_tune.report.html.render_block`), so every free name
(campaign, stage, axis, factor, backend message) goes through the same escaping as the report;
the few lines of markup made here escape every value with :func:`html.escape`. The report part
of the page is the report itself: :func:`report_fragment` renders the blocks of
:func:`taguchi_tune.report.build_document`, so its tables equal the HTML report's.
"""

from __future__ import annotations

import functools
import hashlib
import pickle
import re
import time
import warnings
from collections import OrderedDict
from collections.abc import Callable, Mapping, Sequence
from datetime import UTC, datetime
from html import escape
from typing import Any

from taguchi_tune.backends.base import NO_MEASUREMENT, OUTCOME_STATUSES
from taguchi_tune.backends.traces import TraceNames
from taguchi_tune.campaign.engine import response_of
from taguchi_tune.campaign.eta import Estimate
from taguchi_tune.doe.sn import sn_ratio
from taguchi_tune.report._format import duration, gain, sig
from taguchi_tune.report.blocks import (
    Block,
    Cell,
    FigureBlock,
    Heading,
    Notice,
    Paragraph,
    Table,
    cell,
)
from taguchi_tune.report.html import render_block
from taguchi_tune.serve import figures
from taguchi_tune.serve.reading import Look

__all__ = ["FIGURE_SECTIONS", "SvgCache", "campaign_sections", "figure_sections",
           "progress_row", "render_notice", "report_fragment", "sn_points", "text_sections",
           "visible"]

_MEASUREMENTS = ("baseline", "confirmation")


class SvgCache:
    """Rendered figures by content: a figure whose inputs did not change is not drawn again.

    The key is a digest of the figure builder and its arguments (the report's figures are
    pure functions of them, with fixed SVG ids), so a concluded stage's figures are drawn once
    however often the page is rebuilt.
    """

    def __init__(self, size: int = 256) -> None:
        self._items: OrderedDict[str, str] = OrderedDict()
        self._size = size

    @staticmethod
    def key(block: FigureBlock) -> str | None:
        """The content key of a figure block (``None`` when its inputs cannot be digested)."""
        build: Any = block.build
        if not isinstance(build, functools.partial):  # a closure: its inputs are hidden
            return None
        func = build.func
        try:
            payload = pickle.dumps((block.name, getattr(func, "__module__", ""),
                                    getattr(func, "__qualname__", repr(func)), build.args,
                                    build.keywords), protocol=5)
        except Exception:  # an argument pickle refuses: draw it every time
            return None
        return hashlib.sha256(payload).hexdigest()

    def svg(self, block: FigureBlock) -> str:
        """The figure's SVG (from the cache, or drawn now and kept)."""
        from taguchi_tune.report.figures import svg_text

        key = self.key(block)
        if key is not None and key in self._items:
            self._items.move_to_end(key)
            return self._items[key]
        svg = svg_text(block.build(), f"fig-{block.name}")
        if key is not None:
            self._items[key] = svg
            while len(self._items) > self._size:
                self._items.popitem(last=False)
        return svg


_CONTROL = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")


def visible(html: str) -> str:
    """``html`` with every control character shown as an escape (ESC as ``\\x1b``), as the
    report and the terminal show them (:func:`taguchi_tune.io.names.terminal_text`): a last
    guard for text that reached the page unescaped; markup itself holds none, so this is safe
    on whole pages."""
    # A scan first: pages are large and names rarely hold control characters.
    if not _CONTROL.search(html):
        return html
    return _CONTROL.sub(lambda m: ascii(m.group())[1:-1], html)


def _render(blocks: Sequence[Block], cache: SvgCache) -> str:
    from taguchi_tune.report.figures import figure_style

    parts = []
    with figure_style(), warnings.catch_warnings():
        # A control character in a name has no glyph: drawn as a box, no need to say so.
        warnings.filterwarnings("ignore", message="Glyph .* missing")
        for b in blocks:
            parts.append(render_block(b, cache.svg(b) if isinstance(b, FigureBlock) else None))
    return visible("\n".join(parts))


# ------------------------------------------------------------------------------- progress
def _now() -> datetime:
    return datetime.now(UTC)


def elapsed_s(look: Look) -> float | None:
    """Seconds worked on the campaign: the stored total, plus the running process's time
    since it last added to it."""
    record = look.campaign
    if record is None:
        return None
    total = float(record.elapsed_s)
    if look.writer and record.status == "running":
        try:
            total += max((_now() - datetime.fromisoformat(record.updated_at)).total_seconds(),
                         0.0)
        except ValueError:
            pass
    return total


def status_text(look: Look) -> str:
    """``running``, ``stopped (resume continues it)``, ``complete``, ``failed``, ``damaged``."""
    if look.error is not None:
        return "unreadable"
    record = look.campaign
    if record is None:
        return "damaged"
    if record.status == "running" and not look.writer:
        return "stopped (resume continues it)"
    return record.status


def progress_row(look: Look, eta: Estimate | None) -> dict[str, Any]:
    """The campaign-list entry: name, backend, status, progress, elapsed and time left."""
    record = look.campaign
    config = record.config if record is not None and isinstance(record.config, dict) else {}
    finished = eta.finished if eta is not None else sum(
        n for s, n in look.counts.items() if s in OUTCOME_STATUSES)
    return {
        "name": record.name if record is not None else "",
        "backend": str((config.get("backend") or {}).get("kind", "")),
        "status": status_text(look),
        "finished": finished,
        "budget": eta.budget if eta is not None else None,
        "stages": len(look.stages),
        "elapsed_s": elapsed_s(look),
        "remaining_s": eta.remaining_s if eta is not None else None,
        "error": look.error,
        "damage": list(look.damage),
    }


def progress_text(row: Mapping[str, Any]) -> str:
    """``45 of at most 123 experiments`` (or ``45 experiments``)."""
    budget = row.get("budget")
    if budget:
        return f"{row['finished']} of at most {budget} experiments"
    return f"{row['finished']} experiments"


def left_text(row: Mapping[str, Any]) -> str:
    """The time left, as text (``—`` while unknown)."""
    left = row.get("remaining_s")
    if row.get("status") == "complete":
        return "done"
    return "\u2014" if left is None else f"at most {duration(left)}"


def _head(look: Look, row: Mapping[str, Any], eta: Estimate | None) -> str:
    budget = row.get("budget") or 0
    share = min(row["finished"] / budget, 1.0) if budget else 0.0
    pace = ""
    if eta is not None and eta.motion_s is not None and eta.overhead_s is not None:
        pace = (f" (motion {eta.motion_s:.2f} s + overhead {eta.overhead_s:.2f} s per "
                "experiment)")
    items = [
        ("Status", f'<span id="status">{escape(str(row["status"]))}</span>'),
        ("Backend", escape(str(row["backend"]) or "\u2014")),
        ("Stages", f'<span id="stage-count" data-value="{len(look.stages)}">'
                   f"{len(look.stages)}</span>"),
        ("Experiments", f'<span id="experiment-count" data-value="{row["finished"]}">'
                        f"{escape(progress_text(row))}</span>"),
        ("Elapsed", escape(duration(row.get("elapsed_s")))),
        ("Time left", escape(left_text(row) + pace)),
    ]
    cells = "".join(f"<div><dt>{k}</dt><dd>{v}</dd></div>" for k, v in items)
    bar = (f'<div class="bar" role="progressbar" aria-valuenow="{share * 100:.0f}" '
           f'aria-valuemin="0" aria-valuemax="100"><span style="width:{share * 100:.1f}%">'
           "</span></div>")
    return visible(f'<dl class="facts">{cells}</dl>{bar}')


def _notices(look: Look) -> list[Block]:
    out: list[Block] = []
    if look.error is not None:
        out.append(Notice("warning", f"This store cannot be read: {look.error}"))
    for d in look.damage:
        out.append(Notice("warning", f"Damaged: {d}. The rest of the page shows what can "
                                     "still be read."))
    record = look.campaign
    if record is not None and record.failure:
        out.append(Notice("warning", f"The campaign failed: {record.failure}"))
    return out


# --------------------------------------------------------------------------------- stages
def _windows_text(plan: Any) -> str:
    windows = (plan or {}).get("windows") if isinstance(plan, dict) else None
    if not windows:
        gains = (plan or {}).get("gains") if isinstance(plan, dict) else None
        if isinstance(gains, dict):
            return "; ".join(f"{a}: " + " ".join(f"{k}={gain(v)}" for k, v in g.items())
                             for a, g in gains.items() if isinstance(g, dict))
        return ""
    return "; ".join(f"{k} {'/'.join(gain(v) for v in levels)}"
                     for k, levels in windows.items())


def _decision_text(decision: Any) -> str:
    # The strategy's typed record says it (any strategy's); a record the page cannot read (a
    # damaged row) shows nothing rather than stopping the page.
    from taguchi_tune.tuning.base import read_decision

    if not isinstance(decision, dict):
        return ""
    try:
        record = read_decision(decision)
    except (KeyError, TypeError, ValueError):
        return ""
    return "" if record is None else record.describe()


def stage_table(look: Look) -> Table:
    """Every stage: role, status, runs finished of planned, level windows, decision."""
    planned: dict[int, int] = {}
    finished: dict[int, int] = {}
    for e in look.experiments:
        planned[e.stage_id] = planned.get(e.stage_id, 0) + 1
        finished[e.stage_id] = finished.get(e.stage_id, 0) + int(e.finished)
    rows = tuple((cell(s.index + 1), Cell(s.name), Cell(s.kind), Cell(s.status),
                  Cell(f"{finished.get(s.id, 0)}/{planned.get(s.id, 0)}", numeric=True),
                  Cell(_windows_text(s.plan)), Cell(_decision_text(s.decision)))
                 for s in look.stages)
    return Table(f"{len(look.stages)} stages", ("#", "stage", "role", "status", "runs",
                                                "level windows / gains", "decision"),
                 rows, "stages")


# ---------------------------------------------------------------------------- S/N history
def sn_points(look: Look) -> list[figures.SnPoint]:
    """The S/N of every fully finished gain set of every axis, in the order they finished."""
    record = look.campaign
    config = record.config if record is not None and isinstance(record.config, dict) else {}
    quality = config.get("quality") or {}
    response, kind = str(quality.get("response", "y")), str(quality.get("sn", "smaller"))
    order = sorted((e for e in look.experiments if e.finished and e.finished_at),
                   key=lambda e: (e.finished_at, e.id))
    rank = {e.id: i + 1 for i, e in enumerate(order)}
    roles = {s.id: s.kind for s in look.stages}
    by_stage: dict[int, list[Any]] = {}
    for e in look.experiments:
        by_stage.setdefault(e.stage_id, []).append(e)
    out: list[figures.SnPoint] = []
    for stage_id, records in by_stage.items():
        if roles.get(stage_id) == "identification":
            continue  # the twin's moves: not the campaign's motion, no S/N (docs/twin.md §6)
        n_noise = max(len({tuple(sorted(r.request.noise.items())) for r in records}), 1)
        rows: dict[int, list[Any]] = {}
        for r in records:
            rows.setdefault(r.seq // n_noise, []).append(r)
        for cells in rows.values():
            if len(cells) < n_noise or not all(c.id in rank for c in cells):
                continue
            x = max(rank[c.id] for c in cells)
            for axis in cells[0].request.axes:
                values = [response_of(c, axis, response) for c in cells]
                try:
                    sn = float(sn_ratio(values, kind))
                except ValueError:  # a tripped or failed cell: no S/N for this gain set
                    continue
                out.append(figures.SnPoint(axis, x, sn, roles.get(stage_id) in _MEASUREMENTS))
    return sorted(out, key=lambda p: p.experiment)


def _axes(look: Look) -> list[str]:
    return list(dict.fromkeys(a for e in look.experiments for a in e.request.axes))


def units_of(look: Look) -> dict[str, str]:
    """Display units: the backend's, overridden by the campaign file's (as the report)."""
    record = look.campaign
    if record is None:
        return {}
    described = record.backend if isinstance(record.backend, dict) else {}
    config = record.config if isinstance(record.config, dict) else {}
    return {**{str(k): str(v) for k, v in (described.get("units") or {}).items()},
            **{str(k): str(v) for k, v in (config.get("units") or {}).items()}}


# ---------------------------------------------------------------------------- the latest
def _last_finished(look: Look) -> Any:
    done = [e for e in look.experiments if e.finished and e.finished_at]
    return max(done, key=lambda e: (e.finished_at, e.id), default=None)


def _latest(look: Look) -> list[Block]:
    last = _last_finished(look)
    if last is None:
        return [Paragraph("No experiment has finished yet.")]
    stage = next((s.name for s in look.stages if s.id == last.stage_id), "")
    y = sig(last.y) if last.y is not None else None
    rows = ((Cell("experiment"), Cell(last.key)), (Cell("stage"), Cell(stage)),
            (Cell("status"), Cell(last.status, last.status != "done")),
            (Cell("y"), cell(y)), *_at_rest(last, units_of(look).get("position", "")),
            (Cell("finished"), Cell(last.finished_at or "")),
            (Cell("message"), Cell(last.message or "\u2014")))
    return [Table("Latest experiment", ("item", "value"), rows, "latest")]


def _at_rest(record: Any, unit: str) -> tuple[tuple[Cell, Cell], ...]:
    """The row "came to rest" of an experiment whose backend checked it (docs/campaigns.md,
    "Coming to rest"); none otherwise."""
    swing = record.metrics.get("rest_swing")
    if not isinstance(swing, int | float):
        return ()
    text = f"{sig(float(swing))}{' ' + unit if unit else ''} peak-to-peak at standstill"
    restless = bool(record.metrics.get("not_at_rest"))
    return ((Cell("came to rest"), Cell(("no: " if restless else "yes: ") + text, restless)),)


def _latest_traces(look: Look) -> list[Block]:
    if _last_finished(look) is None:
        return []
    traced = look.latest
    arrays = look.latest_traces
    axes = list(traced.request.axes) if traced is not None else []
    names = TraceNames.of(look.campaign.backend if look.campaign is not None
                          and isinstance(look.campaign.backend, dict) else None)
    if traced is None or not any(names.signal(arrays, a, role) is not None for a in axes
                                 for role in ("command", "feedback", "following_error")):
        return [Paragraph("No traces stored for the latest experiments (this backend logs "
                          "none, or not the command and feedback).")]
    noise = ", ".join(f"{k} {v:g}" for k, v in traced.request.noise.items())
    title = f"{traced.key} ({traced.status}{', ' + noise if noise else ''})"
    return [FigureBlock("latest-traces", f"Command, feedback and following error of {title}",
                        lambda: figures.latest_trace_figure(
                            title, arrays, axes, units_of(look), names),
                        "latest-traces")]


def _problems(look: Look) -> list[Block]:
    stages = {s.id: s.name for s in look.stages}
    bad = [e for e in look.experiments if e.status in NO_MEASUREMENT]
    if not bad:
        return [Paragraph("None so far: every experiment that finished gave a measurement.")]
    bad.sort(key=lambda e: (e.finished_at or "", e.id), reverse=True)
    shown = bad[:200]
    rows = tuple((Cell(stages.get(e.stage_id, "")), Cell(e.key),
                  Cell(e.status, e.status == "failed"),
                  Cell(", ".join(f"{k} {v:g}" for k, v in e.request.noise.items())),
                  Cell(e.message or "\u2014"), cell(e.attempts)) for e in shown)
    caption = f"{len(bad)} experiments without a measurement, latest first" + (
        f" (the latest {len(shown)} shown)" if len(shown) < len(bad) else "")
    return [Table(caption, ("stage", "experiment", "status", "noise", "reason", "attempts"),
                  rows, "live-problems")]


def _twin(look: Look) -> tuple[list[Block], list[Block]]:
    """A twin campaign's batches (docs/report.md, "Twin"): the candidates' predicted against
    measured S/N and each batch's decision with the strategy's fit line, as text blocks and
    figure blocks; nothing for any other campaign. The report's own blocks (the fit of every
    trace, which takes seconds, is the report part's)."""
    from taguchi_tune.report._format import anchor
    from taguchi_tune.report.twin import candidate_blocks, twin_studies

    studies = twin_studies(look.stages, look.experiments)
    if not studies:
        return [], []
    text: list[Block] = [Heading(2, "Twin: predicted against measured S/N", "live-twin-head")]
    figs: list[Block] = []
    for st in studies:
        for b in candidate_blocks(st.study, st.batches, st.candidates,
                                  f"live-twin-{anchor(st.study)}"):
            (figs if isinstance(b, FigureBlock) else text).append(b)
    return text, figs


#: The sections that hold figures (drawn at their own pace: see :mod:`.watch`).
FIGURE_SECTIONS = ("live-sn", "live-traces", "live-twin-sn")


def text_sections(look: Look, eta: Estimate | None, cache: SvgCache) -> dict[str, str]:
    """The live sections made of text and tables (milliseconds): ``{element id: HTML}``."""
    row = progress_row(look, eta)
    return {
        "live-head": _head(look, row, eta),
        "live-notices": _render(_notices(look), cache),
        "live-stages": _render([stage_table(look)], cache) if look.stages else
        "<p>No stage has started yet.</p>",
        "live-latest": _render(_latest(look), cache),
        "live-problems": _render(_problems(look), cache),
        "live-twin": _render(_twin(look)[0], cache),
        "live-updated": escape(f"read {_now().isoformat(timespec='seconds')}"),
    }


def figure_sections(look: Look, cache: SvgCache, budget: int | None) -> dict[str, str]:
    """The live sections that are figures (a tenth of a second each to draw): the S/N
    history, the latest experiment's traces and, for a twin campaign, its candidates'
    predicted against measured S/N (:data:`FIGURE_SECTIONS`)."""
    points = sn_points(look)
    axes = _axes(look)
    sn: list[Block]
    if points:
        sn = [FigureBlock("sn-history", "The S/N of every gain set once all its noise levels "
                          "finished (dots: array rows; diamonds: baselines and confirmations; "
                          "line: the best so far)",
                          lambda: figures.sn_history_figure(points, axes, budget), "sn-history")]
    else:
        sn = [Paragraph("No gain set is fully measured yet.")]
    return {"live-sn": _render(sn, cache), "live-traces": _render(_latest_traces(look), cache),
            "live-twin-sn": _render(_twin(look)[1], cache)}


def campaign_sections(look: Look, eta: Estimate | None, cache: SvgCache,
                      budget: int | None) -> dict[str, str]:
    """Every live section of the campaign page: ``{element id: HTML}``."""
    return {**text_sections(look, eta, cache), **figure_sections(look, cache, budget)}


def report_fragment(path: str, cache: SvgCache,
                    load: Callable[[str], Any] | None = None) -> tuple[str, float]:
    """The report of the store at ``path`` as an HTML fragment, and the CPU seconds spent.

    The blocks are those of :func:`taguchi_tune.report.build_document` and each is laid out by
    the report's renderer, so the tables are the HTML report's; a store the report cannot read
    gives a notice saying why.
    """
    from taguchi_tune.report.document import build_document
    from taguchi_tune.report.model import load_report_model

    t0 = time.thread_time()  # CPU, not wall time: what the build takes from the campaign
    try:
        model = (load or load_report_model)(path)
        html = _render(build_document(model), cache)
    except Exception as exc:  # a damaged store: say so, keep serving the rest of the page
        text = f"The report cannot be made from this store: {type(exc).__name__}: {exc}"
        html = render_notice(text)
    return html, time.thread_time() - t0


def render_notice(text: str) -> str:
    """A warning notice, laid out (and escaped) as the report's."""
    return visible(render_block(Notice("warning", text)))
