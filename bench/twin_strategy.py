"""The twin strategy against Taguchi at 123 experiments and Nelder-Mead at 40 (docs/twin.md §6).

On the simulator's M2, M5 and M7 (unit variation on, the packaged paper campaign's Design of
Experiment I studies): per repetition, the twin strategy tunes the axis with at most 39
experiments (the baseline's 3 and ``--budget`` 36), the simulator playing the machine with
servo-period traces (what a real backend logs; the twin never reads the simulator's
parameters); Taguchi at the paper's 123 and Nelder-Mead at 39 run through the comparison
study's own task runner (:func:`taguchi_tune.study.runner.run_task`). Every final gain set is
re-evaluated on held-out seeds (:func:`taguchi_tune.study.runner.heldout_sn`, 5 x 3 feedrates).
Prints JSON: per plant and method the held-out S/N of every repetition, median and spread,
experiments spent, experiments tripped, and the twin's rounds and stop reasons.

``--plants machine``: Design of Experiment II on the connected machine in the paper's layout
(docs/twin.md §7), all eight axes from the Design of Experiment I gains, the twin at
``--doe2-budget`` (30) machine runs after the start against Taguchi's two fine-tuning stages
(60) and Nelder-Mead at the twin's budget.

``--moves '[{"kind": "step", "amplitude": 2000}]'``: the twin with identification moves run at
the baseline gains after the baseline (their experiments count in the budget).

Usage: ``python bench/twin_strategy.py --json [--reps N] [--plants M5 ... | machine]``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402


def _design(plant: str) -> str:
    return "paper" if plant == "machine" else "axis"


def run_twin(plant: str, rep: int, budget: int, heldout: int,
             options: dict[str, Any] | None = None,
             moves: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """One repetition of the twin strategy on ``plant`` through the comparison study's runner
    (the simulator with its servo-period log, as a twin campaign runs it); ``moves``: the
    identification moves run after the baseline (``[doe1.identification] moves``)."""
    from taguchi_tune.study.runner import Task, run_task

    t0 = time.perf_counter()
    table: dict[str, Any] = {"options": dict(options or {})}
    if moves:
        table["identification"] = {"moves": moves}
    r = run_task(Task(method="twin", plant=plant, strategy="twin",
                      options=table, budget=budget + 3, rep=rep,
                      heldout=heldout, design=_design(plant)))
    return {"plant": plant, "rep": rep, "method": "twin", "heldout_sn": r.heldout_sn,
            "heldout_tripped": r.heldout_tripped, "runs": r.experiments, "tripped": r.tripped,
            "stop": r.stop, "gains": r.gains, "wall_s": time.perf_counter() - t0}


def run_peer(plant: str, rep: int, strategy: str, budget: int, heldout: int) -> dict[str, Any]:
    """One repetition of a peer through the comparison study's runner."""
    from taguchi_tune.study.runner import Task, run_task

    t0 = time.perf_counter()
    r = run_task(Task(method=strategy, plant=plant, strategy=strategy, options={},
                      budget=budget, rep=rep, heldout=heldout, design=_design(plant)))
    return {"plant": plant, "rep": rep, "method": f"{strategy}@{budget}",
            "heldout_sn": r.heldout_sn, "heldout_tripped": r.heldout_tripped,
            "runs": r.experiments,
            "tripped": r.tripped, "stop": r.stop, "wall_s": time.perf_counter() - t0}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--reps", type=int, default=3)
    parser.add_argument("--first-rep", type=int, default=0, help="repetitions from this one")
    parser.add_argument("--budget", type=int, default=36, help="twin: experiments after the "
                        "baseline (36 + 3 = 39)")
    parser.add_argument("--plants", nargs="+", default=["M2", "M5", "M7"],
                        help="axes alone (DOE I), or machine (DOE II, the paper's layout)")
    parser.add_argument("--doe2-budget", type=int, default=30, help="twin on the machine: "
                        "machine runs after the start")
    parser.add_argument("--heldout", type=int, default=5)
    parser.add_argument("--no-peers", action="store_true")
    parser.add_argument("--harmonics", type=int, help="the twin's disturbance harmonics")
    parser.add_argument("--options", default="{}", help="the twin's options (JSON)")
    parser.add_argument("--moves", default="[]", help="identification moves after the "
                        "baseline (JSON list of [doe1.identification] moves tables)")
    args = parser.parse_args()
    rows = []
    for plant in args.plants:
        for rep in range(args.first_rep, args.first_rep + args.reps):
            opts = json.loads(args.options)
            if args.harmonics is not None:
                opts["harmonics"] = args.harmonics
            budget = args.doe2_budget if plant == "machine" else args.budget
            rows.append(run_twin(plant, rep, budget, args.heldout, opts,
                                 json.loads(args.moves)))
            print(json.dumps({k: rows[-1][k] for k in ("plant", "rep", "heldout_sn", "runs",
                                                        "tripped", "stop", "wall_s")}),
                  file=sys.stderr, flush=True)
            if not args.no_peers:
                # Taguchi at the paper's budget: 4 stages of DOE I (123), DOE II's 2 (63).
                paper = 63 if plant == "machine" else 123
                rows.append(run_peer(plant, rep, "taguchi", paper, args.heldout))
                rows.append(run_peer(plant, rep, "nelder-mead", budget + 3, args.heldout))
                print(json.dumps([{k: r[k] for k in ("method", "heldout_sn", "runs")}
                                  for r in rows[-2:]]), file=sys.stderr, flush=True)
    summary: dict[str, Any] = {}
    for plant in args.plants:
        for method in sorted({r["method"] for r in rows}):
            sel = [r for r in rows if r["plant"] == plant and r["method"] == method]
            sn = np.array([r["heldout_sn"] for r in sel])
            summary[f"{plant} {method}"] = {
                "reps": len(sel), "heldout_sn_median": float(np.median(sn)),
                "heldout_sn_min": float(sn.min()), "heldout_sn_max": float(sn.max()),
                "runs_median": float(np.median([r["runs"] for r in sel])),
                "tripped_total": int(sum(r["tripped"] for r in sel))}
    doc = {"summary": summary, "rows": rows, "cpu_count": os.cpu_count(),
           "load_average": os.getloadavg()}
    json.dump(doc, sys.stdout, indent=2, default=str)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
