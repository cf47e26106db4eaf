"""Gains of the paper's position loop (Fig. 5; docs/design.md §3.1)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from taguchi_tune.errors import InputError

__all__ = ["Gains", "parse_gains"]


@dataclass(frozen=True)
class Gains:
    """Position-loop gains of the Samsung MMC / MEI-style PID filter.

    Parameters
    ----------
    kp, ki, kd
        Proportional, integral and derivative gains (DAC units · 2**shift per count).
    kl
        Integrator-sum limit ("saturation limit" K_L of the paper): ``|S| <= kl`` counts.
    kf
        Velocity feed-forward on the command increment per sample.
    """

    kp: float
    ki: float
    kl: float
    kf: float
    kd: float = 0.0

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kl", "kf", "kd"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise InputError(f"gain {name.upper()} must be a finite number, got {value!r}")
        if self.kl < 0:
            raise InputError(f"gain KL (integrator limit) must be >= 0, got {self.kl}")

    def as_tuple(self) -> tuple[float, float, float, float, float]:
        """``(kp, ki, kl, kf, kd)``, the kernel's gain order."""
        return (float(self.kp), float(self.ki), float(self.kl), float(self.kf), float(self.kd))

    def as_dict(self) -> dict[str, float]:
        """``{"KP": .., "KI": .., "KL": .., "KF": .., "KD": ..}``."""
        return dict(zip(("KP", "KI", "KL", "KF", "KD"), self.as_tuple(), strict=True))


def parse_gains(text: str, default: Gains | None = None) -> Gains:
    """Parse ``"KP=200,KI=1,KL=500,KF=1300"`` (names case-insensitive, KD optional).

    Names missing from ``text`` come from ``default``; without a default all of KP, KI, KL and
    KF are required. A malformed item is an InputError.
    """
    values: dict[str, float] = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        name, sep, raw = item.partition("=")
        key = name.strip().lower()
        if not sep or key not in ("kp", "ki", "kl", "kf", "kd"):
            raise InputError(f"malformed gain {item!r}: expected NAME=VALUE with NAME one of "
                             "KP, KI, KL, KF, KD")
        try:
            values[key] = float(raw)
        except ValueError:
            raise InputError(f"malformed gain {item!r}: {raw.strip()!r} is not a number") from None
    if not values:
        raise InputError(f"no gains in {text!r}")
    base = default.as_tuple() if default else None
    merged = {}
    for i, key in enumerate(("kp", "ki", "kl", "kf", "kd")):
        if key in values:
            merged[key] = values[key]
        elif base is not None:
            merged[key] = base[i]
        elif key == "kd":
            merged[key] = 0.0
        else:
            raise InputError(f"gain {key.upper()} missing in {text!r}")
    return Gains(**merged)
