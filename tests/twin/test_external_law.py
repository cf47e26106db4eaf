"""The twin on an external program that declares its controller law (docs/backends.md,
"Servo traces for the twin"): the doors, the reader, the strategy on the example rig.

The rig (``examples/pid_rig/rig.py``) is LinuxCNC's pid on a velocity-mode drive whose
constants the twin never reads: a first-order lag of 8 ms, unit gain, a one-period delay and
a 1 µm encoder. The twin must find them from the traces the program returns.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import taguchi_tune as tt
from taguchi_tune.backends.base import ExperimentRequest
from taguchi_tune.backends.external import DeclaredLaw, ExternalProgramBackend
from taguchi_tune.errors import InputError
from taguchi_tune.twin import read_traces

CLI = [sys.executable, "-m", "taguchi_tune"]
EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "pid_rig"


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, cwd=cwd)


def _rig(tmp: Path, edit: dict[str, str] | None = None, doe1: str | None = None) -> Path:
    folder = tmp / "rig"
    shutil.copytree(EXAMPLE, folder)
    text = (folder / "campaign.toml").read_text()
    for old, new in (edit or {}).items():
        assert old in text, old
        text = text.replace(old, new)
    if doe1 is not None:
        head, _, rest = text.partition("[doe1]\n")
        text = head + "[doe1]\n" + doe1 + rest[rest.index("[safety]"):]
    (folder / "campaign.toml").write_text(text)
    return folder / "campaign.toml"


TWIN = ('noise = { feedrate = [1000, 4000] }\nstrategy = "twin"\n'
        'options = { budget = 12, samples = 400 }\n\n')


@pytest.mark.parametrize(("edit", "key", "message"), [
    ({'servo_period_s = 0.001\n': ""}, "backend",
     "law = 'linuxcnc_pid' needs the program's servo period"),
    ({'law = "linuxcnc_pid"': 'law = "pid"'}, "backend.law", "Input should be"),
    ({"error_previous_target = 0": "error_previus_target = 0"}, "backend.law_settings",
     "the linuxcnc_pid law has no parameter 'error_previus_target'"),
    ({'law = "linuxcnc_pid"\n': "", "law_settings = { error_previous_target = 0 }\n": "",
      "servo_period_s = 0.001\n": ""}, "backend.command",
     "strategy twin \\(\\[doe1\\]\\) fits the program's servo-period traces: declare"),
    ({"[factors.FF2]": "[factors.FF9]", "FF2 = 0,": "FF9 = 0,", "FF2 = [": "FF9 = ["},
     "backend.law", "factor 'FF9' sets 'FF9', which the declared linuxcnc_pid law does not"),
    ({"log_period_s = 0.01": "log_period_s = 0.0001"}, "backend",
     "log_period_s \\(0.0001 s\\) is shorter than the servo period"),
])
def test_a_wrong_law_declaration_is_one_line_and_nothing_written(
        tmp_path: Path, edit: dict[str, str], key: str, message: str,
        capsys: pytest.CaptureFixture[str]) -> None:
    import re

    from taguchi_tune.cli import main

    toml = _rig(tmp_path, edit, doe1=TWIN)
    store = tmp_path / "s.sqlite"
    assert main(["run", str(toml), "--store", str(store)]) == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert re.search(rf"campaign\.toml, line \d+, key '{re.escape(key)}': {message}", lines[0]), \
        lines[0]
    assert not store.exists()


def test_the_backend_declares_its_law() -> None:
    law = DeclaredLaw(name="pidf", settings={"umax": 10.0}, parameters={"KP": "Kp"})
    backend = ExternalProgramBackend([sys.executable, "-c", "pass"], law=law)
    assert backend.describe()["law"] == {"name": "pidf", "settings": {"umax": 10.0},
                                         "parameters": {"KP": "Kp"}}
    ok = ExperimentRequest("k", ("X",), {"X": {"KP": 1.0, "Kff": 0.5}}, {"feedrate": 1.0})
    backend.check([ok])
    bad = ExperimentRequest("k", ("X",), {"X": {"KP": 1.0, "FF1": 0.5}}, {"feedrate": 1.0})
    with pytest.raises(InputError, match="factor 'FF1' sets 'FF1', which the declared pidf"):
        backend.check([bad])
    assert "law" not in ExternalProgramBackend([sys.executable]).describe()


@pytest.fixture(scope="module")
def twin_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict, str]:
    tmp = tmp_path_factory.mktemp("rig")
    toml = _rig(tmp, doe1=TWIN)
    store = tmp / "twin.sqlite"
    proc = cli("run", str(toml), "--store", str(store), "--json")
    assert proc.returncode == 0, proc.stderr
    return store, json.loads(proc.stdout), proc.stderr


@pytest.fixture(scope="module")
def taguchi_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The rig's first Taguchi array (18 gain sets at two feedrates): moves from slow to
    sharp, as an identification would have."""
    tmp = tmp_path_factory.mktemp("rig")
    toml = _rig(tmp, doe1="noise = { feedrate = [1000, 4000] }\nmax_stages = 1\n\n")
    store = tmp / "taguchi.sqlite"
    proc = cli("run", str(toml), "--store", str(store))
    assert proc.returncode == 0, proc.stderr
    return store


