"""The crash-proof campaign store: one SQLite file per campaign (docs/design.md section 4).

It holds the campaign (its configuration and original TOML text), its stages and every
experiment's request and result. Each result is committed in its own transaction as it arrives,
so a crash, a power cut or ``kill -9`` loses at most the experiments that were running; on the
next writable open those are put back to *pending* and run again (their ``attempts`` count shows
it). On real hardware this means such an experiment is repeated; it never completed, so nothing
is recorded twice.

Guarantees (tested in ``tests/campaign/test_store*.py``):

* WAL journal with ``synchronous=FULL``; one writer, refused to a second process with a message
  naming the file and the pid (``fcntl.flock`` on ``F.sqlite.lock``, dropped by the kernel when
  the holder dies, removed by its last holder); any number of read-only opens while a writer
  runs, and no writer starting under a read-only open that found none (it waits for it).
* The experiment state machine ``pending -> running -> done | failed | tripped`` is enforced,
  and finished experiments are immutable (Optuna's ``TrialState`` / ``FrozenTrial``).
* Planning is idempotent, so ``resume`` can replay the engine's planning: existing experiments
  are returned untouched, missing ones added, a changed request is an error.
* A store is created atomically (built in a temporary file, then linked into place).
* The schema is versioned (``PRAGMA user_version``); an old or foreign file gets a clear message.
"""

from __future__ import annotations

import os
import sqlite3
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from datetime import UTC, datetime
from types import TracebackType
from typing import Any
from urllib.parse import quote

from taguchi_tune.backends.base import ExperimentOutcome, ExperimentRequest
from taguchi_tune.campaign import _schema
from taguchi_tune.campaign._create import write_new_store
from taguchi_tune.campaign._lock import StoreLock
from taguchi_tune.campaign._reader import StoredRow, StoreReader
from taguchi_tune.campaign._records import (
    CampaignRecord,
    ExperimentRecord,
    StageRecord,
    dump_json,
    encode_traces,
)
from taguchi_tune.errors import InputError, RuntimeFailure

__all__ = [
    "CampaignRecord",
    "CampaignStore",
    "ExperimentRecord",
    "StageRecord",
    "StoreReader",
    "StoreStateError",
    "StoredRow",
]


class StoreStateError(RuntimeFailure):
    """An operation the experiment state machine forbids (e.g. recording a finished one twice)."""


def _utc_now() -> datetime:
    return datetime.now(UTC)


def _wal_empty(path: str) -> bool:
    """Whether the store's WAL holds nothing (every committed page is in the file itself)."""
    try:
        return os.path.getsize(f"{path}-wal") == 0
    except FileNotFoundError:
        return True
    except OSError:
        return False


