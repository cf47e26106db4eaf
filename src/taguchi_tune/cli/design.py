"""``taguchi-tune design FILE.toml``: the run sheet of a crossed Taguchi design."""

from __future__ import annotations

import argparse
import sys

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``design`` command."""
    p = sub.add_parser(
        "design",
        help="run sheet of a design file (inner array x noise, physical values)",
        description="Build the run sheet of a design file: the inner orthogonal array of the "
        "controllable factors crossed with the noise conditions, with physical values.",
    )
    p.add_argument("file", help="design file (TOML)")
    p.add_argument("-o", "--output", help="write the sheet to this CSV file instead of stdout")
    p.add_argument("--force", action="store_true",
                   help="replace an existing output file that is not a CSV file")
    p.add_argument(
        "--layout",
        choices=["long", "wide"],
        default="long",
        help="long: one line per experiment in execution order (default); wide: one row per "
        "inner run with a y column per noise condition, ready for `taguchi-tune analyze`",
    )
    p.add_argument("--randomize", action="store_true", default=None,
                   help="randomize the execution order (long layout)")
    p.add_argument("--seed", type=int, default=None, help="seed of the randomized order")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    from taguchi_tune.doe.design import DesignSpec, design_from_spec
    from taguchi_tune.errors import InputError
    from taguchi_tune.io.output import guard_output, write_text
    from taguchi_tune.io.tomlfile import load_toml, validate_model

    if args.output:  # refused before any work, and nothing written
        guard_output(args.output, (".csv",), inputs=[args.file], force=args.force)
    doc = load_toml(args.file)
    spec = validate_model(DesignSpec, doc)
    try:
        design = design_from_spec(spec)
    except InputError as exc:  # no array holds the factors (and their interactions) as asked
        if exc.where is not None:
            raise
        key = "interactions" if "interaction" in exc.detail else "array"
        raise InputError(exc.detail, doc.where(("design", key))) from None
    if args.layout == "wide":
        table = design.wide_table()
    else:
        randomize = spec.design.randomize if args.randomize is None else args.randomize
        seed = spec.design.seed if args.seed is None else args.seed
        table = design.run_sheet(randomize=randomize, seed=seed)
    text = table.to_csv(index=False, lineterminator="\n")
    if args.output:
        out = write_text(args.output, text, "csv", inputs=[args.file], force=args.force)
        a = design.assignment
        print(
            f"{out}: {len(table)} lines; {a.array.name}, "
            f"{design.inner_runs} inner runs x {len(design.noise_conditions)} noise conditions"
            f" x {design.replicates} replicates",
            file=sys.stderr,
        )
    else:
        sys.stdout.write(text)
    return 0
