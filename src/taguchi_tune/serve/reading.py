"""One look at a store: what the live view needs, read in one brief read-only open.

The store's reader protocol (docs/store.md) holds a shared lock on ``F.sqlite.lock`` for as
long as a read-only store is open and no writer runs, and a writer that starts meanwhile waits
for it. So everything is read here in one go - the campaign row, the stages, the experiments
without their traces, the counts and the traces of the latest experiment - and the store is
closed before anything is drawn; the time it was open is kept (``held_s``) and measured by the
tests and the benchmark. While a writer runs no lock is taken at all (SQLite's WAL readers
never block a writer).

A watch reads the same store again and again, so it keeps a :class:`Rows`: the raw stage and
experiment rows of the last look with what they decoded to. A later look still fetches every
row (plain SQL, a few milliseconds for a thousand experiments) but decodes - JSON and the
request's validation, nine tenths of a read's time - only the rows whose columns changed.
The records are those the store's own reader makes (:class:`~taguchi_tune.campaign.store.
CampaignStore`), with its damage messages.

A read beside a writer goes through SQLite's ``F.sqlite-wal`` and ``F.sqlite-shm``, which the
writer removes as it closes - unless a reader is open at that moment, and a read-only
connection cannot remove them. So after such a read :func:`tidy` closes the store the way the
writer's close would have: once no writer runs, under the readers' lock (so no writer starts
meanwhile), it opens the file and closes it again as SQLite's last connection, which folds
the WAL's committed pages into the file (their content unchanged) and removes both files.

Damage never stops the read: each part that cannot be decoded is named in ``damage`` and the
parts that can are kept, so a damaged or half-written store still shows what it holds.
"""

from __future__ import annotations

import os
import sqlite3
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from taguchi_tune.campaign._lock import StoreLock
from taguchi_tune.campaign._records import CampaignRecord, ExperimentRecord, StageRecord
from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.errors import TaguchiTuneError

__all__ = ["Look", "Rows", "look", "sidecars", "tidy"]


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


class Rows:
    """The decoded rows of a store's last look (see the module notes).

    Done and tripped experiments are immutable (the store's schema refuses to change them), so
    they are kept and never fetched again; every other experiment, and every stage, is fetched
    on each look and decoded again only when one of its columns changed.
    """

    _FINAL = ("done", "tripped")

    def __init__(self) -> None:
        self.stages: dict[tuple[Any, ...], StageRecord] = {}
        self.experiments: dict[int, tuple[tuple[Any, ...], ExperimentRecord]] = {}
        self.decoded = 0  # rows decoded so far (the benchmark's and the tests' account)

    def _stages(self, store: CampaignStore, damage: list[str], order: dict[int, int]
                ) -> list[StageRecord]:
        out: list[StageRecord] = []
        kept: dict[tuple[Any, ...], StageRecord] = {}
        for row in store.stage_rows():
            assert row.stage_index is not None  # a stage row has one
            order[row.id] = row.stage_index  # a stage that does not decode still orders its rows
            raw = row.values
            record = self.stages.get(raw)
            if record is None:
                record = _part(damage, row.decode, "the stages")
                if record is None:
                    continue  # a row that does not decode: named in damage, the rest shown
                self.decoded += 1
            kept[raw] = record
            out.append(record)
        self.stages = kept
        return out

    def _experiments(self, store: CampaignStore, damage: list[str], every: bool
                     ) -> dict[int, tuple[tuple[Any, ...], ExperimentRecord]]:
        known = {} if every else self.experiments
        final = {i: v for i, v in known.items() if v[1].status in self._FINAL}
        others = [i for i in known if i not in final]
        # Every row, or: new rows, rows not final yet, and those not final at the last look.
        rows = (store.experiment_rows() if every else
                store.experiment_rows(newer_than=max(known, default=0), recheck=others))
        kept = dict(final)
        for row in rows:
            old = known.get(row.id)
            if old is not None and old[0] == row.values:
                kept[row.id] = old
                continue
            record = _part(damage, row.decode, "the experiments")
            if record is not None:
                self.decoded += 1
                kept[row.id] = (row.values, record)
        return kept

    def read(self, store: CampaignStore, damage: list[str]
             ) -> tuple[list[StageRecord], list[ExperimentRecord]]:
        """The stages (index order) and experiments (stage, then plan order) of ``store``."""
        # The store's rows as stored, each decoded by the store's reader only when it changed.
        order: dict[int, int] = {}
        stages = self._stages(store, damage, order)
        kept = self._experiments(store, damage, every=not self.experiments)
        count = store.experiment_count()
        if len(kept) > count:  # a kept row is gone: only a hand-edited store does that
            kept = self._experiments(store, damage, every=True)
        self.experiments = kept
        records = [v[1] for v in kept.values() if v[1].stage_id in order]
        records.sort(key=lambda e: (order[e.stage_id], e.seq))
        return stages, records


def _part(damage: list[str], read: Any, what: str) -> Any:
    try:
        return read()
    except (TaguchiTuneError, sqlite3.Error, KeyError) as exc:
        text = str(exc).strip("'\"")
        damage.append(f"{what}: {text}" if what not in text else text)
        return None


def look(path: str, rows: Rows | None = None) -> Look:
    """Read the live view's data from the store at ``path`` (read-only, briefly).

    ``rows``: the :class:`Rows` of this store's previous looks (updated here), so that only
    changed rows are decoded. Never raises for a bad store: an unreadable file gives a
    :class:`Look` with ``error``.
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
        read = _part(damage, lambda: (rows or Rows()).read(store, damage), "the rows")
        stages, experiments = read or ([], [])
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


def sidecars(path: str) -> list[str]:
    """SQLite's files beside the store that exist now (``-wal``, ``-shm``)."""
    return [f"{path}{end}" for end in ("-wal", "-shm") if os.path.exists(f"{path}{end}")]


def tidy(path: str) -> bool:
    """Remove the ``-wal`` and ``-shm`` files a read left beside a store whose writer has gone
    (see the module notes); whether none is left. While a writer runs nothing is done (its
    own close removes them), and nothing when another reader has the store open."""
    if not sidecars(path):
        return True
    lock, writer = StoreLock.reader(path)
    if lock is None:
        return False  # a writer runs (or the folder is not ours to tidy): try again later
    try:
        if not sidecars(path):
            return True
        from urllib.parse import quote

        uri = f"file:{quote(os.path.abspath(path))}?mode=rw"
        try:
            conn = sqlite3.connect(uri, uri=True, isolation_level=None)
            try:
                conn.execute("PRAGMA busy_timeout = 1000")
                conn.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()  # opens the WAL
            finally:
                conn.close()  # the last connection: checkpoints, removes -wal and -shm
        except sqlite3.Error:
            return False
        return not sidecars(path)
    finally:
        lock.release()
