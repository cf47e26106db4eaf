"""``taguchi-tune report F.sqlite -o report.html``: the campaign report."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``report`` command."""
    p = sub.add_parser(
        "report", help="write the report of a campaign store (HTML or Markdown)",
        description="Write the report of a campaign store: the final gains against the "
        "initial ones, every stage's level windows, runs, response graphs, ANOVA and "
        "confirmation, the error traces, and the failed and tripped experiments. Works on "
        "unfinished campaigns and while a campaign runs (the store is read only).",
        epilog="HTML is one self-contained file (no network, no script); Markdown writes its "
        "figures as PNG files in <output stem>_files beside it.")
    p.add_argument("store", help="campaign store (.sqlite)")
    p.add_argument("-o", "--output", help="report file (default: the store with .html / .md)")
    p.add_argument("--format", choices=("html", "md"),
                   help="report format (default: from the output's extension, else html)")
    p.add_argument("--force", action="store_true",
                   help="replace an existing output file that is not a report (never a store)")
    p.add_argument("--json", action="store_true",
                   help='print {"report": path, "format": ...} as JSON')
    p.set_defaults(handler=_report)


def _format_of(args: argparse.Namespace) -> str:
    if args.format:
        return str(args.format)
    if args.output and Path(args.output).suffix.lower() in (".md", ".markdown"):
        return "md"
    return "html"


def _default_output(store: Path, fmt: str) -> Path:
    from taguchi_tune.errors import InputError

    output = store.with_suffix(f".{fmt}")
    if output.name == store.name:  # a store named camp.html: its report would replace it
        raise InputError("the default report name is the store itself; give the report a "
                         "name with -o", str(store))
    return output


def _report(args: argparse.Namespace) -> int:
    from taguchi_tune.report import write_report

    fmt = _format_of(args)
    output = Path(args.output) if args.output else _default_output(Path(args.store), fmt)
    path = write_report(args.store, output, format=fmt,  # type: ignore[arg-type]
                        force=args.force)
    if args.json:
        from taguchi_tune.cli._output import print_json

        print_json({"report": str(path), "format": fmt, "store": str(args.store)})
    else:
        print(f"report written to {path}")
    return 0
