"""The safe-output rules (docs/errors.md, "Output files"): refusals, atomic writes, temp files."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from taguchi_tune.errors import InputError
from taguchi_tune.io.output import (
    atomic_output,
    check_output,
    kind_of_suffix,
    sweep_stale_temps,
    write_text,
)


def _listing(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def test_new_file_is_written_whole(tmp_path: Path) -> None:
    out = write_text(tmp_path / "runs.csv", "a,b\n1,2\n", "csv")
    assert out.read_text() == "a,b\n1,2\n"
    assert _listing(tmp_path) == {"runs.csv": b"a,b\n1,2\n"}  # no temporary file left


def test_own_kind_is_replaced(tmp_path: Path) -> None:
    (tmp_path / "runs.csv").write_text("old,sheet\n1,2\n")
    write_text(tmp_path / "runs.csv", "new,sheet\n", "csv")
    assert (tmp_path / "runs.csv").read_text() == "new,sheet\n"


def test_empty_file_is_replaced(tmp_path: Path) -> None:
    (tmp_path / "r.html").touch()
    write_text(tmp_path / "r.html", "<!DOCTYPE html>\n", "html")
    assert (tmp_path / "r.html").read_text() == "<!DOCTYPE html>\n"


@pytest.mark.parametrize(("name", "content", "kind"), [
    ("notes.csv", b"just some words\nmore\n", "csv"),          # text, but not a table
    ("design.toml", b"name = 'a, b'\n", "csv"),                 # a table-like line, wrong suffix
    ("r.html", b"# a Markdown file\n", "html"),
    ("plot.png", b"not a png", "png"),
    ("export.json", b"a,b\n", "json"),
    ("data.csv", b"\x00\x01binary", "csv"),
])
def test_other_kinds_are_refused_unless_forced(tmp_path: Path, name: str, content: bytes,
                                               kind: str) -> None:
    target = tmp_path / name
    target.write_bytes(content)
    with pytest.raises(InputError, match="--force"):
        check_output(target, kind)
    assert target.read_bytes() == content
    assert check_output(target, kind, force=True) == target


def test_a_store_is_never_replaced(tmp_path: Path) -> None:
    store = tmp_path / "camp.html"  # a store whose name ends in .html
    sqlite3.connect(store).execute("CREATE TABLE t (x)").connection.commit()
    before = store.read_bytes()
    for force in (False, True):
        with pytest.raises(InputError, match="SQLite database"):
            write_text(store, "<!DOCTYPE html>", "html", force=force)
    assert store.read_bytes() == before


def test_an_input_is_never_replaced(tmp_path: Path) -> None:
    design = tmp_path / "F.csv"
    design.write_text("a,b\n1,2\n")
    for given in (design, tmp_path / "." / "F.csv"):
        with pytest.raises(InputError, match="input of this command"):
            check_output(given, "csv", inputs=[design], force=True)
    link = tmp_path / "link.csv"
    link.symlink_to(design)
    with pytest.raises(InputError, match="input of this command"):
        check_output(link, "csv", inputs=[design], force=True)


def test_missing_folder_and_folder_target(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        check_output(tmp_path / "nope" / "x.csv", "csv")
    assert not (tmp_path / "nope").exists()  # never created
    (tmp_path / "dir.csv").mkdir()
    with pytest.raises(InputError, match="is a folder"):
        check_output(tmp_path / "dir.csv", "csv", force=True)
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="not a folder"):
        check_output(tmp_path / "file" / "x.csv", "csv")


def test_kind_of_suffix() -> None:
    assert kind_of_suffix("a.SVG", "png") == "svg"
    assert kind_of_suffix("a.pdf", "png") == "pdf"
    assert kind_of_suffix("a", "png") == "png"


def test_failed_write_keeps_old_file_and_leaves_no_temp(tmp_path: Path) -> None:
    target = tmp_path / "runs.csv"
    target.write_text("old,content\n")
    with pytest.raises(RuntimeError), atomic_output(target) as handle:
        handle.write("half a ")
        raise RuntimeError("the writer died")
    assert _listing(tmp_path) == {"runs.csv": b"old,content\n"}


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_stale_temps_of_dead_processes_are_swept(tmp_path: Path) -> None:
    target = tmp_path / "report.html"
    dead = tmp_path / f".report.html.tmp-{_dead_pid()}"
    dead.write_text("half")
    alive = tmp_path / f".report.html.tmp-{os.getppid()}"  # a running process: kept
    alive.write_text("in progress")
    other = tmp_path / f".other.html.tmp-{_dead_pid()}"  # another file's: not ours to sweep
    other.write_text("x")
    assert sweep_stale_temps(target) == [dead]
    write_text(target, "<!DOCTYPE html>", "html")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [alive.name, other.name, "report.html"])


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_removes_the_temp_file(tmp_path: Path, sig: signal.Signals) -> None:
    target = tmp_path / "out.csv"
    script = textwrap.dedent(f"""
        import sys, time
        from taguchi_tune.io.output import atomic_output
        with atomic_output({str(target)!r}) as handle:
            handle.write("a,b\\n")
            handle.flush()
            print("writing", flush=True)
            time.sleep(30)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "writing"
    assert any(p.name.startswith(".out.csv.tmp-") for p in tmp_path.iterdir())
    proc.send_signal(sig)
    proc.wait(timeout=20)
    assert proc.returncode != 0
    assert list(tmp_path.iterdir()) == []  # neither the temp file nor a half output


def test_replaced_file_keeps_its_permissions(tmp_path: Path) -> None:
    target = tmp_path / "runs.csv"
    target.write_text("a,b\n")
    target.chmod(0o640)
    write_text(target, "c,d\n", "csv")
    assert target.stat().st_mode & 0o777 == 0o640
