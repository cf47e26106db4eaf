"""The Taguchi strategy on its own, through the strategy protocol, without an engine or store.

A tiny runner measures each proposed batch on a known characteristic; the checks are the
strategy's contract (pure, inside the bounds and on the grid, a confirmation after every stage)
and its stage logic: which gains are confirmed, when the best row wins, when a stage is adopted
and when the study stops. Expected values are computed here from the array and the responses
with plain numpy, not with the code under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from strategy_study import FACTORS, FIRST, SPEC, START, measure, plant, run, start, strategy

from taguchi_tune.doe.arrays import get_array
from taguchi_tune.tuning.base import History


def test_first_stage_is_the_l9_on_the_first_windows():
    s = strategy()
    p = s.propose(start())
    assert p.decisions == () and p.next.role == "stage"
    l9 = get_array("L9").matrix
    assert len(p.next.candidates) == 9 and [c.label for c in p.next.candidates][:2] == ["r1", "r2"]
    for row, c in zip(l9, p.next.candidates, strict=True):
        for col, (slot, levels) in enumerate(FIRST.items()):
            assert c.gains["X"][slot[1]] == levels[row[col] - 1]


def test_the_confirmation_measures_the_additive_optimum():
    # The paper's confirmation (vertex refinement off; tests/tuning/test_taguchi_vertex.py
    # covers the refined candidate).
    s = strategy(vertex="off")
    h = start()
    stage = s.propose(h).next
    h = h.then(measure(stage))
    p = s.propose(h)
    assert p.next.role == "confirmation" and p.next.parent == 0
    (candidate,) = p.next.candidates
    # The additive optimum: for each factor the level whose rows have the highest mean S/N.
    y = measure(stage).y["X"]
    sn = -10 * np.log10(np.mean(y ** 2, axis=1))
    l9 = get_array("L9").matrix
    for col, (slot, levels) in enumerate(FIRST.items()):
        means = [sn[l9[:, col] == lv].mean() for lv in (1, 2, 3)]
        assert candidate.gains["X"][slot[1]] == levels[int(np.argmax(means))]


def test_the_strategy_is_pure_and_stays_on_the_grid():
    s = strategy(max_stages=3, min_gain_db=0.0)
    history, stop, _ = run(s)
    for i in range(len(history.batches) + 1):
        part = History(SPEC, history.start, history.batches[:i])
        assert s.propose(part) == strategy(max_stages=3, min_gain_db=0.0).propose(part)
    for measured in history.batches:
        for c in measured.batch.candidates:
            for f in FACTORS:
                v = c.gains["X"][f.name]
                assert f.lower <= v <= f.upper and f.round(v) == v, (f.name, v)
    assert "max_stages 3" in stop.reason


def test_adopt_choose_and_stop_on_a_bowl():
    s = strategy(max_stages=4, min_gain_db=0.5)
    history, stop, decisions = run(s)
    records = [d.record for d in decisions]
    assert [r.stage for r in records] == list(range(1, len(records) + 1))
    first = records[0]
    assert first.adopted and first.gain_db > 0
    assert first.sn_before == pytest.approx(history.start.sn["X"])
    # Each decision concludes its stage batch (the one before the confirmation).
    assert [d.batch for d in decisions] == [2 * i for i in range(len(decisions))]
    # The result is a measured gain set: the confirmation or the best row of some stage.
    result = s.result(history)
    measured = [c.gains for m in history.batches for c in m.batch.candidates]
    assert result.gains in measured and result.sn["X"] > history.start.sn["X"] + 3
    assert result.sn["X"] == pytest.approx(max(r.sn_after for r in records if r.adopted))
    assert records[-1].stop == stop.reason


def test_the_best_row_wins_when_the_additive_optimum_measures_worse():
    # Better with more Pgain and FF1 and with less Igain: the additive optimum is the corner
    # (Pgain 60, FF1 1.0, Igain 0), a level combination the L9 never runs (rows with Pgain and
    # FF1 at level 3 have Igain at level 2), and there a three-factor interaction is bad.
    def y_of(g, feed):
        if (g["Pgain"], g["FF1"], g["Igain"]) == (60, 1.0, 0):
            return 0.5
        return 0.02 + (60 - g["Pgain"]) / 1000 + (1.0 - g["FF1"]) / 50 + g["Igain"] / 1000

    s = strategy(max_stages=1)
    history, _, decisions = run(s, y_of)
    (d,) = decisions
    confirmation = history.batches[1].batch.candidates[0].gains["X"]
    assert (confirmation["Pgain"], confirmation["FF1"], confirmation["Igain"]) == (60, 1.0, 0)
    assert d.record.chosen == "best-run" and d.record.chosen_label.startswith("best run")
    row_y = history.batches[0].y["X"]
    best = int(np.argmin(np.mean(row_y ** 2, axis=1)))  # the highest smaller-the-better S/N
    assert d.record.best_run == best + 1
    assert s.result(history).gains == history.batches[0].batch.candidates[best].gains


def test_a_stage_that_loses_is_not_adopted():
    # The start is already far better than anything in the first windows.
    def y_of(g, feed):
        return 1e-4 if g == START["X"] else plant(g, feed) + 0.2

    s = strategy(max_stages=3, min_gain_db=0.5)
    history, stop, decisions = run(s, y_of)
    (d,) = decisions
    assert d.record.adopted is False and d.record.gain_db < 0
    assert s.result(history) == history.start
    assert "less than min_gain_db" in stop.reason


def test_a_tripped_row_is_penalised_not_invented():
    def y_of(g, feed):
        return math.nan if g["Pgain"] == 60 and feed == 4000 else plant(g, feed)

    s = strategy(max_stages=1)
    history, _, decisions = run(s, y_of)
    record = decisions[0].record
    assert record.penalised == 3  # three rows ran Pgain 60 at the highest feedrate
    assert record.best_run_sn["X"] > 0
