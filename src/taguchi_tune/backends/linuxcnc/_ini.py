"""LinuxCNC INI files and the HAL ``setp`` lines that read them (docs/linuxcnc.md).

A machine keeps its gains in the INI (``[JOINT_0] P = 20``) and its HAL reads them with
``setp pid.x.Pgain [JOINT_0]P``, which ``halcmd -i mill.ini`` substitutes. This module reads
and writes such files the way LinuxCNC 2.9 reads them (checked against its ``halcmd``):

* ``[SECTION]`` starts a section; ``KEY = VALUE`` (spaces around ``=`` and the value trimmed);
  section and key names are case-sensitive;
* a line whose first non-blank character is ``#`` or ``;`` is a comment; text after a value is
  part of the value (``P = 20 # x`` reads ``20 # x``, which ``setp`` then refuses);
* a key may repeat (``[HAL] HALFILE``): a lookup gives the **first** occurrence, as ``halcmd``
  substitutes it;
* ``[SECTION]KEY`` and ``[SECTION](KEY)`` are the references ``halcmd`` replaces.

Writing changes only the value of the first occurrence of each key, byte for byte keeping
every other line (comments, order, blank lines, line endings), and replaces the file
atomically after a backup (:func:`write_ini`).
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from taguchi_tune.errors import InputError

__all__ = ["IniFile", "IniRef", "read_ini", "hal_references", "hal_numbers", "parse_ref",
           "format_value", "write_ini", "backup_path", "halfiles"]

_SECTION = re.compile(r"^\s*\[([^\]]+)\]")
_ENTRY = re.compile(r"^(\s*)([^=\s\[#;][^=]*?)(\s*=\s*)(.*?)(\s*)$")
#: ``[SECTION]KEY`` or ``[SECTION](KEY)`` as ``halcmd`` substitutes it.
_REF = re.compile(r"^\[([^\]]+)\]\(?([A-Za-z0-9_]+)\)?$")
_SETP = re.compile(r"^\s*setp\s+(\S+)\s+(\S+)\s*(?:#.*)?$")


@dataclass(frozen=True)
class IniRef:
    """Where a value lives: ``[section]key`` of an INI, and the HAL line that reads it."""

    section: str
    key: str
    where: str = ""

    def __str__(self) -> str:
        return f"[{self.section}]{self.key}"


def parse_ref(text: str) -> IniRef | None:
    """``"[JOINT_0]P"`` or ``"[JOINT_0](P)"`` -> :class:`IniRef`; anything else -> ``None``."""
    m = _REF.match(text.strip())
    return IniRef(m.group(1), m.group(2)) if m else None


class IniFile:
    """One INI file's lines, with the position of every ``[section] key`` entry.

    Parameters
    ----------
    text
        The file's text.
    path
        Its path (for messages).
    """

    def __init__(self, text: str, path: str = "INI") -> None:
        self.path = path
        self.lines = text.splitlines(keepends=True)
        self._at: dict[tuple[str, str], list[int]] = {}
        section = ""
        for i, line in enumerate(self.lines):
            stripped = line.strip()
            if not stripped or stripped[0] in "#;":
                continue
            m = _SECTION.match(line)
            if m:
                section = m.group(1).strip()
                continue
            e = _ENTRY.match(line.rstrip("\r\n"))
            if e:
                self._at.setdefault((section, e.group(2)), []).append(i)

    def _value_of(self, i: int) -> str:
        e = _ENTRY.match(self.lines[i].rstrip("\r\n"))
        assert e is not None
        return e.group(4)

    def get(self, section: str, key: str) -> str | None:
        """The first value of ``key`` in ``section`` (as ``halcmd`` substitutes), or ``None``.

        Parameters
        ----------
        section, key
            Where to look.
        """
        at = self._at.get((section, key))
        return self._value_of(at[0]) if at else None

    def get_all(self, section: str, key: str) -> list[str]:
        """Every value of a repeated key, in file order (``[HAL] HALFILE``).

        Parameters
        ----------
        section, key
            Where to look.
        """
        return [self._value_of(i) for i in self._at.get((section, key), [])]

    def line_of(self, section: str, key: str) -> int | None:
        """1-based line of the first ``key`` in ``section``.

        Parameters
        ----------
        section, key
            Where to look.
        """
        at = self._at.get((section, key))
        return at[0] + 1 if at else None

    def number(self, section: str, key: str) -> float | None:
        """The value as a number; ``None`` when absent.

        Parameters
        ----------
        section, key
            Where to look (the first occurrence).

        Raises
        ------
        InputError
            When the value is not a number (naming file, line and key).
        """
        text = self.get(section, key)
        if text is None:
            return None
        try:
            return float(text)
        except ValueError:
            raise InputError(f"[{section}]{key} = {text!r} is not a number",
                             f"{self.path}:{self.line_of(section, key)}") from None

    def with_values(self, values: Mapping[tuple[str, str], str]) -> str:
        """The text with the first occurrence of each ``(section, key)`` set to its value.

        Every other character of the file is kept. Keys not in the file are an error (the
        caller refuses before writing, see :func:`write_ini`).
        """
        lines = list(self.lines)
        for (section, key), value in values.items():
            at = self._at.get((section, key))
            if not at:
                raise InputError(f"[{section}]{key} not found", self.path)
            line = lines[at[0]]
            body = line.rstrip("\r\n")
            ending = line[len(body):]
            e = _ENTRY.match(body)
            assert e is not None
            lines[at[0]] = f"{e.group(1)}{e.group(2)}{e.group(3)}{value}{e.group(5)}{ending}"
        return "".join(lines)


def read_ini(path: str | Path) -> IniFile:
    """Read an INI file (UTF-8, or Latin-1 for old files).

    Raises
    ------
    InputError
        When the file does not exist.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"INI file {p} not found")
    raw = p.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return IniFile(text, str(p))


