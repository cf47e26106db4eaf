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

import importlib
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, Literal, TypeVar

import numpy as np

from taguchi_tune.control.factors import Factor
from taguchi_tune.doe.sn import sn_ratio
from taguchi_tune.tuning.penalty import penalise

__all__ = [
    "Gains",
    "Role",
    "Candidate",
    "Batch",
    "Measurement",
    "Measured",
    "History",
    "Decision",
    "DecisionRecord",
    "OtherDecision",
    "decision_kind",
    "read_decision",
    "Stop",
    "Proposal",
    "Strategy",
    "StudySpec",
    "TraceSource",
]

#: ``key -> traces`` of one measured experiment (``{"t": ..., "X.command": ...}``, the names of
#: :mod:`taguchi_tune.backends.traces`), or ``None`` when the backend logged none. A strategy
#: that learns from the axis's response (the twin) reads the traces of the experiments of its
#: history through it; the traces are stored, so the strategy stays a function of the history.
#: A finished experiment that logged its servo periods also carries ``servo_period_s`` (one
#: value: its motion time over the periods logged, from the stored metrics), for backends whose
#: traces have no 50 ms time trace ``t`` (LinuxCNC).
TraceSource = Callable[[str], Mapping[str, np.ndarray] | None]


def _no_traces(key: str) -> None:
    return None

#: ``axis -> {factor: value}``.
Gains = dict[str, dict[str, float]]

