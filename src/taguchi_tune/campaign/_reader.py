"""The read side of a campaign store: queries and exports, shared by writers and readers.

:class:`~taguchi_tune.campaign.store.CampaignStore` adds the writes on top. Everything here
works on a read-only connection, so ``status``, ``export`` and ``report`` can run while a writer
holds the store (WAL readers see the last committed state and never block the writer).
"""

from __future__ import annotations

import json
import os
import sqlite3
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Generic, NamedTuple, TypeVar

import numpy as np

from taguchi_tune.campaign import _export, _schema
from taguchi_tune.campaign._records import (
    CampaignRecord,
    ExperimentRecord,
    StageRecord,
    decode_traces,
)
from taguchi_tune.errors import InputError

__all__ = ["StoreDamaged", "StoreReader", "StoredRow"]

R = TypeVar("R")

# What a damaged row raises while it is decoded: bad JSON, a JSON value of the wrong shape, a
# NULL where text belongs, a request that does not validate.
_DECODE_ERRORS = (json.JSONDecodeError, TypeError, KeyError, ValueError, AttributeError,
                  IndexError)


# The JSON documents of each record that must be objects (``True``: or null), so that a
# hand-edited ``[1, 2]`` is found here and not as an AttributeError in a reader.
_DOCUMENTS: dict[str, tuple[tuple[str, bool], ...]] = {
    "CampaignRecord": (("config", False), ("summary", True)),
    "StageRecord": (("plan", True), ("analysis", True), ("decision", True),
                    ("confirmation", True)),
    "ExperimentRecord": (("metrics", False), ("y_axes", True)),
}


class StoreDamaged(InputError):
    """A store whose content cannot be read back (hand-edited, or written by a broken tool).

    The message names what is damaged (the row and column) and what can still be read.
    """

# Every column but the traces blob, which is read only on demand; the table is aliased ``e``.
_EXPERIMENT_COLUMNS = (
    "e.id, e.stage_id, e.seq, e.key, e.request_json, e.status, e.y, e.y_axes_json, "
    "e.metrics_json, e.message, e.attempts, e.traces IS NOT NULL AS has_traces, e.created_at, "
    "e.started_at, e.finished_at"
)


