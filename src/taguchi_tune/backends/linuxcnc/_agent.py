"""The HAL agent: a user-space HAL component that runs the experiments inside a HAL session.

This file is run as a script by the system Python that LinuxCNC's ``hal`` module was built for
(``/usr/bin/python3 _agent.py``), never imported by taguchi-tune: it uses only the standard
library and ``hal``. docs/backends.md (section "LinuxCNC") explains why it exists:

* **Full precision.** Parameters are set with ``hal.set_p(name, repr(value))`` (``strtod`` of
  the shortest round-trip repr: the exact double) and read back with ``hal.get_value`` (the
  double itself), and the command and the log go through the ``streamer`` / ``sampler`` FIFOs
  as binary doubles with ``hal.stream`` -- no 7-digit ``halcmd getp`` nor 6-decimal
  ``halsampler`` text on the way.
* **A watchdog that survives the caller.** It talks to taguchi-tune over a pipe (JSON lines on
  stdin/stdout, arrays as base64 float64). When the pipe closes -- taguchi-tune exited, was
  killed (even ``kill -9``) or crashed -- it stops feeding motion, restores the original
  parameter values, unloads HAL in own mode, deletes the recovery journal and exits. It runs in
  its own session, so a signal to taguchi-tune's process group does not take it down first.

Messages (one JSON object per line; every request gets one reply ``{"ok": true, ...}`` or
``{"ok": false, "error": "..."}``):

``setup``   streamer / sampler instances and stream types, the values to restore, own-mode
            unload command and the journal path.
``get``     ``names`` -> ``{"values": {name: value}}``.
``set``     ``values: {name: value}`` -> sets each, reads each back, fails on any difference.
``run``     streams ``data`` (rows: index, then one absolute command per streamer column) and
            logs every servo period until the last index has been logged, a trip, a timeout or
            an abort; replies with the logged rows.
``close``   restore, leave HAL (and unload it in own mode), delete the journal, exit.
"""

from __future__ import annotations

import base64
import json
import os
import select
import struct
import subprocess
import sys
import time
from typing import Any

import hal  # LinuxCNC's module; present in the system Python of a linuxcnc-uspace install

#: Commanded samples queued in the streamer ahead of the servo thread (in periods): enough to
#: ride out a busy machine (0.2 s at 1 kHz), few enough that an abort stops motion soon.
LEAD = 200