#: What a batch is for: the first measurement of a study, an experiment stage (an array's rows
#: or an optimiser's trials), the confirmation of a stage's choice (Section 4), or the
#: identification moves run after the baseline for the twin (docs/twin.md §6).
Role = Literal["baseline", "stage", "confirmation", "trial", "identification"]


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
    note
        One line for people, printed when the batch starts (why this batch: e.g. the twin's
        fallback to the Taguchi rule and its reason); empty for none.
    """

    role: Role
    name: str
    key: str
    candidates: tuple[Candidate, ...]
    plan: Mapping[str, Any] = field(default_factory=dict)
    parent: int | None = None
    note: str = ""


@dataclass(frozen=True)
class Measurement:
    """Per-axis responses at each noise level for one gain set, and the per-axis S/N.

    ``y`` holds what was measured (NaN where an experiment tripped or failed); ``sn`` is the
    S/N of the penalised responses (:mod:`taguchi_tune.tuning.penalty`), finite whenever
    something was measured; ``scored`` holds those penalised responses per axis when some were
    missing (else empty) and ``penalised`` counts the experiments without a measurement.
    """

    gains: Gains
    y: Mapping[str, tuple[float, ...]]
    sn: Mapping[str, float]
    penalised: int = 0
    scored: Mapping[str, tuple[float, ...]] = field(default_factory=dict)

    def mean_y(self, axis: str) -> float:
        """Mean of the response over the noise levels (a missing one counts as its penalty)."""
        return float(np.mean(self.scored.get(axis, self.y[axis])))

    def mean_sn(self) -> float:
        """Mean S/N over the axes (what a multi-axis study maximises)."""
        return float(np.mean(list(self.sn.values())))

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        out = {"gains": self.gains, "y": {a: list(v) for a, v in self.y.items()},
               "sn": dict(self.sn), "penalised": self.penalised}
        if self.scored:
            out["scored_y"] = {a: list(v) for a, v in self.scored.items()}
        return out


@dataclass(frozen=True)
class Measured:
    """A batch and what it measured.

    ``y[axis]`` is ``candidates x noise levels``; NaN where an experiment gave no measurement
    (tripped or failed). ``messages`` keeps the failures' own words; ``keys`` the experiments'
    keys in the same order as ``y`` flattened (candidate-major; empty where the runner keeps
    none), for :attr:`History.traces`.
    """

    batch: Batch
    y: Mapping[str, np.ndarray]
    tripped: int = 0
    failed: int = 0
    messages: tuple[str, ...] = ()
    keys: tuple[str, ...] = ()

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
    #: The campaign's ``[safety] following_error_limit`` (0: none) and ``[backend]`` table, for
    #: strategies that model the axis (the twin screens candidates against the limit and
    #: reads the backend's law and units); empty where the caller does not give them.
    following_error_limit: float = 0.0
    backend: Mapping[str, Any] = field(default_factory=dict)

    def sn_of(self, y: Sequence[float] | np.ndarray) -> float:
        """S/N of one axis over the noise levels; a missing value makes it ``-inf``."""
        arr = np.asarray(y, dtype=float)
        if not np.all(np.isfinite(arr)):
            return -math.inf
        return float(sn_ratio(arr, self.sn))

    def measurement(self, gains: Gains, y: Mapping[str, Sequence[float]],
                    penalised: int | None = None,
                    reference: Mapping[str, Sequence[float] | np.ndarray] | None = None
                    ) -> Measurement:
        """A :class:`Measurement` of ``gains`` from per-axis responses over the noise levels.

        Parameters
        ----------
        gains, y
            The gain set and, per axis, its responses at the noise levels (NaN: none).
        penalised
            Experiments without a measurement; default: the noise levels where some axis
            has none (a machine run that trips stops every axis).
        reference
            Per axis, the measured responses a missing one is penalised against
            (:func:`~taguchi_tune.tuning.penalty.penalise`); default the gain set's own.

        Raises
        ------
        ValueError
            When an axis has no measurement and no reference to penalise against.
        """
        raw = {a: tuple(float(v) for v in y[a]) for a in self.axes}
        scored, sn = {}, {}
        for a in self.axes:
            arr, missing = penalise(raw[a], self.sn, None if reference is None
                                    else np.concatenate([np.ravel(reference[a]), raw[a]]))
            if missing:
                scored[a] = tuple(float(v) for v in arr)
            sn[a] = float(sn_ratio(arr, self.sn))
        if penalised is None:
            penalised = int(np.any([~np.isfinite(raw[a]) for a in self.axes], axis=0).sum())
        return Measurement(gains={a: dict(gains[a]) for a in self.axes}, y=raw, sn=sn,
                           penalised=penalised, scored=scored)


@dataclass(frozen=True)
class History:
    """One study so far: its spec, where it started, and every measured batch in order.

    ``start_keys`` are the baseline's experiment keys (one per noise level) and ``traces``
    reads any experiment's stored traces by key (:data:`TraceSource`; none by default).
    ``identification_keys`` are the keys of the identification moves the study ran to the
    end at its starting gains after the baseline (``[doe1.identification]``, docs/twin.md
    §6): traces for a strategy that fits them, no response (they are not the campaign's
    motion); ``identification_runs`` the experiments all its moves cost (tripped ones too).
    """

    spec: StudySpec
    start: Measurement
    batches: tuple[Measured, ...] = ()
    start_keys: tuple[str, ...] = ()
    traces: TraceSource = field(default=_no_traces, compare=False, repr=False)
    identification_keys: tuple[str, ...] = ()
    identification_runs: int = 0

    def then(self, measured: Measured) -> History:
        """This history with one more measured batch."""
        return replace(self, batches=(*self.batches, measured))

    def upto(self, n: int) -> History:
        """The history of the first ``n`` batches (what a strategy saw ``n`` batches in)."""
        return replace(self, batches=self.batches[:n])


class DecisionRecord(ABC):
    """A strategy's typed decision about one batch: what it concluded, for people and the store.

    Each strategy's record is its own class (the Taguchi strategy's
    :class:`~taguchi_tune.tuning.taguchi.StageDecision`), registered by its ``kind`` with
    :func:`decision_kind`. Its stable JSON form (:meth:`to_json`) carries ``kind`` and
    ``version``; :func:`read_decision` rebuilds the typed record from the store, also from a
    store written before decisions had a version. Engine, summary, status, report and the
    command line read the record, never its JSON keys (docs/campaigns.md, "Strategies").
    """

    #: The record's name in the store (``"taguchi-stage"``).
    kind: ClassVar[str] = "decision"
    #: The version of the JSON form; :meth:`from_json` reads every earlier one.
    version: ClassVar[int] = 1

    @abstractmethod
    def describe(self) -> str:
        """The one line the command line prints when the decision is made."""

    @abstractmethod
    def fields(self) -> dict[str, Any]:
        """The record's own JSON fields (:meth:`to_json` adds ``kind`` and ``version``)."""

    @classmethod
    @abstractmethod
    def from_json(cls, data: Mapping[str, Any]) -> DecisionRecord:
        """The record from its JSON form (any version, or none)."""

    def to_json(self) -> dict[str, Any]:
        """The stable JSON form stored with the batch: ``kind``, ``version`` and the fields."""
        return {"kind": self.kind, "version": self.version, **self.fields()}

    #: The S/N the decision gained (dB), when the strategy measures one; else ``None``.
    gain_db: float | None = None
    #: The gains adopted after the decision, when it names them; else ``None``.
    gains: Gains | None = None

    def summary_row(self) -> dict[str, Any]:
        """The facts the campaign summary lists for this decision (``history``)."""
        return {"describe": self.describe()}


