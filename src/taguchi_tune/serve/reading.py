"""One look at a store: what the live view needs, read in one brief read-only open.

The store's reader protocol (docs/store.md) holds a shared lock on ``F.sqlite.lock`` for as
long as a read-only store is open and no writer runs, and a writer that starts meanwhile waits
for it. So everything is read here in one go - the campaign row, the stages, the experiments
without their traces, the counts and the traces of the latest experiment - and the store is
closed before anything is drawn; the time it was open is kept (``held_s``) and measured by the
tests and the benchmark. While a writer runs no lock is taken at all (SQLite's WAL readers
never block a writer).

Damage never stops the read: each part that cannot be decoded is named in ``damage`` and the
parts that can are kept, so a damaged or half-written store still shows what it holds.
"""

from __future__ import annotations

import sqlite3
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from taguchi_tune.campaign._records import CampaignRecord, ExperimentRecord, StageRecord
from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.errors import TaguchiTuneError

__all__ = ["Look", "look"]


@dataclass(frozen=True)
class Look:
    """What one read of a store found.

    Attributes
    ----------
    path
        The store file read.
    campaign, stages, experiments, counts
        The campaign row, stages (index order), experiments (stage, then plan order; no
        traces) and experiments by status; ``None`` / empty where they could not be read.
    latest, latest_traces
        The experiment that finished last and stored traces, and those traces.
    writer
        Whether a writer held the store while it was read (the campaign is being run).
    error
        Why the store could not be opened at all (not a store, gone, unreadable).
    damage
        One message per part that could not be read (the store's own wording).
    held_s
        Seconds the store was open (the shared lock held, when no writer ran).
    """

    path: str
    campaign: CampaignRecord | None = None
    stages: tuple[StageRecord, ...] = ()
    experiments: tuple[ExperimentRecord, ...] = ()
    counts: dict[str, int] = field(default_factory=dict)
    latest: ExperimentRecord | None = None
    latest_traces: dict[str, np.ndarray] = field(default_factory=dict)
    writer: bool = False
    error: str | None = None
    damage: tuple[str, ...] = ()
    held_s: float = 0.0


def _part(damage: list[str], read: Any, what: str) -> Any:
    try:
        return read()
    except (TaguchiTuneError, sqlite3.Error, KeyError) as exc:
        text = str(exc).strip("'\"")
        damage.append(f"{what}: {text}" if what not in text else text)
        return None


def look(path: str) -> Look:
    """Read the live view's data from the store at ``path`` (read-only, briefly).

    Never raises for a bad store: an unreadable file gives a :class:`Look` with ``error``.
    """
    damage: list[str] = []
    t0 = time.perf_counter()
    try:
        store = CampaignStore.open(path, readonly=True)
    except (TaguchiTuneError, sqlite3.Error, OSError) as exc:
        return Look(path, error=str(exc), held_s=time.perf_counter() - t0)
    try:
        writer = store.beside_writer
        campaign = _part(damage, store.campaign, "the campaign row")
        stages = _part(damage, store.stages, "the stages") or []
        experiments = _part(damage, store.experiments, "the experiments")
        if experiments is None:  # one bad row: keep the stages whose rows all decode
            experiments = [e for s in stages
                           for e in _part([], lambda s=s: store.experiments(s.id), "") or []]
        counts = _part(damage, store.counts, "the experiment counts") or {}
        traced = [e for e in experiments if e.has_traces and e.finished_at]
        latest = max(traced, key=lambda e: (e.finished_at, e.id), default=None)
        traces: dict[str, np.ndarray] = {}
        if latest is not None:
            traces = _part(damage, lambda: store.traces(latest.id),
                           f"the traces of {latest.key}") or {}
    finally:
        store.close()
        held = time.perf_counter() - t0
    return Look(path, campaign, tuple(stages), tuple(experiments), dict(counts), latest,
                traces, writer, None, tuple(dict.fromkeys(damage)), held)
