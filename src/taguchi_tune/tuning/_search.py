"""What every peer strategy shares: the search box, the objective, the budget (docs/campaigns.md).

A peer (:mod:`taguchi_tune.tuning.peers`) searches a box of gains — every slot
``(axis, factor)`` between its factor's bounds, or narrower ones from ``[doe1.options]`` — in
coordinates scaled to ``[0, 1]``. Each point it asks for becomes one candidate, rounded onto the
factor's grid (integer or resolution) and clipped to its bounds before the engine sees it, and
measured at every noise level like a row of the Taguchi strategy's array.

The objective a peer maximises is the study's S/N (mean over the axes, Section 4's eta); a
tripped or failed experiment counts as :data:`~taguchi_tune.tuning.penalty.PENALTY_FACTOR`
times the worst response of that axis measured so far in the study (a drive that trips is the
worst outcome; :func:`~taguchi_tune.tuning.penalty.penalise`, the rule every strategy uses), so
the objective is finite and a pure function of the history, as it is for the Taguchi strategy.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from taguchi_tune.control.factors import Factor
from taguchi_tune.errors import InputError
from taguchi_tune.tuning.base import Candidate, Gains, History, Measured, Measurement, StudySpec
from taguchi_tune.tuning.penalty import penalise
from taguchi_tune.tuning.windows import Window

__all__ = ["Box", "Evaluated", "PeerOptions", "Slot", "best_measured", "evaluations", "spent"]

Slot = tuple[str, str]


class PeerOptions(BaseModel):
    """Options every peer understands (``[doe1.options]``); each peer adds its own.

    Parameters
    ----------
    budget
        Experiments the strategy may spend after the study's baseline (each candidate costs
        one experiment per noise level). Default 120: the paper's Design of Experiment I after
        its baseline, 4 stages x (27 + 3) (Section 4).
    bounds
        ``{factor: [low, high]}`` narrower than the factor's bounds, for every axis, or
        ``{"axis.factor": [low, high]}`` for one axis (taken first).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    budget: int = Field(default=120, ge=1)
    bounds: dict[str, tuple[float, float]] | None = None

    @field_validator("bounds")
    @classmethod
    def _ordered(cls, bounds: dict[str, tuple[float, float]] | None
                 ) -> dict[str, tuple[float, float]] | None:
        for name, (low, high) in (bounds or {}).items():
            if not low < high:
                raise ValueError(f"bounds.{name} must be [low, high] with low < high")
        return bounds


class Box:
    """The search box of a study's slots, and the map between it and gains.

    Parameters
    ----------
    windows
        The first window of every slot (gives the slots, their factor's bounds and grid, and
        the step that scales initial simplices and step sizes).
    bounds
        Narrower ``{factor: (low, high)}`` (clipped to the factor's bounds).
    """

    def __init__(self, windows: Mapping[Slot, Window],
                 bounds: Mapping[str, tuple[float, float]] | None = None) -> None:
        self.slots: tuple[Slot, ...] = tuple(windows)
        self.factors: dict[Slot, Factor] = {}
        self.low = np.empty(len(self.slots))
        self.high = np.empty(len(self.slots))
        self.step = np.empty(len(self.slots))
        for i, slot in enumerate(self.slots):
            w = windows[slot]
            f = Factor(w.name, integer=w.integer, lower=w.lower,
                       upper=w.upper if math.isfinite(w.upper) else 1.0e6,
                       resolution=w.resolution)
            lo, hi = f.lower, f.upper
            key = f"{slot[0]}.{w.name}"
            if bounds and (key in bounds or w.name in bounds):
                pair = bounds[key] if key in bounds else bounds[w.name]
                lo, hi = max(lo, pair[0]), min(hi, pair[1])
                if lo >= hi:
                    raise InputError(f"options.bounds.{w.name} leaves no room inside "
                                     f"[{f.lower:g}, {f.upper:g}]")
            self.factors[slot] = f
            self.low[i], self.high[i] = lo, hi
            self.step[i] = (w.levels[-1] - w.levels[0]) / (hi - lo)

    @property
    def dim(self) -> int:
        """Number of slots searched."""
        return len(self.slots)

    def gains(self, u: Sequence[float] | np.ndarray, base: Gains) -> Gains:
        """Gains at scaled point ``u`` (rounded onto the grid, clipped to the box)."""
        out = {a: dict(g) for a, g in base.items()}
        for i, slot in enumerate(self.slots):
            v = self.low[i] + float(np.clip(u[i], 0.0, 1.0)) * (self.high[i] - self.low[i])
            f = self.factors[slot]
            value = min(max(f.clip(v), self.low[i]), self.high[i])
            if f.round(value) != value:
                value = f.clip(value)
            out[slot[0]][slot[1]] = float(value)
        return out

    def point(self, gains: Gains) -> np.ndarray:
        """Scaled coordinates of ``gains`` (may lie outside [0, 1] for gains outside the box)."""
        return np.array([(gains[a][g] - self.low[i]) / (self.high[i] - self.low[i])
                         for i, (a, g) in enumerate(self.slots)])

    def candidate(self, u: Sequence[float] | np.ndarray, base: Gains, label: str) -> Candidate:
        """A :class:`Candidate` at scaled point ``u``."""
        return Candidate(self.gains(u, base), label)


