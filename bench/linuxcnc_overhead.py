"""Overhead of the LinuxCNC backend: what an experiment costs beyond its motion time.

Runs one Design of Experiment I stage -- the 9 rows of L9(3^4) over Pgain, Igain, FF1, FF2 at
3 feedrates, 27 experiments -- in own mode on the simulated axis of examples/linuxcnc/axis.hal,
on a real HAL (LinuxCNC's ``linuxcnc-uspace`` must be installed). Prints one JSON document with
``--json``: the HAL start and close times, per experiment the wall time (as the caller sees it,
from asking for the result to getting it: gains set and read back, settle, stream, log, metrics)
minus the motion time, and the whole stage against the sum of its motion times. Target:
``overhead_per_experiment_s`` <= 0.1 s (docs/benchmarks.md).
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import tempfile
import time
from pathlib import Path

from taguchi_tune.backends.base import ExperimentRequest
from taguchi_tune.backends.linuxcnc import LinuxCNCBackend, LinuxCNCOptions
from taguchi_tune.backends.registry import BackendContext
from taguchi_tune.control.factors import Factor
from taguchi_tune.doe.arrays import get_array

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "linuxcnc"
WINDOWS = {"Pgain": [15.0, 25.0, 35.0], "Igain": [0.0, 20.0, 40.0], "FF1": [0.9, 0.95, 1.0],
           "FF2": [0.0, 0.005, 0.01]}
FEEDRATES = [1500.0, 3000.0, 6000.0]


def _requests() -> list[ExperimentRequest]:
    array = get_array("L9")
    rows = [[int(v) for v in row[:4]] for row in array.matrix]
    out = []
    for (r, levels), f in itertools.product(enumerate(rows, 1), FEEDRATES):
        gains = {name: WINDOWS[name][lv - 1] for name, lv in zip(WINDOWS, levels, strict=True)}
        out.append(ExperimentRequest(key=f"r{r}/f{f:g}", axes=("X",), gains={"X": gains},
                                     noise={"feedrate": f},
                                     safety={"following_error_limit": 2.0}))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON only")
    args = parser.parse_args()
    factors = [Factor(n, integer=False, lower=0.0, upper=100.0) for n in WINDOWS]
    with tempfile.TemporaryDirectory() as tmp:
        options = LinuxCNCOptions.model_validate({
            "kind": "linuxcnc", "mode": "own", "hal_files": ["axis.hal"],
            "axes": {"X": {"pid": "pid.x", "stroke": 10.0}}, "acceleration": 1000.0,
            "dwell_s": 0.1, "lock_file": str(Path(tmp) / "hal.lock")})
        t0 = time.perf_counter()
        backend = LinuxCNCBackend(options, BackendContext(EXAMPLES, Path(tmp) / "state",
                                                          factors=factors))
        start_s = time.perf_counter() - t0
        requests = _requests()
        overheads, motions, statuses, settles, late = [], [], [], [], []
        stage0 = time.perf_counter()
        asked = stage0
        for _, outcome in backend.iter_results(requests):
            now = time.perf_counter()
            motion = float(outcome.metrics.get("motion_s", 0.0))
            overheads.append(now - asked - motion)
            motions.append(motion)
            settles.append(float(outcome.metrics.get("settle_s", 0.0)))
            late.append(int(outcome.metrics.get("late_servo_periods", 0)))
            statuses.append(outcome.status)
            asked = now
        stage_s = time.perf_counter() - stage0
        t1 = time.perf_counter()
        backend.close()
        close_s = time.perf_counter() - t1
    result = {
        "experiments": len(requests),
        "statuses": {s: statuses.count(s) for s in sorted(set(statuses))},
        "hal_start_s": round(start_s, 3),
        "hal_close_s": round(close_s, 3),
        "stage_s": round(stage_s, 3),
        "stage_motion_s": round(sum(motions), 3),
        "stage_overhead_s": round(stage_s - sum(motions), 3),
        "overhead_per_experiment_s": round(statistics.mean(overheads), 4),
        "overhead_max_s": round(max(overheads), 4),
        "settle_mean_s": round(statistics.mean(settles), 4),
        "late_servo_periods_per_experiment": round(statistics.mean(late), 1),
        "target_overhead_per_experiment_s": 0.1,
    }
    if args.json:
        print(json.dumps(result))
    else:
        for key, value in result.items():
            print(f"{key:36s} {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
