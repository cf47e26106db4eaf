"""The store's row-by-row read API (docs/store.md, "Reading rows one by one").

``stage_rows`` and ``experiment_rows`` give each row as stored and decode it on demand to the
record the store's own readers return; a damaged row is damage of that row alone; the
incremental query returns exactly the rows that can have changed.
"""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import pytest
from paper_campaign import finished_analytic_store

from taguchi_tune.campaign._reader import StoreDamaged
from taguchi_tune.campaign.store import CampaignStore, StoredRow


@pytest.fixture(scope="module")
def finished_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished store of the paper's campaign on the analytic backend."""
    return finished_analytic_store(tmp_path_factory.mktemp("rows"))


def test_rows_decode_to_the_store_s_records(finished_store):
    store = CampaignStore.open(finished_store, readonly=True)
    try:
        stages = store.stage_rows()
        assert [r.decode() for r in stages] == store.stages()
        assert [r.stage_index for r in stages] == list(range(len(stages)))
        rows = store.experiment_rows()
        by_id = {r.id: r.decode() for r in rows}
        assert sorted(by_id.values(), key=lambda e: e.id) == sorted(store.experiments(),
                                                                     key=lambda e: e.id)
        assert store.experiment_count() == len(rows) == len(by_id)
        assert all(r.status == by_id[r.id].status for r in rows)
        assert all(isinstance(r, StoredRow) and r.stage_index is None for r in rows)
    finally:
        store.close()


def _edit(path: Path, *sql: tuple[str, tuple[object, ...]]) -> None:
    """Hand edits of a store's file (its triggers dropped first: they keep final rows final)."""
    conn = sqlite3.connect(path)
    for (trigger,) in conn.execute("SELECT name FROM sqlite_master WHERE type = 'trigger'"
                                   ).fetchall():
        conn.execute(f"DROP TRIGGER {trigger}")
    for statement, params in sql:
        conn.execute(statement, params)
    conn.commit()
    conn.close()


def _query(path: Path, sql: str) -> list[tuple[object, ...]]:
    conn = sqlite3.connect(path)
    try:
        return conn.execute(sql).fetchall()
    finally:
        conn.close()


def test_the_incremental_query_returns_the_rows_that_can_have_changed(finished_store, tmp_path):
    path = tmp_path / "c.sqlite"
    shutil.copy(finished_store, path)
    ids = [int(row[0]) for row in _query(path, "SELECT id FROM experiment ORDER BY id")]
    # Two rows failed (to be run again by resume: not final).
    _edit(path, ("UPDATE experiment SET status = 'failed' WHERE id IN (?, ?)", (ids[3], ids[7])))
    store = CampaignStore.open(path, readonly=True)
    try:
        newer = ids[-5]
        got = {r.id for r in store.experiment_rows(newer_than=newer, recheck=[ids[1]])}
        # Higher ids, the two rows not final, and the one asked for again: nothing else.
        assert got == {*ids[-4:], ids[3], ids[7], ids[1]}
        assert {r.id for r in store.experiment_rows(newer_than=ids[-1])} == {ids[3], ids[7]}
    finally:
        store.close()


def test_a_damaged_row_is_damage_of_that_row_alone(finished_store, tmp_path):
    path = tmp_path / "c.sqlite"
    shutil.copy(finished_store, path)
    first = _query(path, "SELECT id, key FROM experiment ORDER BY id")[0]
    _edit(path, ("UPDATE experiment SET request_json = '{' WHERE id = ?", (first[0],)),
          ("UPDATE stage SET plan_json = 'not json' WHERE idx = 1", ()))
    store = CampaignStore.open(path, readonly=True)
    try:
        rows = store.experiment_rows()
        bad = [r for r in rows if r.id == first[0]]
        with pytest.raises(StoreDamaged, match=f"experiment '{first[1]}', column request_json"):
            bad[0].decode()
        assert all(r.decode().id == r.id for r in rows if r.id != first[0])
        stages = store.stage_rows()
        with pytest.raises(StoreDamaged, match=r"stage 1 \('[^']+'\), column plan_json"):
            stages[1].decode()
        assert stages[1].stage_index == 1  # its place is still known
        assert [s.decode().index for s in stages if s.stage_index != 1] == [
            i for i in range(len(stages)) if i != 1]
    finally:
        store.close()
