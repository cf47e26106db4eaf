"""The twin strategy: tune on a twin fitted to the study's own traces, confirm on the machine
(docs/twin.md §6).

Every call refits the twin (:func:`taguchi_tune.twin.fit.fit_traces`) on the traces of every
experiment of the history (baseline first; the moves of candidates the machine measured far
below their prediction are left out: :meth:`TwinStrategy._unmodelled`), completes it with the
**residual** measured at the best gain set so far (what the family does not model, carried to
other gains through the loop and as measured, the worse of the two:
:meth:`taguchi_tune.twin.twin.Twin.with_residual`), then:

1. **Fit bad** (the twin says so in one line, or the backend logs no traces): when an earlier
   batch's fit passed, that fit (on the traces it had) is kept and the plan says so;
   otherwise the strategy falls back to the model-free Taguchi rule
   (:class:`~taguchi_tune.tuning.taguchi.TaguchiStrategy`) from the best measured gains for
   the rest of the budget, and says why.
2. **Tune on the twin**: a dense random search of ``samples`` gain sets in a trust region
   (every gain up to ``growth`` times its value in the best measured set, below any loop gain
   that tripped or measured far worse; :meth:`TwinStrategy._region`), then as many again
   around its three best; every gain set at every noise level the study measures, the same
   response and S/N. A gain set the twin predicts to trip, or to exceed the campaign's
   following-error limit, is never sent.
3. **Send** the twin's ``batch`` best distinct gain sets to the machine; their predictions
   (corrected by the machine's discrepancy: the twin's median error on the gain sets
   measured so far and, near each of them, what the machine measured there,
   :func:`local_discrepancy`) and interval are kept in the batch's plan.
4. **Decide** when the machine has measured them: confirmed within the interval
   (``confirm_db`` or twice the median deviation of the twin's errors so far, at most four
   times ``confirm_db``): search again from the new best, and **stop** when the twin predicts
   nothing better than the best measured, once ``min_rounds`` twin batches are measured and
   the twin was refitted on the newest traces (a kept earlier fit, step 1, does not end the
   study) (``confirmed = "stop"``: stop at once); not confirmed: refit, the region's growth
   shrinks; at the budget: stop. A
   candidate nearer a gain set that tripped on the machine than the best measured one is
   never sent.

Purity: the fit is deterministic (seeded starts, one BLAS thread), the random search is seeded
by the campaign seed and the batch count, and what an earlier call decided is read back from
its batch's plan: a resumed campaign asks exactly what an uninterrupted one would.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar, Literal, NamedTuple

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from taguchi_tune.errors import InputError
from taguchi_tune.tuning._search import Box, best_measured, evaluations, spent
from taguchi_tune.tuning.base import (
    Batch,
    Candidate,
    Decision,
    DecisionRecord,
    Gains,
    History,
    Measurement,
    Proposal,
    Stop,
    Strategy,
    decision_kind,
)
from taguchi_tune.tuning.registry import StudyContext, register
from taguchi_tune.tuning.taguchi import TaguchiStrategy
from taguchi_tune.tuning.windows import Window

__all__ = ["TRACED_BACKENDS", "LocalDiscrepancy", "TwinDecision", "TwinOptions", "TwinStrategy",
           "local_discrepancy", "traced_backend"]

Slot = tuple[str, str]


class TwinOptions(BaseModel):
    """``[doe1.options]`` of the twin strategy (unknown keys fail).

    Attributes
    ----------
    budget
        Experiments after the baseline (each candidate costs one per noise level); 36 with
        the baseline's 3 makes the issue's 40-experiment target.
    identify
        ``"taguchi"``: the first batch is the Taguchi rule's first array around the start
        (the paper's L9: nine gain sets that hold the axis, at every noise level), the moves
        the twin is identified on, when the budget leaves room for it and one twin batch
        (otherwise the first twin batch's note says it was skipped); ``"none"`` (default):
        the twin is fitted on the baseline alone, its residual anchored there, and every
        experiment after it is a twin candidate.
    batch
        Candidates sent to the machine per batch.
    samples
        Gain sets the twin evaluates per search pass (two passes a batch).
    reach, widen
        Half-width of the first trust region, in first-window spans around the best measured
        gains; its factor after each round the machine confirms on the region's edge (the
        region also moves to the new best; 1: it only moves). With ``growth`` the region
        is not a box around the best but every gain up to ``growth`` times its value in
        the best measured gain set (at least its first window's top), down to the factor's
        lower bound; ``reach`` then only shrinks it after a miss (see
        :meth:`TwinStrategy._region`).
    growth
        How far past the gains the machine has held the twin may send a candidate (the
        twin's family does not model the instability high gains reach, docs/twin.md §6);
        1: no higher than the first window's top or the best measured value; ``None``: the
        ``reach`` box.
    shape
        ``"box"``: the region above; ``"ball"``: also within ``reach`` window spans of the
        best measured gains together (Euclidean, in window spans): one gain may move to the
        region's edge, several together a shorter way. The loop's margin shrinks with every
        loop gain raised at once, and a corner of the box (every loop gain at its top) trips
        where each alone holds (docs/twin.md §7).
    edge
        With ``confirmed = "stop"``, a confirmation on the trust region's edge: ``"stop"``
        (as inside it), or ``"widen"``: the region moves to it (times ``widen``) and the
        search goes on.
    confirmed
        After a confirmation: ``"continue"``, search again from the best measured gains and
        stop only when the twin predicts nothing better than the best measured (after
        ``min_rounds`` twin batches), or at the budget; ``"stop"``: stop at the first
        confirmation.
    min_rounds
        Twin batches measured before "nothing better predicted" may end the study (a twin
        fitted on the baseline and one candidate rests on two gain sets).
    stop_on
        Whose "nothing better" ends the study with ``residual = "both"``: ``"either"``
        (default): while the loop's hypothesis alone still predicts a gain, its best
        candidate is sent (when the cautious one predicts it safe); ``"cautious"``: the
        worse of the two hypotheses (the one the candidates are chosen on) ends it.
    anchor
        What the loop gains' growth counts from: ``"best"``, the best measured gain set;
        ``"confirmed"``, the best among the start, the identification rows and the twin's
        candidates the machine confirmed (the region widens only as the twin is confirmed).
    ff_growth
        The same for the factors that feed the law's feed-forward terms (outside the
        loop: they cannot destabilise it); ``None``: up to the factor's upper bound.
    confirm_db
        Smallest half-width of the interval within which a measurement confirms the twin
        (at most four times it: twice the median deviation of the twin's errors).
    min_gain_db
        After a confirmation, the smallest predicted gain over the best measured S/N worth
        a machine experiment (below it, "nothing better predicted" ends the study).
    explore
        With ``discrepancy = "local"``, the candidates are ranked by their corrected S/N plus
        this many standard deviations of the correction (the Gaussian process's posterior):
        of two gain sets the twin rates alike, the one farther from every measured gain set,
        where the machine has not corrected the twin yet, goes first (an upper confidence
        bound, Srinivas et al. 2010). Their predicted S/N and the interval stay the corrected
        S/N alone, and the stop rule reads the highest corrected S/N of any candidate (the
        one sent first need not be it); 0: the corrected S/N alone ranks them. Default 0.5:
        measured better on the simulator and level on the LinuxCNC example and the external
        program (docs/results.md, "Exploration").
    max_nrmse, harmonics, period, max_fit_moves
        Passed to the fit (docs/twin.md §4).
    residual
        How every prediction adds the following error the family does not model, as measured
        at the best measured gain set (:meth:`taguchi_tune.twin.twin.Twin.with_residual`):
        ``"loop"``, as an input disturbance through the loop; ``"measured"``, as measured;
        ``"both"``, the worse prediction of the two; ``"none"``: the model alone.
    discrepancy, ridge
        How the machine corrects the twin's S/N: ``"local"``, their median plus a Gaussian
        process of the measured minus predicted S/N of every measured gain set (the
        Kennedy-O'Hagan discrepancy: near a measured gain set the correction is what the
        machine said there, far from every one the median, :func:`local_discrepancy`);
        ``"linear"``, a correction linear in the gains fitted (ridge ``ridge`` on its slopes,
        dB per window span); ``"offset"``: their median.
    recent_fit
        The last this many twin batches' moves are always fitted (never held out): the
        refit weighs the traces nearest the next candidates (0: the fit's own split).
    bounds
        ``{factor: [low, high]}`` narrower than the factors' bounds (as the peers').
    """

    # Not pydantic's strict mode (TOML arrays stand for tuples): the registry refuses the lax
    # coercions as at every door (:func:`taguchi_tune.tuning.registry.strategy_options`).
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    budget: int = Field(default=36, ge=1)
    identify: Literal["taguchi", "none"] = "none"
    batch: int = Field(default=1, ge=1, le=27)
    samples: int = Field(default=1500, ge=10, le=100_000)
    reach: float = Field(default=2.0, gt=0.0)
    widen: float = Field(default=1.0, ge=1.0)
    growth: float | None = Field(default=1.5, ge=1.0)
    ff_growth: float | None = None
    edge: Literal["stop", "widen"] = "stop"
    shape: Literal["box", "ball"] = "box"
    confirmed: Literal["stop", "continue"] = "continue"
    min_rounds: int = Field(default=3, ge=1, le=100)
    stop_on: Literal["cautious", "either"] = "either"
    anchor: Literal["best", "confirmed"] = "best"
    recent_fit: int = Field(default=2, ge=0, le=8)
    discrepancy: Literal["local", "linear", "offset"] = "local"
    ridge: float = Field(default=1.0, ge=0.0)
    confirm_db: float = Field(default=0.5, gt=0.0)
    min_gain_db: float = Field(default=0.05, ge=0.0)
    explore: float = Field(default=0.5, ge=0.0)
    max_nrmse: float = Field(default=0.25, gt=0.0)
    harmonics: int = Field(default=4, ge=0, le=8)
    period: float | None = Field(default=None, gt=0.0)
    max_fit_moves: int = Field(default=12, ge=2)
    residual: Literal["both", "loop", "measured", "none"] = "both"
    bounds: dict[str, tuple[float, float]] | None = None


@decision_kind
@dataclass(frozen=True)
class TwinDecision(DecisionRecord):
    """What the machine said about one batch of the twin's candidates, and what comes next.

    Attributes
    ----------
    batch
        Index of the batch in the history.
    fit
        The fit's one line (``quality.reason``) the batch's predictions came from.
    predicted_sn, measured_sn
        Per candidate label: the twin's corrected S/N (docs/twin.md §6) and the machine's
        (``-inf``: tripped).
    half_width_db
        The interval's half-width around the prediction.
    confirmed
        Whether the machine measured the twin's best within the interval.
    next
        ``"stop"``, ``"continue"`` (confirmed: search again from the best), ``"widen"``
        (confirmed on the trust region's edge), ``"refit"`` or ``"fallback"``; ``reason``
        says why in words.
    candidates
        Per candidate label: the gains sent (version 2; empty when read from a version-1
        record).
    nrmse
        The fit's median held-out following-error NRMSE (a fraction; version 2, NaN from a
        version-1 record).
    """

    batch: int
    fit: str
    predicted_sn: Mapping[str, float]
    measured_sn: Mapping[str, float]
    half_width_db: float
    confirmed: bool
    next: str
    reason: str
    candidates: Mapping[str, Gains] = field(default_factory=dict)
    nrmse: float = math.nan

    kind: ClassVar[str] = "twin-batch"
    version: ClassVar[int] = 2

    def describe(self) -> str:
        """One line for people."""
        best = next(iter(self.predicted_sn), "")
        return (f"twin batch {self.batch + 1}: best predicted {self.predicted_sn.get(best, 0):.2f}"
                f" ± {self.half_width_db:.2f} dB, measured {self.measured_sn.get(best, 0):.2f} dB"
                f" ({'confirmed' if self.confirmed else 'not confirmed'}); {self.reason}")

    def fields(self) -> dict[str, Any]:
        """The record's JSON fields (:meth:`to_json` adds ``kind`` and ``version``)."""
        return {"batch": self.batch, "fit": self.fit,
                "predicted_sn": dict(self.predicted_sn), "measured_sn": dict(self.measured_sn),
                "half_width_db": self.half_width_db, "confirmed": self.confirmed,
                "next": self.next, "reason": self.reason,
                "candidates": {k: {a: dict(g) for a, g in v.items()}
                               for k, v in self.candidates.items()},
                "nrmse": None if not math.isfinite(self.nrmse) else self.nrmse}

    def to_dict(self) -> dict[str, Any]:
        """JSON form (:meth:`to_json`)."""
        return self.to_json()

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> TwinDecision:
        """The record from its stored JSON form (versions 1 and 2)."""
        # The store writes canonical JSON: a tripped candidate's -inf S/N comes back null.
        def sn(values: Mapping[str, Any]) -> dict[str, float]:
            return {str(k): -math.inf if v is None else float(v) for k, v in values.items()}

        return cls(batch=int(data["batch"]), fit=str(data["fit"]),
                   predicted_sn=sn(data["predicted_sn"]), measured_sn=sn(data["measured_sn"]),
                   half_width_db=float(data["half_width_db"]),
                   confirmed=bool(data["confirmed"]), next=str(data["next"]),
                   reason=str(data["reason"]),
                   candidates={str(k): {str(a): {str(f): float(x) for f, x in g.items()}
                                        for a, g in v.items()}
                               for k, v in (data.get("candidates") or {}).items()},
                   nrmse=math.nan if data.get("nrmse") is None else float(data["nrmse"]))

    def summary_row(self) -> dict[str, Any]:
        """The facts the campaign summary lists: the line, confirmed or not, what comes next."""
        return {"describe": self.describe(), "confirmed": self.confirmed, "next": self.next}


class Found(NamedTuple):
    """What :meth:`TwinStrategy._search` found: the candidates (gain set, corrected S/N) in
    the order sent, whether the first lies on the trust region's edge, each one's
    exploration bonus (dB), and the highest corrected S/N of any gain set it could send (the
    stop rule's: with ``explore`` the first sent need not be the one predicted highest)."""

    chosen: list[tuple[Gains, float]]
    edge: bool
    explored: list[float]
    best: float


class TwinStrategy(Strategy):
    """Tune on the twin, confirm on the machine (see the module)."""

    name = "twin"

    def __init__(self, windows: Mapping[Slot, Window], options: TwinOptions | None = None,
                 seed: int = 0, label: str = "") -> None:
        self.windows = dict(windows)
        self.options = options or TwinOptions()
        self.box = Box(self.windows, self.options.bounds)
        self.seed = int(seed)
        self.label = label

    # ------------------------------------------------------------------ the fallback
    def _fallback_from(self, history: History) -> int | None:
        for i, m in enumerate(history.batches):
            if "twin_fallback" in m.batch.plan:
                return i
        return None

    def _taguchi(self, history: History, k: int) -> tuple[TaguchiStrategy, History]:
        """The Taguchi rule on the history from batch ``k``, started from the best measured."""
        head = history.upto(k)
        sub = History(history.spec, best_measured(head), history.batches[k:], (),
                      history.traces)
        runs = 9 * len(history.spec.noise_levels)
        stages = max(1, (self.options.budget - spent(head)) // (runs + len(
            history.spec.noise_levels)))
        return TaguchiStrategy(self.windows, max_stages=stages, label=self.label), sub

    def _fallback(self, history: History, k: int, why: str | None) -> Proposal:
        inner, sub = self._taguchi(history, k)
        left = self.options.budget - spent(history)
        prop = inner.propose(sub)
        decisions = tuple(Decision(d.batch + k, d.record, d.analysis) for d in prop.decisions)
        step = prop.next
        if isinstance(step, Stop):
            return Proposal(step, decisions)
        if len(step.candidates) * len(history.spec.noise_levels) > left:
            return Proposal(Stop(f"budget of {self.options.budget} experiments spent (the "
                                 "Taguchi fallback's next batch does not fit)"
                                 + (f"; {why}" if why else "")), decisions)
        plan = dict(step.plan)
        if why is not None:
            plan["twin_fallback"] = why
        batch = Batch(step.role, step.name, step.key, step.candidates, plan,
                      None if step.parent is None else step.parent + k,
                      note="" if why is None else why)
        return Proposal(batch, decisions)

    # ------------------------------------------------------------------ the twin
    def _fit(self, history: History, upto: int | None = None) -> tuple[Any, str]:
        """The twin fitted on the history's traces (those of its first ``upto`` batches),
        completed by the residual at the best measured gains of the whole history; and, when
        the residual could not be measured, why (for the batch's fit line)."""
        from taguchi_tune.twin.fit import fit_traces
        from taguchi_tune.twin.traces import history_traces

        o = self.options
        full = history
        if upto is not None:
            history = history.upto(upto)
        # After the identification, the twin's own candidates' moves (nearest the next
        # question) are always fitted: up to ``recent_fit`` batches of them.
        n = len(history.spec.noise_levels)
        twin_rows = [len(m.batch.candidates) for m in history.batches
                     if m.batch.plan.get("strategy") == "twin"][-o.recent_fit:]
        recent = n * sum(twin_rows) if o.recent_fit else 0
        traces = history_traces(history)
        # The residual is measured on every move of the whole history, the left-out ones too
        # (the best measured gain set may be one).
        every = traces.moves if upto is None else history_traces(full).moves
        outside = self._unmodelled(history)
        if outside:
            traces = replace(traces, moves=tuple(m for m in traces.moves
                                                 if m.key not in outside))
        twin = fit_traces(traces, max_nrmse=o.max_nrmse, harmonics=o.harmonics,
                          period=o.period, max_fit_moves=o.max_fit_moves, recent=recent)
        note = ""
        if o.residual != "none" and twin.ok:
            # What the family does not model, as the machine measured it at the best gains
            # (docs/twin.md §4): the twin's predictions near them become the machine's.
            best = best_measured(full).gains[full.spec.axes[0]]
            try:
                twin = twin.with_residual(every, best, carry=o.residual)
            except InputError as exc:
                note = f"; no residual ({exc}): the model alone"
        return twin, note

    def _kept_fit(self, history: History) -> int | None:
        """How many batches the last twin batch's fit used (its plan's ``fit_upto``), when
        that fit passed the gate; ``None`` before the first twin batch."""
        for m in reversed(history.batches):
            plan = m.batch.plan
            if plan.get("strategy") == "twin":
                upto = plan.get("fit_upto")
                return None if upto is None else int(upto)
        return None

    def _unmodelled(self, history: History) -> set[str]:
        """The experiments of the twin's candidates the machine measured far below the
        prediction (more than twice the interval, or tripped): an instability the family does
        not model (a resonance that chatters, docs/twin.md §6). Fitted, they would spoil the
        model everywhere else; they bound the trust region instead (:meth:`_region`)."""
        n = len(history.spec.noise_levels)
        axis = history.spec.axes[0]
        out: set[str] = set()
        for m in history.batches:
            plan = m.batch.plan
            if plan.get("strategy") != "twin":
                continue
            hw = float(plan["half_width_db"])
            for r, c in enumerate(m.batch.candidates):
                pred = float(plan["predicted_sn"].get(c.label, math.nan))
                got = history.spec.sn_of(m.y[axis][r])
                if not got >= pred - 2.0 * hw:  # NaN-safe: a trip is -inf
                    out.update(m.keys[r * n:(r + 1) * n])
        return out

    def _predict(self, twin: Any, history: History, sets: Sequence[Gains]
                 ) -> tuple[np.ndarray, np.ndarray]:
        """Per gain set: the twin's S/N over the study's noise levels, and whether it is safe
        (no predicted trip, max following error within the limit)."""
        spec = history.spec
        axis = spec.axes[0]
        sweep = twin.sweep([g[axis] for g in sets])
        want = [{spec.noise_name: float(v)} for v in spec.noise_levels]
        cols = [[dict(n) for n in sweep.noise].index(w) for w in want]
        y = sweep.y[:, cols]
        unsafe = sweep.tripped[:, cols].any(axis=1)
        if spec.following_error_limit > 0:
            unsafe |= (sweep.max_following_error[:, cols] > spec.following_error_limit).any(
                axis=1)
        sn = np.array([spec.sn_of(row) if not bad else -math.inf
                       for row, bad in zip(y, unsafe, strict=True)])
        return sn, ~unsafe

    def _calibration(self, twin: Any, history: History) -> tuple[float, float]:
        """Median and spread of (measured − twin) S/N over the fully measured gain sets."""
        done = [e for e in evaluations(history) if e.complete]
        pred, _ = self._predict(twin, history, [e.gains for e in done])
        err = np.array([e.value for e in done]) - pred
        err = err[np.isfinite(err)]
        if err.size == 0:
            return 0.0, math.inf
        offset = float(np.median(err))
        # The median deviation, not the largest: one gain set the twin got badly wrong (far
        # from the others) must not widen the interval until everything "confirms".
        spread = float(np.median(np.abs(err - offset))) if err.size > 2 else math.inf
        return offset, spread

    def _correction(self, twin: Any, history: History, centre: np.ndarray, scale: np.ndarray
                    ) -> tuple[Correction, float, list[float] | None]:
        """The machine's correction of the twin's S/N as a function of the gains (window
        spans from ``centre``, one row per gain set), the spread of the corrected twin's
        errors on the measured gain sets (the interval's basis), and the linear correction's
        coefficients (``discrepancy = "linear"``, for the batch's plan; else ``None``).

        The twin's error is not a constant: it grows the further the gains lie from those it
        was identified on (an unmodelled chatter, a friction the family lacks). ``"linear"``
        fits one slope per gain to every measured gain set; ``"local"`` lets each measured
        gain set correct the twin near it (:func:`local_discrepancy`); ``"offset"`` is their
        median alone.
        """
        o = self.options
        if o.discrepancy == "offset":
            offset, spread = self._calibration(twin, history)
            return (lambda z: np.full(len(z), offset)), spread, None
        # Every fully measured gain set, those the machine measured far below the prediction
        # too (left out of the fit, :meth:`_unmodelled`): around them the twin is not to be
        # trusted, and the correction says so.
        done = [e for e in evaluations(history) if e.complete]
        pred, _ = self._predict(twin, history, [e.gains for e in done])
        err = np.array([e.value for e in done]) - pred
        ok = np.isfinite(err)
        z = np.array([(self.box.point(e.gains) - centre) / scale for e in done]
                     ).reshape(len(done), self.box.dim)[ok]
        err = err[ok]
        if err.size == 0:
            return (lambda q: np.zeros(len(q))), math.inf, (
                [0.0] * (self.box.dim + 1) if o.discrepancy == "linear" else None)
        if o.discrepancy == "local":
            gp = local_discrepancy(z, err)
            res = gp.loo
            spread = float(np.median(np.abs(res - np.median(res)))) if err.size > 2 \
                else math.inf
            return gp, spread, None
        coef = np.zeros(self.box.dim + 1)
        coef[0] = float(np.median(err))
        if err.size > self.box.dim + 1:
            x = np.column_stack([np.ones(err.size), z])
            # Ridge on the slopes (not the intercept): one dB per span of prior scale.
            lam = np.diag([0.0] + [o.ridge] * self.box.dim)
            coef = np.linalg.solve(x.T @ x + lam, x.T @ err)
            res = err - x @ coef
        else:
            res = err - coef[0]
        spread = float(np.median(np.abs(res - np.median(res)))) if err.size > 2 else math.inf
        return (lambda q: coef[0] + np.asarray(q) @ coef[1:]), spread, [float(v) for v in coef]

    def _search(self, twin: Any, history: History, room: int, reach: float,
                correction: Correction | None = None) -> Found:
        """The twin's ``room`` best distinct safe gain sets not measured yet, with their S/N,
        in the trust region of ``reach`` spans, ranked with the exploration bonus
        (``explore``); whether the first lies on the region's edge inside the box (the optimum
        may lie beyond: the next round widens the region); and their bonuses."""
        o = self.options
        base = best_measured(history).gains
        centre = self.box.point(base)
        span = self._span()
        lo, hi = self._region(history, centre, span, reach, twin)
        scale = np.maximum(span, 1e-12)
        if correction is None:  # (``propose`` passes the one it computed for this twin)
            correction = self._correction(twin, history, centre, scale)[0]

        def spans(sets: list[Gains]) -> np.ndarray:
            """The gain sets in window spans from the best measured (the correction's unit)."""
            return np.array([(self.box.point(g) - centre) / scale for g in sets])

        def corrected(sets: list[Gains], z: np.ndarray) -> np.ndarray:
            raw, _ = self._predict(twin, history, sets)
            return raw + correction(z)

        def bonus(z: np.ndarray) -> np.ndarray:
            """The exploration bonus of ``explore`` posterior standard deviations."""
            if o.explore <= 0.0 or not isinstance(correction, LocalDiscrepancy):
                return np.zeros(len(z))
            return o.explore * correction.std(z)

        rng = np.random.default_rng([self.seed, len(history.batches), 20])
        if o.shape == "ball":
            # Uniform in the ball: drawn in its box, kept inside (a 4-gain ball fills about
            # a third of its box; enough draws that ``samples`` remain).
            draws = rng.uniform(lo, hi, (8 * o.samples, self.box.dim))
            inside = self._in_ball(draws, centre, scale, reach)
            pts = [centre] + list(draws[inside][:o.samples])
        else:
            pts = [centre] + list(rng.uniform(lo, hi, (o.samples, self.box.dim)))
        # One gain at a time across the region from the best measured, the others held: the
        # optimum often lies along one gain from it (a higher KP with the feed-forward
        # already matched), on a ridge that random draws in four dimensions rarely hit.
        lines = [np.where(np.arange(self.box.dim) == i, v, centre)
                 for i in range(self.box.dim)
                 for v in np.linspace(lo[i], hi[i], LINE_POINTS)]
        if o.shape == "ball":
            lines = [u for u in lines if self._in_ball(u[None, :], centre, scale, reach)[0]]
        pts += lines
        sets = [self.box.gains(u, base) for u in pts]
        z = spans(sets)
        sn, extra = corrected(sets, z), bonus(z)
        top = np.argsort(-(sn + extra))[:3]
        width = 0.1 * (hi - lo)
        more = [np.clip(pts[i] + rng.uniform(-width, width), lo, hi)
                for i in top for _ in range(o.samples // 3)]
        if o.shape == "ball":
            more = [u for u in more if self._in_ball(u[None, :], centre, scale, reach)[0]]
        sets2 = [self.box.gains(u, base) for u in more]
        z2 = spans(sets2) if sets2 else np.empty((0, self.box.dim))
        sn2 = corrected(sets2, z2) if sets2 else np.empty(0)
        allsets, allsn = sets + sets2, np.concatenate([sn, sn2])
        extra = np.concatenate([extra, bonus(z2)])
        measured = {_key(e.gains) for e in evaluations(history)}
        # The machine's trips teach what the twin's family may not model (a resonance that
        # chatters): a gain set nearer a tripped one than the best measured is never sent.
        trips = [self.box.point(e.gains) / scale for e in evaluations(history)
                 if not e.complete]
        best_u = centre / scale

        def usable(i: int) -> bool:
            """Not measured yet, and no nearer a gain set that tripped than the best."""
            if _key(allsets[i]) in measured:
                return False
            us = self.box.point(allsets[i]) / scale
            return not (trips and min(float(np.linalg.norm(us - t)) for t in trips) < float(
                np.linalg.norm(us - best_u)))

        chosen: list[tuple[Gains, float]] = []
        explored: list[float] = []
        seen: set[tuple[tuple[str, str, float], ...]] = set()
        for i in np.argsort(-(allsn + extra)):
            if not math.isfinite(allsn[i]) or len(chosen) >= room:
                break
            k = _key(allsets[i])
            if k in seen:
                continue
            u = self.box.point(allsets[i])
            if any(np.max(np.abs(u - self.box.point(g)) / scale) < 0.05 for g, _ in chosen):
                continue  # distinct candidates: a twentieth of a window span apart
            if not usable(int(i)):
                continue
            seen.add(k)
            chosen.append((allsets[i], float(allsn[i])))
            explored.append(float(extra[i]))
        edge = False
        best = -math.inf
        if chosen:
            u = self.box.point(chosen[0][0])
            tol = 0.02 * (hi - lo)
            edge = bool(np.any(((u - lo <= tol) & (lo > 0.0)) | ((hi - u <= tol) & (hi < 1.0))))
            best = chosen[0][1]
        if np.any(extra > 0.0):
            # The bonus reorders the candidates: "nothing better predicted" asks of the gain
            # set the twin rates highest, sent or not (a far one the bonus ranks first must
            # not end a study a near one would continue).
            best = next((float(allsn[i]) for i in np.argsort(-allsn)
                         if math.isfinite(allsn[i]) and usable(int(i))), -math.inf)
        return Found(chosen, edge, explored, best)

    def _span(self) -> np.ndarray:
        """Each slot's first window's span in box coordinates (the search's unit)."""
        return np.array([(self.windows[s].levels[-1] - self.windows[s].levels[0])
                         for s in self.box.slots]) / (self.box.high - self.box.low)

    @staticmethod
    def _in_ball(u: np.ndarray, centre: np.ndarray, scale: np.ndarray, reach: float
                 ) -> np.ndarray:
        """Which rows of ``u`` (box coordinates) lie within ``reach`` window spans of
        ``centre`` (``shape = "ball"``)."""
        return np.linalg.norm((u - centre) / scale, axis=1) <= reach * (1.0 + 1e-12)

    def _region(self, history: History, centre: np.ndarray, span: np.ndarray, reach: float,
                twin: Any) -> tuple[np.ndarray, np.ndarray]:
        """The trust region in box coordinates: ``reach`` spans around ``centre``, or with
        ``growth`` every gain from the factor's lower bound up to ``g`` times its value in the
        best measured gain set (at least the first window's top), ``g`` shrinking towards 1
        with ``reach`` after each miss (``1 + (growth - 1) reach / options.reach``); a factor
        of the law's feed-forward terms with ``ff_growth`` instead (up to its bound: none)."""
        from taguchi_tune.twin.laws import FEED_FORWARD

        o = self.options
        if o.growth is None:
            return np.clip(centre - reach * span, 0.0, 1.0), np.clip(centre + reach * span,
                                                                     0.0, 1.0)
        shrink = reach / o.reach
        feed = FEED_FORWARD.get(twin.law.name, frozenset())
        done = evaluations(history)
        tripped = [e.gains for e in done if not e.complete]
        best = best_measured(history).gains
        # A gain set the machine measured clearly below the best (twice the interval's
        # floor) marks, like a trip, where the S/N turns down: past the best loop gains that
        # is the stability boundary the family does not model (docs/twin.md §6).
        top_value = max((e.value for e in done if e.complete), default=-math.inf)
        worse = [e.gains for e in done
                 if e.complete and e.value < top_value - 2.0 * o.confirm_db]
        if o.anchor == "confirmed":
            best = self._confirmed_best(history)
        hi = np.ones(self.box.dim)
        for i, (a, f) in enumerate(self.box.slots):
            ff = twin.factor_map.get(f) in feed
            growth = o.ff_growth if ff else o.growth
            if growth is None:
                continue
            g = 1.0 + (growth - 1.0) * shrink
            # Around the best measured set, not the largest clean value: a candidate the
            # machine measured worse than the best (a miss) does not move the region on.
            top = max(self.windows[(a, f)].levels[-1], best[a][f])
            limit = g * top
            if not ff:
                # A loop gain above every clean value that tripped marks the boundary the
                # twin does not see: stay a tenth below it.
                over = [t[a][f] for t in tripped if t[a][f] > top]
                if over:
                    limit = min(limit, max(top, 0.9 * min(over)))
                down = [w[a][f] for w in worse if w[a][f] > top]
                if down:
                    # Half way to it: the S/N turned down somewhere between.
                    limit = min(limit, max(top, 0.5 * (top + min(down))))
            hi[i] = (limit - self.box.low[i]) / (self.box.high[i] - self.box.low[i])
        hi = np.clip(np.maximum(hi, centre), 0.0, 1.0)
        return np.zeros(self.box.dim), hi

    def _confirmed_best(self, history: History) -> Gains:
        """The best fully measured gain set among those the twin may grow from: the start,
        the identification array's rows, and the twin's candidates the machine measured
        within their interval (``anchor = "confirmed"``)."""
        spec = history.spec
        best, value = history.start.gains, -math.inf
        for e in evaluations(history):
            if not e.complete or e.value <= value:
                continue
            if e.batch >= 0:
                plan = history.batches[e.batch].batch.plan
                if plan.get("strategy") == "twin":
                    label = history.batches[e.batch].batch.candidates[e.row].label
                    y = history.batches[e.batch].y[spec.axes[0]][e.row]
                    pred = float(plan["predicted_sn"].get(label, math.nan))
                    if not abs(spec.sn_of(y) - pred) <= float(plan["half_width_db"]):
                        continue
            best, value = e.gains, e.value
        return best

    def _conclude(self, history: History, twin: Any | None, why_not: str | None
                  ) -> TwinDecision | None:
        """The decision on the last batch, when it was a twin batch."""
        if not history.batches or history.batches[-1].batch.plan.get("strategy") != "twin":
            return None
        m = history.batches[-1]
        plan = m.batch.plan
        spec = history.spec
        measured = {}
        for r, c in enumerate(m.batch.candidates):
            measured[c.label] = spec.sn_of(m.y[spec.axes[0]][r])
        pred = {str(k): float(v) for k, v in plan["predicted_sn"].items()}
        best = next(iter(pred))
        hw = float(plan["half_width_db"])
        confirmed = bool(abs(measured[best] - pred[best]) <= hw)
        left = (self.options.budget - spent(history)) // len(spec.noise_levels)
        if confirmed and self.options.confirmed == "stop" and not (
                plan.get("at_edge", False) and self.options.edge == "widen"):
            nxt, reason = "stop", "the machine confirmed the twin's optimum"
        elif left < 1:
            nxt, reason = "stop", f"budget of {self.options.budget} experiments spent"
        elif confirmed and self.options.confirmed == "continue":
            nxt, reason = "continue", ("the machine confirmed the twin: refit, search again "
                                       "from the best measured gains")
        elif why_not is not None:
            nxt, reason = "fallback", f"the refitted twin does not fit ({why_not}): Taguchi rule"
        elif confirmed:
            nxt, reason = "widen", ("confirmed on the trust region's edge: refit and search "
                                    "around it")
        else:
            nxt, reason = "refit", "refit on every trace and tune again"
        nrmse = plan.get("nrmse_median")
        return TwinDecision(len(history.batches) - 1, str(plan["fit"]), pred, measured, hw,
                            confirmed, nxt, reason,
                            {c.label: c.gains for c in m.batch.candidates},
                            math.nan if nrmse is None else float(nrmse))

    def _reach(self, history: History) -> float:
        """The trust region's half-width: ``reach`` spans, times ``widen`` after every round
        whose best the machine confirmed on the region's edge, halved after every round whose
        best it measured below the interval or tripped (down to a quarter of ``reach``); read
        back from the plans. A best measured *above* its interval keeps the region: the twin
        was pessimistic there, the step a success (a trust region shrinks when the model
        promised more than the step gave, not less)."""
        reach = self.options.reach
        for r, m in enumerate(history.batches):
            plan = m.batch.plan
            if plan.get("strategy") != "twin":
                continue
            reach = float(plan["reach"])
            d = self._conclude(history.upto(r + 1), None, None)
            if d is not None and d.next == "widen":
                reach *= self.options.widen
            elif d is not None and not d.confirmed and not _beat(d):
                # The twin promised more than the machine gave that far out (a trip or a
                # shortfall): trust it half as far.
                reach = max(reach / 2.0, self.options.reach / 4.0)
        return reach

    def _identify(self, history: History, rows: int | None = None) -> Proposal | None:
        """The identification batch: the Taguchi rule's first array around the start (its
        last ``rows`` rows, the highest levels of its first factor, when given), when the
        budget holds it and one twin batch after it (``None`` otherwise)."""
        n = len(history.spec.noise_levels)
        inner = TaguchiStrategy(self.windows, max_stages=1, label=self.label)
        step = inner.propose(History(history.spec, history.start, (), history.start_keys,
                                     history.traces)).next
        if not isinstance(step, Batch):
            return None
        cands = step.candidates if rows is None else step.candidates[-rows:]
        if (len(cands) + self.options.batch) * n > self.options.budget - spent(history):
            return None  # (the identification moves, if any, are spent already)
        what = ("the Taguchi rule's first array" if rows is None else
                f"{len(cands)} of the Taguchi rule's first array's rows (the baseline's moves "
                "are too few to fit the twin on)")
        plan = dict(step.plan) | {"twin_identify": f"{what}: the moves the twin is "
                                                   "identified on"}
        if rows is not None:
            # Not the array's analysis: a few of its gain sets, measured for their traces.
            plan = {"twin_identify": plan["twin_identify"]}
        return Proposal(Batch(step.role if rows is None else "trial", step.name if rows is None
                              else f"{self.label} twin identification".strip(),
                              step.key if rows is None else f"{history.spec.key}/w0", cands,
                              plan, None, note=f"twin: identification on {what}"))

    def propose(self, history: History) -> Proposal:
        """The twin's next batch, the fallback's, or stop (see the module)."""
        spec = history.spec
        k = self._fallback_from(history)
        if k is not None:
            return self._fallback(history, k, None)
        n = len(spec.noise_levels)
        if history.batches:
            last = history.batches[-1]
            d0 = self._conclude(history, None, None)
            if d0 is not None and d0.next == "stop":
                return Proposal(Stop(d0.reason), (Decision(d0.batch, d0),))
            del last
        room = (self.options.budget - spent(history)) // n
        if room < 1:
            return Proposal(Stop(f"budget of {self.options.budget} experiments spent"))
        why: str | None = None
        skipped = ""
        if not history.batches and self.options.identify == "taguchi":
            try:
                from taguchi_tune.twin.traces import history_traces

                history_traces(history)  # no traces, or none the twin reads: the fallback
            except InputError as exc:
                why = str(exc)
            if why is None:
                ident = self._identify(history)
                if ident is not None:
                    return ident
                skipped = (f"identification skipped: the budget of {self.options.budget} "
                           "experiments leaves no room for the Taguchi rule's first array "
                           "and one twin batch; the twin is fitted on the baseline alone")
        if not history.batches and self.options.identify == "none":
            from taguchi_tune.twin.fit import MIN_MOVES

            # Too few noise levels for the baseline alone to fit on (two levels: two moves):
            # as few of the first array's rows as make up the difference.
            done = int(np.isfinite(np.asarray(history.start.y[spec.axes[0]], float)).sum()
                       ) + len(history.identification_keys)
            if done < MIN_MOVES:
                ident = self._identify(history, rows=-(-(MIN_MOVES - done) // n))
                if ident is not None:
                    return ident
        twin = None
        try:
            if why is not None:
                raise InputError(why)
            twin, note = self._fit(history)
            fit_upto = len(history.batches)
            fit_line = twin.quality.reason + note
            kept = self._kept_fit(history)
            if not twin.ok and kept is not None:
                # The new moves spoil the refit (an unmodelled effect at the newest gains, or
                # a held-out judge of a few moves): keep the fit the last batch passed with,
                # on the traces it had, and say so. The machine still judges every batch.
                again, note = self._fit(history, upto=kept)
                if again.ok:
                    fit_line = (f"refit not used ({twin.quality.reason}); the fit on the "
                                f"first {kept} batches kept: {again.quality.reason}{note}")
                    twin, fit_upto = again, kept
            if not twin.ok:
                why = twin.quality.reason
        except InputError as exc:
            why = str(exc)
        decision = self._conclude(history, twin, why)
        decisions = () if decision is None else (Decision(decision.batch, decision),)
        if why is not None:
            prop = self._fallback(history, len(history.batches), f"twin not used: {why}")
            return Proposal(prop.next, decisions + prop.decisions)
        assert twin is not None
        centre = self.box.point(best_measured(history).gains)
        correction, spread, coef = self._correction(twin, history, centre,
                                                    np.maximum(self._span(), 1e-12))
        gp = correction if isinstance(correction, LocalDiscrepancy) else None
        # The plan's offset: the median the predictions were shifted by ("offset"); 0 where
        # the correction depends on the gains (the search's S/N is corrected already).
        offset = float(correction(np.zeros((1, self.box.dim)))[0]) \
            if self.options.discrepancy == "offset" else 0.0
        reach = self._reach(history)
        chosen, edge, explored, best = self._search(twin, history,
                                                    min(self.options.batch, room), reach,
                                                    correction)
        if not chosen:
            return Proposal(Stop("the twin finds no safe gain set that was not measured"),
                            decisions)
        hw = max(self.options.confirm_db,
                 min(2.0 * spread if math.isfinite(spread) else 0.0, 4.0 * self.options.confirm_db))
        rounds = sum(1 for m in history.batches if m.batch.plan.get("strategy") == "twin")
        if decision is not None and decision.confirmed and rounds >= self.options.min_rounds:
            # The twin was right last time: ask the machine again only where it predicts a
            # gain over the best measured gain set (within the interval a gain is still more
            # likely than not, and the budget pays for it). Before ``min_rounds`` batches the
            # twin rests on too few gain sets for "nothing better" to end the study: its best
            # candidate is sent anyway, and its traces teach the next fit.
            # A gain below ``min_gain_db`` is not worth a machine experiment: near the best
            # measured set the local correction makes the twin say what the machine said
            # there, and a twin that only reshuffles the last hundredths of a dB would
            # otherwise ask for one neighbour after another until the budget is spent.
            top = max(e.value for e in evaluations(history) if e.complete) + \
                self.options.min_gain_db
            if best <= top and self.options.stop_on == "either" and (
                    twin.other is not None):
                # The cautious hypothesis sees nothing better; the loop's alone may: its best,
                # if the cautious one predicts it safe, is the last question worth asking.
                found = self._search(replace(twin, other=None), history,
                                     min(self.options.batch, room), reach)
                if found.chosen and found.best > top:
                    _, safe = self._predict(twin, history, [g for g, _ in found.chosen])
                    keep = [k for k, ok in enumerate(safe) if ok]
                    if keep:
                        chosen = [found.chosen[k] for k in keep]
                        explored = [found.explored[k] for k in keep]
                        # Of the candidates the cautious hypothesis lets it send (with the
                        # bonus, the loop's highest may not be among them).
                        best = max(s for _, s in chosen)
            # A twin whose refit failed the gate (the fit of an earlier batch kept) has not
            # seen the newest traces: its "nothing better" speaks of gains the machine has
            # left behind, so it does not end the study; its best candidate is sent, and its
            # traces teach the next refit (docs/twin.md §6 step 4).
            stale = fit_upto < len(history.batches)
            if best <= top and not stale:  # (the search's S/N is corrected already)
                gain = (f"{self.options.min_gain_db:g} dB better than " if
                        self.options.min_gain_db > 0 else "better than ")
                return Proposal(Stop(
                    f"the machine confirmed the twin, and the twin predicts nothing {gain}"
                    f"the best measured {top - self.options.min_gain_db:.2f} dB (best "
                    f"candidate {best:.2f} ± {hw:.2f} dB)"), decisions)
        t = rounds + 1
        cands = tuple(Candidate(g, f"c{i + 1}") for i, (g, _) in enumerate(chosen))
        plan = {"strategy": "twin", "round": t, "fit": fit_line, "fit_upto": fit_upto,
                "reach": reach, "at_edge": edge,
                "nrmse_median": twin.quality.nrmse_median, "mode": twin.model.mode,
                "period": twin.model.period, "offset_db": offset, "half_width_db": hw,
                "predicted_sn": {c.label: s for c, (_, s) in zip(cands, chosen, strict=True)}}
        if coef is not None:
            plan["discrepancy_db"] = [float(v) for v in coef]
        if gp is not None:
            # What the local correction rests on (the batch's plan is its record).
            plan["discrepancy_gp"] = {"median_db": gp.mean, "length_spans": gp.length,
                                      "noise_ratio": gp.eta, "gain_sets": int(gp.loo.size)}
            if self.options.explore > 0.0:
                plan["explore_db"] = {c.label: b for c, b in zip(cands, explored, strict=True)}
                # The stop rule's question: the highest corrected S/N of any candidate, sent
                # or not (the bonus may send another first).
                plan["best_predicted_sn"] = best
        return Proposal(Batch("trial", f"{self.label} twin {t}".strip(), f"{spec.key}/w{t}",
                              cands, plan, note=skipped), decisions)

    def result(self, history: History) -> Measurement:
        """The best fully measured gain set (never the twin's unmeasured prediction)."""
        return best_measured(history)

    def summary(self, history: History) -> dict[str, Any]:
        """Twin rounds, the fallback if any, experiments spent."""
        rounds = [m.batch.plan for m in history.batches if m.batch.plan.get("strategy") == "twin"]
        k = self._fallback_from(history)
        return {"strategy": self.name, "twin_rounds": len(rounds),
                "fits": [r["fit"] for r in rounds],
                "fallback": None if k is None else history.batches[k].batch.plan["twin_fallback"],
                "experiments": spent(history)}


#: Points per gain of the search's one-gain-at-a-time lines through the best measured gains.
LINE_POINTS = 17

#: The machine's correction of the twin's S/N at gain sets given in window spans (one row
#: each), in dB.
Correction = Callable[[np.ndarray], np.ndarray]

#: Length scales (window spans) and noise-to-signal variance ratios the local discrepancy's
#: Gaussian process chooses among by its marginal likelihood.
GP_LENGTHS = (0.25, 0.5, 1.0, 2.0)
GP_NOISE = (0.05, 0.2, 1.0)


@dataclass(frozen=True)
class LocalDiscrepancy:
    """The twin's discrepancy as a Gaussian process (:func:`local_discrepancy`); called with
    gain sets in window spans (one row each), it gives the correction in dB.

    Attributes
    ----------
    mean
        The median of the measured errors: the correction far from every measured gain set.
    z, alpha
        The measured gain sets (window spans) and the process's weights, ``(C + eta I)^-1 r``.
    length, eta
        The kernel's length scale (window spans) and noise-to-signal variance ratio chosen.
    loo
        The leave-one-out residuals at the measured gain sets (dB).
    inv, sigma2
        ``(C + eta I)^-1`` and the profiled signal variance (dB²), for :meth:`std`.
    """

    mean: float
    z: np.ndarray
    alpha: np.ndarray
    length: float
    eta: float
    loo: np.ndarray
    inv: np.ndarray | None = None
    sigma2: float = 0.0

    def _kernel(self, q: np.ndarray) -> np.ndarray:
        """The kernel between ``q`` (window spans, one row each) and the measured gain sets."""
        q = np.asarray(q, float).reshape(len(q), self.z.shape[1])
        d2 = ((q[:, None, :] - self.z[None, :, :]) ** 2).sum(axis=2)
        return np.exp(-0.5 * d2 / self.length**2)

    def std(self, q: np.ndarray) -> np.ndarray:
        """The posterior standard deviation of the correction at ``q`` (window spans, one row
        each), in dB: 0 with fewer than three gain sets (the median alone)."""
        if self.alpha.size == 0 or self.inv is None:
            return np.zeros(len(q))
        k = self._kernel(q)
        var = self.sigma2 * (1.0 - np.einsum("ij,jk,ik->i", k, self.inv, k))
        return np.sqrt(np.maximum(var, 0.0))

    def __call__(self, q: np.ndarray) -> np.ndarray:
        if self.alpha.size == 0:
            return np.full(len(q), self.mean)
        return self.mean + self._kernel(q) @ self.alpha


def local_discrepancy(z: np.ndarray, err: np.ndarray) -> LocalDiscrepancy:
    """The twin's discrepancy as a Gaussian process (Kennedy & O'Hagan 2001; docs/twin.md §6):
    the median of ``err`` plus a zero-mean process with a squared-exponential kernel in window
    spans, its length scale and noise ratio chosen on a grid (:data:`GP_LENGTHS`,
    :data:`GP_NOISE`) by the marginal likelihood, the signal variance profiled out.

    Parameters
    ----------
    z
        The measured gain sets in window spans, one row each.
    err
        Measured minus twin S/N at each (dB).

    Returns
    -------
    LocalDiscrepancy
        Near a measured gain set the correction is what the machine said there, far from
        every one the median. Fewer than three gain sets, or errors all equal: the median
        alone.
    """
    err = np.asarray(err, float)
    z = np.asarray(z, float).reshape(err.size, -1)
    mean = float(np.median(err))
    r = err - mean
    n = r.size
    if n < 3 or float(np.max(np.abs(r))) < 1e-9:
        return LocalDiscrepancy(mean, z, np.zeros(0), 1.0, 1.0, r)
    d2 = ((z[:, None, :] - z[None, :, :]) ** 2).sum(axis=2)
    best: tuple[float, float, float] | None = None
    for length in GP_LENGTHS:
        c = np.exp(-0.5 * d2 / length**2)
        for eta in GP_NOISE:
            chol = np.linalg.cholesky(c + eta * np.eye(n))
            w = np.linalg.solve(chol, r)
            # -2 log-likelihood with sigma^2 = r' A^-1 r / n profiled out (constants dropped).
            score = n * math.log(float(w @ w) / n) + 2.0 * float(np.log(np.diag(chol)).sum())
            if best is None or score < best[0]:
                best = (score, length, eta)
    assert best is not None
    _, length, eta = best
    inv = np.linalg.inv(np.exp(-0.5 * d2 / length**2) + eta * np.eye(n))
    alpha = inv @ r
    # The signal variance profiled out of the likelihood, r' (C + eta I)^-1 r / n.
    return LocalDiscrepancy(mean, z, alpha, length, eta, alpha / np.diag(inv), inv,
                            float(r @ alpha) / n)


def _beat(d: TwinDecision) -> bool:
    """Whether the machine measured the twin's best above its interval."""
    best = next(iter(d.predicted_sn))
    return bool(d.measured_sn[best] > d.predicted_sn[best] + d.half_width_db)


def _key(gains: Gains) -> tuple[tuple[str, str, float], ...]:
    return tuple((a, g, float(v)) for a in sorted(gains) for g, v in sorted(gains[a].items()))


def _build(options: TwinOptions, context: StudyContext) -> Strategy:
    if len({a for a, _ in context.windows}) > 1:
        # Several axes in one experiment (Design of Experiment II): a twin per axis.
        from taguchi_tune.tuning.twin_axes import AxesTwinStrategy

        return AxesTwinStrategy(context.windows, options, context.seed, context.label)
    return TwinStrategy(context.windows, options, context.seed, context.label)


#: The backend kinds whose traces the twin reads (:mod:`taguchi_tune.twin.traces`), and the
#: ``[backend]`` key that turns on their servo-period log where the kind has one; an external
#: program's traces are read where its campaign declares the law (``[backend] law``).
TRACED_BACKENDS: dict[str, str | None] = {"linuxcnc": None, "simulator": "servo_traces",
                                          "external": None}


def traced_backend(table: Mapping[str, Any], study: str) -> dict[str, Any]:
    """The ``[backend]`` table a twin study runs on, or the refusal (docs/campaigns.md, "twin").

    A twin fitted on nothing would only ever fall back to the Taguchi rule, so a campaign
    whose backend logs no servo-period traces is refused when it is loaded, before a store
    exists. The built-in simulator logs them when its ``servo_traces`` key is left out (it is
    written into the table, so the store records what ran); an external program must declare
    the controller law its factors feed (``law``, with its ``servo_period_s``).

    Parameters
    ----------
    table
        The campaign's ``[backend]`` table.
    study
        ``"doe1"`` or ``"doe2"``: the study whose strategy is the twin.

    Raises
    ------
    InputError
        A backend kind the twin cannot read (about ``study.strategy``), the simulator's
        ``servo_traces = false`` (about that key), an external program without a declared law
        (about ``backend.command``).
    """
    kind = str(table.get("kind", "simulator"))
    if kind not in TRACED_BACKENDS:
        raise InputError(f"strategy twin fits the servo-period traces of the simulator, "
                         f"linuxcnc or external backend; the {kind} backend logs none the twin "
                         "can read (choose another strategy)", about=(study, "strategy"))
    if kind == "external" and not table.get("law"):
        raise InputError(f"strategy twin ([{study}]) fits the program's servo-period traces: "
                         "declare the controller law its factors feed, law = "
                         "\"linuxcnc_pid\", \"mmc\" or \"pidf\", with servo_period_s "
                         "(docs/backends.md)", about=("backend", "command"))
    key = TRACED_BACKENDS[kind]
    out = dict(table)
    if key is not None:
        if key in out and out[key] is not True:
            raise InputError(f"strategy twin ([{study}]) fits the servo-period traces: set "
                             f"{key} = true or leave it out", about=("backend", key))
        out[key] = True
    return out


register("twin", _build, TwinOptions,
         "tune on a twin fitted to the traces, confirm on the machine (docs/twin.md)",
         reads_traces=True)
