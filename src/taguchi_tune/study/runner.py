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
from taguchi_tune.campaign.config import CampaignConfig, campaign_from_dict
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
    """

    method: str
    strategy: str
    options: Mapping[str, Any]
    plant: str
    budget: int
    rep: int
    heldout: int = 5
    checkpoints: tuple[int, ...] = ()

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
        if isinstance(value, int | float):
            return max(float(value), 1.0)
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


def strategy_options(strategy: str, options: Mapping[str, Any], budget: int) -> dict[str, Any]:
    """The study section for a strategy at ``budget`` experiments (baseline included).

    Taguchi stages cost :data:`TAGUCHI_STAGE_RUNS` each, so ``max_stages`` is what the budget
    allows; the peers get the budget after the baseline.
    """
    out = {k: v for k, v in options.items() if k != "options"}
    own = dict(options.get("options") or {})
    room = budget - BASELINE_RUNS
    if strategy == "taguchi":
        out["max_stages"] = max(1, room // TAGUCHI_STAGE_RUNS)
    else:
        own["budget"] = room
    out["options"] = own
    return out


def run_task(task: Task) -> TaskResult:
    """Tune ``task.plant`` with ``task.strategy`` once and re-evaluate its choice."""
    config = paper_campaign()
    spec, start_gains, windows = _study(config, task.plant)
    options = strategy_options(task.strategy, task.options, task.budget)
    seed = int(config.seed) * 1009 + 7919 * task.rep + 1
    strategy = build_strategy(task.strategy, StudyContext(windows, options, spec.name,
                                                          "per-axis", seed))
    prefix = f"rep{task.rep}/"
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
        if runs + cost > task.budget:
            stop = "study budget reached"
            break
        measured = _measure(spec, step, prefix)
        history = history.then(measured)
        runs += cost
        tripped += measured.tripped
        failed += measured.failed
        choices.append((runs, strategy.result(history).gains))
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


