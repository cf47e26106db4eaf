"""Compare tuning strategies: methods x plants x repetitions at equal budgets, on Dask.

The study file (TOML, docs/results.md "Strategies compared")::

    campaign = "my_rig.toml"         # optional: your campaign file (default: the paper's)
    plants = ["M2", "M5", "M7"]      # axes tuned alone (default: the representative axes)
    budgets = [123]                  # experiments per axis, baseline included
    repetitions = 10
    heldout = 5                      # held-out noise seeds of the re-evaluation

    [methods.taguchi]
    strategy = "taguchi"
    [methods.optuna-tpe]
    strategy = "optuna"
    options = { sampler = "tpe" }

    [best_known]                     # long runs of the strongest methods
    methods = ["nelder-mead", "gp"]
    budget = 1203
    repetitions = 2

The file is validated at the door by :mod:`taguchi_tune.study.studyfile`. Every task
(:class:`~taguchi_tune.study.runner.Task`) goes to a ``dask.distributed`` client; the results
are gathered by task, never in completion order, so they are identical for any number of
workers. Per method and plant the summary gives the median, the spread (min, quartiles, max)
of the held-out S/N, the gap of the median to the best-known S/N (the best held-out S/N any run
of the study reached, long runs included, among the final gains that come to rest:
:mod:`taguchi_tune.control.rest`), the tripped experiments and the finals not at rest.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from taguchi_tune.study.runner import Task, TaskResult, checkpoints, run_task, task_campaign
from taguchi_tune.study.studyfile import (
    DOE2_BUDGETS,
    Method,
    StudyFile,
    load_study,
    study_from_dict,
)

__all__ = ["DOE2_BUDGETS", "Method", "StudyFile", "load_study", "local_cluster",
           "study_from_dict", "study_tasks", "run_study", "summarise", "markdown_table"]


def study_tasks(study: StudyFile) -> list[Task]:
    """Every task of the study, in a fixed order (the order results are reported in).

    The curve's points: the baseline (one experiment per Design-of-Experiment-I noise level of
    the campaign), then every Taguchi stage with its confirmation (10 experiments per level).
    """
    n = len(next(iter(task_campaign(study.campaign).doe1.noise.values())))
    tasks = []
    for budget in study.budgets:
        for plant in study.plants:
            for m in study.methods:
                for rep in range(study.repetitions):
                    tasks.append(Task(m.name, m.strategy, m.options, plant, budget, rep,
                                      study.heldout, checkpoints(budget, 10 * n, n),
                                      campaign=study.campaign))
    for design in study.doe2_designs:
        budget = study.doe2_budgets[design]
        for m in study.methods:
            if m.name not in study.doe2_methods.get(design, (m.name,)):
                continue
            for rep in range(study.doe2_repetitions):
                tasks.append(Task(m.name, m.strategy, m.options, f"machine ({design})", budget,
                                  rep, study.heldout, checkpoints(budget), design=design,
                                  campaign=study.campaign))
    by_name = {m.name: m for m in study.methods}
    for plant in study.plants:
        for name in study.best_methods:
            m = by_name[name]
            for rep in range(study.best_repetitions):
                tasks.append(Task(m.name, m.strategy, m.options, plant, study.best_budget,
                                  1000 + rep, study.heldout, (), campaign=study.campaign))
    return tasks


def local_cluster(workers: int | None = None) -> Any:
    """A ``dask.distributed`` LocalCluster for a study on this machine: ``workers`` processes
    (default: one a core) of one task thread each, the kernels' threads sharing the cores
    among them (``NUMBA_NUM_THREADS`` = cores // workers in each worker, read by numba at its
    import there): two workers of two kernel threads each would run four threads on two
    cores. Every result is the same on any number of threads (docs/plant-model.md §7); the
    study of docs/results.md ran in 576 s with it (794 s before), 489 s without
    distributed's ``MALLOC_TRIM_THRESHOLD_`` (below) and 470 s with its tasks started longest
    first (:func:`run_study`; docs/benchmarks.md).
    """
    import dask
    from distributed import LocalCluster

    cores = os.cpu_count() or 1
    n = workers or cores
    # distributed's nanny starts its workers with glibc's MALLOC_TRIM_THRESHOLD_ set (64 KiB,
    # ``distributed.nanny.pre-spawn-environ``), to hand freed memory back to the system. Set
    # at all, it also fixes glibc's mmap threshold at 128 KiB: every array above that (a
    # machine run's traces, a GP's matrices) is mapped and unmapped again, its pages faulted
    # in and zeroed each time. A study's tasks free such arrays by the thousand: on a
    # Design-of-Experiment-II study it cost 13 % more user CPU and eight times the system CPU
    # of the same tasks in one process (docs/benchmarks.md). The workers run without it; the
    # BLAS variables stay (one BLAS thread: the GP's results, docs/benchmarks.md).
    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}):
        return LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                            dashboard_address=":0",
                            env={"NUMBA_NUM_THREADS": str(max(1, cores // n))})


def task_cost(task: Task) -> int:
    """A task's expected cost, for the order tasks start in: its budget in axis experiments
    (a machine run moves the eight axes; the strategies' own work follows the same order)."""
    return task.budget * (1 if task.design == "axis" else 8)


def run_study(tasks: Sequence[Task], client: Any = None,
              progress: Callable[[int, int, TaskResult], None] | None = None) -> list[TaskResult]:
    """Run ``tasks`` on a ``dask.distributed`` client (or in this process when ``None``).

    Results come back in the order of ``tasks`` whatever the order they start and finish in
    (on a client the most expensive start first, :func:`task_cost`); each task is a pure
    function of itself, so the results do not depend on the number of workers or the order.
    ``progress(done, total, result)`` is called as each task finishes.
    """
    results: list[TaskResult | None] = [None] * len(tasks)
    if client is None:
        for i, t in enumerate(tasks):
            results[i] = run_task(t)
            if progress:
                progress(i + 1, len(tasks), results[i])  # type: ignore[arg-type]
    else:
        from distributed import as_completed

        # Longest first (the classic LPT schedule): the joint designs' tasks cost tens of
        # times a Design-of-Experiment-I one, and submitted in study order they came last,
        # one worker finishing the longest while the others had nothing left.
        futures = [client.submit(run_task, t, pure=False, priority=task_cost(t))
                   for t in tasks]
        index = {f.key: i for i, f in enumerate(futures)}
        for done, future in enumerate(as_completed(futures), start=1):
            result = future.result()
            results[index[future.key]] = result
            if progress:
                progress(done, len(tasks), result)
    return [r for r in results if r is not None]


def summarise(study: StudyFile, results: Sequence[TaskResult]) -> dict[str, Any]:
    """Per budget, plant and method: median, spread, gap to best-known, trips; the curves."""
    # The best-known is the best final that comes to rest: a final held in a limit cycle can
    # score higher on the index than any gain set a user would keep (docs/results.md); the
    # best of those is reported beside it.
    best: dict[str, float] = {}
    restless: dict[str, float] = {}
    for r in results:
        p = r.task.plant
        if r.heldout_not_at_rest:
            restless[p] = max(restless.get(p, -math.inf), r.heldout_sn)
        else:
            best[p] = max(best.get(p, -math.inf), r.heldout_sn)
    for p, v in restless.items():
        best.setdefault(p, v)  # every final of the plant restless: the best of them
    rows = []
    panels = list(dict.fromkeys((r.task.budget, r.task.plant) for r in results
                                if r.task.rep < 1000))
    for budget, plant in panels:
        for m in study.methods:
            runs = [r for r in results if r.task.budget == budget and r.task.plant == plant
                    and r.task.method == m.name and r.task.rep < 1000]
            if not runs:
                continue
            sn = np.array([r.heldout_sn for r in runs])
            q = np.percentile(sn, [0, 25, 50, 75, 100])
            curve = np.array([[v for _, v in r.curve] for r in runs])
            points = [n for n, _ in runs[0].curve] if runs else []
            rows.append({
                "budget": budget, "plant": plant, "method": m.name,
                "strategy": m.strategy, "runs": len(runs),
                "median_sn": float(q[2]), "min_sn": float(q[0]), "q1_sn": float(q[1]),
                "q3_sn": float(q[3]), "max_sn": float(q[4]),
                "gap_db": float(best[plant] - q[2]),
                "tripped": int(sum(r.tripped for r in runs)),
                "runs_with_trips": int(sum(r.tripped > 0 for r in runs)),
                "not_at_rest": int(sum(r.heldout_not_at_rest > 0 for r in runs)),
                "experiments": float(np.mean([r.experiments for r in runs])),
                "curve": {"experiments": points,
                          "median": np.median(curve, axis=0).tolist() if len(runs) else [],
                          "q1": np.percentile(curve, 25, axis=0).tolist() if len(runs)
                          else [],
                          "q3": np.percentile(curve, 75, axis=0).tolist() if len(runs)
                          else []},
            })
    long_runs = [{"plant": r.task.plant, "method": r.task.method, "budget": r.task.budget,
                  "heldout_sn": r.heldout_sn, "tripped": r.tripped, "gains": r.gains}
                 for r in results if r.task.rep >= 1000]
    return {"best_known_sn": best, "rows": rows, "long_runs": long_runs,
            "best_not_at_rest_sn": {p: v for p, v in restless.items() if v > best[p]}}


def markdown_table(summary: Mapping[str, Any]) -> str:
    """The summary as a Markdown table (one row per budget, plant and method)."""
    lines = ["| budget | plant | method | median S/N (dB) | IQR (dB) | min..max (dB) | "
             "gap to best-known (dB) | tripped (runs with trips) |",
             "|---:|---|---|---:|---:|---:|---:|---:|"]
    for r in summary["rows"]:
        lines.append(f"| {r['budget']} | {r['plant']} | {r['method']} | {r['median_sn']:.2f} | "
                     f"{r['q1_sn']:.2f}..{r['q3_sn']:.2f} | {r['min_sn']:.2f}..{r['max_sn']:.2f}"
                     f" | {r['gap_db']:.2f} | {r['tripped']} ({r['runs_with_trips']}/"
                     f"{r['runs']}) |")
    best = ", ".join(f"{p} {v:.2f} dB" for p, v in summary["best_known_sn"].items())
    lines.append("")
    lines.append(f"Best-known S/N (held-out, finals that come to rest): {best}.")
    restless = [f"{r['plant']} {r['method']} at {r['budget']}: {r['not_at_rest']} of {r['runs']}"
                for r in summary["rows"] if r.get("not_at_rest")]
    if restless:
        higher = ", ".join(f"{p} {v:.2f} dB" for p, v in
                           (summary.get("best_not_at_rest_sn") or {}).items())
        lines.append("Finals that do not come to rest (a limit cycle the index does not see; "
                     "left out of the best-known wherever a final comes to rest): "
                     + "; ".join(restless)
                     + (f"; the best of them: {higher}" if higher else "") + ".")
    return "\n".join(lines)


def timed(fn: Callable[[], Any]) -> tuple[Any, float]:
    """``fn()`` and its wall time in seconds."""
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t
