"""The campaign summary: per-axis S/N increase and mean reduction (the paper's Fig. 14).

The document is the ``demo --json`` / ``status --json`` contract (docs/campaigns.md)::

    {"axes": {"M1": {"initial_gains", "final_gains", "sn_initial", "sn_final",
                     "sn_increase_db", "mean_initial", "mean_final", "mean_reduction_pct",
                     "initial_penalised", "final_penalised", "initial_trips",
                     "final_trips", "initial_rest", "final_rest"}, ...},
     "average_sn_increase_db", "average_mean_reduction_pct", "experiments", "machine_runs",
     "elapsed_s", "complete", "factors", "units", "plant", "problems", ...}

``machine_runs`` counts stored experiments (one run of the machine or of an axis at one noise
level each); ``experiments`` counts axis-experiments, i.e. the responses obtained (a Design of
Experiment II machine run measures every axis). ``reference`` holds published results only when
the campaign file asks for them (``[reference]``). A tripped or failed experiment makes the S/N
and mean of its gain set penalised, never undefined; ``*_penalised`` and ``*_trips`` say which.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from taguchi_tune.campaign._records import ExperimentRecord
from taguchi_tune.campaign.config import CampaignConfig
from taguchi_tune.campaign.procedure import StudyOutcome
from taguchi_tune.campaign.rest import rest_of_gains
from taguchi_tune.campaign.storage import Store
from taguchi_tune.campaign.trips import stage_trips, trips_of_measurement
from taguchi_tune.tuning.base import Measurement, read_decision

__all__ = ["build_summary", "axis_rows"]


def axis_rows(axes: list[str], initial: Measurement, final: Measurement,
              where: tuple[str, Sequence[float]] | None = None,
              records: Sequence[ExperimentRecord] = ()) -> dict[str, Any]:
    """Per-axis table of the initial against the final measurement.

    A measurement with tripped or failed experiments has a penalised S/N and mean
    (:mod:`taguchi_tune.tuning.penalty`); ``initial_penalised`` / ``final_penalised`` count
    them and ``initial_trips`` / ``final_trips`` name them (key, status, noise level, the
    backend's reason), looked up in ``records`` at the noise levels ``where`` gives.
    ``initial_rest`` / ``final_rest`` (where the backend checks it) say how many experiments of
    the gains came to rest (:func:`taguchi_tune.campaign.rest.rest_of_gains`).
    """
    rows = {}
    for a in axes:
        m0, m1 = initial.mean_y(a), final.mean_y(a)
        row: dict[str, Any] = {
            "initial_gains": initial.gains[a],
            "final_gains": final.gains[a],
            "sn_initial": initial.sn[a],
            "sn_final": final.sn[a],
            "sn_increase_db": final.sn[a] - initial.sn[a],
            "mean_initial": m0,
            "mean_final": m1,
            "mean_reduction_pct": 100.0 * (m0 - m1) / m0 if m0 else 0.0,
        }
        if where is not None:
            row["noise"] = {where[0]: list(where[1])}
        for label, m in (("initial", initial), ("final", final)):
            missing = int((~np.isfinite(np.asarray(m.y[a], float))).sum())
            row[f"{label}_penalised"] = missing
            trips = (trips_of_measurement(records, a, m.gains, where[0], where[1], m.y[a])
                     if missing and where is not None else [])
            row[f"{label}_trips"] = [t.to_dict() for t in trips]
            rest = rest_of_gains(records, a, m.gains)
            if rest is not None:
                row[f"{label}_rest"] = rest
        rows[a] = row
    return rows


def _averages(rows: Mapping[str, Mapping[str, Any]]) -> tuple[float | None, float | None]:
    if not rows:  # no axis tuned (a campaign that planned nothing is refused at load)
        return None, None
    return (float(np.mean([r["sn_increase_db"] for r in rows.values()])),
            float(np.mean([r["mean_reduction_pct"] for r in rows.values()])))


def _where(result: StudyOutcome) -> tuple[str, Sequence[float]]:
    spec = result.study.spec
    return spec.noise_name, spec.noise_levels


def _history(stages: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Each stored decision's row (``DecisionRecord.summary_row``)."""
    rows = []
    for s in stages:
        record = read_decision(s)
        if record is not None:
            rows.append(record.summary_row())
    return rows


def build_summary(
    config: CampaignConfig,
    doe1: Mapping[str, StudyOutcome],
    doe2: Mapping[str, StudyOutcome],
    store: Store,
    backend: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Assemble the summary document from the studies' outcomes."""
    doc: dict[str, Any] = {"campaign": config.name, "complete": True}
    records = store.experiments()
    doe1_doc = {}
    for group, result in doe1.items():
        (axis,) = result.study.spec.axes
        row = axis_rows([axis], result.start, result.result, _where(result), records)[axis]
        doe1_doc[axis] = {**row, "group": group, "stages": len(result.stages),
                          "stop": result.stop_reason, "history": _history(result.stages)}
    doc["doe1"] = doe1_doc
    initial = doe2.get("initial")
    layouts = {k: v for k, v in doe2.items() if k != "initial"}
    if initial is not None and layouts:
        axes = config.axis_names
        baseline = initial.start
        start = next(iter(layouts.values())).start
        modes: dict[str, dict[str, Any]] = {}
        for mode, result in layouts.items():
            rows = axis_rows(axes, baseline, result.result, _where(result), records)
            sn_avg, red_avg = _averages(rows)
            modes[mode] = {"average_sn_increase_db": sn_avg, "average_mean_reduction_pct": red_avg,
                           "machine_runs": result.machine_runs, "stages": len(result.stages),
                           "stop": result.stop_reason, "axes": rows}
        best = max(modes, key=lambda m: float(modes[m]["average_sn_increase_db"]))
        doc["doe2"] = {"start": axis_rows(axes, baseline, start, _where(initial), records),
                       "modes": modes,
                       "best_mode": best}
        doc["axes"] = modes[best]["axes"]
        doc["final_from"] = f"DOE-II {best} mode"
    else:
        doc["axes"] = {a: {k: v for k, v in r.items()
                           if k not in ("group", "stages", "history", "stop")}
                       for a, r in doe1_doc.items()}
        doc["final_from"] = "DOE-I"
    sn_avg, red_avg = _averages(doc["axes"])
    doc["average_sn_increase_db"] = sn_avg
    doc["average_mean_reduction_pct"] = red_avg
    doc["factors"] = [{"name": f.name, "integer": f.integer, "bounds": [f.lower, f.upper],
                       "resolution": f.resolution, "unit": f.unit,
                       "description": f.description} for f in config.factor_list]
    doc["quality"] = {"response": config.quality.response, "sn": config.quality.sn}
    described = dict(backend or {})
    doc["plant"] = str(described.get("plant", described.get("name", config.backend.kind)))
    doc["units"] = {**dict(described.get("units") or {}), **config.units}
    if config.reference is not None:
        from taguchi_tune.paper import reference

        doc["reference"] = reference(config.reference.source)
    stages = store.stages()
    trips = stage_trips(stages, records)
    doc["problems"] = [t.to_dict() for s in stages for t in trips[s.id][1]]
    doc["machine_runs"] = len(records)
    doc["experiments"] = sum(len(r.request.axes) for r in records)
    doc["elapsed_s"] = store.campaign().elapsed_s
    return doc
