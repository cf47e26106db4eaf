"""Campaigns for any servo system: free factor names, honest outcomes, the external program.

Each failure mode a user of a rig meets is a case here: a wrong program path, a program whose
every experiment fails, a reply without a usable y, a factor the simulator does not know, a
one-axis campaign that asks for a machine run, a program that fails once, a rig fixed after a
failed campaign.
"""

from __future__ import annotations

import json
import shutil
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from paper_campaign import PAPER_FACTORS

CLI = [sys.executable, "-m", "taguchi_tune"]
EXAMPLE = Path(__file__).parents[2] / "examples" / "pid_rig"

ONE_AXIS = """
name = "rig"
[backend]
kind = "external"
command = {command}
timeout_s = 20
[factors.Pgain]
integer = false
bounds = [1, 300]
resolution = 0.5
unit = "1/s"
[factors.FF1]
integer = false
bounds = [0, 1.5]
resolution = 0.01
[axes.X]
initial = {{ Pgain = 30, FF1 = 0 }}
windows = {{ Pgain = [20, 40, 60], FF1 = [0.0, 0.5, 1.0] }}
[doe1]
noise = {{ feedrate = [1000, 2000] }}
max_stages = 1
"""


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, cwd=cwd)


def write_program(folder: Path, body: str, name: str = "prog.py") -> Path:
    path = folder / name
    path.write_text("import json, sys\nrequest = json.load(sys.stdin)\n" + textwrap.dedent(body))
    return path


def campaign(folder: Path, command: str, extra: str = "") -> Path:
    path = folder / "rig.toml"
    path.write_text(ONE_AXIS.format(command=json.dumps(command)) + extra)
    return path


def one_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1, stderr
    assert "Traceback" not in stderr
    return lines[0]


def test_the_pid_rig_example_speaks_its_own_names_and_units(tmp_path):
    folder = tmp_path / "pid_rig"
    shutil.copytree(EXAMPLE, folder)
    store = tmp_path / "x.sqlite"
    proc = cli("run", str(folder / "campaign.toml"), "--store", str(store), "--json",
               cwd=tmp_path)  # the program path is taken from the campaign file's folder
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    x = summary["axes"]["X"]
    assert list(x["final_gains"]) == ["Pgain", "Igain", "FF1", "FF2", "maxerrorI"]
    assert x["sn_final"] > x["sn_initial"] + 10
    assert "reference" not in summary and summary["units"]["position"] == "mm"
    for value in x["final_gains"].values():  # on the resolution grid: no float dust
        assert len(repr(value)) <= 6, x["final_gains"]
    status = cli("status", str(store))
    assert status.returncode == 0 and "Pgain" in status.stdout
    report = tmp_path / "x.html"
    assert cli("report", str(store), "-o", str(report)).returncode == 0
    page = report.read_text()
    for word in ("Eclipse", "paper", "pulse/50", "(counts)", "Lee &amp; Kim"):
        assert word not in page, word
    for word in ("Pgain", "maxerrorI", "following error (mm)", "command (dashed) and feedback (mm)",
                 "mm/min", "1/s"):
        assert word in page, word


