"""Experiments without a measurement, named: which tripped or failed, where and why.

Every output that shows a penalised S/N (:mod:`taguchi_tune.tuning.penalty`) says which
experiments it penalised, at which noise level and for what reason (the backend's own message:
the following error and the limit it crossed, a program's exit status), with these helpers:
``run``'s progress lines, ``status`` (text and JSON), the summary document and the report
(docs/campaigns.md, "Trips").
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from taguchi_tune.backends.base import NO_MEASUREMENT
from taguchi_tune.campaign._records import ExperimentRecord, StageRecord

__all__ = ["Trip", "describe_trips", "noise_text", "stage_trips", "trips_in",
           "trips_of_measurement"]

#: The statuses of an experiment that ran and gave no measurement.
MISSING = NO_MEASUREMENT

#: A backend's message is cut to this many characters in one-line summaries.
_MESSAGE_CHARS = 140


@dataclass(frozen=True)
class Trip:
    """One experiment that ran and gave no measurement (tripped or failed)."""

    key: str
    status: str
    noise: Mapping[str, float]
    message: str
    stage: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON form (``status --json``, the summary document)."""
        out: dict[str, Any] = {"key": self.key, "status": self.status, "noise": dict(self.noise),
                               "message": self.message}
        if self.stage:
            out["stage"] = self.stage
        return out

    @classmethod
    def from_dict(cls, doc: Mapping[str, Any]) -> Trip:
        """Inverse of :meth:`to_dict`."""
        return cls(str(doc.get("key", "")), str(doc.get("status", "tripped")),
                   {str(k): float(v) for k, v in (doc.get("noise") or {}).items()},
                   str(doc.get("message") or ""), str(doc.get("stage") or ""))


def noise_text(noise: Mapping[str, float], units: Mapping[str, str] | None = None) -> str:
    """``feedrate 4000 mm/min`` (the campaign's display unit when it has one)."""
    units = units or {}
    return ", ".join(f"{k} {v:g}" + (f" {units[k]}" if units.get(k) else "")
                     for k, v in noise.items())


def trips_in(records: Iterable[ExperimentRecord], stage: str = "") -> list[Trip]:
    """The tripped and failed experiments among ``records``, in order."""
    return [Trip(r.key, r.status, dict(r.request.noise), r.message or "", stage)
            for r in records if r.status in MISSING]


def stage_trips(stages: Iterable[StageRecord], records: Iterable[ExperimentRecord]
                ) -> dict[int, tuple[int, list[Trip]]]:
    """Per stage id: its number of experiments and its tripped and failed ones (named)."""
    out: dict[int, tuple[int, list[Trip]]] = {}
    names = {s.id: s.name for s in stages}
    by_stage: dict[int, list[ExperimentRecord]] = {i: [] for i in names}
    for r in records:
        by_stage.setdefault(r.stage_id, []).append(r)
    for stage_id, members in by_stage.items():
        out[stage_id] = (len(members), trips_in(members, names.get(stage_id, "")))
    return out


def trips_of_measurement(records: Sequence[ExperimentRecord], axis: str,
                         gains: Mapping[str, Mapping[str, float]], noise_name: str,
                         levels: Sequence[float], y: Sequence[float]) -> list[Trip]:
    """The experiments behind the missing responses of one axis of a measured gain set.

    ``y`` is the axis's response at each of ``levels`` (NaN where none); each missing one is
    the first tripped or failed experiment of the store that ran ``gains`` (every axis of the
    measurement, so a machine run is matched as a whole) at that level.
    """
    out = []
    for level, value in zip(levels, y, strict=False):
        if np.isfinite(value):
            continue
        match = next((r for r in records if r.status in MISSING and axis in r.request.axes
                      and r.request.noise.get(noise_name) == level
                      and r.ran(gains)), None)
        if match is not None:
            out.append(Trip(match.key, match.status, dict(match.request.noise),
                            match.message or ""))
        else:  # pragma: no cover - a store written by another tool
            out.append(Trip("", "tripped", {noise_name: float(level)}, ""))
    return out


def _short(message: str) -> str:
    message = " ".join(message.split())
    return message if len(message) <= _MESSAGE_CHARS else message[:_MESSAGE_CHARS - 1] + "\u2026"


def describe_trips(trips: Sequence[Trip], total: int,
                   units: Mapping[str, str] | None = None) -> str:
    """One line: ``1 of 3 tripped: feedrate 4000 mm/min (following error 3.1 mm > 3 mm)``.

    Experiments at the same noise level with the same status are counted together (``x4``)
    with the first one's reason (``first: ...`` when theirs differ); empty when ``trips`` is
    empty.
    """
    if not trips:
        return ""
    statuses = list(dict.fromkeys(t.status for t in trips))
    head = (f"{len(trips)} of {total} {statuses[0]}" if len(statuses) == 1 else
            f"{len(trips)} of {total} without a measurement ("
            + ", ".join(f"{sum(t.status == s for t in trips)} {s}" for s in statuses) + ")")
    groups: dict[tuple[str, str], list[Trip]] = {}
    for t in trips:
        groups.setdefault((t.status, noise_text(t.noise, units)), []).append(t)
    parts = []
    for (status, where), members in groups.items():
        count = f" x{len(members)}" if len(members) > 1 else ""
        reason = _short(members[0].message)
        if reason and len({m.message for m in members}) > 1:
            reason = f"first: {reason}"  # the others' reasons differ: the report lists them
        label = f"{status} at " if len(statuses) > 1 else ""
        parts.append(f"{label}{where or 'its run'}{count}" + (f" ({reason})" if reason else ""))
    return head + ": " + "; ".join(parts)
