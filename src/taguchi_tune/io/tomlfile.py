"""TOML files validated against pydantic models, with errors that name the key and the line.

``tomllib`` does not report where a key stands, so :class:`TomlDocument` indexes the text once
(table headers, arrays of tables and ``key = value`` lines) to map a key path to its line.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from taguchi_tune.errors import InputError, location
from taguchi_tune.io.values import LARGEST_VALUE, warn_if_extreme

__all__ = ["TomlDocument", "load_toml", "validate_model"]

M = TypeVar("M", bound=BaseModel)

_HEADER = re.compile(r"^\s*(\[\[?)\s*([^\]]+?)\s*\]\]?\s*(#.*)?$")
_KEY = re.compile(r"^\s*([A-Za-z0-9_\-\"'. ]+?)\s*=")


def _is_seed(key_path: tuple[str | int, ...]) -> bool:
    # A random seed is a label, not a quantity: a 64-bit one is as ordinary as 7.
    return bool(key_path) and isinstance(key_path[-1], str) and (
        key_path[-1] == "seed" or key_path[-1].endswith("_seed"))


def _split_key(text: str) -> tuple[str, ...]:
    return tuple(part.strip().strip("\"'") for part in text.split("."))


@dataclass
class TomlDocument:
    """A parsed TOML file and an index from key paths to line numbers (1-based)."""

    path: str
    data: dict[str, Any]
    lines: dict[tuple[str | int, ...], int] = field(default_factory=dict)

    @classmethod
    def parse(cls, text: str, path: str) -> TomlDocument:
        """Parse ``text``; a syntax error becomes an :class:`InputError` naming the line."""
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            match = re.search(r"line (\d+)", str(exc))
            where = location(path, int(match.group(1)) if match else None)
            raise InputError(f"not valid TOML: {exc}", where) from None
        doc = cls(path=path, data=data)
        doc._index(text)
        doc._check_numbers(data, ())
        return doc

    def _check_numbers(self, value: Any, key_path: tuple[str | int, ...]) -> None:
        # TOML has nan and inf; no setting of this package means them, and a huge value
        # (timeout_s = 1e308) only overflows later. Refused here, for every file, with the key;
        # a legal but extreme one (a bound of 1e20) is used, with a warning naming the key.
        if isinstance(value, dict):
            for k, v in value.items():
                self._check_numbers(v, (*key_path, k))
        elif isinstance(value, list):
            for i, v in enumerate(value):
                self._check_numbers(v, (*key_path, i))
        elif isinstance(value, float) and not (math.isfinite(value)
                                               and abs(value) <= LARGEST_VALUE):
            what = "not a finite number" if not math.isfinite(value) else (
                f"too large (magnitude above {LARGEST_VALUE:g})")
            raise InputError(f"{value!r} is {what}", self.where(key_path))
        elif isinstance(value, int | float) and not isinstance(value, bool) \
                and not _is_seed(key_path):
            try:
                number = float(value)
            except OverflowError:  # an integer beyond a float: the model's own check refuses it
                return
            warn_if_extreme(number, "value", self.where(key_path))

    def _index(self, text: str) -> None:
        table: tuple[str | int, ...] = ()
        counters: dict[tuple[str, ...], int] = {}
        for number, raw in enumerate(text.splitlines(), start=1):
            line = raw.split("#", 1)[0] if '"' not in raw and "'" not in raw else raw
            header = _HEADER.match(line)
            if header:
                name = _split_key(header.group(2))
                if header.group(1) == "[[":
                    index = counters.get(name, -1) + 1
                    counters[name] = index
                    table = (*name, index)
                else:
                    table = name
                self.lines.setdefault(table, number)
                continue
            key = _KEY.match(line)
            if key:
                self.lines.setdefault((*table, *_split_key(key.group(1))), number)

    def line_of(self, key_path: tuple[str | int, ...]) -> int | None:
        """The line of ``key_path`` or of its nearest enclosing key that has one."""
        path = tuple(key_path)
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return None

    def where(self, key_path: tuple[str | int, ...]) -> str:
        """``file, line N, key 'a.b'`` for a key path."""
        dotted = ".".join(str(p) for p in key_path) if key_path else None
        return location(self.path, self.line_of(key_path), key=dotted)


def load_toml(path: str | Path) -> TomlDocument:
    """Read and parse a TOML file; missing or unreadable files are an :class:`InputError`."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError("file not found", str(p)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read file: {exc}", str(p)) from None
    return TomlDocument.parse(text, str(p))


def validate_model(model: type[M], doc: TomlDocument, section: tuple[str, ...] = ()) -> M:
    """Validate ``doc.data`` (or one section of it) against a pydantic ``model``.

    The first validation error becomes one :class:`InputError` line that names the key, its line
    and what is wrong (unknown key, wrong type, value out of range). A boolean that pydantic
    would take for the number 0 or 1 is refused the same way.
    """
    data: Any = doc.data
    for part in section:
        data = data.get(part, {}) if isinstance(data, dict) else {}
    try:
        validated = model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(p for p in err["loc"] if not (isinstance(p, str) and p.startswith("function")))
        key_path = (*section, *loc)
        if err["type"] == "extra_forbidden":
            message = "unknown key"
        elif err["type"] == "missing":
            message = "missing required key"
        else:
            message = err["msg"].removeprefix("Value error, ")
            if "input" in err and not isinstance(err["input"], dict | list):
                message += f" (got {err['input']!r})"
        raise InputError(message, doc.where(key_path)) from None
    try:
        dumped = validated.model_dump(by_alias=True)
    except Exception:  # a model with fields pydantic cannot dump: nothing to compare
        return validated
    bad = _coerced_boolean(data, dumped, section)
    if bad is not None:
        raise InputError(f"a boolean where a number is expected (got {_toml_value(bad[1])})",
                         doc.where(bad[0]))
    return validated


def _toml_value(value: Any) -> str:
    return "true" if value is True else "false" if value is False else repr(value)


def _coerced_boolean(raw: Any, dumped: Any, key_path: tuple[str | int, ...]
                     ) -> tuple[tuple[str | int, ...], Any] | None:
    # pydantic turns true into 1 for a number field; a boolean that did not stay a boolean
    # after validation was taken for a number, which is never what the user meant.
    if isinstance(raw, bool):
        return None if isinstance(dumped, bool) or not isinstance(dumped, (int, float)) else (
            key_path, raw)
    if isinstance(raw, dict) and isinstance(dumped, dict):
        for k, v in raw.items():
            if k in dumped:
                found = _coerced_boolean(v, dumped[k], (*key_path, k))
                if found is not None:
                    return found
    elif isinstance(raw, list) and isinstance(dumped, (list, tuple)) and len(raw) == len(dumped):
        for i, (v, d) in enumerate(zip(raw, dumped, strict=True)):
            found = _coerced_boolean(v, d, (*key_path, i))
            if found is not None:
                return found
    return None
