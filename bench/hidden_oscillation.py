"""Which of the best final gain sets of the comparison studies hold the axis in a limit cycle.

The paper's index y (docs/design.md §3.3) reads the position once per 50 ms log period, and
its velocity term is the difference of consecutive logged positions: an oscillation at the
log's rate (20 Hz) or a multiple of it is sampled at the same phase every time, so y hardly
sees it. A gain set that drives the axis into such a limit cycle can score a high S/N. This
script re-runs the best distinct final gain sets that the studies of ``docs/figures`` found
for a plant and prints, per gain set, what the index does not show:

- from the held-out runs themselves (:func:`taguchi_tune.study.runner.heldout_sn`'s runs:
  the plant's own unit, 3 repeats of every feedrate): the S/N, and per feedrate the RMS and
  maximum following error and the overshoot at the top of the stroke;
- from the plant's nominal unit at the lowest feedrate (:func:`taguchi_tune.plant.simulate`,
  whose traces are at every control period): the dominant frequency of the following error
  while moving, and its peak-to-peak at rest after the stroke: from 100 ms after the command's
  last step to the end (the stop's own transient excluded; an axis that holds still stays
  within a few counts there, one in a limit cycle does not);
- the product's own rest check on the held-out runs (:mod:`taguchi_tune.control.rest`, what
  every backend with servo-period traces reports): per feedrate the largest ``rest_swing``
  and how many runs are ``not_at_rest``, and ``heldout_not_at_rest`` over all of them (what
  the comparison study leaves out of the best-known).

    python bench/hidden_oscillation.py [--plant M2] [--top 12]

prints JSON (docs/results.md, "M2's best-known is a limit cycle").
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from taguchi_tune.control.gains import Gains
from taguchi_tune.plant import DEFAULT_AXIS, AxisRequest, simulate
from taguchi_tune.study.runner import (
    _heldout_records,
    _study,
    heldout_not_at_rest,
    heldout_sn,
    task_campaign,
)

FIGURES = Path(__file__).resolve().parents[1] / "docs" / "figures"


def _finals(plant: str) -> list[dict[str, Any]]:
    """Every held-out final of ``plant`` in the figures' comparison studies, best first, one
    per distinct gain set."""
    rows = []
    for path in sorted(FIGURES.glob("*.json")):
        data = json.loads(path.read_text())
        for r in data.get("results", []) if isinstance(data, dict) else []:
            task = r.get("task", {})
            if task.get("plant") == plant and r.get("gains") and r.get("heldout_sn"):
                rows.append({"gains": r["gains"][plant], "heldout_sn": r["heldout_sn"],
                             "method": task.get("method"), "budget": task.get("budget"),
                             "figure": path.name})
    rows.sort(key=lambda r: -r["heldout_sn"])
    seen, out = set(), []
    for r in rows:
        key = tuple(sorted(r["gains"].items()))
        if key not in seen:
            seen.add(key)
            out.append(r)
    return out


def _nominal(plant: str, gains: dict[str, float], feedrate: float) -> dict[str, float]:
    g = Gains(gains["KP"], gains["KI"], gains["KL"], gains["KF"])
    motor = {axis: m for m, axis in DEFAULT_AXIS.items()}[plant]
    run = simulate([AxisRequest(motor=motor, gains=g, feedrate=feedrate,
                                axis=plant, seed=1)])[0]
    fe = run.following_error
    moving = fe[400:-400] - np.mean(fe[400:-400])
    spectrum = np.abs(np.fft.rfft(moving * np.hanning(moving.size)))
    freq = np.fft.rfftfreq(moving.size, run.request.ts_s)
    k = int(np.argmax(spectrum[5:])) + 5  # above the stroke's own period
    stopped = int(np.flatnonzero(np.diff(run.command))[-1]) + 1
    rest = fe[stopped + round(0.1 / run.request.ts_s):]
    return {"dominant_hz": float(freq[k]),
            "rest_p2p_counts": float(np.ptp(rest)) if rest.size else float("nan"),
            "rest_s": rest.size * run.request.ts_s,
            "rms_following_error": float(run.rms_following_error)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plant", default="M2")
    ap.add_argument("--top", type=int, default=12)
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args(argv)
    spec = _study(task_campaign(""), args.plant)[0]
    out = []
    for row in _finals(args.plant)[: args.top]:
        gains = {args.plant: row["gains"]}
        sn, _ = heldout_sn(spec, gains, args.seeds)
        per: dict[str, dict[str, float]] = {}
        for r in _heldout_records("", spec, gains, args.seeds):
            level = per.setdefault(f"{r.request.noise[spec.noise_name]:g}",
                                   {"rms": 0.0, "max": 0.0, "overshoot": 0.0, "n": 0,
                                    "rest_swing": 0.0, "not_at_rest": 0})
            level["rms"] += r.metrics["rms_following_error"]
            level["max"] = max(level["max"], r.metrics["max_following_error"])
            level["overshoot"] = max(level["overshoot"], r.metrics["overshoot"])
            # The product's rest check (taguchi_tune.control.rest), as every backend reports it.
            level["rest_swing"] = max(level["rest_swing"], r.metrics.get("rest_swing") or 0.0)
            level["not_at_rest"] += bool(r.metrics.get("not_at_rest"))
            level["n"] += 1
        held = {k: {"rms_following_error": v["rms"] / v["n"], "max_following_error": v["max"],
                    "overshoot": v["overshoot"], "rest_swing": v["rest_swing"],
                    "not_at_rest": f"{v['not_at_rest']:g} of {v['n']:g}"}
                for k, v in per.items()}
        lowest = min(float(k) for k in per)
        out.append({**row, "heldout_sn_here": sn, "heldout": held,
                    "heldout_not_at_rest": heldout_not_at_rest(spec, gains, args.seeds),
                    "nominal_lowest_feedrate": _nominal(args.plant, row["gains"], lowest)})
    print(json.dumps({"plant": args.plant, "seeds": args.seeds, "gain_sets": out}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
