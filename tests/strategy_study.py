"""A four-factor study for the Taguchi strategy's own tests: factors, first windows, a smooth
plant, and a tiny runner that measures each proposed batch without an engine or store."""

from __future__ import annotations

import numpy as np

from taguchi_tune.control.factors import Factor
from taguchi_tune.tuning.base import Batch, History, Measured, Stop, StudySpec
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


def windows():
    return {slot: Window.of(next(f for f in FACTORS if f.name == slot[1]), levels)
            for slot, levels in FIRST.items()}


def strategy(**kw):
    return TaguchiStrategy(windows(), **kw)


def measure(batch: Batch, y_of=plant) -> Measured:
    y = np.array([[y_of(c.gains["X"], f) for f in SPEC.noise_levels] for c in batch.candidates])
    return Measured(batch, {"X": y})


def start(y_of=plant):
    return History(SPEC, SPEC.measurement(START, {"X": [y_of(START["X"], f)
                                                        for f in SPEC.noise_levels]}))


def run(s: TaguchiStrategy, y_of=plant, limit=40):
    history = start(y_of)
    decisions = []
    for _ in range(limit):
        p = s.propose(history)
        decisions += p.decisions
        if isinstance(p.next, Stop):
            return history, p.next, decisions
        history = history.then(measure(p.next, y_of))
    raise AssertionError("the strategy never stopped")
