"""A HAL session for a campaign: own (start, keep, unload) or attach (find, restore).

:class:`HalSession` takes the machine's HAL lock, replays any journal a crashed campaign left,
starts or finds HAL, and starts the agent (``_agent.py``, run by LinuxCNC's Python) through which
every parameter is set and every experiment streamed and logged. :meth:`HalSession.close` asks
the agent to restore and (own mode) unload, then releases the lock; if taguchi-tune dies
instead, the agent does the same on its own when its pipe closes.
"""

from __future__ import annotations

import base64
import json
import os
import select
import signal
import subprocess
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from taguchi_tune.backends.linuxcnc._netlist import Netlist, read_netlist
from taguchi_tune.backends.linuxcnc._options import LinuxCNCOptions
from taguchi_tune.backends.linuxcnc._recovery import HalLock, Journal, unload_hal
from taguchi_tune.backends.linuxcnc._rtapi import (
    drop_fifo_folder,
    find_tool,
    halcmd,
    rtapi_env,
    rtapi_running,
    unload_command,
)
from taguchi_tune.backends.linuxcnc._wiring import Layout, discover, own_additions
from taguchi_tune.errors import InputError, RuntimeFailure

__all__ = ["AgentProcess", "HalSession", "AGENT_PATH"]

AGENT_PATH = Path(__file__).with_name("_agent.py")
_ENV_KEYS = ("RTAPI_UID", "RTAPI_FIFO_PATH", "HAL_RTMOD_DIR")


class AgentError(RuntimeFailure):
    """The agent refused or failed a request."""


class AgentProcess:
    """The agent subprocess and its JSON-lines pipe.

    Parameters
    ----------
    python
        LinuxCNC's Python (the one its ``hal`` module is built for).
    env
        RTAPI environment.
    log
        File that collects the agent's stderr.
    keep_fds
        File descriptors the agent inherits (the HAL lock).
    """

    def __init__(self, python: str, env: dict[str, str], log: Path,
                 keep_fds: tuple[int, ...] = ()) -> None:
        if not Path(python).exists():
            raise InputError(f"python {python!r} not found: it must be the Python that "
                             "LinuxCNC's hal module belongs to (Debian: /usr/bin/python3)")
        log.parent.mkdir(parents=True, exist_ok=True)
        with open(log, "ab") as err:
            # Own session: a signal to taguchi-tune's process group must not kill the agent
            # before it has restored and unloaded.
            self.proc = subprocess.Popen(
                [python, str(AGENT_PATH), f"taguchi-tune-{os.getpid()}"],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err, env=env,
                start_new_session=True, pass_fds=keep_fds)
        self._buffer = b""
        self.log = log
        hello = self.request(None, timeout_s=20.0)
        self.pid = int(hello["pid"])

    def _readline(self, timeout_s: float) -> bytes:
        assert self.proc.stdout is not None
        fd = self.proc.stdout.fileno()
        deadline = time.monotonic() + timeout_s
        while b"\n" not in self._buffer:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError
            ready, _, _ = select.select([fd], [], [], left)
            if ready:
                chunk = os.read(fd, 1 << 20)
                if not chunk:
                    raise AgentError("the HAL agent exited" + self._last_error())
                self._buffer += chunk
        line, _, self._buffer = self._buffer.partition(b"\n")
        return line

    def _last_error(self) -> str:
        try:
            lines = [ln for ln in self.log.read_text(errors="replace").splitlines() if ln.strip()]
        except OSError:
            return ""
        return f" ({lines[-1]})" if lines else ""

    def send(self, msg: dict[str, Any]) -> None:
        """Send a request without waiting for a reply."""
        assert self.proc.stdin is not None
        try:
            self.proc.stdin.write((json.dumps(msg) + "\n").encode())
            self.proc.stdin.flush()
        except (BrokenPipeError, ValueError) as exc:
            raise AgentError("the HAL agent exited" + self._last_error()) from exc

    def request(self, msg: dict[str, Any] | None, timeout_s: float = 30.0) -> dict[str, Any]:
        """Send ``msg`` (``None``: just read) and return the agent's reply.

        Parameters
        ----------
        msg
            The request to the agent, or ``None`` to read the next reply only.
        timeout_s
            How long to wait for the reply.

        Raises
        ------
        AgentError
            When the agent reports an error or exits.
        TimeoutError
            When no reply comes within ``timeout_s``.
        """
        if msg is not None:
            self.send(msg)
        reply = json.loads(self._readline(timeout_s))
        if not reply.get("ok"):
            raise AgentError(str(reply.get("error", "the HAL agent failed")))
        return dict(reply)

    def alive(self) -> bool:
        """Whether the agent still runs."""
        return self.proc.poll() is None

    def kill(self) -> None:
        """Kill the agent (when it no longer answers)."""
        if self.alive():
            os.kill(self.proc.pid, signal.SIGKILL)
        self.proc.wait(timeout=10)


