"""Controllable factors as data: the one definition of a tunable gain (docs/campaigns.md).

A campaign names its own factors — a DSP filter's KP KI KL KF, LinuxCNC's Pgain Igain Dgain FF0
FF1 FF2 maxerrorI, a drive's Kv — each integer or real, with bounds, an optional resolution real
values are rounded to, a unit and a description. Config, requests, store, summary and report
all read the campaign's :class:`Factor` list, in the campaign file's order. Nothing here knows
a particular controller: a backend declares the names it understands (the simulator's
position loop: :data:`taguchi_tune.plant.loop.POSITION_LOOP`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

__all__ = [
    "Factor",
    "FACTOR_NAME",
    "check_factor_name",
    "by_name",
    "factor_order",
    "quantize",
]

#: A factor name: letters, digits, ``_ . -``, starting with a letter (HAL parameter names such
#: as ``maxerrorI`` or ``FF1`` fit; spaces, quotes and markup do not, so names are safe in every
#: output format).
FACTOR_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_.\-]{0,63}$")


def check_factor_name(name: str, what: str = "factor") -> str:
    """Return ``name`` if it is a valid factor (or axis) name, else raise ``ValueError``."""
    if not isinstance(name, str) or not FACTOR_NAME.match(name):
        raise ValueError(f"{what} name {name!r} must start with a letter and hold only letters, "
                         "digits, '_', '.' or '-' (at most 64 characters)")
    return name


def _decimals(resolution: float) -> int:
    # Digits that a value rounded to ``resolution`` needs: 0.05 -> 2, 0.001 -> 3, 5 -> 0.
    text = f"{resolution:.12g}"
    if "e" in text:
        mantissa, exponent = text.split("e")
        digits = len(mantissa.partition(".")[2]) - int(exponent)
        return max(digits, 0)
    return len(text.partition(".")[2])


def quantize(value: float, resolution: float | None, integer: bool = False) -> float:
    """Round ``value`` to a multiple of ``resolution`` (or to an integer), without float dust.

    ``quantize(0.9333333333333333, 0.01) == 0.93`` and ``quantize(1.2000000000000002, 0.1)
    == 1.2`` exactly: the multiple is rounded to the resolution's own decimals, so windows and
    stored gains print as a person would write them.
    """
    if integer:
        return float(round(value))
    if resolution is None or resolution <= 0:
        return float(value)
    steps = round(value / resolution)
    return round(steps * resolution, _decimals(resolution))


@dataclass(frozen=True)
class Factor:
    """One controllable factor of a campaign.

    Parameters
    ----------
    name
        As the backend knows it (``KP``, ``Pgain``, ``FF1`` ...).
    integer
        Integer-valued (a DSP filter's gains) or real (LinuxCNC's pid parameters).
    lower, upper
        Bounds no experiment may leave, whatever a strategy proposes.
    resolution
        Real values are rounded to a multiple of it (``None``: no rounding).
    unit, description
        For tables and reports.
    """

    name: str
    integer: bool = True
    lower: float = 0.0
    upper: float = 1.0e6
    resolution: float | None = None
    unit: str = ""
    description: str = ""

    def __post_init__(self) -> None:
        check_factor_name(self.name)
        for what, v in (("lower", self.lower), ("upper", self.upper)):
            if not math.isfinite(v):
                raise ValueError(f"factor {self.name}: {what} bound must be finite, got {v}")
        if self.lower >= self.upper:
            raise ValueError(f"factor {self.name}: bounds must be [lower, upper] with lower < "
                             f"upper, got [{self.lower:g}, {self.upper:g}]")
        if self.resolution is not None and not (math.isfinite(self.resolution)
                                                and self.resolution > 0):
            raise ValueError(f"factor {self.name}: resolution must be a positive number")

    @property
    def bounds(self) -> tuple[float, float]:
        """``(lower, upper)``."""
        return (self.lower, self.upper)

    def round(self, value: float) -> float:
        """``value`` rounded to the factor's grid (integer or resolution), not clipped."""
        return quantize(value, self.resolution, self.integer)

    def clip(self, value: float) -> float:
        """``value`` on the grid and inside the bounds."""
        return min(max(self.round(value), self.lower), self.upper)

    def contains(self, value: float) -> bool:
        """Whether ``value`` lies inside the bounds."""
        return self.lower <= value <= self.upper

    def label(self) -> str:
        """``"FF1 (s)"`` or ``"KP"``: the name with its unit, for axis labels."""
        return f"{self.name} ({self.unit})" if self.unit else self.name


def factor_order(names: Iterable[str], order: Sequence[str]) -> list[str]:
    """``names`` sorted by their place in ``order`` (unknown names last, in their own order)."""
    rank = {n: i for i, n in enumerate(order)}
    given = list(names)
    return sorted(given, key=lambda n: (rank.get(n, len(rank)), given.index(n)))


def by_name(factors: Iterable[Factor]) -> Mapping[str, Factor]:
    """``{name: factor}`` in the given order."""
    return {f.name: f for f in factors}