class Agent:
    """One HAL session as seen from taguchi-tune's user-space component."""

    def __init__(self, name: str) -> None:
        self.comp = hal.component(name)
        self.comp.ready()
        self.writer: Any = None
        self.reader: Any = None
        self.restore: dict[str, Any] = {}
        self.unload: list[str] = []
        self.journal = ""
        self.sampler_enable = ""
        self.closed = False

    # --- requests ------------------------------------------------------------------------
    def setup(self, msg: dict[str, Any]) -> dict[str, Any]:
        # As read (int for bit / s32 / u32, float for float), so each is written back as it was.
        self.restore = dict(msg.get("restore", {}))
        self.unload = list(msg.get("unload", []))
        self.journal = msg.get("journal", "")
        if "streamer" not in msg:  # recovery: only values to restore
            return {}
        self.writer = hal.stream(self.comp, hal.streamer_base + int(msg["streamer"]),
                                 msg["streamer_cfg"])
        self.reader = hal.stream(self.comp, hal.sampler_base + int(msg["sampler"]),
                                 msg["sampler_cfg"])
        self.sampler_enable = f"sampler.{int(msg['sampler'])}.enable"
        return {"maxdepth": [self.writer.maxdepth, self.reader.maxdepth]}

    def get(self, msg: dict[str, Any]) -> dict[str, Any]:
        return {"values": {n: _value(hal.get_value(n)) for n in msg["names"]}}

    def set(self, msg: dict[str, Any]) -> dict[str, Any]:
        values = msg["values"]
        for name, value in values.items():
            _set(name, value)
        back = {n: _value(hal.get_value(n)) for n in values}
        wrong = {n: v for n, v in back.items() if float(v) != float(values[n])}
        if wrong:
            raise RuntimeError(f"read back differs: {wrong}")
        return {"values": back}

    def run(self, msg: dict[str, Any]) -> dict[str, Any]:
        ncols = int(msg["ncols"])
        rows = _unpack(msg["data"], ncols)
        last_index = rows[-1][0]
        index_col = int(msg.get("index_col", 0))
        timeout = float(msg["timeout_s"])
        # ["latch", column, axis]: own mode's latch in HAL (it already disabled the pid);
        # ["soft", command column, feedback column, limit, enable pin, axis]: checked here.
        trips: list[list[Any]] = msg.get("trip", [])
        w, r = self.writer, self.reader
        # Commands an aborted or timed-out run left queued play out first: start on an empty
        # queue, so this run's first command is the next one the pid sees.
        waited = time.monotonic()
        while w.depth > 0:
            if time.monotonic() - waited > timeout:
                return {"status": "timeout", "why": f"the streamer queue did not drain in "
                        f"{timeout:g} s (is the servo thread running?)", "rows": "",
                        "ncols": 0, "samplenos": [], "missing": 0, "fed": 0, "elapsed_s": 0.0}
            time.sleep(0.002)
        while r.read() is not None:  # drop what was logged between experiments
            pass
        # The sampler counts the rows it could not queue (FIFO full) in the stream itself.
        overruns0 = r.num_overruns
        _try_set(self.sampler_enable, 1)
        logged: list[tuple[float, ...]] = []
        samplenos: list[int] = []
        status, why = "done", ""
        start = time.monotonic()
        fed = 0
        stop_at = None
        try:
            while True:
                while (fed < len(rows) and stop_at is None and w.writable
                       and w.depth < LEAD):
                    w.write(tuple(rows[fed]))
                    fed += 1
                while True:
                    row = r.read()
                    if row is None:
                        break
                    logged.append(tuple(float(x) for x in row))
                    samplenos.append(int(r.sampleno))
                    if stop_at is None:
                        hit = _tripped(row, trips)
                        if hit:
                            status, why = "tripped", hit
                            # Keep logging briefly so the partial trace shows the trip.
                            stop_at = len(logged) + 50
                if stop_at is not None and len(logged) >= stop_at:
                    break
                if stop_at is None and logged and logged[-1][index_col] == last_index:
                    break
                if time.monotonic() - start > timeout:
                    status = "timeout"
                    why = (f"no end of motion after {timeout:g} s ({len(logged)} of "
                           f"{len(rows)} servo periods logged)")
                    break
                if _parent_says() is not None:
                    status, why = "aborted", "aborted"
                    break
                time.sleep(0.002)
        finally:
            # Idle between experiments so the FIFO does not overflow; a sampler whose enable
            # the user's HAL drives just keeps logging (the next run drops the backlog).
            _try_set(self.sampler_enable, 0)
        data = [x for row in logged for x in row]
        return {"status": status, "why": why, "rows": _pack(data), "ncols": len(logged[0])
                if logged else 0, "samplenos": samplenos[:1] + samplenos[-1:],
                "missing": max(_missing(samplenos), r.num_overruns - overruns0), "fed": fed,
                "elapsed_s": time.monotonic() - start}

    def close(self) -> None:
        """Restore, leave HAL, unload in own mode, drop the journal. Idempotent."""
        if self.closed:
            return
        self.closed = True
        problems = []
        for name, value in self.restore.items():
            try:
                _set(name, value)
            except Exception as exc:  # noqa: BLE001 - restore the others, report this one
                problems.append(f"{name}: {exc}")
        try:
            self.comp.exit()
        except Exception:  # noqa: BLE001,S110 - leaving HAL is best effort
            pass
        if self.unload:
            subprocess.run(self.unload, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, timeout=60, check=False)
            # The socket folder taguchi-tune made for this HAL (see _rtapi.rtapi_env), if empty.
            folder = os.path.dirname(os.environ.get("RTAPI_FIFO_PATH", ""))
            if os.path.basename(folder).startswith("taguchi-tune-rtapi-"):
                try:
                    os.rmdir(folder)
                except OSError:
                    pass
        if self.journal and not problems:
            try:
                os.unlink(self.journal)
            except FileNotFoundError:
                pass
        if problems:
            print("taguchi-tune agent: could not restore " + "; ".join(problems),
                  file=sys.stderr)


