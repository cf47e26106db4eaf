"""``taguchi-tune serve PATH``: the live view of running campaigns in the browser."""

from __future__ import annotations

import argparse
import sys

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``serve`` command."""
    from taguchi_tune.serve.server import DEFAULT_PORT

    p = sub.add_parser(
        "serve", help="watch campaigns live in the browser (read-only)",
        description="Serve a live view of the campaign stores under PATH: a list of the "
        "campaigns and one page per campaign that updates as experiments land. It only "
        "reads the stores and never holds them long, so campaigns run and resume as usual.",
        epilog="The server listens on 127.0.0.1 (this machine only) unless --host says "
        "otherwise; it has no login, so any other address lets everyone who reaches it read "
        "the campaigns.")
    p.add_argument("path", help="a campaign store (.sqlite) or a folder of stores")
    p.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help=f"TCP port (default {DEFAULT_PORT}; 0: any free port)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1; 0.0.0.0: every interface)")
    p.set_defaults(handler=_serve)


def _serve(args: argparse.Namespace) -> int:
    import os

    from taguchi_tune.campaign import _schema
    from taguchi_tune.errors import InputError
    from taguchi_tune.io.names import terminal_text
    from taguchi_tune.serve.server import is_loopback, listen, serve

    path = str(args.path)
    if not os.path.exists(path):
        raise InputError(f"{path} does not exist (give a campaign store or a folder of stores)")
    if os.path.isfile(path):
        _schema.check_header(path)  # a file that is not a store: one line, exit 2
    sock = listen(args.host, args.port)
    try:
        # A viewer must not take a core from the campaign it watches (docs/report.md).
        os.nice(10)
    except OSError:
        pass
    if not is_loopback(args.host):
        print(f"taguchi-tune serve: warning: listening on {terminal_text(args.host)}: anyone "
              "who can reach this machine can read these campaigns (there is no login); use "
              "the default --host 127.0.0.1 unless that is meant", file=sys.stderr)

    def ready(url: str) -> None:
        print(f"taguchi-tune serve: {terminal_text(path)} at {url} (Ctrl-C stops)",
              file=sys.stderr, flush=True)

    try:
        serve(path, sock, on_ready=ready)
    finally:
        sock.close()
    return 0
