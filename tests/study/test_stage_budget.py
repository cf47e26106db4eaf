"""A comparison study prices a Taguchi stage from the strategy's own design and options.

An L9 (Taguchi's 9-run array for four 3-level factors) with one confirmation at three noise
levels is 30 experiments, so the paper's 123 (3 of baseline + 120) hold 4 stages; a confirmation
of the vertex beside the additive optimum makes it 33 (3 stages); keeping one interaction clear
needs an L27 (27 runs) and a third candidate: 87 (1 stage). Joint Design of Experiment II on the
eight axes' 32 gains needs the L81.
"""

from __future__ import annotations

import pytest

from taguchi_tune.study.runner import (
    _study,
    budgeted_strategy,
    paper_campaign,
    taguchi_stage_runs,
)


@pytest.mark.parametrize(("options", "rows", "stage", "stages"), [
    ({}, 9, 30, 4),
    ({"options": {"vertex": "both"}}, 9, 33, 3),
    ({"options": {"vertex": "off"}}, 9, 30, 4),
    ({"options": {"interactions": [["KP", "KF"]]}}, 27, 87, 1),
])
def test_the_stage_cost_is_the_strategy_s_own(options, rows, stage, stages):
    config = paper_campaign()
    spec, _, windows = _study(config, "M5")
    strategy = budgeted_strategy("taguchi", options, 123, spec, windows, "per-axis", 0)
    assert strategy.array.runs == rows  # type: ignore[attr-defined]
    assert taguchi_stage_runs(strategy, 3) == stage  # type: ignore[arg-type]
    assert strategy.max_stages == stages  # type: ignore[attr-defined]


def test_a_best_known_run_at_ten_times_the_budget_builds():
    # bench/compare.toml's long runs: 1203 experiments, (1203 - 3) // 30 = 40 stages.
    config = paper_campaign()
    spec, _, windows = _study(config, "M2")
    strategy = budgeted_strategy("taguchi", {}, 1203, spec, windows, "per-axis", 0)
    assert strategy.max_stages == 40  # type: ignore[attr-defined]


def test_a_peer_gets_the_budget_after_the_baseline():
    config = paper_campaign()
    spec, _, windows = _study(config, "M5")
    strategy = budgeted_strategy("random", {}, 63, spec, windows, "per-axis", 0)
    assert strategy.options.budget == 60  # type: ignore[attr-defined]
