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
import threading
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from taguchi_tune.control.factors import Factor
from taguchi_tune.errors import InputError
from taguchi_tune.tuning.base import Candidate, Gains, History, Measured, Measurement, StudySpec
from taguchi_tune.tuning.penalty import penalty_value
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


class _Rows:
    """One batch's (or the start's) scoring that does not depend on the rest of the history.

    A row measured at every noise level on every axis has an objective of its own; a row with a
    missing response is scored against the study's worst response per axis, which the later
    batches can move, so only its per-axis S/N of the complete axes is kept. ``low`` and
    ``high`` are, per axis, the smallest and largest finite ``|y|`` of the batch (what
    :func:`~taguchi_tune.tuning.penalty.penalty_value` reads of the reference).
    """

    __slots__ = ("y", "complete", "sn", "value", "low", "high")

    def __init__(self, spec: StudySpec, rows: Sequence[Mapping[str, Sequence[float]]],
                 axes_y: Mapping[str, np.ndarray | Sequence[float]]) -> None:
        self.y = rows
        self.complete: list[bool] = []
        self.sn: list[list[float | None]] = []
        self.value: list[float | None] = []
        for y in rows:
            per_axis: list[float | None] = []
            for a in spec.axes:
                arr = np.array(y[a], dtype=float)
                per_axis.append(spec.sn_of(arr) if np.isfinite(arr).all() else None)
            whole = [v for v in per_axis if v is not None]
            self.complete.append(len(whole) == len(per_axis))
            self.sn.append(per_axis)
            self.value.append(float(np.mean(whole)) if len(whole) == len(per_axis) else None)
        self.low: dict[str, float] = {}
        self.high: dict[str, float] = {}
        for a in spec.axes:
            ref = np.abs(np.asarray(axes_y[a], dtype=float).ravel())
            ref = ref[np.isfinite(ref)]
            if ref.size:
                self.low[a], self.high[a] = float(ref.min()), float(ref.max())


class _Memo(threading.local):
    """Scored batches kept by identity, and the last history's evaluations (docs/campaigns.md).

    The campaign loop extends its history by one :class:`Measured` at a time
    (:meth:`History.then`) and every proposal of a peer re-reads all of it; this keeps what a
    batch scores on its own, so a proposal scores only the batches it has not seen. Entries are
    keyed by the object's identity and hold a reference to it (so the identity is not reused
    while the entry lives); a history rebuilt from the store has new objects and is scored
    from scratch, with the same arithmetic, so the same bits. One per thread (a threaded
    worker runs several studies at once); :data:`MEMOISE` ``= False`` turns it off (the tests
    compare both).
    """

    size = 4096

    def __init__(self) -> None:
        self.rows: OrderedDict[int, tuple[object, StudySpec, _Rows]] = OrderedDict()
        # The last history's spec, start and batches (not the history: its trace reader may
        # hold a store), its evaluations and the finite |y| range per axis.
        self.last: tuple[StudySpec, Measurement, tuple[Measured, ...], list[Evaluated],
                         dict[str, tuple[float, float]]] | None = None

    def clear(self) -> None:
        """Forget everything."""
        self.rows.clear()
        self.last = None

    def scored(self, spec: StudySpec, owner: Measured | Measurement) -> _Rows:
        """The batch-local scoring of ``owner`` (a batch, or the start)."""
        entry = self.rows.get(id(owner)) if MEMOISE else None
        if entry is not None and entry[0] is owner and entry[1] is spec:
            self.rows.move_to_end(id(owner))
            return entry[2]
        if isinstance(owner, Measured):
            rows: Sequence[Mapping[str, Sequence[float]]] = [
                {a: owner.y[a][r] for a in spec.axes} for r in range(len(owner.batch.candidates))]
            scored = _Rows(spec, rows, owner.y)
        else:
            scored = _Rows(spec, [owner.y], owner.y)
        if MEMOISE:
            self.rows[id(owner)] = (owner, spec, scored)
            if len(self.rows) > self.size:
                self.rows.popitem(last=False)
        return scored


