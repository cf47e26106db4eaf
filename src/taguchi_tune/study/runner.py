"""One task of a comparison study: a strategy tunes one plant once, then held-out re-evaluation.

A task is what one Dask worker runs (docs/results.md, "Strategies compared"). It runs a
registered strategy (:mod:`taguchi_tune.tuning`) through the campaign's own study loop
(:class:`taguchi_tune.campaign.loop.StudyLoop`: baseline, then ``propose -> measure`` until the
strategy stops or the budget is reached, with the campaign's keys, safety limits, retries,
reading of the response and trip penalty) on an in-memory store
(:class:`taguchi_tune.campaign.memory_store.InMemoryStore`) with the campaign's backend: the
packaged paper campaign's simulated machine by default, or the user's own campaign file
(``campaign = "my.toml"`` in the study file; its representative axes, noise levels, windows,
initial gains, bounds and response). Experiment keys carry the repetition
(``rep3/doe1/M5/s2/r7/n1``), so each repetition sees other measurement noise on a simulated
backend; the re-evaluation keys (``heldout/k/n1``) are never used while tuning and are the same
for every method (common random numbers).

A task is a pure function of its :class:`Task`: same task, same result, on any worker.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from functools import cache
from typing import Any

import numpy as np

from taguchi_tune._memo import Memo
from taguchi_tune.backends.base import ExperimentBackend
from taguchi_tune.campaign._records import ExperimentRecord
from taguchi_tune.campaign.config import (
    CampaignConfig,
    IdentificationConfig,
    campaign_from_dict,
    doe2_defaults,
)
from taguchi_tune.campaign.engine import loop_settings
from taguchi_tune.campaign.loop import StudyLoop, response_of
from taguchi_tune.campaign.memory_store import InMemoryStore
from taguchi_tune.campaign.procedure import Study, StudyOutcome, doe2_start
from taguchi_tune.control.identification import ChirpMove, StepMove
from taguchi_tune.doe.sn import sn_ratio
from taguchi_tune.tuning.base import Batch, Candidate, Gains, Strategy, StudySpec
from taguchi_tune.tuning.penalty import penalise
from taguchi_tune.tuning.registry import StudyContext, build_strategy
from taguchi_tune.tuning.taguchi import TaguchiStrategy
from taguchi_tune.tuning.windows import Window

__all__ = ["Task", "TaskResult", "run_task", "paper_campaign", "task_campaign", "task_backend",
           "heldout_sn", "heldout_not_at_rest", "budgeted_strategy", "taguchi_stage_runs",
           "BASELINE_RUNS"]

#: Experiments of a study's baseline (the starting gains at the three feedrates, Section 4).
BASELINE_RUNS = 3

#: Experiments between two points of a curve unless the study says (:func:`checkpoints`).
CURVE_STEP = 30


@dataclass(frozen=True)
class Task:
    """One tuning run of a study.

    Parameters
    ----------
    method
        The method's name in the study (``"taguchi"``, ``"optuna-tpe"``).
    strategy
        The registered strategy.
    options
        The strategy's ``[doe1]`` keys and ``options`` table.
    plant
        The axis tuned alone (the paper's Design of Experiment I: ``"M2"``, ``"M5"``, ``"M7"``).
    budget
        Experiments per axis, baseline included (the paper's 123).
    rep
        Repetition (noise keys and the strategy's seed).
    heldout
        Number of held-out noise seeds for the re-evaluation.
    checkpoints
        Experiment counts at which the strategy's current choice is re-evaluated (the curve).
    design
        ``"axis"``: ``plant`` alone (Design of Experiment I); ``"paper"`` or ``"joint"``:
        Design of Experiment II on the connected machine (``plant = "machine"``), all eight
        axes from the Design of Experiment I gains, in the paper's layout or the joint L81.
    campaign
        The campaign file the task runs on (absolute path); empty: the packaged paper campaign.
    """

    method: str
    strategy: str
    options: Mapping[str, Any]
    plant: str
    budget: int
    rep: int
    heldout: int = 5
    checkpoints: tuple[int, ...] = ()
    design: str = "axis"
    campaign: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON form (``campaign`` only where the study names one)."""
        out = asdict(self) | {"options": dict(self.options)}
        if not self.campaign:
            del out["campaign"]
        return out


@dataclass(frozen=True)
class TaskResult:
    """What one task found: the final gains, their held-out S/N, the curve and the trips."""

    task: Task
    gains: Gains
    tuning_sn: float
    heldout_sn: float
    heldout_tripped: int
    experiments: int
    tripped: int
    failed: int
    curve: tuple[tuple[int, float], ...] = field(default_factory=tuple)
    stop: str = ""
    #: Re-evaluation runs of the final gains that did not come to rest (a limit cycle the
    #: index does not see: :mod:`taguchi_tune.control.rest`).
    heldout_not_at_rest: int = 0

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {"task": self.task.to_dict(), "gains": self.gains, "tuning_sn": self.tuning_sn,
                "heldout_sn": self.heldout_sn, "heldout_tripped": self.heldout_tripped,
                "heldout_not_at_rest": self.heldout_not_at_rest,
                "experiments": self.experiments, "tripped": self.tripped,
                "failed": self.failed, "curve": [list(p) for p in self.curve],
                "stop": self.stop}


@cache
def paper_campaign() -> CampaignConfig:
    """The packaged paper campaign (:func:`taguchi_tune.paper.campaign_text`)."""
    import tomllib

    from taguchi_tune.paper import campaign_text

    return campaign_from_dict(tomllib.loads(campaign_text()))


@cache
def task_campaign(path: str) -> CampaignConfig:
    """The campaign of a task: the file at ``path``, or the packaged one when ``path`` is empty."""
    if not path:
        return paper_campaign()
    from taguchi_tune.campaign.config import load_campaign

    return load_campaign(path)[0]


@cache
def task_backend(path: str, traces: bool = False) -> ExperimentBackend:
    """The campaign's own backend, one per worker process (a simulated one is stateless);
    ``traces``: with the servo-period log the twin strategy fits on."""
    from pathlib import Path

    from taguchi_tune.campaign.session import make_backend

    config = task_campaign(path)
    if traces:
        config = config.model_copy(update={"backend": _traced(config)})
    # Relative paths in [backend] are the campaign file's (the store path only places them).
    folder = Path(path).resolve().parent if path else Path.cwd()
    return make_backend(config, folder / ".compare.sqlite")


def _loop(path: str, traces: bool = False, **settings: Any) -> StudyLoop:
    config = task_campaign(path)
    return StudyLoop(InMemoryStore(config.name, path=f"<{config.name}: comparison task>"),
                     task_backend(path, traces), loop_settings(config, **settings))


def _traced(config: CampaignConfig) -> Any:
    """The campaign's ``[backend]`` with the servo-period log on (the twin strategy's)."""
    from taguchi_tune.tuning.twin import traced_backend

    return type(config.backend).model_validate(traced_backend(config.backend.model_dump(),
                                                              "doe1"))


def _partial(record: ExperimentRecord) -> float:
    """A run of the index without a measurement: its partial index, at least 1.0 (an error as
    large as the move), and 1.0 where the backend reports none."""
    value = record.metrics.get("y_partial")
    return max(float(value), 1.0) if isinstance(value, int | float) else 1.0


#: Re-evaluation runs of recent gain sets in this worker process: every task of a study's
#: plant or design starts from the same gains (its curve's first point), and the re-evaluation
#: keys are the same for every task (common random numbers), so their runs are the same too.
_HELDOUT: Memo[list[ExperimentRecord]] = Memo(32)  # a worker may run tasks on threads


def _heldout_records(campaign: str, spec: StudySpec, gains: Gains, seeds: int
                     ) -> list[ExperimentRecord]:
    """The re-evaluation runs of ``gains``: ``seeds`` held-out keys at every noise level."""
    key = repr((campaign, spec, sorted((a, sorted(g.items())) for a, g in gains.items()),
                seeds))
    hit = _HELDOUT.get(key)
    if hit is not None:
        return hit
    batch = Batch("stage", "held-out", "heldout",
                  tuple(Candidate(gains, str(k)) for k in range(seeds)))
    records = _loop(campaign).run(spec, batch)[1]
    _HELDOUT.put(key, records)
    return records


def heldout_sn(spec: StudySpec, gains: Gains, seeds: int, campaign: str = "",
               reference: Mapping[str, Sequence[float]] | None = None) -> tuple[float, int]:
    """Mean-over-axes S/N of ``gains`` over ``seeds`` held-out repeats of every noise level.

    The re-evaluation never drops a bad run: a tripped run of the index (``response = "y"``)
    counts with its partial index (at least 1.0), any other missing response with the trip
    penalty (:func:`taguchi_tune.tuning.penalty.penalise`) against ``reference`` (per axis,
    what the task measured while tuning) and the re-evaluation's own responses.
    """
    config = task_campaign(campaign)
    records = _heldout_records(campaign, spec, gains, seeds)
    sn = []
    for a in spec.axes:
        y = [response_of(r, a, config.quality.response) for r in records]
        if config.quality.response == "y":
            y = [v if r.status == "done" else _partial(r) for v, r in zip(y, records,
                                                                         strict=True)]
        ref = [*(reference or {}).get(a, ()), *y]
        sn.append(float(sn_ratio(penalise(y, spec.sn, ref)[0], spec.sn)))
    return float(np.mean(sn)), sum(r.status != "done" for r in records)


def heldout_not_at_rest(spec: StudySpec, gains: Gains, seeds: int, campaign: str = "") -> int:
    """How many of the re-evaluation runs of ``gains`` (:func:`heldout_sn`'s) did not come to
    rest (:mod:`taguchi_tune.control.rest`; 0 where the backend does not check it)."""
    return sum(bool(r.metrics.get("not_at_rest"))
               for r in _heldout_records(campaign, spec, gains, seeds))


def _study(config: CampaignConfig, plant: str) -> tuple[StudySpec, Gains, dict[Any, Window]]:
    group = config.group_of(plant)
    name, levels = next(iter(config.doe1.noise.items()))
    spec = StudySpec(f"DOE-I {plant}", f"doe1/{plant}", (plant,), config.factor_list, name,
                     tuple(float(v) for v in levels), "axis", config.quality.sn)
    windows = {(plant, f.name): Window.of(f, group.windows[f.name]) for f in config.factor_list}
    return spec, {plant: dict(group.initial)}, windows


def strategy_options(strategy: str, options: Mapping[str, Any], budget: int,
                     stage_runs: int | None = None,
                     baseline_runs: int = BASELINE_RUNS) -> dict[str, Any]:
    """The study section for a strategy at ``budget`` experiments (baseline included).

    Taguchi stages cost ``stage_runs`` each (:func:`taguchi_stage_runs`), so ``max_stages`` is
    what the budget allows (left as ``options`` say when ``stage_runs`` is ``None``); the peers
    get the budget after the baseline (``baseline_runs``: one per noise level). The loop holds
    every strategy to the budget in any case (:class:`~taguchi_tune.campaign.loop.LoopSettings`).
    """
    out = {k: v for k, v in options.items() if k != "options"}
    own = dict(options.get("options") or {})
    room = budget - baseline_runs
    if strategy == "taguchi":
        if stage_runs is not None:
            out["max_stages"] = max(1, room // stage_runs)
    else:
        own["budget"] = room
    out["options"] = own
    return out


def taguchi_stage_runs(strategy: TaguchiStrategy, noise_levels: int) -> int:
    """The most experiments one stage of ``strategy`` costs, from its own design and options.

    Every row of its array and every candidate its confirmation can hold, each at every noise
    level: the additive optimum (or the vertex that replaces it), the vertex beside it with
    ``vertex = "both"``, and the interaction optimum when ``interactions`` are kept clear
    (docs/campaigns.md, "Interactions"). The paper's four gains on an L9 at three feedrates:
    (9 + 1) x 3 = 30.
    """
    confirmations = (2 if strategy.vertex == "both" else 1) + (1 if strategy.interactions else 0)
    return (strategy.array.runs + confirmations) * noise_levels


def budgeted_strategy(name: str, options: Mapping[str, Any], budget: int, spec: StudySpec,
                      windows: Mapping[tuple[str, str], Window], design: str, seed: int,
                      defaults: Mapping[str, Any] | None = None) -> Strategy:
    """The strategy ``name`` built for a study of ``budget`` experiments (baseline included).

    The peers get the budget after the baseline; a Taguchi strategy is built once as the
    options give it, so that its array (chosen for the study's factors and the ``array``,
    ``interactions`` and ``vertex`` options) prices a stage (:func:`taguchi_stage_runs`), and
    again with ``max_stages`` what the budget allows.
    """
    n = len(spec.noise_levels)
    context = StudyContext(windows, strategy_options(name, options, budget, baseline_runs=n),
                           spec.name, design, seed,  # type: ignore[arg-type]
                           dict(defaults or {}))
    strategy = build_strategy(name, context)
    if isinstance(strategy, TaguchiStrategy):
        section = strategy_options(name, options, budget,
                                   stage_runs=taguchi_stage_runs(strategy, n), baseline_runs=n)
        strategy = build_strategy(name, replace(context, options=section))
    return strategy


@cache
def _doe1_start(campaign: str, axis: str) -> tuple[Gains, dict[Any, float]]:
    """The Design of Experiment I result that opens Design of Experiment II for ``axis``'s group:
    the default Taguchi strategy at the paper's 123 experiments, repetition 0 (the same start
    for every method), with the finest step each gain ran with."""
    config = task_campaign(campaign)
    rep_axis = config.group_of(axis).representative
    spec, start, windows = _study(config, rep_axis)
    strategy = budgeted_strategy("taguchi", {}, 123, spec, windows, "per-axis", 0)
    outcome = _tune(campaign, spec, start, strategy, 123, "rep0/")
    return outcome.result.gains, {g: v for (_, g), v in outcome.finest_steps.items()}


def _doe2(config: CampaignConfig, campaign: str, design: str
          ) -> tuple[StudySpec, Gains, dict[Any, Window], dict[str, Any]]:
    """Spec, start, first windows and peer box of a Design of Experiment II study (Section 5,
    windows as a campaign opens them: :func:`taguchi_tune.campaign.procedure.doe2_start`)."""
    name, levels = next(iter(config.doe2.noise.items()))
    axes = tuple(config.axis_names)
    spec = StudySpec(f"DOE-II {design}", f"doe2/{design}", axes, config.factor_list, name,
                     tuple(float(v) for v in levels), "machine", config.quality.sn)
    results = {}
    for group in config.all_groups.values():
        gains, steps = _doe1_start(campaign, group.representative)
        results[group.name] = (gains[group.representative], steps)
    start, windows = doe2_start(config, results)
    factors = {f.name: f for f in config.factor_list}
    box: dict[str, list[float]] = {}
    for (a, g), w in windows.items():
        f, value = factors[g], start[a][g]
        span = w.levels[-1] - w.levels[0]
        # Peers fine-tune in a box of two window spans around the start.
        box[f"{a}.{g}"] = [max(f.lower, value - span), min(f.upper, value + span)]
    return spec, start, windows, box


def _tune(campaign: str, spec: StudySpec, start_gains: Gains, strategy: Strategy, budget: int,
          prefix: str, traces: bool = False,
          identification: tuple[StepMove | ChirpMove, ...] = ()) -> StudyOutcome:
    """One study through the campaign's loop, on a store of its own, within ``budget``
    (``identification``: the moves run at the start after the baseline)."""
    study = Study(spec, start_gains, "baseline", f"{spec.key}/initial", strategy,
                  identification=identification)
    return _loop(campaign, traces, key_prefix=prefix, budget=budget).run_study(study)


def _choices(outcome: StudyOutcome, strategy: Strategy) -> list[tuple[int, Gains]]:
    """The strategy's choice after each batch and the experiments spent by then (the curve).

    The strategy is a function of its history, so its choice ``k`` batches in is its result on
    the first ``k`` batches.
    """
    history = outcome.history
    assert history is not None and outcome.baseline is not None
    runs = outcome.baseline.y[history.spec.axes[0]].size + history.identification_runs
    out = [(runs, outcome.start.gains)]
    for k, m in enumerate(history.batches, start=1):
        runs += next(iter(m.y.values())).size
        out.append((runs, strategy.result(history.upto(k)).gains))
    return out


def run_task(task: Task) -> TaskResult:
    """Tune ``task.plant`` with ``task.strategy`` once and re-evaluate its choice."""
    config = task_campaign(task.campaign)
    seed = int(config.seed) * 1009 + 7919 * task.rep + 1
    defaults: dict[str, Any] = {}
    options: Mapping[str, Any] = task.options
    if task.design == "axis":
        spec, start_gains, windows = _study(config, task.plant)
        layout = "per-axis"
    else:
        spec, start_gains, windows, box = _doe2(config, task.campaign, task.design)
        # Design of Experiment II's defaults: the Taguchi strategy's fine-tuning rule (the
        # paper campaign pins the paper's own moves for the demo; the study compares the
        # default, as in DOE I), the twin's (docs/twin.md §7).
        defaults = dict(doe2_defaults(task.strategy))
        if task.strategy != "taguchi":
            options = {**options, "options": {"bounds": box} | dict(options.get("options") or {})}
        layout = "joint" if task.design == "joint" else "per-axis"
    # A Taguchi stage costs what its own array and confirmation cost (taguchi_stage_runs).
    strategy = budgeted_strategy(task.strategy, options, task.budget, spec, windows, layout,
                                 seed, defaults)
    # The twin fits the servo-period traces, reads the backend's law from its table and
    # screens its candidates against the campaign's following-error limit.
    traces = task.strategy == "twin"
    if traces:
        spec = replace(spec, backend=_traced(config).model_dump(),
                       following_error_limit=config.safety.following_error_limit or 0.0)
    table = task.options.get("identification")
    moves = () if not table else tuple(IdentificationConfig.model_validate(table).moves)
    outcome = _tune(task.campaign, spec, start_gains, strategy, task.budget, f"rep{task.rep}/",
                    traces, moves)
    assert outcome.history is not None and outcome.baseline is not None
    measured = [outcome.baseline, *outcome.history.batches]
    tripped = sum(m.tripped for m in measured)
    failed = sum(m.failed for m in measured)
    runs = sum(next(iter(m.y.values())).size for m in measured) + \
        outcome.history.identification_runs
    reference = {a: [float(v) for m in measured for v in np.ravel(m.y[a])] for a in spec.axes}
    final = outcome.result
    evaluated: dict[str, tuple[float, int]] = {}

    def score(gains: Gains) -> tuple[float, int]:
        k = repr(sorted((a, sorted(g.items())) for a, g in gains.items()))
        if k not in evaluated:
            evaluated[k] = heldout_sn(spec, gains, task.heldout, task.campaign, reference)
        return evaluated[k]

    choices = _choices(outcome, strategy)
    curve = []
    for point in task.checkpoints:
        at = [g for n, g in choices if n <= point]
        curve.append((point, score(at[-1])[0]))
    sn, bad = score(final.gains)
    restless = heldout_not_at_rest(spec, final.gains, task.heldout, task.campaign)
    return TaskResult(task, final.gains, final.mean_sn(), sn, bad, runs, tripped, failed,
                      tuple(curve), outcome.stop_reason, restless)


def checkpoints(budget: int, every: int = CURVE_STEP,
                start: int = BASELINE_RUNS) -> tuple[int, ...]:
    """The curve's experiment counts: the baseline (``start`` experiments), then every
    ``every`` experiments, and the budget."""
    points = list(range(start, budget + 1, every))
    if points[-1] != budget:
        points.append(budget)
    return tuple(points)


