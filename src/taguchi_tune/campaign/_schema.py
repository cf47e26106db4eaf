"""The SQLite layout of a campaign store, its version and the checks made when a file is opened.

``PRAGMA application_id`` marks a file as a taguchi-tune store (so a foreign SQLite database is
told apart from an old store) and ``PRAGMA user_version`` holds the schema version (the SQLite
convention for application file formats, https://www.sqlite.org/pragma.html#pragma_user_version).
The experiment state machine is enforced twice: in Python with clear messages, and by triggers
here so that no code path (nor a hand-edited store) can rewrite a finished experiment.
"""

from __future__ import annotations

import sqlite3

from taguchi_tune.backends.base import OUTCOME_STATUSES
from taguchi_tune.errors import InputError

__all__ = [
    "APPLICATION_ID",
    "EXPERIMENT_STATUSES",
    "FINISHED",
    "SCHEMA_VERSION",
    "STAGE_ROLES",
    "STAGE_STATUSES",
    "CAMPAIGN_STATUSES",
    "check_store",
    "create_schema",
]

#: "TgTn" as a 32-bit big-endian integer.
APPLICATION_ID = 0x5467546E
#: Version of the layout below. Version 0 was the pre-release layout (no attempts counter, no
#: per-axis y); ``tests/fixtures/store_schema_v0.sqlite`` keeps one to test the message.
#: Version 2 added stage roles and parents, the campaign's failure reason and elapsed time
#: across processes, and failed experiments that ``resume --retry-failed`` may run again.
SCHEMA_VERSION = 2

CAMPAIGN_STATUSES = ("running", "complete", "failed")
STAGE_STATUSES = ("planned", "running", "done")
#: What a stage is for (:data:`taguchi_tune.tuning.base.Role`).
STAGE_ROLES = ("baseline", "stage", "confirmation", "trial", "identification")
EXPERIMENT_STATUSES = ("pending", "running", *OUTCOME_STATUSES)
FINISHED = OUTCOME_STATUSES

_SQLITE_MAGIC = b"SQLite format 3\x00"

_DDL = f"""
CREATE TABLE campaign (
    id            INTEGER PRIMARY KEY CHECK (id = 1),
    name          TEXT NOT NULL,
    config_json   TEXT NOT NULL,
    source_text   TEXT NOT NULL,
    created_at    TEXT NOT NULL,
    updated_at    TEXT NOT NULL,
    status        TEXT NOT NULL CHECK (status IN {CAMPAIGN_STATUSES}),
    summary_json  TEXT,
    failure       TEXT,
    backend_json  TEXT,
    elapsed_s     REAL NOT NULL DEFAULT 0 CHECK (elapsed_s >= 0),
    writer        TEXT NOT NULL
);
CREATE TABLE stage (
    id                 INTEGER PRIMARY KEY,
    idx                INTEGER NOT NULL UNIQUE,
    name               TEXT NOT NULL,
    kind               TEXT NOT NULL,
    study              TEXT NOT NULL DEFAULT '',
    parent             INTEGER,
    plan_json          TEXT NOT NULL,
    analysis_json      TEXT,
    decision_json      TEXT,
    confirmation_json  TEXT,
    status             TEXT NOT NULL CHECK (status IN {STAGE_STATUSES}),
    created_at         TEXT NOT NULL,
    updated_at         TEXT NOT NULL
);
CREATE TABLE experiment (
    id            INTEGER PRIMARY KEY,
    stage_id      INTEGER NOT NULL REFERENCES stage(id),
    seq           INTEGER NOT NULL,
    key           TEXT NOT NULL UNIQUE,
    request_json  TEXT NOT NULL,
    status        TEXT NOT NULL CHECK (status IN {EXPERIMENT_STATUSES}),
    y             REAL,
    y_axes_json   TEXT,
    metrics_json  TEXT,
    traces        BLOB,
    message       TEXT NOT NULL DEFAULT '',
    attempts      INTEGER NOT NULL DEFAULT 0 CHECK (attempts >= 0),
    created_at    TEXT NOT NULL,
    started_at    TEXT,
    finished_at   TEXT,
    CHECK (status <> 'done' OR y IS NOT NULL),
    CHECK ((status IN {FINISHED}) = (finished_at IS NOT NULL))
);
CREATE INDEX experiment_by_stage ON experiment(stage_id, seq);
CREATE INDEX experiment_by_status ON experiment(status);

-- Finished experiments are immutable (Optuna's FrozenTrial): no update, no delete; the one
-- exception is a failed experiment put back to pending to be run again (resume --retry-failed).
CREATE TRIGGER experiment_finished_is_immutable
BEFORE UPDATE ON experiment WHEN OLD.status IN {FINISHED}
    AND NOT (OLD.status = 'failed' AND NEW.status = 'pending')
BEGIN SELECT RAISE(ABORT, 'finished experiments are immutable'); END;
CREATE TRIGGER experiment_finished_not_deleted
BEFORE DELETE ON experiment WHEN OLD.status IN {FINISHED}
BEGIN SELECT RAISE(ABORT, 'finished experiments are immutable'); END;
-- pending -> running -> done | failed | tripped, and running -> pending (interrupted run).
CREATE TRIGGER experiment_state_machine
BEFORE UPDATE OF status ON experiment
WHEN NOT (
    (OLD.status = 'pending' AND NEW.status IN ('pending', 'running'))
    OR (OLD.status = 'failed' AND NEW.status = 'pending')
    OR (OLD.status = 'running'
        AND NEW.status IN ('running', 'pending', 'done', 'failed', 'tripped'))
)
BEGIN SELECT RAISE(ABORT, 'illegal experiment state transition'); END;
"""

