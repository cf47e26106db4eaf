"""A four-factor study for the strategies' own tests: factors, first windows, a smooth plant, and
a runner that drives a strategy through the campaign's own study loop
(:class:`taguchi_tune.campaign.loop.StudyLoop`: the same keys, bounds and grid check, reading of
the response and trip penalty as a campaign) on an in-memory store, with the plant as backend.

A plant is ``y_of(gains, feedrate) -> y``; NaN means the run tripped."""

from __future__ import annotations

import math

from taguchi_tune.backends.base import ExperimentBackend, ExperimentOutcome
from taguchi_tune.campaign.loop import StudyLoop
from taguchi_tune.campaign.memory_store import InMemoryStore
from taguchi_tune.campaign.procedure import Study
from taguchi_tune.control.factors import Factor
from taguchi_tune.tuning.base import Batch, History, Measured, Proposal, Stop, Strategy, StudySpec
from taguchi_tune.tuning.taguchi import TaguchiStrategy
from taguchi_tune.tuning.windows import Window

FACTORS = (Factor("Pgain", False, 1, 300, 0.5), Factor("FF1", False, 0, 1.5, 0.01),
           Factor("Igain", False, 0, 100, 1.0), Factor("FF2", False, 0, 0.05, 0.0005))
FIRST = {("X", "Pgain"): [20, 40, 60], ("X", "FF1"): [0.0, 0.5, 1.0],
         ("X", "Igain"): [0, 10, 20], ("X", "FF2"): [0.0, 0.002, 0.004]}
SPEC = StudySpec("S", "s", ("X",), FACTORS, "feedrate", (1000.0, 2000.0, 4000.0), "axis")
START = {"X": {"Pgain": 30.0, "FF1": 0.0, "Igain": 0.0, "FF2": 0.0}}


def plant(g, feed):
    """A smooth bowl: best near Pgain 45, FF1 0.8; Igain and FF2 matter a little."""
    return (0.01 * (1 + feed / 4000) + ((g["Pgain"] - 45) / 100) ** 2 + (g["FF1"] - 0.8) ** 2 / 4
            + 1e-5 * g["Igain"] + g["FF2"])


class PlantBackend(ExperimentBackend):
    """``y_of`` as an experiment backend: a NaN response is a trip; ``limit`` batches at most."""

    name = "plant"
    deterministic = True

    def __init__(self, y_of=plant, limit: int | None = None) -> None:
        self.y_of = y_of
        self.limit = limit
        self.batches = 0

    def iter_results(self, requests):
        self.batches += 1
        if self.limit is not None and self.batches > self.limit:
            raise AssertionError("the strategy never stopped")
        for i, r in enumerate(requests):
            y = self.y_of(r.gains["X"], r.noise["feedrate"])
            yield i, (ExperimentOutcome("done", y=y) if math.isfinite(y)
                      else ExperimentOutcome("tripped", message="X tripped"))


class _StartOnly(Strategy):
    """Measures the start and stops (the history a test then extends by hand)."""

    def propose(self, history: History) -> Proposal:
        return Proposal(Stop("start only"))

    def result(self, history: History):
        return history.start


def windows():
    return {slot: Window.of(next(f for f in FACTORS if f.name == slot[1]), levels)
            for slot, levels in FIRST.items()}


def strategy(**kw):
    return TaguchiStrategy(windows(), **kw)


def _loop(y_of, limit: int | None = None) -> StudyLoop:
    return StudyLoop(InMemoryStore("strategy study"), PlantBackend(y_of, limit))


def _study(s: Strategy) -> Study:
    return Study(SPEC, START, "S start", f"{SPEC.key}/initial", s)


def measure(batch: Batch, y_of=plant) -> Measured:
    """One batch measured by the loop (keys filled, trips as NaN)."""
    return _loop(y_of).measure(SPEC, batch)[1]


def start(y_of=plant) -> History:
    """The history of a study that has measured its start."""
    history = _loop(y_of).run_study(_study(_StartOnly())).history
    assert history is not None
    return history


def run(s: Strategy, y_of=plant, limit=40):
    """Run ``s`` to its stop through the loop: (history, stop, decisions)."""
    outcome = _loop(y_of, limit + 1).run_study(_study(s))
    assert outcome.history is not None
    return outcome.history, Stop(outcome.stop_reason), list(outcome.decisions)
