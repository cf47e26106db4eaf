"""The docstring check itself can fail: a name in the prose is not a documented parameter."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
from docstrings import check_documented


def _prose_only(x: float, y: float) -> float:
    """Add x and y (both are named here, in the summary, and nowhere else)."""
    return x + y


def _listed(x: float, y: float) -> float:
    """Add two numbers.

    Parameters
    ----------
    x, y
        The numbers.
    """
    return x + y


def _stale(x: float, y: float) -> float:
    """Add two numbers.

    Parameters
    ----------
    x
        The first.
    z
        A name the signature no longer has.
    """
    return x + y


def _prose_after(x: float, y: float) -> float:
    """Add two numbers.

    Parameters
    ----------
    x, y
        The numbers.

    This paragraph sits in the section, so numpydoc reads it as a parameter.
    """
    return x + y


@dataclass(frozen=True)
class _Fields:
    """A record.

    Attributes
    ----------
    a
        Listed.
    """

    a: int
    b: int


def test_names_in_the_prose_are_not_parameters() -> None:
    with pytest.raises(AssertionError, match=r"not in its Parameters section: \['x', 'y'\]"):
        check_documented("_prose_only", _prose_only, _prose_only.__doc__ or "")


def test_a_parameters_section_passes() -> None:
    check_documented("_listed", _listed, _listed.__doc__ or "")


def test_a_stale_or_stray_entry_fails() -> None:
    with pytest.raises(AssertionError, match=r"'y'"):
        check_documented("_stale", _stale, _stale.__doc__ or "")
    with pytest.raises(AssertionError, match="signature lacks"):
        check_documented("_prose_after", _prose_after, _prose_after.__doc__ or "")


def test_a_field_left_out_fails() -> None:
    with pytest.raises(AssertionError, match=r"\['b'\]"):
        check_documented("_Fields", _Fields, _Fields.__doc__ or "")
