"""``taguchi-tune compare STUDY.toml``: strategies x plants x repetitions on Dask.

The study runs on the packaged paper campaign, or on the user's own campaign file named by the
study file (``campaign = "my.toml"``, docs/results.md "Your own campaign"). Runs the comparison
study (:mod:`taguchi_tune.study.compare`, docs/results.md) on a
``dask.distributed`` client: a LocalCluster on all cores by default, ``--scheduler ADDRESS`` for
a running cluster, ``--workers N`` to size the local one, ``--no-dask`` in this process. Prints
the Markdown table (``--json``: the whole summary), writes ``--out`` (JSON) and ``--figure``
(S/N against experiments, median and interquartile band per method).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["FIGURE_SUFFIXES", "register", "plot_curves"]

#: The formats ``--figure`` writes.
FIGURE_SUFFIXES = (".png", ".svg", ".pdf")


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``compare`` command."""
    p = sub.add_parser("compare", help="compare tuning strategies at equal budgets (on Dask)",
                       description="Tune each plant with each method, repeatedly, at equal "
                       "budgets; re-evaluate the final gains on held-out seeds; report median, "
                       "spread, gap to the best-known S/N and trips.")
    p.add_argument("study", help="the study file (TOML, docs/results.md); its `campaign` key "
                   "names your own campaign file (default: the packaged paper campaign)")
    p.add_argument("--scheduler", help="address of a running Dask scheduler")
    p.add_argument("--workers", type=int, default=None,
                   help="workers of the local cluster (default: all cores)")
    p.add_argument("--no-dask", action="store_true", help="run the tasks in this process")
    p.add_argument("--out", help="write the summary and every run's result here (JSON)")
    p.add_argument("--figure", help="write the S/N-against-experiments figure here (PNG, SVG)")
    p.add_argument("--force", action="store_true",
                   help="let --out / --figure replace an existing file of another kind (never "
                   "the study file or a store)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(handler=_run)


def _client(args: argparse.Namespace) -> tuple[Any, Any]:
    if args.no_dask:
        return None, None
    from distributed import Client

    from taguchi_tune.study.compare import local_cluster

    if args.scheduler:
        return Client(args.scheduler), None
    cluster = local_cluster(args.workers)
    return Client(cluster), cluster


def _run(args: argparse.Namespace) -> int:
    from taguchi_tune.errors import InputError
    from taguchi_tune.io.names import terminal_text
    from taguchi_tune.io.output import guard_output
    from taguchi_tune.study.compare import (
        load_study,
        markdown_table,
        run_study,
        study_tasks,
        summarise,
        timed,
    )

    study = load_study(args.study)
    if args.workers is not None and args.workers < 1:
        raise InputError("--workers must be at least 1")
    # Every output is checked before the study runs: a refused one costs nothing.
    if args.out:
        guard_output(args.out, (".json",), inputs=[args.study], force=args.force)
    if args.figure:
        guard_output(args.figure, FIGURE_SUFFIXES, inputs=[args.study], force=args.force,
                     others=[args.out])
    tasks = study_tasks(study)

    def progress(done: int, total: int, result: Any) -> None:
        if not args.quiet:
            t = result.task
            print(terminal_text(f"[{done}/{total}] {t.plant} {t.method} budget {t.budget} "
                                f"rep {t.rep}: {result.heldout_sn:.2f} dB held-out, "
                                f"{result.tripped} tripped"), file=sys.stderr, flush=True)

    client, cluster = _client(args)
    try:
        results, seconds = timed(lambda: run_study(tasks, client, progress))
        workers = len(client.scheduler_info()["workers"]) if client is not None else 1
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    summary = summarise(study, results) | {"seconds": seconds, "workers": workers,
                                           "tasks": len(tasks)}
    if args.out:
        from taguchi_tune.io.output import write_text

        doc = summary | {"results": [r.to_dict() for r in results]}
        write_text(args.out, json.dumps(doc, indent=1), "json", inputs=[args.study],
                   force=args.force)
    if args.figure:
        plot_curves(summary, args.figure)
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(terminal_text(markdown_table(summary), multiline=True))
        print(f"\n{len(tasks)} tasks on {workers} worker(s) in {seconds:.1f} s")
    return 0


def plot_curves(summary: Mapping[str, Any], path: str | Path) -> None:
    """S/N (held-out) against experiments: median line and interquartile band per method."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from taguchi_tune.io.names import plot_text

    rows = [r for r in summary["rows"] if r["curve"]["experiments"]]
    panels = list(dict.fromkeys((r["budget"], r["plant"]) for r in rows))
    # One colour per method in every panel, even where a method did not run.
    methods = list(dict.fromkeys(r["method"] for r in rows))
    colours = {m: f"C{i % 10}" for i, m in enumerate(methods)}
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.6), squeeze=False)
    for ax, (budget, plant) in zip(axes[0], panels, strict=True):
        for r in rows:
            if (r["budget"], r["plant"]) != (budget, plant):
                continue
            c = r["curve"]
            colour = colours[r["method"]]
            ax.plot(c["experiments"], c["median"], marker="o", ms=3,
                    label=plot_text(r["method"]), color=colour)
            ax.fill_between(c["experiments"], c["q1"], c["q3"], color=colour, alpha=0.15)
        best = summary["best_known_sn"].get(plant)
        if best is not None:
            ax.axhline(best, color="k", lw=0.8, ls="--", label="best known")
        ax.set_title(plot_text(f"{plant} (budget {budget})"))
        ax.set_xlabel("experiments")
        ax.set_ylabel("held-out S/N (dB)")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    from taguchi_tune.io.output import save_figure

    save_figure(fig, path, dpi=110)
