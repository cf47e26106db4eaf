"""The ``taguchi-tune`` command line: thin, it parses, calls the library and maps errors.

Each command lives in its own module of this package and provides ``register(subparsers)``,
which adds its parser and sets ``handler`` to a function ``(args) -> int``. Exit codes: 0 success,
2 bad usage or input (:class:`~taguchi_tune.errors.InputError`), 1 failure while running. A legal
but extreme value (:class:`~taguchi_tune.errors.ExtremeValueWarning`) is one ``warning:`` line
on stderr and changes no exit code.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import signal
import sqlite3
import sys
import threading
import warnings
from collections.abc import Iterator, Sequence
from typing import TextIO

from taguchi_tune import __version__
from taguchi_tune.errors import (
    ExtremeValueWarning,
    InputError,
    TaguchiTuneError,
    describe_os_error,
)

__all__ = ["main", "build_parser"]

# Command modules, in the order `--help` lists them.
_COMMAND_MODULES = [
    "arrays",
    "design",
    "analyze",
    "simulate",
    "campaign",
    "report",
    "demo",
    "compare",
    "serve",
    "twin",
    "linuxcnc",
]


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser with every available command registered."""
    parser = argparse.ArgumentParser(
        prog="taguchi-tune",
        description="Robust gain tuning of multi-axis servo systems with the Taguchi method.",
    )
    parser.add_argument("--version", action="version", version=f"taguchi-tune {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMAND_MODULES:
        try:
            module = importlib.import_module(f"taguchi_tune.cli.{name}")
        except ModuleNotFoundError as exc:  # a command whose module is not written yet
            if exc.name == f"taguchi_tune.cli.{name}":
                continue
            raise
        module.register(sub)
    return parser


class Terminated(BaseException):
    """SIGTERM arrived: unwind (backends stop motion, restore gains, unload) and exit 143."""


def _terminate(signum: int, frame: object) -> None:
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = getattr(args, "handler", None)
    if handler is None:
        parser.print_help()
        return 2
    if threading.current_thread() is threading.main_thread():
        # Like Ctrl-C, a SIGTERM unwinds through every ``finally``: a backend driving a machine
        # stops it and puts its parameters back before the process ends.
        signal.signal(signal.SIGTERM, _terminate)
    try:
        with _warning_lines(args.command):
            return int(handler(args) or 0)
    except InputError as exc:
        return _fail(args.command, "error", _with_hint(exc), 2)
    except TaguchiTuneError as exc:
        return _fail(args.command, "failed", _with_hint(exc), 1)
    except OSError as exc:  # the one place where file-system errors become a line and a code
        if isinstance(exc, BrokenPipeError):
            return 0
        message, code = describe_os_error(exc)
        return _fail(args.command, "error" if code == 2 else "failed", message, code)
    except sqlite3.OperationalError as exc:  # locked, I/O error, disk full while reading a store
        return _fail(args.command, "failed", f"store: {exc}", 1)
    except sqlite3.DatabaseError as exc:  # a damaged store, found while reading it
        return _fail(args.command, "error", f"the store is damaged: {exc}", 2)
    except KeyboardInterrupt:
        print(f"taguchi-tune {args.command}: interrupted", file=sys.stderr)
        return 130
    except Terminated:
        print(f"taguchi-tune {args.command}: terminated", file=sys.stderr)
        return 143


@contextlib.contextmanager
def _warning_lines(command: str) -> Iterator[None]:
    """Print each warning once, as one escaped line on stderr (never Python's raw form).

    A legal-but-extreme value (:class:`ExtremeValueWarning`) is the user's to know; any other
    warning (a library's) is told the same way, without the source file and line of the
    library that raised it, and with its control characters escaped.
    """
    from taguchi_tune.io.names import terminal_text

    seen: set[str] = set()

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
             file: TextIO | None = None, line: str | None = None) -> None:
        text = terminal_text(" ".join(str(message).split()))
        if not issubclass(category, ExtremeValueWarning):
            text = f"{category.__name__}: {text}"
        if text not in seen:
            seen.add(text)
            print(f"taguchi-tune {command}: warning: {text}", file=sys.stderr)

    with warnings.catch_warnings():
        warnings.simplefilter("always", ExtremeValueWarning)
        warnings.showwarning = show
        yield


def _with_hint(exc: TaguchiTuneError) -> str:
    # The library says what is wrong; the command line adds what to type about it.
    return f"{exc}; {exc.hint}" if exc.hint else str(exc)


def _fail(command: str, label: str, message: str, code: int) -> int:
    # Exactly one line, whatever the message holds, and no control character for the terminal.
    from taguchi_tune.io.names import terminal_text

    line = terminal_text(" ".join(message.split()))
    print(f"taguchi-tune {command}: {label}: {line}", file=sys.stderr)
    return code