_TABLES = {"campaign", "stage", "experiment"}


def create_schema(conn: sqlite3.Connection) -> None:
    """Write the current layout into an empty database (inside the caller's transaction)."""
    for statement in _DDL.split(";\n"):
        if statement.strip():
            conn.execute(statement)
    conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
    conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")


def check_header(path: str) -> None:
    """Raise :class:`InputError` unless ``path`` starts like a SQLite database file."""
    try:
        with open(path, "rb") as handle:
            head = handle.read(len(_SQLITE_MAGIC))
    except FileNotFoundError:
        raise InputError(f"store {path} does not exist") from None
    except IsADirectoryError:
        raise InputError(f"store {path} is a directory, not a campaign store") from None
    if head != _SQLITE_MAGIC:
        raise InputError(f"{path} is not a taguchi-tune campaign store (not a SQLite database)")


def check_store(conn: sqlite3.Connection, path: str) -> None:
    """Raise :class:`InputError` unless ``conn`` is a taguchi-tune store of this schema version."""
    try:
        app_id = conn.execute("PRAGMA application_id").fetchone()[0]
        version = conn.execute("PRAGMA user_version").fetchone()[0]
        tables = {
            row[0] for row in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
        }
    except sqlite3.DatabaseError as exc:
        raise InputError(f"{path} is not a taguchi-tune campaign store ({exc})") from None
    if app_id != APPLICATION_ID:
        raise InputError(
            f"{path} is a SQLite database but not a taguchi-tune campaign store "
            f"(application_id {app_id:#x})"
        )
    if version != SCHEMA_VERSION:
        if version < SCHEMA_VERSION:
            advice = ("start the campaign again in a new store, or read this one with the "
                      "taguchi-tune release that wrote it")
            hint = "`taguchi-tune run CAMPAIGN.toml --store NEW.sqlite`"
        else:
            advice = "upgrade taguchi-tune to read it"
            hint = "pip install -U taguchi-tune"
        raise InputError(
            f"store {path} was written by schema version {version}; this taguchi-tune reads "
            f"version {SCHEMA_VERSION}; {advice}", hint=hint)
    if not _TABLES <= tables:
        raise InputError(
            f"store {path} is damaged: missing table(s) {', '.join(sorted(_TABLES - tables))}"
        )
    for table, expected in _expected_columns().items():
        try:
            present = {row[1] for row in conn.execute(f"PRAGMA table_info({table})")}
        except sqlite3.DatabaseError as exc:
            raise InputError(f"store {path} is damaged: table {table} ({exc})") from None
        missing = [c for c in expected if c not in present]
        if missing:
            raise InputError(f"store {path} is damaged: table {table} lacks column(s) "
                             f"{', '.join(missing)}")


_COLUMNS: dict[str, tuple[str, ...]] = {}


def _expected_columns() -> dict[str, tuple[str, ...]]:
    # The columns of this version's layout, read once from the DDL itself.
    if not _COLUMNS:
        conn = sqlite3.connect(":memory:")
        try:
            create_schema(conn)
            for table in sorted(_TABLES):
                _COLUMNS[table] = tuple(
                    row[1] for row in conn.execute(f"PRAGMA table_info({table})"))
        finally:
            conn.close()
    return _COLUMNS
