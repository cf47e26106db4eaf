"""`taguchi-tune demo`: the paper end to end on the built-in simulator (about 20 s)."""

import json
import subprocess
import sys

import pytest

from taguchi_tune.campaign.store import CampaignStore

AXES = [f"M{i}" for i in range(1, 9)]

# The paper's Table 4: M5's windows at stages 1-3 of Design of Experiment I.
TABLE4 = {
    1: {"KP": [40, 70, 100], "KI": [1, 3, 5], "KL": [500, 1000, 1500], "KF": [100, 200, 300]},
    2: {"KP": [100, 130, 160], "KI": [1, 3, 5], "KL": [500, 1000, 1500], "KF": [300, 600, 900]},
    3: {"KP": [160, 190, 220], "KI": [1, 3, 5], "KL": [500, 1000, 1500],
        "KF": [900, 1200, 1500]},
}


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    proc = subprocess.run([sys.executable, "-m", "taguchi_tune", "demo", "--out", str(out),
                           "--json"], capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr
    return out, json.loads(proc.stdout)


def test_summary_contract(demo):
    out, doc = demo
    assert list(doc["axes"]) == AXES
    for row in doc["axes"].values():
        assert {"initial_gains", "final_gains", "sn_initial", "sn_final", "sn_increase_db",
                "mean_reduction_pct"} <= set(row)
        assert row["sn_increase_db"] > 0 and 0 < row["mean_reduction_pct"] < 100
    for key in ("average_sn_increase_db", "average_mean_reduction_pct", "experiments",
                "machine_runs", "elapsed_s"):
        assert key in doc
    assert set(doc["doe2"]["modes"]) == {"paper", "joint"}
    assert doc["doe2"]["modes"]["joint"]["machine_runs"] > doc["doe2"]["modes"]["paper"][
        "machine_runs"]
    assert json.loads((out / "summary.json").read_text())["axes"] == doc["axes"]


def test_design_of_experiment_one_follows_table4_for_m5(demo):
    out, _ = demo
    with CampaignStore.open(out / "campaign.sqlite", readonly=True) as store:
        plans = {s.name: s.plan for s in store.stages()}
    for stage, windows in TABLE4.items():
        plan = plans[f"DOE-I M5 stage {stage}"]["windows"]
        # All four gains travel as in Table 4 (the paper-faithful rule the campaign pins,
        # docs/campaigns.md; tests/tuning/test_paper_doe1_m5.py checks the stage-4 optimum).
        assert {g: plan[f"M5.{g}"] for g in windows} == windows, stage


def test_final_table_against_fig14(demo):
    _, doc = demo
    # Within a factor 1.5 of the paper's averages (8.5 dB, 61.4 %; issue 12's band).
    assert 8.5 / 1.5 <= doc["average_sn_increase_db"] <= 8.5 * 1.5
    assert 61.4 / 1.5 <= doc["average_mean_reduction_pct"] <= min(61.4 * 1.5, 100.0)
    # Fig. 14's order of the groups: the column axes M1-M3 gain least (5.8-7.3 dB against
    # 7.6-12.0 and 10.7-10.9 dB), for the column's friction and factory speed loop
    # (docs/plant-model.md §3).
    gain = {a: row["sn_increase_db"] for a, row in doc["axes"].items()}
    group = {name: sum(gain[a] for a in axes) / len(axes)
             for name, axes in (("I", AXES[:3]), ("II", AXES[3:6]), ("III", AXES[6:]))}
    assert group["I"] < group["II"] and group["I"] < group["III"], group


def test_status_and_report(demo):
    out, doc = demo
    status = subprocess.run([sys.executable, "-m", "taguchi_tune", "status",
                             str(out / "campaign.sqlite"), "--json"], capture_output=True,
                            text=True)
    assert status.returncode == 0, status.stderr
    assert json.loads(status.stdout)["axes"] == doc["axes"]
    html = (out / "report.html").read_text()
    assert html.count("<figure") >= 20 and '<figure class="summary"' in html
    assert '<figure class="contour"' in html  # the tool path with the tilt
