"""How far a campaign is and when it will end: the experiment budget and the time left.

A staged strategy decides its next stage from the last one, so the number of experiments a
campaign will run is known only as an upper bound before it ends: every study running to its
``max_stages`` (the Taguchi strategy) or spending its whole ``budget`` (the peers). The time
per experiment is measured from the store's timestamps (docs/store.md): the *motion* is the
time some experiment was running (the union of the ``started_at .. finished_at`` intervals,
so parallel simulator lanes are not counted twice), the *overhead* is the time between them
(analysis, bookkeeping, a machine moving back to its start). Gaps longer than
:data:`PAUSE_S` are a stopped campaign waiting for ``resume``, not overhead. The estimate is
therefore an upper bound too: a campaign that stops early ends sooner (docs/campaigns.md,
"Progress and time left").
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from taguchi_tune.campaign.config import CampaignConfig

__all__ = ["PAUSE_S", "Estimate", "estimate", "experiment_budget", "remaining_s"]

#: A gap between experiments longer than this is a pause (the campaign stopped), not overhead.
PAUSE_S = 600.0


@dataclass(frozen=True)
class Estimate:
    """Progress of a campaign and its time left.

    Attributes
    ----------
    finished
        Stored experiments that finished (done, failed or tripped).
    budget
        The most experiments the campaign runs (``None`` for a strategy without a budget).
    motion_s, overhead_s
        Measured seconds of motion and of overhead per finished experiment (``None`` before
        the first one finished).
    remaining_s
        Seconds left at most, ``(budget - finished) * (motion_s + overhead_s)``; ``None``
        while either is unknown, 0 for a complete campaign.
    """

    finished: int
    budget: int | None
    motion_s: float | None
    overhead_s: float | None
    remaining_s: float | None

    def to_dict(self) -> dict[str, Any]:
        """The ``eta`` document of ``status --json`` (docs/design.md section 5)."""
        return {"finished": self.finished, "budget": self.budget,
                "motion_s_per_experiment": self.motion_s,
                "overhead_s_per_experiment": self.overhead_s, "remaining_s": self.remaining_s}


def _strategy_budget(strategy: Any, n_noise: int) -> int | None:
    from taguchi_tune.tuning.peers import PeerStrategy
    from taguchi_tune.tuning.taguchi import TaguchiStrategy

    if isinstance(strategy, TaguchiStrategy):
        # Each stage: the array's rows, then the confirmation's candidates (the additive
        # optimum or its vertex, both with vertex = "both", plus the interaction optimum).
        confirmations = (2 if strategy.vertex == "both" else 1) + (1 if strategy.interactions
                                                                   else 0)
        return strategy.max_stages * (strategy.array.runs + confirmations) * n_noise
    if isinstance(strategy, PeerStrategy):
        return int(strategy.options.budget // n_noise) * n_noise
    if getattr(strategy, "name", "") == "measure":  # a baseline-only study
        return 0
    return None


def experiment_budget(config: CampaignConfig) -> int | None:
    """The most stored experiments the campaign can run (baselines included, shared ones once).

    ``None`` when one of its strategies has no known bound.
    """
    from taguchi_tune.campaign.procedure import PROCEDURE

    # Every phase's studies, each opened from no earlier results: the windows' sizes count,
    # not their centres.
    studies = [study for phase in PROCEDURE if phase.enabled(config)
               for study in phase.studies(config, {})]
    total = 0
    baselines: set[str] = set()
    for study in studies:
        n_noise = len(study.spec.noise_levels)
        if study.baseline_key not in baselines:
            baselines.add(study.baseline_key)
            total += n_noise
        part = _strategy_budget(study.strategy, n_noise)
        if part is None:
            return None
        total += part
    return total


def motion_and_overhead(spans: Iterable[tuple[str, str]]) -> tuple[float, float, int]:
    """Total motion and overhead (seconds) of finished experiments, and their number.

    ``spans`` are ``(started_at, finished_at)`` ISO timestamps. Overlapping runs (a batch on
    parallel lanes) count once; gaps over :data:`PAUSE_S` count as neither.
    """
    intervals = sorted((datetime.fromisoformat(s), datetime.fromisoformat(f))
                       for s, f in spans)
    if not intervals:
        return 0.0, 0.0, 0
    motion = overhead = 0.0
    start, end = intervals[0]
    for s, f in intervals[1:]:
        if s <= end:
            end = max(end, f)
            continue
        motion += (end - start).total_seconds()
        gap = (s - end).total_seconds()
        if gap <= PAUSE_S:
            overhead += gap
        start, end = s, f
    motion += (end - start).total_seconds()
    return motion, overhead, len(intervals)


def remaining_s(budget: int | None, finished: int, per_experiment_s: float | None
                ) -> float | None:
    """Seconds left at most: the experiments left of the budget at the measured pace."""
    if budget is None or per_experiment_s is None:
        return None
    return max(budget - finished, 0) * per_experiment_s


def estimate(budget: int | None, records: Sequence[Any], complete: bool = False) -> Estimate:
    """The :class:`Estimate` of a campaign from its stored experiment records.

    Parameters
    ----------
    budget
        From :func:`experiment_budget`.
    records
        :class:`~taguchi_tune.campaign.store.ExperimentRecord` objects (``started_at``,
        ``finished_at``, ``finished``).
    complete
        The campaign ended: nothing is left, whatever the budget said.
    """
    finished = [r for r in records if r.finished]
    spans = [(r.started_at, r.finished_at) for r in finished if r.started_at and r.finished_at]
    motion, overhead, n = motion_and_overhead(spans)
    per_motion = motion / n if n else None
    per_overhead = overhead / n if n else None
    if complete:
        left: float | None = 0.0
    else:
        left = remaining_s(budget, len(finished), None if per_motion is None or
                           per_overhead is None else per_motion + per_overhead)
    return Estimate(len(finished), budget, per_motion, per_overhead, left)
