"""The read side of a campaign store: queries and exports, shared by writers and readers.

:class:`~taguchi_tune.campaign.store.CampaignStore` adds the writes on top. Everything here
works on a read-only connection, so ``status``, ``export`` and ``report`` can run while a writer
holds the store (WAL readers see the last committed state and never block the writer).
"""

from __future__ import annotations

import os
import sqlite3
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from taguchi_tune.campaign import _export, _schema
from taguchi_tune.campaign._records import (
    CampaignRecord,
    ExperimentRecord,
    StageRecord,
    decode_traces,
)

__all__ = ["StoreReader"]

# Every column but the traces blob, which is read only on demand; the table is aliased ``e``.
_EXPERIMENT_COLUMNS = (
    "e.id, e.stage_id, e.seq, e.key, e.request_json, e.status, e.y, e.y_axes_json, "
    "e.metrics_json, e.message, e.attempts, e.traces IS NOT NULL AS has_traces, e.created_at, "
    "e.started_at, e.finished_at"
)


class StoreReader:
    """Queries on an open store connection (base of ``CampaignStore``; not built directly).

    Parameters
    ----------
    conn
        The open connection (rows as :class:`sqlite3.Row`).
    path
        The store file, for messages.
    """

    def __init__(self, conn: sqlite3.Connection, path: str) -> None:
        self._conn = conn
        self.path = path

    def campaign(self) -> CampaignRecord:
        """The campaign row."""
        return CampaignRecord.from_row(self._conn.execute("SELECT * FROM campaign").fetchone())

    def stages(self) -> list[StageRecord]:
        """All stages in index order."""
        rows = self._conn.execute("SELECT * FROM stage ORDER BY idx").fetchall()
        return [StageRecord.from_row(row) for row in rows]

    def stage_by_index(self, index: int) -> StageRecord:
        """One stage by its 0-based index in the campaign (``KeyError`` if there is none)."""
        row = self._conn.execute("SELECT * FROM stage WHERE idx = ?", (index,)).fetchone()
        if row is None:
            raise KeyError(f"no stage with index {index} in {self.path}")
        return StageRecord.from_row(row)

    def stage(self, stage_id: int) -> StageRecord:
        """One stage by id (``KeyError`` if there is none)."""
        row = self._conn.execute("SELECT * FROM stage WHERE id = ?", (stage_id,)).fetchone()
        if row is None:
            raise KeyError(f"no stage with id {stage_id} in {self.path}")
        return StageRecord.from_row(row)

    def _row(self, experiment_id: int) -> sqlite3.Row:
        row = self._conn.execute(
            f"SELECT {_EXPERIMENT_COLUMNS} FROM experiment e WHERE e.id = ?", (experiment_id,)
        ).fetchone()
        if row is None:
            raise KeyError(f"no experiment with id {experiment_id} in {self.path}")
        return row

    def _record(self, experiment_id: int) -> ExperimentRecord:
        return ExperimentRecord.from_row(self._row(experiment_id))

    def experiment(self, key: str) -> ExperimentRecord:
        """One experiment by key (``KeyError`` if there is none)."""
        row = self._conn.execute(
            f"SELECT {_EXPERIMENT_COLUMNS} FROM experiment e WHERE e.key = ?", (key,)
        ).fetchone()
        if row is None:
            raise KeyError(f"no experiment {key!r} in {self.path}")
        return ExperimentRecord.from_row(row)

    def experiments(
        self, stage_id: int | None = None, status: str | Sequence[str] | None = None
    ) -> list[ExperimentRecord]:
        """Experiments in stage order, then plan order.

        Parameters
        ----------
        stage_id
            Only this stage's experiments.
        status
            Only experiments in this status, or in one of these statuses.
        """
        where: list[str] = []
        params: list[Any] = []
        if stage_id is not None:
            where.append("e.stage_id = ?")
            params.append(stage_id)
        if status is not None:
            wanted = [status] if isinstance(status, str) else list(status)
            where.append(f"e.status IN ({', '.join('?' * len(wanted))})")
            params.extend(wanted)
        sql = (
            f"SELECT {_EXPERIMENT_COLUMNS} FROM experiment e JOIN stage s ON s.id = e.stage_id"
            f"{' WHERE ' + ' AND '.join(where) if where else ''} ORDER BY s.idx, e.seq"
        )
        return [ExperimentRecord.from_row(row) for row in self._conn.execute(sql, params)]

    def counts(self) -> dict[str, int]:
        """Number of experiments in each status (every status present, zeros included)."""
        counts = dict.fromkeys(_schema.EXPERIMENT_STATUSES, 0)
        for row in self._conn.execute("SELECT status, COUNT(*) FROM experiment GROUP BY status"):
            counts[row[0]] = row[1]
        return counts

    def traces(self, experiment_id: int) -> dict[str, np.ndarray]:
        """The traces recorded with an experiment (empty dict when there are none)."""
        row = self._conn.execute(
            "SELECT traces FROM experiment WHERE id = ?", (experiment_id,)
        ).fetchone()
        if row is None:
            raise KeyError(f"no experiment with id {experiment_id} in {self.path}")
        return decode_traces(row["traces"])

    def export_rows(self) -> list[dict[str, Any]]:
        """Every experiment as one flat row (see ``docs/store.md`` for the columns)."""
        stages = {stage.id: stage for stage in self.stages()}
        return [_export.flatten(rec, stages[rec.stage_id]) for rec in self.experiments()]

    def export_csv(self, path: str | os.PathLike[str]) -> None:
        """Write :meth:`export_rows` as CSV (one row per experiment)."""
        _export.write_csv(Path(path), self.export_rows())

    def export_json(self, path: str | os.PathLike[str]) -> None:
        """Write the campaign, its stages and :meth:`export_rows` as one JSON document."""
        _export.write_json(Path(path), self.campaign(), self.stages(), self.export_rows())
