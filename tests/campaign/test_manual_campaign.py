"""A campaign measured by hand: run sheet out, exit 3, fill it in, resume, until complete."""

import csv
import json
import subprocess
import sys
from pathlib import Path

from paper_campaign import PAPER_FACTORS

from taguchi_tune.backends.analytic import AnalyticModel
from taguchi_tune.campaign.session import campaign_status

CLI = [sys.executable, "-m", "taguchi_tune"]
GROUP_II = """
name = "M5 by hand"
[backend]
kind = "manual"
sheet = "m5-runsheet.csv"
""" + PAPER_FACTORS + """[groups.II]
motor = "CSMG-04"
axes = ["M5"]
representative = "M5"
initial = { KP = 80, KI = 4, KL = 800, KF = 100 }
windows = { KP = [40, 70, 100], KI = [1, 3, 5], KL = [500, 1000, 1500], KF = [100, 200, 300] }
[doe1]
max_stages = 1
noise = { feedrate = [1350, 4000, 6800] }
[doe2]
enabled = false
"""


def fill(sheet, model):
    """Measure every row the way a person would: the analytic plant stands in for the rig."""
    with open(sheet, newline="") as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        gains = {g: float(row[g]) for g in ("KP", "KI", "KL", "KF")}
        row["y"] = f"{model.y(row['axis'], gains, {'feedrate': float(row['feedrate'])}):.6g}"
    with open(sheet, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    return len(rows)


def test_manual_campaign_round_trips_through_the_run_sheet(tmp_path):
    campaign = tmp_path / "m5.toml"
    campaign.write_text(GROUP_II)
    store = tmp_path / "m5.sqlite"
    sheet = tmp_path / "m5-runsheet.csv"
    proc = subprocess.run([*CLI, "run", str(campaign), "--store", str(store), "--quiet"],
                          capture_output=True, text=True)
    assert proc.returncode == 3, proc.stderr
    assert str(sheet) in proc.stderr and "resume" in proc.stderr
    # The report of the waiting campaign says where it stopped (no traces from a person).
    report = tmp_path / "waiting.html"
    proc = subprocess.run([*CLI, "report", str(store), "-o", str(report)], capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr
    assert "unfinished" in report.read_text().lower()
    sizes = []
    for _ in range(10):
        sizes.append(fill(sheet, AnalyticModel()))
        assert campaign_status(store)["complete"] is False
        proc = subprocess.run([*CLI, "resume", str(store), "--quiet"], capture_output=True,
                              text=True)
        if proc.returncode == 0:
            break
        assert proc.returncode == 3, proc.stderr
    assert proc.returncode == 0, proc.stderr
    # The initial gains, the L9 at three feedrates, the confirmation run.
    assert sizes == [3, 27, 3]
    assert "M5" in proc.stdout
    status = campaign_status(store)
    assert status["complete"] is True and status["counts"]["done"] == 33
    report = tmp_path / "done.md"
    proc = subprocess.run([*CLI, "report", str(store), "-o", str(report)], capture_output=True,
                          text=True)
    assert proc.returncode == 0, proc.stderr
    assert "M5" in report.read_text()


def test_external_program_campaign(tmp_path):
    """The same campaign with the example external program as the rig (real subprocesses)."""
    plant = Path(__file__).parents[2] / "examples" / "external_plant.py"
    campaign = tmp_path / "ext.toml"
    campaign.write_text(GROUP_II.replace(
        'kind = "manual"\nsheet = "m5-runsheet.csv"',
        f'kind = "external"\ncommand = ["{sys.executable}", "{plant}"]\nworkers = 2\n'
        "timeout_s = 60"))
    store = tmp_path / "ext.sqlite"
    proc = subprocess.run([*CLI, "run", str(campaign), "--store", str(store), "--json"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    m5 = doc["axes"]["M5"]
    assert m5["sn_final"] > m5["sn_initial"]
    assert doc["machine_runs"] == 33
