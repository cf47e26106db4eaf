"""Calibrate the built-in plant to the paper's Table 3 (Lee & Kim 2000, §4): a repeatable fit.

The stage-1 L9 of Design of Experiment I on M5 (Tables 2 and 3: KP 40/70/100, KI 1/3/5,
KL 500/1000/1500, KF 100/200/300, feedrates 1350/4000/6800 pulse/50 ms) is simulated on the
CSMG-04 class, with the physical parameters at their catalogue values and, for the fit, with
the fitted ones (the rolling-element friction fluctuation ``ball_amp`` and its periods per
revolution ``ball_per_rev``, docs/plant-model.md §3) on a grid inside their documented ranges.
Every other parameter stays at its datasheet-derived value.

Prints one JSON document: the residuals of the catalogue model (27 cell ratios sim/paper,
the nine S/N differences, the preferred levels and the KP/KF rank) and the grid's best point.
``--quick`` only evaluates the catalogue model.

Usage: ``python bench/fit_plant.py --json [--quick]``
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time

import numpy as np

from taguchi_tune.plant import AxisRequest, Gains, simulate

#: The paper's Table 3: y at f_L, f_M, f_H per L9 run, and Table 2's levels.
PAPER_Y = np.array([
    (0.052, 0.063, 0.078), (0.049, 0.057, 0.070), (0.043, 0.052, 0.065),
    (0.038, 0.030, 0.038), (0.057, 0.036, 0.046), (0.041, 0.033, 0.041),
    (0.041, 0.024, 0.029), (0.037, 0.022, 0.026), (0.049, 0.026, 0.033),
])
L9 = ((1, 1, 1, 1), (1, 2, 2, 2), (1, 3, 3, 3), (2, 1, 2, 3), (2, 2, 3, 1), (2, 3, 1, 2),
      (3, 1, 3, 2), (3, 2, 1, 3), (3, 3, 2, 1))
LEVELS = ((40, 70, 100), (1, 3, 5), (500, 1000, 1500), (100, 200, 300))
FEEDRATES = (1350.0, 4000.0, 6800.0)
FACTORS = ("KP", "KI", "KL", "KF")

#: Grid of the fitted parameters, inside docs/plant-model.md §3's ranges.
GRID = {"ball_amp": (0.8, 1.0, 1.1, 1.2, 1.3, 1.4, 1.5), "ball_per_rev": (3.0, 4.0, 5.0)}


def sn(y: np.ndarray) -> np.ndarray:
    """The paper's smaller-the-better S/N per row, dB."""
    return -10.0 * np.log10(np.mean(np.square(y), axis=-1))


def table3(overrides: dict[str, float] | None = None) -> np.ndarray:
    """Simulated Table 3 (9 x 3 y values) on M5's class with ``overrides``."""
    reqs = []
    for row in L9:
        gains = Gains(*(float(LEVELS[f][lv - 1]) for f, lv in enumerate(row)))
        reqs += [AxisRequest(motor="CSMG-04", gains=gains, feedrate=fr, axis="M5",
                             overrides=overrides) for fr in FEEDRATES]
    return np.array([r.y for r in simulate(reqs)]).reshape(9, 3)


def residuals(y: np.ndarray) -> dict[str, object]:
    """Cell ratios, S/N differences, preferred levels and ranking against the paper."""
    ratio = y / PAPER_Y
    s_sim, s_pap = sn(y), sn(PAPER_Y)

    def response(s: np.ndarray) -> dict[str, list[float]]:
        return {name: [float(np.mean([s[i] for i, row in enumerate(L9) if row[f] == lv]))
                       for lv in (1, 2, 3)] for f, name in enumerate(FACTORS)}

    r_sim, r_pap = response(s_sim), response(s_pap)

    def rank(r: dict[str, list[float]]) -> list[str]:
        return sorted(FACTORS, key=lambda n: -(max(r[n]) - min(r[n])))

    return {
        "cell_ratio": np.round(ratio, 3).tolist(),
        "worst_cell_deviation": float(np.max(np.abs(ratio - 1.0))),
        "sn_sim_db": np.round(s_sim, 2).tolist(),
        "sn_paper_db": np.round(s_pap, 2).tolist(),
        "sn_diff_db": np.round(s_sim - s_pap, 2).tolist(),
        "worst_sn_diff_db": float(np.max(np.abs(s_sim - s_pap))),
        "preferred_sim": {n: int(np.argmax(r_sim[n])) + 1 for n in FACTORS},
        "preferred_paper": {n: int(np.argmax(r_pap[n])) + 1 for n in FACTORS},
        "rank_sim": rank(r_sim), "rank_paper": rank(r_pap),
        "best_run_sim": int(np.argmax(s_sim)) + 1, "best_run_paper": int(np.argmax(s_pap)) + 1,
        "f_L_above_f_M_high_kp_rows": [bool(y[i, 0] > y[i, 1]) for i in (6, 7, 8)],
    }


def _cost(res: dict[str, object]) -> float:
    # Relative cell error in log space plus the S/N error: both of the targets.
    ratio = np.asarray(res["cell_ratio"])
    return float(np.sqrt(np.mean(np.log(ratio) ** 2)) * 10.0
                 + np.sqrt(np.mean(np.square(res["sn_diff_db"]))))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print JSON (the default output)")
    ap.add_argument("--quick", action="store_true", help="catalogue model only, no grid")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    out: dict[str, object] = {"catalogue": residuals(table3())}
    if not args.quick:
        best: tuple[float, dict[str, float]] = (math.inf, {})
        grid = []
        for values in itertools.product(*GRID.values()):
            ov = dict(zip(GRID, values, strict=True))
            res = residuals(table3(ov))
            cost = _cost(res)
            grid.append({**ov, "cost": round(cost, 4),
                         "worst_cell_deviation": round(float(res["worst_cell_deviation"]), 3),
                         "worst_sn_diff_db": round(float(res["worst_sn_diff_db"]), 2)})
            if cost < best[0]:
                best = (cost, ov)
        out["grid"] = grid
        out["best"] = {"overrides": best[1], "cost": round(best[0], 4)}
    out["elapsed_s"] = round(time.perf_counter() - t0, 2)
    json.dump(out, sys.stdout, indent=1)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
