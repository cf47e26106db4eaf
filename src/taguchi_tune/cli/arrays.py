"""``taguchi-tune arrays`` lists the orthogonal-array catalogue; ``taguchi-tune array NAME``
prints one array (level codes 1..k), docs/design.md Section 5."""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Sequence

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``arrays`` and ``array`` commands."""
    p = sub.add_parser(
        "arrays",
        help="list the standard orthogonal arrays (name, runs, levels per column)",
        description="List Taguchi's standard orthogonal arrays held in the catalogue.",
    )
    p.add_argument("--json", action="store_true",
                   help='print [{"name", "runs", "columns", "levels", "source"}, ...]')
    p.set_defaults(handler=_list)

    q = sub.add_parser(
        "array",
        help="print one orthogonal array, level codes 1..k",
        description="Print one orthogonal array in Taguchi's standard column order.",
    )
    q.add_argument("name", help='the array, e.g. "L9", "L18", "L16(4^5)", "L36(2^3 3^13)"')
    q.add_argument("--csv", action="store_true",
                   help="CSV with a header run,C1..Cn instead of aligned columns")
    q.set_defaults(handler=_show)


def _aligned(rows: Sequence[Sequence[str]], right: bool = False) -> str:
    """Rows of cells as aligned plain text, two spaces between columns."""
    widths = [max(len(r[j]) for r in rows) for j in range(len(rows[0]))]
    lines = []
    for row in rows:
        cells = [c.rjust(w) if right else c.ljust(w) for c, w in zip(row, widths, strict=True)]
        lines.append("  ".join(cells).rstrip())
    return "\n".join(lines) + "\n"


def _list(args: argparse.Namespace) -> int:
    from taguchi_tune.cli._output import print_json
    from taguchi_tune.doe.arrays import catalogue, level_summary

    arrays = catalogue()
    if args.json:
        print_json([
            {"name": a.name, "runs": a.runs, "columns": a.columns, "levels": list(a.levels),
             "source": a.source}
            for a in arrays
        ])
        return 0
    rows = [["name", "runs", "columns", "levels", "source"]]
    rows += [[a.name, str(a.runs), str(a.columns), level_summary(a.levels), a.source]
             for a in arrays]
    sys.stdout.write(_aligned(rows))
    return 0


def _show(args: argparse.Namespace) -> int:
    from taguchi_tune.doe.arrays import get_array

    array = get_array(args.name)
    header = ["run"] + [f"C{j + 1}" for j in range(array.columns)]
    body = [[str(i + 1)] + [str(v) for v in row] for i, row in enumerate(array.matrix.tolist())]
    if args.csv:
        writer = csv.writer(sys.stdout, lineterminator="\n")
        writer.writerow(header)
        writer.writerows(body)
    else:
        sys.stdout.write(f"{array.name}: {array.runs} runs, {array.columns} columns\n")
        sys.stdout.write(_aligned([header] + body, right=True))
    return 0
