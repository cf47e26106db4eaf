"""What the campaign report says, section by section, as format-neutral blocks.

The order follows how an engineer reads a tuning campaign: the outcome first (the paper's
Fig. 14 table and bars, with its published values), then what went wrong (failed and tripped
experiments grouped by reason, where an unfinished campaign stopped), the level windows of every
study (Tables 4 and 5, preferred levels in bold), the measurements at fixed gains with their
error traces (Figs. 6 and 12), the machining path with the contour error of every machine
measurement (Fig. 11), and the detail of every stage: run table (Table 3), S/N response graph
(Figs. 7 and 9), ANOVA with percent contributions, predicted against confirmed S/N, and the
traces at the chosen gains (Figs. 8, 10 and 13). An appendix lists every failed experiment.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from taguchi_tune.backends.base import NO_MEASUREMENT
from taguchi_tune.campaign.rest import rest_note
from taguchi_tune.campaign.trips import Trip, describe_trips, noise_text
from taguchi_tune.report import figures
from taguchi_tune.report._format import anchor, duration, gain, gains_text, num, ordered, sig
from taguchi_tune.report.blocks import (
    Block,
    Cell,
    FigureBlock,
    Heading,
    ItemList,
    Notice,
    Paragraph,
    Table,
    cell,
)
from taguchi_tune.report.model import MeasurementView, ReportModel, StageView, TraceRun
from taguchi_tune.report.twin import twin_blocks
from taguchi_tune.tuning.penalty import PENALTY_FACTOR
from taguchi_tune.tuning.taguchi import StageDecision

if TYPE_CHECKING:
    from taguchi_tune.report.svgplot import LinePlot

__all__ = ["build_document"]


def _overview(m: ReportModel) -> list[Block]:
    noise = "; ".join(f"{k}{f' ({m.units[k]})' if m.units.get(k) else ''}: "
                      f"{', '.join(f'{v:g}' for v in levels)}"
                      for k, levels in m.noise.items()) or "\u2014"
    counts = ", ".join(f"{n} {s}" for s, n in m.counts.items() if n) or "none"
    status = "complete" if m.complete else f"unfinished (store status {m.status})"
    factors = "; ".join(f"{f.get('name')}" + (f" ({f['unit']})" if f.get("unit") else "")
                        + (f": {f['description']}" if f.get("description") else "")
                        for f in m.factors) or "\u2014"
    rows = [("Campaign", m.name), ("Status", status),
            ("Backend", m.backend), ("Plant / machine", m.plant or "\u2014"),
            *m.details, ("Tuned factors", factors),
            ("Axes", ", ".join(m.axes) or "\u2014"), ("Noise factor levels", noise),
            ("Orthogonal arrays", ", ".join(m.arrays) or "\u2014"),
            ("Axis-experiments (y values)", str(m.experiments)),
            ("Stored runs (machine or axis runs)", str(m.machine_runs)),
            ("Runs by status", counts), ("Time taken", duration(m.elapsed_s)),
            ("Store", m.store_path), ("Created", m.created_at),
            ("Last result", m.last_result_at or "\u2014")]
    out: list[Block] = [Heading(2, "Summary", "summary"),
                        Table("Campaign", ("item", "value"),
                              tuple((Cell(k), Cell(v)) for k, v in rows), "overview")]
    if m.failure:
        out.append(Notice("warning", f"This campaign failed: {m.failure}. Once the cause is "
                          f"fixed, `taguchi-tune resume {m.store_path} --retry-failed` runs the "
                          "failed experiments again and continues."))
    elif not m.complete:
        where = f"it stopped in {m.stopped_in}" if m.stopped_in else "no stage has started yet"
        out.append(Notice("warning", f"This campaign is unfinished: {where}; "
                                     f"{m.next_step or 'resume continues it'} "
                                     f"(`taguchi-tune resume {m.store_path}`)."))
    return out


def _final(m: ReportModel) -> list[Block]:
    out: list[Block] = [Heading(2, "Final gains against the initial gains", "final")]
    if not m.axis_results:
        out.append(Paragraph("No final table yet: it is written when the campaign completes."))
        if m.best_gains_so_far:
            out.append(Table("Best gains so far", ("axis", "gains"),
                             tuple((Cell(a), Cell(gains_text(g)))
                                   for a, g in m.best_gains_so_far.items()), "best-so-far"))
        return out
    # Published values only where the campaign file asked for a reference (the paper's own).
    with_paper = bool(m.paper)

    def paper(axis: str, key: str) -> tuple[Cell, ...]:
        if not with_paper:
            return ()
        value = m.paper_axes.get(axis, {}).get(key)
        return (cell(None if value is None else f"{value:g}"),)

    def paper_avg(key: str) -> tuple[Cell, ...]:
        return (cell(f"{m.paper[key]:g}"),) if with_paper and key in m.paper else (
            (Cell(""),) if with_paper else ())

    rows = [(cell(r.axis), cell(gains_text(r.initial_gains)), cell(gains_text(r.final_gains)),
             cell(_penalised(num(r.sn_initial), r.initial_penalised)),
             cell(_penalised(num(r.sn_final), r.final_penalised)), cell(num(r.sn_increase_db)),
             *paper(r.axis, "sn_increase_db"), cell(num(r.mean_reduction_pct, 1)),
             *paper(r.axis, "mean_reduction_pct")) for r in m.axis_results]
    rows.append((Cell("average", True), Cell(""), Cell(""), Cell(""), Cell(""),
                 Cell(num(m.averages.get("sn_increase_db")) or "", True, True),
                 *paper_avg("sn_increase_db"),
                 Cell(num(m.averages.get("mean_reduction_pct"), 1) or "", True, True),
                 *paper_avg("mean_reduction_pct")))
    ref = ("paper (dB)",) if with_paper else ()
    ref_pct = ("paper (%)",) if with_paper else ()
    out.append(Table(f"Final gains from {m.final_from}" if m.final_from else "Final gains",
                     ("axis", "initial gains", "final gains", "S/N initial (dB)",
                      "S/N final (dB)", "S/N increase (dB)", *ref,
                      "mean reduction (%)", *ref_pct),
                     tuple(rows), "final"))
    notes = [f"{r.axis} {label} gains: "
             f"{describe_trips(trips, max(len(trips), len(r.noise_levels)), m.units)}"
             for r in m.axis_results
             for label, trips in (("initial", r.initial_trips), ("final", r.final_trips))
             if trips]
    if notes:
        out.append(Notice("warning", "Penalised S/N (marked): some experiments of these gains "
                          f"tripped or failed; each counts as {PENALTY_FACTOR:g} times the worst "
                          "response measured beside it (the other noise levels of the starting "
                          "gains, the stage of gains chosen from a stage: the trip penalty, "
                          "docs/campaigns.md), so the S/N and the mean are defined but the "
                          "increase is mostly the penalty. " + "; ".join(notes) + "."))
    unit = m.units.get("position", "")
    restless = [note for r in m.axis_results
                for label, rest in (("initial", r.initial_rest), ("final", r.final_rest))
                if (note := rest_note(r.axis, label, rest, unit))]
    if restless:
        out.append(Notice("warning", "Not at rest: " + "; ".join(restless) + ". Check these "
                          "gains on the servo traces before using them (docs/campaigns.md, "
                          "\"Coming to rest\")."))
    caption = ("S/N increase and mean reduction per axis (bars)" + (
        f", the published values of {m.reference} (grey) and averages (dashed)"
        if with_paper else ""))
    out.append(FigureBlock("summary", caption,
                           partial(figures.summary_figure, m.axis_results, m.averages, m.paper,
                                   m.paper_axes),
                           "summary"))
    if len(m.doe2_modes) > 1:
        out.append(Table("Design of Experiment II: per-axis arrays against one "
                         "joint array", ("mode", "average S/N increase (dB)",
                                         "average mean y reduction (%)", "stages", "runs"),
                         tuple((cell(k), cell(num(v.get("average_sn_increase_db"))),
                                cell(num(v.get("average_mean_reduction_pct"), 1)),
                                cell(v.get("stages")), cell(v.get("machine_runs")))
                               for k, v in m.doe2_modes.items()), "modes"))
    return out


def _problems(m: ReportModel) -> list[Block]:
    out: list[Block] = [Heading(2, "Failed and tripped experiments", "problems")]
    if not m.problems:
        return [*out, Paragraph("None: every experiment that ran gave a measurement.")]
    n = len(m.problems)
    out.append(Paragraph(f"{n} experiment{'s' if n != 1 else ''} gave no measurement. The "
                         f"analysis counts such a run as {PENALTY_FACTOR:g} times the worst "
                         "response measured in its reference (a stage: the stage; a "
                         "confirmation: the stage it confirms; the starting gains: their other "
                         "noise levels; docs/campaigns.md, \u201cTrips\u201d), so that the S/N "
                         "is defined and steers away from the gains that caused it. Grouped "
                         "by stage and reason here; every one is listed at the end of the "
                         "report."))
    groups: dict[tuple[str, str, str], list[str]] = {}
    for p in m.problems:
        key = (p.stage, p.status, p.message or "\u2014")
        groups.setdefault(key, []).append(noise_text(p.noise, m.units))
    rows = tuple((cell(stage), Cell(status, status == "failed"),
                  cell(", ".join(dict.fromkeys(where))), cell(reason), cell(len(where)))
                 for (stage, status, reason), where in groups.items())
    return [*out, Table("Experiments without a measurement, by stage and reason",
                        ("stage", "status", "noise level", "reason", "experiments"), rows,
                        "problem-groups")]


def _problem_list(m: ReportModel) -> list[Block]:
    if not m.problems:
        return []
    rows = tuple((cell(p.stage), cell(p.key), Cell(p.status, p.status == "failed"),
                  cell(noise_text(p.noise, m.units)),
                  cell(p.message or "\u2014"), cell(p.attempts)) for p in m.problems)
    return [Heading(2, "Appendix: every failed and tripped experiment", "problem-list"),
            Table(f"{len(m.problems)} experiments without a measurement",
                  ("stage", "experiment", "status", "noise", "reason", "attempts"),
                  rows, "problems")]


def _windows(m: ReportModel) -> list[Block]:
    studies: dict[str, list[StageView]] = {}
    for s in m.stages:
        studies.setdefault(s.study, []).append(s)
    if not studies:
        return []
    out: list[Block] = [Heading(2, "Level windows per stage", "windows"),
                        Paragraph("The levels of every gain at each stage (column sN LM: stage "
                                  "N, level M), the preferred level (highest mean S/N) in bold.")]
    for study, stages in studies.items():
        slots = list(dict.fromkeys((a, f) for s in stages for a in s.axes
                                   for f in s.windows.get(a, {})))
        width = max((len(s.windows.get(a, {}).get(f, ())) for s in stages for a, f in slots),
                    default=0)
        rows = []
        for axis, factor in slots:
            row = [Cell(axis), Cell(factor)]
            for s in stages:
                levels = s.windows.get(axis, {}).get(factor, ())
                best = s.preferred.get(axis, {}).get(factor)
                row += [Cell(gain(levels[i]), best == i + 1, True) if i < len(levels)
                        else Cell("") for i in range(width)]
            rows.append(tuple(row))
        header = tuple(f"s{k + 1} L{i + 1}" for k in range(len(stages)) for i in range(width))
        out.append(Table(study, ("axis", "gain", *header),
                         tuple(rows), "windows"))
    return out


def _trace_blocks(name: str, title: str, runs: Sequence[TraceRun], axes: Sequence[str],
                  m: ReportModel) -> list[Block]:
    out: list[Block] = []
    if figures.has_errors(runs, axes, m.traces):
        caption = (f"{title}: command and feedback, following error" if len(axes) == 1 else
                   f"{title}: following error of every axis")
        out.append(FigureBlock(f"{name}-errors", caption,
                               partial(figures.trace_figure, title, runs, axes, m.units,
                                       m.traces), "traces"))
    elif runs:
        out.append(Paragraph("The stored traces of these runs hold no command, feedback or "
                             "following error the report can read (docs/backends.md, "
                             "\u201cTraces\u201d), so there is no error plot."))
    else:
        out.append(Paragraph("No traces stored for these runs (this backend logs none), so "
                             "there is no error plot."))
    return out


def _measurement_table(mv: MeasurementView, caption: str) -> Table:
    header = ("axis", "gains", *(f"y @ {mv.noise_name} {v:g}" for v in mv.noise_levels),
              "S/N (dB)")
    statuses = mv.statuses or ("done",) * len(mv.noise_levels)
    missing = sum(st in NO_MEASUREMENT for st in statuses)
    rows = tuple((cell(a), cell(gains_text(mv.gains.get(a))),
                  *(cell(sig(v)) if st == "done" else Cell(st)
                    for v, st in zip(mv.y[a], statuses, strict=False)),
                  cell(_penalised(num(mv.sn.get(a)), missing))) for a in mv.axes)
    return Table(caption, header, rows, "measurement")


def _penalised(text: str | None, missing: int) -> str | None:
    """``31.20 (penalised)`` for an S/N that counts tripped or failed experiments."""
    return f"{text} (penalised)" if text and missing else text


def _trip_note(trips: Sequence[Trip], total: int, units: Mapping[str, str]) -> list[Block]:
    """Which experiments of a measurement or stage tripped, where and why (one paragraph)."""
    if not trips:
        return []
    return [Paragraph(f"Without a measurement, penalised in the S/N: "
                      f"{describe_trips(trips, total, units)}.")]


def _measurements(m: ReportModel) -> list[Block]:
    if not m.measurements:
        return []
    out: list[Block] = [Heading(2, "Measurements at fixed gains", "measurements")]
    for mv in m.measurements:
        name = f"m{mv.index}-{anchor(mv.name)}"
        out += [Heading(3, mv.name, name), _measurement_table(mv, mv.name),
                *_trip_note(mv.trips, len(mv.statuses), m.units),
                *_trace_blocks(name, mv.name, mv.traces, mv.axes, m)]
    return out


def _start_final(m: ReportModel) -> list[Block]:
    """Each study's starting gains against its final ones, at every noise level."""
    shown = [f for f in m.final_traces if any(
        figures.has_errors(runs, f.axes, m.traces) for runs in (f.start, f.final))]
    if not shown:
        if any(f.start or f.final for f in m.final_traces):
            return [Heading(2, "Traces: starting against final gains", "start-final"),
                    Paragraph("The stored traces hold no command, feedback or following error "
                              "the report can read (docs/backends.md, \u201cTraces\u201d).")]
        return []
    out: list[Block] = [Heading(2, "Traces: starting against final gains", "start-final"),
                        Paragraph("For each study, the runs of its starting gains (grey) and of "
                                  "the gains it ended with (colour) at every noise level, from "
                                  "the backend's own log, in the campaign's units: command "
                                  "against feedback and the following error over time "
                                  "(a tripped run ends where its drive was disabled).")]
    for k, f in enumerate(shown):
        label = f.final_label if f.final else f"{f.final_label}: the starting gains were kept"
        out.append(FigureBlock(f"start-final-{k}-{anchor(f.study)}",
                               f"{f.study}: starting gains against {label}",
                               partial(figures.start_final_figure, f"{f.study}: starting "
                                       f"against {f.final_label}", f.start, f.final, f.axes,
                                       m.units, m.traces, f.final_label), "traces"))
    return out


