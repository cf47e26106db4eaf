"""``taguchi-tune apply`` and ``taguchi-tune linuxcnc check``: a LinuxCNC machine's side.

``apply STORE --ini mill.ini [--dry-run]`` writes a finished campaign's gains into the INI keys
the machine's HAL reads them from; ``apply STORE --hal`` prints them as ``setp`` lines
(docs/linuxcnc.md).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``apply`` and ``linuxcnc``."""
    p = sub.add_parser("apply", help="write a LinuxCNC campaign's final gains into the INI",
                       description="Write the final gains of a finished LinuxCNC campaign "
                       "into the INI keys the HAL reads them from (setp pid.x.Pgain "
                       "[JOINT_0]P), keeping every other line, after a timestamped backup "
                       "(mill.ini.YYYYMMDD-HHMMSS.bak); or print them as setp lines.")
    p.add_argument("store", help="store file (.sqlite) of a finished campaign")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--ini", help="the machine's INI file to update")
    what.add_argument("--hal", action="store_true", help="print setp lines (HAL-only setup)")
    p.add_argument("--dry-run", action="store_true", help="print the diff, write nothing")
    p.add_argument("--map", action="append", default=[], metavar="PIN=[SECTION]KEY",
                   help="where a gain lives when no setp line says it "
                   "(e.g. pid.x.Pgain=[JOINT_0]P); repeatable")
    p.add_argument("--hal-file", action="append", default=[], metavar="FILE",
                   help="another HAL file whose setp lines map gains to INI keys")
    p.set_defaults(handler=_apply)

    p = sub.add_parser("linuxcnc", help="LinuxCNC tools: check a HAL and INI against a campaign")
    tools = p.add_subparsers(dest="tool", metavar="TOOL", required=True)
    c = tools.add_parser("check", help="check a HAL (and INI) against a campaign, moving "
                         "nothing", description="Own mode: load the HAL files as run would, "
                         "without starting a thread, then unload; attach mode: read the "
                         "running HAL. Every named pid instance, pin and tuned parameter must "
                         "exist, and every planned experiment must pass the backend's check.")
    c.add_argument("campaign", help="campaign file (TOML) with [backend] kind = \"linuxcnc\"")
    c.add_argument("--ini", help="the INI to use instead of [backend] ini")
    c.add_argument("--hal", action="append", metavar="FILE",
                   help="own mode: HAL file(s) to load instead of [backend] hal_files")
    c.set_defaults(handler=_check)


def _final(store_path: str) -> tuple[Any, Path, dict[str, dict[str, float]]]:
    """The campaign's LinuxCNC options, base folder and final gains per axis."""
    from taguchi_tune.backends.linuxcnc import LinuxCNCOptions
    from taguchi_tune.campaign.config import lookup_backend_options
    from taguchi_tune.campaign.session import campaign_status, stored_config
    from taguchi_tune.campaign.store import CampaignStore
    from taguchi_tune.errors import InputError

    with CampaignStore.open(store_path, readonly=True) as store:
        config = stored_config(store)
    options = lookup_backend_options(config)
    if not isinstance(options, LinuxCNCOptions):
        raise InputError(f"{store_path}: apply writes LinuxCNC gains; this campaign's backend "
                         f"is {config.backend.kind}")
    doc = campaign_status(store_path)
    if not doc.get("complete"):
        raise InputError(f"{store_path}: the campaign is not finished; finish it first "
                         f"(taguchi-tune resume {store_path})")
    gains = {a: dict(v["final_gains"]) for a, v in doc["axes"].items()}
    base = Path(config.base_dir) if config.base_dir else Path(store_path).resolve().parent
    return options, base, gains


def _check(args: argparse.Namespace) -> int:
    from taguchi_tune.backends.linuxcnc import LinuxCNCOptions
    from taguchi_tune.backends.linuxcnc._check_hal import check_hal
    from taguchi_tune.campaign.config import load_campaign, lookup_backend_options
    from taguchi_tune.campaign.procedure import planned_requests
    from taguchi_tune.errors import InputError

    config, _ = load_campaign(args.campaign)
    options = lookup_backend_options(config)
    if not isinstance(options, LinuxCNCOptions):
        raise InputError(f"{args.campaign}: [backend] kind is {config.backend.kind}, not "
                         "linuxcnc")
    table = options.model_dump()
    if args.ini:
        table["ini"] = str(Path(args.ini).resolve())
    if args.hal:
        table["hal_files"] = [str(Path(f).resolve()) for f in args.hal]
    try:
        options = LinuxCNCOptions.model_validate(table)
    except ValueError as exc:
        raise InputError(f"{args.campaign}: {exc}".splitlines()[0]) from None
    base = Path(config.base_dir) if config.base_dir else Path(args.campaign).resolve().parent
    for line in check_hal(options, base, config.factor_list, planned_requests(config)):
        print(line)
    return 0


def _apply(args: argparse.Namespace) -> int:
    from taguchi_tune.backends.linuxcnc._apply import (
        apply_ini_update,
        hal_setp_lines,
        parse_mapping,
        plan_ini_update,
    )

    mapping = parse_mapping(args.map)
    options, base, gains = _final(args.store)
    if args.hal:
        sys.stdout.write(hal_setp_lines(options, gains))
        return 0
    update = plan_ini_update(options, base, args.ini, gains, mapping, args.hal_file)
    sys.stdout.write(update.diff())
    if args.dry_run:
        print(f"{update.path}: {len(update.changes)} gains, not written (--dry-run)",
              file=sys.stderr)
        return 0
    backup = apply_ini_update(update)
    if backup is None:
        print(f"{update.path}: already holds these gains; not changed", file=sys.stderr)
    else:
        print(f"{update.path}: {len(update.changes)} gains written (backup {backup})",
              file=sys.stderr)
    return 0
