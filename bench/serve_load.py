"""Does watching a campaign slow it down? 20 live pages on one running campaign (target: <= 5 %).

``python bench/serve_load.py --json [--clients 20] [--pairs 3] [--campaign paper|...]``
runs the same simulator campaign (the packaged paper campaign, 927 experiments; its Design of
Experiment I only, 369; or ``small``, one axis with ``--stages`` L9 stages) with
``taguchi-tune run`` again and again, alternately alone and while
``taguchi-tune serve`` watches its folder with ``--clients`` clients that behave as the live
page does: each loads the page, keeps its event stream open and fetches the report part
whenever an event says it changed. The time compared is the campaign's own ``elapsed_s``
(the engine's working time, without the interpreter's start), and the ratio is taken in the
same run: median with clients / median alone. On a machine shared with other jobs that ratio
is noise, so the CPU the server process spent while each watched campaign ran - until the
campaign released its store (the writer's lock): what the server builds from the finished
campaign after that slows nothing - is measured too, against
the campaign process's own: ``cpu_ratio = 1 + server CPU / campaign CPU``, the slowdown of a
campaign that keeps the machine busy by itself. After each watched run the benchmark waits
until the server is idle again (``server_after_s``), so its work on the finished campaign
overlaps neither the next run alone nor the next watched one. It prints ``{"alone_s": [...],
"watched_s": [...], "ratio": ..., "server_cpu_s": [...], "campaign_cpu_s": [...],
"cpu_ratio": ..., "cpu_ratio_median": ..., "target": 1.05, "events": ...,
"report_fetches": ..., "server": {...}}``; ``server`` is the watch's own account (reads,
builds, the longest time it held the store open).
"""

from __future__ import annotations

import argparse
import fcntl
import http.client
import json
import os
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

CLI = [sys.executable, "-m", "taguchi_tune"]

#: The one-axis campaign: the M5 example (Design of Experiment I alone), its stages and seed
#: the benchmark's.
M5_EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "eclipse_m5.toml"


def _small(stages: int) -> str:
    """``examples/eclipse_m5.toml`` with ``stages`` stages, under the benchmark's name and seed."""
    text = M5_EXAMPLE.read_text()
    for old, new in (('name = "Eclipse M5"', 'name = "bench M5"'), ("seed = 7", "seed = 11"),
                     ("max_stages = 3", f"max_stages = {stages}")):
        if old not in text:
            raise SystemExit(f"{M5_EXAMPLE} no longer has {old!r}")
        text = text.replace(old, new)
    return text


class Client(threading.Thread):
    """One browser: the page, then its event stream, fetching the report part on change."""

    def __init__(self, port: int, name: str, stop: threading.Event) -> None:
        super().__init__(daemon=True)
        self.port, self.name, self.stop = port, name, stop
        self.events = self.fetches = 0
        self.error = ""

    def _get(self, path: str) -> bytes:
        conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=60)
        try:
            conn.request("GET", path)
            return conn.getresponse().read()
        finally:
            conn.close()

    def run(self) -> None:
        try:
            page = self._get(f"/c/{self.name}")
            conn = http.client.HTTPConnection("127.0.0.1", self.port, timeout=60)
            conn.request("GET", f"/events/c/{self.name}")
            response = conn.getresponse()
            found = re.search(rb'data-report-version="(\d+)"', page)  # as /live.js does
            shown = int(found.group(1)) if found else None
            while not self.stop.is_set():
                line = response.fp.readline()
                if not line:
                    break
                if line.startswith(b"data: "):
                    self.events += 1
                    report = json.loads(line[6:]).get("report")
                    if report != shown:
                        shown = report
                        self._get(f"/api/c/{self.name}/report?v={report}")
                        self.fetches += 1
            conn.close()
        except OSError as exc:
            self.error = str(exc)


def _cpu_of(pid: int) -> float:
    """User + system CPU seconds of a running process (Linux ``/proc``)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _writer_gone(lock: Path) -> bool:
    """Whether no campaign holds the store's writer lock (the file is gone, or not held
    exclusively); a moment's shared lock, as any reader takes."""
    try:
        fd = os.open(lock, os.O_RDONLY)
    except FileNotFoundError:
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        return True
    except BlockingIOError:
        return False
    finally:
        os.close(fd)


def _cpu_while_writing(store: Path, server: int, proc: subprocess.Popen[str], out: list[float]
                       ) -> None:
    """The server's CPU seconds when the campaign releases its store (appended to ``out``):
    its work on the finished campaign, once the campaign has stopped writing, slows nothing."""
    lock = Path(f"{store}.lock")
    while not lock.exists() and proc.poll() is None:
        time.sleep(0.005)
    while not _writer_gone(lock) and proc.poll() is None:
        time.sleep(0.01)
    out.append(_cpu_of(server))


def _busy(pid: int) -> bool:
    """Whether a thread of process ``pid`` is running or waiting for a core (state R): a
    starved server spends no CPU but is not idle."""
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            if (task / "stat").read_text().rsplit(")", 1)[1].split()[0] == "R":
                return True
        except OSError:
            continue
    return False


