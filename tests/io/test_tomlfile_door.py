"""Every TOML file: nan, inf, huge numbers and booleans-as-numbers refused with key and line."""

from __future__ import annotations

import pytest
from pydantic import BaseModel, ConfigDict

from taguchi_tune.errors import InputError
from taguchi_tune.io.tomlfile import TomlDocument, validate_model


class _Inner(BaseModel):
    model_config = ConfigDict(extra="forbid")
    bounds: list[float]
    enabled: bool = False


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")
    seed: int = 0
    timeout_s: float = 1.0
    factors: dict[str, _Inner] = {}


@pytest.mark.parametrize(("text", "where", "what"), [
    ("timeout_s = nan\n", "line 1, key 'timeout_s'", "not a finite number"),
    ("timeout_s = -inf\n", "line 1, key 'timeout_s'", "not a finite number"),
    ("timeout_s = 1e308\n", "line 1, key 'timeout_s'", "too large"),
    ("[factors.KP]\nbounds = [1, inf]\n", "line 2, key 'factors.KP.bounds.1'", "finite"),
    ("[x]\ndeep = { a = [[1.0, nan]] }\n", "line 2, key 'x.deep.a.0.1'", "finite"),
])
def test_non_finite_and_huge_numbers(text: str, where: str, what: str) -> None:
    with pytest.raises(InputError, match=what) as info:
        TomlDocument.parse(text, "c.toml")
    assert str(info.value).startswith(f"c.toml, {where}:")


@pytest.mark.parametrize(("text", "where"), [
    ("seed = true\n", "line 1, key 'seed'"),
    ("timeout_s = false\n", "line 1, key 'timeout_s'"),
    ("[factors.KP]\nbounds = [1, true]\n", "line 2, key 'factors.KP.bounds.1'"),
])
def test_booleans_are_not_numbers(text: str, where: str) -> None:
    doc = TomlDocument.parse(text, "c.toml")
    with pytest.raises(InputError, match="a boolean where a number is expected") as info:
        validate_model(_Model, doc)
    assert str(info.value).startswith(f"c.toml, {where}:")


def test_booleans_where_booleans_belong() -> None:
    doc = TomlDocument.parse("[factors.KP]\nbounds = [1, 2]\nenabled = true\n", "c.toml")
    assert validate_model(_Model, doc).factors["KP"].enabled is True
