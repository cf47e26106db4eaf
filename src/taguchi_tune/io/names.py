"""Names and paths that come from the user's files: validated at the door, escaped on the way out.

Factor, axis, motor and campaign names end up in terminal tables, CSV headers, HTML and
Markdown reports, figure labels and file names. They are checked once when a file is read
(:func:`check_name`: printable, no surrounding blanks, at most :data:`MAX_NAME_LENGTH`
characters) and every writer escapes them for its own syntax (:func:`terminal_text`,
:func:`csv_text`, :func:`plot_text`; the report has its own HTML and Markdown escaping).
A name that becomes a file name goes through :func:`file_stem`, and a path written in a file is
resolved against that file's folder by :func:`resolve_from` (docs/errors.md, "Names and paths").
"""

from __future__ import annotations

import os
import re
import unicodedata
from pathlib import Path

from taguchi_tune.errors import InputError

__all__ = [
    "MAX_NAME_LENGTH",
    "check_name",
    "csv_text",
    "file_stem",
    "plot_text",
    "resolve_from",
    "terminal_text",
]

#: The longest name accepted (characters).
MAX_NAME_LENGTH = 64

_UNSAFE_FILE = re.compile(r"[^A-Za-z0-9._+-]+")


def check_name(name: object, what: str = "name", where: str | None = None,
               max_length: int = MAX_NAME_LENGTH) -> str:
    """Return ``name`` if it is a usable name, else raise :class:`InputError`.

    Parameters
    ----------
    name
        The name as read (anything: a TOML value may be a number).
    what
        What it names, for the message (``"factor name"``, ``"axis name"``).
    where
        Where it was read (``"runs.csv, line 1, column 3"``).
    max_length
        The longest name accepted.

    Returns
    -------
    str
        The name, unchanged.

    Raises
    ------
    InputError
        When it is not a string, empty, longer than ``max_length``, has leading or trailing
        blanks or contains a character that is not printable (control characters, line breaks,
        escape sequences).
    """
    if not isinstance(name, str):
        raise InputError(f"{what} must be text, got {name!r}", where)
    if not name:
        raise InputError(f"{what} is empty", where)
    if len(name) > max_length:
        raise InputError(f"{what} {name[:20]!r}... is longer than {max_length} characters",
                         where)
    if name != name.strip():
        raise InputError(f"{what} {name!r} has leading or trailing blanks", where)
    if not name.isprintable():
        raise InputError(f"{what} {name!r} contains a character that is not printable", where)
    return name


def file_stem(name: str, default: str = "campaign", max_length: int = 64) -> str:
    """A file-name-safe form of ``name``: ``[A-Za-z0-9._+-]`` only, no leading dot.

    ``"../../evil"`` becomes ``"evil"``, ``"M5 stage 1"`` becomes ``"M5_stage_1"``; a name
    with nothing usable gives ``default``.
    """
    ascii_name = unicodedata.normalize("NFKD", name).encode("ascii", "ignore").decode()
    stem = _UNSAFE_FILE.sub("_", ascii_name)
    stem = re.sub(r"\.{2,}", ".", stem).strip("._-")[:max_length].rstrip("._-")
    return stem or default


def resolve_from(base_file: str | os.PathLike[str], value: str | os.PathLike[str],
                 where: str | None = None, allow_absolute: bool = True) -> Path:
    """Resolve a path written in ``base_file`` against that file's folder.

    A relative path may not leave the folder (``../x`` is refused, symbolic links included);
    an absolute path is taken as the user wrote it, unless ``allow_absolute`` is false.

    Parameters
    ----------
    base_file
        The file the path was read from (a campaign file, a store), or a folder.
    value
        The path as written there.
    where
        Where it was read, for the message (``"camp.toml, line 7, key 'backend.sheet'"``).
    allow_absolute
        Accept an absolute path.

    Returns
    -------
    pathlib.Path
        The resolved path.

    Raises
    ------
    InputError
        An empty path, a relative path that escapes the folder, or a refused absolute path.
    """
    text = os.fspath(value)
    if not text or not str(text).strip():
        raise InputError("empty path", where)
    if "\x00" in str(text):
        raise InputError("path contains a NUL character", where)
    path = Path(text).expanduser()
    if path.is_absolute():
        if not allow_absolute:
            raise InputError(f"absolute path {text!r} not allowed here", where)
        return path
    base = Path(base_file)
    folder = base.resolve() if base.is_dir() else base.resolve().parent
    resolved = (folder / path).resolve()
    if resolved != folder and folder not in resolved.parents:
        raise InputError(f"path {text!r} leaves the folder of {Path(base_file).name} "
                         f"({folder}); write it as an absolute path if that is meant", where)
    return resolved


def terminal_text(text: str, multiline: bool = False) -> str:
    """``text`` with control characters shown as escapes, so it cannot drive the terminal.

    With ``multiline`` the line breaks of a report printed on the terminal are kept.
    """
    if text.isprintable():
        return text
    keep = "\n" if multiline else ""
    return "".join(ch if ch.isprintable() or ch in keep else ascii(ch)[1:-1] for ch in text)


def csv_text(text: str) -> str:
    """A text cell that a spreadsheet will not run as a formula (``=``, ``+``, ``-``, ``@``).

    Control characters other than line breaks are shown as escapes (``\\x1b``), as on the
    terminal: a cell opened in a pager or printed by ``cat`` drives nothing.

    Only for names and messages, never numbers: ``-1.5`` stays a number where it is one.
    """
    if text[:1] in ("=", "+", "-", "@", "\t", "\r"):
        try:
            float(text)
        except ValueError:
            return "'" + terminal_text(text, multiline=True)
    return terminal_text(text, multiline=True)


def plot_text(text: str) -> str:
    """``text`` for a matplotlib label: ``$`` escaped so it is never parsed as mathtext."""
    return terminal_text(text).replace("$", r"\$")
