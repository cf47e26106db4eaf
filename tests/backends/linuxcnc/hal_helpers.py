"""Helpers and fixtures for the LinuxCNC backend tests: real HAL sessions of linuxcnc-uspace.

These tests start LinuxCNC's own ``rtapi_app`` and components; they never skip (``.ci/run``
installs ``linuxcnc-uspace`` from ``.ci/apt-packages``). HAL's shared memory is one per
machine, so every test checks that it found no HAL and left none.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from taguchi_tune.backends.base import ExperimentRequest
from taguchi_tune.backends.linuxcnc import LinuxCNCBackend, LinuxCNCOptions
from taguchi_tune.backends.linuxcnc._rtapi import drop_fifo_folder, rtapi_env, rtapi_running
from taguchi_tune.backends.registry import BackendContext
from taguchi_tune.control.factors import Factor

EXAMPLES = Path(__file__).resolve().parents[3] / "examples" / "linuxcnc"
RUNNER = Path(__file__).with_name("runner.py")

FACTORS = (
    Factor("Pgain", integer=False, lower=0.0, upper=200.0, resolution=0.001),
    Factor("Igain", integer=False, lower=0.0, upper=500.0),
    Factor("FF1", integer=False, lower=0.0, upper=1.5),
    Factor("maxerrorI", integer=False, lower=0.0, upper=10.0),
)


def _unload_all() -> None:
    env = rtapi_env(Path("/tmp"))
    subprocess.run(["halrun", "-U"], env=env, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, check=False)


#: HAL is one per machine: test sessions running at the same time (two checkouts, parallel CI
#: jobs) take turns, one test at a time, through this lock.
TEST_LOCK = Path(tempfile.gettempdir()) / "taguchi-tune-hal-tests.lock"


@contextlib.contextmanager
def _hal_turn(timeout_s: float = 600.0) -> Iterator[None]:
    fd = os.open(TEST_LOCK, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    pytest.fail(f"another test session held {TEST_LOCK} for {timeout_s:g} s")
                time.sleep(0.1)
        yield
    finally:
        os.close(fd)


@pytest.fixture(autouse=True)
def no_hal_left() -> Iterator[None]:
    """Fail a test that finds a HAL running, or leaves one (then clean up for the next)."""
    if shutil.which("halcmd") is None:
        pytest.fail("LinuxCNC is not installed: apt-get install linuxcnc-uspace "
                    "(listed in .ci/apt-packages)")
    with _hal_turn():
        assert not rtapi_running(), "a HAL (rtapi_app) was already running before the test"
        yield
        deadline = time.monotonic() + 5
        while rtapi_running() and time.monotonic() < deadline:
            time.sleep(0.05)
        left = rtapi_running()
        if left:
            _unload_all()
            pytest.fail(f"the test left rtapi_app running (pid {left})")


def options(tmp_path: Path, mode: str = "own", **kw: Any) -> LinuxCNCOptions:
    """Options for the simulated axis (or ``axes=`` given), short fast moves."""
    table: dict[str, Any] = {
        "kind": "linuxcnc", "mode": mode, "lock_file": str(tmp_path / "hal.lock"),
        "axes": {"X": {"pid": "pid.x", "stroke": 5.0}}, "dwell_s": 0.05,
        "acceleration": 2000.0,
    }
    if mode == "own":
        table["hal_files"] = ["axis.hal"]
    table.update(kw)
    return LinuxCNCOptions.model_validate(table)


def context(state_dir: Path) -> BackendContext:
    """Context with the LinuxCNC factors and the examples folder as base."""
    return BackendContext(base_dir=EXAMPLES, state_dir=state_dir, factors=FACTORS)


def backend(tmp_path: Path, mode: str = "own", state: str = "state",
            **kw: Any) -> LinuxCNCBackend:
    """A backend on a fresh state folder under ``tmp_path``."""
    return LinuxCNCBackend(options(tmp_path, mode, **kw), context(tmp_path / state))


def request(key: str = "k", feedrate: float = 6000.0, axes: tuple[str, ...] = ("X",),
            mode: str = "axis", safety: dict[str, float] | None = None,
            **gains: float) -> ExperimentRequest:
    """One experiment with the same gains on every axis."""
    g = {"Pgain": 40.0, "FF1": 1.0, **gains}
    return ExperimentRequest(key=key, axes=axes, gains={a: dict(g) for a in axes},
                             noise={"feedrate": feedrate}, mode=mode,  # type: ignore[arg-type]
                             safety=safety or {})


class UserHal:
    """A HAL started the way a user starts theirs: ``halcmd -f FILE`` then ``halcmd start``."""

    def __init__(self, hal_file: Path, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.env = rtapi_env(folder)  # the user's own RTAPI socket, not the backend's
        for args in (["-f", str(hal_file)], ["start"]):
            with open(folder / "halcmd.log", "a") as log:
                subprocess.run(["halcmd", *args], env=self.env, stdout=log, stderr=log,
                               stdin=subprocess.DEVNULL, check=True)

    def getp(self, name: str) -> str:
        """A value as ``halcmd getp`` prints it (text)."""
        return subprocess.run(["halcmd", "getp", name], env=self.env, capture_output=True,
                              text=True, check=True).stdout.strip()

    def halcmd(self, *args: str) -> None:
        """Run a halcmd command in the user's HAL."""
        subprocess.run(["halcmd", *args], env=self.env, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, check=True)

    def stop(self) -> None:
        """The user stops their HAL."""
        subprocess.run(["halrun", "-U"], env=self.env, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, check=False)
        drop_fifo_folder(self.env)


@pytest.fixture
def user_hal(tmp_path: Path) -> Iterator[UserHal]:
    """The simulated axis as a user's running HAL with a streamer and a sampler."""
    hal = UserHal(EXAMPLES / "attach-axis.hal", tmp_path / "user")
    yield hal
    hal.stop()


def spawn_runner(tmp_path: Path, mode: str, state: str = "state",
                 moves: int = 5) -> subprocess.Popen[str]:
    """A separate taguchi-tune process running the backend (``runner.py``)."""
    return subprocess.Popen(
        [sys.executable, str(RUNNER), mode, str(tmp_path / state), str(tmp_path / "hal.lock"),
         str(moves)], stdout=subprocess.PIPE, text=True)
