"""The experiment budget and the time left (campaign.eta), and their lines in run, resume and
status."""

from __future__ import annotations

import io
import sys
from datetime import UTC, datetime, timedelta
from importlib import resources
from pathlib import Path
from types import SimpleNamespace

import pytest

from taguchi_tune.campaign.config import load_campaign
from taguchi_tune.campaign.eta import PAUSE_S, estimate, experiment_budget, motion_and_overhead
from taguchi_tune.cli.progress import CampaignPace, LineProgress

sys.path.insert(0, str(Path(__file__).parent.parent / "report"))

T0 = datetime(2026, 1, 1, tzinfo=UTC)


def _at(seconds: float) -> str:
    return (T0 + timedelta(seconds=seconds)).isoformat()


def test_the_paper_campaign_budget_counts_its_arrays() -> None:
    path = resources.files("taguchi_tune.campaign") / "data" / "eclipse_paper.toml"
    config, _ = load_campaign(str(path))
    # Counted by hand from the paper's design (3 noise levels everywhere): Design of Experiment
    # I, per group, 3 runs at the initial gains + 4 stages x (9 rows of the L9 + 1
    # confirmation) x 3 = 123, for 3 groups; Design of Experiment II: 3 at the initial gains,
    # 3 at the DOE-I gains (shared by both layouts), the paper's layout 2 x (9 + 1) x 3 and
    # the joint L81 2 x (81 + 1) x 3.
    assert experiment_budget(config) == 3 * 123 + 3 + 3 + 2 * 10 * 3 + 2 * 82 * 3 == 927


def test_a_campaign_that_runs_to_its_last_stage_fills_its_budget(tmp_path: Path) -> None:
    from report_stores import QUICK, AnalyticBackend, campaign_text, run_campaign

    from taguchi_tune.campaign.store import CampaignStore

    text = campaign_text(**QUICK)
    store = run_campaign(tmp_path, text, AnalyticBackend())
    config, _ = load_campaign(str(tmp_path / "campaign.toml"))
    with CampaignStore.open(store, readonly=True) as opened:
        stages = [s for s in opened.stages() if s.kind == "stage"]
        n = len(opened.experiments())
    # Every study of this campaign ran to its max_stages (1 stage each): exactly the budget.
    assert len(stages) == 4 and n == experiment_budget(config) == 135


def test_motion_and_overhead_from_timestamps() -> None:
    # Four runs of 2 s, 0.5 s apart: motion 8 s, overhead 1.5 s.
    spans = [(_at(2.5 * i), _at(2.5 * i + 2.0)) for i in range(4)]
    assert motion_and_overhead(spans) == pytest.approx((8.0, 1.5, 4))
    # A batch on parallel lanes counts its motion once; a pause (a stopped campaign) not at all.
    parallel = [(_at(0), _at(3)), (_at(0), _at(2)), (_at(1), _at(3)),
                (_at(3 + PAUSE_S + 1), _at(4 + PAUSE_S + 1))]
    assert motion_and_overhead(parallel) == pytest.approx((4.0, 0.0, 4))


def test_estimate_of_an_unfinished_campaign() -> None:
    done = [SimpleNamespace(finished=True, started_at=_at(2.5 * i), finished_at=_at(2.5 * i + 2))
            for i in range(4)]
    pending = [SimpleNamespace(finished=False, started_at=None, finished_at=None)] * 3
    est = estimate(10, [*done, *pending])
    assert est.finished == 4 and est.motion_s == pytest.approx(2.0)
    assert est.overhead_s == pytest.approx(0.375)
    assert est.remaining_s == pytest.approx(6 * 2.375)
    assert estimate(10, done, complete=True).remaining_s == 0.0
    assert estimate(None, done).remaining_s is None and estimate(10, []).remaining_s is None


def test_the_progress_line_says_the_campaign_time_left() -> None:
    now = [0.0]
    pace = CampaignPace(20, clock=lambda: now[0])
    pace.stage(done=5)  # a resumed campaign: 5 found done, not timed
    assert pace.remaining_s() is None and pace.text() == "campaign 5/20 experiments at most"
    now[0] = 10.0
    pace.advance(2)  # 2 run in 10 s: 5 s each, 13 left
    assert pace.remaining_s() == pytest.approx(65.0)
    assert pace.text() == "campaign 7/20 experiments at most, at most 65.0 s left"
    out = io.StringIO()
    line = LineProgress(out, budget=9)
    line.stage("DOE-I M5 stage 1", 9, 0)
    line.advance(9)
    line.finish("analysed")
    assert "[campaign 9/9 experiments at most, at most 0.0 s left]" in out.getvalue()


def test_status_says_progress_and_time_left(tmp_path: Path) -> None:
    from report_stores import QUICK, FlakyBackend, campaign_text, run_campaign

    from taguchi_tune.campaign.session import campaign_status
    from taguchi_tune.cli._text import format_status

    store = run_campaign(tmp_path, campaign_text(**QUICK), FlakyBackend(stop_after=40))
    doc = campaign_status(store)
    eta = doc["eta"]
    assert eta["budget"] == 135 and 0 < eta["finished"] <= 40
    assert eta["remaining_s"] == pytest.approx(
        (135 - eta["finished"]) * (eta["motion_s_per_experiment"]
                                   + eta["overhead_s_per_experiment"]))
    text = format_status(doc, str(store))
    assert f"progress: {eta['finished']} of at most 135 experiments; at most " in text
