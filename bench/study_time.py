#!/usr/bin/env python3
"""Time the comparison study of docs/results.md from a sample of its tasks, and extrapolate.

    python bench/study_time.py --json [--study bench/compare.toml] [--sample K] [--workers W]
                               [--skip CATEGORY ...] [--only CATEGORY ...] [--parent-threads]

The study's tasks fall into categories of equal work (Design of Experiment I per method, the
long best-known runs per method, Design of Experiment II per layout and method); every task of
a category runs the same strategy at the same budget on the same plant model with other noise
seeds. This runs the first ``K`` tasks of each category in this process, one at a time
(``taguchi_tune.study.runner.run_task``, what a Dask worker runs), timing each by wall clock
and by process CPU time (which the other processes of a shared machine do not inflate), and
extrapolates the whole study: the CPU seconds of all tasks (each category's mean times its
count), and the wall time on ``W`` workers of a longest-first schedule of those means (what
the study's Dask run approaches when nothing else runs; the scheduler's own overhead is not
counted). Prints one JSON document with ``--json``.

The tasks run in the environment of a Dask worker of ``taguchi-tune compare``: its nanny starts
the worker with ``OMP_NUM_THREADS``, ``MKL_NUM_THREADS`` and ``OPENBLAS_NUM_THREADS`` = 1
(``distributed.nanny.pre-spawn-environ``), so the study's GP fits run on one BLAS thread; in a
plain process OpenBLAS would use every core, which on this 2-core machine costs a GP task 3-4x
the CPU (its threads spin) and is not what the study runs. ``--parent-threads`` keeps this
process's own settings. ``--only`` times only the categories named (the others are listed as
skipped); the extrapolation counts the timed categories only.
"""

from __future__ import annotations

import argparse
import heapq
import json
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from taguchi_tune.study.runner import Task

#: What the nanny of a ``distributed`` worker sets before the worker imports numpy
#: (``distributed.nanny.pre-spawn-environ``, the numeric-library part).
WORKER_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}


def _category(task: Task) -> str:
    if task.design != "axis":
        return f"doe2-{task.design}/{task.method}"
    return f"doe1-long/{task.method}" if task.rep >= 1000 else f"doe1/{task.method}"


def _schedule(durations: list[float], workers: int) -> float:
    """Makespan of a longest-first greedy schedule on ``workers`` workers."""
    loads = [0.0] * max(workers, 1)
    heapq.heapify(loads)
    for d in sorted(durations, reverse=True):
        heapq.heappush(loads, heapq.heappop(loads) + d)
    return max(loads)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--study", default=str(Path(__file__).with_name("compare.toml")))
    parser.add_argument("--sample", type=int, default=1, help="tasks timed per category")
    parser.add_argument("--workers", type=int, default=2, help="workers of the extrapolation")
    parser.add_argument("--skip", nargs="*", default=[], help="categories not timed")
    parser.add_argument("--only", nargs="*", default=None, help="the only categories timed")
    parser.add_argument("--parent-threads", action="store_true",
                        help="keep this process's thread settings (not a Dask worker's)")
    parser.add_argument("--json", action="store_true", help="print one JSON document")
    args = parser.parse_args()
    if not args.parent_threads:
        os.environ.update(WORKER_ENV)  # before numpy loads its BLAS (imported below)

    from taguchi_tune.study.compare import load_study, study_tasks
    from taguchi_tune.study.runner import run_task

    tasks = study_tasks(load_study(args.study))
    by_cat: dict[str, list[Task]] = {}
    for task in tasks:
        by_cat.setdefault(_category(task), []).append(task)
    rows: dict[str, dict[str, float]] = {}
    for cat, members in by_cat.items():
        row: dict[str, float] = {"tasks": len(members)}
        if cat not in args.skip and (args.only is None or cat in args.only):
            walls, cpus = [], []
            for task in members[: max(args.sample, 1)]:
                w, c = time.perf_counter(), time.process_time()
                run_task(task)
                walls.append(time.perf_counter() - w)
                cpus.append(time.process_time() - c)
                print(f"{cat}: {walls[-1]:.1f} s wall, {cpus[-1]:.1f} s CPU", file=sys.stderr,
                      flush=True)
            row |= {"timed": len(walls), "wall_s": round(sum(walls) / len(walls), 3),
                    "cpu_s": round(sum(cpus) / len(cpus), 3)}
        rows[cat] = row
    timed = {c: r for c, r in rows.items() if "cpu_s" in r}
    cpu_durations = [r["cpu_s"] for r in timed.values() for _ in range(int(r["tasks"]))]
    doc = {
        "study": args.study,
        "tasks": len(tasks),
        "categories": rows,
        "skipped": [c for c in rows if c not in timed],
        "environment": {k: os.environ.get(k) for k in WORKER_ENV},
        "source": str(Path(sys.modules["taguchi_tune"].__file__ or "").parent),
        "extrapolated": {
            "tasks": len(cpu_durations),
            "cpu_s": round(sum(cpu_durations), 1),
            "workers": args.workers,
            "wall_s_on_workers": round(_schedule(cpu_durations, args.workers), 1),
        },
    }
    if args.json:
        print(json.dumps(doc))
    else:
        print(json.dumps(doc, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
