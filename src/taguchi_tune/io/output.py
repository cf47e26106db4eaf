"""Safe output files: one place that decides whether a path may be written, and writes it whole.

Every file a command writes (``design -o``, ``analyze --plot``, ``export -o``, ``report``, the
manual backend's run sheet, ``simulate --csv/--plot``) goes through this module. The rules
(docs/errors.md, "Output files"):

* **Never over an input or a store.** The command's own input files and any SQLite database
  (a campaign store, told by its header) are refused, ``--force`` or not.
* **An existing file is replaced only when it is of the kind the command writes**: the same
  extension and content that looks like it (a CSV text, an HTML page, a PNG image ...), or an
  empty file. Anything else is refused unless the user passes ``--force``. A folder is never
  replaced.
* **Missing folders are not created**: an output in a folder that does not exist is refused
  with one line naming the folder (exit 2).
* **Atomic**: the content goes to a hidden ``.NAME.tmp-PID`` file in the target folder, is
  flushed to disk and renamed over the target, so a reader sees the old file or the new one,
  never half of one. The temporary file is removed on any error, on Ctrl-C and on SIGTERM; one
  left by a process killed with ``kill -9`` is swept by the next write of the same file (the
  PID in its name no longer runs).
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import stat
import threading
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from types import FrameType
from typing import IO, Any

from taguchi_tune.errors import InputError, location

__all__ = [
    "OUTPUT_KINDS",
    "atomic_output",
    "check_output",
    "guard_output",
    "kind_of_suffix",
    "save_figure",
    "sweep_stale_temps",
    "write_bytes",
    "write_text",
]

_SQLITE_MAGIC = b"SQLite format 3\x00"
_SNIFF = 4096


def _is_text(head: bytes) -> bool:
    if b"\x00" in head:
        return False
    try:
        head.decode("utf-8")
    except UnicodeDecodeError as exc:  # a multi-byte character cut at the sniff boundary is fine
        return exc.start >= len(head) - 3
    return True


def _strip(head: bytes) -> bytes:
    return head.removeprefix(b"\xef\xbb\xbf").lstrip().lower()


def _csv_like(head: bytes) -> bool:
    if not _is_text(head):
        return False
    first = _strip(head).split(b"\n", 1)[0]
    return b"," in first or b";" in first or b"\t" in first


def _html_like(head: bytes) -> bool:
    return _is_text(head) and _strip(head).startswith((b"<!doctype html", b"<html"))


def _json_like(head: bytes) -> bool:
    return _is_text(head) and _strip(head)[:1] in (b"{", b"[")


def _svg_like(head: bytes) -> bool:
    return _is_text(head) and _strip(head).startswith((b"<?xml", b"<svg"))


#: Output kinds: the extensions each is written with and a test of an existing file's content.
OUTPUT_KINDS: dict[str, tuple[tuple[str, ...], Callable[[bytes], bool]]] = {
    "csv": ((".csv", ".tsv", ".txt"), _csv_like),
    "json": ((".json",), _json_like),
    "html": ((".html", ".htm"), _html_like),
    "md": ((".md", ".markdown"), _is_text),
    "png": ((".png",), lambda head: head.startswith(b"\x89PNG\r\n\x1a\n")),
    "svg": ((".svg",), _svg_like),
    "pdf": ((".pdf",), lambda head: head.startswith(b"%PDF")),
}


def kind_of_suffix(path: str | os.PathLike[str], default: str) -> str:
    """The output kind an extension names (``.png`` -> ``"png"``), else ``default``."""
    suffix = Path(path).suffix.lower()
    for kind, (suffixes, _test) in OUTPUT_KINDS.items():
        if suffix in suffixes:
            return kind
    return default


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.abspath(a) == os.path.abspath(b)


def check_output(
    path: str | os.PathLike[str],
    kind: str,
    *,
    inputs: Sequence[str | os.PathLike[str]] = (),
    force: bool = False,
    option: str = "--force",
    suffixes: Sequence[str] | None = None,
) -> Path:
    """Check that ``path`` may be written by a command that writes ``kind`` files.

    Parameters
    ----------
    path
        The output file.
    kind
        What the command writes: a key of :data:`OUTPUT_KINDS` (``"csv"``, ``"html"`` ...).
    inputs
        The command's input files: never written over.
    force
        Replace an existing file that is not of ``kind`` (never an input, a store or a folder).
    option
        How the user says "replace it", for the message.
    suffixes
        The extensions the output may have (``(".png", ".svg")``); ``None``: any.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    InputError
        When the folder does not exist, ``path`` is a folder, one of ``inputs``, a SQLite
        database, has an extension not in ``suffixes``, or is an existing file of another kind
        (without ``force``); nothing is written.
    """
    if kind not in OUTPUT_KINDS:
        raise ValueError(f"unknown output kind {kind!r}")
    out = Path(path)
    where = location(file=str(out))
    if str(out) in ("", "."):
        raise InputError("empty output file name")
    folder = out.parent
    if not folder.is_dir():
        what = "is not a folder" if folder.exists() else "does not exist"
        raise InputError(f"the output folder {folder} {what} (create it first)", where)
    for given in inputs:
        if _same_file(out, Path(given)):
            raise InputError("is an input of this command; refusing to write over it "
                             "(choose another output file)", where)
    if out.is_dir():
        raise InputError("is a folder; give a file name", where)
    head = b""
    if out.exists():
        with open(out, "rb") as handle:  # an unreadable file: PermissionError, one line upstream
            head = handle.read(_SNIFF)
    if head.startswith(_SQLITE_MAGIC):
        raise InputError("is a SQLite database (a campaign store?); refusing to write over it",
                         where)
    if suffixes is not None and out.suffix.lower() not in suffixes:
        raise InputError(f"the output must end in {_either(suffixes)}", where)
    if not out.exists():
        return out
    suffixes, looks_like = OUTPUT_KINDS[kind]
    if not force and head and not (out.suffix.lower() in suffixes and looks_like(head)):
        raise InputError(f"exists and is not a {kind.upper()} file this command writes; "
                         f"refusing to replace it (pass {option} to replace it)", where)
    return out


def _either(suffixes: Sequence[str]) -> str:
    return (f"{', '.join(suffixes[:-1])} or {suffixes[-1]}" if len(suffixes) > 1
            else suffixes[0])


def guard_output(
    path: str | os.PathLike[str],
    suffixes: Sequence[str],
    *,
    inputs: Sequence[str | os.PathLike[str]] = (),
    force: bool = False,
    option: str = "--force",
    others: Sequence[str | os.PathLike[str] | None] = (),
) -> tuple[Path, str]:
    """The output guard of a command, called before it does any work: path and format.

    Every command that writes a file calls this (or :func:`check_output`) first, so that a
    refused output costs nothing: the extension names the format (one of ``suffixes``), and
    :func:`check_output`'s rules apply (never over an input or a store, an existing file of
    another kind only with ``force``, the folder must exist).

    Parameters
    ----------
    path
        The output file.
    suffixes
        The extensions the command writes (``(".json",)``, ``(".png", ".svg", ".pdf")``), each
        the extension of a kind of :data:`OUTPUT_KINDS`.
    inputs, force, option
        As for :func:`check_output`.
    others
        The command's other outputs: one file may not be written twice.

    Returns
    -------
    (pathlib.Path, str)
        ``path`` and the output kind its extension names (``"png"``).

    Raises
    ------
    InputError
        As :func:`check_output`, and when ``path`` is another output of the same command.
    """
    out = Path(path)
    for other in others:
        if other is not None and _same_file(out, Path(other)):
            raise InputError("is named for two outputs of this command; give each its own "
                             "file", location(file=str(out)))
    kind = kind_of_suffix(out, "")
    check_output(out, kind or "csv", inputs=inputs, force=force, option=option,
                 suffixes=tuple(s.lower() for s in suffixes))
    return out, kind


# ------------------------------------------------------------------------- temporary files

_TEMP = re.compile(r"^\.(?P<name>.+)\.tmp-(?P<pid>\d+)$")
_live: set[Path] = set()
_live_lock = threading.Lock()


def _temp_name(out: Path) -> Path:
    return out.with_name(f".{out.name}.tmp-{os.getpid()}")


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it runs, as another user
        return True
    except OverflowError:
        return False
    return True


def sweep_stale_temps(path: str | os.PathLike[str]) -> list[Path]:
    """Remove the ``.NAME.tmp-PID`` files of ``path`` left by processes that no longer run.

    Returns
    -------
    list of pathlib.Path
        The files removed.
    """
    out = Path(path)
    removed: list[Path] = []
    try:
        entries = list(out.parent.glob(f".{_glob_escape(out.name)}.tmp-*"))
    except OSError:
        return removed
    for entry in entries:
        match = _TEMP.match(entry.name)
        if match is None or match.group("name") != out.name:
            continue
        if _pid_alive(int(match.group("pid"))):
            continue
        with contextlib.suppress(FileNotFoundError):
            entry.unlink()
            removed.append(entry)
    return removed


def _glob_escape(name: str) -> str:
    return re.sub(r"([*?\[])", r"[\1]", name)


def _remove_live() -> None:
    with _live_lock:
        for tmp in list(_live):
            with contextlib.suppress(OSError):
                tmp.unlink()
            _live.discard(tmp)


class _Terminated(BaseException):
    """Raised in the main thread by SIGTERM while an output is being written."""


@contextlib.contextmanager
def _sigterm_cleans() -> Iterator[None]:
    # SIGINT raises KeyboardInterrupt, which the ``finally`` of atomic_output handles; SIGTERM
    # kills without unwinding, so while a temporary file exists it is turned into an exception
    # and re-delivered once the file is gone.
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGTERM)
    if previous is signal.SIG_IGN:  # SIGTERM does not stop this process: nothing to clean
        yield
        return
    if previous is None:  # installed outside Python: restore the default instead
        previous = signal.SIG_DFL

    def handler(signum: int, frame: FrameType | None) -> None:
        raise _Terminated

    try:
        signal.signal(signal.SIGTERM, handler)
    except (ValueError, OSError):  # not settable here (embedded interpreter)
        yield
        return
    try:
        yield
    except _Terminated:
        _remove_live()
        signal.signal(signal.SIGTERM, previous)
        os.kill(os.getpid(), signal.SIGTERM)
        raise SystemExit(128 + signal.SIGTERM) from None
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike[str], binary: bool = False) -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; on success it replaces ``path`` atomically.

    The checks of :func:`check_output` are not made here (the caller makes them first, with its
    inputs and ``--force``). Stale temporary files of ``path`` are swept first.

    Parameters
    ----------
    path
        The file to write.
    binary
        Yield a binary handle instead of a UTF-8 text one (``newline=""``: the writer decides
        line endings).

    Yields
    ------
    file object
        Write the whole content to it; nothing is visible at ``path`` until the block ends
        without an exception.
    """
    out = Path(path)
    sweep_stale_temps(out)
    tmp = _temp_name(out)
    with _sigterm_cleans():
        with _live_lock:
            _live.add(tmp)
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
            with contextlib.suppress(OSError):  # a replaced file keeps its permissions
                os.chmod(fd, stat.S_IMODE(os.stat(out).st_mode))
            handle: IO[Any] = (os.fdopen(fd, "wb") if binary
                               else os.fdopen(fd, "w", encoding="utf-8", newline=""))
            with handle:
                yield handle
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(tmp, out)
        finally:
            with _live_lock:
                _live.discard(tmp)
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()


