"""Campaign files for the engine tests, made from the packaged paper campaign."""

from importlib import resources
from pathlib import Path

import pytest

#: The packaged campaign's backend table (replace it to run the campaign on another backend).
SIMULATOR_BACKEND = """kind = "simulator"
machine = "eclipse"
unit_variation = true          # identical motors differ unit to unit (Table 5)"""


def paper_campaign_text(**replace: str) -> str:
    text = (resources.files("taguchi_tune.campaign") / "data" / "eclipse_paper.toml").read_text()
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    return text


@pytest.fixture
def analytic_campaign(tmp_path: Path) -> Path:
    """The paper's campaign on the closed-form analytic backend (fast, deterministic)."""
    path = tmp_path / "analytic.toml"
    path.write_text(paper_campaign_text(**{SIMULATOR_BACKEND: 'kind = "analytic"'}))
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
