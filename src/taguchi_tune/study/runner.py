"""One task of a comparison study: a strategy tunes one plant once, then held-out re-evaluation.

A task is what one Dask worker runs (docs/results.md, "Strategies compared"). It drives a
registered strategy (:mod:`taguchi_tune.tuning`) through the same protocol the campaign engine
uses — baseline, then ``propose -> measure`` until the strategy stops — on the built-in
simulator backend (:class:`taguchi_tune.backends.simulator.SimulatorBackend`, the campaign's
unit seed, so every repetition tunes the same plant), without a store: the study only needs the
measurements. Experiment keys carry the repetition (``rep3/doe1/M5/s2/r7/n1``), so each
repetition sees other measurement noise; the re-evaluation keys (``heldout/k/n1``) are never
used while tuning and are the same for every method (common random numbers).

A task is a pure function of its :class:`Task`: same task, same result, on any worker.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from functools import cache
from importlib import resources
from typing import Any

import numpy as np

from taguchi_tune.backends.base import ExperimentOutcome, ExperimentRequest
from taguchi_tune.campaign.config import (
    DOE2_TAGUCHI_OPTIONS,
    CampaignConfig,
    campaign_from_dict,
)
from taguchi_tune.tuning.base import Batch, Candidate, Gains, History, Measured, Stop, StudySpec
from taguchi_tune.tuning.registry import StudyContext, build_strategy
from taguchi_tune.tuning.windows import Window

__all__ = ["Task", "TaskResult", "run_task", "paper_campaign", "heldout_sn", "BASELINE_RUNS"]

#: Experiments of a study's baseline (the starting gains at the three feedrates, Section 4).
BASELINE_RUNS = 3

#: Experiments per Taguchi stage: 9 rows x 3 feedrates + the confirmation x 3 (Table 3).
TAGUCHI_STAGE_RUNS = 30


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

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return asdict(self) | {"options": dict(self.options)}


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

    def to_dict(self) -> dict[str, Any]:
        """JSON form."""
        return {"task": self.task.to_dict(), "gains": self.gains, "tuning_sn": self.tuning_sn,
                "heldout_sn": self.heldout_sn, "heldout_tripped": self.heldout_tripped,
                "experiments": self.experiments, "tripped": self.tripped,
                "failed": self.failed, "curve": [list(p) for p in self.curve],
                "stop": self.stop}


@cache
def paper_campaign() -> CampaignConfig:
    """The packaged paper campaign (``campaign/data/eclipse_paper.toml``)."""
    import tomllib

    text = (resources.files("taguchi_tune.campaign") / "data" / "eclipse_paper.toml").read_text()
    return campaign_from_dict(tomllib.loads(text))


@cache
def _backend(seed: int) -> Any:
    from taguchi_tune.backends.simulator import SimulatorBackend

    return SimulatorBackend(seed=seed, unit_variation=True)


def _y(outcome: ExperimentOutcome, axis: str, partial: bool = False) -> float:
    if outcome.status == "done":
        if outcome.y_axes:
            return float(outcome.y_axes[axis])
        return math.nan if outcome.y is None else float(outcome.y)
    if partial:
        value = outcome.metrics.get("y_partial")
        return max(float(value), 1.0) if isinstance(value, int | float) else 1.0
    return math.nan


def _measure(spec: StudySpec, batch: Batch, prefix: str) -> Measured:
    backend = _backend(paper_campaign().seed)
    requests = []
    for c in batch.candidates:
        for j, level in enumerate(spec.noise_levels):
            key = f"{batch.key}/{c.label}/n{j + 1}" if c.label else f"{batch.key}/n{j + 1}"
            requests.append(ExperimentRequest(key=f"{prefix}{key}", axes=spec.axes, gains=c.gains,
                                              noise={spec.noise_name: float(level)},
                                              mode=spec.mode))
    outcomes = backend.run_batch(requests)
    n = len(spec.noise_levels)
    y = {a: np.array([_y(o, a) for o in outcomes], dtype=float).reshape(-1, n)
         for a in spec.axes}
    return Measured(batch, y, tripped=sum(o.status == "tripped" for o in outcomes),
                    failed=sum(o.status == "failed" for o in outcomes))


def heldout_sn(spec: StudySpec, gains: Gains, seeds: int) -> tuple[float, int]:
    """Mean-over-axes S/N of ``gains`` over ``seeds`` held-out repeats of every noise level.

    A tripped run counts with its partial index (at least 1.0, an error as large as the move):
    the re-evaluation never drops a bad run.
    """
    backend = _backend(paper_campaign().seed)
    requests = [ExperimentRequest(key=f"heldout/{k}/n{j + 1}", axes=spec.axes, gains=gains,
                                  noise={spec.noise_name: float(level)}, mode=spec.mode)
                for k in range(seeds) for j, level in enumerate(spec.noise_levels)]
    outcomes = backend.run_batch(requests)
    sn = [spec.sn_of([_y(o, a, partial=True) for o in outcomes]) for a in spec.axes]
    return float(np.mean(sn)), sum(o.status != "done" for o in outcomes)


def _study(config: CampaignConfig, plant: str) -> tuple[StudySpec, Gains, dict[Any, Window]]:
    group = config.group_of(plant)
    name, levels = next(iter(config.doe1.noise.items()))
    spec = StudySpec(f"DOE-I {plant}", f"doe1/{plant}", (plant,), config.factor_list, name,
                     tuple(float(v) for v in levels), "axis", config.quality.sn)
    windows = {(plant, f.name): Window.of(f, group.windows[f.name]) for f in config.factor_list}
    return spec, {plant: dict(group.initial)}, windows


def strategy_options(strategy: str, options: Mapping[str, Any], budget: int,
                     stage_runs: int = TAGUCHI_STAGE_RUNS) -> dict[str, Any]:
    """The study section for a strategy at ``budget`` experiments (baseline included).

    Taguchi stages cost ``stage_runs`` each (:data:`TAGUCHI_STAGE_RUNS` on an L9), so
    ``max_stages`` is what the budget allows; the peers get the budget after the baseline.
    """
    out = {k: v for k, v in options.items() if k != "options"}
    own = dict(options.get("options") or {})
    room = budget - BASELINE_RUNS
    if strategy == "taguchi":
        out["max_stages"] = max(1, room // stage_runs)
    else:
        own["budget"] = room
    out["options"] = own
    return out


@cache
def _doe1_start(axis: str) -> tuple[Gains, dict[Any, float]]:
    """The Design of Experiment I result that opens Design of Experiment II for ``axis``'s group:
    the default Taguchi strategy at the paper's 123 experiments, repetition 0 (the same start
    for every method), with the finest step each gain ran with."""
    config = paper_campaign()
    rep_axis = config.group_of(axis).representative
    spec, start, windows = _study(config, rep_axis)
    strategy = build_strategy("taguchi", StudyContext(
        windows, strategy_options("taguchi", {}, 123), spec.name, "per-axis", 0))
    from taguchi_tune.tuning.taguchi import TaguchiStrategy

    assert isinstance(strategy, TaguchiStrategy)
    history, *_ = _tune(spec, start, strategy, 123, "rep0/")
    steps = strategy.finest_steps(history)
    return strategy.result(history).gains, {g: v for (_, g), v in steps.items()}


def _doe2(config: CampaignConfig, design: str
          ) -> tuple[StudySpec, Gains, dict[Any, Window], dict[str, Any]]:
    """Spec, start, first windows and peer box of a Design of Experiment II study (Section 5,
    windows as :func:`taguchi_tune.campaign.procedure.doe2_studies` opens them)."""
    from taguchi_tune.tuning.windows import window_around

    name, levels = next(iter(config.doe2.noise.items()))
    axes = tuple(config.axis_names)
    spec = StudySpec(f"DOE-II {design}", f"doe2/{design}", axes, config.factor_list, name,
                     tuple(float(v) for v in levels), "machine", config.quality.sn)
    start: Gains = {}
    windows: dict[Any, Window] = {}
    box: dict[str, list[float]] = {}
    factors = {f.name: f for f in config.factor_list}
    for a in axes:
        group = config.group_of(a)
        gains, steps = _doe1_start(a)
        start[a] = dict(gains[group.representative])
        for g, value in start[a].items():
            f, lv = factors[g], group.windows[g]
            step = steps.get(g, (lv[-1] - lv[0]) / (len(lv) - 1))
            w = window_around(value, config.doe2.step_factor * step, integer=f.integer,
                              lower=f.lower, upper=f.upper, name=g, n=len(lv),
                              resolution=f.resolution)
            windows[(a, g)] = w
            span = w.levels[-1] - w.levels[0]
            # Peers fine-tune in a box of two window spans around the start.
            box[f"{a}.{g}"] = [max(f.lower, value - span), min(f.upper, value + span)]
    return spec, start, windows, box


def _tune(spec: StudySpec, start_gains: Gains, strategy: Any, budget: int, prefix: str
          ) -> tuple[History, int, int, int, list[tuple[int, Gains]], str]:
    base = _measure(spec, Batch("baseline", "baseline", f"{spec.key}/initial",
                                (Candidate(start_gains, ""),)), prefix)
    start = spec.measurement(start_gains, {a: base.y[a][0] for a in spec.axes})
    history = History(spec, start)
    runs, tripped, failed = BASELINE_RUNS, base.tripped, base.failed
    choices: list[tuple[int, Gains]] = [(runs, start_gains)]
    stop = ""
    while True:
        step = strategy.propose(history).next
        if isinstance(step, Stop):
            stop = step.reason
            break
        cost = len(step.candidates) * len(spec.noise_levels)
        if runs + cost > budget:
            stop = "study budget reached"
            break
        measured = _measure(spec, step, prefix)
        history = history.then(measured)
        runs += cost
        tripped += measured.tripped
        failed += measured.failed
        choices.append((runs, strategy.result(history).gains))
    return history, runs, tripped, failed, choices, stop


def run_task(task: Task) -> TaskResult:
    """Tune ``task.plant`` with ``task.strategy`` once and re-evaluate its choice."""
    config = paper_campaign()
    seed = int(config.seed) * 1009 + 7919 * task.rep + 1
    defaults: dict[str, Any] = {}
    if task.design == "axis":
        spec, start_gains, windows = _study(config, task.plant)
        options = strategy_options(task.strategy, task.options, task.budget)
        layout = "per-axis"
    else:
        spec, start_gains, windows, box = _doe2(config, task.design)
        rows = 81 if task.design == "joint" else 9
        options = strategy_options(task.strategy, task.options, task.budget,
                                   stage_runs=(rows + 1) * len(spec.noise_levels))
        if task.strategy == "taguchi":
            # Design of Experiment II's default fine-tuning rule (the paper campaign pins the
            # paper's own moves for the demo; the study compares the default, as in DOE I).
            defaults = DOE2_TAGUCHI_OPTIONS
        else:
            options["options"] = {"bounds": box} | dict(options["options"])
        layout = "joint" if task.design == "joint" else "per-axis"
    strategy = build_strategy(task.strategy, StudyContext(windows, options, spec.name,
                                                          layout, seed,  # type: ignore[arg-type]
                                                          defaults))
    prefix = f"rep{task.rep}/"
    history, runs, tripped, failed, choices, stop = _tune(spec, start_gains, strategy,
                                                          task.budget, prefix)
    final = strategy.result(history)
    evaluated: dict[str, tuple[float, int]] = {}

    def score(gains: Gains) -> tuple[float, int]:
        k = repr(sorted((a, sorted(g.items())) for a, g in gains.items()))
        if k not in evaluated:
            evaluated[k] = heldout_sn(spec, gains, task.heldout)
        return evaluated[k]

    curve = []
    for point in task.checkpoints:
        at = [g for n, g in choices if n <= point]
        curve.append((point, score(at[-1])[0]))
    sn, bad = score(final.gains)
    return TaskResult(task, final.gains, final.mean_sn(), sn, bad, runs, tripped, failed,
                      tuple(curve), stop)


def checkpoints(budget: int, every: int = TAGUCHI_STAGE_RUNS) -> tuple[int, ...]:
    """The curve's experiment counts: the baseline, then every ``every`` experiments."""
    points = list(range(BASELINE_RUNS, budget + 1, every))
    if points[-1] != budget:
        points.append(budget)
    return tuple(points)


