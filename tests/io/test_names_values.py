"""Names, paths and numbers from the user's files: the checks made at the door."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from pydantic import BaseModel, ValidationError

from taguchi_tune.errors import InputError
from taguchi_tune.io.names import (
    check_name,
    csv_text,
    file_stem,
    plot_text,
    resolve_from,
    terminal_text,
)
from taguchi_tune.io.values import (
    FiniteNumber,
    LevelValue,
    Name,
    PositiveNumber,
    finite_number,
    non_negative_number,
    parse_number,
    positive_number,
)


@pytest.mark.parametrize("name", ["KP", "M5", "DOE-I M5 stage 1", "Kraft µ", "<b>x</b>"])
def test_good_names(name: str) -> None:
    assert check_name(name) == name


@pytest.mark.parametrize(("name", "why"), [
    ("", "empty"), (" KP", "blanks"), ("KP\n", "blanks"), ("K\x1b[31mP", "not printable"),
    ("a\tb", "not printable"), ("x" * 65, "longer than 64"), (3, "must be text"),
])
def test_bad_names(name: object, why: str) -> None:
    with pytest.raises(InputError, match=why) as info:
        check_name(name, "axis name", "f.toml, line 3")
    assert str(info.value).startswith("f.toml, line 3: axis name")


@pytest.mark.parametrize(("name", "stem"), [
    ("../../evil", "evil"), ("a/b", "a_b"), ("M5 stage 1", "M5_stage_1"), ("...", "campaign"),
    (".hidden", "hidden"), ("Kraft µ", "Kraft"), ("C:\\x", "C_x"),
])
def test_file_stem(name: str, stem: str) -> None:
    assert file_stem(name) == stem
    assert "/" not in file_stem(name) and not file_stem(name).startswith(".")


def test_resolve_from(tmp_path: Path) -> None:
    base = tmp_path / "camp" / "camp.toml"
    base.parent.mkdir()
    base.write_text("")
    assert resolve_from(base, "sheet.csv") == (tmp_path / "camp" / "sheet.csv").resolve()
    assert resolve_from(base, "sub/sheet.csv").parent == (tmp_path / "camp" / "sub").resolve()
    assert resolve_from(base.parent, "x.csv") == (tmp_path / "camp" / "x.csv").resolve()
    assert resolve_from(base, str(tmp_path / "abs.csv")) == tmp_path / "abs.csv"
    for escape in ("../evil.csv", "../../evil", "sub/../../evil"):
        with pytest.raises(InputError, match="leaves the folder"):
            resolve_from(base, escape, "camp.toml, key 'backend.sheet'")
    (tmp_path / "camp" / "out").symlink_to(tmp_path)
    with pytest.raises(InputError, match="leaves the folder"):
        resolve_from(base, "out/evil.csv")
    with pytest.raises(InputError, match="absolute"):
        resolve_from(base, "/etc/passwd", allow_absolute=False)
    with pytest.raises(InputError, match="empty"):
        resolve_from(base, "")


def test_output_escapes() -> None:
    assert terminal_text("M5") == "M5"
    assert terminal_text("a\x1b[2Jb") == "a\\x1b[2Jb"
    assert csv_text("=HYPERLINK(1)") == "'=HYPERLINK(1)"
    assert csv_text("-1.5") == "-1.5" and csv_text("KP") == "KP"
    assert plot_text("X$1$") == r"X\$1\$"


@pytest.mark.parametrize(("text", "why"), [
    ("1_0", "not a number"), ("0x10", "not a number"), ("nan", "not a finite"),
    ("-inf", "not a finite"), ("1e308", "too large"), ("", "missing"), ("1,5", "not a number"),
])
def test_parse_number_refuses(text: str, why: str) -> None:
    with pytest.raises(InputError, match=why):
        parse_number(text, "response", "t.csv, line 2, column 'y1'")


@pytest.mark.parametrize(("text", "value"), [
    ("10", 10.0), ("-1.5", -1.5), ("+2e3", 2000.0), (".5", 0.5), ("5.", 5.0), (" 7 ", 7.0),
])
def test_parse_number_accepts(text: str, value: float) -> None:
    assert parse_number(text) == value


def test_number_checks() -> None:
    assert finite_number(3) == 3.0
    for bad in (True, math.nan, math.inf, "3", None, 10**400):
        with pytest.raises(InputError):
            finite_number(bad, "bound of KP")
    with pytest.raises(InputError, match="positive"):
        positive_number(0, "feedrate")
    with pytest.raises(InputError, match="negative"):
        non_negative_number(-1e-9, "initial KP")
    assert non_negative_number(0) == 0.0


class _Model(BaseModel):
    name: Name
    x: FiniteNumber
    feed: PositiveNumber
    levels: list[LevelValue]


def test_pydantic_types() -> None:
    ok = _Model(name="M5", x=1, feed=2.5, levels=[1, 2.5, "low"])
    assert ok.levels == [1, 2.5, "low"]
    for bad in ({"x": math.nan}, {"x": True}, {"feed": 0}, {"levels": [1, math.inf]},
                {"levels": [False, 1]}, {"name": ""}, {"levels": [1, ""]}):
        with pytest.raises(ValidationError):
            _Model(**{"name": "M5", "x": 1, "feed": 1, "levels": [1, 2], **bad})
