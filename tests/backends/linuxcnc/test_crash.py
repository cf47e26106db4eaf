"""kill -9, SIGTERM and the one-campaign-per-HAL lock, with real processes and real HAL."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from hal_helpers import UserHal, backend, request, spawn_runner

from taguchi_tune.backends.linuxcnc._rtapi import rtapi_running
from taguchi_tune.errors import RuntimeFailure


def _read(proc: subprocess.Popen[str]) -> dict[str, object]:
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line, "the runner exited early"
    return dict(json.loads(line))


def _wait(condition: object, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():  # type: ignore[operator]
            return True
        time.sleep(0.05)
    return False


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except FileNotFoundError:
        return False


def test_kill_9_of_taguchi_tune_leaves_no_hal(tmp_path: Path) -> None:
    proc = spawn_runner(tmp_path, "own")
    agent = int(_read(proc)["agent"])  # type: ignore[call-overload]
    assert rtapi_running()
    time.sleep(0.5)  # mid-move
    proc.kill()
    proc.wait()
    # The agent sees its pipe close: it stops feeding motion, unloads HAL, drops the journal.
    assert _wait(lambda: not rtapi_running()), "rtapi_app left running after kill -9"
    assert _wait(lambda: not _alive(agent))
    assert not (tmp_path / "state" / "linuxcnc-journal.json").exists()
    # ... and the lock is free: the next campaign starts at once.
    b = backend(tmp_path)
    b.close()


def test_kill_9_of_both_is_cleaned_up_by_the_next_backend(tmp_path: Path) -> None:
    proc = spawn_runner(tmp_path, "own")
    agent = int(_read(proc)["agent"])  # type: ignore[call-overload]
    os.kill(agent, signal.SIGKILL)
    proc.kill()
    proc.wait()
    assert _wait(lambda: not _alive(agent))
    assert rtapi_running(), "nobody was left to unload HAL"
    assert (tmp_path / "state" / "linuxcnc-journal.json").exists()
    b = backend(tmp_path)  # the same state folder, as `resume` would
    try:
        assert any("unloaded the HAL left running" in v for k, v in b.describe()["details"]
                   if k == "recovered")
        assert b.run_batch([request()])[0].status == "done"
    finally:
        b.close()
    assert not rtapi_running()


def test_attach_kill_9_of_both_restores_on_the_next_backend(tmp_path: Path,
                                                            user_hal: UserHal) -> None:
    proc = spawn_runner(tmp_path, "attach")
    agent = int(_read(proc)["agent"])  # type: ignore[call-overload]
    assert _read(proc) == {"i": 0, "status": "done"}
    # The runner's second move starts: its gains are set (halcmd prints 7 digits).
    assert _wait(lambda: user_hal.getp("pid.x.Pgain") == "34")
    os.kill(agent, signal.SIGKILL)
    proc.kill()
    proc.wait()
    assert _wait(lambda: not _alive(agent))
    assert user_hal.getp("pid.x.Pgain") != "20"
    b = backend(tmp_path, "attach")
    try:
        assert user_hal.getp("pid.x.Pgain") == "20"
        assert user_hal.getp("pid.x.FF1") == "0.9"
        assert b.session.get(["pid.x.FF1"])["pid.x.FF1"] == 0.9
    finally:
        b.close()
    assert rtapi_running(), "attach mode never unloads the user's HAL"


def test_attach_kill_9_of_taguchi_tune_restores_at_once(tmp_path: Path,
                                                       user_hal: UserHal) -> None:
    proc = spawn_runner(tmp_path, "attach")
    _read(proc)
    assert _wait(lambda: user_hal.getp("pid.x.Pgain") == "33")  # the first move runs
    proc.kill()
    proc.wait()
    assert _wait(lambda: user_hal.getp("pid.x.Pgain") == "20")
    assert _wait(lambda: not (tmp_path / "state" / "linuxcnc-journal.json").exists())


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_and_sigint_stop_restore_and_unload(tmp_path: Path, sig: int) -> None:
    proc = spawn_runner(tmp_path, "own")
    _read(proc)
    time.sleep(0.5)
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=30)
    assert '{"closed": true}' not in out  # interrupted, not finished
    # Both arrive as KeyboardInterrupt (the backend turns SIGTERM into one), so the run is
    # aborted and the backend closed in-process: Python then exits "by SIGINT".
    assert proc.returncode == -signal.SIGINT
    assert not rtapi_running()
    assert not (tmp_path / "state" / "linuxcnc-journal.json").exists()


def test_one_campaign_per_hal(tmp_path: Path) -> None:
    b = backend(tmp_path)
    try:
        with pytest.raises(RuntimeFailure, match="the HAL is in use by another campaign"):
            backend(tmp_path, state="other")
    finally:
        b.close()


def test_own_mode_refuses_a_hal_it_did_not_start(tmp_path: Path, user_hal: UserHal) -> None:
    with pytest.raises(RuntimeFailure, match="a HAL is already running"):
        backend(tmp_path)
    assert rtapi_running(), "the user's HAL is left alone"
