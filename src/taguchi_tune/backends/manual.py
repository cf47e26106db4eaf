"""The manual backend: a run sheet for a person, measured values read back (ask / tell).

For rigs that no program drives, a person sets the gains, runs the move and measures the index y
(Lee & Kim 2000, section 3) for every row of a CSV *run sheet*. The flow (docs/backends.md):

1. The engine asks for a batch; :meth:`ManualBackend.iter_results` yields the outcomes already
   in the sheet and, for the rest, writes the sheet (one row per experiment and axis, with an
   empty ``y`` column) and raises :class:`MeasurementsNeeded`. The engine records what it got
   and stops cleanly.
2. The person fills in ``y`` (and ``status`` = ``tripped`` / ``failed`` with a ``note`` when a
   run could not be measured) and runs ``taguchi-tune resume STORE``.
3. The engine asks for the same (still pending) experiments; now they are measured.

A sheet that holds none of the requested keys (the previous batch's, fully measured and
recorded) is kept as ``NAME.1.csv``, ``NAME.2.csv``, ... and a new one written.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict

from taguchi_tune.backends.base import (
    NO_MEASUREMENT,
    ExperimentBackend,
    ExperimentOutcome,
    ExperimentRequest,
)
from taguchi_tune.backends.registry import BackendContext, register
from taguchi_tune.backends.traces import describe_traces
from taguchi_tune.errors import InputError, RuntimeFailure, location
from taguchi_tune.io.names import file_stem, resolve_from

__all__ = ["ManualBackend", "MeasurementsNeeded", "read_measurements", "sheet_keys", "write_sheet"]

_DONE = ("", "ok", "done")
_NOT_MEASURED = NO_MEASUREMENT


class MeasurementsNeeded(RuntimeFailure):
    """Some experiments wait for a person to measure them: fill in the sheet, then resume.

    Attributes
    ----------
    sheet_path : pathlib.Path
        The run sheet to fill in.
    keys : tuple of str
        The experiments without a measurement.

    Parameters
    ----------
    sheet_path, keys
        As the attributes.
    stray
        Filled rows whose key is in none of the requests (mentioned in the message).
    """

    def __init__(self, sheet_path: Path, keys: Sequence[str], stray: int = 0) -> None:
        self.sheet_path = sheet_path
        self.keys = tuple(keys)
        note = (
            f" ({stray} filled row(s) match no experiment of this batch: already recorded, "
            "or a mistyped key?)"
            if stray
            else ""
        )
        super().__init__(
            f"{len(self.keys)} experiment(s) need measurements: fill in the y column of "
            f"{sheet_path}, then resume the campaign{note}"
        )
        self.hint = "taguchi-tune resume STORE"


def _sheet_columns(requests: Sequence[ExperimentRequest]) -> list[str]:
    # Factor columns in the order the requests name them (the campaign file's order).
    gains = list(dict.fromkeys(g for r in requests for a in r.axes for g in r.gains[a]))
    noise: dict[str, None] = {}
    for request in requests:
        noise.update(dict.fromkeys(request.noise))
    return ["key", "axis", "mode", *gains, *noise, "y", "status", "note"]


def write_sheet(
    path: str | Path,
    requests: Sequence[ExperimentRequest],
    keep: Mapping[tuple[str, str], Mapping[str, str]] | None = None,
    extra_rows: Sequence[Mapping[str, str]] = (),
) -> Path:
    """Write a run sheet: one row per experiment and axis, ``y``/``status``/``note`` blank.

    Parameters
    ----------
    path
        The CSV file to (over)write.
    requests
        The experiments to measure.
    keep
        ``(key, axis) -> {"y": ..., "status": ..., "note": ...}`` values to carry over.
    extra_rows
        Rows of other experiments to keep at the end, as read (a person's entries are never
        dropped).

    Raises
    ------
    InputError
        When the sheet may not be written (:func:`taguchi_tune.io.output.check_output`: its
        folder does not exist, it is a store, or an existing file that is not a CSV file).
    """
    from taguchi_tune.io.output import atomic_output, check_output

    sheet = check_output(path, "csv")
    columns = _sheet_columns(requests)
    with atomic_output(sheet) as handle:  # a person's file is never left half-written
        writer = csv.DictWriter(handle, fieldnames=columns, restval="", extrasaction="ignore")
        writer.writeheader()
        for request in requests:
            for axis in request.axes:
                row: dict[str, Any] = {"key": request.key, "axis": axis, "mode": request.mode}
                row.update({g: f"{v:g}" for g, v in request.gains[axis].items()})
                row.update({n: f"{v:g}" for n, v in request.noise.items()})
                row.update((keep or {}).get((request.key, axis), {}))
                writer.writerow(row)
        for extra in extra_rows:
            writer.writerow(dict(extra))
    return sheet


def _rows(path: Path) -> Iterator[tuple[int, dict[str, str], str]]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError("run sheet not found", location(str(path))) from None
    except UnicodeDecodeError:
        raise InputError("run sheet is not UTF-8 text", location(str(path))) from None
    header = text.split("\n", 1)[0]
    # Spreadsheets in decimal-comma locales save with ';' between fields.
    delimiter = ";" if ";" in header and "," not in header else ","
    reader = csv.DictReader(text.splitlines(), delimiter=delimiter)
    fields = [f.strip() for f in reader.fieldnames or []]
    for required in ("key", "y"):
        if required not in fields:
            raise InputError(f"run sheet has no '{required}' column", location(str(path), 1))
    reader.fieldnames = fields
    for raw in reader:
        row = {k: (v or "").strip() for k, v in raw.items() if k is not None}
        if any(row.values()):
            yield reader.line_num, row, delimiter


def sheet_keys(path: str | Path) -> set[str]:
    """The experiment keys a run sheet holds (no validation of the measurements)."""
    return {row.get("key", "") for _, row, _ in _rows(Path(path))}


def read_measurements(
    path: str | Path,
    requests: Sequence[ExperimentRequest] | None = None,
    require_all: bool = False,
    ignore_unknown: bool = False,
) -> dict[str, ExperimentOutcome]:
    """Parse a filled run sheet into ``{key: outcome}`` for the experiments measured.

    Parameters
    ----------
    path
        The run sheet.
    requests
        When given, every key and axis must belong to these requests.
    require_all
        Treat a blank ``y`` as an error instead of "not measured yet".
    ignore_unknown
        Skip the rows whose key is not among ``requests`` instead of raising.

    Raises
    ------
    InputError
        Naming the file, line and column: unknown key or axis, duplicate row, non-numeric,
        non-finite or negative y (the index y is a sum of absolute errors), an unknown status,
        or a blank y in an experiment whose other axes are measured.
    """
    sheet = Path(path)
    known = {r.key: r for r in requests} if requests is not None else None
    rows: dict[str, dict[str, tuple[int, str, float | None, str]]] = {}
    for line, row, delimiter in _rows(sheet):
        key, axis = row.get("key", ""), row.get("axis", "")
        if not key:
            raise InputError("key is empty", location(str(sheet), line, "key"))
        if known is not None:
            if key not in known and ignore_unknown:
                continue
            if key not in known:
                raise InputError(
                    f"unknown experiment key {key!r}", location(str(sheet), line, "key")
                )
            axes = known[key].axes
            if not axis and len(axes) == 1:
                axis = axes[0]
            if axis not in axes:
                raise InputError(
                    f"axis {axis!r} is not run in experiment {key}",
                    location(str(sheet), line, "axis"),
                )
        status = row.get("status", "").lower()
        if status not in _DONE + _NOT_MEASURED:
            raise InputError(
                f"unknown status {status!r} (use ok, tripped or failed, or leave it blank)",
                location(str(sheet), line, "status"),
            )
        y = _parse_y(row.get("y", ""), delimiter, location(str(sheet), line, "y"))
        if y is None and require_all and status in _DONE:
            raise InputError(f"missing y for experiment {key}", location(str(sheet), line, "y"))
        axis_rows = rows.setdefault(key, {})
        if axis in axis_rows:
            raise InputError(
                f"experiment {key} axis {axis or '-'} appears twice (first on line "
                f"{axis_rows[axis][0]})",
                location(str(sheet), line, "key"),
            )
        axis_rows[axis] = (line, status, y, row.get("note", ""))
    return {
        key: outcome
        for key, axis_rows in rows.items()
        if (outcome := _outcome(sheet, key, axis_rows)) is not None
    }


def _parse_y(text: str, delimiter: str, where: str) -> float | None:
    if not text:
        return None
    try:
        value = float(text.replace(",", ".") if delimiter == ";" else text)
    except ValueError:
        raise InputError(f"y is not a number: {text!r}", where) from None
    if not math.isfinite(value):
        raise InputError(f"y must be finite, got {text!r}", where)
    if value < 0:
        raise InputError(f"y must not be negative (the index is a sum of |errors|): {text}", where)
    return value


def _outcome(
    sheet: Path, key: str, axis_rows: Mapping[str, tuple[int, str, float | None, str]]
) -> ExperimentOutcome | None:
    statuses = {status for _, status, _, _ in axis_rows.values()}
    notes = "; ".join(note for _, _, _, note in axis_rows.values() if note)
    for bad in ("tripped", "failed"):
        if bad in statuses:
            return ExperimentOutcome(status=bad, message=notes or f"{bad} (run sheet)")
    values = {axis: y for axis, (_, _, y, _) in axis_rows.items()}
    if all(y is None for y in values.values()):
        return None  # not measured yet
    for axis, (line, _, y, _) in axis_rows.items():
        if y is None:
            raise InputError(
                f"missing y for experiment {key} axis {axis} (its other axes are measured)",
                location(str(sheet), line, "y"),
            )
    if len(values) == 1:
        return ExperimentOutcome(status="done", y=next(iter(values.values())), message=notes)
    return ExperimentOutcome(
        status="done", y_axes={a: y for a, y in values.items() if y is not None}, message=notes
    )


class ManualBackend(ExperimentBackend):
    """Experiments run by a person from a CSV run sheet.

    Parameters
    ----------
    sheet_path
        The run sheet the backend writes and reads back (e.g. ``campaign-runsheet.csv``).
    """

    name = "manual"

    def __init__(self, sheet_path: str | Path) -> None:
        self.sheet_path = Path(sheet_path)

    def describe(self) -> dict[str, Any]:
        """Name and run sheet (a sheet holds no traces)."""
        return {"name": self.name, "plant": "experiments run by hand from a run sheet",
                "sheet": str(self.sheet_path), "details": [["run sheet", str(self.sheet_path)]],
                **describe_traces({})}

    def responses(self, mode: str) -> tuple[str, ...] | None:
        """Only ``y``: the run sheet has no other measured column."""
        return ()

    def check(self, requests: Sequence[ExperimentRequest]) -> None:
        """A person cannot be made to enforce a limit: refuse safety limits at planning."""
        for r in requests:
            if r.safety:
                raise InputError(f"the manual backend cannot enforce the safety limit(s) "
                                 f"{', '.join(r.safety)}: set them on the drive and remove "
                                 "them from [safety]", about=("safety",))

    def iter_results(
        self, requests: Sequence[ExperimentRequest]
    ) -> Iterator[tuple[int, ExperimentOutcome]]:
        """Yield the measured outcomes; then, if any are missing, write the sheet and raise.

        Raises
        ------
        MeasurementsNeeded
            After yielding what is measured, when some requests have no measurement yet.
        InputError
            When the filled sheet has a bad row (file, line and column named).
        """
        measured: dict[str, ExperimentOutcome] = {}
        keep: dict[tuple[str, str], dict[str, str]] = {}
        wanted = {r.key for r in requests}
        if self.sheet_path.exists():
            keys = sheet_keys(self.sheet_path)
            if keys and not keys & wanted:
                self._archive()
            else:
                # Rows of other keys were measured and recorded in an earlier run of this batch
                # (or carry a typo): they are skipped here, and counted in the message.
                measured = read_measurements(self.sheet_path, requests, ignore_unknown=True)
                keep = self._values()
        for index, request in enumerate(requests):
            if request.key in measured:
                yield index, measured[request.key]
        missing = [r.key for r in requests if r.key not in measured]
        if missing:
            others: list[dict[str, str]] = []
            if self.sheet_path.exists():
                others = [row for _, row, _ in _rows(self.sheet_path) if row["key"] not in wanted]
            stray = sum(1 for row in others if row.get("y") or row.get("status"))
            write_sheet(self.sheet_path, requests, keep, others)
            raise MeasurementsNeeded(self.sheet_path, missing, stray)

    def _values(self) -> dict[tuple[str, str], dict[str, str]]:
        return {
            (row.get("key", ""), row.get("axis", "")): {
                name: row[name] for name in ("y", "status", "note") if row.get(name)
            }
            for _, row, _ in _rows(self.sheet_path)
        }

    def _archive(self) -> None:
        number = 1
        suffix = self.sheet_path.suffix
        while (target := self.sheet_path.with_suffix(f".{number}{suffix}")).exists():
            number += 1
        self.sheet_path.rename(target)


class ManualOptions(BaseModel):
    """``[backend] kind = "manual"``: the run sheet (default: ``NAME-runsheet.csv``)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["manual"] = "manual"
    sheet: str | None = None


def _build(options: ManualOptions, context: BackendContext) -> ManualBackend:
    # The campaign's name becomes a file name (sanitised); a sheet path from the campaign file
    # stays inside the campaign's folder unless it is absolute.
    sheet = options.sheet or f"{file_stem(context.campaign)}-runsheet.csv"
    try:
        path = resolve_from(context.base_dir, sheet)
    except InputError as exc:
        raise InputError(exc.detail, about=("backend", "sheet")) from None
    # The sheet is written when the first batch waits for a person: a folder that does not
    # exist is found now, before the store is created, not after the baseline was planned.
    if not path.parent.is_dir():
        what = "is not a folder" if path.parent.exists() else "does not exist"
        raise InputError(f"the run sheet's folder {path.parent} {what} (create it first)",
                         about=("backend", "sheet"))
    return ManualBackend(path)


register("manual", ManualOptions, _build, "a person runs each experiment from a CSV run sheet")
