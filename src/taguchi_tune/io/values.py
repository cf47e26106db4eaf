"""Numbers from the user's files, checked at the door: finite, no booleans, plain syntax, sane size.

TOML has ``nan`` and ``inf`` and ``true`` (which Python treats as the number 1); Python's
``float()`` reads ``1_0`` as 10 and ``0x10`` is not a number to an engineer. Every value a command
reads goes through one of these checks, so a bad value is refused with one line naming where it
is, before anything is computed or written (docs/errors.md).

For pydantic models, :data:`FiniteNumber`, :data:`PositiveNumber`, :data:`NonNegativeNumber`
and :data:`LevelValue` are ready-made field types that apply the same checks.
"""

from __future__ import annotations

import math
import re
from typing import Annotated, Any

from pydantic import BeforeValidator

from taguchi_tune.errors import InputError, warn_extreme

__all__ = [
    "EXTREME_MAGNITUDE",
    "LARGEST_VALUE",
    "FiniteNumber",
    "LevelValue",
    "Name",
    "NonNegativeNumber",
    "PositiveNumber",
    "finite_number",
    "level_value",
    "non_negative_number",
    "parse_number",
    "positive_number",
    "warn_if_extreme",
]

#: The largest magnitude accepted for a measured or configured value. Its square and sums of
#: squares (the S/N ratios, the ANOVA) stay far from float overflow (about 1.8e308).
LARGEST_VALUE = 1e100

#: Magnitudes outside ``[1/EXTREME_MAGNITUDE, EXTREME_MAGNITUDE]`` (zero aside) are legal but
#: extreme: no gain, bound, feedrate, timeout or measured index of a servo axis needs fifteen
#: decades in any unit, so such a value is far more often a wrong unit or a typo. It is used,
#: and the user is told (:func:`warn_if_extreme`).
EXTREME_MAGNITUDE = 1e15


def warn_if_extreme(number: float, what: str = "value", where: str | None = None) -> None:
    """Warn (:class:`~taguchi_tune.errors.ExtremeValueWarning`) about a legal but extreme value."""
    magnitude = abs(number)
    if magnitude > EXTREME_MAGNITUDE or 0.0 < magnitude < 1.0 / EXTREME_MAGNITUDE:
        warn_extreme(f"{what} {number:g} is extreme (magnitude outside 1e-15 to 1e15): "
                     "used as given; check its unit", where)

# Plain decimal numbers as an engineer writes them, and as spreadsheets export them.
_PLAIN = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


def parse_number(text: str, what: str = "value", where: str | None = None) -> float:
    """Read a number written as text (a CSV field): plain decimal syntax only.

    Raises
    ------
    InputError
        Empty, not a number, Python-only syntax (``1_0``, ``0x10``), ``nan``/``inf``, or a
        magnitude above :data:`LARGEST_VALUE`.
    """
    stripped = text.strip()
    if not stripped:
        raise InputError(f"missing {what}", where)
    if not _PLAIN.match(stripped):
        lowered = stripped.lower().lstrip("+-")
        if lowered in ("nan", "inf", "infinity"):
            raise InputError(f"{what} {text!r} is not a finite number", where)
        raise InputError(f"{what} {text!r} is not a number", where)
    return finite_number(float(stripped), what, where)


def finite_number(value: Any, what: str = "value", where: str | None = None) -> float:
    """``value`` as a float if it is a finite number (not a boolean) of sane magnitude.

    Parameters
    ----------
    value
        The value as read (TOML, JSON, a CSV field already converted).
    what
        What it is, for the message (``"bound of KP"``).
    where
        Where it was read.

    Returns
    -------
    float

    Raises
    ------
    InputError
        A boolean, a non-number, NaN, an infinity, or a magnitude above :data:`LARGEST_VALUE`.

    Warns
    -----
    ExtremeValueWarning
        When ``where`` is given and the magnitude is extreme (:data:`EXTREME_MAGNITUDE`).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{what} must be a number, got {value!r}", where)
    try:
        number = float(value)
    except OverflowError:  # an int too large for a float
        raise InputError(f"{what} {value} is too large", where) from None
    if not math.isfinite(number):
        raise InputError(f"{what} must be a finite number, got {value!r}", where)
    if abs(number) > LARGEST_VALUE:
        raise InputError(f"{what} {value!r} is too large (magnitude above {LARGEST_VALUE:g})",
                         where)
    if where is not None:  # read from a file: say so when it is extreme (the TOML door does too)
        warn_if_extreme(number, what, where)
    return number


def positive_number(value: Any, what: str = "value", where: str | None = None) -> float:
    """:func:`finite_number` that must also be > 0 (a feedrate, a timeout, a gain bound)."""
    number = finite_number(value, what, where)
    if not number > 0:
        raise InputError(f"{what} must be positive, got {value!r}", where)
    return number


def non_negative_number(value: Any, what: str = "value", where: str | None = None) -> float:
    """:func:`finite_number` that must also be >= 0 (a measured index y, an initial gain)."""
    number = finite_number(value, what, where)
    if number < 0:
        raise InputError(f"{what} must not be negative, got {value!r}", where)
    return number


def level_value(value: Any, what: str = "level", where: str | None = None) -> float | int | str:
    """A factor level: a finite number (not a boolean) or a non-empty printable label."""
    if isinstance(value, str):
        from taguchi_tune.io.names import check_name

        return check_name(value, what, where)
    number = finite_number(value, what, where)
    return value if isinstance(value, int) else number


def _pydantic(check: Any) -> Any:
    def validate(value: Any) -> Any:
        try:
            return check(value)
        except InputError as exc:  # the value itself is added by validate_model
            raise ValueError(exc.detail.split(", got ")[0]) from None

    return BeforeValidator(validate)


#: A pydantic field type: a finite number, not a boolean (:func:`finite_number`).
FiniteNumber = Annotated[float, _pydantic(finite_number)]
#: A pydantic field type: a finite number > 0 (:func:`positive_number`).
PositiveNumber = Annotated[float, _pydantic(positive_number)]
#: A pydantic field type: a finite number >= 0 (:func:`non_negative_number`).
NonNegativeNumber = Annotated[float, _pydantic(non_negative_number)]
#: A pydantic field type for a factor level: a finite number or a label (:func:`level_value`).
LevelValue = Annotated[float | int | str, _pydantic(level_value)]


def _name(value: Any) -> str:
    from taguchi_tune.io.names import check_name

    return check_name(value)


#: A pydantic field (or dict key) type for a name: :func:`taguchi_tune.io.names.check_name`.
Name = Annotated[str, _pydantic(_name)]