#: Whether strategies keep what they derived from a history for the next, longer one (the
#: scoring here, the peers' replays); off, every proposal derives everything from scratch.
#: The results are the same bits either way (tests/tuning/test_peer_replay.py).
MEMOISE = True

_MEMO = _Memo()


def _penalties(spec: StudySpec, ranges: Mapping[str, tuple[float, float]]) -> dict[str, float]:
    """Per axis, what a missing response counts as, given the study's finite ``|y|`` range."""
    # penalty_value reads only the smallest and largest finite magnitude of its reference, so
    # the pair stands for every response measured; with nothing measured the rule of a
    # reference of ones (the objective must stay finite) applies.
    return {a: penalty_value(np.array(ranges[a]) if a in ranges else np.ones(1), spec.sn)
            for a in spec.axes}


def _merge(ranges: dict[str, tuple[float, float]], scored: _Rows) -> None:
    for a, hi in scored.high.items():
        lo = scored.low[a]
        if a in ranges:
            ranges[a] = (min(ranges[a][0], lo), max(ranges[a][1], hi))
        else:
            ranges[a] = (lo, hi)


def _evaluated(spec: StudySpec, scored: _Rows, gains: Sequence[Gains], b: int,
               penalty: Mapping[str, float]) -> list[Evaluated]:
    out = []
    for r, g in enumerate(gains):
        value = scored.value[r]
        if value is None:
            sn = []
            for a, s in zip(spec.axes, scored.sn[r], strict=True):
                if s is None:
                    arr = np.array(scored.y[r][a], dtype=float)
                    arr[~np.isfinite(arr)] = penalty[a]
                    s = spec.sn_of(arr)
                sn.append(s)
            value = float(np.mean(sn))
        out.append(Evaluated(g, value, scored.complete[r], b, r))
    return out


def evaluations(history: History) -> list[Evaluated]:
    """Every candidate measured in the study (the start first), with its penalised objective.

    A missing response counts as :func:`~taguchi_tune.tuning.penalty.penalise` says against
    every response of its axis measured in the study so far (docs/campaigns.md, "Trips").
    Batches already scored in this process are not scored again (:class:`_Memo`): the
    objective is a pure function of the history either way, bit for bit.
    """
    spec = history.spec
    memo = _MEMO
    last = memo.last if MEMOISE else None
    done: list[Evaluated] = []
    ranges: dict[str, tuple[float, float]] = {}
    seen = 0
    if (last is not None and last[0] is spec and last[1] is history.start
            and len(last[2]) <= len(history.batches)
            and all(x is y for x, y in zip(last[2], history.batches, strict=False))):
        seen, done, ranges = len(last[2]), last[3], dict(last[4])
    new = [memo.scored(spec, m) for m in history.batches[seen:]]
    if seen == 0:
        start = memo.scored(spec, history.start)
        _merge(ranges, start)
    for scored in new:
        _merge(ranges, scored)
    penalty = _penalties(spec, ranges)
    if seen and last is not None and _penalties(spec, last[4]) == penalty:
        out = list(done)  # the penalty did not move: the earlier objectives stand
    else:
        out = _evaluated(spec, memo.scored(spec, history.start), [history.start.gains], -1,
                         penalty)
        for b, m in enumerate(history.batches[:seen]):
            out += _evaluated(spec, memo.scored(spec, m), [c.gains for c in m.batch.candidates],
                              b, penalty)
    for b, (m, scored) in enumerate(zip(history.batches[seen:], new, strict=True), seen):
        out += _evaluated(spec, scored, [c.gains for c in m.batch.candidates], b, penalty)
    if MEMOISE:
        memo.last = (spec, history.start, history.batches, out, ranges)
    return list(out)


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
    """Experiments spent after the baseline: the batches' and the identification moves'."""
    n = len(history.spec.noise_levels)
    return history.identification_runs + sum(len(m.batch.candidates) * n
                                                  for m in history.batches)
