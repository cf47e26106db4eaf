"""``taguchi-tune run | resume | status | export``: tuning campaigns in a SQLite store."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from taguchi_tune.campaign.progress import Progress

__all__ = ["register"]

#: Exit code of a campaign that stopped to wait for manual measurements.
EXIT_WAITING = 3


def register(sub: argparse._SubParsersAction) -> None:
    """Add the campaign commands."""
    p = sub.add_parser("run", help="run a tuning campaign from a campaign file",
                       description="Run a tuning campaign. Every experiment is committed to the "
                       "store as it completes; after a crash, `resume` continues.",
                       epilog="exit codes: 0 done, 1 failed while running, 2 bad input, "
                       "3 waiting for manual measurements (fill the run sheet, then resume)")
    p.add_argument("file", help="campaign file (TOML)")
    p.add_argument("--store", help="store file (default: the campaign file with .sqlite)")
    _common(p)
    p.set_defaults(handler=_run)

    p = sub.add_parser("resume", help="continue a campaign from its store",
                       description="Continue an interrupted campaign: nothing done is run "
                       "again, nothing committed is lost.")
    p.add_argument("store", help="store file (.sqlite)")
    p.add_argument("--retry-failed", action="store_true",
                   help="run the failed experiments again (after the rig was fixed)")
    _common(p)
    p.set_defaults(handler=_resume)

    p = sub.add_parser("status", help="stages, windows and best gains of a campaign store")
    p.add_argument("store", help="store file (.sqlite)")
    p.add_argument("--json", action="store_true", help="print the summary document as JSON")
    p.set_defaults(handler=_status)

    p = sub.add_parser("export", help="write every experiment of a store as CSV or JSON")
    p.add_argument("store", help="store file (.sqlite)")
    p.add_argument("-o", "--output", required=True, help="output file (.csv or .json)")
    p.add_argument("--force", action="store_true",
                   help="replace an existing output file that is not a CSV / JSON file")
    p.set_defaults(handler=_export)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print the summary document as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress output")


def _finish(args: argparse.Namespace, summary: dict[str, Any]) -> int:
    from taguchi_tune.cli._output import print_json
    from taguchi_tune.cli._text import format_summary
    from taguchi_tune.io.names import terminal_text

    if args.json:
        print_json(summary)
    else:
        print(terminal_text(format_summary(summary), multiline=True))
    return 0


def _budget(file: str | None = None, store: str | None = None) -> int | None:
    """The campaign's experiment budget for the progress line (``None`` when the file or store
    cannot be read: the command itself then says why)."""
    from taguchi_tune.campaign.eta import experiment_budget
    from taguchi_tune.errors import TaguchiTuneError

    try:
        if file is not None:
            from taguchi_tune.campaign.config import load_campaign

            return experiment_budget(load_campaign(file)[0])
        from taguchi_tune.campaign.session import stored_config
        from taguchi_tune.campaign.store import CampaignStore

        with CampaignStore.open(str(store), readonly=True) as opened:
            return experiment_budget(stored_config(opened))
    except (TaguchiTuneError, OSError, ValueError):
        return None


def _guarded(args: argparse.Namespace, action: Callable[[Progress], dict[str, Any]],
             budget: Callable[[], int | None] = lambda: None) -> int:
    from taguchi_tune.backends.manual import MeasurementsNeeded
    from taguchi_tune.cli.progress import make_progress

    quiet = args.quiet or args.json
    progress = make_progress(quiet=quiet, budget=None if quiet else budget())
    try:
        summary = action(progress)
    except MeasurementsNeeded as exc:
        store = getattr(args, "store", None) or "STORE"
        print(f"taguchi-tune {args.command}: {exc} (taguchi-tune resume {store})",
              file=sys.stderr)
        return EXIT_WAITING
    return _finish(args, summary)


def _run(args: argparse.Namespace) -> int:
    from taguchi_tune.campaign.session import start_campaign

    return _guarded(args, lambda progress: start_campaign(args.file, args.store, progress),
                    lambda: _budget(file=args.file))


def _resume(args: argparse.Namespace) -> int:
    from taguchi_tune.campaign.session import resume_campaign

    return _guarded(args, lambda progress: resume_campaign(args.store, progress,
                                                           retry_failed=args.retry_failed),
                    lambda: _budget(store=args.store))


def _status(args: argparse.Namespace) -> int:
    from taguchi_tune.campaign.session import campaign_status
    from taguchi_tune.cli._output import print_json
    from taguchi_tune.cli._text import format_status
    from taguchi_tune.io.names import terminal_text

    doc = campaign_status(args.store)
    if args.json:
        print_json(doc)
    else:
        print(terminal_text(format_status(doc, str(args.store)), multiline=True))
    return 0


def _export(args: argparse.Namespace) -> int:
    from taguchi_tune.campaign.store import CampaignStore
    from taguchi_tune.io.output import guard_output

    out = str(args.output)
    _, kind = guard_output(out, (".csv", ".json"), inputs=[args.store], force=args.force)
    with CampaignStore.open(args.store, readonly=True) as store:
        (store.export_csv if kind == "csv" else store.export_json)(out)
        n = len(store.experiments())
    print(f"{out}: {n} experiments", file=sys.stderr)
    return 0
