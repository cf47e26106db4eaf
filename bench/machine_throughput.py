#!/usr/bin/env python3
"""Time one Design of Experiment II stage on the Eclipse: 9 gain rows x 3 feedrates, 8 axes.

The paper's stage (section 5): each axis's four gains on its own L9(3^4), one machine run per
row and feedrate, all eight axes together on the machining path with the 90-degree tilt, the
fixed rod connected. The 27 runs go into one batched kernel call. Paths, inverse kinematics and
the platform loads are computed once per feedrate and cached; a first, untimed stage warms the
caches and the compiled kernel, as in a campaign, where every stage after the first finds them
warm (``cold_stage_s`` reports the first one).

Prints ``{"stage_s": ..., "stage_cpu_s": ..., "axis_steps_per_s": ..., ...}`` with ``--json``;
``stage_cpu_s`` is the best stage's process CPU time (all threads), which other processes of a
shared machine inflate far less than its wall time.

``--against SRC`` runs this script alternately on this code and on another checkout's ``src``
folder (``PYTHONPATH``; e.g. one made with ``git archive``), ``--pairs`` times each, and prints
both codes' best figures and the ratios old / new from the same minutes.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time


def _stage_requests() -> list:
    from taguchi_tune.control import Gains
    from taguchi_tune.plant.eclipse import ACTUATED_AXES, MachineRequest, table1_gains

    base = table1_gains()
    # L9(3^4) in Taguchi's column order: rows of level codes for KP, KI, KL, KF.
    l9 = [(1, 1, 1, 1), (1, 2, 2, 2), (1, 3, 3, 3), (2, 1, 2, 3), (2, 2, 3, 1), (2, 3, 1, 2),
          (3, 1, 3, 2), (3, 2, 1, 3), (3, 3, 2, 1)]
    steps = (0.8, 1.0, 1.2)  # level multipliers around each axis's current gains
    requests = []
    for row, levels in enumerate(l9):
        gains = {}
        for axis in ACTUATED_AXES:
            g = base[axis]
            kp, ki, kl, kf = (v * steps[lv - 1] for v, lv in zip(
                (g.kp, g.ki, g.kl, g.kf), levels, strict=True))
            gains[axis] = Gains(kp=kp, ki=ki, kl=kl, kf=kf)
        for feed in (0.6, 1.2, 2.4):
            requests.append(MachineRequest(gains, feed, seed=row))
    return requests


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    parser.add_argument("--threads", type=int, default=None, help="cap the kernel's threads")
    parser.add_argument("--repeat", type=int, default=3, help="timed stages (best is reported)")
    parser.add_argument("--against", help="another checkout's src folder, run alternately")
    parser.add_argument("--pairs", type=int, default=3, help="alternations with --against")
    args = parser.parse_args()
    if args.against:
        return _against(args)

    from taguchi_tune.plant.eclipse import simulate_machine

    requests = _stage_requests()
    t0 = time.perf_counter()
    results = simulate_machine(requests, threads=args.threads)
    cold = time.perf_counter() - t0
    best = best_cpu = float("inf")
    for _ in range(max(args.repeat, 1)):
        t0, c0 = time.perf_counter(), time.process_time()
        results = simulate_machine(requests, threads=args.threads)
        best = min(best, time.perf_counter() - t0)
        best_cpu = min(best_cpu, time.process_time() - c0)
    from taguchi_tune.plant.eclipse import MachineModel

    model = MachineModel()
    axis_steps = sum(model.path(r.request.feedrate_m_per_min).counts.shape[0] * 8
                     for r in results)
    doc = {
        "stage_s": round(best, 4),
        "stage_cpu_s": round(best_cpu, 4),
        "cold_stage_s": round(cold, 4),
        "axis_steps_per_s": round(axis_steps / best),
        "runs": len(requests),
        "axes": 8,
        "axis_steps": axis_steps,
        "tripped": sum(not r.ok for r in results),
        "threads": args.threads,
    }
    if args.json:
        print(json.dumps(doc))
    else:
        for key, value in doc.items():
            print(f"{key:>16}: {value}")
    return 0


def _against(args: argparse.Namespace) -> int:
    cmd = [sys.executable, __file__, "--json", "--repeat", str(args.repeat)]
    cmd += ["--threads", str(args.threads)] if args.threads else []
    runs: dict[str, list[dict]] = {"now": [], "before": []}
    for _ in range(max(args.pairs, 1)):
        for label, src in (("now", None), ("before", args.against)):
            env = dict(os.environ)
            if src is not None:
                env["PYTHONPATH"] = os.path.abspath(src)
            out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
            runs[label].append(json.loads(out.stdout))
    best = {label: {k: min(r[k] for r in rs) for k in ("stage_s", "stage_cpu_s")}
            for label, rs in runs.items()}
    doc = {**best, "speedup": {k: round(best["before"][k] / best["now"][k], 3)
                               for k in best["now"]},
           "pairs": args.pairs, "threads": args.threads,
           "load_average": [round(x, 2) for x in os.getloadavg()]}
    print(json.dumps(doc) if args.json else json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
