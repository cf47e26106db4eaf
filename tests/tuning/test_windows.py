"""The stage rule against the paper's Table 3 and Table 4 (Lee & Kim 2000, Section 4)."""

import pytest

from taguchi_tune.errors import InputError
from taguchi_tune.tuning.windows import StageRule, Window, next_windows

# The paper's Table 3: L9 level codes (KP, KI, KL, KF) and the printed S/N column (dB).
L9 = [(1, 1, 1, 1), (1, 2, 2, 2), (1, 3, 3, 3), (2, 1, 2, 3), (2, 2, 3, 1),
      (2, 3, 1, 2), (3, 1, 3, 2), (3, 2, 1, 3), (3, 3, 2, 1)]
SN = [23.69, 24.55, 25.35, 28.94, 26.48, 28.26, 29.87, 30.79, 28.55]


def level_means(column):
    return [sum(s for s, row in zip(SN, L9, strict=True) if row[column] == level) / 3
            for level in (1, 2, 3)]


STAGE1 = [Window("KP", (40, 70, 100), lower=1), Window("KI", (1, 3, 5), lower=0),
          Window("KL", (500, 1000, 1500), lower=0), Window("KF", (100, 200, 300), lower=0)]


def test_table3_moves_kp_and_kf_upward_as_table4_stage2():
    response = {name: level_means(j) for j, name in enumerate(["KP", "KI", "KL", "KF"])}
    assert response["KP"] == pytest.approx([24.53, 27.89, 29.74], abs=0.01)
    decisions = {d.name: d for d in next_windows(STAGE1, response)}
    # Table 4, stage 2: KP 100/130/160, KI 1/3/5, KL 500/1000/1500, KF 300/600/900.
    assert decisions["KP"].new.levels == (100, 130, 160)
    assert decisions["KF"].new.levels == (300, 600, 900)
    assert decisions["KI"].action == "keep" and decisions["KI"].new.levels == (1, 3, 5)
    assert decisions["KL"].action == "keep" and decisions["KL"].new.levels == (500, 1000, 1500)
    assert decisions["KP"].action == decisions["KF"].action == "shift-up"


def test_interior_optimum_narrows_as_table4_stage4():
    # Stage 3 of Table 4: KP 160/190/220 and KF 900/1200/1500 peak at their second level.
    windows = [Window("KP", (160, 190, 220)), Window("KF", (900, 1200, 1500))]
    response = {"KP": [30.0, 33.0, 31.0], "KF": [29.0, 32.5, 31.5]}
    decisions = {d.name: d for d in next_windows(windows, response)}
    assert decisions["KP"].new.levels == (180, 190, 200)
    assert decisions["KF"].new.levels == (1100, 1200, 1300)
    assert decisions["KP"].action == "narrow"


def test_bound_stops_a_shift_and_narrows_toward_it():
    window = Window("KI", (1, 3, 5), lower=1)
    decision = next_windows([window], {"KI": [33.0, 31.0, 30.0]})[0]
    assert decision.action == "narrow"
    assert decision.new.levels[0] >= 1 and decision.new.levels == (1, 2, 3)


def test_shift_down_when_the_low_edge_wins():
    window = Window("KP", (100, 130, 160), lower=1)
    decision = next_windows([window], {"KP": [31.0, 29.0, 26.0]})[0]
    assert decision.action == "shift-down"
    assert decision.new.levels == (40, 70, 100)


def test_integer_levels_stay_distinct_when_narrowed_below_one():
    window = Window("KI", (1, 2, 3), lower=0)
    decision = next_windows([window], {"KI": [30.0, 33.0, 31.0]})[0]
    levels = decision.new.levels
    assert len(set(levels)) == 3 and all(float(v).is_integer() for v in levels)


def test_custom_rule_can_forbid_growth():
    rule = StageRule(step_growth=1.0)
    response = {name: level_means(j) for j, name in enumerate(["KP", "KI", "KL", "KF"])}
    kf = {d.name: d for d in next_windows(STAGE1, response, rule)}["KF"]
    assert kf.new.levels == (300, 400, 500)


def test_bad_windows_are_input_errors():
    with pytest.raises(InputError, match="ascending"):
        Window("KP", (70, 40, 100))
    with pytest.raises(InputError, match="bounds"):
        Window("KP", (40, 70, 100), lower=50)


# ---------------------------------------------------------------- the rule's memory (issue 11)
def _shift_up(old, new):
    return next_windows([old], {old.name: [20.0, 25.0, 30.0]})[0].__class__(
        old.name, "shift-up", 3, old.levels[-1], old, new, "")


def test_same_edge_after_a_gaining_stage_grows_the_step_geometrically():
    # Stage 2 of KP: 100/130/160 after the shift 40/70/100 -> 100/130/160; level 3 wins again.
    old, now = Window("KP", (40, 70, 100), lower=1), Window("KP", (100, 130, 160), lower=1)
    prev = _shift_up(old, now)
    d = next_windows([now], {"KP": [30.0, 32.0, 34.0]}, previous=[prev], gained=True)[0]
    assert d.action == "shift-up" and d.new.levels == (160, 250, 340)  # step 30 x 3