@dataclass(frozen=True)
class Evaluated:
    """One measured candidate: its gains, objective (penalised mean S/N) and completeness."""

    gains: Gains
    value: float
    complete: bool
    batch: int  # index in the history; -1 for the start
    row: int


def _measured(history: History) -> dict[str, np.ndarray]:
    """Every response of each axis measured in the study so far (the penalty's reference)."""
    out = {}
    for axis in history.spec.axes:
        parts = [np.asarray(history.start.y[axis], dtype=float).ravel()]
        parts += [np.asarray(m.y[axis], dtype=float).ravel() for m in history.batches]
        out[axis] = np.concatenate(parts)
    return out


def _value(spec: StudySpec, y: Mapping[str, np.ndarray | Sequence[float]],
           reference: Mapping[str, np.ndarray]) -> float:
    sn = []
    for axis in spec.axes:
        ref = reference[axis]
        if not np.isfinite(ref).any():  # a study where nothing held the axis yet
            ref = np.ones(1)
        arr, _ = penalise(y[axis], spec.sn, ref)
        sn.append(spec.sn_of(arr))
    return float(np.mean(sn))


def evaluations(history: History) -> list[Evaluated]:
    """Every candidate measured in the study (the start first), with its penalised objective."""
    spec = history.spec
    worst = _measured(history)
    out = [Evaluated(history.start.gains, _value(spec, history.start.y, worst),
                     all(np.isfinite(v).all() for v in
                         (np.asarray(y, dtype=float) for y in history.start.y.values())), -1, 0)]
    for b, m in enumerate(history.batches):
        out.extend(_rows(spec, m, b, worst))
    return out


def _rows(spec: StudySpec, m: Measured, b: int,
          worst: Mapping[str, np.ndarray]) -> list[Evaluated]:
    rows = []
    for r, c in enumerate(m.batch.candidates):
        y = {a: m.y[a][r] for a in spec.axes}
        complete = all(np.isfinite(y[a]).all() for a in spec.axes)
        rows.append(Evaluated(c.gains, _value(spec, y, worst), complete, b, r))
    return rows


def best_measured(history: History) -> Measurement:
    """The best fully measured gain set of the study (the start when nothing beat it)."""
    spec = history.spec
    complete = [e for e in evaluations(history) if e.complete]
    best = max(complete, key=lambda e: e.value) if complete else None
    if best is None or best.batch < 0:
        return history.start
    m = history.batches[best.batch]
    return spec.measurement(best.gains, {a: m.y[a][best.row] for a in spec.axes})


def spent(history: History) -> int:
    """Experiments spent after the baseline."""
    n = len(history.spec.noise_levels)
    return sum(len(m.batch.candidates) * n for m in history.batches)
