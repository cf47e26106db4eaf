"""Plain-text renderings of a campaign summary and status, for the terminal."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from taguchi_tune.campaign.rest import rest_note
from taguchi_tune.campaign.settling import settling_line
from taguchi_tune.campaign.trips import Trip, describe_trips

__all__ = ["format_summary", "format_status"]


def _num(value: Any, width: int, digits: int = 2, mark: str = "") -> str:
    """A right-aligned number; ``-`` for a value a store from an older release left empty."""
    ok = isinstance(value, int | float) and math.isfinite(value)
    return f"{(f'{value:.{digits}f}' if ok else '-') + mark:>{width}}"


def _trip_notes(rows: Mapping[str, Mapping[str, Any]], units: Mapping[str, str]) -> list[str]:
    """``* X initial gains: S/N penalised, 1 of 3 tripped: feedrate 4000 (...)``."""
    out = []
    for axis, r in rows.items():
        for label in ("initial", "final"):
            trips = [Trip.from_dict(t) for t in r.get(f"{label}_trips") or []]
            if trips:
                levels: list[float] = next(iter((r.get("noise") or {}).values()), [])
                total = max(len(trips), len(levels))
                out.append(f"* {axis} {label} gains: S/N and mean penalised (trip penalty, "
                           f"docs/campaigns.md), {describe_trips(trips, total, units)}")
    return out


def _gains(g: Mapping[str, float] | None) -> str:
    if not g:
        return "-"
    return " ".join(f"{k}={v:g}" for k, v in g.items())


def format_summary(doc: Mapping[str, Any]) -> str:
    """The per-axis table (the paper's Fig. 14), with published values where the campaign asks.
    """
    lines = [f"Campaign: {doc.get('campaign', '')}   (final gains from {doc.get('final_from')})",
             ""]
    paper = doc.get("reference") or {}
    fig14 = paper.get("axes", {})
    rows = doc["axes"]
    wa = max([4, *(len(a) for a in rows)])
    wg = max([13, *(len(_gains(r[k])) for r in rows.values()
                    for k in ("initial_gains", "final_gains"))])
    head = (f"{'axis':<{wa}} {'initial gains':<{wg}} {'final gains':<{wg}} {'S/N init':>9} "
            f"{'S/N final':>9} {'dS/N dB':>8} {'mean -%':>9}"
            + (f" {'paper dB':>8} {'paper %':>8}" if paper else ""))
    lines += [head, "-" * len(head)]
    for axis, r in rows.items():
        ref = fig14.get(axis)
        ref_text = (f" {ref['sn_increase_db']:8.1f} {ref['mean_reduction_pct']:8.1f}"
                    if ref else "")
        m0 = "*" if r.get("initial_penalised") else ""
        m1 = "*" if r.get("final_penalised") else ""
        lines.append(
            f"{axis:<{wa}} {_gains(r['initial_gains']):<{wg}} {_gains(r['final_gains']):<{wg}} "
            f"{_num(r.get('sn_initial'), 9, mark=m0)} {_num(r.get('sn_final'), 9, mark=m1)} "
            f"{_num(r.get('sn_increase_db'), 8)} "
            f"{_num(r.get('mean_reduction_pct'), 9, 1)}{ref_text}")
    if doc.get("average_sn_increase_db") is None and not rows:
        # a store of a campaign that planned nothing
        average = "no axis was tuned: the campaign planned no experiment"
    else:
        average = (f"average S/N increase {_num(doc.get('average_sn_increase_db'), 0)} dB"
                   + (f" (paper {paper['sn_increase_db']} dB)" if paper else "")
                   + "; average mean reduction "
                   + f"{_num(doc.get('average_mean_reduction_pct'), 0, 1)} %"
                   + (f" (paper {paper['mean_reduction_pct']} %)" if paper else ""))
    lines += ["-" * len(head), average]
    lines += _trip_notes(rows, doc.get("units") or {})
    unit = str((doc.get("units") or {}).get("position", ""))
    lines += [f"! {note}" for axis, r in rows.items() for label in ("initial", "final")
              if (note := rest_note(axis, label, r.get(f"{label}_rest"), unit))]
    modes = doc.get("doe2", {}).get("modes", {})
    if len(modes) > 1:
        lines.append("")
        lines.append("Design of Experiment II modes:")
        for mode, m in modes.items():
            lines.append(f"  {mode:<6} {m['average_sn_increase_db']:6.2f} dB  "
                         f"{m['average_mean_reduction_pct']:5.1f} %  {m['machine_runs']} machine "
                         f"runs in {m['stages']} stage(s)")
        lines.append(f"  better: {doc['doe2']['best_mode']}")
    lines.append("")
    lines.append(f"{doc['machine_runs']} runs ({doc['experiments']} axis-experiments) in "
                 f"{doc['elapsed_s']:.1f} s")
    return "\n".join(lines)


def format_status(doc: Mapping[str, Any], store: str = "STORE") -> str:
    """Stages with their windows and gains, the counts, and what ``resume`` would do."""
    state = doc.get("status") or ("complete" if doc.get("complete") else "unfinished")
    lines = [f"Campaign: {doc.get('campaign', '')}   {state}"]
    if doc.get("failure"):
        lines.append(f"failed: {doc['failure']}")
    counts = doc.get("counts", {})
    lines.append("experiments: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    eta = doc.get("eta") or {}
    if eta.get("budget"):
        line = f"progress: {eta['finished']} of at most {eta['budget']} experiments"
        if not doc.get("complete") and eta.get("remaining_s") is not None:
            from taguchi_tune.report._format import duration

            line += (f"; at most {duration(eta['remaining_s'])} left (motion "
                     f"{eta['motion_s_per_experiment']:.2f} s + overhead "
                     f"{eta['overhead_s_per_experiment']:.2f} s per experiment)")
        lines.append(line)
    if doc.get("settling"):
        lines.append("waits for rest before each move: " + settling_line(doc["settling"]))
    lines.append("")
    for s in doc.get("stages", []):
        line = f"[{s['status']:<7}] {s['name']}"
        if isinstance(s.get("gain_db"), int | float):
            line += f"   gain {s['gain_db']:+.2f} dB"
        lines.append(line)
        if s.get("decision_as_stored"):  # a record this release cannot type: say so
            lines.append(f"           {s['decision']}")
        if s.get("tripped"):
            lines.append(f"           {s['tripped']}")
        if s.get("windows"):
            items = list(s["windows"].items())
            windows = "; ".join(f"{k} {'/'.join(f'{v:g}' for v in lv)}" for k, lv in items[:8])
            more = len(s["windows"]) - 8
            tail = f" (+{more} more)" if more > 0 else ""
            lines.append(f"           windows: {windows}{tail}")
    if doc.get("complete"):
        lines += ["", format_summary(doc)]
    else:
        failed = doc.get("status") == "failed"
        retry = " --retry-failed" if failed else ""
        best = doc.get("best_gains_so_far") or {}
        best_text = "; ".join(f"{a} {_gains(g)}" for a, g in best.items()) or \
            "none yet (no gains were planned)"
        lines += ["", f"stopped in: {doc.get('stopped_in')}",
                  f"best gains so far: {best_text}",
                  f"next: {doc.get('next', '')}"]
        if not failed or counts.get("failed"):
            lines.append(f"  taguchi-tune resume {store}{retry}")
    return "\n".join(lines)