def test_same_edge_without_a_gain_keeps_the_paper_rule():
    old, now = Window("KP", (40, 70, 100), lower=1), Window("KP", (100, 130, 160), lower=1)
    prev = _shift_up(old, now)
    d = next_windows([now], {"KP": [30.0, 32.0, 34.0]}, previous=[prev], gained=False)[0]
    assert d.new.levels == (160, 190, 220)  # +2 dB over the last step: step kept


def test_reversed_edge_narrows_between_the_last_two_windows():
    old, now = Window("KP", (100, 190, 280), lower=1), Window("KP", (280, 370, 460), lower=1)
    prev = _shift_up(old, now)
    d = next_windows([now], {"KP": [34.0, 32.0, 30.0]}, previous=[prev], gained=True)[0]
    assert d.action == "narrow" and d.new.levels == (250, 280, 310)  # step 90 / 3 around 280


def test_no_enlargement_right_after_a_narrowing():
    old, now = Window("KF", (900, 1200, 1500)), Window("KF", (1100, 1200, 1300))
    prev = next_windows([old], {"KF": [29.0, 32.5, 31.5]})[0]
    assert prev.action == "narrow" and prev.new == now
    # Flat at the edge (+0.2 dB): the paper's rule alone would triple the step.
    d = next_windows([now], {"KF": [32.0, 32.3, 32.5]}, previous=[prev], gained=True)[0]
    assert d.action == "shift-up" and d.new.levels == (1300, 1400, 1500)


def test_parabola_vertex_inside_the_window_on_the_grid():
    from taguchi_tune.tuning.windows import parabola_vertex

    # Means 30, 33, 31 at 160/190/220: vertex 190 + 30 * (30 - 31) / (2 (30 - 66 + 31)) = 193.
    assert parabola_vertex(Window("KP", (160, 190, 220)), [30.0, 33.0, 31.0]) == 193.0
    assert parabola_vertex(Window("KP", (160, 190, 220)), [30.0, 31.0, 32.0]) is None  # line
    assert parabola_vertex(Window("KP", (160, 190, 220)), [33.0, 30.0, 31.0]) is None  # convex
    # Concave but peaking beyond the window (1, 3, 4 -> vertex at 1.5 steps past level 2).
    assert parabola_vertex(Window("KP", (160, 190, 220)), [1.0, 3.0, 4.0]) is None
    real = Window("KF", (0.1, 0.2, 0.3), integer=False, resolution=0.01)
    assert parabola_vertex(real, [30.0, 33.0, 31.0]) == pytest.approx(0.21)


# ------------------------------------------- the paper-faithful rule of the packaged campaign
#: ``[doe1.rule]`` of src/taguchi_tune/campaign/data/eclipse_paper.toml (docs/campaigns.md).
PAPER_RULE = StageRule(weak_fraction=0.12, bend_narrows=False, memory=True, accelerate=1.0)


def test_paper_rule_gives_table4_stage2_from_table3():
    response = {name: level_means(j) for j, name in enumerate(["KP", "KI", "KL", "KF"])}
    deltas = {n: max(m) - min(m) for n, m in response.items()}
    # Table 3's Deltas relative to KP's: KI 0.044, KL 0.067 (weak), KF 0.41 (strong); 0.12 lies
    # between the strongest weak and the weakest strong factor of the paper's own stage.
    assert deltas["KL"] / deltas["KP"] < 0.12 < deltas["KF"] / deltas["KP"]
    decisions = {d.name: d for d in next_windows(STAGE1, response, PAPER_RULE)}
    assert [decisions[n].new.levels for n in ("KP", "KI", "KL", "KF")] == [
        (100, 130, 160), (1, 3, 5), (500, 1000, 1500), (300, 600, 900)]


def test_paper_rule_keeps_the_steps_while_the_windows_keep_shifting():
    # Table 4, stage 2 -> 3: KP 100/130/160 -> 160/190/220, KF 300/600/900 -> 900/1200/1500,
    # steps 30 and 300 kept although the last step may have gained less than 1 dB (the flat-
    # response growth is for a factor's first move only; no acceleration).
    response = {name: level_means(j) for j, name in enumerate(["KP", "KI", "KL", "KF"])}
    first = next_windows(STAGE1, response, PAPER_RULE)
    stage2 = [d.new for d in first]
    flat = {"KP": [33.0, 33.8, 34.4], "KI": [34.0, 34.1, 34.0], "KL": [34.0, 34.05, 34.1],
            "KF": [33.6, 33.9, 34.3]}
    decisions = {d.name: d for d in next_windows(stage2, flat, PAPER_RULE, previous=first,
                                                 gained=True)}
    assert decisions["KP"].new.levels == (160, 190, 220)
    assert decisions["KF"].new.levels == (900, 1200, 1500)
    assert decisions["KI"].action == decisions["KL"].action == "keep"
    # The same stage under the rule without memory enlarges both steps x3 (KP 160/250/340).
    plain = StageRule(weak_fraction=0.12, bend_narrows=False, memory=False)
    kp = next_windows(stage2, flat, plain)[0]
    assert kp.new.levels == (160, 250, 340)