def _settle(pid: int, quiet_s: float = 1.0, limit_s: float = 300.0) -> float:
    """Wait until every thread of process ``pid`` has slept for ``quiet_s`` (the server
    drawing the finished campaign's report, which must not overlap the next run); the
    seconds waited."""
    t0 = time.monotonic()
    quiet_since = t0
    while time.monotonic() - t0 < limit_s:
        time.sleep(0.05)
        if _busy(pid):
            quiet_since = time.monotonic()
        elif time.monotonic() - quiet_since >= quiet_s:
            break
    return time.monotonic() - t0


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _run(folder: Path, index: int, clients: int, port: int | None, server: int | None = None
         ) -> tuple[float, list[Client], float]:
    """One campaign run (watched when ``port`` is given); its ``elapsed_s``, the clients, and
    the CPU seconds the ``server`` process spent while the campaign process ran."""
    store = folder / f"run{index}.sqlite"
    cpu0 = _cpu_of(server) if server is not None else 0.0
    proc = subprocess.Popen([*CLI, "run", str(folder / "bench.toml"), "--store", str(store),
                             "--json"], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                            text=True)
    released: list[float] = []
    timer = None
    if server is not None:
        timer = threading.Thread(target=_cpu_while_writing, args=(store, server, proc, released),
                                 daemon=True)
        timer.start()
    started: list[Client] = []
    stop = threading.Event()
    if port is not None:
        while not store.exists() and proc.poll() is None:
            time.sleep(0.01)
        started = [Client(port, store.name, stop) for _ in range(clients)]
        for c in started:
            c.start()
    out, _ = proc.communicate(timeout=600)
    if timer is not None:
        timer.join(10)
    cpu = (released[0] if released else _cpu_of(server)) - cpu0 if server is not None else 0.0
    stop.set()
    if proc.returncode != 0:
        raise SystemExit(f"the campaign failed (exit {proc.returncode})")
    return float(json.loads(out)["elapsed_s"]), started, cpu


def _paper(doe2: bool) -> str:
    from importlib import resources

    text = (resources.files("taguchi_tune.campaign") / "data" / "eclipse_paper.toml").read_text()
    return text if doe2 else text.replace("[doe2]\nenabled = true", "[doe2]\nenabled = false")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clients", type=int, default=20)
    parser.add_argument("--pairs", type=int, default=3, help="runs alone and watched, each")
    parser.add_argument("--stages", type=int, default=4, help="stages of the small campaign")
    parser.add_argument("--campaign", choices=("paper", "paper-doe1", "small"), default="paper",
                        help="the packaged paper campaign (927 experiments), its Design of "
                        "Experiment I only (369), or the one-axis campaign")
    parser.add_argument("--json", action="store_true", help="print JSON only")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        text = _small(args.stages) if args.campaign == "small" else _paper(args.campaign == "paper")
        (folder / "bench.toml").write_text(text)
        _run(folder, 0, 0, None)  # warm: numba's cache, the file system
        server = subprocess.Popen([*CLI, "serve", str(folder), "--port", "0"],
                                  stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True)
        try:
            assert server.stderr is not None
            match = re.search(r"http://127\.0\.0\.1:(\d+)/", server.stderr.readline())
            if match is None:
                raise SystemExit("the server did not start")
            port = int(match.group(1))
            alone: list[float] = []
            watched: list[float] = []
            clients: list[Client] = []
            server_cpu: list[float] = []
            campaign_cpu: list[float] = []
            client_cpu: list[float] = []  # this process: the 20 clients (browsers elsewhere)
            settled: list[float] = []  # the server's work after each watched run
            for i in range(args.pairs):
                alone.append(_run(folder, 2 * i + 1, 0, None)[0])
                child0, self0 = _children_cpu(), time.process_time()
                seconds, started, cpu = _run(folder, 2 * i + 2, args.clients, port,
                                             server.pid)
                server_cpu.append(cpu)
                campaign_cpu.append(_children_cpu() - child0)
                client_cpu.append(time.process_time() - self0)
                for c in started:  # the streams end with the server's next event or keep-alive
                    c.join(10)
                # The server notices closed streams at its next keep-alive (5 s); until then
                # it may build the finished campaign's last state, which must end first.
                time.sleep(6.0)
                settled.append(_settle(server.pid))
                watched.append(seconds)
                clients += started
            conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
            conn.request("GET", f"/api/c/run{2 * args.pairs}.sqlite")
            stats = json.loads(conn.getresponse().read())["stats"]
            conn.close()
        finally:
            server.terminate()
            try:
                server.wait(60)
            except subprocess.TimeoutExpired:  # a build in progress: its result is not needed
                server.kill()
                server.wait()
        ratio = statistics.median(watched) / statistics.median(alone)
        result = {"clients": args.clients, "campaign": args.campaign,
                  "alone_s": [round(v, 3) for v in alone],
                  "watched_s": [round(v, 3) for v in watched], "ratio": round(ratio, 4),
                  "target": 1.05,
                  # The CPU the server spent while the watched runs ran against the campaign's
                  # own: on a machine busy with the campaign alone, the slowdown is at most
                  # that share (a measure the load of other jobs does not blur).
                  "server_cpu_s": [round(v, 3) for v in server_cpu],
                  "campaign_cpu_s": [round(v, 3) for v in campaign_cpu],
                  "cpu_ratio": round(1 + sum(server_cpu) / sum(campaign_cpu), 4),
                  # The same per run, median: the first watched run also pays the server's
                  # one-off start (matplotlib and the report imported at its first page).
                  "cpu_ratio_median": round(1 + statistics.median(
                      s / c for s, c in zip(server_cpu, campaign_cpu, strict=True)), 4),
                  "clients_cpu_s": [round(v, 3) for v in client_cpu],
                  "events": sum(c.events for c in clients),
                  "report_fetches": sum(c.fetches for c in clients),
                  "client_errors": sorted({c.error for c in clients if c.error}),
                  "server_after_s": [round(v, 1) for v in settled],
                  "server": stats, "load_average": os.getloadavg()[0]}
    print(json.dumps(result) if args.json else "\n".join(f"{k}: {v}" for k, v in result.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
