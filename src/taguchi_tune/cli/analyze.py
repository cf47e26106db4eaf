"""``taguchi-tune analyze FILE.csv``: the Taguchi analysis of an experiment table.

Prints the run table with S/N, the response tables of S/N and means (Minitab's layout), the
ANOVA, the optimum with its prediction and confidence interval, and notes; ``--json`` prints
the document of docs/design.md Sec. 5 instead, ``--plot F`` writes the main-effects plots.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator, Sequence
from typing import Any, overload

from taguchi_tune.errors import InputError

__all__ = ["register"]

class _SNKinds(Sequence[str]):
    """:data:`taguchi_tune.doe.sn.SN_KINDS`, read when argparse first looks at the choices.

    The one vocabulary is doe/sn.py's; importing it (numpy, the analysis package) when the
    parser is built would slow every command's start, so it is imported only when ``analyze``
    parses ``--sn`` or prints its help.
    """

    def _kinds(self) -> tuple[str, ...]:
        from taguchi_tune.doe.sn import SN_KINDS

        return SN_KINDS

    @overload
    def __getitem__(self, index: int) -> str: ...
    @overload
    def __getitem__(self, index: slice) -> Sequence[str]: ...
    def __getitem__(self, index: int | slice) -> str | Sequence[str]:
        return self._kinds()[index]

    def __len__(self) -> int:
        return len(self._kinds())

    def __iter__(self) -> Iterator[str]:
        return iter(self._kinds())


_SN_CHOICES = _SNKinds()


def _names(text: str | None) -> list[str] | None:
    if text is None:
        return None
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise InputError(f"empty name list {text!r}")
    return names


def register(subparsers: Any) -> None:
    """Add the ``analyze`` command to the CLI's subparsers."""
    p = subparsers.add_parser(
        "analyze",
        help="analyse an experiment table (S/N, response tables, ANOVA, optimum)",
        description="Taguchi analysis of an orthogonal-array experiment read from CSV: one row "
        "per run, factor columns (level codes 1..k or physical values), response columns "
        "(replicates / noise levels, named y... by default) and an optional run column.",
    )
    p.add_argument("file", metavar="FILE.csv", help="the experiment table")
    # An explicit metavar: argparse would otherwise list the choices (and import them) now.
    p.add_argument("--sn", choices=_SN_CHOICES, default="smaller", metavar="KIND",
                   help="S/N ratio kind: %(choices)s (default: smaller, the paper's); none: "
                   "means only")
    p.add_argument("--factors", metavar="A,B", help="factor columns (default: all others)")
    p.add_argument("--responses", metavar="y1,y2",
                   help="response columns (default: columns whose names start with y)")
    p.add_argument("--pool", default="none", metavar="none|auto|A,B",
                   help="pool factors into the error term: none, auto, or names")
    p.add_argument("--anova", choices=["sn", "raw"], default="sn",
                   help="ANOVA on the S/N ratios (default) or on every observation")
    p.add_argument("--levels", choices=["auto", "codes", "values"], default="auto",
                   help="factor columns hold level codes or physical values (default: auto, "
                   "integers 0..9 are codes)")
    p.add_argument("--goal", choices=["min", "max"], default=None,
                   help="with --sn none: minimise or maximise the mean (default: max)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--plot", metavar="F.png|F.svg", help="write the main-effects plots to F")
    p.add_argument("--force", action="store_true",
                   help="let --plot replace an existing file that is not a plot of its kind")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from taguchi_tune.cli._output import print_json
    from taguchi_tune.io.csvtable import read_experiment_csv

    if args.plot is not None:
        from taguchi_tune.doe.plots import check_plot_path
        from taguchi_tune.io.output import check_output, kind_of_suffix

        check_output(check_plot_path(args.plot), kind_of_suffix(args.plot, "png"),
                     inputs=[args.file], force=args.force)
    table = read_experiment_csv(args.file, factors=_names(args.factors),
                                responses=_names(args.responses), levels=args.levels)
    from taguchi_tune.doe.analysis import analyze  # after reading: file errors come fast

    pool: str | list[str] = args.pool
    if args.pool not in ("none", "auto"):
        pool = _names(args.pool) or []
    import numpy as np

    try:
        # Values the door let through can still be extreme together (1e-200 for
        # larger-the-better): an overflow is refused, never printed as nan or inf.
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            result = analyze(table.as_columns(), table.factors, table.responses, sn=args.sn,
                             pool=pool, anova_on=args.anova, level_values=table.level_values,
                             goal=args.goal)
    except FloatingPointError as exc:
        raise InputError(f"the responses are too extreme to analyse ({exc}); rescale them",
                         args.file) from None
    except InputError as exc:
        raise InputError(exc.detail, f"{args.file}" + (f", {exc.where}" if exc.where else "")
                         ) from None
    if args.plot is not None:
        from taguchi_tune.doe.plots import plot_main_effects

        plot_main_effects(result, args.plot, inputs=[args.file], force=args.force)
    if args.json:
        print_json(result.to_dict())
    else:
        from taguchi_tune.io.names import terminal_text

        print(terminal_text(result.to_text(), multiline=True))
        if args.plot is not None:
            print(f"\nMain-effects plots written to {args.plot}")
    return 0
