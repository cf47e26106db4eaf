"""Flat exports of a campaign store: one row per experiment, as CSV or JSON (docs/store.md)."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

from taguchi_tune.campaign._records import CampaignRecord, ExperimentRecord, StageRecord
from taguchi_tune.io.names import csv_text
from taguchi_tune.io.output import atomic_output

__all__ = ["flatten", "write_csv", "write_json"]

_LEADING = ("key", "stage_index", "stage_name", "stage_kind", "seq", "status", "y")
_TRAILING = ("attempts", "message", "started_at", "finished_at")


def _scalar(value: Any) -> Any:
    # Flat tables hold scalars; a list or table metric is kept as its JSON text.
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value, sort_keys=True)
    return value


def flatten(record: ExperimentRecord, stage: StageRecord) -> dict[str, Any]:
    """One experiment as a flat row.

    Columns: ``key, stage_index, stage_name, stage_kind, seq, status, y``, then ``y.<axis>``
    (per-axis y), ``axes`` (space separated), ``mode``, ``<axis>.<gain>`` (e.g. ``M5.KP``),
    ``noise.<name>``, ``metric.<name>``, and ``attempts, message, started_at, finished_at``.
    """
    request = record.request
    row: dict[str, Any] = {
        "key": record.key,
        "stage_index": stage.index,
        "stage_name": stage.name,
        "stage_kind": stage.kind,
        "seq": record.seq,
        "status": record.status,
        "y": record.y,
    }
    for axis, value in (record.y_axes or {}).items():
        row[f"y.{axis}"] = value
    row["axes"] = " ".join(request.axes)
    row["mode"] = request.mode
    for axis in request.axes:
        for gain, value in request.gains[axis].items():
            row[f"{axis}.{gain}"] = value
    for name, value in request.noise.items():
        row[f"noise.{name}"] = value
    for name, value in record.metrics.items():
        row[f"metric.{name}"] = _scalar(value)
    row.update(
        attempts=record.attempts,
        message=record.message,
        started_at=record.started_at,
        finished_at=record.finished_at,
    )
    return row


def _columns(rows: list[dict[str, Any]]) -> list[str]:
    seen: dict[str, None] = dict.fromkeys(_LEADING)
    for row in rows:
        for column in row:
            if column not in _TRAILING:
                seen.setdefault(column)
    return [*seen, *_TRAILING]


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """Write ``rows`` as CSV with the union of their columns (blank where a row has none).

    Written atomically; text cells that a spreadsheet would run as formulas are defused
    (:func:`taguchi_tune.io.names.csv_text`).
    """
    columns = _columns(rows)
    with atomic_output(path) as handle:
        writer = csv.DictWriter(handle, fieldnames=[csv_text(c) for c in columns], restval="")
        writer.writeheader()
        for row in rows:
            writer.writerow({csv_text(k): _cell(v) for k, v in row.items()})


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    return csv_text(value) if isinstance(value, str) else value


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    return value


def write_json(
    path: Path,
    campaign: CampaignRecord,
    stages: list[StageRecord],
    rows: list[dict[str, Any]],
) -> None:
    """Write ``{"campaign": ..., "stages": [...], "experiments": [...]}`` as one JSON document."""
    document = {
        "campaign": asdict(campaign),
        "stages": [asdict(stage) for stage in stages],
        "experiments": rows,
    }
    with atomic_output(path) as handle:
        json.dump(_clean(document), handle, indent=2, allow_nan=False)
        handle.write("\n")
