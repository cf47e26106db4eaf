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

from pydantic import (
    BaseModel,
    ModelWrapValidatorHandler,
    ValidationError,
    ValidationInfo,
    model_validator,
)

from taguchi_tune.errors import InputError, location
from taguchi_tune.io.values import LARGEST_VALUE, warn_if_extreme

__all__ = ["TomlDocument", "StrictModel", "load_toml", "validate_model", "lax_coercion"]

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
        doc.check_numbers()
        return doc

    def check_numbers(self) -> None:
        """Refuse NaN, infinity and huge numbers under any key; warn about extreme ones.

        Called by :meth:`parse`; a document made from a mapping (a campaign given from
        Python) calls it itself, so that it is told exactly what the same file would be.

        Raises
        ------
        InputError
            Naming the key (and its line when the document was parsed from text).
        """
        self._check_numbers(self.data, ())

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
        raw = p.read_bytes()
    except FileNotFoundError:
        raise InputError("file not found", str(p)) from None
    except IsADirectoryError:
        raise InputError("is a folder, not a file", str(p)) from None
    except OSError as exc:
        raise InputError(f"cannot read file: {exc.strerror or exc}", str(p)) from None
    try:
        # TOML is UTF-8; a byte-order mark (a Windows editor's) is the one thing tolerated.
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        what = (" (it looks like UTF-16)" if raw[:2] in (b"\xff\xfe", b"\xfe\xff")
                or b"\x00" in raw[:64] else "")
        raise InputError(f"not UTF-8 text{what}: byte 0x{raw[exc.start]:02x} cannot be read; "
                         "save the file as UTF-8", location(str(p), line)) from None
    if "\x00" in text:
        line = text[:text.index("\x00")].count("\n") + 1
        raise InputError("contains a NUL byte (not a text file?)", location(str(p), line))
    return TomlDocument.parse(text, str(p))


def validate_model(model: type[M], doc: TomlDocument, section: tuple[str, ...] = ()) -> M:
    """Validate ``doc.data`` (or one section of it) against a pydantic ``model``.

    The first validation error becomes one :class:`InputError` line that names the key, its line
    and what is wrong (unknown key, wrong type, value out of range). A boolean that pydantic
    would take for the number 0 or 1 is refused the same way, and so is every other lax
    coercion (text for a number or a boolean, a decimal number for a whole one).
    """
    data: Any = doc.data
    for part in section:
        data = data.get(part, {}) if isinstance(data, dict) else {}
    try:
        # The door checks lax coercions itself, naming the key and its line (below).
        validated = model.model_validate(data, context={_AT_DOOR: True})
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = _in_data(data, tuple(p for p in err["loc"]
                                   if not (isinstance(p, str) and p.startswith("function"))))
        key_path = (*section, *loc)
        if err["type"] == "extra_forbidden":
            message = "unknown key"
        elif err["type"] == "missing":
            message = "missing required key"
        else:
            # "a valid dictionary or instance of MethodTable": the class is no user's word.
            message = re.sub(r" or instance of \w+", "", err["msg"].removeprefix("Value error, "))
            if "input" in err and not isinstance(err["input"], dict | list):
                message += f" (got {err['input']!r})"
        raise InputError(message, doc.where(key_path)) from None
    try:
        dumped = validated.model_dump(by_alias=True)
    except Exception:  # a model with fields pydantic cannot dump: nothing to compare
        return validated
    bad = lax_coercion(data, dumped, section)
    if bad is not None:
        raise InputError(bad[1], doc.where(bad[0]))
    return validated


