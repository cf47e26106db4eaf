"""The paper's campaign, Design of Experiment I on M5, against Table 4 (Lee & Kim 2000, Section 4).

The packaged campaign (``taguchi-tune demo``) with only group II and without Design of
Experiment II: the representative M5 alone, four stages of L9 x 3 feedrates on the built-in
simulator (about 10 s). Table 4's windows at stages 1-3, and the stage-3/4 optimum inside the
paper's range (KP 170-220, KF 1000-1400): the 2 ms torque filter and the 90 Hz drive train
bound KP, full feed-forward (KF 1536) bounds KF (docs/plant-model.md §2 and §5).
"""

from __future__ import annotations

import re

import pytest

from taguchi_tune.campaign.session import start_campaign
from taguchi_tune.campaign.store import CampaignStore
from tests.paper_campaign import paper_campaign_text

#: The paper's Table 4: M5's windows at stages 1-3 of Design of Experiment I.
TABLE4 = {
    1: {"KP": [40, 70, 100], "KI": [1, 3, 5], "KL": [500, 1000, 1500], "KF": [100, 200, 300]},
    2: {"KP": [100, 130, 160], "KI": [1, 3, 5], "KL": [500, 1000, 1500], "KF": [300, 600, 900]},
    3: {"KP": [160, 190, 220], "KI": [1, 3, 5], "KL": [500, 1000, 1500],
        "KF": [900, 1200, 1500]},
}


def _m5_only() -> str:
    text = paper_campaign_text(**{"[doe2]\nenabled = true": "[doe2]\nenabled = false"})
    # Groups I and III out: their representatives M2 and M7 are tuned on their own.
    text, n = re.subn(r"\[groups\.(I|III)\]\n(?:[^\[\n][^\n]*\n)*\n", "", text)
    assert n == 2 and "[groups.II]" in text
    return text


@pytest.fixture(scope="module")
def m5_stages(tmp_path_factory):
    folder = tmp_path_factory.mktemp("doe1_m5")
    campaign = folder / "m5.toml"
    campaign.write_text(_m5_only())
    start_campaign(campaign, folder / "m5.sqlite")
    with CampaignStore.open(folder / "m5.sqlite", readonly=True) as store:
        return {s.name: s for s in store.stages()}


def test_windows_of_stages_1_to_3_are_table4s(m5_stages) -> None:
    for stage, windows in TABLE4.items():
        plan = m5_stages[f"DOE-I M5 stage {stage}"].plan["windows"]
        assert {g: plan[f"M5.{g}"] for g in windows} == windows, stage


def test_optimum_inside_the_papers_range(m5_stages) -> None:
    done = [s for name, s in m5_stages.items()
            if name.startswith("DOE-I M5 stage") and s.decision and s.decision.get("adopted")]
    assert done, "no stage adopted"
    final = done[-1].decision["gains"]["M5"]
    # Table 4: stage 3 peaks at KP 190, KF 1200; finally tuned 200 / 1300 (Table 5: 170-220,
    # 1000-1300 in Design of Experiment II).
    assert 170 <= final["KP"] <= 220 and 1000 <= final["KF"] <= 1400, final
    # KF peaks inside the stage-3 window and is narrowed around it as in Table 4's stage 4.
    stage4 = m5_stages["DOE-I M5 stage 4"].plan["windows"]
    assert stage4["M5.KF"] == [1100, 1200, 1300]