def _contour(m: ReportModel) -> list[Block]:
    """The machine's path and contour error: every machine measurement in a table, and a
    figure comparing them at the highest feedrate (where the errors are largest)."""
    measured: list[tuple[str, MeasurementView]] = [(v.name, v) for v in m.measurements]
    for s in m.stages:
        if s.confirmation is not None:
            measured.append((s.confirmation.name, s.confirmation))
    runs = [(name, r) for name, v in measured for r in v.traces if figures.has_contour(r)]
    if not runs:
        return []
    rows = []
    for name, r in runs:
        err = np.abs(np.asarray(r.arrays["contour_error_mm"], float))
        rows.append((cell(name), cell(", ".join(f"{k} {v:g}" for k, v in r.noise.items())),
                     cell(r.status), cell(sig(float(err.max()) if err.size else None, 3)),
                     cell(sig(float(np.sqrt(np.mean(err**2))) if err.size else None, 3))))
    top = max(float(next(iter(r.noise.values()), 0.0)) for _, r in runs)
    chosen = [(name, r) for name, r in runs if float(next(iter(r.noise.values()), 0.0)) == top]
    return [Heading(2, "Machining path and contour error", "contour"),
            Table("Tool-tip contour error of every machine measurement",
                  ("measurement", "noise", "status", "max |error| (mm)", "RMS error (mm)"),
                  tuple(rows), "contour"),
            FigureBlock("contour", "The commanded path coloured by the tool tilt, and the "
                        "contour error along it for each measurement at the highest feedrate",
                        partial(figures.contour_figure, chosen), "contour")]


