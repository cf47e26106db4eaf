"""Creating a store file atomically: built complete in a temporary file, then linked into place.

A crash at any point leaves either no store or a complete one (schema and campaign row), never
a half-written file that a later ``resume`` would have to make sense of. At worst a hidden
``.F.sqlite.creating-PID`` file stays behind; the next create with the same pid overwrites it.
"""

from __future__ import annotations

import os
import sqlite3
from collections.abc import Mapping
from typing import Any

from taguchi_tune import __version__
from taguchi_tune.campaign import _schema
from taguchi_tune.campaign._records import dump_json
from taguchi_tune.errors import InputError

__all__ = ["write_new_store"]


def _exists(target: str) -> InputError:
    return InputError(f"store {target} already exists",
                      hint=f"continue it with `taguchi-tune resume {target}` or choose another "
                           "--store")


def write_new_store(
    target: str, name: str, config: Mapping[str, Any], source_text: str, now: str
) -> None:
    """Write a new store at ``target`` (the caller holds its lock).

    Raises
    ------
    InputError
        When ``target`` exists.
    """
    if os.path.exists(target):
        raise _exists(target)
    tmp = os.path.join(
        os.path.dirname(target) or ".", f".{os.path.basename(target)}.creating-{os.getpid()}"
    )
    for leftover in (tmp, f"{tmp}-wal", f"{tmp}-shm"):
        if os.path.exists(leftover):
            os.unlink(leftover)
    try:
        conn = sqlite3.connect(tmp, isolation_level=None)
        try:
            conn.execute("PRAGMA journal_mode = WAL")  # persistent: recorded in the file header
            conn.execute("BEGIN IMMEDIATE")
            _schema.create_schema(conn)
            conn.execute(
                "INSERT INTO campaign (id, name, config_json, source_text, created_at, "
                "updated_at, status, writer) VALUES (1, ?, ?, ?, ?, ?, 'running', ?)",
                (name, dump_json(config, ordered=True), source_text, now, now, __version__),
            )
            conn.execute("COMMIT")
        finally:
            conn.close()  # checkpoints the WAL into the file and removes it
        _fsync(tmp)
        try:
            # link() fails if the target appeared meanwhile, unlike rename(): never clobber.
            os.link(tmp, target)
        except FileExistsError:
            raise _exists(target) from None
        except OSError:  # a file system without hard links; the lock keeps other writers out
            if os.path.exists(target):
                raise _exists(target) from None
            os.replace(tmp, target)
        _fsync(os.path.dirname(os.path.abspath(target)))
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _fsync(path: str) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems cannot fsync a directory; durability there is theirs
    finally:
        os.close(fd)
