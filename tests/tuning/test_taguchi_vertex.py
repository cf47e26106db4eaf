"""The vertex refinement at confirmation (docs/campaigns.md, step 7) on an exactly additive
quadratic S/N, where the parabola through the level means has its vertex at the optimum."""

import numpy as np
import pytest

from taguchi_tune.control.factors import Factor
from taguchi_tune.tuning.base import History, Measured, Stop, StudySpec
from taguchi_tune.tuning.registry import StudyContext, build_strategy
from taguchi_tune.tuning.windows import Window

FACTORS = (Factor("KP", integer=True, lower=1, upper=2000),
           Factor("KF", integer=False, lower=0.0, upper=10.0, resolution=0.01))
SPEC = StudySpec("toy", "toy/X", ("X",), FACTORS, "feedrate", (1.0, 2.0, 3.0), "axis")
WINDOWS = {("X", "KP"): Window.of(FACTORS[0], [40, 70, 100]),
           ("X", "KF"): Window.of(FACTORS[1], [1.0, 2.0, 3.0])}


def eta(kp, kf):
    # S/N (dB) additive and quadratic in each gain: optimum KP 80, KF 2.4, 40 dB.
    return 40.0 - ((kp - 80) / 30) ** 2 - ((kf - 2.4) / 1.0) ** 2


def measure(batch):
    # The same y at every feedrate, so the smaller-the-better S/N is exactly eta.
    y = np.array([[10 ** (-eta(c.gains["X"]["KP"], c.gains["X"]["KF"]) / 20)] * 3
                  for c in batch.candidates])
    return Measured(batch, {"X": y})


def first_stage(vertex):
    strategy = build_strategy("taguchi", StudyContext(
        WINDOWS, {"max_stages": 1, "options": {"vertex": vertex}}, "toy"))
    start = {"X": {"KP": 70.0, "KF": 2.0}}
    history = History(SPEC, SPEC.measurement(start, {"X": [10 ** (-eta(70, 2) / 20)] * 3}))
    stage = strategy.propose(history).next
    history = history.then(measure(stage))
    confirmation = strategy.propose(history).next
    history = history.then(measure(confirmation))
    assert isinstance(strategy.propose(history).next, Stop)
    return strategy, history, confirmation


def test_replace_confirms_the_vertex_and_adopts_it():
    strategy, history, confirmation = first_stage("replace")
    (candidate,) = confirmation.candidates
    assert candidate.label == "vertex"
    assert candidate.gains["X"] == {"KP": 80.0, "KF": 2.4}
    decision = strategy.decisions(history)[0]
    assert decision.chosen == "vertex"
    assert strategy.result(history).sn["X"] == pytest.approx(40.0)


def test_both_confirms_additive_and_vertex_and_picks_the_better():
    strategy, history, confirmation = first_stage("both")
    labels = [c.label for c in confirmation.candidates]
    assert labels == ["additive", "vertex"]
    # The additive optimum takes the preferred levels: KP 70 (level 2), KF 2.0 (level 2).
    assert confirmation.candidates[0].gains["X"] == {"KP": 70.0, "KF": 2.0}
    assert strategy.decisions(history)[0].chosen == "vertex"


def test_off_is_the_papers_additive_optimum():
    strategy, history, confirmation = first_stage("off")
    (candidate,) = confirmation.candidates
    assert candidate.label == "" and candidate.gains["X"] == {"KP": 70.0, "KF": 2.0}
    assert strategy.decisions(history)[0].chosen in ("additive", "best-run")