def test_a_missing_program_is_refused_before_anything_is_written(tmp_path):
    toml = campaign(tmp_path, "./nowhere/rig --port 1")
    proc = cli("run", str(toml), "--store", str(tmp_path / "s.sqlite"))
    assert proc.returncode == 2
    assert "nowhere/rig does not exist" in one_line(proc.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rig.toml"]


def test_a_program_that_is_not_on_the_path_writes_nothing(tmp_path):
    toml = campaign(tmp_path, "no-such-rig-program --port 1")
    proc = cli("run", str(toml), "--store", str(tmp_path / "s.sqlite"))
    assert proc.returncode == 2
    assert "not on the PATH" in one_line(proc.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rig.toml"]


def test_every_experiment_failing_stops_the_campaign_with_their_message(tmp_path):
    write_program(tmp_path, "sys.stderr.write('drive not enabled\\n'); sys.exit(4)\n")
    toml = campaign(tmp_path, "python3 prog.py")
    store = tmp_path / "s.sqlite"
    proc = cli("run", str(toml), "--store", str(store))
    assert proc.returncode == 1
    line = one_line(proc.stderr.splitlines()[-1])
    assert "no experiment gave a measurement" in line and "drive not enabled" in line
    status = json.loads(cli("status", str(store), "--json").stdout)
    assert status["status"] == "failed" and status["complete"] is False
    assert "drive not enabled" in status["failure"] and "retry_failed" in status["next"]
    text = cli("status", str(store)).stdout
    assert "failed: DOE-I X initial gains" in text
    assert f"taguchi-tune resume {store} --retry-failed" in text
    # Retried once (retries = 1 by default): two attempts each, every start recorded.
    from taguchi_tune.campaign.store import CampaignStore

    with CampaignStore.open(store, readonly=True) as s:
        assert {r.attempts for r in s.experiments()} == {2}
        assert all(r.started_at and r.started_at <= r.finished_at for r in s.experiments())


@pytest.mark.parametrize(("reply", "why"), [
    ("print(json.dumps({'y': float('nan')}))", "not finite"),
    ("print(json.dumps({'y': {'Y': 0.1}}))", "missing ['X']"),
    ("print(json.dumps({'y': -0.5}))", "negative"),
    ("print('hello')", "not valid JSON"),
])
def test_replies_without_a_usable_y_are_failures_not_results(tmp_path, reply, why):
    write_program(tmp_path, reply + "\n")
    toml = campaign(tmp_path, "python3 prog.py")
    proc = cli("run", str(toml), "--store", str(tmp_path / "s.sqlite"))
    assert proc.returncode == 1, proc.stderr
    assert why in proc.stderr.splitlines()[-1]


def test_a_failure_is_retried_and_the_attempts_are_recorded(tmp_path):
    # Fails the first time each experiment is run, then works (a flaky link to the drive).
    write_program(tmp_path, """
        import pathlib
        seen = pathlib.Path(request["key"].replace("/", "_") + ".seen")
        if not seen.exists():
            seen.write_text("1")
            sys.exit("link lost")
        g = request["gains"]["X"]
        print(json.dumps({"y": 0.01 + abs(g["Pgain"] - 45) / 1000 + abs(g["FF1"] - 0.8) / 50}))
    """)
    toml = campaign(tmp_path, "python3 prog.py")
    store = tmp_path / "s.sqlite"
    proc = cli("run", str(toml), "--store", str(store), "--json")
    assert proc.returncode == 0, proc.stderr
    from taguchi_tune.campaign.store import CampaignStore

    with CampaignStore.open(store, readonly=True) as s:
        records = s.experiments()
    assert {r.status for r in records} == {"done"} and {r.attempts for r in records} == {2}


def test_resume_retry_failed_after_the_rig_is_fixed(tmp_path):
    program = write_program(tmp_path, "sys.exit('e-stop pressed')\n")
    toml = campaign(tmp_path, "python3 prog.py")
    store = tmp_path / "s.sqlite"
    assert cli("run", str(toml), "--store", str(store)).returncode == 1
    program.write_text("import json, sys\nrequest = json.load(sys.stdin)\n"
                       "g = request['gains']['X']\n"
                       "print(json.dumps({'y': 0.01 + abs(g['Pgain'] - 45) / 1000}))\n")
    again = cli("resume", str(store))  # without --retry-failed the failed baseline stays failed
    assert again.returncode == 1 and "e-stop pressed" in again.stderr
    fixed = cli("resume", str(store), "--retry-failed", "--json")
    assert fixed.returncode == 0, fixed.stderr
    summary = json.loads(fixed.stdout)
    assert summary["complete"] is True and summary["axes"]["X"]["sn_final"] > 0
    assert summary["elapsed_s"] > 0


def test_the_simulator_refuses_factors_it_does_not_know(tmp_path):
    toml = tmp_path / "sim.toml"
    toml.write_text(ONE_AXIS.format(command='"x"').replace(
        'kind = "external"\ncommand = "x"\ntimeout_s = 20', 'kind = "simulator"').replace(
        "[axes.X]", '[axes.X]\nmotor = "CSMG-04"'))
    proc = cli("run", str(toml), "--store", str(tmp_path / "s.sqlite"))
    assert proc.returncode == 2
    assert "does not know factor(s) Pgain, FF1" in one_line(proc.stderr)
    assert not (tmp_path / "s.sqlite").exists()


def test_a_one_axis_simulator_campaign_cannot_ask_for_machine_runs(tmp_path):
    text = textwrap.dedent("""
        name = "M5 alone"
        [backend]
        kind = "simulator"
    """) + PAPER_FACTORS + textwrap.dedent("""
        [axes.M5]
        initial = { KP = 80, KI = 4, KL = 800, KF = 100 }
        [axes.M5.windows]
        KP = [40, 70, 100]
        KI = [1, 3, 5]
        KL = [500, 1000, 1500]
        KF = [100, 200, 300]
        [doe1]
        max_stages = 1
        [doe2]
        enabled = true
    """)
    toml = tmp_path / "m5.toml"
    toml.write_text(text)
    proc = cli("run", str(toml), "--store", str(tmp_path / "s.sqlite"))
    assert proc.returncode == 2 and "move all of M1" in one_line(proc.stderr)
    # Without DOE II, the same axis runs alone; a wrong motor class is refused.
    toml.write_text(text.replace("enabled = true", "enabled = false")
                    .replace("[axes.M5]\n", '[axes.M5]\nmotor = "CSMG-02"\n'))
    proc = cli("run", str(toml), "--store", str(tmp_path / "s.sqlite"))
    assert proc.returncode == 2 and "is a CSMG-04, not a CSMG-02" in one_line(proc.stderr)


def test_a_timeout_gets_sigterm_first(tmp_path):
    # The program stops its motion on SIGTERM and says so on stderr before it exits.
    write_program(tmp_path, """
        import signal, time
        def stop(*_):
            sys.stderr.write('motion stopped on SIGTERM\\n'); sys.stderr.flush(); sys.exit(1)
        signal.signal(signal.SIGTERM, stop)
        time.sleep(30)
    """)
    from taguchi_tune.backends.base import ExperimentRequest
    from taguchi_tune.backends.external import ExternalProgramBackend

    backend = ExternalProgramBackend([sys.executable, str(tmp_path / "prog.py")], timeout_s=0.5,
                                     grace_s=5.0)
    (outcome,) = backend.run_batch([ExperimentRequest("k", ("X",), {"X": {"Pgain": 1.0}})])
    assert outcome.status == "failed" and "timed out" in outcome.message
    assert "motion stopped on SIGTERM" in outcome.message


def test_a_non_executable_program_path_is_refused(tmp_path):
    program = write_program(tmp_path, "print('{}')\n", "rig")
    program.chmod(program.stat().st_mode & ~stat.S_IXUSR & ~stat.S_IXGRP & ~stat.S_IXOTH)
    toml = campaign(tmp_path, "./rig")
    proc = cli("run", str(toml), "--store", str(tmp_path / "s.sqlite"))
    assert proc.returncode == 2 and "not executable" in one_line(proc.stderr)


def test_the_response_may_be_a_metric_and_larger_the_better(tmp_path):
    # The program reports the index y (to be ignored here) and a bandwidth that peaks at
    # Pgain 40 and rises with FF1: larger-the-better on that metric must climb toward it.
    write_program(tmp_path, """
        g = request["gains"]["X"]
        bandwidth = 50 - abs(g["Pgain"] - 40) / 2 + 10 * g["FF1"]
        print(json.dumps({"y": 1.0, "metrics": {"bandwidth_hz": bandwidth}}))
    """)
    toml = campaign(tmp_path, "python3 prog.py",
                    '[quality]\nresponse = "bandwidth_hz"\nsn = "larger"\n')
    proc = cli("run", str(toml), "--store", str(tmp_path / "s.sqlite"), "--json")
    assert proc.returncode == 0, proc.stderr
    x = json.loads(proc.stdout)["axes"]["X"]
    assert x["final_gains"] == {"Pgain": 40.0, "FF1": 1.0}
    assert x["sn_final"] > x["sn_initial"]  # 20 log10(60) against 20 log10(45)
    assert x["sn_final"] == pytest.approx(20 * np.log10(60.0))


def test_a_response_the_backend_does_not_return_stops_with_that_reason(tmp_path):
    write_program(tmp_path, "print(json.dumps({'y': 0.1}))\n")
    toml = campaign(tmp_path, "python3 prog.py", '[quality]\nresponse = "overshoot"\n')
    proc = cli("run", str(toml), "--store", str(tmp_path / "s.sqlite"))
    assert proc.returncode == 1
    assert "no 'overshoot' in the results" in proc.stderr.splitlines()[-1]


def test_paths_from_the_campaign_file_stay_in_its_folder(tmp_path):
    toml = campaign(tmp_path, "../elsewhere/rig")
    proc = cli("run", str(toml), "--store", str(tmp_path / "s.sqlite"))
    assert proc.returncode == 2 and "backend" in one_line(proc.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rig.toml"]


SADDLE = """
g = request['gains']['X']
p = min(max(round((g['Pgain'] - 20) / 20), 0), 2)
f = min(max(round(g['FF1'] * 2), 0), 2)
cells = ((20.0, 20.0, 40.0), (20.0, 20.0, 20.0), (33.0, 33.0, 20.0))  # S/N dB per cell
print(json.dumps({'y': 10 ** (-cells[p][f] / 20)}))
"""


def test_an_interacting_pair_is_confirmed_at_its_best_cell_and_reported(tmp_path):
    # Main effects prefer Pgain 60 and FF1 1.0 (a poor cell); the pair's best cell is 20 / 1.0.
    write_program(tmp_path, SADDLE)
    toml = campaign(tmp_path, "python3 prog.py",
                    '[doe1.options]\nvertex = "off"\ninteractions = [["Pgain", "FF1"]]\n')
    store = tmp_path / "s.sqlite"
    done = cli("run", str(toml), "--store", str(store), "--json")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    (stage,) = summary["doe1"]["X"]["history"]
    assert stage["chosen"] == "interaction optimum (confirmed)" and stage["adopted"]
    assert summary["axes"]["X"]["final_gains"] == {"Pgain": 20.0, "FF1": 1.0}
    assert summary["axes"]["X"]["sn_final"] == pytest.approx(40.0)
    report = tmp_path / "r.md"
    assert cli("report", str(store), "-o", str(report)).returncode == 0
    assert "interaction optimum (confirmed)" in report.read_text()
