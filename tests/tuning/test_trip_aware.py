"""The trip-aware and refinement parts of the window rule (docs/campaigns.md, step 6), on the
rule alone (``next_windows``) and through the Taguchi strategy's replay on a toy plant that
trips above a known gain. Expected windows are worked out here by hand."""

from __future__ import annotations

import math

import numpy as np
from strategy_study import PlantBackend

from taguchi_tune.campaign.loop import StudyLoop
from taguchi_tune.campaign.memory_store import InMemoryStore
from taguchi_tune.campaign.procedure import Study
from taguchi_tune.control.factors import Factor
from taguchi_tune.tuning.base import StudySpec
from taguchi_tune.tuning.taguchi import TaguchiStrategy
from taguchi_tune.tuning.windows import (
    Safety,
    StageRule,
    Window,
    WindowDecision,
    next_windows,
    recentre,
)

KP = Window("KP", (80, 110, 140), lower=1, upper=2000)
RISING = {"KP": [30.0, 31.0, 32.0]}


def shifted_up(window: Window) -> WindowDecision:
    return WindowDecision(window.name, "shift-up", 3, window.levels[-1], window, window, "")


def test_acceleration_is_bounded_by_the_highest_clean_value():
    # Same edge again after a gaining stage: x3 would give 140/230/320; 1.75 x 140 = 245 caps
    # the top, so the step is (245 - 140) / 2 = 52.5 -> 140/192/245 on the integer grid.
    (d,) = next_windows([KP], RISING, StageRule(), previous=[shifted_up(KP)], gained=True,
                        safety=[Safety(clean_top=140.0)])
    assert d.new.levels == (140, 192, 245)
    assert "bounded by 1.75 x 140" in d.reason
    # Without the bound (max_rise = 0) the paper-strength acceleration is unchanged.
    (free,) = next_windows([KP], RISING, StageRule(max_rise=0), previous=[shifted_up(KP)],
                           gained=True, safety=[Safety(clean_top=140.0)])
    assert free.new.levels == (140, 230, 320)


def test_the_bound_never_cuts_below_a_plain_shift():
    # The clean top is already the window top: the step is kept, never shrunk.
    (d,) = next_windows([KP], RISING, StageRule(max_rise=1.1), previous=[shifted_up(KP)],
                        gained=True, safety=[Safety(clean_top=140.0)])
    assert d.new.levels == (140, 170, 200)


def test_a_precursor_stops_acceleration():
    (d,) = next_windows([KP], RISING, StageRule(), previous=[shifted_up(KP)], gained=True,
                        safety=[Safety(clean_top=140.0, precursor="at feedrate 6800 ...")])
    assert d.new.levels == (140, 170, 200) and "not enlarged: at feedrate 6800" in d.reason


def test_a_trip_ceiling_keeps_the_window_strictly_below_it():
    # A plain shift would give 140/170/200; 180 tripped before: the window stays below 180.
    (d,) = next_windows([KP], RISING, StageRule(), previous=[None], gained=True,
                        safety=[Safety(clean_top=140.0, ceiling=180.0)])
    assert d.new.levels[-1] <= 179 and d.new.upper == 179
    assert d.new.levels == (140, 160, 179)
    assert "where the drive tripped" in d.reason
    # Off: the ceiling is ignored.
    (off,) = next_windows([KP], RISING, StageRule(trip_ceiling=False), previous=[None],
                          gained=True, safety=[Safety(clean_top=140.0, ceiling=180.0)])
    assert off.new.levels == (140, 170, 200)


def test_the_paper_rule_ignores_what_it_does_not_know():
    # Table 3's first move (no history) is the same with or without safety information.
    kf = Window("KF", (100, 200, 300), lower=0, upper=4000)
    (d,) = next_windows([kf], {"KF": [23.4, 23.9, 24.5]}, StageRule(),
                        safety=[Safety(clean_top=300.0)])
    assert d.new.levels == (300, 600, 900)


def test_weak_windows_follow_once_a_strong_factor_narrows():
    kp = Window("KP", (140, 190, 240), lower=1)
    ki = Window("KI", (1, 3, 5), lower=0)
    response = {"KP": [32.0, 34.0, 31.0], "KI": [33.2, 33.0, 32.9]}
    kp_d, ki_d = next_windows([kp, ki], response, StageRule())
    assert kp_d.action == "narrow"
    # KI is weak (0.3 dB), preferred at 1: narrowed around it by 3, slid onto the bound 0.
    assert ki_d.action == "narrow" and ki_d.new.levels == (0, 1, 2)
    _, kept = next_windows([kp, ki], response, StageRule(weak_follow=False))
    assert kept.action == "keep" and kept.new.levels == (1, 3, 5)


def test_recentre_moves_a_narrowed_window_onto_the_adopted_value():
    kf = Window("KF", (900, 1238, 1575), lower=0, upper=4000)
    (d,) = next_windows([kf], {"KF": [33.5, 34.3, 33.9]}, StageRule())
    assert d.action == "narrow" and d.new.levels[1] == 1238
    moved = recentre(d, 1575.0)
    assert moved.new.levels == (1463, 1575, 1687)
    # A value outside the old window, or a decision that is not a narrowing: unchanged.
    assert recentre(d, 2000.0) is d
    shift = next_windows([KP], RISING)[0]
    assert recentre(shift, 110.0) is shift


