"""The packaged paper campaign as text, with replacements, for tests on other backends; and the
one-axis M5 campaign of ``examples/eclipse_m5.toml``."""

from importlib import resources
from pathlib import Path

#: Design of Experiment I on M5 alone, on the simulator (the live view's and its benchmark's).
M5_EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "eclipse_m5.toml"

#: The packaged campaign's backend table (replace it to run the campaign on another backend).
SIMULATOR_BACKEND = """kind = "simulator"
machine = "eclipse"
unit_variation = true          # identical motors differ unit to unit (Table 5)"""


#: The paper's four gains (Fig. 5) as campaign factors, with the packaged campaign's bounds.
PAPER_FACTORS = """[factors.KP]
bounds = [1, 2000]
[factors.KI]
bounds = [0, 100]
[factors.KL]
bounds = [0, 32767]
[factors.KF]
bounds = [0, 4000]
"""


def paper_campaign_text(**replace: str) -> str:
    """The packaged campaign with ``{old: new}`` replacements (each must occur)."""
    text = (resources.files("taguchi_tune.campaign") / "data" / "eclipse_paper.toml").read_text()
    return _replaced(text, replace)


def _replaced(text: str, replace: dict[str, str]) -> str:
    for old, new in replace.items():
        assert old in text, old
        text = text.replace(old, new)
    return text


def m5_campaign_text(**replace: str) -> str:
    """The one-axis M5 example campaign with ``{old: new}`` replacements (each must occur)."""
    return _replaced(M5_EXAMPLE.read_text(), replace)


def analytic_paper_text(**replace: str) -> str:
    """The packaged campaign on the closed-form analytic backend."""
    return paper_campaign_text(**{SIMULATOR_BACKEND: 'kind = "analytic"'}, **replace)


def finished_analytic_store(folder: Path) -> Path:
    """Run the paper's campaign on the analytic backend in ``folder``; return its store."""
    from taguchi_tune.campaign.session import start_campaign

    campaign = folder / "camp.toml"
    campaign.write_text(analytic_paper_text())
    start_campaign(campaign, folder / "camp.sqlite")
    return folder / "camp.sqlite"