def _value(v: Any) -> Any:
    # Floats stay floats; bits (bool) and integers become int, so JSON keeps them apart and a
    # restore writes "1", not "1.0", into a bit pin.
    return float(v) if isinstance(v, float) else int(v)


def _set(name: str, value: Any) -> None:
    text = repr(float(value)) if isinstance(value, float) else str(int(value))
    # hal.set_p returns True when it *failed* (its C code returns `retval != 0`).
    if hal.set_p(name, text):
        raise RuntimeError(f"cannot set {name} to {text}")


def _try_set(name: str, value: Any) -> None:
    try:
        _set(name, value)
    except RuntimeError:
        pass


def _tripped(row: Any, trips: list[list[Any]]) -> str:
    for trip in trips:
        if trip[0] == "latch" and row[trip[1]]:
            return f"axis {trip[2]}: following-error latch tripped"
        if trip[0] == "soft":
            _, c_cmd, c_fb, limit, pin, axis = trip
            error = row[c_cmd] - row[c_fb]
            if abs(error) > limit:
                if pin:
                    _set(pin, 0)
                return f"axis {axis}: following error {error:.6g}"
    return ""


def _missing(samplenos: list[int]) -> int:
    """Logged rows lost between the first and the last (sampler FIFO overruns)."""
    if len(samplenos) < 2:
        return 0
    return (samplenos[-1] - samplenos[0] + 1) - len(samplenos)


def _pack(values: list[float]) -> str:
    return base64.b64encode(struct.pack(f"<{len(values)}d", *values)).decode("ascii")


def _unpack(text: str, ncols: int) -> list[list[float]]:
    raw = base64.b64decode(text)
    flat = struct.unpack(f"<{len(raw) // 8}d", raw)
    return [list(flat[i:i + ncols]) for i in range(0, len(flat), ncols)]


_pending: list[str] = []


def _parent_says() -> str | None:
    """A line from taguchi-tune that arrived during a run (abort), or '' at end of file."""
    ready, _, _ = select.select([sys.stdin], [], [], 0)
    if not ready:
        return None
    line = sys.stdin.readline()
    if line:
        _pending.append(line)
    return line


def _reply(obj: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(obj) + "\n")
    sys.stdout.flush()


def main() -> int:
    """Serve requests from stdin until ``close`` or end of file, then clean up."""
    agent = Agent(sys.argv[1] if len(sys.argv) > 1 else f"taguchi-tune-{os.getpid()}")
    _reply({"ok": True, "pid": os.getpid()})
    try:
        while True:
            line = _pending.pop(0) if _pending else sys.stdin.readline()
            if not line:
                break  # taguchi-tune is gone: clean up below
            msg = json.loads(line)
            op = msg.get("op")
            if op == "close":
                agent.close()
                _reply({"ok": True})
                return 0
            if op == "abort":  # arrived after the run it was meant for had ended
                continue
            try:
                result = getattr(agent, op)(msg)
                _reply({"ok": True, **result})
            except Exception as exc:  # noqa: BLE001 - reported to taguchi-tune
                _reply({"ok": False, "error": f"{type(exc).__name__}: {exc}"})
    except (KeyboardInterrupt, BrokenPipeError):
        pass
    finally:
        agent.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
