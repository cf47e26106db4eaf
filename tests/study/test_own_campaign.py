"""``taguchi-tune compare`` on the user's own campaign file (docs/results.md, "Your campaign").

On the analytic backend the answers are known in closed form (its module docstring: the
smaller-the-better S/N is ``-10 log10(y0^2 mean_f m(f)^2)`` at the optimum, and a gain set with
``KP <= 5 KI`` trips); on the simulator, the packaged campaign written to a file must give what
the packaged campaign gives. Bad input is one line naming the file, line and key, exit 2,
nothing written.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
from paper_campaign import PAPER_FACTORS, paper_campaign_text

from taguchi_tune.errors import InputError
from taguchi_tune.study.compare import load_study, study_tasks
from taguchi_tune.study.runner import Task, run_task

CLI = [sys.executable, "-m", "taguchi_tune"]

#: One axis on the analytic backend, its own noise (two feedrates) and windows; the backend's
#: optimum is KP 90, KI 2, KL 700, KF 260 (inside these windows).
ANALYTIC = f"""
name = "analytic rig"
seed = 7
[backend]
kind = "analytic"
{PAPER_FACTORS}
[axes.X]
initial = {{ KP = 60, KI = 3, KL = 1000, KF = 150 }}
windows = {{ KP = [40, 70, 100], KI = [1, 3, 5], KL = [500, 1000, 1500], KF = [100, 200, 300] }}
[doe1]
noise = {{ feedrate = [2000, 6000] }}
"""

STUDY = """
campaign = "{campaign}"
budgets = [42]
repetitions = 1
heldout = 1
[methods.taguchi]
[methods.nelder-mead]
"""


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path


def analytic_sn_at_optimum(feedrates: list[float]) -> float:
    # The analytic backend's documented defaults: y0 0.02, m(f) = 1 + 0.3 (f / 4000 - 1).
    m2 = [(1 + 0.3 * (f / 4000 - 1)) ** 2 for f in feedrates]
    return -10 * math.log10(0.02 ** 2 * sum(m2) / len(m2))


def test_a_study_on_an_analytic_campaign_uses_its_axes_noise_and_windows(tmp_path):
    write(tmp_path, "rig.toml", ANALYTIC)
    study = load_study(write(tmp_path, "study.toml", STUDY.format(campaign="rig.toml")))
    assert study.plants == ("X",)  # the campaign's representative axis
    assert study.campaign == str((tmp_path / "rig.toml").resolve())
    tasks = study_tasks(study)
    # The curve: after the baseline (2 runs), then after each stage and its confirmation (20).
    assert {t.checkpoints for t in tasks} == {(2, 22, 42)}
    results = {t.method: run_task(t) for t in tasks}
    taguchi = results["taguchi"]
    # Two noise levels: 2 (baseline) + 2 x (9 rows + confirmation) x 2 = 42 experiments.
    assert taguchi.experiments == 42
    assert taguchi.gains == {"X": {"KP": 90.0, "KI": 2.0, "KL": 700.0, "KF": 260.0}}
    assert taguchi.heldout_sn == pytest.approx(analytic_sn_at_optimum([2000, 6000]), abs=1e-9)
    peer = results["nelder-mead"]
    assert peer.experiments <= 42
    assert peer.heldout_sn < taguchi.heldout_sn  # nothing beats the optimum
    assert set(peer.gains["X"]) == {"KP", "KI", "KL", "KF"}


def test_trips_are_counted_by_the_campaigns_own_rule(tmp_path):
    # Windows where KP <= 5 KI trips three (KP, KI) pairs of the L9 (each pair once, strength
    # 2): (10, 3), (10, 5), (20, 5), at both feedrates; the confirmation is of a gain set that
    # holds. Budget: the baseline and one stage with its confirmation.
    text = ANALYTIC.replace("initial = { KP = 60, KI = 3", "initial = { KP = 30, KI = 1") \
        .replace("KP = [40, 70, 100], KI = [1, 3, 5]", "KP = [10, 20, 30], KI = [1, 3, 5]")
    campaign = write(tmp_path, "trips.toml", text)
    r = run_task(Task("t", "taguchi", {}, "X", 22, 0, 1, (), campaign=str(campaign)))
    assert r.experiments == 22
    assert r.gains["X"]["KP"] > 5 * r.gains["X"]["KI"]
    assert (r.tripped, r.failed, r.heldout_tripped) == (6, 0, 0)


def test_the_packaged_campaign_as_a_file_gives_the_packaged_results(tmp_path):
    # The same simulator, noise, windows and keys: the same results to the last bit.
    campaign = write(tmp_path, "paper.toml", paper_campaign_text())
    own = run_task(Task("t", "nelder-mead", {}, "M5", 33, 0, 1, (3, 33),
                        campaign=str(campaign)))
    packaged = run_task(Task("t", "nelder-mead", {}, "M5", 33, 0, 1, (3, 33)))
    assert own.to_dict() | {"task": None} == packaged.to_dict() | {"task": None}
    assert own.to_dict()["task"]["campaign"] == str(campaign)
    assert "campaign" not in packaged.to_dict()["task"]


def test_a_simulator_campaign_of_one_group_with_its_own_noise(tmp_path):
    # Group II alone, tuned at two feedrates of its own, from other initial gains.
    text = paper_campaign_text(**{
        "noise = { feedrate = [1350, 4000, 6800] }": "noise = { feedrate = [2000, 5000] }",
        "initial = { KP = 80, KI = 4, KL = 800, KF = 100 }":
            "initial = { KP = 90, KI = 3, KL = 900, KF = 150 }",
        "enabled = true": "enabled = false",
    })
    head, rest = text.split("[groups.I]")
    groups_ii = "[groups.II]" + rest.split("[groups.II]")[1].split("[groups.III]")[0]
    doe = "[doe1]" + rest.split("[doe1]")[1]
    write(tmp_path, "m5.toml", head + groups_ii + doe)
    study = load_study(write(tmp_path, "s.toml", STUDY.format(campaign="m5.toml")
                             .replace("budgets = [42]", "budgets = [43]")))
    assert study.plants == ("M5",)
    (task,) = [t for t in study_tasks(study) if t.method == "taguchi"]
    r = run_task(task)
    # 2 + 2 x (9 + 1) x 2 = 42 <= 43: two stages at two noise levels.
    assert r.experiments == 42
    assert r.curve[0][1] < r.heldout_sn  # tuning beats the initial gains on held-out seeds
    assert r.gains["M5"] != {"KP": 90.0, "KI": 3.0, "KL": 900.0, "KF": 150.0}


def compare(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, "compare", *args, "--no-dask", "--quiet"], capture_output=True,
                          text=True, cwd=cwd)


BAD = pytest.mark.parametrize(("campaign", "extra", "message"), [
    (None, "", "study.toml, line 2, key 'campaign': campaign file 'missing.toml' not found"),
    ("[backend]\nkind = \"manual\"\n", "",
     "study.toml, line 2, key 'campaign': campaign 'rig.toml' runs on the manual backend"),
    ("[doe1]\nnoise = { feedrate = [2000, 6000] }\nmax_stages = \"x\"\n", "",
     "rig.toml, line"),
    ("[backend]\nkind = \"simulator\"\n", "",  # the backend's own check of the campaign
     "rig.toml, line 15, key 'axes.X': axis X is not an Eclipse axis"),
    ("", "plants = [\"Y\"]\n",
     "study.toml, line 3, key 'plants.0': plant 'Y' is not an axis of the campaign 'rig.toml'"),
    ("", "[doe2]\ndesigns = [\"paper\"]\n",
     "study.toml, line 9, key 'doe2.designs': the campaign 'rig.toml' has no Design of "
     "Experiment II"),
])
def bad_study(folder: Path, campaign: str | None, extra: str) -> Path:
    """A study whose campaign is ``ANALYTIC`` with a section replaced (``None``: no file)."""
    if campaign is not None:
        text = ANALYTIC
        if campaign.startswith("[backend]"):
            text = text.replace('[backend]\nkind = "analytic"\n', campaign)
        elif campaign.startswith("[doe1]"):
            text = text.replace("[doe1]\nnoise = { feedrate = [2000, 6000] }\n", campaign)
        write(folder, "rig.toml", text)
    name = "rig.toml" if campaign is not None else "missing.toml"
    body = STUDY.format(campaign=name).replace("budgets = [42]", extra + "budgets = [42]")
    if extra.startswith("[doe2]"):
        body = STUDY.format(campaign=name) + extra
    return write(folder, "study.toml", body)


@BAD
def test_a_bad_campaign_in_a_study_names_file_line_and_key(tmp_path, campaign, extra, message):
    path = bad_study(tmp_path, campaign, extra)
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(InputError) as err:
        load_study(path)
    assert message in str(err.value).splitlines()[0]
    assert "\n" not in str(err.value).strip()
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


def test_at_the_command_line_one_line_exit_2_nothing_written(tmp_path):
    bad_study(tmp_path, "[backend]\nkind = \"manual\"\n", "")
    before = sorted(p.name for p in tmp_path.iterdir())
    proc = compare("study.toml", "--out", "out.json", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "study.toml, line 2, key 'campaign': campaign 'rig.toml' runs on the manual" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_a_missing_campaign_folder_is_named_too(tmp_path):
    write(tmp_path, "study.toml", STUDY.format(campaign="nowhere/rig.toml"))
    with pytest.raises(InputError, match="campaign file 'nowhere/rig.toml' not found"):
        load_study(tmp_path / "study.toml")


def test_design_of_experiment_two_on_the_users_campaign(tmp_path):
    # The paper's procedure on the analytic backend: Design of Experiment II starts from this
    # campaign's own Design of Experiment I result, on all eight axes.
    from paper_campaign import analytic_paper_text

    campaign = write(tmp_path, "ap.toml", analytic_paper_text())
    r = run_task(Task("t", "taguchi", {}, "machine (paper)", 33, 0, 1, (), design="paper",
                      campaign=str(campaign)))
    assert sorted(r.gains) == [f"M{i}" for i in range(1, 9)] and r.experiments == 33
    # DOE II's noise is not the analytic backend's feedrate: m = 1, and no gain set can score
    # above y0 = 0.02 at the optimum: -20 log10(0.02).
    best = -20 * math.log10(0.02)
    assert best - 0.1 < r.heldout_sn <= best + 1e-9
