"""What the engine tells the user while it runs: the protocol, and silence.

The terminal renderings (a rich progress bar, plain lines for logs) live in
:mod:`taguchi_tune.cli.progress`; the library never prints."""

from __future__ import annotations

from typing import Protocol

__all__ = ["Progress", "QuietProgress"]


class Progress(Protocol):
    """What the engine tells the user while it runs."""

    def stage(self, name: str, total: int, done: int) -> None:
        """A stage starts with ``total`` experiments, ``done`` of them already in the store."""

    def advance(self, n: int = 1) -> None:
        """``n`` more experiments of the current stage finished."""

    def finish(self, message: str) -> None:
        """The current stage finished; ``message`` says what came of it."""

    def note(self, message: str) -> None:
        """A decision worth a line of its own (the stage's outcome, the next windows)."""

    def close(self) -> None:
        """The campaign ended (or stopped)."""


class QuietProgress:
    """Says nothing."""

    def stage(self, name: str, total: int, done: int) -> None:  # noqa: D102
        pass

    def advance(self, n: int = 1) -> None:  # noqa: D102
        pass

    def finish(self, message: str) -> None:  # noqa: D102
        pass

    def note(self, message: str) -> None:  # noqa: D102
        pass

    def close(self) -> None:  # noqa: D102
        pass