def _run_table(s: StageView, axis: str) -> Table:
    rows = s.runs.get(axis, ())
    factors = list(s.windows.get(axis) or (rows[0].values if rows else {}))
    d = _stage_decision(s)
    best_run = None if d is None else d.best_run
    header = ("run", *factors, *(f"y @ {s.noise_name} {v:g}" for v in s.noise_levels),
              "S/N (dB)")
    body = []
    for r in rows:
        ys = [cell(sig(v)) if st == "done" else Cell(st) for v, st in zip(r.y, r.status,
                                                                          strict=False)]
        body.append((Cell(str(r.run), r.run == best_run),
                     *(cell(gain(r.values[f]) if f in r.values else None) for f in factors),
                     *ys, cell(_penalised(num(r.sn), sum(st in NO_MEASUREMENT
                                                         for st in r.status)))))
    return Table(f"{s.name}: runs of {axis} ({s.array})", header, tuple(body), "runs")


def _anova_table(s: StageView, axis: str) -> Table | None:
    doc = (s.analysis or {}).get(axis)
    if not doc:
        return None
    table = doc["anova"]["rows"]
    names = ordered(n for n in table if n not in ("error", "total"))
    names += [n for n in ("error", "total") if n in table]
    rows = []
    for name in names:
        r = table[name]
        rows.append((cell(name + (" (pooled)" if r.get("pooled") else "")), cell(r.get("df")),
                     cell(sig(r.get("ss"))), cell(sig(r.get("ms"))), cell(num(r.get("f"))),
                     cell(sig(r.get("p"), 3)), cell(num(r.get("percent"), 1)),
                     cell(num(r.get("pure_percent"), 1))))
    return Table(f"{s.name}: ANOVA of the S/N of {axis}",
                 ("source", "df", "SS", "MS", "F", "p", "contribution (%)", "pure (%)"),
                 tuple(rows), "anova")