@dataclass(frozen=True)
class OtherDecision(DecisionRecord):
    """A stored decision this installation cannot type: its kind is unknown (its strategy is
    missing), or its record is of a newer version or unreadable (``note`` says which)."""

    data: Mapping[str, Any]
    note: str = ""

    kind: ClassVar[str] = "other"

    def describe(self) -> str:
        """``decision of kind X``, with the note when there is one."""
        text = f"decision of kind {self.data.get('kind', 'unknown')}"
        return f"{text} ({self.note})" if self.note else text

    def fields(self) -> dict[str, Any]:
        """The stored fields, as read."""
        return {k: v for k, v in self.data.items() if k not in ("kind", "version")}

    def to_json(self) -> dict[str, Any]:
        """As read (its own kind and version kept)."""
        return dict(self.data)

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> OtherDecision:
        """Keeps ``data``."""
        return cls(dict(data))


_DECISION_KINDS: dict[str, type[DecisionRecord]] = {}
#: Kinds whose module registers them on import (the built-in strategies' records).
_DECISION_MODULES = {"taguchi-stage": "taguchi_tune.tuning.taguchi",
                     "twin-batch": "taguchi_tune.tuning.twin",
                     "twin-axes-batch": "taguchi_tune.tuning.twin_axes"}

R = TypeVar("R", bound=type[DecisionRecord])


def decision_kind(cls: R) -> R:
    """Class decorator: register a :class:`DecisionRecord` under its ``kind``."""
    _DECISION_KINDS[cls.kind] = cls
    return cls


def read_decision(data: Mapping[str, Any] | DecisionRecord | None) -> DecisionRecord | None:
    """The typed record of a stored decision (``None`` for none).

    A decision without ``kind`` was written before records were typed: every such store holds
    the Taguchi strategy's stage decision (the only strategy that stored decisions then). A
    record this release cannot type (a newer version, or fields it does not know) is kept as
    stored, an :class:`OtherDecision` whose note says why: decisions are read only to show
    them (status, summary, report, the live view); a strategy rebuilds its own from the
    history, so a store written by a newer release still shows rather than stopping a reader.
    """
    if data is None or isinstance(data, DecisionRecord):
        return data
    kind = str(data.get("kind", "taguchi-stage"))
    if kind not in _DECISION_KINDS and kind in _DECISION_MODULES:
        importlib.import_module(_DECISION_MODULES[kind])
    cls = _DECISION_KINDS.get(kind)
    if cls is None:
        return OtherDecision(dict(data))
    try:
        return cls.from_json(data)
    except (KeyError, TypeError, ValueError) as exc:
        version = data.get("version")
        if isinstance(version, int) and version > cls.version:
            note = f"version {version}, written by a newer release; shown as stored"
        else:
            note = f"unreadable ({type(exc).__name__}: {exc}); shown as stored"
        return OtherDecision(dict(data), note)


@dataclass(frozen=True)
class Decision:
    """A strategy's conclusion about one batch of the history (stored with that batch).

    ``record`` is the typed decision (:class:`DecisionRecord`, e.g.
    :class:`taguchi_tune.tuning.taguchi.StageDecision`); ``analysis`` the per-axis analysis
    behind it, when there is one.
    """

    batch: int
    record: DecisionRecord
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

    # Optional capabilities: declared here with their default, so that the engine asks every
    # strategy the same way (never ``getattr``); a strategy overrides what it can tell.
    def decisions(self, history: History) -> list[DecisionRecord]:
        """Every decision concluded in ``history``, in order (default: none)."""
        return []

    def finest_steps(self, history: History) -> dict[tuple[str, str], float]:
        """What Design of Experiment II needs from Design of Experiment I.

        The finest step each slot ``(axis, factor)`` was run with: Design of Experiment II
        opens its first windows around the Design of Experiment I gains at ``step_factor``
        times it (docs/campaigns.md). Default empty: the windows are then spaced by
        ``step_factor`` times the first window's step (a strategy without windows).
        """
        return {}
