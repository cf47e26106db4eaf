"""Whether the initial and the final gains of an axis let it come to rest.

A backend that logs every servo period reports, per experiment, ``rest_swing`` (the
following error's peak-to-peak in the second half of the command's standstills) and
``not_at_rest`` (what oscillates there is at least a quarter of the run's largest error:
:mod:`taguchi_tune.control.rest`). The paper's index y, read every 50 ms, does not see an
oscillation near 20 Hz: a strategy can end on gains that hold the axis in a limit cycle with a
good S/N. The summary document (``initial_rest`` / ``final_rest`` per axis), ``run``'s and
``status``'s table and the report say so; with ``[safety] not_at_rest = "trip"`` the loop stores
such an experiment as a trip (:func:`rest_trip`), which every strategy steers away from
(docs/campaigns.md, "Coming to rest").
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from taguchi_tune.backends.base import ExperimentOutcome
from taguchi_tune.campaign._records import ExperimentRecord

__all__ = ["rest_note", "rest_of_gains", "rest_trip"]


def _of_axis(record: ExperimentRecord, axis: str, key: str) -> Any:
    """An axis's own metric (``"X.rest_swing"``), the run's for a one-axis run."""
    metrics = record.metrics
    if f"{axis}.{key}" in metrics:
        return metrics[f"{axis}.{key}"]
    return metrics.get(key) if len(record.request.axes) == 1 else None


def rest_of_gains(records: Sequence[ExperimentRecord], axis: str,
                  gains: Mapping[str, Mapping[str, float]]) -> dict[str, Any] | None:
    """``{"checked", "not_at_rest", "largest_swing"}`` over the finished experiments of the
    store that ran ``gains`` (every axis of the measurement, so a machine run is matched as a
    whole) and checked ``axis``'s rest; ``None`` when none did (a backend without servo
    traces, or moves without a standstill of 0.1 s)."""
    checked, restless, largest = 0, 0, 0.0
    for r in records:
        if r.status != "done" or axis not in r.request.axes:
            continue
        if not r.ran(gains):
            continue
        swing = _of_axis(r, axis, "rest_swing")
        if not isinstance(swing, int | float):
            continue
        checked += 1
        restless += bool(_of_axis(r, axis, "not_at_rest"))
        largest = max(largest, float(swing))
    if not checked:
        return None
    return {"checked": checked, "not_at_rest": restless, "largest_swing": largest}


def rest_note(axis: str, label: str, doc: Mapping[str, Any] | None,
              unit: str = "") -> str:
    """One line when some experiments of the ``label`` ("initial", "final") gains did not come
    to rest, empty otherwise: ``M2 final gains: 3 of 3 experiments do not come to rest ...``."""
    if not doc or not doc.get("not_at_rest"):
        return ""
    swing = f"{float(doc['largest_swing']):.4g}" + (f" {unit}" if unit else "")
    return (f"{axis} {label} gains: {doc['not_at_rest']} of {doc['checked']} experiments do not "
            f"come to rest (the following error still swings up to {swing} with the command "
            "standing still: a limit cycle, or a stop that has not died out, which the index y "
            "may not see)")


def rest_trip(outcome: ExperimentOutcome, axes: Sequence[str] = (), unit: str = ""
              ) -> ExperimentOutcome:
    """A finished experiment whose axis (or one of whose ``axes``) did not come to rest, as a
    trip: no response, the backend's metrics kept (``y_partial`` the index it measured), the
    axes and the swing in its message; any other outcome as it is (docs/campaigns.md, "Coming
    to rest")."""
    metrics = outcome.metrics
    if outcome.status != "done" or not metrics.get("not_at_rest"):
        return outcome
    named = sorted({k.rsplit(".", 1)[0] for k, v in metrics.items()
                    if k.endswith(".not_at_rest") and v})
    swing = max([float(metrics[f"{a}.rest_swing"]) for a in named]
                or [float(metrics["rest_swing"])])
    if not named and len(axes) == 1:  # a one-axis run's metrics are not prefixed
        named = [axes[0]]
    where = f"{', '.join(named)} " if named else ""
    partial = outcome.y if outcome.y is not None else (
        float(np.mean(list(outcome.y_axes.values()))) if outcome.y_axes else None)
    extra: dict[str, Any] = {"trip_axis": named[0]} if named else {}
    if partial is not None and "y_partial" not in metrics:
        extra["y_partial"] = partial
    return ExperimentOutcome(
        status="tripped", metrics={**metrics, **extra}, traces=outcome.traces,
        message=f"{where}not at rest: the following error swings {swing:.4g}"
                f"{' ' + unit if unit else ''} with the command standing still "
                "([safety] not_at_rest = \"trip\")")
