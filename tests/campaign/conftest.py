"""Campaign files for the engine tests, made from the packaged paper campaign."""

from pathlib import Path

import pytest
from paper_campaign import analytic_paper_text, paper_campaign_text


@pytest.fixture
def analytic_campaign(tmp_path: Path) -> Path:
    """The paper's campaign on the closed-form analytic backend (fast, deterministic)."""
    path = tmp_path / "analytic.toml"
    path.write_text(analytic_paper_text())
    return path


@pytest.fixture
def campaign_text():
    """``campaign_text(**{old: new})``: the packaged campaign with replacements."""
    return paper_campaign_text


@pytest.fixture
def small_simulator_campaign(tmp_path: Path) -> Path:
    """The paper's campaign on the built-in simulator, cut to one stage per design (fast)."""
    path = tmp_path / "sim.toml"
    path.write_text(paper_campaign_text(**{
        "max_stages = 4": "max_stages = 2",
        'mode = "both"': 'mode = "paper"',
        "stages = 2": "stages = 1",
    }))
    return path
