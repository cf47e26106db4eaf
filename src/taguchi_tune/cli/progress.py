"""Campaign progress on the terminal: a rich progress bar, or plain lines for logs and pipes."""

from __future__ import annotations

import sys
import time
from typing import Any, TextIO

from taguchi_tune.campaign.progress import Progress, QuietProgress

__all__ = ["CampaignPace", "make_progress", "LineProgress", "RichProgress"]


class CampaignPace:
    """The whole campaign's progress and time left, from what the engine reports.

    The experiments a stage finds done in the store (a resumed campaign replays its stages)
    count as finished but not as measured time; the pace is the wall time of this process per
    experiment it ran (motion and overhead: analysis, bookkeeping, moves between runs), so the
    time left is ``(budget - finished) * pace`` (docs/campaigns.md, "Progress and time left").

    Parameters
    ----------
    budget
        The most experiments the campaign runs
        (:func:`taguchi_tune.campaign.eta.experiment_budget`), ``None`` when unknown.
    clock
        Seconds, monotonic (injected by tests).
    """

    def __init__(self, budget: int | None, clock: Any = time.perf_counter) -> None:
        self.budget = budget
        self._clock = clock
        self.finished = 0
        self.ran = 0
        self._t0: float | None = None

    def stage(self, done: int) -> None:
        """A stage starts with ``done`` experiments already in the store."""
        self.finished += done
        if self._t0 is None:
            self._t0 = self._clock()

    def advance(self, n: int) -> None:
        """``n`` more experiments ran."""
        self.finished += n
        self.ran += n

    def remaining_s(self) -> float | None:
        """Seconds left at most (``None`` before the first experiment ran here)."""
        from taguchi_tune.campaign.eta import remaining_s

        if not self.ran or self._t0 is None:
            return None
        return remaining_s(self.budget, self.finished, (self._clock() - self._t0) / self.ran)

    def text(self) -> str:
        """``campaign 45/123 at most, about 3 min 20 s left`` (empty without a budget)."""
        from taguchi_tune.report._format import duration

        if not self.budget:
            return ""
        left = self.remaining_s()
        tail = f", at most {duration(left)} left" if left is not None else ""
        return f"campaign {self.finished}/{self.budget} experiments at most{tail}"


class LineProgress:
    """One line per stage, for logs and pipes (no terminal control characters)."""

    def __init__(self, stream: TextIO | None = None, budget: int | None = None) -> None:
        self.stream = stream or sys.stderr
        self.pace = CampaignPace(budget)
        self._name = ""
        self._t0 = 0.0
        self._total = 0
        self._done = 0

    def stage(self, name: str, total: int, done: int) -> None:  # noqa: D102
        self._name, self._total, self._done, self._t0 = name, total, done, time.perf_counter()
        self.pace.stage(done)

    def advance(self, n: int = 1) -> None:  # noqa: D102
        self._done += n
        self.pace.advance(n)

    def finish(self, message: str) -> None:  # noqa: D102
        dt = time.perf_counter() - self._t0
        pace = self.pace.text()
        print(f"{self._name}: {self._done}/{self._total} experiments, {dt:.1f} s. {message}"
              + (f" [{pace}]" if pace else ""), file=self.stream, flush=True)

    def note(self, message: str) -> None:  # noqa: D102
        print(f"  -> {message}", file=self.stream, flush=True)

    def close(self) -> None:  # noqa: D102
        pass


class RichProgress:
    """A rich progress bar: the stage, runs done of the total, elapsed time and ETA."""

    def __init__(self, budget: int | None = None) -> None:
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
        self.pace = CampaignPace(budget)

    def _label(self) -> str:
        from rich.markup import escape

        pace = self.pace.text()
        name = escape(self._name)
        return f"{name} [dim]({escape(pace)})[/dim]" if pace else name

    def stage(self, name: str, total: int, done: int) -> None:  # noqa: D102
        self._drop()
        self._name, self._t0 = name, time.perf_counter()
        self.pace.stage(done)
        self._task = self._bar.add_task(self._label(), total=total, completed=done)

    def advance(self, n: int = 1) -> None:  # noqa: D102
        self.pace.advance(n)
        if self._task is not None:
            self._bar.update(self._task, advance=n, description=self._label())

    def finish(self, message: str) -> None:  # noqa: D102
        # A finished stage becomes one static line above the bar; the bar shows the next one.
        if self._task is not None:
            task = self._bar.tasks[-1]
            dt = time.perf_counter() - self._t0
            pace = self.pace.text()
            from rich.markup import escape

            tail = escape(message + (f" ({pace})" if pace else ""))
            self._bar.console.print(
                f"{escape(self._name)}: {int(task.completed)}/{int(task.total or 0)} "
                f"experiments, {dt:.1f} s. [dim]{tail}[/dim]", highlight=False)
        self._drop()

    def _drop(self) -> None:
        if self._task is not None:
            self._bar.remove_task(self._task)
            self._task = None

    def note(self, message: str) -> None:  # noqa: D102
        # A note quotes the user's own words and keys ("[backend] servo_traces"): shown as
        # written, never read as rich markup.
        from rich.markup import escape

        self._bar.console.print(f"  [bold]->[/bold] {escape(message)}", highlight=False)

    def close(self) -> None:  # noqa: D102
        self._bar.stop()


def make_progress(quiet: bool = False, stream: TextIO | None = None,
                  budget: int | None = None) -> Progress:
    """A progress reporter: none when quiet, a bar on a terminal, lines otherwise; with the
    campaign's experiment ``budget``, each also says how far the campaign is and the time
    left at most (:class:`CampaignPace`)."""
    if quiet:
        return QuietProgress()
    out = stream or sys.stderr
    if out.isatty():
        return RichProgress(budget)
    return LineProgress(out, budget)
