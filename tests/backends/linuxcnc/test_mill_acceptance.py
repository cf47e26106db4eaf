"""A machine builder's mill, end to end: gains in the INI, the HAL reads them, tune, write back.

``mill/`` is a user-style LinuxCNC setup, written as a machine builder writes one (not around
this code): ``mill.ini`` with the gains in ``[JOINT_0]`` and its limits, ``mill.hal`` that loads
the pid and a simulated velocity-mode axis from stock HAL components (drive gain and offset,
velocity-loop lag, 10 um backlash in the nut, a 1 um scale) and reads the gains with
``setp pid.x.Pgain [JOINT_0]P``; ``x-attach.hal`` is the attach-mode recipe of
docs/backends.md. Own mode and attach mode, ``check``, ``status``, ``report``, ``apply --ini``
(the INI afterwards loads with ``halcmd -i`` and gives the tuned values) and the Python API,
with no traceback anywhere.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

import taguchi_tune as tt
from taguchi_tune.backends.linuxcnc._rtapi import drop_fifo_folder, rtapi_env, rtapi_running

MILL = Path(__file__).with_name("mill")
DOCS = Path(__file__).resolve().parents[3] / "docs" / "backends.md"


def _cli(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    done = subprocess.run([sys.executable, "-m", "taguchi_tune", *args], capture_output=True,
                          text=True, timeout=300, cwd=cwd)
    assert "Traceback" not in done.stderr, done.stderr
    return done


@pytest.fixture
def mill(tmp_path: Path) -> Path:
    """A copy of the mill's files (apply writes into it)."""
    folder = tmp_path / "mill"
    shutil.copytree(MILL, folder)
    return folder


def _getp(env: dict[str, str], *names: str) -> dict[str, float]:
    out = {}
    for name in names:
        text = subprocess.run(["halcmd", "getp", name], env=env, capture_output=True,
                              text=True, check=True).stdout.strip()
        out[name] = float(text)
    return out


