"""The strategy contract for every peer (docs/campaigns.md, "Strategies"): grid, bounds,
purity (replay gives the same asks), budget, best measured result, option validation."""

import math

import numpy as np
import pytest

from taguchi_tune.control.factors import Factor
from taguchi_tune.errors import InputError
from taguchi_tune.tuning.base import History, Measured, StudySpec
from taguchi_tune.tuning.registry import StudyContext, build_strategy
from taguchi_tune.tuning.windows import Window

FACTORS = (Factor("KP", integer=True, lower=1, upper=2000),
           Factor("KF", integer=False, lower=0.0, upper=10.0, resolution=0.01))
SPEC = StudySpec("toy", "toy/X", ("X",), FACTORS, "feedrate", (1.0, 2.0), "axis")
WINDOWS = {("X", "KP"): Window.of(FACTORS[0], [40, 70, 100]),
           ("X", "KF"): Window.of(FACTORS[1], [1.0, 2.0, 3.0])}
PEERS = [("random", {}), ("nelder-mead", {}), ("optuna", {"sampler": "tpe"}),
         ("optuna", {"sampler": "cmaes"}), ("optuna", {"sampler": "gp"}), ("gp", {})]


def response(kp, kf, f):
    # A smooth bowl with its optimum at KP 800, KF 6.5; trips above KP 1800 (NaN).
    if kp > 1800:
        return math.nan
    return 0.01 + ((kp - 800) / 1000) ** 2 + ((kf - 6.5) / 5) ** 2 + 0.001 * f


def measure(batch):
    y = np.array([[response(c.gains["X"]["KP"], c.gains["X"]["KF"], f) for f in (1.0, 2.0)]
                  for c in batch.candidates])
    return Measured(batch, {"X": y}, tripped=int(np.isnan(y).sum()))


def run(name, options, budget=60, seed=3):
    strategy = build_strategy(name, StudyContext(WINDOWS, {"options": options | {
        "budget": budget}}, "toy", seed=seed))
    start = {"X": {"KP": 70.0, "KF": 2.0}}
    history = History(SPEC, SPEC.measurement(start, {"X": [response(70, 2, f)
                                                           for f in (1.0, 2.0)]}))
    proposals = []
    while True:
        step = strategy.propose(history).next
        if not hasattr(step, "candidates"):
            break
        proposals.append(step)
        history = history.then(measure(step))
    return strategy, history, proposals


@pytest.mark.parametrize(("name", "options"), PEERS)
def test_candidates_on_grid_inside_bounds_within_budget(name, options):
    strategy, history, proposals = run(name, options)
    spent = sum(len(b.candidates) * 2 for b in proposals)
    assert 0 < spent <= 60
    for batch in proposals:
        for c in batch.candidates:
            kp, kf = c.gains["X"]["KP"], c.gains["X"]["KF"]
            assert float(kp).is_integer() and 1 <= kp <= 2000
            assert 0 <= kf <= 10 and round(kf / 0.01) * 0.01 == pytest.approx(kf, abs=1e-12)
            assert FACTORS[1].round(kf) == kf


@pytest.mark.parametrize(("name", "options"), PEERS)
def test_replay_from_history_asks_the_same(name, options):
    # A fresh strategy given each prefix of the history (a resumed campaign) asks exactly what
    # the strategy that ran it asked.
    _, history, proposals = run(name, options)
    for i in range(0, len(proposals), max(1, len(proposals) // 4)):
        fresh = build_strategy(name, StudyContext(WINDOWS, {"options": options | {
            "budget": 60}}, "toy", seed=3))
        prefix = History(history.spec, history.start, history.batches[:i])
        assert fresh.propose(prefix).next == proposals[i]


@pytest.mark.parametrize(("name", "options"), PEERS)
def test_result_is_the_best_fully_measured_candidate(name, options):
    strategy, history, _ = run(name, options)
    result = strategy.result(history)
    measured = [(c.gains, m.y["X"][i]) for m in history.batches
                for i, c in enumerate(m.batch.candidates) if np.isfinite(m.y["X"][i]).all()]
    best = max(-10 * np.log10(np.mean(np.square(y))) for _, y in measured)
    assert result.sn["X"] == pytest.approx(max(best, history.start.sn["X"]))
    assert any(g == result.gains for g, _ in measured) or result.gains == history.start.gains


def test_nelder_mead_improves_on_a_bowl():
    strategy, history, _ = run("nelder-mead", {}, budget=200)
    assert strategy.result(history).sn["X"] > history.start.sn["X"] + 3.0


def test_unknown_options_and_samplers_are_refused():
    with pytest.raises(InputError, match="unknown option"):
        build_strategy("random", StudyContext(WINDOWS, {"options": {"batchsize": 3}}))
    with pytest.raises(InputError, match="'tpe', 'cmaes' or 'gp' \\(got 'anneal'\\)") as exc:
        build_strategy("optuna", StudyContext(WINDOWS, {"options": {"sampler": "anneal"}}))
    assert exc.value.about == ("options", "sampler")
    with pytest.raises(InputError, match="greater than or equal to 1") as exc:
        build_strategy("gp", StudyContext(WINDOWS, {"options": {"budget": 0}}))
    assert exc.value.about == ("options", "budget")
