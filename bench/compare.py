"""The strategy comparison of docs/results.md as a repeatable script (prints JSON).

    python bench/compare.py --json [--study bench/compare.toml] [--workers N] [--figure F]

Equivalent to ``taguchi-tune compare bench/compare.toml --json``; run it again after the plant
model changes and paste the table into docs/results.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from taguchi_tune.cli import main

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--study", default=str(Path(__file__).with_name("compare.toml")))
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--workers", type=int)
    parser.add_argument("--figure")
    parser.add_argument("--out")
    args = parser.parse_args()
    argv = ["compare", args.study, "--quiet"]
    argv += ["--json"] if args.json else []
    argv += ["--workers", str(args.workers)] if args.workers else []
    argv += ["--figure", args.figure] if args.figure else []
    argv += ["--out", args.out] if args.out else []
    sys.exit(main(argv))
