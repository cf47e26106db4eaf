"""Plain-text renderings of a campaign summary and status, for the terminal."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from taguchi_tune.campaign.settling import settling_line

__all__ = ["format_summary", "format_status"]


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
        lines.append(
            f"{axis:<{wa}} {_gains(r['initial_gains']):<{wg}} {_gains(r['final_gains']):<{wg}} "
            f"{r['sn_initial']:9.2f} {r['sn_final']:9.2f} {r['sn_increase_db']:8.2f} "
            f"{r['mean_reduction_pct']:9.1f}{ref_text}")
    average = (f"average S/N increase {doc['average_sn_increase_db']:.2f} dB"
               + (f" (paper {paper['sn_increase_db']} dB)" if paper else "")
               + f"; average mean reduction {doc['average_mean_reduction_pct']:.1f} %"
               + (f" (paper {paper['mean_reduction_pct']} %)" if paper else ""))
    lines += ["-" * len(head), average]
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
    if doc.get("settling"):
        lines.append("waits for rest before each move: " + settling_line(doc["settling"]))
    lines.append("")
    for s in doc.get("stages", []):
        line = f"[{s['status']:<7}] {s['name']}"
        if s.get("gain_db") is not None:
            line += f"   gain {s['gain_db']:+.2f} dB"
        lines.append(line)
        if s.get("windows"):
            items = list(s["windows"].items())
            windows = "; ".join(f"{k} {'/'.join(f'{v:g}' for v in lv)}" for k, lv in items[:8])
            more = len(s["windows"]) - 8
            tail = f" (+{more} more)" if more > 0 else ""
            lines.append(f"           windows: {windows}{tail}")
    if doc.get("complete"):
        lines += ["", format_summary(doc)]
    else:
        retry = " --retry-failed" if doc.get("status") == "failed" else ""
        lines += ["", f"stopped in: {doc.get('stopped_in')}",
                  f"best gains so far: {doc.get('best_gains_so_far')}",
                  f"next: {doc.get('next', '')}", f"  taguchi-tune resume {store}{retry}"]
    return "\n".join(lines)
