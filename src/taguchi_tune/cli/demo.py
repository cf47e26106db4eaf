"""``taguchi-tune demo``: the whole paper on the built-in Eclipse simulator.

Design of Experiment I on M2, M5 and M7, then Design of Experiment II on all eight axes (paper
mode and joint mode), from the packaged campaign file ``campaign/data/eclipse_paper.toml``.
Writes the store, the summary (JSON) and the report into ``--out`` and prints the per-axis table
of the paper's Fig. 14.
"""

from __future__ import annotations

import argparse
import json
import sys
from importlib import resources
from pathlib import Path

__all__ = ["register", "DEMO_CAMPAIGN"]

DEMO_CAMPAIGN = "eclipse_paper.toml"


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``demo`` command."""
    p = sub.add_parser("demo", help="the paper end to end on the built-in Eclipse simulator",
                       description="Tune all 32 gains of the simulated Eclipse as the paper "
                       "did: Design of Experiment I on M2, M5, M7, then Design of Experiment II "
                       "on all eight axes.")
    p.add_argument("--out", default="demo-out",
                   help="folder for the store, summary and report (default: demo-out)")
    p.add_argument("--json", action="store_true", help="print the summary document as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--no-report", action="store_true", help="skip the HTML report")
    p.add_argument("--print-campaign", action="store_true",
                   help="print the demo's campaign file and exit")
    p.set_defaults(handler=_run)


def campaign_text() -> str:
    """The packaged demo campaign file."""
    return (resources.files("taguchi_tune.campaign") / "data" / DEMO_CAMPAIGN).read_text()


def _run(args: argparse.Namespace) -> int:
    if args.print_campaign:
        sys.stdout.write(campaign_text())
        return 0
    from taguchi_tune.campaign.session import start_campaign
    from taguchi_tune.cli._output import print_json, to_jsonable
    from taguchi_tune.cli._text import format_summary
    from taguchi_tune.cli.progress import make_progress

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    campaign = out / "campaign.toml"
    campaign.write_text(campaign_text(), encoding="utf-8")
    store = out / "campaign.sqlite"
    # The demo starts afresh each time; its previous store is its own output.
    for suffix in ("", "-wal", "-shm", ".lock"):
        Path(f"{store}{suffix}").unlink(missing_ok=True)
    summary = start_campaign(campaign, store, make_progress(quiet=args.quiet or args.json))
    (out / "summary.json").write_text(json.dumps(to_jsonable(summary), indent=2) + "\n")
    report = None
    if not args.no_report:
        from taguchi_tune.report import write_report

        report = write_report(store, out / "report.html")
    if args.json:
        print_json(summary)
    else:
        print(format_summary(summary))
        print(f"\nstore: {store}\nsummary: {out / 'summary.json'}"
              + (f"\nreport: {report}" if report else ""))
    return 0
