"""The Taguchi staged-window strategy (the paper's Sections 4 and 5; docs/campaigns.md).

Stage after stage, the study's factors take the levels of their windows on an orthogonal
array, every row measured at every noise level (Table 3: 9 rows x 3 feedrates). Each stage:

1. analyse each axis on its own slots (S/N response table, ANOVA, additive optimum; Fig. 7);
2. confirm: measure the additive optimum at every noise level (predicted vs measured S/N);
3. choose: the confirmed optimum, or the best row actually run when that measured better
   (the paper adopted its best row, run 8 of Table 3);
4. adopt the choice when it beats the gains the stage started from;
5. move the windows (:mod:`taguchi_tune.tuning.windows`, Table 4; with what the history says
   about trips, narrowing less and centred on the adopted gains when the confirmation missed
   its prediction, never growing into the last stage) and stop when a stage gains less than
   ``min_gain_db`` (unless it just located an optimum: one refinement stage) or after
   ``max_stages``.

The same rule serves the three designs of a study: one axis on its own array (Design of
Experiment I), every axis's gains on the same columns of one array (the paper's Design of
Experiment II: machine run ``r`` sets every axis to row ``r``; Table 5) or all slots in one
joint array (L81(3^40)) that keeps every axis's gains orthogonal to the others'.

Tripped or failed experiments count as :data:`PENALTY_FACTOR` times the stage's worst measured
response (a drive that trips is the worst possible outcome) without inventing a measurement;
a confirmation is penalised against the stage it confirms (:mod:`taguchi_tune.tuning.penalty`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from taguchi_tune.doe.analysis import TaguchiAnalysis, analyze
from taguchi_tune.doe.arrays import OrthogonalArray
from taguchi_tune.doe.selection import select_array
from taguchi_tune.doe.sn import mean_goal
from taguchi_tune.errors import InputError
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
    StudySpec,
    decision_kind,
)
from taguchi_tune.tuning.penalty import PENALTY_FACTOR, penalise
from taguchi_tune.tuning.registry import StudyContext, register
from taguchi_tune.tuning.windows import (
    Safety,
    StageRule,
    Window,
    WindowDecision,
    next_windows,
    parabola_vertex,
    recentre,
    window_around,
)

__all__ = ["PENALTY_FACTOR", "Slot", "StageDecision", "TaguchiOptions", "TaguchiStrategy",
           "penalised"]

Slot = tuple[str, str]  # (axis, factor)


def penalised(values: np.ndarray, sn: str) -> tuple[np.ndarray, int]:
    """A stage's responses of one axis with each missing one penalised against the stage.

    :func:`taguchi_tune.tuning.penalty.penalise` with the stage itself as the reference.

    Raises
    ------
    ValueError
        When nothing was measured (the engine stops the campaign before that happens).
    """
    return penalise(values, sn)


Choice = Literal["additive", "vertex", "interaction", "best-run"]

_CHOICE_OF_LABEL: dict[str, Choice] = {
    "additive optimum (confirmed)": "additive", "parabola vertex (confirmed)": "vertex",
    "interaction optimum (confirmed)": "interaction"}


@decision_kind
@dataclass(frozen=True)
class StageDecision(DecisionRecord):
    """Why a stage ended where it did (stored with the stage, read by summary and report).

    Its JSON form (:meth:`to_json`, kind ``"taguchi-stage"``, version 1) keeps ``chosen`` as
    the label people read and ``choice`` as the typed value; :meth:`from_json` also reads the
    form stored before it had a version (the same keys).
    """

    stage: int
    name: str
    windows: Mapping[str, list[float]]
    predicted_sn: Mapping[str, float | None]
    confirmed_sn: Mapping[str, float]
    best_run: int
    best_run_sn: Mapping[str, float]
    chosen: Choice
    adopted: bool
    sn_before: float
    sn_after: float
    # ``field()``: no default, though the record's protocol declares both (None by default).
    gain_db: float = field()
    penalised: int
    gains: Gains = field()
    window_decisions: tuple[tuple[str, WindowDecision], ...]
    stop: str | None = None

    kind: ClassVar[str] = "taguchi-stage"
    version: ClassVar[int] = 1

    @property
    def chosen_label(self) -> str:
        """For people: ``"additive optimum (confirmed)"``, ``"parabola vertex (confirmed)"``,
        ``"interaction optimum (confirmed)"`` or ``"best run 8"``."""
        if self.chosen == "additive":
            return "additive optimum (confirmed)"
        if self.chosen == "vertex":
            return "parabola vertex (confirmed)"
        if self.chosen == "interaction":
            return "interaction optimum (confirmed)"
        return f"best run {self.best_run}"

    def describe(self) -> str:
        """``best run 8: +3.10 dB, adopted; next windows M5.KP 100/130/160; ...``."""
        head = (f"{self.chosen_label}: {self.gain_db:+.2f} dB, "
                f"{'adopted' if self.adopted else 'not adopted'}")
        if self.stop:
            return head + f"; stop: {self.stop}"
        moves = self.window_decisions[:8]
        if moves:
            head += "; next windows " + "; ".join(
                f"{a}.{d.name} {'/'.join(f'{v:g}' for v in d.new.levels)}" for a, d in moves) \
                + (" ..." if len(self.window_decisions) > 8 else "")
        return head

    def fields(self) -> dict[str, Any]:
        """JSON fields (``chosen`` is the label; ``choice`` the typed value)."""
        return {
            "stage": self.stage, "name": self.name, "windows": dict(self.windows),
            "predicted_sn": dict(self.predicted_sn), "confirmed_sn": dict(self.confirmed_sn),
            "best_run": self.best_run, "best_run_sn": dict(self.best_run_sn),
            "chosen": self.chosen_label, "choice": self.chosen, "adopted": self.adopted,
            "sn_before": self.sn_before, "sn_after": self.sn_after, "gain_db": self.gain_db,
            "penalised": self.penalised, "gains": self.gains, "stop": self.stop,
            "window_decisions": [d.to_dict() | {"axis": a} for a, d in self.window_decisions],
        }

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (:meth:`to_json`)."""
        return self.to_json()

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> StageDecision:
        """The decision from its JSON form (version 1, or the unversioned form before it)."""
        version = int(data.get("version", 1))
        if version > cls.version:
            raise ValueError(f"a taguchi-stage decision of version {version}: this release "
                             f"reads up to version {cls.version}")
        best_run = int(data["best_run"])
        choice = data.get("choice") or _CHOICE_OF_LABEL.get(str(data.get("chosen")), "best-run")
        return cls(
            stage=int(data["stage"]), name=str(data["name"]),
            windows={str(k): [float(v) for v in lv] for k, lv in data["windows"].items()},
            predicted_sn={str(a): None if v is None else float(v)
                          for a, v in data["predicted_sn"].items()},
            confirmed_sn={str(a): float(v) for a, v in data["confirmed_sn"].items()},
            best_run=best_run,
            best_run_sn={str(a): float(v) for a, v in data["best_run_sn"].items()},
            chosen=choice, adopted=bool(data["adopted"]), sn_before=float(data["sn_before"]),
            sn_after=float(data["sn_after"]), gain_db=float(data["gain_db"]),
            penalised=int(data.get("penalised", 0)),
            gains={str(a): {str(g): float(v) for g, v in gs.items()}
                   for a, gs in data["gains"].items()},
            window_decisions=tuple((str(w["axis"]), WindowDecision.from_dict(w))
                                   for w in data.get("window_decisions", [])),
            stop=data.get("stop"))

    def summary_row(self) -> dict[str, Any]:
        """The campaign summary's ``history`` entry of the stage."""
        return {"stage": self.stage, "gain_db": self.gain_db, "sn_after": self.sn_after,
                "chosen": self.chosen_label, "adopted": self.adopted, "gains": self.gains,
                "stop": self.stop}