def _anova_contributions(s: StageView) -> Table | None:
    """Several axes on saturated arrays (Design of Experiment II, no error df, so no F or p):
    one table of the percent contributions, a column per axis, instead of one ANOVA each."""
    docs = {a: (s.analysis or {}).get(a) for a in s.axes}
    if len(s.axes) < 2 or not all(docs.values()):
        return None
    tables = {a: d["anova"]["rows"] for a, d in docs.items() if d}
    if any((t.get("error") or {}).get("df", 0) for t in tables.values()):
        return None
    first = tables[s.axes[0]]
    names = ordered(n for n in first if n not in ("error", "total"))
    rows = tuple((cell(n), cell(first[n].get("df")),
                  *(cell(num(tables[a].get(n, {}).get("percent"), 1)) for a in s.axes))
                 for n in names)
    return Table(f"{s.name}: ANOVA of the S/N, percent contribution per axis (saturated "
                 "arrays: no error degrees of freedom, so no F or p)",
                 ("source", "df", *s.axes), rows, "anova")


def _stage_decision(s: StageView) -> StageDecision | None:
    """The stage's Taguchi decision (the tables below are the Taguchi strategy's)."""
    return s.decision if isinstance(s.decision, StageDecision) else None


def _prediction_table(s: StageView) -> Table | None:
    d = _stage_decision(s)
    if d is None:
        return None
    rows = []
    for a in s.axes:
        rows.append((cell(a), cell(num(d.predicted_sn.get(a))), cell(num(d.confirmed_sn.get(a))),
                     cell(num(d.best_run_sn.get(a))), cell(gains_text(d.gains.get(a)))))
    return Table(f"{s.name}: predicted against confirmed S/N",
                 ("axis", "predicted S/N at the optimum (dB)", "confirmed S/N (dB)",
                  f"best run {d.best_run} S/N (dB)", "gains after the stage"),
                 tuple(rows), "prediction")