class StoredRow(NamedTuple, Generic[R]):
    """One stage or experiment row as the file holds it, decoded only when asked.

    A named tuple, cheap to make (the live view makes one per row at every look). A reader
    that reads the same store again and again keeps what each row decoded to and decodes a
    row again only when its ``values`` changed (docs/store.md, "Reading rows one by one"); a
    row that does not decode is damage of that row alone.

    Attributes
    ----------
    id
        The row's id (``stage.id`` or ``experiment.id``).
    values
        Every column read, as stored (an experiment's traces only as whether there are any):
        equal values decode to equal records.
    stage_index
        A stage row's index in the campaign (``stage.idx``), readable when the rest is not;
        ``None`` for an experiment.
    status
        An experiment row's status as stored; ``""`` for a stage.
    row, reader
        The row as read and the store's own decoding of such a row, ``reader(row)`` (one
        reader for every row of a read, so a row costs two small objects).
    """

    id: int
    values: tuple[Any, ...]
    stage_index: int | None
    status: str
    row: sqlite3.Row
    reader: Callable[[sqlite3.Row], R]

    def decode(self) -> R:
        """The row's record.

        Raises
        ------
        StoreDamaged
            When the row cannot be decoded (the message names the row and the column).
        """
        return self.reader(self.row)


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

    # ----------------------------------------------------------------------------- damage
    def readable_parts(self) -> str:
        """What can still be read from the store, for the message of a damaged one.

        Counts made with plain SQL, which never decode a JSON column, e.g. ``"campaign
        'paper', 8 stages, 531 experiments (531 done)"``.
        """
        parts: list[str] = []
        try:
            row = self._conn.execute("SELECT name FROM campaign").fetchone()
            parts.append(f"campaign {row[0]!r}" if row is not None else "no campaign row")
        except sqlite3.Error:
            parts.append("no campaign table")
        for table, label in (("stage", "stages"), ("experiment", "experiments")):
            try:
                n = self._conn.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0]
            except sqlite3.Error:
                parts.append(f"no {table} table")
                continue
            text = f"{n} {label}"
            if table == "experiment" and n:
                try:
                    done = self._conn.execute(
                        "SELECT COUNT(*) FROM experiment WHERE status = 'done'").fetchone()[0]
                    text += f" ({done} done)"
                except sqlite3.Error:
                    pass
            parts.append(text)
        return ", ".join(parts)

    def _damaged(self, what: str, exc: BaseException | None = None) -> StoreDamaged:
        detail = ""
        if exc is not None:
            text = str(exc)
            detail = f" ({type(exc).__name__}: {text[:60]}{'...' if len(text) > 60 else ''})"
        return StoreDamaged(f"store {self.path} is damaged: {what}{detail}; still readable: "
                            f"{self.readable_parts()}")

    def _decode(self, build: Callable[[sqlite3.Row], R], row: sqlite3.Row, what: str) -> R:
        try:
            record = build(row)
        except _DECODE_ERRORS as exc:
            column = _bad_column(row)
            raise self._damaged(f"{what}{f', column {column}' if column else ''} cannot be "
                                "read", exc) from None
        for document, optional in _DOCUMENTS.get(type(record).__name__, ()):
            value = getattr(record, document)
            if not isinstance(value, dict) and not (optional and value is None):
                raise self._damaged(f"{what}, the {document} document is "
                                    f"{type(value).__name__}, not a JSON object")
        return record

    def campaign(self) -> CampaignRecord:
        """The campaign row.

        Raises
        ------
        StoreDamaged
            When the row is missing or one of its columns cannot be decoded.
        """
        row = self._conn.execute("SELECT * FROM campaign").fetchone()
        if row is None:
            raise self._damaged("the campaign row is missing")
        return self._decode(CampaignRecord.from_row, row, "the campaign row")

    def stages(self) -> list[StageRecord]:
        """All stages in index order (:class:`StoreDamaged` when one cannot be decoded)."""
        rows = self._conn.execute("SELECT * FROM stage ORDER BY idx").fetchall()
        return [self._decode(StageRecord.from_row, row, _stage_label(row)) for row in rows]

    def _stage_record(self, row: sqlite3.Row) -> StageRecord:
        return self._decode(StageRecord.from_row, row, _stage_label(row))

    def stage_by_index(self, index: int) -> StageRecord:
        """One stage by its 0-based index in the campaign (``KeyError`` if there is none)."""
        row = self._conn.execute("SELECT * FROM stage WHERE idx = ?", (index,)).fetchone()
        if row is None:
            raise KeyError(f"no stage with index {index} in {self.path}")
        return self._decode(StageRecord.from_row, row, _stage_label(row))

    def stage(self, stage_id: int) -> StageRecord:
        """One stage by id (``KeyError`` if there is none)."""
        row = self._conn.execute("SELECT * FROM stage WHERE id = ?", (stage_id,)).fetchone()
        if row is None:
            raise KeyError(f"no stage with id {stage_id} in {self.path}")
        return self._decode(StageRecord.from_row, row, _stage_label(row))

    def _row(self, experiment_id: int) -> sqlite3.Row:
        row = self._conn.execute(
            f"SELECT {_EXPERIMENT_COLUMNS} FROM experiment e WHERE e.id = ?", (experiment_id,)
        ).fetchone()
        if row is None:
            raise KeyError(f"no experiment with id {experiment_id} in {self.path}")
        return row

    def _record(self, experiment_id: int) -> ExperimentRecord:
        return self._experiment(self._row(experiment_id))

    def _experiment(self, row: sqlite3.Row) -> ExperimentRecord:
        return self._decode(ExperimentRecord.from_row, row, f"experiment {row['key']!r}")

    def experiment(self, key: str) -> ExperimentRecord:
        """One experiment by key (``KeyError`` if there is none)."""
        row = self._conn.execute(
            f"SELECT {_EXPERIMENT_COLUMNS} FROM experiment e WHERE e.key = ?", (key,)
        ).fetchone()
        if row is None:
            raise KeyError(f"no experiment {key!r} in {self.path}")
        return self._experiment(row)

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
        return [self._experiment(row) for row in self._conn.execute(sql, params)]

    def stage_rows(self) -> list[StoredRow[StageRecord]]:
        """Every stage row in index order, each decoded on demand (:class:`StoredRow`)."""
        rows = self._conn.execute("SELECT * FROM stage ORDER BY idx").fetchall()
        return [StoredRow(row["id"], tuple(row), row["idx"], "", row, self._stage_record)
                for row in rows]

    def experiment_rows(self, newer_than: int | None = None, recheck: Sequence[int] = ()
                        ) -> list[StoredRow[ExperimentRecord]]:
        """Experiment rows without their traces, each decoded on demand (:class:`StoredRow`).

        Parameters
        ----------
        newer_than
            ``None``: every row. Else only the rows that can differ from what a reader decoded
            when ``newer_than`` was the highest id: rows with a higher id, rows not final, and
            the rows of ``recheck``. A done or tripped experiment is final: the schema refuses
            to change it (docs/store.md).
        recheck
            Ids read again in any case (rows that were not final when last read).
        """
        sql = f"SELECT {_EXPERIMENT_COLUMNS} FROM experiment e"
        params: list[Any] = []
        if newer_than is not None:
            sql += (" WHERE e.id > ? OR e.status NOT IN ('done', 'tripped')"
                    f" OR e.id IN ({', '.join('?' * len(recheck)) or 'NULL'})")
            params = [newer_than, *recheck]
        # By position (id first, status sixth in _EXPERIMENT_COLUMNS): a look makes one per row.
        read = self._experiment
        return [StoredRow(values[0], values, None, values[5], row, read)
                for row in self._conn.execute(sql, params).fetchall()
                for values in (tuple(row),)]

    def experiment_count(self) -> int:
        """How many experiments the store holds (plain SQL: nothing is decoded)."""
        return int(self._conn.execute("SELECT COUNT(*) FROM experiment").fetchone()[0])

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
        try:
            return decode_traces(row["traces"])
        except Exception as exc:  # zlib.error, zipfile.BadZipFile, a bad array header
            raise self._damaged(f"the traces of experiment id {experiment_id} cannot be read",
                                exc) from None

    def export_rows(self) -> list[dict[str, Any]]:
        """Every experiment as one flat row (see ``docs/store.md`` for the columns)."""
        stages = {stage.id: stage for stage in self.stages()}
        rows = []
        for rec in self.experiments():
            if rec.stage_id not in stages:
                raise self._damaged(f"experiment {rec.key!r} belongs to stage id "
                                    f"{rec.stage_id}, which is missing")
            rows.append(_export.flatten(rec, stages[rec.stage_id]))
        return rows

    def export_csv(self, path: str | os.PathLike[str]) -> None:
        """Write :meth:`export_rows` as CSV (one row per experiment)."""
        _export.write_csv(Path(path), self.export_rows())

    def export_json(self, path: str | os.PathLike[str]) -> None:
        """Write the campaign, its stages and :meth:`export_rows` as one JSON document."""
        _export.write_json(Path(path), self.campaign(), self.stages(), self.export_rows())


def _stage_label(row: sqlite3.Row) -> str:
    try:
        return f"stage {row['idx']} ({row['name']!r})"
    except (IndexError, KeyError):
        return "a stage row"


def _bad_column(row: sqlite3.Row) -> str | None:
    # The first JSON column that does not parse, or a NOT NULL text column that is NULL.
    for column in row.keys():
        value = row[column]
        if column.endswith("_json"):
            if value is None:
                continue
            try:
                json.loads(value)
            except (TypeError, ValueError):
                return str(column)
    for column in row.keys():
        if row[column] is None and not column.endswith("_json") and column not in (
                "y", "traces", "started_at", "finished_at", "summary_json"):
            return str(column)
    return None
