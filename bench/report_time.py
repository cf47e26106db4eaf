"""Time the campaign report for the demo campaign (target: <= 5 s).

``python bench/report_time.py --json [--store F.sqlite] [--load N]`` prints ``{"html_s": ...,
"html_cpu_s": ..., "md_s": ..., "html_bytes": ..., "runs": ..., "load": N, "children": 0}``.
Without ``--store`` it runs the demo first (not timed) into a temporary folder. ``--load N``
keeps N other processes busy on the CPU while it measures (a machine shared with other work);
``children`` counts the processes the report left running (it must be 0).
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
        finally:
            for p in burners:
                p.kill()
                p.wait()
        with CampaignStore.open(store, readonly=True) as s:
            runs = len(s.experiments())
        result = {"html_s": round(t1 - t0, 2), "html_cpu_s": round(c1 - c0, 2),
                  "md_s": round(t2 - t1, 2), "html_bytes": html.stat().st_size, "runs": runs,
                  "load": args.load, "children": left, "target_s": 5}
    print(json.dumps(result) if args.json else "\n".join(f"{k}: {v}" for k, v in result.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