def _identification(s: StageView, m: ReportModel, name: str) -> list[Block]:
    """An identification stage: its moves, their outcome and traces (docs/twin.md §6)."""
    unit = m.units.get("position", "")
    out: list[Block] = [Paragraph(
        "Identification moves at the starting gains, run after the baseline for the twin to "
        "be fitted on (docs/twin.md §6). They are not the campaign's motion: no index or "
        "S/N of theirs enters any response table.")]
    rows = tuple((cell(label), Cell(status), cell(sig(fe)) if fe is not None else Cell("-"))
                 for label, status, fe in s.moves)
    out.append(Table(f"{s.name}: the moves", ("move", "status",
                                               f"max following error ({unit})".replace(" ()", "")),
                     rows, "measurement"))
    out += _trip_note(s.trips, len(s.moves), m.units)
    if s.move_traces:
        out += _trace_blocks(f"{name}-moves", s.name, s.move_traces, s.axes, m)
    return out


def _stage(s: StageView, m: ReportModel) -> list[Block]:
    units = m.units
    name = f"s{s.index}-{anchor(s.name)}"
    out: list[Block] = [Heading(3, s.name, name)]
    if s.kind == "identification":
        return out + _identification(s, m, name)
    d = _stage_decision(s)
    if d is not None:
        verdict = "adopted" if d.adopted else "not adopted (no gain)"
        out.append(Paragraph(f"Chosen: {d.chosen_label}, {verdict}; mean S/N "
                             f"{num(d.sn_before)} -> {num(d.sn_after)} dB "
                             f"({num(d.gain_db)} dB)."))
    elif s.decision is not None:
        out.append(Paragraph(f"Decision: {s.decision.describe()}."))
    else:
        out.append(Notice("warning", f"Stage {s.status}: not analysed yet."))
    for axis in s.axes:
        out.append(_run_table(s, axis))
    out += _trip_note(s.trips, sum(len(r.status) for r in next(iter(s.runs.values()), ())),
                      units)
    if s.analysis:
        out.append(FigureBlock(f"{name}-response", f"{s.name}: S/N response graphs",
                               partial(_response, s), "response"))
        compact = _anova_contributions(s)
        if compact is not None:
            out.append(compact)
        else:
            out += [t for t in (_anova_table(s, a) for a in s.axes) if t is not None]
        notes: dict[str, list[str]] = {}  # the same note for several axes is said once
        for a in s.axes:
            for n in s.analysis.get(a, {}).get("notes", []):
                notes.setdefault(n, []).append(a)
        if notes:
            out.append(ItemList(tuple(f"{', '.join(a)}: {n}" for n, a in notes.items())))
    pred = _prediction_table(s)
    if pred is not None:
        out.append(pred)
    if d is not None and d.window_decisions:
        out.append(ItemList(tuple(f"{a} {w.name}: {w.reason}" for a, w in d.window_decisions)))
    if s.best_run_traces:
        out += _trace_blocks(f"{name}-best", f"{s.name}: best run "
                             f"{None if d is None else d.best_run} "
                             "(chosen gains)", s.best_run_traces, s.axes, m)
    if s.confirmation is not None:
        c = s.confirmation
        out.append(_measurement_table(c, f"{c.name} (the additive optimum)"))
        out += _trip_note(c.trips, len(c.statuses), units)
        out += _trace_blocks(f"{name}-confirm", c.name, c.traces, c.axes, m)
    return out


def _response(s: StageView) -> LinePlot:
    fig = figures.response_figure(s)
    assert fig is not None  # only called for analysed stages
    return fig


def build_document(m: ReportModel) -> list[Block]:
    """The report of ``m`` as blocks, ready for :func:`~taguchi_tune.report.html.render_html`
    or :func:`~taguchi_tune.report.markdown.render_markdown`."""
    out: list[Block] = [Heading(1, f"Tuning report: {m.name}", "top")]
    out += _overview(m) + _final(m) + _problems(m) + _windows(m) + _start_final(m)
    out += _measurements(m)
    out += _contour(m)
    out += twin_blocks(m.twin)
    if m.stages:
        out.append(Heading(2, "Stages", "stages"))
        for s in m.stages:
            out += _stage(s, m)
    return out + _problem_list(m)
