"""The twin strategy on an external program, against the Taguchi strategy and the peers.

The plant is ``examples/pid_rig/rig.py`` (LinuxCNC's pid on a velocity-mode drive with droop,
stiction and a 1 um encoder, run as a subprocess per experiment), its campaign as shipped
(``examples/pid_rig/campaign.toml``: three feedrates, five pid parameters), with only
``[doe1]``'s strategy and budget changed. The rig is deterministic: the S/N a strategy ends
with is the one measured at its final gains, so repetitions differ by the strategy's own seed
(the campaign's ``seed``); Taguchi's rule has none and runs once.

    python bench/twin_external.py [--seeds 5] [--budget 120] [--twin-budget 36]
        [--twin-options JSON] [--methods ...]

prints JSON: per method, every run's final S/N, experiments and trips, and the median, IQR
and min-max over the seeds (docs/results.md, "The twin on an external program").
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

import taguchi_tune as tt

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "pid_rig"


def _campaign(folder: Path, seed: int, doe1: dict[str, Any]) -> dict[str, Any]:
    config = tomllib.loads((folder / "campaign.toml").read_text())
    config["seed"] = seed
    noise = config["doe1"]["noise"]
    config["doe1"] = {"noise": noise, **doe1}
    # The program path is relative to the campaign file's folder.
    config["backend"]["cwd"] = str(folder)
    return config


def _run(folder: Path, name: str, seed: int, doe1: dict[str, Any]) -> dict[str, Any]:
    store = folder / f"{name}-{seed}.sqlite"
    t0 = time.perf_counter()
    result = tt.tune(_campaign(folder, seed, doe1), store=store)
    wall = time.perf_counter() - t0
    x = result.axes["X"]
    from taguchi_tune.campaign.store import CampaignStore

    with CampaignStore.open(store, readonly=True) as s:
        records = s.experiments()
    return {"seed": seed, "sn_final": x.sn_final, "sn_initial": x.sn_initial,
            "final_gains": dict(x.final_gains), "experiments": len(records),
            "tripped": sum(r.status == "tripped" for r in records), "wall_s": round(wall, 1)}


def _stats(runs: list[dict[str, Any]]) -> dict[str, Any]:
    sn = np.array([r["sn_final"] for r in runs])
    exp = np.array([r["experiments"] for r in runs])
    return {"median_sn": float(np.median(sn)),
            "iqr_sn": [float(np.percentile(sn, 25)), float(np.percentile(sn, 75))],
            "min_max_sn": [float(sn.min()), float(sn.max())],
            "median_experiments": float(np.median(exp)),
            "tripped": int(sum(r["tripped"] for r in runs)),
            "experiments": int(exp.sum())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--budget", type=int, default=120,
                    help="the peers' budget after the 3 baseline experiments (default 120)")
    ap.add_argument("--twin-budget", type=int, default=36)
    ap.add_argument("--twin-options", default="{}",
                    help="the twin's other options (JSON, e.g. '{\"explore\": 0.5}')")
    ap.add_argument("--methods", nargs="+", default=["twin", "taguchi", "nelder-mead", "optuna"],
                    help="which methods to run (default: all four)")
    args = ap.parse_args(argv)
    methods: dict[str, dict[str, Any]] = {
        "twin": {"strategy": "twin",
                 "options": {"budget": args.twin_budget, **json.loads(args.twin_options)}},
        "taguchi": {"max_stages": 4, "min_gain_db": 0.5},
        "nelder-mead": {"strategy": "nelder-mead", "options": {"budget": args.budget}},
        "optuna": {"strategy": "optuna", "options": {"budget": args.budget}},
    }
    out: dict[str, Any] = {"plant": "examples/pid_rig (external program)",
                           "seeds": list(range(1, args.seeds + 1)), "methods": {}}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "pid_rig"
        shutil.copytree(EXAMPLE, folder)
        for name, doe1 in methods.items():
            if name not in args.methods:
                continue
            seeds = [1] if name == "taguchi" else out["seeds"]
            runs = []
            for seed in seeds:
                runs.append(_run(folder, name, seed, doe1))
                print(f"{name} seed {seed}: {runs[-1]['sn_final']:.2f} dB in "
                      f"{runs[-1]['experiments']} experiments", file=sys.stderr, flush=True)
            out["methods"][name] = {"doe1": doe1, "runs": runs, **_stats(runs)}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
