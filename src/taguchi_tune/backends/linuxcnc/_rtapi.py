"""The RTAPI environment and the ``halcmd`` / ``halrun`` commands (docs/backends.md, LinuxCNC).

LinuxCNC's user-space RTAPI (``linuxcnc-uspace``) runs HAL in an ``rtapi_app`` daemon that
``halcmd`` starts on the first ``loadrt`` and talks to through a socket. Run as root it needs
``RTAPI_UID`` (the unprivileged uid it drops to) and ``RTAPI_FIFO_PATH`` (a socket path that does
not exist yet, in a folder that uid may write): the backend sets both, so nobody exports them by
hand for ``run`` and ``resume``. ``rtapi_app`` daemonises, so it is never a child of ours; it is
found and stopped by name (``halrun -U``).
"""

from __future__ import annotations

import hashlib
import os
import pwd
import shutil
import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

from taguchi_tune.errors import InputError, RuntimeFailure

__all__ = ["rtapi_env", "halcmd", "unload_command", "rtapi_running", "find_tool",
           "drop_fifo_folder"]

_FOLDER_PREFIX = "taguchi-tune-rtapi-"


def find_tool(name: str) -> str:
    """Absolute path of a LinuxCNC program, or a clear error if LinuxCNC is not installed."""
    path = shutil.which(name) or (f"/usr/bin/{name}" if Path(f"/usr/bin/{name}").exists()
                                  else None)
    if path is None:
        raise InputError(f"{name} not found: install LinuxCNC (Debian: apt-get install "
                         "linuxcnc-uspace)")
    return path


def rtapi_env(state_dir: Path, uid: int | None = None, fifo_path: str | None = None,
              base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment for ``halcmd`` and the agent.

    Parameters
    ----------
    state_dir
        The campaign's state folder: the default socket folder is derived from it, so a
        ``resume`` finds the same socket.
    uid, fifo_path
        Explicit ``RTAPI_UID`` / ``RTAPI_FIFO_PATH`` (options ``rtapi_uid`` / ``rtapi_fifo_path``).
    base
        Environment to extend (default: this process's).
    """
    env = dict(os.environ if base is None else base)
    env.setdefault("HAL_RTMOD_DIR", "/usr/lib/linuxcnc/modules")
    if os.geteuid() != 0:
        if fifo_path:
            env["RTAPI_FIFO_PATH"] = fifo_path
        return env
    if uid is None:
        uid = int(env["RTAPI_UID"]) if env.get("RTAPI_UID") else None
    if uid is None:
        uid = int(env["SUDO_UID"]) if env.get("SUDO_UID") else pwd.getpwnam("nobody").pw_uid
    env["RTAPI_UID"] = str(uid)
    if not fifo_path:
        # Under the temporary folder, not state_dir: the socket must sit in a folder that the
        # unprivileged uid can reach and write, and a campaign folder under /root is neither.
        tag = hashlib.sha256(str(state_dir.resolve()).encode()).hexdigest()[:12]
        folder = Path(tempfile.gettempdir()) / f"{_FOLDER_PREFIX}{tag}"
        folder.mkdir(mode=0o700, exist_ok=True)
        os.chown(folder, uid, -1)
        fifo_path = str(folder / "rtapi.fifo")
    env["RTAPI_FIFO_PATH"] = fifo_path
    return env


def drop_fifo_folder(env: Mapping[str, str]) -> None:
    """Remove the default socket folder :func:`rtapi_env` made, once HAL is gone (if empty)."""
    fifo = env.get("RTAPI_FIFO_PATH")
    if fifo and Path(fifo).parent.name.startswith(_FOLDER_PREFIX):
        try:
            Path(fifo).parent.rmdir()
        except OSError:  # still in use (a socket in it) or already gone
            pass


def halcmd(args: Sequence[str], env: Mapping[str, str], timeout_s: float = 60.0,
           what: str = "") -> str:
    """Run ``halcmd ARGS``; its stdout, or :class:`RuntimeFailure` quoting its last error line."""
    command = [find_tool("halcmd"), *args]
    # Files, not pipes: the first loadrt starts rtapi_app, which daemonises with halcmd's
    # stdout and stderr and would hold a pipe open (and this call waiting) for HAL's lifetime.
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        try:
            done = subprocess.run(command, env=dict(env), stdout=out, stderr=err,
                                  timeout=timeout_s, stdin=subprocess.DEVNULL, check=False)
        except subprocess.TimeoutExpired as exc:
            raise RuntimeFailure(f"halcmd {' '.join(args)} did not return in {timeout_s:g} s"
                                 ) from exc
        out.seek(0)
        err.seek(0)
        stdout, stderr = out.read(), err.read()
    if done.returncode != 0:
        lines = [ln for ln in stderr.splitlines() if ln.strip()
                 and not ln.startswith(("Running with fallback_uid", "Note: Using POSIX"))]
        detail = "; ".join(lines[-3:]) or f"exit status {done.returncode}"
        raise RuntimeFailure(f"{what or 'halcmd ' + ' '.join(args)}: {detail}")
    return stdout


def unload_command() -> list[str]:
    """The command that stops HAL completely (``halrun -U``: stop, unload all, stop RTAPI)."""
    return [find_tool("halrun"), "-U"]


def rtapi_running() -> list[int]:
    """Pids of live ``rtapi_app`` processes (zombies, which hold nothing, are not counted)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        name = stat[stat.find("(") + 1:stat.rfind(")")]
        state = stat[stat.rfind(")") + 2:].split()[0]
        if name == "rtapi_app" and state not in ("Z", "X"):
            pids.append(int(entry.name))
    return pids
