"""Time the campaign report for the demo campaign (target: <= 5 s).

``python bench/report_time.py --json [--store F.sqlite] [--load N]`` prints ``{"html_s": ...,
"html_cpu_s": ..., "md_s": ..., "html_bytes": ..., "runs": ..., "load": N, "children": 0}``.
Without ``--store`` it runs the demo first (not timed) into a temporary folder. ``--load N``
keeps N other processes busy on the CPU while it measures (a machine shared with other work);
``children`` counts the processes the report left running (it must be 0).

``--against OLD_SRC --reps N`` (OLD_SRC: ``git archive <commit> src | tar -x -C /tmp/old``, then
``/tmp/old/src``) also times the HTML report of the same store by that source tree and by this
one, alternately, each in a fresh process (``N`` pairs, under the same ``--load``), and adds
``"compare": {"old": [...], "new": [...], "ratio_cpu": ..., "ratio_wall": ...}`` (per run
``[wall_s, cpu_s]``; ratios old/new of the medians).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

_BURN = "import time\nend = time.time() + 600\nwhile time.time() < end:\n    pass\n"

#: One HTML report in a fresh process: prints ``wall cpu`` (the import is not timed).
_ONE = """import sys, time
from taguchi_tune.report import write_report
t0, c0 = time.perf_counter(), time.process_time()
write_report(sys.argv[1], sys.argv[2], force=True)
print(time.perf_counter() - t0, time.process_time() - c0)
"""


def _one(src: str, store: Path, out: Path) -> list[float]:
    env = {**os.environ, "PYTHONPATH": src}
    done = subprocess.run([sys.executable, "-c", _ONE, str(store), str(out)], env=env,
                          check=True, capture_output=True, text=True)
    wall, cpu = done.stdout.split()[-2:]
    return [round(float(wall), 2), round(float(cpu), 2)]


def _children() -> int:
    # Processes whose parent is this one, other than the load burners (Linux /proc).
    me = str(os.getpid())
    count = 0
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[1] == me:
            count += 1
    return count


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--store", help="an existing campaign store (default: run the demo)")
    parser.add_argument("--load", type=int, default=0,
                        help="keep this many CPU-bound processes running while measuring")
    parser.add_argument("--json", action="store_true", help="print JSON only")
    parser.add_argument("--against", help="an older source tree (its src/) to compare with")
    parser.add_argument("--reps", type=int, default=3, help="pairs of runs with --against")
    args = parser.parse_args()
    from taguchi_tune.campaign.store import CampaignStore
    from taguchi_tune.report import write_report

    with tempfile.TemporaryDirectory() as tmp:
        store = Path(args.store) if args.store else Path(tmp) / "demo" / "campaign.sqlite"
        if not args.store:
            subprocess.run([sys.executable, "-m", "taguchi_tune", "demo", "--out",
                            str(store.parent), "--no-report", "--quiet"], check=True,
                           stdout=subprocess.DEVNULL)
        burners = [subprocess.Popen([sys.executable, "-c", _BURN]) for _ in range(args.load)]
        try:
            time.sleep(0.5 if burners else 0.0)
            before = _children()
            t0, c0 = time.perf_counter(), time.process_time()
            html = write_report(store, Path(tmp) / "report.html")
            t1, c1 = time.perf_counter(), time.process_time()
            write_report(store, Path(tmp) / "report.md", format="md")
            t2 = time.perf_counter()
            left = _children() - before
            compare: dict[str, list[list[float]]] = {"old": [], "new": []}
            if args.against:
                here = str(Path(__file__).resolve().parents[1] / "src")
                for k in range(args.reps):
                    for name, src in (("old", args.against), ("new", here))[::1 - 2 * (k % 2)]:
                        compare[name].append(_one(src, store, Path(tmp) / f"{name}.html"))
        finally:
            for p in burners:
                p.kill()
                p.wait()
        with CampaignStore.open(store, readonly=True) as s:
            runs = len(s.experiments())
        result = {"html_s": round(t1 - t0, 2), "html_cpu_s": round(c1 - c0, 2),
                  "md_s": round(t2 - t1, 2), "html_bytes": html.stat().st_size, "runs": runs,
                  "load": args.load, "children": left, "target_s": 5}
        if args.against:
            import statistics

            med = {n: [statistics.median(r[i] for r in rows) for i in (0, 1)]
                   for n, rows in compare.items()}
            result["compare"] = {**compare,
                                 "ratio_wall": round(med["old"][0] / med["new"][0], 2),
                                 "ratio_cpu": round(med["old"][1] / med["new"][1], 2)}
    print(json.dumps(result) if args.json else "\n".join(f"{k}: {v}" for k, v in result.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
