"""Damaged stores: one line saying what is damaged and what can still be read; read-only opens
leave nothing behind."""

from __future__ import annotations

import re
import shutil
import sqlite3
from pathlib import Path

import pytest
from paper_campaign import finished_analytic_store

from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.cli import main


@pytest.fixture(scope="module")
def finished_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished store of the paper's campaign on the analytic backend."""
    return finished_analytic_store(tmp_path_factory.mktemp("finished"))


# Hand edits that damage a store, and what the message must name.
DAMAGES = {
    "no-campaign-row": ("DELETE FROM campaign", r"the campaign row is missing"),
    "config-not-json": ("UPDATE campaign SET config_json = '{oops'",
                        r"the campaign row, column config_json"),
    "summary-not-json": ("UPDATE campaign SET summary_json = '[1,'",
                         r"the campaign row, column summary_json"),
    "plan-not-json": ("UPDATE stage SET plan_json = 'not json' WHERE idx = 0",
                      r"stage 0 \('[^']+'\), column plan_json"),
    "plan-wrong-shape": ("UPDATE stage SET plan_json = '[1, 2]' WHERE idx = 0",
                         r"damaged"),
    "request-not-json": ("UPDATE experiment SET request_json = '{' WHERE id = 1",
                         r"experiment '[^']+', column request_json"),
    "request-wrong-fields": ("UPDATE experiment SET request_json = '{\"key\": 1}' WHERE id = 1",
                             r"experiment '[^']+'"),
    "no-stage-table": ("DROP TABLE stage", r"missing table\(s\) stage"),
    "missing-column": ("ALTER TABLE experiment DROP COLUMN attempts",
                       r"table experiment lacks column\(s\) attempts"),
}
# Which commands read what: a command that does not read the damaged part may succeed.
READS = {
    "status": {"no-campaign-row", "config-not-json", "summary-not-json", "plan-not-json",
               "plan-wrong-shape", "no-stage-table", "missing-column"},
    "export": {"plan-not-json", "request-not-json", "request-wrong-fields", "no-stage-table",
               "missing-column", "config-not-json", "summary-not-json", "no-campaign-row"},
    "report": set(DAMAGES),
    "resume": {"no-campaign-row", "config-not-json", "summary-not-json", "no-stage-table",
               "missing-column"},
}


def _damage(store: Path, sql: str) -> None:
    conn = sqlite3.connect(store)
    conn.executescript("DROP TRIGGER experiment_finished_is_immutable; "
                       "DROP TRIGGER experiment_state_machine; " + sql)
    conn.commit()
    conn.close()


def _argv(command: str, store: Path, folder: Path) -> list[str]:
    if command == "export":
        return ["export", str(store), "-o", str(folder / "e.json")]
    if command == "report":
        return ["report", str(store), "-o", str(folder / "r.html")]
    return [command, str(store), "--json", "--quiet"] if command == "resume" else [
        command, str(store), "--json"]


@pytest.mark.parametrize("command", sorted(READS))
@pytest.mark.parametrize("damage", sorted(DAMAGES))
def test_damaged_store_is_one_line(command: str, damage: str, finished_store: Path,
                                   tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    if damage not in READS[command]:
        pytest.skip(f"{command} does not read what {damage} damages")
    store = tmp_path / "camp.sqlite"
    shutil.copy(finished_store, store)
    sql, named = DAMAGES[damage]
    _damage(store, sql)
    before = sorted(p.name for p in tmp_path.iterdir())
    code = main(_argv(command, store, tmp_path))
    err = capsys.readouterr().err
    lines = err.splitlines()
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err
    assert lines[0].startswith(f"taguchi-tune {command}: error: store {store}")
    assert "damaged" in lines[0] and re.search(named, lines[0]), lines[0]
    after = sorted(p.name for p in tmp_path.iterdir())
    assert after == before  # no report, no export, no -wal / -shm / .lock


def test_damage_message_says_what_can_still_be_read(finished_store: Path,
                                                    tmp_path: Path) -> None:
    store = tmp_path / "camp.sqlite"
    shutil.copy(finished_store, store)
    _damage(store, "UPDATE stage SET plan_json = 'x' WHERE idx = 2")
    with CampaignStore.open(store, readonly=True) as reader:
        n = len(reader.experiments())
        done = len(reader.experiments(status="done"))
        assert reader.campaign().name  # the campaign row is fine
        with pytest.raises(Exception, match=rf"still readable: campaign '[^']+', \d+ stages, "
                                            rf"{n} experiments \({done} done\)"):
            reader.stages()


def test_truncated_store(finished_store: Path, tmp_path: Path,
                         capsys: pytest.CaptureFixture[str]) -> None:
    store = tmp_path / "camp.sqlite"
    data = finished_store.read_bytes()
    store.write_bytes(data[: len(data) // 3])
    for argv in (["status", str(store)], ["export", str(store), "-o", str(tmp_path / "e.csv")]):
        code = main(argv)
        err = capsys.readouterr().err
        assert code == 2, err
        assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["camp.sqlite"]


@pytest.mark.parametrize("command", ["status", "export", "report"])
def test_read_only_commands_leave_no_sidecar_files(command: str, finished_store: Path,
                                                   tmp_path: Path) -> None:
    store = tmp_path / "camp.sqlite"
    shutil.copy(finished_store, store)
    before = store.read_bytes()
    assert main(_argv(command, store, tmp_path)) == 0
    names = {p.name for p in tmp_path.iterdir()}
    assert not {"camp.sqlite-wal", "camp.sqlite-shm", "camp.sqlite.lock"} & names, names
    assert store.read_bytes() == before


def test_read_only_open_sees_an_uncheckpointed_wal(finished_store: Path, tmp_path: Path) -> None:
    # A writer killed before its last checkpoint leaves committed rows in -wal only: a
    # read-only open must still see them (so it may not read the main file alone).
    store = tmp_path / "camp.sqlite"
    shutil.copy(finished_store, store)
    writer = sqlite3.connect(store)
    writer.execute("PRAGMA wal_autocheckpoint = 0")
    writer.execute("UPDATE campaign SET name = 'renamed in the WAL'")
    writer.commit()
    assert (tmp_path / "camp.sqlite-wal").stat().st_size > 0
    with CampaignStore.open(store, readonly=True) as reader:
        assert reader.campaign().name == "renamed in the WAL"
    writer.close()
