"""``taguchi-tune twin STORE [--axis X] [--machine-runs] [--figure F.png] [--json]``: fit an
axis's twin.

The twin (docs/twin.md) is fitted on the traces the campaign's backend logged; the command
prints its parameters with units and the fit's quality on held-out moves, and draws measured
against twin following error. A twin that does not fit says so (``ok: false`` and the reason);
a store without usable traces is one line and exit 2, with nothing written.
"""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``twin`` command."""
    p = sub.add_parser(
        "twin", help="fit a calibrated twin of an axis to a campaign store's traces",
        description="Fit the twin of one axis (the backend's controller law on a generic "
        "drive model) to the servo-period traces of a campaign store, by least squares, and "
        "report its parameters with units and its following-error NRMSE on held-out moves.",
        epilog="Stores of the LinuxCNC backend, and of the simulator with [backend] "
        "servo_traces = true. See docs/twin.md.")
    p.add_argument("store", help="campaign store (.sqlite)")
    p.add_argument("--axis", help="the axis (default: the store's only one)")
    p.add_argument("--machine-runs", action="store_true",
                   help="fit on the axis's moves in the machine runs (Design of Experiment "
                   "II, every axis together on the machine path) instead of its single-axis "
                   "experiments")
    p.add_argument("--figure", metavar="F.png",
                   help="write measured against twin following error (PNG or SVG)")
    p.add_argument("--force", action="store_true",
                   help="replace an existing figure file that is not an image")
    p.add_argument("--json", action="store_true", help="print the twin as one JSON document")
    p.set_defaults(handler=_twin)


def _twin(args: argparse.Namespace) -> int:
    from taguchi_tune.io.output import check_output, kind_of_suffix
    from taguchi_tune.twin.fit import fit_traces
    from taguchi_tune.twin.traces import read_traces

    if args.figure:  # before the fit: a refused output costs nothing and writes nothing
        from taguchi_tune.doe.plots import check_plot_path

        check_output(check_plot_path(args.figure), kind_of_suffix(args.figure, "png"),
                     inputs=[args.store], force=args.force)
    traces = read_traces(args.store, args.axis, "machine" if args.machine_runs else "axis")
    twin = fit_traces(traces)
    if args.figure:
        from taguchi_tune.twin.figure import twin_figure

        twin_figure(twin, traces, args.figure)
    if args.json:
        from taguchi_tune.cli._output import print_json

        doc: dict[str, Any] = twin.to_dict() | {"store": str(args.store),
                                                "figure": args.figure}
        print_json(doc)
        return 0
    print(_text(twin, traces.store, len(traces.moves)))
    if args.figure:
        print(f"figure written to {args.figure}")
    return 0


def _text(twin: Any, store: str, n_moves: int) -> str:
    from taguchi_tune.twin.fit import structure_label

    mode, _, details = structure_label(twin.model, twin.n_sub).partition(" (")
    lines = [f"twin of {twin.axis} from {store}: {twin.law.name} law on a {mode} model"
             f"{' (' + details if details else ''}, servo period "
             f"{twin.strokes[0].ts_s * 1e3:g} ms, {n_moves} moves"]
    shown = [p for p in twin.parameters() if p["fitted"] or p["value"] != 0.0]
    width = max((len(p["name"]) for p in shown), default=9)
    for p in shown:
        tag = "fitted" if p["fitted"] else "fixed"
        lines.append(f"  {p['name']:<{width}} {p['value']:>14.6g}  {p['unit']:<18} {tag}")
    fixed = {k: v for k, v in twin.law.params.items() if k not in twin.factor_map.values()}
    if fixed:
        lines.append("  law settings (declared, or found in the traces): "
                     + ", ".join(f"{k} = {v:g}" for k, v in fixed.items()))
    q = twin.quality
    if q.law_check is not None:
        lines.append(f"law check: the {twin.law.name} law replays the logged output to "
                     f"{q.law_check:.2g} of its range")
    lines.append(f"fit: {'ok' if q.ok else 'NOT OK'}: {q.reason} (fit {q.cost_s:.1f} s)")
    return "\n".join(lines)