def _in_data(data: Any, loc: tuple[Any, ...]) -> tuple[Any, ...]:
    """A pydantic error location as a key path of ``data``: the tag of a tagged union
    (``moves.0.step.rise`` for ``{kind = "step", rise = ...}``) is no key of the file."""
    out: list[Any] = []
    here = data
    for i, part in enumerate(loc):
        if isinstance(here, dict) and part not in here and i + 1 < len(loc) and \
                loc[i + 1] in here:
            continue  # the union member's name, between a table and one of its keys
        out.append(part)
        here = here.get(part) if isinstance(here, dict) else (
            here[part] if isinstance(here, list) and isinstance(part, int)
            and 0 <= part < len(here) else None)
    return tuple(out)


#: Set in the validation context by :func:`validate_model`, which reports a lax coercion with
#: its key and line itself.
_AT_DOOR = "taguchi_tune.checked_at_door"


class StrictModel(BaseModel):
    """A pydantic model that refuses pydantic's lax coercions however it is built.

    Read from a file, :func:`validate_model` refuses ``"7"`` for a number, ``true`` for 1 or
    ``2.0`` for a whole number, naming the key and its line. Built directly in Python
    (``CampaignConfig(seed="7")``), the model refuses the same with a ``ValidationError`` that
    names the key, so that the Python door is as strict as the file's (docs/errors.md); lists
    still stand for tuples, as in TOML.
    """

    @model_validator(mode="wrap")
    @classmethod
    def _no_lax_coercion(cls, data: Any, handler: ModelWrapValidatorHandler[Any],
                         info: ValidationInfo) -> Any:
        model = handler(data)
        if isinstance(data, dict) and not (info.context or {}).get(_AT_DOOR):
            bad = lax_coercion(data, model.model_dump(by_alias=True), ())
            if bad is not None:
                key = ".".join(map(str, bad[0]))
                raise ValueError(f"{key}: {bad[1]}" if key else bad[1])
        return model


def _toml_value(value: Any) -> str:
    return "true" if value is True else "false" if value is False else repr(value)


def _coercion(raw: Any, dumped: Any) -> str | None:
    # What pydantic's lax mode turned into another type: true into 1, "7" into 7, "yes" into
    # true, 2.0 into 2. Each is a typo or a wrong unit far more often than the user's intent,
    # so every model read at the door is strict without giving up lists for tuples.
    got = f"(got {_toml_value(raw)})"
    if isinstance(raw, bool):
        if isinstance(dumped, int | float) and not isinstance(dumped, bool):
            return f"a boolean where a number is expected {got}"
        return None
    if isinstance(raw, str):
        if isinstance(dumped, bool):
            return f"text where true or false is expected {got}"
        if isinstance(dumped, int | float):
            return f"text where a number is expected {got}"
        return None
    if isinstance(raw, int | float) and isinstance(dumped, bool):
        return f"a number where true or false is expected {got}"
    if isinstance(raw, float) and isinstance(dumped, int):
        return f"a decimal number where a whole number is expected {got}"
    return None


def lax_coercion(raw: Any, dumped: Any, key_path: tuple[str | int, ...]
                 ) -> tuple[tuple[str | int, ...], str] | None:
    """The first value pydantic's lax mode turned into another type, and what it was.

    Parameters
    ----------
    raw
        What was given (a mapping, list or value).
    dumped
        The validated model's dump of it.
    key_path
        Where ``raw`` stands (prefixed to the returned path).

    Returns
    -------
    (tuple, str) or None
        The key path of the first coerced value and one line saying what happened
        (``"text where a number is expected (got '7')"``); ``None`` when nothing was coerced.
    """
    message = _coercion(raw, dumped)
    if message is not None:
        return key_path, message
    if isinstance(raw, dict) and isinstance(dumped, dict):
        for k, v in raw.items():
            if k in dumped:
                found = lax_coercion(v, dumped[k], (*key_path, k))
                if found is not None:
                    return found
    elif isinstance(raw, list) and isinstance(dumped, (list, tuple)) and len(raw) == len(dumped):
        for i, (v, d) in enumerate(zip(raw, dumped, strict=True)):
            found = lax_coercion(v, d, (*key_path, i))
            if found is not None:
                return found
    return None
