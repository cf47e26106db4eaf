"""Campaign progress on the terminal: a rich progress bar, or plain lines for logs and pipes."""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

from taguchi_tune.campaign.progress import Progress, QuietProgress

__all__ = ["make_progress", "LineProgress", "RichProgress"]


class LineProgress:
    """One line per stage, for logs and pipes (no terminal control characters)."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = stream or sys.stderr
        self._name = ""
        self._t0 = 0.0
        self._total = 0
        self._done = 0

    def stage(self, name: str, total: int, done: int) -> None:  # noqa: D102
        self._name, self._total, self._done, self._t0 = name, total, done, time.perf_counter()

    def advance(self, n: int = 1) -> None:  # noqa: D102
        self._done += n

    def finish(self, message: str) -> None:  # noqa: D102
        dt = time.perf_counter() - self._t0
        print(f"{self._name}: {self._done}/{self._total} experiments, {dt:.1f} s. {message}",
              file=self.stream, flush=True)

    def note(self, message: str) -> None:  # noqa: D102
        print(f"  -> {message}", file=self.stream, flush=True)

    def close(self) -> None:  # noqa: D102
        pass


class RichProgress:
    """A rich progress bar: the stage, runs done of the total, elapsed time and ETA."""

    def __init__(self) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )
        from rich.progress import Progress as _Bar

        self.console = Console(stderr=True)
        self._bar = _Bar(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                         TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                         console=self.console, transient=False)
        self._bar.start()
        self._task: Any = None
        self._name = ""
        self._t0 = 0.0

    def stage(self, name: str, total: int, done: int) -> None:  # noqa: D102
        self._drop()
        self._name, self._t0 = name, time.perf_counter()
        self._task = self._bar.add_task(name, total=total, completed=done)

    def advance(self, n: int = 1) -> None:  # noqa: D102
        if self._task is not None:
            self._bar.advance(self._task, n)

    def finish(self, message: str) -> None:  # noqa: D102
        # A finished stage becomes one static line above the bar; the bar shows the next one.
        if self._task is not None:
            task = self._bar.tasks[-1]
            dt = time.perf_counter() - self._t0
            self._bar.console.print(
                f"{self._name}: {int(task.completed)}/{int(task.total or 0)} experiments, "
                f"{dt:.1f} s. [dim]{message}[/dim]", highlight=False)
        self._drop()

    def _drop(self) -> None:
        if self._task is not None:
            self._bar.remove_task(self._task)
            self._task = None

    def note(self, message: str) -> None:  # noqa: D102
        self._bar.console.print(f"  [bold]->[/bold] {message}", highlight=False)

    def close(self) -> None:  # noqa: D102
        self._bar.stop()


def make_progress(quiet: bool = False, stream: TextIO | None = None) -> Progress:
    """A progress reporter: none when quiet, a bar on a terminal, lines otherwise."""
    if quiet:
        return QuietProgress()
    out = stream or sys.stderr
    if out.isatty():
        return RichProgress()
    return LineProgress(out)