def halfiles(ini: IniFile) -> list[Path]:
    """The ``[HAL] HALFILE`` entries that are HAL files on disk, relative to the INI's folder
    (LinuxCNC's ``LIB:`` files and Tcl files are skipped: they hold no machine gains)."""
    base = Path(ini.path).resolve().parent
    out = []
    for name in ini.get_all("HAL", "HALFILE"):
        if name.startswith("LIB:") or not name.endswith(".hal"):
            continue
        path = (base / name).resolve()
        if path.is_file():
            out.append(path)
    return out


def hal_references(files: Iterable[str | Path]) -> dict[str, IniRef]:
    """``{pin or parameter: IniRef}`` from the ``setp NAME [SECTION]KEY`` lines of HAL files.

    The first ``setp`` of a name wins over later ones only if it is an INI reference; a later
    numeric ``setp`` of the same name overrides it (the HAL would set the number last).
    """
    refs: dict[str, IniRef] = {}
    for f in files:
        path = Path(f)
        for n, line in enumerate(path.read_text(errors="replace").splitlines(), start=1):
            m = _SETP.match(line)
            if not m:
                continue
            name, value = m.group(1), m.group(2)
            ref = parse_ref(value)
            if ref is not None:
                refs[name] = IniRef(ref.section, ref.key, f"{path.name}:{n}")
            else:
                refs.pop(name, None)
    return refs


def hal_numbers(files: Iterable[str | Path]) -> dict[str, float]:
    """``{name: value}`` of the numeric ``setp`` lines of HAL files (the last one wins)."""
    out: dict[str, float] = {}
    for f in files:
        for line in Path(f).read_text(errors="replace").splitlines():
            m = _SETP.match(line)
            if m:
                try:
                    out[m.group(1)] = float(m.group(2))
                except ValueError:
                    out.pop(m.group(1), None)
    return out


def format_value(value: float) -> str:
    """The shortest text that reads back as ``value`` (``strtod``): ``20``, ``0.95``, ``1e-05``."""
    value = float(value)
    if value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(value)


def backup_path(path: Path, now: float | None = None) -> Path:
    """``mill.ini`` -> ``mill.ini.YYYYMMDD-HHMMSS.bak`` beside it (``-2``, ``-3`` ... if taken):
    a timestamp never overwrites an earlier backup."""
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now))
    candidate = path.with_name(f"{path.name}.{stamp}.bak")
    k = 2
    while candidate.exists():
        candidate = path.with_name(f"{path.name}.{stamp}-{k}.bak")
        k += 1
    return candidate


def write_ini(path: str | Path, text: str) -> Path:
    """Back ``path`` up, then replace it with ``text`` atomically; return the backup's path.

    The new text is written to a temporary file in the same folder, flushed to disk and moved
    over the original with :func:`os.replace`, so a reader sees the old file or the new one,
    never a part; the original's permissions are kept.

    Parameters
    ----------
    path
        The INI file to replace.
    text
        Its new contents.
    """
    target = Path(path)
    backup = backup_path(target)
    shutil.copy2(target, backup)
    mode = target.stat().st_mode & 0o7777
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as out:
            out.write(text)
            out.flush()
            os.fsync(out.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return backup
