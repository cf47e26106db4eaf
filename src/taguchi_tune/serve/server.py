"""Serving the application with uvicorn on a socket bound first (so port 0 picks a free one
and the address can be printed before the first request)."""

from __future__ import annotations

import ipaddress
import os
import socket
from collections.abc import Callable
from typing import Any

from taguchi_tune.errors import InputError, RuntimeFailure
from taguchi_tune.serve.watch import DUTY

__all__ = ["DEFAULT_PORT", "is_loopback", "listen", "make_server", "serve", "address"]

#: The port ``taguchi-tune serve`` listens on unless told otherwise.
DEFAULT_PORT = 8765


def is_loopback(host: str) -> bool:
    """Whether ``host`` is reachable from this machine only (127.0.0.0/8, ::1, localhost)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def listen(host: str, port: int) -> socket.socket:
    """A listening TCP socket on ``host:port``.

    Raises
    ------
    InputError
        A port outside 0-65535 or a host that is not an address of this machine.
    RuntimeFailure
        When the port is taken.
    """
    if not 0 <= port <= 65535:
        raise InputError(f"--port {port}: a port is 0-65535 (0: any free port)")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM,
                                   flags=socket.AI_PASSIVE)
    except socket.gaierror as exc:
        raise InputError(f"--host {host}: not an address of this machine ({exc.strerror})"
                         ) from None
    family, kind, proto, _, address = infos[0]
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
        sock.listen(128)
    except OSError as exc:
        sock.close()
        if exc.errno in (98, 48):  # EADDRINUSE on Linux / macOS
            raise RuntimeFailure(f"cannot listen on {host}:{port}: the port is in use; choose "
                                 "another with --port") from None
        raise InputError(f"cannot listen on {host}:{port}: {exc.strerror}") from None
    sock.set_inheritable(False)
    return sock


def make_server(path: str | os.PathLike[str], sock: socket.socket, *, poll_s: float = 0.5,
                duty: float = DUTY, report_s: float = 10.0) -> Any:
    """The uvicorn server of the stores under ``path`` on ``sock`` (``.run(sockets=[sock])``
    serves; setting ``.should_exit`` stops it). ``poll_s``, ``duty`` and ``report_s``: see
    :class:`taguchi_tune.serve.watch.CampaignWatch`."""
    try:
        import uvicorn
    except ImportError:
        raise RuntimeFailure("taguchi-tune serve needs uvicorn and starlette: pip install "
                             "'taguchi-tune[serve]'") from None
    from taguchi_tune.serve.app import create_app

    host = sock.getsockname()[0]
    made: list[Any] = []
    app = create_app(str(path), host=host, poll_s=poll_s, duty=duty, report_s=report_s,
                     stopping=lambda: bool(made and made[0].should_exit))
    config = uvicorn.Config(app, log_level="warning", access_log=False, lifespan="on",
                            timeout_graceful_shutdown=3, server_header=False)
    made.append(uvicorn.Server(config))
    return made[0]


def address(sock: socket.socket) -> str:
    """``http://host:port/`` of a listening socket."""
    host, port = sock.getsockname()[:2]
    shown = f"[{host}]" if ":" in host else host
    return f"http://{shown}:{port}/"


def serve(path: str | os.PathLike[str], sock: socket.socket, *,
          on_ready: Callable[[str], None] | None = None, poll_s: float = 0.5,
          duty: float = DUTY) -> None:
    """Serve the stores under ``path`` on ``sock`` until interrupted (Ctrl-C, SIGTERM).

    Parameters
    ----------
    path
        A store or a folder of stores.
    sock
        From :func:`listen`.
    on_ready
        Called with the server's address (``http://host:port/``) before serving.
    poll_s, duty
        See :class:`taguchi_tune.serve.watch.CampaignWatch`.
    """
    server = make_server(path, sock, poll_s=poll_s, duty=duty)
    if on_ready is not None:
        on_ready(address(sock))
    server.run(sockets=[sock])