class CampaignStore(StoreReader):
    """A campaign store, open for writing (holding the lock) or read-only.

    Do not construct directly: use :meth:`create` or :meth:`open`. Use it from one thread.
    Also a context manager (closes on exit).

    Parameters
    ----------
    conn
        The open connection (made by :meth:`create` / :meth:`open`).
    path
        The store file.
    lock
        The writer lock; for a read-only store the readers' shared lock, or ``None`` when it
        reads while a writer runs.
    clock
        Returns the current time (UTC) for the timestamps.

    Attributes
    ----------
    path : str
        The store file.
    readonly : bool
        Whether writes are refused.
    recovered : tuple of str
        Keys of the experiments found *running* when this writer opened the store (their
        process died) and put back to *pending*; empty for a fresh or cleanly closed store.
    """

    def __init__(
        self,
        conn: sqlite3.Connection,
        path: str,
        lock: StoreLock | None,
        clock: Callable[[], datetime],
    ) -> None:
        super().__init__(conn, path)
        self._lock = lock
        self._clock = clock
        self.readonly = lock is None or not lock.exclusive
        self.recovered: tuple[str, ...] = ()

    # ----------------------------------------------------------------------------- opening
    @classmethod
    def create(
        cls,
        path: str | os.PathLike[str],
        name: str,
        config: Mapping[str, Any],
        source_text: str,
        *,
        clock: Callable[[], datetime] | None = None,
    ) -> CampaignStore:
        """Create a new store for a campaign and open it for writing.

        Parameters
        ----------
        path
            The new store file; it must not exist.
        name, config, source_text
            The campaign's name, its validated configuration (JSON-serialisable) and the TOML
            text it was read from (kept so that ``resume`` needs only the store).
        clock
            Returns the current time (UTC); injected by tests.

        Raises
        ------
        InputError
            When ``path`` exists already.
        RuntimeFailure
            When another process is creating or writing the same store.
        """
        target = str(path)
        folder = os.path.dirname(os.path.abspath(target))
        if not os.path.isdir(folder):
            raise InputError(f"cannot create store {target}: folder {folder} does not exist")
        lock = StoreLock.writer(target)
        try:
            write_new_store(target, name, config, source_text, (clock or _utc_now)().isoformat())
        except BaseException:
            lock.release()
            raise
        try:
            return cls._connect(target, lock, clock)
        except BaseException:
            lock.release()
            raise

    @classmethod
    def open(
        cls,
        path: str | os.PathLike[str],
        readonly: bool = False,
        *,
        clock: Callable[[], datetime] | None = None,
    ) -> CampaignStore:
        """Open an existing store.

        A writable open takes the writer lock (waiting for open readers) and returns
        interrupted (*running*) experiments to *pending* (listed in :attr:`recovered`). A
        read-only open works while a writer runs; with no writer it holds the readers' shared
        lock until closed, so no writer starts under it (docs/store.md).

        Parameters
        ----------
        path
            The store file.
        readonly
            Open for reading only (writes raise :class:`StoreStateError`).
        clock
            Returns the current time (UTC); injected by tests.

        Raises
        ------
        InputError
            When the file does not exist, is not a taguchi-tune store, or has another schema
            version (the message says what to run).
        RuntimeFailure
            When ``readonly`` is false and another process writes the store (or reads it for
            longer than the writer waits).
        """
        target = str(path)
        _schema.check_header(target)
        if readonly:
            return cls._connect(target, None, clock)
        lock = StoreLock.writer(target)
        try:
            store = cls._connect(target, lock, clock)
            store._recover()
            return store
        except BaseException:
            lock.release()
            raise

    @classmethod
    def _connect(
        cls, path: str, lock: StoreLock | None, clock: Callable[[], datetime] | None
    ) -> CampaignStore:
        if lock is None:
            # A read-only open. With no writer, hold the readers' lock (no writer can start
            # while this store is open) and, when the WAL is empty, read the file as immutable,
            # creating no -wal and -shm files beside it (a plain read-only open of a WAL
            # database leaves them). With a writer running, read through its WAL.
            lock, writer = StoreLock.reader(path)
            try:
                immutable = not writer and _wal_empty(path)
                params = "mode=ro&immutable=1" if immutable else "mode=ro"
                uri = f"file:{quote(os.path.abspath(path))}?{params}"
                return cls._connected(path, uri, lock, clock)
            except BaseException:
                if lock is not None:
                    lock.release()
                raise
        return cls._connected(path, None, lock, clock)

    @classmethod
    def _connected(
        cls, path: str, uri: str | None, lock: StoreLock | None,
        clock: Callable[[], datetime] | None,
    ) -> CampaignStore:
        writable = lock is not None and lock.exclusive
        try:
            if uri is not None:
                conn = sqlite3.connect(uri, uri=True, isolation_level=None)
            else:
                conn = sqlite3.connect(path, isolation_level=None)
        except sqlite3.Error as exc:
            raise RuntimeFailure(f"cannot open store {path}: {exc}") from None
        conn.row_factory = sqlite3.Row
        try:
            conn.execute("PRAGMA busy_timeout = 10000")
            _schema.check_store(conn, path)
            if writable:
                conn.execute("PRAGMA journal_mode = WAL")
                conn.execute("PRAGMA synchronous = FULL")
                conn.execute("PRAGMA foreign_keys = ON")
        except sqlite3.OperationalError as exc:  # locked, read-only folder, I/O error
            conn.close()
            raise RuntimeFailure(f"cannot open store {path}: {exc}") from None
        except sqlite3.DatabaseError as exc:  # a damaged file
            conn.close()
            message = f"{path} is not a readable taguchi-tune campaign store ({exc})"
            raise InputError(message) from None
        except BaseException:
            conn.close()
            raise
        return cls(conn, path, lock, clock or _utc_now)

    def _recover(self) -> None:
        with self._write():
            rows = self._conn.execute(
                "SELECT key FROM experiment WHERE status = 'running' ORDER BY id"
            ).fetchall()
            self._conn.execute("UPDATE experiment SET status = 'pending' WHERE status = 'running'")
        self.recovered = tuple(row["key"] for row in rows)

    @property
    def beside_writer(self) -> bool:
        """Whether this read-only store reads without the readers' lock: beside a running
        writer (through its WAL), or where the lock file could not be made; ``False`` for a
        writer and for a read-only open holding the readers' lock."""
        return self.readonly and self._lock is None

    def close(self) -> None:
        """Close the database and release the lock (idempotent)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None  # type: ignore[assignment]
        if self._lock is not None:
            self._lock.release()

    def __enter__(self) -> CampaignStore:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    @contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        if self.readonly:
            raise StoreStateError(f"store {self.path} is open read-only")
        if self._conn is None:
            raise StoreStateError(f"store {self.path} is closed")
        try:
            self._conn.execute("BEGIN IMMEDIATE")
            try:
                yield self._conn
            except BaseException:
                self._conn.execute("ROLLBACK")
                raise
            self._conn.execute("COMMIT")
        except sqlite3.IntegrityError as exc:  # a trigger or CHECK of the schema refused it
            raise StoreStateError(f"store {self.path}: {exc}") from None
        except sqlite3.OperationalError as exc:  # disk full, I/O error, lock timeout
            raise RuntimeFailure(f"store {self.path}: {exc}") from None

    def _now(self) -> str:
        return self._clock().isoformat()

    # ---------------------------------------------------------------------------- campaign
    def set_durability(self, level: str) -> None:
        """How far each commit is made durable: ``"power"`` (the default) syncs every commit to
        disk (``synchronous = FULL``), so a power cut loses nothing committed; ``"process"``
        leaves syncing to the WAL's checkpoints (``synchronous = NORMAL``), so a killed process
        loses nothing committed but a power cut may lose the last commits. The engine chooses
        ``"process"`` for deterministic backends (docs/store.md).
        """
        if level not in ("power", "process"):
            raise ValueError(f"durability must be 'power' or 'process', got {level!r}")
        if self.readonly:
            raise StoreStateError(f"store {self.path} is open read-only")
        mode = "FULL" if level == "power" else "NORMAL"
        self._conn.execute(f"PRAGMA synchronous = {mode}")

    def set_campaign_status(self, status: str) -> None:
        """Set the campaign status: ``"running"``, ``"complete"`` or ``"failed"``."""
        if status not in _schema.CAMPAIGN_STATUSES:
            raise ValueError(f"campaign status must be one of {_schema.CAMPAIGN_STATUSES}")
        with self._write() as conn:
            conn.execute("UPDATE campaign SET status = ?, updated_at = ?", (status, self._now()))

    def set_failure(self, reason: str) -> None:
        """Mark the campaign failed, with the reason (the experiments' own messages)."""
        with self._write() as conn:
            conn.execute("UPDATE campaign SET status = 'failed', failure = ?, updated_at = ?",
                         (reason, self._now()))

    def set_backend(self, description: Any) -> None:
        """Keep the backend's description (plant, units, details) for status and report."""
        with self._write() as conn:
            conn.execute("UPDATE campaign SET backend_json = ?, updated_at = ?",
                         (dump_json(description), self._now()))

    def add_elapsed(self, seconds: float) -> None:
        """Add this process's working time to the campaign's elapsed time."""
        with self._write() as conn:
            conn.execute("UPDATE campaign SET elapsed_s = elapsed_s + ?, updated_at = ?",
                         (max(float(seconds), 0.0), self._now()))

    def set_summary(self, document: Any) -> None:
        """Store the campaign's summary document (JSON-serialisable), e.g. once complete."""
        with self._write() as conn:
            conn.execute(
                "UPDATE campaign SET summary_json = ?, updated_at = ?",
                (dump_json(document), self._now()),
            )

    # ------------------------------------------------------------------------------ stages
    def add_stage(self, index: int, name: str, kind: str, plan: Any, *, study: str = "",
                  parent: int | None = None) -> int:
        """Add the stage at ``index`` (or find it, when it exists with the same content).

        Parameters
        ----------
        index
            0-based position in the campaign (the planning key).
        name, kind, plan
            Display name, role (:data:`_schema.STAGE_ROLES`) and JSON plan.
        study, parent
            The study it belongs to and the index of the stage it follows up.

        Returns
        -------
        int
            The stage id.

        Raises
        ------
        InputError
            When a stage with this index exists with another name, kind or plan (the campaign
            file changed since the store was written).
        """
        plan_json = dump_json(plan)
        with self._write() as conn:
            row = conn.execute("SELECT * FROM stage WHERE idx = ?", (index,)).fetchone()
            if row is not None:
                if (row["name"], row["kind"], row["plan_json"]) != (name, kind, plan_json):
                    raise InputError(
                        f"store {self.path}: stage {index} was planned as {row['name']!r} with "
                        "another plan; the campaign changed since the store was written, start "
                        "a new store"
                    )
                return int(row["id"])
            now = self._now()
            cursor = conn.execute(
                "INSERT INTO stage (idx, name, kind, study, parent, plan_json, status, "
                "created_at, updated_at) VALUES (?, ?, ?, ?, ?, ?, 'planned', ?, ?)",
                (index, name, kind, study, parent, plan_json, now, now),
            )
            return int(cursor.lastrowid or 0)

    def update_stage(
        self,
        stage_id: int,
        *,
        analysis: Any = None,
        decision: Any = None,
        confirmation: Any = None,
        status: str | None = None,
    ) -> StageRecord:
        """Set the given documents / status of a stage; ``None`` leaves a field unchanged.

        Parameters
        ----------
        stage_id
            The stage (from :meth:`add_stage`).
        analysis, decision, confirmation
            JSON-serialisable documents: the stage's analysis (response tables, ANOVA), the
            engine's decision (new windows, stop) and the confirmation run's result.
        status
            ``"planned"``, ``"running"`` or ``"done"``.
        """
        if status is not None and status not in _schema.STAGE_STATUSES:
            raise ValueError(f"stage status must be one of {_schema.STAGE_STATUSES}")
        fields = {
            "analysis_json": None if analysis is None else dump_json(analysis),
            "decision_json": None if decision is None else dump_json(decision),
            "confirmation_json": None if confirmation is None else dump_json(confirmation),
            "status": status,
        }
        given = {column: value for column, value in fields.items() if value is not None}
        with self._write() as conn:
            self.stage(stage_id)
            assignments = ", ".join(f"{column} = ?" for column in given)
            conn.execute(
                f"UPDATE stage SET {assignments}{', ' if given else ''}updated_at = ? "
                "WHERE id = ?",
                (*given.values(), self._now(), stage_id),
            )
        return self.stage(stage_id)

    # ------------------------------------------------------------------------- experiments
    def plan_experiments(
        self, stage_id: int, requests: Sequence[ExperimentRequest]
    ) -> list[ExperimentRecord]:
        """Make sure every request of a stage is in the store; return their records in order.

        Missing experiments are inserted as *pending*; existing ones (same key) are returned
        untouched, whatever their status. One transaction: all or nothing.

        Parameters
        ----------
        stage_id
            The stage the experiments belong to.
        requests
            The stage's experiments in plan order (keys unique in the campaign).

        Raises
        ------
        InputError
            When a key exists with a different request or in another stage (the campaign
            changed since the store was written).
        ValueError
            When ``requests`` repeats a key.
        """
        keys = [request.key for request in requests]
        if len(set(keys)) != len(keys):
            raise ValueError("plan_experiments: duplicate experiment keys")
        with self._write() as conn:
            self.stage(stage_id)
            now = self._now()
            for seq, request in enumerate(requests):
                text = dump_json(request.to_dict(), ordered=True)
                row = conn.execute(
                    "SELECT stage_id, request_json FROM experiment WHERE key = ?", (request.key,)
                ).fetchone()
                if row is None:
                    conn.execute(
                        "INSERT INTO experiment (stage_id, seq, key, request_json, status, "
                        "created_at) VALUES (?, ?, ?, ?, 'pending', ?)",
                        (stage_id, seq, request.key, text, now),
                    )
                elif row["stage_id"] != stage_id or row["request_json"] != text:
                    raise InputError(
                        f"store {self.path}: experiment {request.key} was planned with a "
                        "different request; the campaign changed since the store was written, "
                        "start a new store"
                    )
        return [self.experiment(key) for key in keys]

    def claim(self, ids: Sequence[int]) -> list[ExperimentRecord]:
        """Mark pending experiments *running* (reserved for this writer) before the batch runs.

        ``attempts`` and ``started_at`` change only when an experiment really starts
        (:meth:`started`), so experiments queued behind a crash keep their true history.

        Raises
        ------
        StoreStateError
            When one of them is not pending (nothing is changed then).
        """
        return self._move(ids, "pending", "running", "claim")

    def release(self, ids: Sequence[int]) -> list[ExperimentRecord]:
        """Return running experiments to *pending* without a result (e.g. a manual backend is
        waiting for measurements); ``attempts`` is kept."""
        return self._move(ids, "running", "pending", "release")

    def _move(self, ids: Sequence[int], old: str, new: str, verb: str) -> list[ExperimentRecord]:
        with self._write() as conn:
            for experiment_id in ids:
                row = self._row(experiment_id)
                if row["status"] != old:
                    raise StoreStateError(
                        f"cannot {verb} experiment {row['key']}: it is {row['status']}, not {old}"
                    )
                if new == "running":
                    conn.execute(
                        "UPDATE experiment SET status = 'running', started_at = NULL WHERE id = ?",
                        (experiment_id,),
                    )
                else:
                    conn.execute(
                        "UPDATE experiment SET status = ? WHERE id = ?", (new, experiment_id)
                    )
        return [self._record(experiment_id) for experiment_id in ids]

    def started(self, experiment_id: int, at: datetime | None = None) -> None:
        """A claimed experiment started (now, or ``at``): ``attempts += 1``, true start time.

        Parameters
        ----------
        experiment_id
            The experiment, claimed (*running*).
        at
            When it started (UTC); default now.
        """
        self.started_many({experiment_id: at or self._clock()})

    def started_many(self, starts: Mapping[int, datetime]) -> None:
        """:meth:`started` for several experiments in one transaction (a batch that started
        together: one disk sync, not one per experiment)."""
        with self._write() as conn:
            for experiment_id, at in starts.items():
                row = self._row(experiment_id)
                if row["status"] != "running":
                    raise StoreStateError(f"experiment {row['key']} is {row['status']}; claim "
                                          "it before it starts")
                conn.execute("UPDATE experiment SET attempts = attempts + 1, started_at = ? "
                             "WHERE id = ?", (at.isoformat(), experiment_id))

    def retry_failed(self) -> list[str]:
        """Put every failed experiment back to *pending* (``resume --retry-failed``).

        Returns the keys. Done and tripped experiments stay immutable; a failed campaign is
        marked running again.
        """
        with self._write() as conn:
            keys = [r["key"] for r in conn.execute(
                "SELECT key FROM experiment WHERE status = 'failed' ORDER BY id")]
            conn.execute("UPDATE experiment SET status = 'pending', y = NULL, y_axes_json = NULL,"
                         " finished_at = NULL WHERE status = 'failed'")
            conn.execute("UPDATE campaign SET status = 'running', failure = NULL, updated_at = ?",
                         (self._now(),))
        return keys

    def record(self, experiment_id: int, outcome: ExperimentOutcome) -> ExperimentRecord:
        """Commit the ``outcome`` of a running experiment (one transaction); it is final.

        Parameters
        ----------
        experiment_id
            The experiment (``ExperimentRecord.id``), claimed before it ran.
        outcome
            What the backend reported.

        Raises
        ------
        StoreStateError
            When the experiment is finished already (immutable) or was not claimed.
        """
        with self._write() as conn:
            row = self._row(experiment_id)
            if row["status"] in _schema.FINISHED:
                raise StoreStateError(
                    f"experiment {row['key']} is {row['status']} already; finished experiments "
                    "are immutable"
                )
            if row["status"] != "running":
                raise StoreStateError(
                    f"experiment {row['key']} is {row['status']}; claim it before recording"
                )
            if row["started_at"] is None:
                # Nobody said when it started: it started, and its start is taken as now.
                conn.execute("UPDATE experiment SET attempts = attempts + 1, started_at = ? "
                             "WHERE id = ?", (self._now(), experiment_id))
            conn.execute(
                "UPDATE experiment SET status = ?, y = ?, y_axes_json = ?, metrics_json = ?, "
                "traces = ?, message = ?, finished_at = ? WHERE id = ?",
                (
                    outcome.status,
                    outcome.y,
                    None if outcome.y_axes is None else dump_json(outcome.y_axes),
                    dump_json(outcome.metrics),
                    encode_traces(outcome.traces),
                    outcome.message,
                    self._now(),
                    experiment_id,
                ),
            )
        return self._record(experiment_id)

    # ------------------------------------------------------------------------------ export
