"""Reading the experiment table that ``taguchi-tune analyze`` takes (docs/design.md Sec. 5).

The CSV has a header row, then one row per run:

- an optional ``run`` column (integer run labels);
- factor columns, holding level codes 1..k or physical values;
- response columns (replicates / noise levels), by default every column whose name starts
  with ``y``; ``responses=`` selects them explicitly;
- the factors are, by default, every other column (``factors=`` selects them).

How a factor column is read (``levels=``):

- ``"codes"``: the values must be the consecutive integers 1..k (a 0 or a gap is "level code
  out of range");
- ``"values"``: physical values, mapped to codes 1..k in ascending order; those values become
  the factor's level values (the analysis then interpolates numeric three-level factors);
- ``"auto"`` (default): if every factor column holds integers 0..9 the file holds codes
  (codes never exceed 9 in the standard arrays), otherwise every factor column holds
  physical values (a user types one or the other; a code column read as values keeps its
  codes).

Every error is an :class:`~taguchi_tune.errors.InputError` naming the file, the line and the
column. The :mod:`csv` module is used (not pandas) so that line numbers are exact.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from taguchi_tune.errors import InputError, location
from taguchi_tune.io.names import check_name
from taguchi_tune.io.values import parse_number

__all__ = ["ExperimentTable", "read_experiment_csv"]

_MAX_CODE = 9


@dataclass(frozen=True)
class ExperimentTable:
    """An experiment table read from CSV.

    Attributes
    ----------
    path
        The file it came from.
    runs
        Run labels (the ``run`` column, or 1..N).
    factors
        Factor names, in file order.
    codes
        Factor -> level code (1..k) of each run.
    level_values
        Factor -> physical level values (ascending) for the factors given as values.
    responses
        Response column names.
    y
        Observations, shape ``(runs, responses)``.
    """

    path: str
    runs: tuple[int, ...]
    factors: tuple[str, ...]
    codes: dict[str, npt.NDArray[np.int_]]
    level_values: dict[str, tuple[float, ...]]
    responses: tuple[str, ...]
    y: npt.NDArray[np.float64]

    def as_columns(self) -> dict[str, npt.NDArray[np.float64] | npt.NDArray[np.int_]]:
        """Column mapping for :func:`taguchi_tune.doe.analysis.analyze` (``run`` included)."""
        cols: dict[str, npt.NDArray[np.float64] | npt.NDArray[np.int_]] = {
            "run": np.asarray(self.runs, dtype=int)
        }
        cols.update(self.codes)
        for j, name in enumerate(self.responses):
            cols[name] = self.y[:, j]
        return cols


def _read_rows(path: Path) -> tuple[list[str], int, list[tuple[int, list[str]]]]:
    name = str(path)
    if not path.exists():
        raise InputError("no such file", location(file=name))
    if path.is_dir():
        raise InputError("is a directory, not a CSV file", location(file=name))
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            header: list[str] | None = None
            header_line = 1
            rows: list[tuple[int, list[str]]] = []
            for fields in reader:
                if not fields or all(not f.strip() for f in fields):
                    continue  # blank lines carry nothing
                if header is None:
                    header = [f.strip() for f in fields]
                    header_line = reader.line_num
                    continue
                rows.append((reader.line_num, [f.strip() for f in fields]))
    except UnicodeDecodeError:
        raise InputError("not a UTF-8 text file", location(file=name)) from None
    except csv.Error as exc:
        raise InputError(f"bad CSV: {exc}", location(file=name)) from None
    if header is None:
        raise InputError("the file is empty (expected a header row)", location(file=name))
    for j, col in enumerate(header):
        if not col:
            raise InputError(f"column {j + 1} of the header has no name",
                             location(file=name, line=header_line))
        check_name(col, "column name", location(file=name, line=header_line))
        if header.index(col) != j:
            raise InputError("duplicate column name", location(file=name, line=header_line,
                                                                 column=col))
    if not rows:
        raise InputError("no data rows after the header", location(file=name))
    return header, header_line, rows


def _number(text: str, file: str, line: int, column: str, what: str) -> float:
    where = location(file=file, line=line, column=column)
    if text == "" or text.upper() in ("NA", "NAN"):
        raise InputError(f"missing value ({what})", where)
    try:
        return parse_number(text, what, where)
    except InputError as exc:
        if "not a number" in exc.detail:  # the historical wording, kept for scripts
            raise InputError(f"not a number: {text!r} ({what})", where) from None
        raise


def _select(header: list[str], names: Sequence[str] | None, default: list[str], what: str,
            file: str, line: int) -> list[str]:
    if names is None:
        return default
    for n in names:
        if n not in header:
            raise InputError(f"unknown {what} {n!r}; the columns are {', '.join(header)}",
                             location(file=file, line=line, column=n))
    return list(names)


def read_experiment_csv(
    path: str | Path,
    factors: Sequence[str] | None = None,
    responses: Sequence[str] | None = None,
    levels: str = "auto",
) -> ExperimentTable:
    """Read an ``analyze`` CSV (layout and rules in the module docstring).

    Parameters
    ----------
    path
        The CSV file.
    factors
        Factor columns (default: every column that is neither ``run`` nor a response).
    responses
        Response columns (default: the columns whose names start with ``y``).
    levels
        ``"auto"``, ``"codes"`` or ``"values"``: how factor columns are read.

    Returns
    -------
    ExperimentTable

    Raises
    ------
    InputError
        Missing file, empty file, unknown column, missing or non-numeric value, level code
        out of range — naming the file, line and column.
    """
    if levels not in ("auto", "codes", "values"):
        raise InputError(f"levels must be auto, codes or values, not {levels!r}")
    p = Path(path)
    file = str(path)
    header, hline, rows = _read_rows(p)
    for line, fields in rows:
        if len(fields) != len(header):
            if len(fields) < len(header):
                raise InputError("missing value (the row has fewer fields than the header)",
                                 location(file=file, line=line, column=header[len(fields)]))
            raise InputError(f"the row has {len(fields)} fields, the header {len(header)}",
                             location(file=file, line=line))
    resp = _select(header, responses, [h for h in header if h.startswith("y")], "response",
                   file, hline)
    if not resp:
        raise InputError("no response columns (names starting with 'y'); use --responses",
                         location(file=file, line=hline))
    fac = _select(header, factors, [h for h in header if h != "run" and h not in resp],
                  "factor", file, hline)
    overlap = [f for f in fac if f in resp or f == "run"]
    if overlap:
        raise InputError("a column cannot be both a factor and a response (or the run label)",
                         location(file=file, line=hline, column=overlap[0]))
    if not fac:
        raise InputError("no factor columns", location(file=file, line=hline))
    idx = {h: j for j, h in enumerate(header)}
    lines = [line for line, _ in rows]

    runs: list[int] = []
    if "run" in idx:
        for line, fields in rows:
            v = _number(fields[idx["run"]], file, line, "run", "run label")
            if v != int(v):
                raise InputError("run labels must be integers",
                                 location(file=file, line=line, column="run"))
            runs.append(int(v))
    else:
        runs = list(range(1, len(rows) + 1))

    y = np.array([[_number(fields[idx[r]], file, line, r, "response") for r in resp]
                  for line, fields in rows], dtype=float)

    raw = {f: np.array([_number(fields[idx[f]], file, line, f, "factor level")
                        for line, fields in rows], dtype=float) for f in fac}
    small_ints = all(bool(np.all(c == np.round(c))) and c.min() >= 0 and c.max() <= _MAX_CODE
                     for c in raw.values())
    # auto: a file holds either level codes (every factor column small integers) or values.
    as_codes = levels == "codes" or (levels == "auto" and small_ints)
    codes: dict[str, npt.NDArray[np.int_]] = {}
    values: dict[str, tuple[float, ...]] = {}
    for f, col in raw.items():
        if as_codes:
            codes[f] = _codes(col, f, file, lines, auto=levels == "auto")
        else:
            distinct = np.unique(col)
            if distinct.size < 2:
                raise InputError("a factor needs at least 2 levels",
                                 location(file=file, line=lines[0], column=f))
            codes[f] = np.searchsorted(distinct, col).astype(int) + 1
            values[f] = tuple(float(v) for v in distinct)
    return ExperimentTable(path=file, runs=tuple(runs), factors=tuple(fac), codes=codes,
                           level_values=values, responses=tuple(resp), y=y)


def _codes(col: npt.NDArray[np.float64], f: str, file: str, lines: list[int],
           auto: bool) -> npt.NDArray[np.int_]:
    rule = "level codes must be consecutive integers 1..k"
    if auto:
        rule += "; physical values: use --levels values"
    if not np.all(col == np.round(col)):
        i = int(np.argmax(col != np.round(col)))
        raise InputError(f"level code {col[i]:g} is not an integer ({rule})",
                         location(file=file, line=lines[i], column=f))
    c = col.astype(int)
    present = sorted(set(c.tolist()))
    k = present[-1]
    missing = sorted(set(range(1, k + 1)) - set(present))
    bad = [v for v in present if v < 1] + ([v for v in present if v > min(missing)]
                                           if missing else [])
    if bad:
        i = int(np.argmax(np.isin(c, bad)))
        gap = f", level {missing[0]} never occurs" if missing else ""
        raise InputError(f"level code {c[i]} out of range{gap} ({rule})",
                         location(file=file, line=lines[i], column=f))
    if k < 2:
        raise InputError("a factor needs at least 2 levels",
                         location(file=file, line=lines[0], column=f))
    return c
