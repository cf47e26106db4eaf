"""Run a LinuxCNC campaign several times per method and re-measure each run's final gains.

On a HAL the S/N a campaign reports for its final gains is the best *measured* one: the
largest of noisy measurements, so biased upward, and it moves from run to run (a dead band
holds the axis anywhere inside it between moves, so a move depends on what ran before it;
docs/results.md, "Exploration"). A comparison of methods on a HAL therefore re-measures each
run's final gains, on the same HAL, after every run has ended: ``--repeats`` held-out repeats
of every noise level of Design of Experiment I
(:func:`taguchi_tune.study.runner.heldout_sn`, the comparison study's re-evaluation), the runs
of the methods re-measured in turn (run 1 of every method, then run 2, ...) so that a drift
of the HAL over the session does not favour one method.

Each method replaces the campaign's ``[doe1]`` table (its noise levels kept) with its own
JSON; Design of Experiment II is switched off (it is not what is compared). Run ``i`` uses
the campaign's ``seed + i`` (the strategies' own random draws). One HAL runs at a time.
The re-measuring HAL session keeps its files in ``..compare.sqlite.state/`` beside the
campaign (the comparison study's backend, :func:`taguchi_tune.study.runner.task_backend`).

    python bench/linuxcnc_repeat.py [--campaign examples/linuxcnc/machine-campaign.toml]
        [--runs 3] [--repeats 3] [--method NAME=JSON ...]

e.g. ``--method 'twin={"strategy": "twin"}'`` ``--method 'nm={"strategy": "nelder-mead",
"options": {"budget": 120}}'`` ``--method 'taguchi={"max_stages": 4}'`` (default: the twin as
shipped). Prints JSON: per method and run, each axis's reported and re-measured S/N,
experiments, trips and final gains; per method and axis the medians and ranges.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

import taguchi_tune as tt
from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.errors import InputError, TaguchiTuneError
from taguchi_tune.study.runner import _study, heldout_sn, task_campaign

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "linuxcnc" / "machine-campaign.toml"


def _config(path: Path, seed: int, doe1: dict[str, Any]) -> dict[str, Any]:
    config = tomllib.loads(path.read_text())
    config["seed"] = int(config.get("seed", 0)) + seed
    config["doe1"] = {"noise": config["doe1"]["noise"], **doe1}
    config["doe2"] = {**config.get("doe2", {}), "enabled": False}
    backend = config.get("backend", {})
    if backend.get("kind") != "linuxcnc":
        raise InputError(f"[backend] kind is {backend.get('kind')!r}, not 'linuxcnc'")
    # A campaign given as a table reads its relative paths from the store's folder: the HAL
    # files are the campaign file's.
    backend["hal_files"] = [str((path.parent / f).resolve())
                            for f in backend.get("hal_files", [])]
    return config


def _run(path: Path, folder: Path, name: str, run: int, doe1: dict[str, Any]) -> dict[str, Any]:
    store = folder / f"{name}-{run}.sqlite"
    t0 = time.perf_counter()
    result = tt.tune(_config(path, run, doe1), store=store)
    wall = time.perf_counter() - t0
    with CampaignStore.open(store, readonly=True) as s:
        records = s.experiments()
    axes = {}
    for ax, res in result.axes.items():
        mine = [r for r in records if r.key.startswith(f"doe1/{ax}/")]
        axes[ax] = {"reported_sn": res.sn_final, "final_gains": dict(res.final_gains),
                    "experiments": len(mine),
                    "tripped": sum(r.status == "tripped" for r in mine)}
    return {"run": run, "axes": axes, "wall_s": round(wall, 1)}


def _remeasure(path: Path, runs: dict[str, list[dict[str, Any]]], repeats: int) -> None:
    config = task_campaign(str(path))
    for i in range(max(len(r) for r in runs.values())):
        for name, method_runs in runs.items():
            if i >= len(method_runs):
                continue
            for ax, row in method_runs[i]["axes"].items():
                spec = _study(config, ax)[0]
                sn, bad = heldout_sn(spec, {ax: row["final_gains"]}, repeats, campaign=str(path))
                row["remeasured_sn"], row["remeasured_tripped"] = sn, bad
                print(f"{name} run {i}: {ax} reported {row['reported_sn']:.2f}, re-measured "
                      f"{sn:.2f} dB ({row['experiments']} experiments)", file=sys.stderr,
                      flush=True)


def _summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    out = {}
    for ax in runs[0]["axes"]:
        rows = [r["axes"][ax] for r in runs]
        sn = np.array([r["remeasured_sn"] for r in rows])
        out[ax] = {"remeasured_median": float(np.median(sn)),
                   "remeasured_min_max": [float(sn.min()), float(sn.max())],
                   "reported_median": float(np.median([r["reported_sn"] for r in rows])),
                   "experiments_median": float(np.median([r["experiments"] for r in rows])),
                   "tripped": int(sum(r["tripped"] for r in rows))}
    return out


def _method(text: str) -> tuple[str, dict[str, Any]]:
    name, sep, spec = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=JSON")
    try:
        doe1 = json.loads(spec)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"{name}: {exc}") from None
    if not isinstance(doe1, dict):
        raise argparse.ArgumentTypeError(f"{name}: the JSON must be a table of [doe1] keys")
    return name, doe1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", type=Path, default=EXAMPLE)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--repeats", type=int, default=3,
                    help="held-out repeats of every noise level per re-measurement")
    ap.add_argument("--method", action="append", type=_method, default=None,
                    help="NAME=JSON: the [doe1] table of one method (repeatable)")
    args = ap.parse_args(argv)
    methods = dict(args.method or [("twin", {"strategy": "twin"})])
    path = args.campaign.resolve()
    if not path.is_file():
        ap.error(f"campaign file {args.campaign} not found")
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in methods}
    try:
        with tempfile.TemporaryDirectory() as tmp:
            # Methods alternate run by run, as the re-measurement does.
            for i in range(args.runs):
                for name, doe1 in methods.items():
                    runs[name].append(_run(path, Path(tmp), name, i, doe1))
                    print(f"{name} run {i}: {runs[name][-1]['wall_s']} s", file=sys.stderr,
                          flush=True)
        _remeasure(path, runs, args.repeats)
    except (TaguchiTuneError, tomllib.TOMLDecodeError) as exc:  # a bad campaign or method,
        # a failed measurement
        print(f"linuxcnc_repeat: {args.campaign}: {exc}", file=sys.stderr)
        return 2
    out = {"campaign": str(args.campaign), "runs": args.runs, "repeats": args.repeats,
           "methods": {name: {"doe1": methods[name], "runs": runs[name],
                              "summary": _summary(runs[name])} for name in methods}}
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
