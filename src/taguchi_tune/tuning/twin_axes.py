"""The twin strategy on several axes in one experiment: Design of Experiment II (docs/twin.md §7).

Every machine run of Design of Experiment II moves all the axes together, and every axis logs
its own command, encoder and output every servo period. The mechanism couples the axes only
through the loads it puts on each drive, which the twin of an axis sees as a disturbance it
does not model: its residual, measured at the best gains (:meth:`Twin.with_residual
<taguchi_tune.twin.twin.Twin.with_residual>`). So each axis gets a twin of its own and a
single-axis :class:`~taguchi_tune.tuning.twin.TwinStrategy` that tunes it, and this strategy
runs them side by side:

1. **Project** the study's history onto each axis (:func:`project`): the start and every batch
   the axis took part in, with that axis's gains, responses and experiment keys, and the batch
   that axis's strategy proposed (kept in the joint batch's plan). Every machine run measures
   every axis, so one experiment serves every axis's twin.
2. **Ask** every axis still tuning for its next batch. An axis whose strategy stops is
   **held** at its best measured gains from then on (the joint batch's plan says so and why).
3. **Send** one joint batch: row ``r`` sets every tuning axis to its own ``r``-th candidate
   (cycling when its batch is shorter; only its own rows are projected back) and every held
   axis to its held gains.
4. When every axis is held, the held gains (each axis's best, measured in different runs) are
   **confirmed** together in one last batch unless they were measured together already; the
   result is the best joint gain set measured (mean S/N over the axes, Section 4), never an
   unmeasured combination.

The budget counts machine runs after the start, the last confirmation's included (each axis's
strategy gets what is left after it). A run that trips stops every axis: every axis counts it
as its own trip (its twin bounds the region there), the cautious reading. Everything is read
back from the batches' plans: a resumed campaign asks what an uninterrupted one would.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np

from taguchi_tune.tuning._search import best_measured, spent
from taguchi_tune.tuning.base import (
    Batch,
    Candidate,
    Decision,
    DecisionRecord,
    Gains,
    History,
    Measured,
    Measurement,
    Proposal,
    Stop,
    Strategy,
    decision_kind,
    read_decision,
)
from taguchi_tune.tuning.windows import Window

__all__ = ["AxesTwinDecision", "AxesTwinStrategy", "project"]

Slot = tuple[str, str]

#: The joint batches' plan marker (each axis's own plan is under ``axes``).
STRATEGY = "twin-axes"


@decision_kind
@dataclass(frozen=True)
class AxesTwinDecision(DecisionRecord):
    """What each axis's strategy concluded about one joint batch.

    Attributes
    ----------
    batch
        Index of the batch in the history.
    axes
        Per axis that concluded on it: its strategy's own record (a twin batch's
        :class:`~taguchi_tune.tuning.twin.TwinDecision`, or the Taguchi fallback's stage
        decision).
    """

    batch: int
    axes: Mapping[str, DecisionRecord]

    kind: ClassVar[str] = "twin-axes-batch"
    version: ClassVar[int] = 1

    def _parts(self) -> list[str]:
        out = []
        for axis, d in self.axes.items():
            pred = getattr(d, "predicted_sn", None)
            meas = getattr(d, "measured_sn", None)
            if pred and meas:
                best = next(iter(pred))
                out.append(f"{axis} {meas.get(best, math.nan):.2f}/{pred[best]:.2f} dB "
                           f"{'ok' if getattr(d, 'confirmed', False) else 'miss'}"
                           f"{' stop' if getattr(d, 'next', '') == 'stop' else ''}")
            else:
                out.append(f"{axis}: {d.describe()}")
        return out

    def describe(self) -> str:
        """One line: per axis, measured / predicted S/N of its best candidate."""
        confirmed = sum(bool(getattr(d, "confirmed", False)) for d in self.axes.values())
        return (f"twin batch {self.batch + 1}: {confirmed} of {len(self.axes)} axes confirmed "
                f"(measured/predicted) " + ", ".join(self._parts()))

    def fields(self) -> dict[str, Any]:
        """The record's JSON fields: the batch, and each axis's record in its own JSON form."""
        return {"batch": self.batch, "axes": {a: d.to_json() for a, d in self.axes.items()}}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> AxesTwinDecision:
        """The record from its stored JSON form."""
        axes = {str(a): read_decision(d) for a, d in data["axes"].items()}
        return cls(batch=int(data["batch"]),
                   axes={a: d for a, d in axes.items() if d is not None})

    def summary_row(self) -> dict[str, Any]:
        """The line, and per axis whether the machine confirmed its twin."""
        return {"describe": self.describe(),
                "confirmed": {a: bool(getattr(d, "confirmed", False))
                              for a, d in self.axes.items()}}


def project(history: History, axis: str) -> History:
    """``history`` as ``axis``'s own strategy sees it: one axis, its gains and responses, and
    the batches it took part in (up to the one where it was held), each as it proposed it.

    Parameters
    ----------
    history
        The joint study's history (every batch a joint batch of this strategy).
    axis
        One of the study's axes.
    """
    spec = history.spec
    own = replace(spec, name=f"{spec.name} {axis}", axes=(axis,))
    n = len(spec.noise_levels)
    start = own.measurement({axis: history.start.gains[axis]}, {axis: history.start.y[axis]})
    batches = []
    for m in history.batches:
        part = m.batch.plan.get("axes", {}).get(axis)
        if part is None or "held" in part:
            break
        rows = int(part["rows"])
        cands = tuple(Candidate({axis: dict(c.gains[axis])}, str(label))
                      for c, label in zip(m.batch.candidates[:rows], part["labels"], strict=True))
        y = np.asarray(m.y[axis], dtype=float)[:rows]
        parent = part.get("parent")
        batch = Batch(part["role"], part["name"], part["key"], cands, part["plan"],
                      None if parent is None else int(parent))
        batches.append(Measured(batch, {axis: y}, tripped=int((~np.isfinite(y)).sum()),
                                messages=m.messages, keys=m.keys[:rows * n]))
    return History(own, start, tuple(batches), history.start_keys, history.traces)


class AxesTwinStrategy(Strategy):
    """One twin strategy per axis, side by side on joint batches (see the module).

    Parameters
    ----------
    windows
        The first window of every slot ``(axis, factor)`` of the study.
    options
        The twin's options (:class:`~taguchi_tune.tuning.twin.TwinOptions`); ``budget`` counts
        the study's machine runs after the start.
    seed, label
        The campaign's seed (each axis's search is seeded from it and the axis's position) and
        the prefix of batch names.
    """

    name = "twin"

    def __init__(self, windows: Mapping[Slot, Window], options: Any = None, seed: int = 0,
                 label: str = "") -> None:
        from taguchi_tune.tuning.twin import TwinOptions

        self.windows = dict(windows)
        self.options = options or TwinOptions()
        self.axes = tuple(dict.fromkeys(a for a, _ in self.windows))
        self.seed = int(seed)
        self.label = label

    def _axis_strategy(self, axis: str, budget: int) -> Any:
        from taguchi_tune.tuning.twin import TwinStrategy

        windows = {s: w for s, w in self.windows.items() if s[0] == axis}
        options = self.options.model_copy(update={"budget": max(budget, 0)})
        return TwinStrategy(windows, options, self.seed + 7919 * self.axes.index(axis),
                            f"{self.label} {axis}".strip())

    def _budget(self, history: History, own: History) -> int:
        """What ``own``'s strategy may spend: the study's budget less the last confirmation's
        runs and the runs its projection does not count (rows it repeated or was held in)."""
        n = len(history.spec.noise_levels)
        return self.options.budget - n - (spent(history) - spent(own))

    @staticmethod
    def _held(history: History, axis: str) -> Mapping[str, Any] | None:
        for m in history.batches:
            part = m.batch.plan.get("axes", {}).get(axis)
            if part is not None and "held" in part:
                return part
        return None

    def _in_study_terms(self, record: DecisionRecord, share: int, n: int) -> DecisionRecord:
        """An axis's record as the study reads it: its strategy's "budget of ``share``
        experiments spent" is the study's budget of machine runs (the axis's share of it)."""
        from taguchi_tune.tuning.twin import TwinDecision

        if isinstance(record, TwinDecision) and record.reason.startswith(
                f"budget of {share} experiments"):
            return replace(record, reason=(
                f"budget of {self.options.budget} machine runs spent (the last {n} kept to "
                "measure the held gains together)"))
        return record

    def _measured_together(self, history: History, gains: Gains) -> bool:
        sets = [history.start.gains] + [c.gains for m in history.batches
                                         for c in m.batch.candidates]
        want = {a: {k: float(v) for k, v in gains[a].items()} for a in self.axes}
        return any({a: {k: float(v) for k, v in g[a].items()} for a in self.axes} == want
                   for g in sets)

    def propose(self, history: History) -> Proposal:
        """The next joint batch, the last confirmation, or stop (see the module)."""
        spec = history.spec
        if history.batches and history.batches[-1].batch.plan.get("twin_final"):
            return Proposal(Stop(str(history.batches[-1].batch.plan["reason"])))
        held: dict[str, Mapping[str, Any]] = {}
        asked: dict[str, Batch] = {}
        concluded: dict[int, dict[str, DecisionRecord]] = {}
        for axis in self.axes:
            part = self._held(history, axis)
            if part is not None:
                held[axis] = part
                continue
            own = project(history, axis)
            share = self._budget(history, own)
            strategy = self._axis_strategy(axis, share)
            prop = strategy.propose(own)
            for d in prop.decisions:
                concluded.setdefault(d.batch, {})[axis] = self._in_study_terms(
                    d.record, share, len(spec.noise_levels))
            if isinstance(prop.next, Stop):
                best = strategy.result(own).gains[axis]
                reason = prop.next.reason
                if share - spent(own) < len(spec.noise_levels):
                    # In the study's own terms, not the axis's share of them.
                    reason = (f"budget of {self.options.budget} machine runs spent (the last "
                              f"{len(spec.noise_levels)} kept to measure the held gains "
                              "together)")
                held[axis] = {"held": reason, "gains": best}
            elif "twin_fallback" in prop.next.plan:
                # The axis's twin does not fit: its Taguchi fallback's array would spend the
                # study's budget on one axis (every row is a machine run), so the axis is held
                # at its best measured gains instead, saying why.
                best = strategy.result(own).gains[axis]
                held[axis] = {"held": prop.next.note or "the twin is not used", "gains": best}
            else:
                asked[axis] = prop.next
        decisions = tuple(Decision(b, AxesTwinDecision(b, {a: parts[a] for a in self.axes
                                                           if a in parts}))
                          for b, parts in sorted(concluded.items()))
        t = sum(1 for m in history.batches if m.batch.plan.get("strategy") == STRATEGY) + 1
        if not asked:
            together = {a: {k: float(v) for k, v in held[a]["gains"].items()}
                        for a in self.axes}
            by_reason: dict[str, list[str]] = {}
            for a in self.axes:
                by_reason.setdefault(str(held[a]["held"]), []).append(a)
            reasons = "; ".join(f"{', '.join(axes)}: {why}" for why, axes in by_reason.items())
            if self._measured_together(history, together):
                return Proposal(Stop(f"every axis held ({reasons})"), decisions)
            n = len(spec.noise_levels)
            if spent(history) + n > self.options.budget:
                return Proposal(Stop(f"budget of {self.options.budget} machine runs spent "
                                     f"before the held gains were measured together "
                                     f"({reasons})"), decisions)
            plan = {"strategy": STRATEGY, "round": t, "twin_final": True,
                    "reason": f"every axis held, and the held gains measured together "
                              f"({reasons})",
                    "axes": {a: {"held": held[a]["held"], "gains": together[a]}
                             for a in self.axes}}
            return Proposal(Batch("confirmation", f"{self.label} twin confirmation".strip(),
                                  f"{spec.key}/w{t}", (Candidate(together, "c1"),), plan,
                                  note="twin: every axis's best measured gains, measured "
                                       "together"), decisions)
        rows = max(len(b.candidates) for b in asked.values())
        cands = []
        for r in range(rows):
            gains: Gains = {}
            for a in self.axes:
                if a in asked:
                    own_c = asked[a].candidates
                    gains[a] = dict(own_c[r % len(own_c)].gains[a])
                else:
                    gains[a] = {k: float(v) for k, v in held[a]["gains"].items()}
            cands.append(Candidate(gains, f"c{r + 1}"))
        parts: dict[str, Any] = {}
        for a in self.axes:
            if a in asked:
                b = asked[a]
                parts[a] = {"role": b.role, "name": b.name, "key": b.key, "plan": dict(b.plan),
                            "parent": b.parent, "rows": len(b.candidates),
                            "labels": [c.label for c in b.candidates]}
            else:
                parts[a] = {"held": held[a]["held"], "gains": dict(held[a]["gains"])}
        notes = "; ".join(f"{a}: {b.note}" for a, b in asked.items() if b.note)
        plan = {"strategy": STRATEGY, "round": t, "axes": parts}
        name = f"{self.label} twin {t}".strip()
        return Proposal(Batch("trial", name, f"{spec.key}/w{t}", tuple(cands), plan,
                              note=notes), decisions)

    def result(self, history: History) -> Measurement:
        """The best joint gain set measured (mean S/N over the axes)."""
        return best_measured(history)

    def summary(self, history: History) -> dict[str, Any]:
        """Per axis: its strategy's summary on its projection, and why it was held."""
        out: dict[str, Any] = {"strategy": self.name, "experiments": spent(history), "axes": {}}
        for axis in self.axes:
            own = project(history, axis)
            part = self._held(history, axis)
            row = self._axis_strategy(axis, self._budget(history, own)).summary(own)
            row["held"] = None if part is None else part["held"]
            out["axes"][axis] = row
        return out
