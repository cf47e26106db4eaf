"""The tuning-strategy protocol: history in, next batch (or stop) out (docs/campaigns.md).

In the spirit of Optuna's samplers (``BaseSampler``): a :class:`Strategy` is given the
:class:`History` of one study — where it started and every batch measured so far — and returns
the next :class:`Batch` of candidate gain sets to measure at every noise level, or
:class:`Stop`. A strategy is *pure*: everything it decides follows from the history, so the
engine can rebuild its state from the store after a crash and a resumed campaign ends exactly
like an uninterrupted one. Decisions (why these levels, why adopted or not) are typed records
(:class:`Decision`) that the engine stores on the batch they conclude.

The engine only plans, claims, runs and records; it never knows which strategy runs.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from taguchi_tune.control.factors import Factor
from taguchi_tune.doe.sn import sn_ratio

__all__ = [
    "Gains",
    "Role",
    "Candidate",
    "Batch",
    "Measurement",
    "Measured",
    "History",
    "Decision",
    "Stop",
    "Proposal",
    "Strategy",
    "StudySpec",
]

#: ``axis -> {factor: value}``.
Gains = dict[str, dict[str, float]]

#: What a batch is for: the first measurement of a study, an experiment stage (an array's rows
#: or an optimiser's trials), or the confirmation of a stage's choice (Section 4).
Role = Literal["baseline", "stage", "confirmation", "trial"]


@dataclass(frozen=True)
class Candidate:
    """One gain set to measure at every noise level; ``label`` becomes part of its keys."""

    gains: Gains
    label: str


@dataclass(frozen=True)
class Batch:
    """Candidates to measure, each at every noise level of the study.

    Parameters
    ----------
    role
        What the batch is for.
    name
        For people: ``"DOE-I M5 stage 2"``.
    key
        Prefix of the experiment keys (``"doe1/M5/s2"``): candidate ``c`` at noise level ``j``
        is ``{key}/{c.label}/n{j}``, or ``{key}/n{j}`` for an unlabelled single candidate.
    candidates
        The gain sets, every axis of the study in each.
    plan
        JSON-serialisable description (windows, array, columns) kept in the store.
    parent
        Index in the history of the batch this one follows up (a confirmation's stage).
    """

    role: Role
    name: str
    key: str
    candidates: tuple[Candidate, ...]
    plan: Mapping[str, Any] = field(default_factory=dict)
    parent: int | None = None


@dataclass(frozen=True)
class Measurement:
    """Per-axis responses at each noise level for one gain set, and the per-axis S/N."""

    gains: Gains
    y: Mapping[str, tuple[float, ...]]
    sn: Mapping[str, float]
    penalised: int = 0

    def mean_y(self, axis: str) -> float:
        """Mean of the response over the noise levels."""
        return float(np.mean(self.y[axis]))

    def mean_sn(self) -> float:
        """Mean S/N over the axes (what a multi-axis study maximises)."""
        return float(np.mean(list(self.sn.values())))

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {"gains": self.gains, "y": {a: list(v) for a, v in self.y.items()},
                "sn": dict(self.sn), "penalised": self.penalised}


@dataclass(frozen=True)
class Measured:
    """A batch and what it measured.

    ``y[axis]`` is ``candidates x noise levels``; NaN where an experiment gave no measurement
    (tripped or failed). ``messages`` keeps the failures' own words.
    """

    batch: Batch
    y: Mapping[str, np.ndarray]
    tripped: int = 0
    failed: int = 0
    messages: tuple[str, ...] = ()

    @property
    def missing(self) -> int:
        """Experiments without a measurement."""
        return self.tripped + self.failed


@dataclass(frozen=True)
class StudySpec:
    """What a study tunes: its axes, factors, noise levels, S/N type and experiment mode."""

    name: str
    key: str
    axes: tuple[str, ...]
    factors: tuple[Factor, ...]
    noise_name: str
    noise_levels: tuple[float, ...]
    mode: Literal["axis", "machine"]
    sn: str = "smaller"

    def sn_of(self, y: Sequence[float] | np.ndarray) -> float:
        """S/N of one axis over the noise levels; a missing value makes it ``-inf``."""
        arr = np.asarray(y, dtype=float)
        if not np.all(np.isfinite(arr)):
            return -math.inf
        return float(sn_ratio(arr, self.sn))

    def measurement(self, gains: Gains, y: Mapping[str, Sequence[float]],
                    penalised: int = 0) -> Measurement:
        """A :class:`Measurement` of ``gains`` from per-axis responses over the noise levels."""
        return Measurement(gains={a: dict(gains[a]) for a in self.axes},
                           y={a: tuple(float(v) for v in y[a]) for a in self.axes},
                           sn={a: self.sn_of(y[a]) for a in self.axes}, penalised=penalised)


@dataclass(frozen=True)
class History:
    """One study so far: its spec, where it started, and every measured batch in order."""

    spec: StudySpec
    start: Measurement
    batches: tuple[Measured, ...] = ()

    def then(self, measured: Measured) -> History:
        """This history with one more measured batch."""
        return History(self.spec, self.start, (*self.batches, measured))


@dataclass(frozen=True)
class Decision:
    """A strategy's conclusion about one batch of the history (stored with that batch).

    ``record`` is the typed decision's JSON form (e.g.
    :meth:`taguchi_tune.tuning.taguchi.StageDecision.to_dict`); ``analysis`` the per-axis
    analysis behind it, when there is one.
    """

    batch: int
    record: Mapping[str, Any]
    analysis: Mapping[str, Any] | None = None


@dataclass(frozen=True)
class Stop:
    """The study is over: ``reason`` says why (for people and the store)."""

    reason: str


@dataclass(frozen=True)
class Proposal:
    """What :meth:`Strategy.propose` returns: the next batch or a stop, and new decisions."""

    next: Batch | Stop
    decisions: tuple[Decision, ...] = ()


class Strategy(ABC):
    """A tuning strategy (one registered name, :mod:`taguchi_tune.tuning.registry`).

    Contract (tested for every strategy): :meth:`propose` is a pure function of the history;
    every candidate lies inside its factors' bounds and on their grid (integer, resolution);
    after :class:`Stop`, :meth:`result` names the adopted gains and their measurement — a
    measured gain set, never an unmeasured prediction.
    """

    #: Name used in campaign files and reports.
    name: str = "strategy"

    @abstractmethod
    def propose(self, history: History) -> Proposal:
        """The next batch to measure (or stop), with decisions on batches now concluded."""

    @abstractmethod
    def result(self, history: History) -> Measurement:
        """The adopted gains and their measurement, once :meth:`propose` said stop."""

    def summary(self, history: History) -> dict[str, Any]:
        """Strategy-specific facts for the campaign summary (JSON-serialisable)."""
        return {}
