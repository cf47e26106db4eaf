"""The report's Twin section: a campaign run with ``strategy = "twin"`` (docs/twin.md §6-7).

Per study tuned on a twin: the fit quality (the NRMSE of the following error on every move,
held-out moves marked), the measured against the twin's following error on held-out moves, and
the predicted against measured S/N of every candidate the strategy sent to the machine (a
table and a figure), with each batch's decision in the strategy's own words. The candidates
and decisions come from the store's typed ``TwinDecision`` records and the batches' plans; the
fit is :func:`taguchi_tune.twin.fit.fit_traces` on every trace of the study, with the
campaign's own twin options (the strategy's last refit). Fields a store written by an older
version lacks are shown as a dash (docs/report.md, "Twin").

A Design-of-Experiment-II study on the twin (``[doe2] strategy = "twin"``) shows per axis the
same candidates and decisions, read from each joint batch's plan (``axes``: that axis's own
batch) and the batch's ``AxesTwinDecision``; its twins are not refitted for the report (eight
fits on every machine run): each batch's fit line is the strategy's own, and ``taguchi-tune
twin STORE --axis A --machine-runs`` fits one.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from taguchi_tune.backends.base import OUTCOME_STATUSES
from taguchi_tune.report._format import anchor, gains_text, num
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
from taguchi_tune.twin.twin import MoveFit  # the fit quality of one logged move

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["TwinCandidate", "TwinStudy", "TwinView", "candidate_blocks",
           "load_twin_views", "twin_blocks", "twin_sn_figure", "twin_overlay_figure",
           "twin_studies", "twin_views"]

#: The decision kind of a twin batch (``TwinDecision.kind``).
TWIN_KIND = "twin-batch"
#: The plan marker of a Design-of-Experiment-II joint twin batch (``AxesTwinStrategy``).
JOINT = "twin-axes"


@dataclass(frozen=True)
class TwinCandidate:
    """One gain set the twin strategy sent to the machine.

    Attributes
    ----------
    batch, stage, label
        The batch number (1-based), its stage name and the candidate's label (``c1`` ...).
    gains
        The candidate's gains.
    predicted_sn, half_width_db
        The twin's corrected S/N (docs/twin.md §6) and the interval's half-width (``None``:
        not stored).
    measured_sn
        The machine's S/N (``-inf``: a run tripped; ``None``: not measured yet, or not in
        the decision).
    finished
        Whether every experiment of the candidate finished.
    """

    batch: int
    stage: str
    label: str
    gains: Mapping[str, float]
    predicted_sn: float | None
    half_width_db: float | None
    measured_sn: float | None
    finished: bool = False


@dataclass(frozen=True)
class TwinView:
    """One study tuned on a twin, as the report shows it.

    Attributes
    ----------
    study, axis
        The study's name (``"DOE-I M5"``) and its axis.
    batches
        Per batch: ``(stage name, the decision's describe() or "", confirmed or None, the
        strategy's fit line or "")``.
    candidates
        Every candidate sent, in batch order.
    fit_ok, fit_reason, law, mode, position_unit
        The twin fitted to every trace of the study: fits or not, its one line, the control
        law and model mode it used, the position unit (``None``/``""`` when it could not be
        fitted: ``fit_reason`` says why).
    parameters
        ``(name, value, unit, fitted)`` of the fitted twin.
    moves
        The NRMSE of the following error on every move.
    overlays
        ``(label, t_s, measured error, twin error)`` on held-out moves (one per noise level).
    runs
        ``"axis"``: a single-axis study; ``"machine"``: one axis of a Design-of-Experiment-II
        study (no refit: the fields above are empty).
    """

    study: str
    axis: str
    batches: tuple[tuple[str, str, bool | None, str], ...]
    candidates: tuple[TwinCandidate, ...]
    fit_ok: bool | None
    fit_reason: str
    law: str
    mode: str
    position_unit: str
    parameters: tuple[tuple[str, float, str, bool], ...]
    moves: tuple[MoveFit, ...]
    overlays: tuple[tuple[str, np.ndarray, np.ndarray, np.ndarray], ...]
    runs: str = "axis"


def _float(value: Any) -> float | None:
    if value is None:
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def _is_twin(stage: Any) -> bool:
    """A single-axis twin batch, or a Design-of-Experiment-II joint one."""
    return _is_single(stage) or _is_joint(stage)


def _is_single(stage: Any) -> bool:
    plan = stage.plan if isinstance(stage.plan, Mapping) else {}
    kind = stage.decision.get("kind") if isinstance(stage.decision, Mapping) else None
    return kind == TWIN_KIND or plan.get("strategy") == "twin"


def _is_joint(stage: Any) -> bool:
    plan = stage.plan if isinstance(stage.plan, Mapping) else {}
    return plan.get("strategy") == JOINT and isinstance(plan.get("axes"), Mapping)


def _label_of(key: str) -> str:
    # Candidate experiments are "<batch key>/<label>/n<level>" (docs/campaigns.md, keys).
    parts = key.split("/")
    return parts[-2] if len(parts) >= 2 else ""


def _fit_options(config: Mapping[str, Any]) -> dict[str, Any]:
    """The campaign's twin options the fit uses (its defaults where the file sets none)."""
    from taguchi_tune.tuning.twin import TwinOptions

    raw = ((config.get("doe1") or {}).get("options") or {}) if isinstance(config, Mapping) \
        else {}
    try:
        o = TwinOptions.model_validate(dict(raw))
    except Exception:  # an option this version does not know: the defaults
        o = TwinOptions()
    return {k: getattr(o, k) for k in ("max_nrmse", "harmonics", "period", "max_fit_moves")
            if hasattr(o, k)}


_FITS: dict[tuple[Any, ...], tuple[Any, ...]] = {}


def _fit(path: str, axis: str, version: tuple[Any, ...], options: Mapping[str, Any]
         ) -> tuple[Any, ...]:
    """(ok, reason, law, mode, unit, parameters, moves, overlays) of the twin fitted to every
    trace of ``axis``; kept per store version, so a live page refits only when traces land."""
    key = (os.path.realpath(path), axis, version, tuple(sorted(options.items())))
    if key in _FITS:
        return _FITS[key]
    from taguchi_tune.errors import InputError
    from taguchi_tune.twin.figure import held_out_overlays
    from taguchi_tune.twin.fit import fit_traces
    from taguchi_tune.twin.traces import read_traces

    try:
        traces = read_traces(path, axis)
        twin = fit_traces(traces, **options)
    except (InputError, ValueError) as exc:
        out: tuple[Any, ...] = (None, f"no twin could be fitted: {exc}", "", "", "", (), (), ())
    else:
        q = twin.quality
        params = tuple((str(p.get("name", "")), float(p.get("value", math.nan)),
                        str(p.get("unit", "")), bool(p.get("fitted", False)))
                       for p in twin.parameters())
        moves = tuple(q.moves)
        overlays = tuple(held_out_overlays(twin, traces))
        out = (bool(twin.ok), str(q.reason), str(twin.law.name),
               str(getattr(twin.model, "mode", "")), str(twin.position_unit), params, moves,
               overlays)
    if len(_FITS) > 16:
        _FITS.clear()
    _FITS[key] = out
    return out


@dataclass(frozen=True)
class TwinStudy:
    """The batches of one study tuned on a twin, read from its stage and experiment records
    (no fit): what the live view shows as batches land.

    Attributes
    ----------
    study, axis
        The study's name and axis.
    batches, candidates
        As :class:`TwinView`'s.
    version
        Experiments planned and finished, and the last finish time (a fit is made again only
        when it changes).
    runs
        ``"axis"`` or ``"machine"`` (one axis of a Design-of-Experiment-II study).
    """

    study: str
    axis: str
    batches: tuple[tuple[str, str, bool | None, str], ...]
    candidates: tuple[TwinCandidate, ...]
    version: tuple[Any, ...]
    runs: str = "axis"


def twin_studies(stages: Sequence[Any], experiments: Sequence[Any]) -> tuple[TwinStudy, ...]:
    """The studies tuned on a twin among a store's stage and experiment records.

    Every batch's decision and candidates, from the typed ``TwinDecision`` (read through its
    ``fields()``; what a record lacks comes from the batch's plan, else it is ``None``) and the
    batch's plan while it is still being measured.

    Parameters
    ----------
    stages, experiments
        The store's stage and experiment records (``CampaignStore.stages()``,
        ``.experiments()``, or a live look's).

    Returns
    -------
    tuple of TwinStudy
        Empty for a campaign no study of which was tuned on a twin.
    """
    from taguchi_tune.tuning.base import read_decision

    twin_stages = [s for s in stages if _is_single(s)]
    joint_stages = [s for s in stages if _is_joint(s)]
    if not twin_stages and not joint_stages:
        return ()
    by_stage: dict[int, list[Any]] = {}
    for e in experiments:
        by_stage.setdefault(e.stage_id, []).append(e)
    finished = [e for e in experiments if e.status in ("done", "tripped")]
    version = (len(experiments), len(finished),
               max((e.finished_at or "" for e in finished), default=""))
    studies: dict[str, list[Any]] = {}
    for s in twin_stages:
        plan = s.plan if isinstance(s.plan, Mapping) else {}
        studies.setdefault(str(plan.get("study_name") or s.study), []).append(s)
    out = []
    for study, members in studies.items():
        records = [e for s in members for e in by_stage.get(s.id, [])]
        axis = next((e.request.axes[0] for e in records if len(e.request.axes) == 1), "")
        batches, candidates = [], []
        for k, s in enumerate(members):
            plan = s.plan if isinstance(s.plan, Mapping) else {}
            try:
                record = read_decision(s.decision) if isinstance(s.decision, Mapping) else None
            except (KeyError, TypeError, ValueError):  # a record this version cannot type
                record = None
            fields: Mapping[str, Any] = {}
            if record is not None and hasattr(record, "fields"):
                fields = record.fields()
            elif isinstance(s.decision, Mapping):
                # Its raw fields; the store writes a tripped candidate's -inf S/N as null.
                raw = dict(s.decision)
                raw["measured_sn"] = {k: -math.inf if v is None else v
                                      for k, v in dict(raw.get("measured_sn") or {}).items()}
                fields = raw
            predicted, measured, half, line = _batch_line(s.name, plan, fields, record)
            batches.append(line)
            gains: dict[str, Mapping[str, float]] = {}
            pending: set[str] = set()
            for e in by_stage.get(s.id, []):
                gains.setdefault(_label_of(e.key), e.request.gains.get(axis, {}))
                if e.status not in OUTCOME_STATUSES:
                    pending.add(_label_of(e.key))
            for label in dict.fromkeys([*predicted, *gains]):
                candidates.append(TwinCandidate(
                    k + 1, s.name, label, dict(gains.get(label, {})),
                    _float(predicted.get(label)), half, _float(measured.get(label)),
                    label not in pending and label in gains))
        out.append(TwinStudy(study, axis, tuple(batches), tuple(candidates), version))
    joint: dict[str, list[Any]] = {}
    for s in joint_stages:
        plan = s.plan if isinstance(s.plan, Mapping) else {}
        joint.setdefault(str(plan.get("study_name") or s.study), []).append(s)
    for study, members in joint.items():
        axes = list(dict.fromkeys(a for s in members for a in s.plan["axes"]))
        for axis in axes:
            axis_batches, axis_candidates = _joint_axis(members, axis, by_stage)
            out.append(TwinStudy(f"{study} {axis}", axis, axis_batches, axis_candidates,
                                 version, runs="machine"))
    return tuple(out)


def _batch_line(name: str, plan: Mapping[str, Any], fields: Mapping[str, Any], record: Any
                ) -> tuple[dict[str, Any], dict[str, Any], float | None,
                           tuple[str, str, bool | None, str]]:
    """A twin batch's predicted and measured S/N per candidate, the interval's half-width,
    and its line (stage, decision, confirmed, fit): the decision's fields first, its plan
    where the record lacks them."""
    predicted = {**dict(plan.get("predicted_sn") or {}),
                 **dict(fields.get("predicted_sn") or {})}
    measured = dict(fields.get("measured_sn") or {})
    half = _float(fields.get("half_width_db", plan.get("half_width_db")))
    confirmed = fields.get("confirmed")
    return predicted, measured, half, (
        name, record.describe() if record is not None else "",
        bool(confirmed) if confirmed is not None else None,
        str(fields.get("fit") or plan.get("fit") or ""))


def _axis_record(stage: Any, axis: str) -> Any:
    """``axis``'s own record in a joint batch's ``AxesTwinDecision`` (``None``: none)."""
    from taguchi_tune.tuning.base import read_decision

    if not isinstance(stage.decision, Mapping):
        return None
    try:
        record = read_decision(stage.decision)
    except (KeyError, TypeError, ValueError):  # a record this version cannot type
        return None
    return getattr(record, "axes", {}).get(axis)


def _joint_axis(members: Sequence[Any], axis: str, by_stage: Mapping[int, Sequence[Any]]
                ) -> tuple[tuple[tuple[str, str, bool | None, str], ...],
                           tuple[TwinCandidate, ...]]:
    """One axis's batches and candidates in a Design-of-Experiment-II twin study: each joint
    batch's row ``r < rows`` carries the axis's own ``r``-th candidate (``labels[r]``); a
    held axis has a line saying why, once."""
    batches: list[tuple[str, str, bool | None, str]] = []
    candidates: list[TwinCandidate] = []
    held_said = False
    k = 0
    for s in members:
        part = s.plan["axes"].get(axis)
        if not isinstance(part, Mapping):
            continue
        if "held" in part:
            if not held_said:
                batches.append((s.name, f"{axis} held at its best measured gains: "
                                f"{part['held']}", None, ""))
                held_said = True
            continue
        own: Mapping[str, Any] = part["plan"] if isinstance(part.get("plan"), Mapping) else {}
        labels = [str(x) for x in part.get("labels") or []]
        rows = int(part.get("rows") or len(labels))
        record = _axis_record(s, axis)
        fields: Mapping[str, Any] = record.fields() if hasattr(record, "fields") else {}
        predicted, measured, half, line = _batch_line(s.name, own, fields, record)
        k += 1
        batches.append(line)
        gains: dict[str, Mapping[str, float]] = {}
        pending: set[str] = set()
        for e in by_stage.get(s.id, []):
            joint_label = _label_of(e.key)
            r = int(joint_label[1:]) - 1 if joint_label[1:].isdigit() else -1
            if not 0 <= r < min(rows, len(labels)):
                continue  # a row that repeats another of the axis's candidates
            gains.setdefault(labels[r], e.request.gains.get(axis, {}))
            if e.status not in OUTCOME_STATUSES:
                pending.add(labels[r])
        for label in dict.fromkeys([*predicted, *labels[:rows]]):
            candidates.append(TwinCandidate(
                k, s.name, label, dict(gains.get(label, {})), _float(predicted.get(label)),
                half, _float(measured.get(label)), label not in pending and label in gains))
    return tuple(batches), tuple(candidates)


def load_twin_views(store_path: str | os.PathLike[str]) -> tuple[TwinView, ...]:
    """Every study of a store tuned on a twin, with the twin fitted to its traces.

    Parameters
    ----------
    store_path
        The campaign store (read only).

    Returns
    -------
    tuple of TwinView
        Empty for any other campaign.
    """
    from taguchi_tune.campaign.store import CampaignStore

    with CampaignStore.open(store_path, readonly=True) as store:
        stages = store.stages()
        if not any(_is_twin(s) for s in stages):
            return ()
        return twin_views(store_path, stages, store.experiments(), store.campaign().config)


def twin_views(store_path: str | os.PathLike[str], stages: Sequence[Any],
               experiments: Sequence[Any], config: Mapping[str, Any] | None
               ) -> tuple[TwinView, ...]:
    """:func:`load_twin_views` from records already read (the report model's).

    Parameters
    ----------
    store_path
        The store, for the fit (which reads its traces).
    stages, experiments
        Its stage and experiment records.
    config
        Its campaign configuration (the twin options of ``[doe1.options]``).

    Returns
    -------
    tuple of TwinView
        Empty for any other campaign.
    """
    studies = twin_studies(stages, experiments)
    if not studies:
        return ()
    path = os.fspath(store_path)
    options = _fit_options(config or {})
    views = []
    for st in studies:
        if st.runs == "machine":
            # Eight axes, each refitted on every machine run, would make the report wait
            # minutes: the strategy's own fit lines stand in (see the module).
            fit: tuple[Any, ...] = (None, "", "", "", "", (), (), ())
        elif st.axis:
            fit = _fit(path, st.axis, st.version, options)
        else:
            fit = (None, "no single-axis experiment to fit", "", "", "", (), (), ())
        ok, reason, law, mode, unit, params, moves, overlays = fit
        views.append(TwinView(st.study, st.axis, st.batches, st.candidates, ok, reason, law,
                              mode, unit, params, moves, overlays, runs=st.runs))
    return tuple(views)


# ---------------------------------------------------------------------------- figures
def twin_sn_figure(candidates: Sequence[TwinCandidate], title: str) -> Figure:
    """Predicted against measured S/N of every candidate.

    The identity line dashed, each predicted value's interval as a bar, one colour per batch;
    a tripped candidate (``-inf``) is drawn at the bottom edge as a cross.

    Parameters
    ----------
    candidates
        The candidates (:class:`TwinCandidate`); those without a prediction are left out.
    title
        The figure's title.
    """
    from taguchi_tune.report.figures import _COLOURS, _figure, figure_style, text

    with figure_style():
        fig = _figure(7.5, 3.2, left=0.1, right=0.6, bottom=0.14, top=0.88)
        ax = fig.subplots()
        shown = [c for c in candidates if c.predicted_sn is not None
                 and math.isfinite(c.predicted_sn)]
        # Every point and the ends of every interval bar inside the chart.
        finite = [v for c in shown for v in (
            c.predicted_sn, c.measured_sn, (c.predicted_sn or 0.0) - (c.half_width_db or 0.0),
            (c.predicted_sn or 0.0) + (c.half_width_db or 0.0))
            if v is not None and math.isfinite(v)]
        lo, hi = (min(finite), max(finite)) if finite else (0.0, 1.0)
        pad = max((hi - lo) * 0.15, 0.5)
        lo, hi = lo - pad, hi + pad
        ax.plot([lo, hi], [lo, hi], color="0.6", linewidth=0.8, linestyle="--")
        for batch in sorted({c.batch for c in shown}):
            colour = _COLOURS[(batch - 1) % len(_COLOURS)]
            mine = [c for c in shown if c.batch == batch]
            ok = [c for c in mine if c.measured_sn is not None and math.isfinite(c.measured_sn)]
            trip = [c for c in mine if c.measured_sn is not None
                    and not math.isfinite(c.measured_sn)]
            if ok:
                ax.errorbar(np.array([c.predicted_sn for c in ok], float),
                            np.array([c.measured_sn for c in ok], float),
                            xerr=[c.half_width_db or 0.0 for c in ok], fmt="o", markersize=4,
                            color=colour, elinewidth=0.8, capsize=2, label=f"batch {batch}")
            if trip:
                ax.plot(np.array([c.predicted_sn for c in trip], float),
                        [lo + pad * 0.2] * len(trip), "x",
                        color=colour, markersize=6,
                        label=f"batch {batch}: tripped" if not ok else None)
        ax.set_xlim(lo, hi)
        ax.set_ylim(lo, hi)
        ax.set_xlabel("predicted S/N (dB)")
        ax.set_ylabel("measured S/N (dB)")
        ax.locator_params(nbins=5)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper left", bbox_to_anchor=(1.03, 1.0), frameon=False)
        fig.suptitle(text(title), x=0.05, ha="left")
    return fig


def twin_overlay_figure(overlays: Sequence[tuple[str, np.ndarray, np.ndarray, np.ndarray]],
                        unit: str, title: str) -> Any:
    """Measured (solid) against the twin's (dashed) following error on held-out moves.

    Parameters
    ----------
    overlays
        ``(label, t_s, measured error, twin error)`` per move
        (:func:`taguchi_tune.twin.figure.held_out_overlays`); one panel each.
    unit
        The position unit (the error axis's label).
    title
        The figure's title.

    Returns
    -------
    LinePlot
        The chart (:class:`~taguchi_tune.report.svgplot.LinePlot`).
    """
    from taguchi_tune.io.names import terminal_text
    from taguchi_tune.report.figures import _COLOURS, decimate
    from taguchi_tune.report.svgplot import Line, LinePlot, Panel

    panels = []
    for label, t, measured, model in overlays:
        panels.append(Panel([Line(*decimate(t, measured), _COLOURS[0], label="measured"),
                             Line(*decimate(t, model), _COLOURS[1], dashed=True, label="twin")],
                            title=terminal_text(label), xlabel="time (s)",
                            ylabel="following error" + (f" ({terminal_text(unit)})"
                                                        if unit else "")))
    height = 0.7 + 1.7 * len(panels)
    margins = {"left": 0.1, "right": 0.98, "bottom": 0.55 / height, "top": 1 - 0.6 / height,
               "wspace": 0.3, "hspace": 0.7}
    return LinePlot(7.5, height, [[p] for p in panels], margins, title=terminal_text(title),
                    legend=[("measured", _COLOURS[0], False, 1.0),
                            ("twin", _COLOURS[1], True, 1.0)], legend_cols=2)


# ----------------------------------------------------------------------------- blocks
def _within(c: TwinCandidate) -> str:
    if c.measured_sn is None:
        return "\u2014" if c.finished else "pending"
    if not math.isfinite(c.measured_sn):
        return "tripped"
    if c.predicted_sn is None or c.half_width_db is None:
        return "\u2014"
    return "yes" if abs(c.measured_sn - c.predicted_sn) <= c.half_width_db else "no"


def _sn(value: float | None) -> str | None:
    if value is not None and value == -math.inf:
        return "-inf (tripped)"
    return num(value)


def twin_blocks(views: Sequence[TwinView]) -> list[Block]:
    """The Twin section (empty when no study was tuned on a twin)."""
    from functools import partial

    if not views:
        return []
    out: list[Block] = [
        Heading(2, "Twin", "twin"),
        Paragraph("Studies tuned on a twin fitted to the campaign's own traces "
                  "(docs/twin.md): how well the twin fitted every trace of the study (the "
                  "NRMSE of the following error per move, on moves left out of the fit), its "
                  "following error against the measured one on held-out moves, and the S/N it "
                  "predicted for every candidate sent to the machine against the S/N measured "
                  "there.")]
    for v in views:
        name = f"twin-{anchor(v.study)}"
        out.append(Heading(3, f"{v.study}: twin", name))
        if v.runs == "machine":
            out.append(Paragraph(
                f"Design of Experiment II: the twin of {v.axis} as the assembled machine "
                "loads it, refitted by its strategy on every machine run before each joint "
                "batch (each batch's fit line below); taguchi-tune twin STORE --axis "
                f"{v.axis} --machine-runs fits it on every machine run and plots it "
                "(docs/twin.md §7)."))
        elif v.fit_ok is None:
            out.append(Notice("warning", f"{v.axis or v.study}: {v.fit_reason}."))
        else:
            line = (f"The twin of {v.axis} fitted to every trace of the study ({v.law} law, "
                    f"{v.mode} model) {'fits' if v.fit_ok else 'does not fit'}: "
                    f"{v.fit_reason}.")
            out.append(Paragraph(line) if v.fit_ok else Notice("warning", line))
            held = [m for m in v.moves if not m.in_fit]
            rows = tuple((cell(m.key), cell(", ".join(f"{k} {x:g}" for k, x in m.noise.items())
                                                   or "identification move"),
                          Cell("held out" if not m.in_fit else "fitted", not m.in_fit),
                          cell(num(100 * m.nrmse, 1))) for m in v.moves)
            out.append(Table(f"{v.study}: fit quality, NRMSE of the following error per move "
                             f"({len(held)} held out)",
                             ("move", "noise", "use", "NRMSE (%)"), rows, "twin-fit"))
            if v.parameters:
                out.append(Table(f"{v.study}: twin parameters",
                                 ("parameter", "value", "unit", "fitted"),
                                 tuple((cell(p), cell(f"{x:.6g}"), cell(u or "\u2014"),
                                        cell("yes" if f else "no"))
                                       for p, x, u, f in v.parameters), "twin-parameters"))
            if v.overlays:
                out.append(FigureBlock(f"{name}-overlays",
                                       f"{v.study}: measured (solid) against twin (dashed) "
                                       "following error on held-out moves",
                                       partial(twin_overlay_figure, v.overlays,
                                               v.position_unit,
                                               f"{v.study}: twin on held-out moves"),
                                       "twin-overlays"))
        out += candidate_blocks(v.study, v.batches, v.candidates, name)
    return out


def candidate_blocks(study: str, batches: Sequence[tuple[str, str, bool | None, str]],
                     candidates: Sequence[TwinCandidate], name: str) -> list[Block]:
    """The part of the Twin section that needs no fit.

    Predicted against measured S/N of every candidate (a table and a figure) and each batch's
    decision with the strategy's fit line; the live view shows it as batches land
    (docs/report.md, "Live view").

    Parameters
    ----------
    study
        The study's name (captions).
    batches, candidates
        As :class:`TwinStudy`'s.
    name
        The figure's file-safe name prefix.
    """
    from functools import partial

    out: list[Block] = []
    if candidates:
        rows = tuple((cell(c.batch), cell(c.label), cell(gains_text(c.gains)),
                      cell(num(c.predicted_sn)), cell(num(c.half_width_db)),
                      cell(_sn(c.measured_sn)), Cell(_within(c), _within(c) == "yes"))
                     for c in candidates)
        out.append(Table(f"{study}: predicted against measured S/N of every candidate "
                         "sent to the machine",
                         ("batch", "candidate", "gains", "predicted S/N (dB)",
                          "interval \u00b1 (dB)", "measured S/N (dB)", "within"),
                         rows, "twin-candidates"))
        out.append(FigureBlock(f"{name}-sn", f"{study}: predicted against measured S/N "
                               "(bars: the prediction's interval; crosses: a run tripped; "
                               "dashed: equal)",
                               partial(twin_sn_figure, tuple(candidates),
                                       f"{study}: predicted against measured S/N"),
                               "twin-sn"))
    decided = [b for b in batches if b[1] or b[3]]
    if decided:
        out.append(Table(f"{study}: batch decisions",
                         ("batch", "decision", "confirmed", "fit at the time"),
                         tuple((cell(stage), cell(line or "pending"),
                                cell("\u2014" if ok is None else ("yes" if ok else "no")),
                                cell(fit or "\u2014")) for stage, line, ok, fit in decided),
                         "twin-batches"))
    return out
