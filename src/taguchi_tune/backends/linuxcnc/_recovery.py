"""One campaign per HAL, and what to undo after a crash: the lock and the journal.

* **The lock** (``lock_file``, one per machine because HAL's shared memory is): an exclusive
  ``flock`` held by taguchi-tune *and* inherited by its agent, so it stays held until the agent
  has finished cleaning up after a crash of taguchi-tune; the kernel drops it when both are gone,
  so a crash never leaves a stale lock. Its text names the journal of the campaign holding it.
* **The journal** (``state_dir/linuxcnc-journal.json``): written before the backend changes
  anything -- the mode, the RTAPI environment, the original value of every parameter it will
  set -- and deleted once everything is undone. A journal that is still there when a backend is
  built (the next ``resume`` after ``kill -9`` of both taguchi-tune and its agent) is replayed:
  own mode unloads HAL, attach mode restores the original values.
"""

from __future__ import annotations

import fcntl
import json
import os
import subprocess
import time
from pathlib import Path
from typing import Any

from taguchi_tune.backends.linuxcnc._rtapi import rtapi_running, unload_command
from taguchi_tune.errors import RuntimeFailure

__all__ = ["HalLock", "Journal", "unload_hal"]

JOURNAL_NAME = "linuxcnc-journal.json"


class HalLock:
    """The machine-wide lock of the HAL (see the module docstring).

    Parameters
    ----------
    path
        The lock file.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.fd: int | None = None

    def acquire(self, journal: Path) -> str:
        """Take the lock for the campaign whose journal is ``journal``.

        Returns
        -------
        str
            The journal path the previous holder left in the lock file ("" if none): the
            caller replays it if it still exists (a campaign that crashed with HAL changed).

        Raises
        ------
        RuntimeFailure
            When another live campaign (or its agent, still cleaning up) holds the HAL.
        """
        try:
            # World-writable: HAL is one per machine, whichever user runs the next campaign.
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        except OSError as exc:
            raise RuntimeFailure(f"cannot open the HAL lock {self.path}: {exc.strerror} (set "
                                 "[backend] lock_file)") from None
        if os.fstat(fd).st_uid == os.geteuid():
            os.fchmod(fd, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read(fd)
            os.close(fd)
            raise RuntimeFailure(
                f"the HAL is in use by another campaign (lock {self.path}, held by pid "
                f"{holder.get('pid', '?')}, journal {holder.get('journal', '?')})") from None
        previous = str(_read(fd).get("journal", ""))
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps({"pid": os.getpid(), "journal": str(journal)}).encode(), 0)
        self.fd = fd
        return previous

    def release(self) -> None:
        """Clear and release the lock (idempotent)."""
        if self.fd is None:
            return
        os.ftruncate(self.fd, 0)
        fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)
        self.fd = None


def _read(fd: int) -> dict[str, Any]:
    try:
        data = json.loads(os.pread(fd, 4096, 0) or b"{}")
    except ValueError:
        return {}
    return data if isinstance(data, dict) else {}


class Journal:
    """The recovery journal of one campaign (see the module docstring).

    Parameters
    ----------
    state_dir
        The campaign's state folder; the journal is ``linuxcnc-journal.json`` in it.
    """

    def __init__(self, state_dir: Path) -> None:
        self.path = Path(state_dir) / JOURNAL_NAME

    def write(self, data: dict[str, Any]) -> None:
        """Replace the journal atomically (a crash mid-write leaves the old one)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(data, indent=1))
        os.replace(tmp, self.path)

    def read(self) -> dict[str, Any] | None:
        """The journal, or ``None`` when there is nothing to undo."""
        try:
            data = json.loads(self.path.read_text())
        except FileNotFoundError:
            return None
        except ValueError:
            return {"mode": "unknown"}
        return data if isinstance(data, dict) else {"mode": "unknown"}

    def remove(self) -> None:
        """Delete it: everything is undone."""
        self.path.unlink(missing_ok=True)


def unload_hal(env: dict[str, str], wait_s: float = 10.0) -> None:
    """Stop HAL completely (``halrun -U``) and wait until no ``rtapi_app`` is left.

    Raises
    ------
    RuntimeFailure
        When an ``rtapi_app`` is still running after ``wait_s``.
    """
    subprocess.run(unload_command(), env=env, stdin=subprocess.DEVNULL,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=60, check=False)
    deadline = time.monotonic() + wait_s
    while rtapi_running():
        if time.monotonic() > deadline:
            raise RuntimeFailure(f"rtapi_app (pid {rtapi_running()}) still running after "
                                 "halrun -U")
        time.sleep(0.05)
