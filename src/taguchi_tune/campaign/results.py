"""A campaign's result as typed, frozen objects read from its store (docs/api.md).

:class:`CampaignResult` is what :func:`taguchi_tune.tune` and :func:`taguchi_tune.resume`
return, in the spirit of python-control's ``TimeResponseData``: per-axis initial and final gains
with their S/N and mean response (the paper's Fig. 14), the stages with their roles and
decisions, every experiment, and ``.to_pandas()``, ``.plot()`` and ``.report(path)``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.campaign.trips import Trip
from taguchi_tune.tuning.base import DecisionRecord, read_decision

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

__all__ = ["AxisOutcome", "StageOutcome", "ExperimentRow", "CampaignResult", "axis_outcomes"]


@dataclass(frozen=True)
class AxisOutcome:
    """One axis: initial against final gains (the paper's Fig. 14).

    When experiments of the initial or the final gains tripped (or failed), their S/N and mean
    are penalised (docs/campaigns.md, "Trips"): ``initial_penalised`` / ``final_penalised``
    count those experiments and ``initial_trips`` / ``final_trips`` name them; ``noise_levels``
    are the levels each gain set ran at. ``initial_rest`` / ``final_rest``: how many of the
    gains' experiments did not come to rest (:mod:`taguchi_tune.campaign.rest`; ``None``
    where the backend does not check it).
    """

    axis: str
    initial_gains: Mapping[str, float]
    final_gains: Mapping[str, float]
    sn_initial: float
    sn_final: float
    sn_increase_db: float
    mean_initial: float
    mean_final: float
    mean_reduction_pct: float
    initial_penalised: int = 0
    final_penalised: int = 0
    initial_trips: tuple[Trip, ...] = ()
    final_trips: tuple[Trip, ...] = ()
    noise_levels: tuple[float, ...] = ()
    initial_rest: Mapping[str, Any] | None = None
    final_rest: Mapping[str, Any] | None = None


def _float(value: Any) -> float:
    # A store written before trips were penalised holds null for an S/N it could not compute.
    return float(value) if isinstance(value, int | float) else math.nan


def axis_outcomes(summary: Mapping[str, Any] | None) -> dict[str, AxisOutcome]:
    """The per-axis rows of a summary document (``{}`` without one)."""
    rows = (summary or {}).get("axes") or {}
    return {a: AxisOutcome(a, r["initial_gains"], r["final_gains"], _float(r.get("sn_initial")),
                           _float(r.get("sn_final")), _float(r.get("sn_increase_db")),
                           _float(r.get("mean_initial")), _float(r.get("mean_final")),
                           _float(r.get("mean_reduction_pct")),
                           int(r.get("initial_penalised") or 0), int(r.get("final_penalised") or 0),
                           tuple(Trip.from_dict(t) for t in r.get("initial_trips") or ()),
                           tuple(Trip.from_dict(t) for t in r.get("final_trips") or ()),
                           tuple(float(v) for v in
                                 next(iter((r.get("noise") or {}).values()), ())),
                           r.get("initial_rest"), r.get("final_rest"))
            for a, r in rows.items()}


@dataclass(frozen=True)
class StageOutcome:
    """One stored stage: its role, study, parent and the strategy's decision.

    ``decision`` is the strategy's typed record rebuilt from the store
    (:class:`~taguchi_tune.tuning.base.DecisionRecord`; the Taguchi strategy's
    :class:`~taguchi_tune.tuning.taguchi.StageDecision`), ``None`` for a stage without one.
    """

    index: int
    name: str
    role: str
    study: str
    parent: int | None
    status: str
    windows: Mapping[str, list[float]] | None
    decision: DecisionRecord | None

    @property
    def gain_db(self) -> float | None:
        """The S/N the stage gained, when its strategy recorded one."""
        return None if self.decision is None else self.decision.gain_db


@dataclass(frozen=True)
class ExperimentRow:
    """One stored experiment (a run of one axis or the machine at one noise level)."""

    key: str
    stage: int
    axes: tuple[str, ...]
    gains: Mapping[str, Mapping[str, float]]
    noise: Mapping[str, float]
    mode: str
    status: str
    y: float | None
    y_axes: Mapping[str, float] | None
    message: str
    attempts: int
    started_at: str | None
    finished_at: str | None
    metrics: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class CampaignResult:
    """Where a campaign stands, read from its store.

    Attributes
    ----------
    name, store
        The campaign's name and its store file.
    status, complete, failure
        ``"running"``, ``"complete"`` or ``"failed"``; whether it finished; why it failed.
    axes
        Per-axis outcome (empty until the campaign completes).
    average_sn_increase_db, average_mean_reduction_pct
        Their averages (``None`` until complete).
    stages, experiments
        Every stage and every experiment, in order.
    factors, units
        The campaign's factor definitions and display units.
    elapsed_s
        Working time over every process that worked on the campaign.
    summary
        The raw summary document (the ``status --json`` contract), ``None`` until complete.
    """

    name: str
    store: str
    status: str
    complete: bool
    failure: str | None
    axes: Mapping[str, AxisOutcome]
    average_sn_increase_db: float | None
    average_mean_reduction_pct: float | None
    stages: tuple[StageOutcome, ...]
    experiments: tuple[ExperimentRow, ...]
    factors: tuple[Mapping[str, Any], ...]
    units: Mapping[str, str]
    elapsed_s: float
    summary: Mapping[str, Any] | None

    @classmethod
    def from_store(cls, path: str | os.PathLike[str]) -> CampaignResult:
        """Read a store (read-only) into a result."""
        with CampaignStore.open(path, readonly=True) as store:
            record = store.campaign()
            stages = store.stages()
            records = store.experiments()
        index = {s.id: s.index for s in stages}
        summary = record.summary if isinstance(record.summary, Mapping) else None
        complete = record.status == "complete" and summary is not None
        axes = axis_outcomes(summary) if complete else {}
        config = record.config if isinstance(record.config, Mapping) else {}
        described = record.backend if isinstance(record.backend, Mapping) else {}
        return cls(
            name=record.name, store=str(path), status=record.status, complete=complete,
            failure=record.failure, axes=axes,
            average_sn_increase_db=_number(summary, "average_sn_increase_db", complete),
            average_mean_reduction_pct=_number(summary, "average_mean_reduction_pct",
                                               complete),
            stages=tuple(StageOutcome(s.index, s.name, s.kind, s.study, s.parent, s.status,
                                      (s.plan or {}).get("windows")
                                      if isinstance(s.plan, Mapping) else None,
                                      read_decision(s.decision)
                                      if isinstance(s.decision, Mapping) else None)
                         for s in stages),
            experiments=tuple(ExperimentRow(r.key, index[r.stage_id], r.request.axes,
                                            r.request.gains, r.request.noise, r.request.mode,
                                            r.status, r.y, r.y_axes, r.message, r.attempts,
                                            r.started_at, r.finished_at, dict(r.metrics))
                               for r in records),
            factors=tuple({"name": n, **dict(f)} for n, f in (config.get("factors") or {}).items()
                          if isinstance(f, Mapping)),
            units={**dict(described.get("units") or {}), **dict(config.get("units") or {})},
            elapsed_s=record.elapsed_s, summary=summary,
        )

    @property
    def final_gains(self) -> dict[str, dict[str, float]]:
        """``{axis: {factor: value}}`` of the final gains."""
        return {a: dict(o.final_gains) for a, o in self.axes.items()}

    def to_pandas(self) -> pd.DataFrame:
        """One row per experiment and axis: key, stage, axis, gains, noise, status, y, metrics.

        ``metric.<name>`` holds each metric the backend returned (docs/store.md): a per-axis
        one (``{"X": ...}``) as that axis's value, one named ``<axis>.<name>`` of a machine run
        as ``metric.<name>`` of that axis, any other as it is. ``y`` is empty (None) for an
        experiment without a measurement (tripped, failed, pending); its metrics are kept
        (a tripped run's following error at the trip).
        """
        import pandas as pd

        rows = []
        for e in self.experiments:
            for axis in e.axes:
                y = e.y_axes.get(axis) if e.y_axes else e.y
                rows.append({"key": e.key, "stage": e.stage, "axis": axis, "mode": e.mode,
                             **{f"gain.{k}": v for k, v in e.gains.get(axis, {}).items()},
                             **{f"noise.{k}": v for k, v in e.noise.items()},
                             "status": e.status, "y": y if e.status == "done" else None,
                             **_axis_metrics(e.metrics, axis, e.axes),
                             "attempts": e.attempts, "message": e.message})
        return pd.DataFrame(rows)

    def plot(self) -> Figure:
        """S/N at the initial and at the final gains per axis (bars), the paper's Fig. 14a."""
        from matplotlib.figure import Figure

        fig = Figure(figsize=(6.0, 3.0), layout="constrained")
        ax = fig.subplots()
        names = list(self.axes)
        x = range(len(names))
        ax.bar([i - 0.2 for i in x], [self.axes[a].sn_initial for a in names], 0.4,
               label="initial gains")
        ax.bar([i + 0.2 for i in x], [self.axes[a].sn_final for a in names], 0.4,
               label="final gains")
        ax.set_xticks(list(x), names)
        ax.set_ylabel("S/N (dB)")
        ax.set_title(self.name)
        ax.legend()
        return fig

    def report(self, path: str | os.PathLike[str]) -> str:
        """Write the campaign report (HTML, or Markdown for ``.md``); returns its path."""
        from taguchi_tune.report import write_report

        return str(write_report(self.store, path, "md" if str(path).endswith(".md") else "html"))


def _number(summary: Mapping[str, Any] | None, key: str, complete: bool) -> float | None:
    # None also for a stored campaign that planned no experiment (refused at load since).
    value = summary.get(key) if complete and summary else None
    return None if value is None else float(value)


def _axis_metrics(metrics: Mapping[str, Any], axis: str, axes: tuple[str, ...]
                  ) -> dict[str, Any]:
    """``metric.<name>`` columns of one axis of an experiment (see ``to_pandas``)."""
    out: dict[str, Any] = {}
    own = f"{axis}."
    others = tuple(f"{a}." for a in axes if a != axis)
    for name, value in metrics.items():
        if isinstance(value, Mapping):
            if axis in value:
                out[f"metric.{name}"] = value[axis]
        elif name.startswith(own):
            out[f"metric.{name[len(own):]}"] = value
        elif not name.startswith(others) and f"metric.{name}" not in out:
            out[f"metric.{name}"] = value
    return out