# ------------------------------------------------------------------- through the strategy
FACTORS = (Factor("KP", True, 1, 2000), Factor("KF", True, 0, 4000))
SPEC = StudySpec("S", "s", ("X",), FACTORS, "feedrate", (1000.0, 3000.0, 6000.0), "axis")
START = {"X": {"KP": 50.0, "KF": 100.0}}
FIRST = {("X", "KP"): Window.of(FACTORS[0], [20, 50, 80]),
         ("X", "KF"): Window.of(FACTORS[1], [100, 200, 300])}
TRIP_KP = 400.0


def plant(g, feed):
    """Best near KP 330 and KF 1500; trips at the highest feedrate from KP 400."""
    if g["KP"] >= TRIP_KP and feed >= 6000:
        return math.nan
    return 0.01 * (1 + feed / 6000) + ((g["KP"] - 330) / 400) ** 2 + ((g["KF"] - 1500) / 4000) ** 2


def run(strategy, limit=40):
    """The strategy to its stop through the campaign's study loop, the plant as backend."""
    loop = StudyLoop(InMemoryStore("trip-aware"), PlantBackend(plant, limit + 1))
    history = loop.run_study(Study(SPEC, START, "S start", f"{SPEC.key}/initial",
                                   strategy)).history
    assert history is not None
    return history


def trips(history):
    return sum(m.tripped for m in history.batches)


def test_the_default_rule_never_trips_where_unbounded_acceleration_does():
    unbounded = StageRule(max_rise=0, precursor=False, trip_ceiling=False)
    wild = run(TaguchiStrategy(FIRST, max_stages=4, rule=unbounded))
    safe = run(TaguchiStrategy(FIRST, max_stages=4))
    assert trips(wild) > 0
    assert trips(safe) == 0
    # Every KP level the default rule ran stays within 1.75 x the highest clean KP before it.
    clean = START["X"]["KP"]
    for m in safe.batches:
        top = max(c.gains["X"]["KP"] for c in m.batch.candidates)
        assert top <= max(1.75 * clean, clean + 3 * 30)
        clean = max(clean, top)


def test_a_stage_whose_top_level_tripped_sets_a_ceiling_that_is_never_reached_again():
    unbounded = StageRule(max_rise=0, precursor=False)
    s = TaguchiStrategy(FIRST, max_stages=6, min_gain_db=0.0, rule=unbounded)
    history = run(s)
    first_trip = next(i for i, m in enumerate(history.batches) if m.tripped)
    tripped_kp = min(c.gains["X"]["KP"] for c, row in zip(
        history.batches[first_trip].batch.candidates,
        np.isnan(history.batches[first_trip].y["X"]).any(axis=1), strict=True) if row)
    for m in history.batches[first_trip + 1:]:
        assert all(c.gains["X"]["KP"] < tripped_kp for c in m.batch.candidates)
    # Pure: replaying any prefix gives the same ceilings and windows.
    again = TaguchiStrategy(FIRST, max_stages=6, min_gain_db=0.0, rule=unbounded)
    assert [d.to_dict() for d in again.decisions(history)] == \
        [d.to_dict() for d in s.decisions(history)]


def test_a_weak_window_that_follows_still_respects_its_ceiling():
    kp = Window("KP", (140, 190, 240), lower=1)
    ki = Window("KI", (1, 3, 5), lower=0, upper=100)
    response = {"KP": [32.0, 34.0, 31.0], "KI": [32.9, 33.0, 33.2]}
    _, ki_d = next_windows([kp, ki], response, StageRule(),
                           safety=[None, Safety(clean_top=3.0, ceiling=5.0)])
    # Followed around its preferred 5 it would run 4/5/6; the ceiling keeps it below 5.
    assert ki_d.new.levels[-1] <= 4 and ki_d.new.upper == 4


def test_an_adopted_best_row_centres_the_narrowed_window_on_itself():
    # Each L9 row is one (Pgain, FF1) cell. Pgain's level means prefer its middle (40), FF1 its
    # top; the best row is Pgain 20 with FF1 1.0 (38 dB), which beats the confirmed additive
    # optimum (Pgain 40, FF1 1.0: 30 dB) and is adopted.
    from strategy_study import measure, start, windows

    cells = ((20.0, 20.0, 38.0), (30.0, 30.0, 30.0), (20.0, 20.0, 20.0))

    def y_of(g, feed):
        p = min(max(round((g["Pgain"] - 20) / 20), 0), 2)
        f = min(max(round(g["FF1"] * 2), 0), 2)
        return 10 ** (-cells[p][f] / 20)

    def next_pgain_window(**rule):
        s = TaguchiStrategy(windows(), vertex="off",
                            rule=StageRule(miss_margin_db=0.0, **rule))  # no miss-based rule
        h = start(y_of)
        h = h.then(measure(s.propose(h).next, y_of))
        h = h.then(measure(s.propose(h).next, y_of))
        (decision,) = s.decisions(h)
        assert decision.chosen == "best-run" and decision.adopted
        assert s.result(h).gains["X"]["Pgain"] == 20.0
        pgain = next(d for _, d in decision.window_decisions if d.name == "Pgain")
        return pgain, s.propose(h).next

    d, _ = next_pgain_window(recentre_best_run=False)
    assert d.action == "narrow" and d.new.levels[1] == 40.0  # around the level means' choice
    d, stage = next_pgain_window(recentre_best_run=True)
    assert d.new.levels[1] == 20.0 and "centred on the adopted 20 (the best row was adopted)" \
        in d.reason
    assert {c.gains["X"]["Pgain"] for c in stage.candidates} == set(d.new.levels)
