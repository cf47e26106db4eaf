"""A live-view server in this process, and raw HTTP requests to it (for the tests)."""

from __future__ import annotations

import http.client
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


@contextmanager
def live_server(path: Path, **options: Any) -> Iterator[tuple[str, int]]:
    """``taguchi-tune serve PATH`` in this process; yields ``(host, port)``."""
    from taguchi_tune.serve.server import listen, make_server

    sock = listen("127.0.0.1", 0)
    server = make_server(path, sock, **options)
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 20
    while not server.started:
        assert time.monotonic() < deadline, "the server did not start"
        time.sleep(0.02)
    try:
        yield sock.getsockname()[:2]
    finally:
        server.should_exit = True
        thread.join(10)
        sock.close()


def get(address: tuple[str, int], raw_path: str, host: str | None = None,
        method: str = "GET") -> tuple[int, dict[str, str], str]:
    """One request with ``raw_path`` sent exactly as given (no client-side normalising)."""
    conn = http.client.HTTPConnection(*address, timeout=30)
    try:
        conn.putrequest(method, raw_path, skip_host=True, skip_accept_encoding=True)
        conn.putheader("Host", host or f"{address[0]}:{address[1]}")
        conn.endheaders()
        response = conn.getresponse()
        body = response.read().decode("utf-8", "replace")
        return response.status, {k.lower(): v for k, v in response.getheaders()}, body
    finally:
        conn.close()