def _ini_gains(folder: Path, ini: str) -> dict[str, float]:
    """Load mill.hal with ``halcmd -i INI`` (LinuxCNC's own substitution) and read the gains."""
    env = rtapi_env(folder / "load-check")
    try:
        # Not into pipes: rtapi_app, started by the first loadrt, keeps halcmd's output open.
        subprocess.run(["halcmd", "-i", ini, "-f", "mill.hal"], cwd=folder, env=env,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
        return _getp(env, "pid.x.Pgain", "pid.x.FF1")
    finally:
        subprocess.run(["halrun", "-U"], env=env, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, check=False)
        drop_fifo_folder(env)


def _apply_refuses_a_gain_without_an_ini_key_and_writes_nothing(mill: Path) -> None:
    other = mill / "other"
    other.mkdir()
    (other / "machine.hal").write_text((mill / "mill.hal").read_text().replace(
        "setp pid.x.FF1       [JOINT_0]FF1", "setp pid.x.FF1 0.9"))
    (other / "machine.ini").write_text((mill / "mill.ini").read_text().replace(
        "HALFILE = mill.hal", "HALFILE = machine.hal"))
    before = sorted(p.name for p in other.iterdir())
    text = (other / "machine.ini").read_text()
    # The campaign's own HAL says FF1 = [JOINT_0]FF1, but this INI's HAL sets a number.
    refused = _cli("apply", "own.sqlite", "--ini", "other/machine.ini", cwd=mill)
    assert refused.returncode == 2
    assert refused.stderr.splitlines() == [
        "taguchi-tune apply: error: pid.x.FF1 (axis X) has no INI key: no `setp pid.x.FF1 "
        "[JOINT_n]KEY` line in the HAL files and no backend.axes.X.ini_keys; give one with "
        "--map pid.x.FF1=[JOINT_n]KEY"]
    assert sorted(p.name for p in other.iterdir()) == before
    assert (other / "machine.ini").read_text() == text
    mapped = _cli("apply", "own.sqlite", "--ini", "other/machine.ini",
                  "--map", "pid.x.FF1=[JOINT_0]FF1", "--dry-run", cwd=mill)
    # (this INI is a copy of the one apply already wrote: the diff is empty, the mapping found)
    assert mapped.returncode == 0 and "2 gains, not written (--dry-run)" in mapped.stderr


def test_own_mode_from_the_ini_and_back(mill: Path) -> None:
    check = _cli("linuxcnc", "check", "campaign.toml", cwd=mill)
    assert check.returncode == 0, check.stderr
    assert "Pgain <- [JOINT_0]P, FF1 <- [JOINT_0]FF1" in check.stdout
    assert not rtapi_running()  # check loaded the HAL without starting it, and unloaded it

    run = _cli("run", "campaign.toml", "--store", "own.sqlite", "--quiet", cwd=mill)
    assert run.returncode == 0, run.stderr
    assert "warning" not in run.stderr  # the INI's FERROR limits the following error
    result = tt.resume(mill / "own.sqlite")  # the Python API on the finished store
    assert result.complete
    # The starting gains are the INI's (P = 20, FF1 = 0.9), read through the HAL's setp lines.
    assert result.axes["X"].initial_gains == {"Pgain": 20.0, "FF1": 0.9}
    final = result.final_gains["X"]
    assert result.to_pandas().shape[0] == len(result.experiments)

    status = _cli("status", "own.sqlite", cwd=mill)
    assert status.returncode == 0 and "waits for rest before each move: mean" in status.stdout
    report = _cli("report", "own.sqlite", "-o", "own.html", cwd=mill)
    assert report.returncode == 0, report.stderr
    assert "[JOINT_0]" not in report.stderr

    original = (mill / "mill.ini").read_bytes()
    dry = _cli("apply", "own.sqlite", "--ini", "mill.ini", "--dry-run", cwd=mill)
    assert dry.returncode == 0, dry.stderr
    assert (mill / "mill.ini").read_bytes() == original
    assert not list(mill.glob("mill.ini.*.bak"))
    changed = {ln[1:] for ln in dry.stdout.splitlines()
               if ln[:1] in "+-" and not ln.startswith(("---", "+++"))}
    assert changed <= {"P = 20", "FF1 = 0.9", f"P = {final['Pgain']:g}",
                       f"FF1 = {final['FF1']:g}"}

    wrote = _cli("apply", "own.sqlite", "--ini", "mill.ini", cwd=mill)
    assert wrote.returncode == 0, wrote.stderr
    assert wrote.stdout == dry.stdout
    backups = list(mill.glob("mill.ini.*.bak"))
    assert len(backups) == 1 and backups[0].read_bytes() == original
    old, new = original.decode().splitlines(), (mill / "mill.ini").read_text().splitlines()
    assert len(old) == len(new)
    assert [o for o, n in zip(old, new, strict=True) if o != n] == \
        [ln for ln in old if ln in ("P = 20", "FF1 = 0.9") and ln not in new]
    assert _ini_gains(mill, "mill.ini") == {"pid.x.Pgain": final["Pgain"],
                                            "pid.x.FF1": final["FF1"]}

    hal = _cli("apply", "own.sqlite", "--hal", cwd=mill)
    assert hal.stdout.splitlines() == [f"setp pid.x.Pgain {final['Pgain']:g}",
                                       f"setp pid.x.FF1 {final['FF1']:g}"]
    _apply_refuses_a_gain_without_an_ini_key_and_writes_nothing(mill)


def _recipe() -> tuple[str, list[str]]:
    """The attach recipe of docs/backends.md: its x-attach.hal and the root commands."""
    text = DOCS.read_text()
    start = text.index("### Attach mode: a recipe")
    blocks = re.findall(r"```\n(.*?)```", text[start:], flags=re.S)
    hal, commands = blocks[0], blocks[1].splitlines()
    root = commands[commands.index(next(c for c in commands if c.startswith("# as root"))) + 1:]
    return hal, root[:root.index(next(c for c in root if c.startswith("sleep"))) + 1]


def _code(text: str) -> list[str]:
    lines = (ln.split("#", 1)[0].strip() for ln in text.splitlines())
    return [" ".join(ln.split()) for ln in lines if ln]


@pytest.fixture
def attached(mill: Path) -> Iterator[dict[str, str]]:
    """The mill's tuning HAL started as docs/backends.md says, as root; stopped after."""
    hal, commands = _recipe()
    assert _code(hal) == _code((mill / "x-attach.hal").read_text())  # the doc's HAL is tested
    assert commands[-1].endswith("&")
    shell = subprocess.Popen(["bash", "-c", "\n".join([*commands, "wait"])], cwd=mill,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                             start_new_session=True)
    env = {**os.environ, "RTAPI_UID": "65534", "RTAPI_FIFO_PATH": "/tmp/tt-rtapi/fifo"}
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            shown = subprocess.run(["halcmd", "-s", "show", "thread"], env=env,
                                   capture_output=True, text=True, check=False).stdout
            if "sampler.0" in shown:
                break
            time.sleep(0.2)
        else:
            pytest.fail("the recipe's HAL did not come up")
        yield env
    finally:
        subprocess.run(["halrun", "-U"], env=env, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, check=False)
        os.killpg(shell.pid, signal.SIGTERM)  # the recipe's bash, its sleep and halrun
        shell.wait(timeout=20)


def test_attach_mode_on_the_documented_recipe(mill: Path, attached: dict[str, str]) -> None:
    check = _cli("linuxcnc", "check", "campaign-attach.toml", cwd=mill)
    assert check.returncode == 0, check.stderr
    text = (mill / "campaign-attach.toml").read_text()
    (mill / "wrong-pid.toml").write_text(text.replace('pid = "pid.x"', 'pid = "pid.y"').replace(
        'initial = "ini"', "initial = {Pgain = 20.0, FF1 = 0.9}"))
    wrong = _cli("run", "wrong-pid.toml", "--store", "w.sqlite", cwd=mill)
    assert wrong.returncode == 2
    assert wrong.stderr.strip() == ("taguchi-tune run: error: wrong-pid.toml, line 14, key "
                                    "'backend.axes.X.pid': axis X: no pid pid.y in the HAL "
                                    "(pid instances: pid.x)")
    (mill / "misspelt.toml").write_text(text.replace(
        "stroke = 2.0", 'stroke = 2.0\nvelocity_pin = "carriage.x.inn"'))
    misspelt = _cli("run", "misspelt.toml", "--store", "m.sqlite", cwd=mill)
    assert misspelt.returncode == 2
    assert "key 'backend.axes.X.velocity_pin': axis X: velocity pin carriage.x.inn not found" \
        in misspelt.stderr
    assert not (mill / "m.sqlite").exists() and not (mill / "w.sqlite").exists()

    # The campaign names no rtapi_fifo_path: attach finds the HAL through its shared memory.
    result = tt.tune(mill / "campaign-attach.toml", store=mill / "attach.sqlite")
    assert result.complete
    assert result.axes["X"].initial_gains == {"Pgain": 20.0, "FF1": 0.9}
    # Every tuned value is back as the HAL had it.
    assert _getp(attached, "pid.x.Pgain", "pid.x.FF1") == {"pid.x.Pgain": 20.0,
                                                           "pid.x.FF1": 0.9}
    status = _cli("status", "attach.sqlite", cwd=mill)
    assert status.returncode == 0, status.stderr
    report = _cli("report", "attach.sqlite", "-o", "attach.md", cwd=mill)
    assert report.returncode == 0, report.stderr
    assert "| Waiting for rest | mean" in (mill / "attach.md").read_text()


def test_a_baseline_that_trips_at_one_feedrate(mill: Path) -> None:
    # The INI's gains (P = 20, FF1 = 0.9) hold 1200 and 3000 mm/min (max errors about 0.22
    # and 0.48 mm) but not 6000 (about 0.53 mm) under a 0.505 mm limit.
    text = (mill / "campaign.toml").read_text() + "\n[safety]\nfollowing_error_limit = 0.505\n"
    (mill / "trips.toml").write_text(text)
    run = _cli("run", "trips.toml", "--store", "trips.sqlite", "--quiet", cwd=mill)
    assert run.returncode == 0, run.stderr
    # The start is scored with the trip penalty, and the run that tripped is named.
    assert "penalised (trip penalty, docs/campaigns.md), 1 of 3 tripped: feedrate 6000 mm/min" \
        in run.stdout
    status = _cli("status", "trips.sqlite", cwd=mill)
    assert status.returncode == 0, status.stderr
    assert "penalised" in status.stdout and "6000" in status.stdout
    report = _cli("report", "trips.sqlite", "-o", "t.html", cwd=mill)
    assert report.returncode == 0, report.stderr
    page = (mill / "t.html").read_text()
    assert "(penalised)" in page and "following error (mm)" in page
    result = tt.resume(mill / "trips.sqlite")
    assert result.complete
    x = result.axes["X"]
    assert math.isfinite(x.sn_initial) and x.sn_final > x.sn_initial