class HalSession:
    """The campaign's HAL (see the module docstring).

    Parameters
    ----------
    options
        The ``[backend]`` table.
    base_dir
        Folder against which relative HAL file paths are resolved.
    state_dir
        The campaign's folder for the journal, the agent log and own mode's added HAL file.
    parameters
        ``{axis: [pid parameter, ...]}`` the campaign will set (attach mode saves and restores
        them).
    dry
        Check only (``taguchi-tune linuxcnc check``): own mode loads and wires the HAL but
        starts no thread; neither mode starts the agent or changes a value.

    Raises
    ------
    InputError
        For a HAL the backend cannot use (missing pins, clashes, no HAL to attach to).
    RuntimeFailure
        When the HAL is held by another campaign or cannot be started.
    """

    def __init__(self, options: LinuxCNCOptions, base_dir: Path, state_dir: Path,
                 parameters: dict[str, list[str]], dry: bool = False) -> None:
        self.options = options
        #: Check only (``taguchi-tune linuxcnc check``): own mode loads and wires the HAL but
        #: never starts its threads; neither mode starts the agent or changes a value.
        self.dry = dry
        self.net: Netlist | None = None
        self.state_dir = Path(state_dir)
        self.state_dir.mkdir(parents=True, exist_ok=True)
        self.env = rtapi_env(self.state_dir, options.rtapi_uid, options.rtapi_fifo_path)
        self.journal = Journal(self.state_dir)
        self.lock = HalLock(options.lock_file)
        self.agent: AgentProcess | None = None
        self.recovered: list[str] = []
        self.hal_files = [str((Path(base_dir) / f).resolve()) for f in options.hal_files]
        self.ini_file = str((Path(base_dir) / options.ini).resolve()) if options.ini else None
        self.restore: dict[str, float] = {}
        self.restore_enable: dict[str, float] = {}
        self._started_hal = False
        previous = self.lock.acquire(self.journal.path)
        try:
            for path in dict.fromkeys([str(self.journal.path), previous]):
                if path and Path(path).exists():
                    self.recovered.append(self._replay(Path(path)))
            if options.mode == "own":
                self.layout = self._start_own(parameters)
            else:
                self.layout = self._start_attach(parameters)
        except BaseException:
            self._abandon()
            raise

    # --- starting -------------------------------------------------------------------------
    def _env_record(self) -> dict[str, str]:
        return {k: self.env[k] for k in _ENV_KEYS if k in self.env}

    def _start_own(self, parameters: dict[str, list[str]]) -> Layout:
        running = rtapi_running()
        if running:
            raise RuntimeFailure(f"a HAL is already running (rtapi_app pid {running[0]}) that "
                                 "this campaign did not start: stop it (halrun -U) or use "
                                 "mode = \"attach\"")
        for f in self.hal_files:
            if not Path(f).is_file():
                raise InputError(f"HAL file {f} not found")
        if self.ini_file is not None and not Path(self.ini_file).is_file():
            raise InputError(f"INI file {self.ini_file} not found")
        # halcmd -i: the HAL's [SECTION]KEY references read the machine's INI, as LinuxCNC's
        # own start-up runs them.
        ini = ["-i", self.ini_file] if self.ini_file else []
        self.journal.write({"mode": "own", "env": self._env_record(), "pid": os.getpid(),
                            "hal_files": self.hal_files})
        self._started_hal = True
        for f in self.hal_files:
            try:
                halcmd([*ini, "-f", f], self.env, what=f"loading {f}")
            except RuntimeFailure as exc:
                raise InputError(str(exc)) from None
        added = self.state_dir / "linuxcnc-added.hal"
        added.write_text(own_additions(read_netlist(self.env), self.options))
        halcmd(["-f", str(added)], self.env, what=f"loading {added}")
        if not self.dry:
            halcmd(["start"], self.env)
        net = self.net = read_netlist(self.env)
        layout = discover(net, self.options, 0, 0)
        self._attach_pins(net, parameters)  # every tuned parameter exists and is settable
        if not self.dry:
            self._start_agent(layout, {}, unload=unload_command())
        return layout

    def _start_attach(self, parameters: dict[str, list[str]]) -> Layout:
        if not rtapi_running():
            raise InputError("attach mode: no HAL is running; start your HAL first (or use "
                             "mode = \"own\")")
        net = self.net = read_netlist(self.env)
        layout = discover(net, self.options, self.options.streamer, self.options.sampler)
        names = self._attach_pins(net, parameters)
        if self.dry:
            for axis, ax in self.options.axes.items():
                if ax.pin("enable") in names:
                    self.restore_enable[axis] = 1.0
            return layout
        self.agent = self._spawn()
        originals = self.agent.request({"op": "get", "names": names})["values"]
        # The journal holds the originals before anything is changed: a crash from here on
        # is undone by the agent, or by the next construction if the agent died too.
        self.journal.write({"mode": "attach", "env": self._env_record(), "pid": os.getpid(),
                            "restore": originals})
        self._start_agent(layout, originals, unload=[])
        for axis, ax in self.options.axes.items():
            if ax.pin("enable") in originals:
                self.restore_enable[axis] = originals[ax.pin("enable")]
        return layout

    def _attach_pins(self, net: Netlist, parameters: dict[str, list[str]]) -> list[str]:
        names = []
        for axis, params in parameters.items():
            ax = self.options.axes[axis]
            for param in params:
                name = f"{ax.pid}.{param}"
                if not net.has_pin(name) and name not in net.params:
                    raise InputError(f"axis {axis}: {name} not found in the HAL")
                if not net.settable(name):
                    raise InputError(f"axis {axis}: {name} is connected to signal "
                                     f"{net.pin_signal[name]}; the backend can only set it "
                                     "when it is not")
                names.append(name)
            enable = ax.pin("enable")
            if not net.has_pin(enable):
                raise InputError(f"axis {axis}: {enable} not found in the HAL")
            if net.settable(enable):  # else the HAL drives it: no soft trip can clear it
                names.append(enable)
        return names

    def _spawn(self) -> AgentProcess:
        keep = (self.lock.fd,) if self.lock.fd is not None else ()
        return AgentProcess(self.options.python, self.env, self.state_dir / "linuxcnc-agent.log",
                            keep)

    def _start_agent(self, layout: Layout, restore: dict[str, float],
                     unload: list[str]) -> None:
        if self.agent is None:
            self.agent = self._spawn()
        self.restore = dict(restore)
        self.agent.request({"op": "setup", "streamer": layout.streamer,
                            "sampler": layout.sampler, "streamer_cfg": layout.streamer_cfg,
                            "sampler_cfg": layout.sampler_cfg, "restore": restore,
                            "unload": unload, "journal": str(self.journal.path)})

    # --- recovery -------------------------------------------------------------------------
    def _replay(self, path: Path) -> str:
        """Undo what a crashed campaign left (its journal at ``path``); say what was done."""
        data = Journal(path.parent).read() or {}
        env = {**self.env, **data.get("env", {})}
        if data.get("mode") == "attach" and data.get("restore") and rtapi_running():
            agent = AgentProcess(self.options.python, env, self.state_dir / "linuxcnc-agent.log")
            agent.request({"op": "setup", "restore": data["restore"]})
            agent.request({"op": "close"}, timeout_s=60)
            agent.proc.wait(timeout=10)
            Path(path).unlink(missing_ok=True)
            return f"restored {len(data['restore'])} values left changed by pid {data.get('pid')}"
        if data.get("mode") == "own" and rtapi_running():
            unload_hal(env)
            Path(path).unlink(missing_ok=True)
            return f"unloaded the HAL left running by pid {data.get('pid')}"
        Path(path).unlink(missing_ok=True)
        return "nothing left to undo"

    # --- running --------------------------------------------------------------------------
    def get(self, names: list[str]) -> dict[str, float]:
        """Values of pins / parameters at full precision."""
        return dict(self._agent().request({"op": "get", "names": names})["values"])

    def set(self, values: Mapping[str, float]) -> dict[str, float]:
        """Set values, read them back exactly (raises :class:`AgentError` on a difference)."""
        return dict(self._agent().request({"op": "set", "values": values})["values"])

    def run(self, rows: NDArray[np.float64], timeout_s: float,
            trips: list[list[Any]]) -> tuple[dict[str, Any], NDArray[np.float64]]:
        """Stream ``rows`` (index, commands) and return the agent's reply and the logged rows.

        A ``KeyboardInterrupt`` (SIGINT, or SIGTERM turned into one by the backend) during the
        run aborts the motion before it propagates.

        Parameters
        ----------
        rows
            One row per servo period: the sample index, then every streamer column.
        timeout_s
            The agent gives up (status ``"timeout"``) after this long.
        trips
            Trip checks for the agent (see ``_agent.py``).
        """
        agent = self._agent()
        data = base64.b64encode(np.ascontiguousarray(rows, dtype="<f8").tobytes()).decode()
        agent.send({"op": "run", "data": data, "ncols": int(rows.shape[1]),
                    "timeout_s": timeout_s, "trip": trips, "index_col": self.layout.index})
        try:
            reply = agent.request(None, timeout_s=timeout_s + 30.0)
        except TimeoutError:
            # The agent itself is wedged: undo without it (journal), the session is over.
            self._abandon()
            raise RuntimeFailure(f"the HAL agent did not answer within {timeout_s + 30:g} s; "
                                 "the HAL session was stopped and its changes undone") from None
        except KeyboardInterrupt:
            agent.send({"op": "abort"})
            try:
                agent.request(None, timeout_s=10.0)
            except (TimeoutError, AgentError):
                pass
            raise
        ncols = int(reply["ncols"]) or len(self.layout.sampler_cfg)
        logged = np.frombuffer(base64.b64decode(reply.pop("rows")), dtype="<f8")
        return reply, logged.reshape(-1, ncols)

    def _agent(self) -> AgentProcess:
        if self.agent is None or not self.agent.alive():
            raise RuntimeFailure("the HAL session is closed")
        return self.agent

    # --- closing --------------------------------------------------------------------------
    def close(self) -> None:
        """Restore, unload (own mode), delete the journal, release the lock. Idempotent."""
        try:
            if self.agent is not None and self.agent.alive():
                try:
                    self.agent.request({"op": "close"}, timeout_s=60)
                    self.agent.proc.wait(timeout=30)
                except (TimeoutError, AgentError, subprocess.TimeoutExpired):
                    self.agent.kill()
            self._abandon()
        finally:
            self.lock.release()
            drop_fifo_folder(self.env)  # only if empty: a live HAL's socket keeps it

    def _abandon(self) -> None:
        """Undo without the agent (it is gone or never started), then release the lock."""
        try:
            if self.agent is not None and self.agent.alive():
                self.agent.kill()
            if self.journal.read() is not None:
                self._replay(self.journal.path)
            if self._started_hal and rtapi_running():
                unload_hal(self.env)
        finally:
            self.lock.release()

    def describe_hal(self) -> list[list[str]]:
        """Details for the report: HAL files, thread period, streams."""
        rows = [["HAL mode", self.options.mode]]
        if self.hal_files:
            rows.append(["HAL files", ", ".join(self.hal_files)])
        if self.ini_file:
            rows.append(["INI file", self.ini_file])
        rows.append(["servo thread", f"{self.options.thread} ({self.layout.period_ns} ns)"])
        rows.append(["streams", f"streamer.{self.layout.streamer} (cfg "
                     f"{self.layout.streamer_cfg}), sampler.{self.layout.sampler} (cfg "
                     f"{self.layout.sampler_cfg})"])
        rows.append(["halcmd", find_tool("halcmd")])
        return rows