@dataclass
class _State:
    """The strategy's state after replaying a history (never stored: always derived)."""

    windows: dict[Slot, Window]
    current: Measurement
    stage: int = 0
    finest: dict[Slot, float] = field(default_factory=dict)
    decisions: list[StageDecision] = field(default_factory=list)
    stop: str | None = None
    #: Highest value of each slot run at every noise level without a trip.
    clean_top: dict[Slot, float] = field(default_factory=dict)
    #: Lowest value at which a stage's trips concentrated on a slot's top level.
    ceiling: dict[Slot, float] = field(default_factory=dict)


class TaguchiOptions(BaseModel):
    """The Taguchi strategy's options: the keys it reads from a study's section.

    They stand where campaign files have them (docs/campaigns.md): ``[doe1] array``,
    ``max_stages`` (``[doe2] stages``), ``min_gain_db``, ``[doe1.rule]`` and
    ``[doe1.options] vertex`` / ``interactions``; every other key is refused.

    Parameters
    ----------
    array
        ``"auto"`` (the smallest standard array, :func:`taguchi_tune.doe.select_array`) or a
        catalogue name.
    max_stages, min_gain_db
        Stop after this many stages, or when a stage gains less than this (dB).
    rule
        The window rule's thresholds (:class:`~taguchi_tune.tuning.windows.StageRule`).
    vertex
        The refinement at confirmation (docs/campaigns.md): ``"replace"`` confirms the additive
        optimum with each strong factor whose three level means bend down moved to the vertex
        of their parabola (inside the window); ``"both"`` confirms that candidate *and* the
        additive optimum (one more confirmation run per noise level); ``"off"`` the paper's
        additive optimum alone. The confirmation then decides among the confirmed candidates
        and the best row.
    interactions
        Pairs of factors whose interaction the array keeps clear (per-axis designs only): an
        L27 instead of the L9 for the paper's four gains with one pair. At confirmation the
        best cell of each pair's two-way table of S/N means (the other factors at their
        additive optimum) is confirmed as well, when it differs from the additive optimum
        (docs/campaigns.md, "Interactions").
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    array: str = "auto"
    # A comparison's best-known run at ten times the paper's budget holds 40 stages.
    max_stages: int = Field(default=4, ge=1, le=100)
    min_gain_db: float = Field(default=0.5, ge=0)
    rule: StageRule = Field(default_factory=StageRule)
    vertex: Literal["replace", "both", "off"] = "replace"
    interactions: tuple[tuple[str, str], ...] = ()


class TaguchiStrategy(Strategy):
    """Staged level windows on an orthogonal array, confirmation, adopt, move (Section 4).

    Parameters
    ----------
    windows
        The first window of every slot ``(axis, factor)``, in the campaign's factor order.
    options
        :class:`TaguchiOptions` (default: every default).
    design
        ``"per-axis"``: every axis's factors on the same columns of one array (one axis in
        Design of Experiment I, the paper's Design of Experiment II); ``"joint"``: all slots
        in one array.
    label
        Prefix of the stage names (``"DOE-I M5"``).
    overrides
        Options given by name instead of in ``options`` (``max_stages=6``, ``vertex="off"``).
    """

    name = "taguchi"

    def __init__(self, windows: Mapping[Slot, Window], options: TaguchiOptions | None = None,
                 *, design: Literal["per-axis", "joint"] = "per-axis", label: str = "",
                 **overrides: Any) -> None:
        options = options or TaguchiOptions()
        try:
            if overrides:
                options = TaguchiOptions.model_validate({**dict(options), **overrides})
        except ValidationError as exc:
            err = exc.errors()[0]
            raise InputError(f"taguchi option {'.'.join(map(str, err['loc']))}: "
                             f"{err['msg']}") from None
        self.options = options
        self.first = dict(windows)
        self.vertex = options.vertex
        self.interactions = _check_interactions(options.interactions, self.first, design)
        self.max_stages = options.max_stages
        self.min_gain_db = options.min_gain_db
        self.rule = options.rule
        self.design = design
        self.label = label
        self.array, self.columns = self._assign(options.array)
        # The state is replayed from the history at every proposal (the strategy stays pure);
        # a stage's analysis depends only on its windows and measurements, so it is kept.
        self._analyses: dict[tuple[Any, ...], dict[str, TaguchiAnalysis]] = {}

    # ----------------------------------------------------------------------- the design
    def _assign(self, array: str) -> tuple[OrthogonalArray, dict[Slot, int]]:
        try:
            return self._select(array)
        except InputError as exc:  # the array the file names (or none fits): its key
            if exc.where is not None:
                raise
            raise InputError(exc.detail, hint=exc.hint, about=("array",)) from None

    def _select(self, array: str) -> tuple[OrthogonalArray, dict[Slot, int]]:
        n_levels = {len(w.levels) for w in self.first.values()}
        if len(n_levels) != 1:
            raise ValueError("every window of a study needs the same number of levels")
        (n,) = n_levels
        forced = None if array == "auto" else array
        if self.design == "joint":
            names = {f"{a}.{g}": n for (a, g) in self.first}
            assignment = select_array(names, array=forced)
            return assignment.array, {(a, g): assignment.columns[f"{a}.{g}"]
                                      for (a, g) in self.first}
        factors = list(dict.fromkeys(g for (_, g) in self.first))
        assignment = select_array({g: n for g in factors}, self.interactions, array=forced)
        return assignment.array, {(a, g): assignment.columns[g] for (a, g) in self.first}

    def plan(self, spec: StudySpec, windows: Mapping[Slot, Window]) -> dict[str, Any]:
        """JSON description of a stage (stored with it)."""
        return {
            "design": {"array": self.array.name,
                       "columns": {f"{a}.{g}": c + 1 for (a, g), c in self.columns.items()},
                       "axes": list(spec.axes), "noise": {spec.noise_name: list(
                           spec.noise_levels)}, "mode": spec.mode, "layout": self.design},
            "windows": {f"{a}.{g}": list(w.levels) for (a, g), w in windows.items()},
        }

    def gains_of_row(self, windows: Mapping[Slot, Window], row: int,
                     axes: Sequence[str]) -> Gains:
        """Physical gains of every axis in array row ``row`` (0-based)."""
        gains: Gains = {a: {} for a in axes}
        matrix = self.array.matrix
        for (axis, factor), col in self.columns.items():
            gains[axis][factor] = windows[(axis, factor)].value(int(matrix[row, col]))
        return gains

    # ---------------------------------------------------------------------- the analysis
    def analyse(self, spec: StudySpec, windows: Mapping[Slot, Window],
                y: Mapping[str, np.ndarray]) -> dict[str, TaguchiAnalysis]:
        """Analyse each axis on its own slots; ``y[axis]`` is rows x noise levels (penalised)."""
        key = (spec.sn, tuple(spec.axes), tuple((s, windows[s].levels) for s in self.columns),
               tuple((a, y[a].shape, y[a].tobytes()) for a in spec.axes))
        cached = self._analyses.get(key)
        if cached is not None:
            return cached
        result = {}
        matrix = self.array.matrix
        for axis in spec.axes:
            slots = [s for s in self.columns if s[0] == axis]
            table: dict[str, Any] = {"run": np.arange(1, self.array.runs + 1)}
            for slot in slots:
                table[slot[1]] = matrix[:, self.columns[slot]]
            responses = [f"y{j + 1}" for j in range(len(spec.noise_levels))]
            for j, name in enumerate(responses):
                table[name] = y[axis][:, j]
            result[axis] = analyze(table, [g for _, g in slots], responses, sn=spec.sn,
                                   level_values={g: windows[(a, g)].levels for a, g in slots})
        self._analyses[key] = result
        return result

    def _optimum(self, state: _State, analyses: Mapping[str, TaguchiAnalysis],
                 base: Gains) -> Gains:
        gains = {a: dict(g) for a, g in base.items()}
        for (axis, factor) in self.columns:
            level = analyses[axis].optimum.levels[factor]
            gains[axis][factor] = state.windows[(axis, factor)].value(int(level))
        return gains

    def _interaction_optimum(self, state: _State, analyses: Mapping[str, TaguchiAnalysis],
                             optimum: Gains) -> Gains | None:
        """The additive optimum with each interacting pair at the best cell of its two-way table.

        The two-way table holds the mean row S/N of the rows at each pair of levels (the array
        keeps the pair's interaction columns clear, so the other factors balance out in every
        cell); its best cell is the pair's optimum when the effects do not add (Phadke 1989,
        Ch. 5; the additive optimum would combine two main effects that do not hold together).
        ``None`` when no pair's best cell differs from the additive levels.
        """
        if not self.interactions:
            return None
        out = {a: dict(g) for a, g in optimum.items()}
        moved = False
        matrix = self.array.matrix
        for axis in dict.fromkeys(a for a, _ in self.columns):
            row_sn = _row_sn(analyses[axis])
            for first, second in self.interactions:
                ca = matrix[:, self.columns[(axis, first)]]
                cb = matrix[:, self.columns[(axis, second)]]
                cells = {(int(la), int(lb)): float(np.mean(row_sn[(ca == la) & (cb == lb)]))
                         for la in np.unique(ca) for lb in np.unique(cb)}
                (la, lb), _ = max(cells.items(), key=lambda kv: (kv[1], -kv[0][0], -kv[0][1]))
                wa, wb = state.windows[(axis, first)], state.windows[(axis, second)]
                pair = {first: wa.value(la), second: wb.value(lb)}
                if any(out[axis][g] != v for g, v in pair.items()):
                    out[axis].update(pair)
                    moved = True
        return out if moved else None

    def _vertex(self, state: _State, analyses: Mapping[str, TaguchiAnalysis],
                optimum: Gains) -> Gains | None:
        """The additive optimum with strong, bending factors at their parabola's vertex.

        A factor qualifies when its S/N Delta is not weak (the window rule's test) and the
        parabola through its three level means is concave with its vertex inside the window;
        ``None`` when no factor moves.
        """
        out = {a: dict(g) for a, g in optimum.items()}
        moved = False
        for axis in {a for a, _ in self.columns}:
            means = _level_means(analyses[axis], self.columns, axis)
            deltas = {g: max(m) - min(m) for g, m in means.items()}
            strongest = max(deltas.values())
            for g, m in means.items():
                if deltas[g] < self.rule.weak_delta_db \
                        or deltas[g] < self.rule.weak_fraction * strongest:
                    continue
                v = parabola_vertex(state.windows[(axis, g)], m)
                if v is not None and v != out[axis][g]:
                    out[axis][g] = v
                    moved = True
        return out if moved else None

    def _first_windows(self, start: Gains) -> dict[Slot, Window]:
        """The first windows; in the joint design narrowed by ``joint_narrow`` around the start.

        Every row of a joint array sets every axis's gains to window levels at once; on the
        connected machine the edges' combined effect trips the drives (about a third of the
        joint L81's machine runs at the per-axis spacing), so the joint design starts finer.
        """
        if self.design != "joint" or self.rule.joint_narrow <= 1:
            return dict(self.first)
        out = {}
        for (axis, factor), w in self.first.items():
            value = float(start.get(axis, {}).get(factor, w.levels[len(w.levels) // 2]))
            out[(axis, factor)] = window_around(
                value, w.step / self.rule.joint_narrow, integer=w.integer, lower=w.lower,
                upper=w.upper, name=w.name, n=len(w.levels), resolution=w.resolution)
        return out

    # --------------------------------------------------------------------- replay + step
    def _replay(self, history: History) -> tuple[_State, dict[str, TaguchiAnalysis] | None]:
        """The state after the history, and the analysis of a stage awaiting confirmation."""
        spec = history.spec
        state = _State(windows=self._first_windows(history.start.gains), current=history.start)
        pending: dict[str, TaguchiAnalysis] | None = None
        stage_y: dict[str, np.ndarray] = {}
        stage_raw: dict[str, np.ndarray] = {}
        stage_missing = 0
        start_y = [history.start.y[a] for a in spec.axes]
        if all(math.isfinite(v) for ys in start_y for v in ys):
            self._clean(state, [history.start.gains])
        for measured in history.batches:
            self._trips(state, measured, spec.axes)
            if measured.batch.role == "stage":
                state.stage += 1
                for slot, w in state.windows.items():
                    state.finest[slot] = min(w.step, state.finest.get(slot, math.inf))
                stage_raw = {axis: np.asarray(measured.y[axis], float) for axis in spec.axes}
                stage_y = {axis: penalised(stage_raw[axis], spec.sn)[0] for axis in spec.axes}
                # Experiments without a measurement (any axis missing: a trip stops them all).
                stage_missing = int(np.any([~np.isfinite(measured.y[a]) for a in spec.axes],
                                           axis=0).sum())
                pending = self.analyse(spec, state.windows, stage_y)
            elif measured.batch.role == "confirmation" and pending is not None:
                self._conclude(state, spec, pending, stage_y, stage_raw, stage_missing,
                               measured)
                pending = None
        return state, pending

    def _clean(self, state: _State, gain_sets: Sequence[Gains]) -> None:
        for gains in gain_sets:
            for (axis, factor) in self.columns:
                value = gains.get(axis, {}).get(factor)
                if value is not None:
                    slot = (axis, factor)
                    state.clean_top[slot] = max(float(value), state.clean_top.get(slot, -math.inf))

    def _trips(self, state: _State, measured: Measured, axes: Sequence[str]) -> None:
        """Update what the history says about trips: values run cleanly, trip ceilings.

        Rows without a measurement are trips when the batch had no failed experiment (a failed
        experiment says nothing about the gains). A stage whose every tripped row had a slot at
        its top level, above anything that slot ran cleanly before, sets that slot's ceiling.
        """
        rows = measured.batch.candidates
        missing = np.any([~np.isfinite(measured.y[a]) for a in axes], axis=(0, 2))
        before = dict(state.clean_top)
        self._clean(state, [c.gains for c, bad in zip(rows, missing, strict=True) if not bad])
        if measured.failed or not missing.any() or measured.batch.role != "stage":
            return
        matrix = self.array.matrix
        for slot, col in self.columns.items():
            window = state.windows[slot]
            top = len(window.levels)
            if all(int(matrix[r, col]) == top for r in np.flatnonzero(missing)) \
                    and window.levels[-1] > before.get(slot, -math.inf):
                state.ceiling[slot] = min(window.levels[-1], state.ceiling.get(slot, math.inf))

    def _precursor(self, spec: StudySpec, slot: Slot, y: Mapping[str, np.ndarray],
                   means: Sequence[float]) -> str:
        """Why acceleration should stop: a noise level already worse at the preferred edge.

        The S/N prefers an edge level, but at some noise level the response at that edge is
        worse than at the adjacent level (the plant's warning before a trip: at the highest
        feedrate y rises with KP while the lower feedrates still improve). Empty when none, or
        for the nominal-the-best ratios (no one-experiment S/N).
        """
        goal = mean_goal(spec.sn)
        if goal is None:
            return ""
        n = len(means)
        pref = int(np.argmax(means)) + 1
        if pref != n:
            return ""
        inner = n - 1
        codes = self.array.matrix[:, self.columns[slot]]
        with np.errstate(divide="ignore"):
            sn = 20 * np.log10(np.abs(y[slot[0]]))
        sn = -sn if goal == "min" else sn
        for j, level in enumerate(spec.noise_levels):
            edge = float(np.mean(sn[codes == pref, j]))
            near = float(np.mean(sn[codes == inner, j]))
            if edge < near:
                return (f"at {spec.noise_name} {level:g} the response already worsens toward "
                        f"level {pref} ({edge - near:+.2f} dB)")
        return ""

    def _conclude(self, state: _State, spec: StudySpec, analyses: Mapping[str, TaguchiAnalysis],
                  y: Mapping[str, np.ndarray], raw: Mapping[str, np.ndarray], missing: int,
                  confirmation: Measured) -> None:
        axes = spec.axes
        # A confirmation that tripped is penalised against the stage it confirms.
        tried = [(c.label or "additive", spec.measurement(
            c.gains, {a: confirmation.y[a][i] for a in axes}, reference=raw))
            for i, c in enumerate(confirmation.batch.candidates)]
        label, confirmed = max(tried, key=lambda t: t[1].mean_sn())
        row_sn = np.mean([_row_sn(analyses[a]) for a in axes], axis=0)
        best_row = int(np.argmax(row_sn))
        best_gains = {a: {**state.current.gains[a], **g}
                      for a, g in self.gains_of_row(state.windows, best_row, axes).items()}
        gaps = {a: bool((~np.isfinite(raw[a][best_row])).any()) for a in axes}
        best = Measurement(gains=best_gains,
                           y={a: tuple(float(v) for v in raw[a][best_row]) for a in axes},
                           sn={a: float(_row_sn(analyses[a])[best_row]) for a in axes},
                           penalised=int(np.any([~np.isfinite(raw[a][best_row]) for a in axes],
                                                axis=0).sum()),
                           scored={a: tuple(float(v) for v in y[a][best_row])
                                   for a in axes if gaps[a]})
        choice: Choice
        if confirmed.mean_sn() >= float(row_sn[best_row]):
            chosen = confirmed
            choice = ("vertex" if label == "vertex" else
                      "interaction" if label == "interaction" else "additive")
        else:
            chosen, choice = best, "best-run"
        before = state.current.mean_sn()
        after = chosen.mean_sn()
        gain = after - before
        adopted = gain > 0
        if adopted:
            state.current = chosen
        decisions: list[tuple[Slot, WindowDecision]] = []
        # The confirmation missed the additive prediction: interactions the array cannot
        # separate; an interior optimum is then narrowed less (the model is not to be trusted).
        predicted = {a: analyses[a].optimum.predicted_sn for a in axes}
        miss = max((p - confirmed.sn[a] for a, p in predicted.items() if p is not None),
                   default=0.0)
        rule = self.rule
        if rule.miss_margin_db > 0 and miss > rule.miss_margin_db:
            rule = rule.model_copy(update={"narrow_factor": min(rule.narrow_factor,
                                                             rule.miss_narrow_factor)})
        if rule.last_stage_refines and state.stage + 1 == self.max_stages:
            # The next stage is the last: an overshoot could not be corrected, so no step grows.
            rule = rule.model_copy(update={"accelerate": 1.0, "step_growth": 1.0})
        missed = self.rule.miss_margin_db > 0 and miss > self.rule.miss_margin_db
        recentred = choice == "best-run" and adopted and (self.rule.recentre_best_run or missed)
        why = ("the additive prediction missed its confirmation" if missed
               else "the best row was adopted")
        last = {(a, d.name): d for a, d in state.decisions[-1].window_decisions} \
            if state.decisions else {}
        for axis in axes:
            slots = [s for s in self.columns if s[0] == axis]
            response = _level_means(analyses[axis], self.columns, axis)
            safety = [Safety(state.clean_top.get(s), state.ceiling.get(s),
                             self._precursor(spec, s, y, response[s[1]])) for s in slots]
            moved = next_windows([state.windows[s] for s in slots], response, rule,
                                 previous=[last.get(s) for s in slots], gained=gain > 0,
                                 safety=safety)
            for slot, d in zip(slots, moved, strict=True):
                if recentred:
                    d = recentre(d, float(state.current.gains[axis][slot[1]]), why)
                decisions.append((slot, d))
        stop = None
        # A stage that gained and narrowed a window for the first time (the optimum located,
        # not yet resolved) earns one refinement stage even when it gained little.
        fresh = gain > 0 and any(d.action == "narrow" and getattr(
            last.get((a, d.name)), "action", None) != "narrow" for (a, _), d in decisions)
        if gain < self.min_gain_db and not (self.rule.refine_before_stop and fresh):
            stop = f"the stage gained {gain:+.2f} dB, less than min_gain_db {self.min_gain_db:g}"
        elif state.stage >= self.max_stages:
            stop = f"max_stages {self.max_stages} reached"
        elif all(d.new.levels == d.old.levels for _, d in decisions):
            stop = "no window moves: every factor is weak or narrowed to its grain"
        state.decisions.append(StageDecision(
            stage=state.stage, name=self._stage_name(state.stage),
            windows={f"{a}.{g}": list(w.levels) for (a, g), w in state.windows.items()},
            predicted_sn={a: analyses[a].optimum.predicted_sn for a in axes},
            confirmed_sn=dict(confirmed.sn), best_run=best_row + 1, best_run_sn=dict(best.sn),
            chosen=choice, adopted=adopted, sn_before=before, sn_after=after, gain_db=gain,
            penalised=missing, gains={a: dict(g) for a, g in state.current.gains.items()},
            window_decisions=tuple((a, d) for (a, _), d in decisions), stop=stop))
        state.windows = {slot: d.new for slot, d in decisions}
        state.stop = stop

    def _stage_name(self, stage: int) -> str:
        return f"{self.label} stage {stage}".strip()

    def propose(self, history: History) -> Proposal:
        """Next stage, its confirmation, or stop (with the decision of a concluded stage)."""
        spec = history.spec
        state, pending = self._replay(history)
        decisions: tuple[Decision, ...] = ()
        if state.decisions and history.batches \
                and history.batches[-1].batch.role == "confirmation":
            d = state.decisions[-1]
            stage_index = len(history.batches) - 2
            decisions = (Decision(stage_index, d, self._analysis_json(history, stage_index)),)
        if pending is not None:
            base = state.current.gains
            optimum = self._optimum(state, pending, base)
            refined = self._vertex(state, pending, optimum)
            paired = self._interaction_optimum(state, pending, optimum)
            name = self._stage_name(state.stage)
            if refined is None or self.vertex == "off":
                candidates: tuple[Candidate, ...] = (Candidate(optimum, ""),)
            elif self.vertex == "replace":
                candidates = (Candidate(refined, "vertex"),)
            else:
                candidates = (Candidate(optimum, "additive"), Candidate(refined, "vertex"))
            if paired is not None:  # confirmed beside the others; the confirmation decides
                candidates = tuple(Candidate(c.gains, c.label or "additive")
                                   for c in candidates) + (Candidate(paired, "interaction"),)
            plan: dict[str, Any] = {"gains": optimum}
            if refined:
                plan["vertex"] = refined
            if paired:
                plan["interaction"] = paired
            batch = Batch("confirmation", f"{name} confirmation",
                          f"{spec.key}/s{state.stage}/confirm", candidates, plan,
                          parent=len(history.batches) - 1)
            return Proposal(batch, decisions)
        if state.stop is not None:
            return Proposal(Stop(state.stop), decisions)
        s = state.stage + 1
        rows = tuple(Candidate({a: {**state.current.gains[a], **g} for a, g in
                                self.gains_of_row(state.windows, r, spec.axes).items()},
                               f"r{r + 1}") for r in range(self.array.runs))
        batch = Batch("stage", self._stage_name(s), f"{spec.key}/s{s}", rows,
                      self.plan(spec, state.windows))
        return Proposal(batch, decisions)

    def _analysis_json(self, history: History, stage_index: int) -> dict[str, Any]:
        # Re-derived for storage; the analysis is deterministic in the stage's data.
        sub = history.upto(stage_index + 1)
        state, pending = self._replay(sub)
        assert pending is not None
        return {a: an.to_dict() for a, an in pending.items()}

    def pending_analysis(self, history: History) -> dict[str, TaguchiAnalysis] | None:
        """The analysis of the last stage when its confirmation is still to come."""
        return self._replay(history)[1]

    def result(self, history: History) -> Measurement:
        """The adopted gains and their measurement."""
        return self._replay(history)[0].current

    def decisions(self, history: History) -> list[StageDecision]:  # type: ignore[override]
        """Every concluded stage's decision, in order."""
        return self._replay(history)[0].decisions

    def finest_steps(self, history: History) -> dict[Slot, float]:
        """The finest step each slot was run with (opens Design of Experiment II's windows)."""
        return self._replay(history)[0].finest

    def summary(self, history: History) -> dict[str, Any]:
        """Stages and their decisions for the campaign summary."""
        return {"stages": [d.to_dict() for d in self.decisions(history)]}


def _row_sn(analysis: TaguchiAnalysis) -> np.ndarray:
    """Each array row's S/N (``-inf`` for a row without one)."""
    return np.array([float(r.sn if r.sn is not None else -math.inf) for r in analysis.runs])


def _level_means(analysis: TaguchiAnalysis, columns: Mapping[Slot, int], axis: str
                 ) -> dict[str, list[float]]:
    """The S/N response table of ``axis``'s factors (level means, Fig. 7)."""
    table = analysis.response_table["sn"]
    assert table is not None
    return {g: [float(v) for v in table.levels[g]] for (a, g) in columns if a == axis}


def _build(options: TaguchiOptions, context: StudyContext) -> TaguchiStrategy:
    return TaguchiStrategy(context.windows, options, design=context.design, label=context.label)


def _check_interactions(pairs: Sequence[tuple[str, str]], windows: Mapping[Slot, Window],
                        design: str) -> tuple[tuple[str, str], ...]:
    """The interacting pairs, checked against the study's factors (per-axis designs only)."""
    pairs = tuple((str(a), str(b)) for a, b in pairs)
    if not pairs:
        return ()
    if design != "per-axis":
        raise InputError("taguchi option interactions applies to per-axis designs (Design of "
                         "Experiment I, the paper's layout of Design of Experiment II), not to "
                         "the joint design")
    factors = list(dict.fromkeys(g for (_, g) in windows))
    seen: set[frozenset[str]] = set()
    for a, b in pairs:
        unknown = [n for n in (a, b) if n not in factors]
        if unknown:
            raise InputError(f"taguchi option interactions: {', '.join(unknown)} is not a "
                             f"factor of the study ({', '.join(factors)})")
        if a == b or frozenset((a, b)) in seen:
            raise InputError(f"taguchi option interactions: pair {a} x {b} is a repeat or a "
                             "factor with itself")
        seen.add(frozenset((a, b)))
    return pairs


register("taguchi", _build, TaguchiOptions,
         "staged level windows on an orthogonal array (the paper's Sections 4 and 5)")
