"""Time `taguchi-tune demo`: cold (empty compile cache, as on a fresh checkout) and warm.

    python bench/demo_time.py --json [--no-report] [--warm-only] [--repeat R] [--against SRC]

Prints one JSON document with ``--json``: ``{"cold_s": ..., "warm_s": ..., "warm_cpu_s": ...,
"machine_runs": ..., "experiments": ..., "targets": {...}}``. Cold runs with an empty numba
cache (``NUMBA_CACHE_DIR`` pointed at a new folder), so it includes compiling the kernels; warm
runs again with that cache filled (``--warm-only``: the default cache, no cold run). Every
figure is the best of ``R`` runs; ``*_cpu_s`` is the demo process's CPU time (user + system,
all threads), which the other processes of a shared machine inflate far less than its wall
time. ``--no-report`` times ``taguchi-tune demo --no-report``.

``--against SRC`` also runs the demo from another checkout's ``src`` folder (e.g. one made with
``git archive``), alternating with this one run by run, and reports that code's figures and
the ratios old / new from the same minutes (``before`` and ``speedup``).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time


def _demo(out: str, cache: str | None, src: str | None, report: bool) -> tuple[float, float, dict]:
    env = dict(os.environ)
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = cache
    if src is not None:
        env["PYTHONPATH"] = os.path.abspath(src)
    cmd = [sys.executable, "-m", "taguchi_tune", "demo", "--out", out, "--json"]
    cmd += [] if report else ["--no-report"]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, json.loads(proc.stdout)


def _best(runs: list[tuple[float, float, dict]]) -> dict[str, float]:
    return {"warm_s": round(min(r[0] for r in runs), 2),
            "warm_cpu_s": round(min(r[1] for r in runs), 2),
            "engine_elapsed_s": round(min(r[2]["elapsed_s"] for r in runs), 2)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON only")
    parser.add_argument("--no-report", action="store_true", help="demo --no-report")
    parser.add_argument("--warm-only", action="store_true", help="no cold run")
    parser.add_argument("--repeat", type=int, default=1, help="warm runs (best is reported)")
    parser.add_argument("--against", help="another checkout's src folder, run alternately")
    args = parser.parse_args()
    report = not args.no_report
    with tempfile.TemporaryDirectory() as tmp:
        cache = None if args.warm_only else os.path.join(tmp, "numba-cache")
        result: dict = {"report": report}
        if not args.warm_only:
            cold, cold_cpu, _ = _demo(os.path.join(tmp, "cold"), cache, None, report)
            result |= {"cold_s": round(cold, 2), "cold_cpu_s": round(cold_cpu, 2)}
        if args.against:  # the other code's first run fills its own cache, untimed
            _demo(os.path.join(tmp, "old"), None if cache is None else cache + "-old",
                  args.against, report)
        new, old = [], []
        for i in range(max(args.repeat, 1)):
            new.append(_demo(os.path.join(tmp, f"warm{i}"), cache, None, report))
            if args.against:
                old.append(_demo(os.path.join(tmp, f"old{i}"),
                                 None if cache is None else cache + "-old", args.against,
                                 report))
        doc = new[0][2]
    result |= _best(new) | {"runs": len(new), "machine_runs": doc["machine_runs"],
                            "experiments": doc["experiments"],
                            "load_average": [round(x, 2) for x in os.getloadavg()],
                            "targets": {"cold_s": 60, "warm_s": 20 if report else 7}}
    if old:
        before = _best(old)
        result["before"] = before
        result["speedup"] = {k: round(before[k] / result[k], 3) for k in before}
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