def write_text(
    path: str | os.PathLike[str],
    text: str,
    kind: str,
    *,
    inputs: Sequence[str | os.PathLike[str]] = (),
    force: bool = False,
) -> Path:
    """Check ``path`` (:func:`check_output`) and write ``text`` to it atomically (UTF-8).

    Returns
    -------
    pathlib.Path
        The file written.
    """
    out = check_output(path, kind, inputs=inputs, force=force)
    with atomic_output(out) as handle:
        handle.write(text)
    return out


def save_figure(fig: Any, path: str | os.PathLike[str], dpi: float | None = None) -> None:
    """Write a matplotlib figure atomically, in the format its suffix names, then close it.

    The path is the caller's to check (:func:`check_output`) before the figure is drawn.
    """
    import matplotlib.pyplot as plt

    try:
        with atomic_output(path, binary=True) as handle:
            fig.savefig(handle, format=kind_of_suffix(path, "png"), dpi=dpi)
    finally:
        plt.close(fig)


def write_bytes(
    path: str | os.PathLike[str],
    data: bytes,
    kind: str,
    *,
    inputs: Sequence[str | os.PathLike[str]] = (),
    force: bool = False,
) -> Path:
    """Check ``path`` (:func:`check_output`) and write ``data`` to it atomically.

    Returns
    -------
    pathlib.Path
        The file written.
    """
    out = check_output(path, kind, inputs=inputs, force=force)
    with atomic_output(out, binary=True) as handle:
        handle.write(data)
    return out