def test_the_twin_identifies_the_rigs_drive_from_its_traces(taguchi_store: Path) -> None:
    store = taguchi_store
    traces = read_traces(store)
    assert traces.backend == "external" and traces.law.name == "linuxcnc_pid"
    assert traces.law.params == {"error_previous_target": 0.0}
    assert traces.ts_s == pytest.approx(1e-3) and traces.log_every == 10
    assert traces.position_unit == "mm" and traces.output_unit == "mm/s"
    twin = tt.fit_twin(store)
    assert twin.ok, twin.quality.reason
    # The rig's own constants (rig.py): unit gain, an 8 ms lag, a 1 um encoder.
    assert twin.model.gain == pytest.approx(1.0, rel=0.03)
    assert twin.model.tau1 + twin.model.tau2 == pytest.approx(0.008, rel=0.25)
    assert twin.model.quantum == pytest.approx(0.001, rel=1e-9)
    assert twin.quality.nrmse_median <= 0.10


def test_the_twin_strategy_tunes_the_rig_within_its_budget(twin_run) -> None:
    store, summary, _ = twin_run
    x = summary["axes"]["X"]
    assert summary["complete"] and summary["experiments"] <= 2 + 12
    # From no feed-forward (23 dB) to within the best the rig's peers reach at 120
    # experiments (51-52 dB, docs/results.md).
    assert x["sn_final"] > x["sn_initial"] + 20
    out = cli("twin", str(store))
    assert out.returncode == 0, out.stderr
    assert "linuxcnc_pid law" in out.stdout and "mm/s" in out.stdout
    assert "warning" not in out.stderr


def test_traces_at_another_period_than_declared_are_refused(tmp_path: Path, twin_run) -> None:
    store, _, _ = twin_run
    copy = tmp_path / "copy.sqlite"
    shutil.copy(store, copy)
    import sqlite3

    from taguchi_tune.campaign._records import decode_traces, encode_traces
    with sqlite3.connect(copy) as db:
        (row_id, blob), *_ = db.execute("SELECT id, traces FROM experiment WHERE traces IS "
                                        "NOT NULL AND status = 'done' ORDER BY id").fetchall()
        traces = decode_traces(blob)
        traces["t"] = np.asarray(traces["t"]) * 10.0
        # A program that logged t every 10 ms: tampered into a copy (the store itself keeps
        # finished experiments immutable).
        db.execute("DROP TRIGGER experiment_finished_is_immutable")
        db.execute("UPDATE experiment SET traces = ? WHERE id = ?",
                   (encode_traces(traces), row_id))
    with pytest.raises(InputError, match=r"t steps by 0\.01 s, but the campaign declares "
                                         r"servo_period_s = 0\.001 s"):
        read_traces(copy)
