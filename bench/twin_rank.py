"""Does the twin rank gain sets as the machine does? (docs/twin.md §5)

On the simulator (M2, M5, M7, unit variation on, the packaged paper campaign's Design of
Experiment I cut to 2 stages, ``servo_traces = true``; or ``--sim-store``): the twin is fitted
on the baseline and stage 1 (its L9 rows and confirmation) only, then predicts stage 2's L9:
per row the S/N over the three feedrates, and per experiment the index y. Reported: the
Spearman rank correlation of predicted against measured S/N over the 9 rows and of y over the
27 experiments, the median of y twin/measured − 1, and the fit's held-out following-error
NRMSE (moves of the baseline and stage 1 it did not fit) and its NRMSE on all 27 stage-2
moves (never fitted), each with and without the position-periodic disturbance
(``harmonics`` 4 and 0).

Usage: ``python bench/twin_rank.py --json [--sim-store S]``
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))


def rank_axis(store: Path, axis: str, harmonics: int) -> dict[str, Any]:
    from scipy.stats import spearmanr

    from taguchi_tune.control.metrics import sn_smaller
    from taguchi_tune.twin.fit import _errors, _strokes, fit_traces, law_check, nrmse
    from taguchi_tune.twin.traces import read_traces

    traces = read_traces(store, axis)
    stage2 = [m for m in traces.moves if "/s2/" in m.key and "/confirm" not in m.key]
    before = [m for m in traces.moves if "/s2/" not in m.key]
    t0 = time.perf_counter()
    twin = fit_traces(replace(traces, moves=tuple(before)), harmonics=harmonics)
    fit_s = time.perf_counter() - t0
    rows: dict[str, list[Any]] = {}
    for m in stage2:
        rows.setdefault(m.key.rsplit("/", 1)[0], []).append(m)
    pred_sn, meas_sn, pred_y, meas_y = [], [], [], []
    from taguchi_tune.campaign.store import CampaignStore

    with CampaignStore.open(store, readonly=True) as s:
        y_of = {r.key: r.y for r in s.experiments()}
    for moves in rows.values():
        if any(m.status != "done" for m in moves):
            continue
        py = [twin.simulate(m.gains, m.noise).y for m in moves]
        my = [float(y_of[m.key]) for m in moves]
        pred_y += py
        meas_y += my
        pred_sn.append(sn_smaller(np.array(py)))
        meas_sn.append(sn_smaller(np.array(my)))
    done = [m for m in stage2 if m.status == "done"]
    # The law's integrator before each move carries over (not logged): as the fit estimates it.
    _, integ0 = law_check(replace(traces, moves=tuple(done)), twin.law, twin.align)
    errs = _errors(twin.law, traces, twin.model, done, _strokes(traces, done), twin.align,
                   twin.n_sub, integ0)
    unseen = [nrmse(e, m.command - m.feedback) for e, m in zip(errs, done, strict=True)]
    q = twin.quality
    return {"axis": axis, "harmonics": harmonics, "ok": q.ok, "mode": twin.model.mode,
            "period": twin.model.period, "ripple": dict(q.ripple), "fit_s": fit_s,
            "rows": len(pred_sn),
            "sn_spearman_stage2": float(spearmanr(pred_sn, meas_sn).statistic),
            "y_spearman_stage2": float(spearmanr(pred_y, meas_y).statistic),
            "y_twin_over_measured_minus_1_median": float(np.median(
                np.array(pred_y) / np.array(meas_y) - 1.0)),
            "sn_error_db_median": float(np.median(np.array(pred_sn) - np.array(meas_sn))),
            "nrmse_held_out_median": q.nrmse_median, "nrmse_held_out_max": q.nrmse_max,
            "nrmse_stage2_median": float(np.median(unseen)),
            "nrmse_stage2_max": float(np.max(unseen))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--sim-store", type=Path)
    parser.add_argument("--axes", nargs="+", default=["M2", "M5", "M7"])
    args = parser.parse_args()
    from twin_fit import simulator_store

    with tempfile.TemporaryDirectory() as tmp:
        store = args.sim_store or simulator_store(Path(tmp), 2)
        out = [rank_axis(store, a, h) for a in args.axes for h in (4, 0)]
    doc = {"axes": out, "cpu_count": os.cpu_count(), "load_average": os.getloadavg()}
    json.dump(doc, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
