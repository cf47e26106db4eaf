"""Identification moves (``[doe1.identification]``, docs/twin.md §6) on the simulator.

A twin campaign declares a step and a chirp: they run once at the starting gains after the
baseline, as one ``identification`` stage whose requests carry the move; their servo traces are
the move's command exactly; the twin fits them (never holds them out) and no response table
counts them; the budget does; the report shows them as moves. A killed campaign resumes to the
uninterrupted store. Bad moves are one line naming the file, line and key, exit 2, and nothing
written; a backend that cannot run a move refuses it before anything runs.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from paper_campaign import m5_campaign_text

import taguchi_tune as tt
from taguchi_tune.campaign.config import load_campaign
from taguchi_tune.campaign.session import prepare
from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.control.identification import (
    ChirpMove,
    StepMove,
    move_command,
    move_peak_following_error,
    move_peaks,
)
from taguchi_tune.report.writer import write_report
from taguchi_tune.twin.traces import read_traces

CLI = [sys.executable, "-m", "taguchi_tune"]

MOVES = """
[doe1.identification]
moves = [
  { kind = "step", amplitude = 2000, rise_s = 0.05 },
  { kind = "chirp", amplitude = 1000, f0_hz = 0.5, f1_hz = 5, duration_s = 2 },
]
"""
#: The M5 example as a twin campaign with a step and a chirp, a following-error limit and a
#: small budget.
CAMPAIGN = m5_campaign_text(**{
    'strategy = "taguchi"\nmax_stages = 3\nmin_gain_db = 0.0\n':
        'strategy = "twin"\noptions = { budget = 8 }\n' + MOVES,
    "[factors.KP]": "[safety]\nfollowing_error_limit = 6000\n\n[factors.KP]"})

STEP = StepMove(kind="step", amplitude=2000.0, rise_s=0.05)
CHIRP = ChirpMove(kind="chirp", amplitude=1000.0, f0_hz=0.5, f1_hz=5.0, duration_s=2.0)


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.fixture(scope="module")
def identified(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("identified")
    (folder / "c.toml").write_text(CAMPAIGN)
    tt.tune(folder / "c.toml", store=folder / "c.sqlite")
    return folder / "c.sqlite"


def test_a_step_and_a_chirp_start_and_end_at_rest_within_their_bounds() -> None:
    ts = 1e-3
    step = move_command(STEP, ts)
    assert step[0] == 0.0 and step[-1] == 0.0 and step.max() == pytest.approx(2000.0)
    low, high, speed, _ = move_peaks(step, ts)
    # The raised-cosine rise: peak speed pi A / (2 rise), sampled.
    assert speed == pytest.approx(np.pi * 2000.0 / (2 * 0.05), rel=0.01)
    assert move_peak_following_error(STEP) == 2000.0
    chirp = move_command(CHIRP, ts)
    assert chirp[0] == 0.0 and chirp[-1] == 0.0
    assert np.abs(chirp).max() <= 1000.0 and np.abs(chirp).max() > 990.0
    # A linear sweep 0.5 -> 5 Hz over 2 s passes (0.5 + 5) / 2 * 2 = 5.5 cycles: 11 crossings.
    sweep = chirp[: round(2.0 / ts) + 1]
    crossings = int(np.sum(np.signbit(sweep[1:-1]) != np.signbit(sweep[2:])))
    assert crossings in (10, 11)
    assert move_peak_following_error(CHIRP) == 2000.0


def test_the_moves_run_after_the_baseline_and_the_twin_fits_them(identified: Path) -> None:
    with CampaignStore.open(identified, readonly=True) as store:
        stages = store.stages()
        assert [s.kind for s in stages[:2]] == ["baseline", "identification"]
        ident = stages[1]
        records = [r for r in store.experiments() if r.stage_id == ident.id]
        assert [r.key for r in records] == ["doe1/M5/identify/m1", "doe1/M5/identify/m2"]
        assert all(r.status == "done" for r in records)
        for r, move in zip(records, (STEP, CHIRP), strict=True):
            assert r.request.extra["identification"] == move.model_dump(mode="json")
            assert r.request.gains == {"M5": {"KP": 80.0, "KI": 4.0, "KL": 800.0, "KF": 100.0}}
            # The servo-period command is the move, from where the stroke starts.
            np.testing.assert_array_equal(store.traces(r.id)["M5.command"],
                                          move_command(move, 1e-3))
        total = len(store.experiments())
        record = store.campaign()
    # 3 baseline + 2 moves + twin batches within the budget of 8 after the baseline.
    assert record.status == "complete" and 3 + 2 < total <= 3 + 8
    traces = read_traces(identified, "M5")
    moves = {m.key: m for m in traces.moves}
    assert moves["doe1/M5/identify/m1"].noise == {}
    twin = tt.fit_twin(identified, "M5")
    fitted = {f.key: f.in_fit for f in twin.quality.moves}
    # Always fitted, never the gate's judge (it judges the campaign's own motion).
    assert fitted["doe1/M5/identify/m1"] and fitted["doe1/M5/identify/m2"]
    # The twin predicts the campaign's noise levels only.
    assert [dict(n) for n in twin.noise_levels] == [{"feedrate": 1350.0}, {"feedrate": 4000.0},
                                                    {"feedrate": 6800.0}]


def test_the_report_shows_the_moves_not_a_run_table(identified: Path, tmp_path: Path) -> None:
    out = tmp_path / "r.html"
    write_report(identified, out)
    html = out.read_text()
    section = html[html.index("DOE-I M5 identification</h3>"):]
    section = section[:section.index("<h3")]
    assert "m1: step 2000 (rise 0.05 s, hold 0.5 s)" in section
    assert "m2: chirp 1000, 0.5–5 Hz over 2 s" in section
    assert "no index or S/N of theirs enters any response table" in section
    assert "<svg" in section and "runs of M5" not in section


def test_kill_nine_in_the_moves_then_resume_equals_uninterrupted(identified: Path,
                                                                 tmp_path: Path) -> None:
    (tmp_path / "c.toml").write_text(CAMPAIGN)
    store = tmp_path / "killed.sqlite"
    # Each experiment paced, so that the kill lands inside the identification stage.
    paced = ("import sys, time\n"
             "from taguchi_tune.backends.simulator import SimulatorBackend\n"
             "from taguchi_tune.cli import main\n"
             "_it = SimulatorBackend.iter_results\n"
             "def it(self, requests):\n"
             "    for out in _it(self, requests):\n"
             "        time.sleep(0.3)\n"
             "        yield out\n"
             "SimulatorBackend.iter_results = it\n"
             "sys.exit(main(sys.argv[1:]))\n")
    proc = subprocess.Popen([sys.executable, "-c", paced, "run", str(tmp_path / "c.toml"),
                             "--store", str(store), "--quiet"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120

    def moves_done() -> int:
        try:
            with sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=1) as conn:
                return conn.execute("SELECT count(*) FROM experiment WHERE status = 'done' "
                                    "AND key LIKE '%/identify/%'").fetchone()[0]
        except sqlite3.Error:
            return 0

    while moves_done() < 1 and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    assert proc.poll() is None, "the campaign ended before the kill"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    resumed = subprocess.run([*CLI, "resume", str(store), "--quiet"], capture_output=True,
                             text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    with CampaignStore.open(store, readonly=True) as a, \
            CampaignStore.open(identified, readonly=True) as b:
        got = [(r.key, r.status, r.y) for r in a.experiments()]
        want = [(r.key, r.status, r.y) for r in b.experiments()]
        assert got == want
        assert [(s.kind, s.name, s.decision) for s in a.stages()] == \
            [(s.kind, s.name, s.decision) for s in b.stages()]


BAD = [
    ({'strategy = "twin"\noptions = { budget = 8 }': 'strategy = "taguchi"'},
     "doe1.identification", "fitted by the twin strategy"),
    ({"amplitude = 2000, rise_s": "amplitude = 7000, rise_s"},
     "doe1.identification.moves.0.amplitude", "following error of 7000"),
    ({"amplitude = 1000, f0_hz": "amplitude = 3000, f0_hz"},
     "doe1.identification.moves.1.amplitude", "twice its amplitude"),
    ({"rise_s = 0.05": "rise = 0.05"}, "doe1.identification.moves.0.rise", "rise"),
    ({'kind = "step"': 'kind = "ramp"'}, "doe1.identification.moves.0", "ramp"),
    ({"f1_hz = 5, duration_s = 2": "f1_hz = 400, duration_s = 2"},
     "doe1.identification.moves", "above the CSMG-04's full speed"),
    ({"amplitude = 2000, rise_s": "amplitude = -2000, rise_s"}, None, None),
]


@pytest.mark.parametrize(("change", "key", "message"), BAD,
                         ids=["not-twin", "step-fe", "chirp-fe", "typo", "kind", "speed",
                              "negative-step-is-fine"])
def test_a_bad_move_is_one_line_naming_file_line_and_key(tmp_path: Path,
                                                         change: dict[str, str],
                                                         key: str | None,
                                                         message: str | None) -> None:
    text = CAMPAIGN
    for old, new in change.items():
        assert old in text
        text = text.replace(old, new, 1)
    (tmp_path / "c.toml").write_text(text)
    if key is None:
        # A step down is a step: the campaign and the backend accept it (nothing runs).
        config, doc = load_campaign(tmp_path / "c.toml")
        prepare(config, tmp_path / "s.sqlite", doc=doc).close()
        assert not (tmp_path / "s.sqlite").exists()
        return
    before = _snapshot(tmp_path)
    proc = subprocess.run([*CLI, "run", str(tmp_path / "c.toml"), "--store",
                           str(tmp_path / "s.sqlite")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"taguchi-tune run: error: {tmp_path / 'c.toml'}, line ")
    assert f"key '{key}" in lines[0] and message in lines[0], lines[0]
    assert "Traceback" not in proc.stderr
    assert _snapshot(tmp_path) == before


def test_a_backend_that_runs_no_moves_refuses_them_before_anything_runs(tmp_path: Path) -> None:
    rig = Path(__file__).resolve().parents[2] / "examples" / "pid_rig"
    text = (rig / "campaign.toml").read_text()
    text = text.replace('command = "python3 rig.py"', f'command = "python3 {rig / "rig.py"}"')
    assert "[doe1]\n" in text
    text = text.replace("[doe1]\n", '[doe1.identification]\nmoves = [{kind = "step", '
                        'amplitude = 0.2}]\n\n[doe1]\n', 1)
    assert "max_stages = 4\nmin_gain_db = 0.5\n" in text
    text = text.replace("max_stages = 4\nmin_gain_db = 0.5\n", 'strategy = "twin"\n', 1)
    (tmp_path / "c.toml").write_text(text)
    before = _snapshot(tmp_path)
    proc = subprocess.run([*CLI, "run", str(tmp_path / "c.toml"), "--store",
                           str(tmp_path / "s.sqlite")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2, proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert "the external backend cannot run a step identification move" in line
    assert "key 'doe1.identification.moves'" in line
    assert _snapshot(tmp_path) == before


def test_an_external_program_that_declares_moves_gets_their_command(tmp_path: Path) -> None:
    rig = Path(__file__).resolve().parents[2] / "examples" / "pid_rig"
    text = (rig / "campaign.toml").read_text()
    text = text.replace('command = "python3 rig.py"', f'command = "python3 {rig / "rig.py"}"')
    text = text.replace("log_period_s = 0.01\n", 'log_period_s = 0.01\nidentification = '
                        '["step", "chirp"]\n', 1)
    text = text.replace("max_stages = 4\nmin_gain_db = 0.5\n", 'strategy = "twin"\noptions = '
                        '{ budget = 5 }\n\n[doe1.identification]\nmoves = [{kind = "step", '
                        'amplitude = 0.5}, {kind = "chirp", amplitude = 0.4, f0_hz = 1, '
                        'f1_hz = 10, duration_s = 1}]\n', 1)
    (tmp_path / "c.toml").write_text(text)
    tt.tune(tmp_path / "c.toml", store=tmp_path / "c.sqlite")
    with CampaignStore.open(tmp_path / "c.sqlite", readonly=True) as store:
        moves = [r for r in store.experiments() if "/identify/" in r.key]
        assert [r.status for r in moves] == ["done", "done"]
        for r, move in zip(moves, (StepMove(kind="step", amplitude=0.5),
                                   ChirpMove(kind="chirp", amplitude=0.4, f0_hz=1.0,
                                             f1_hz=10.0, duration_s=1.0)), strict=True):
            # The program ran the command it was sent (docs/backends.md), not its stroke.
            np.testing.assert_allclose(store.traces(r.id)["X.command"],
                                       move_command(move, 1e-3), rtol=0, atol=1e-12)
    fitted = {f.key: f.in_fit for f in tt.fit_twin(tmp_path / "c.sqlite", "X").quality.moves}
    assert fitted["doe1/X/identify/m1"] and fitted["doe1/X/identify/m2"]
