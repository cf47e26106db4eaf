"""Number and name formatting shared by the report's sections."""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping

__all__ = ["anchor", "duration", "gain", "gains_text", "num", "ordered", "sig"]


def num(value: float | None, digits: int = 2) -> str | None:
    """Fixed-point text (``None`` and non-finite values give ``None``: shown as a dash)."""
    if value is None or not math.isfinite(float(value)):
        return None
    return f"{float(value):.{digits}f}"


def sig(value: float | None, digits: int = 4) -> str | None:
    """``digits`` significant figures (the index y spans decades)."""
    if value is None or not math.isfinite(float(value)):
        return None
    return f"{float(value):.{digits}g}"


def gain(value: float) -> str:
    """A gain: integers without a decimal point (the controller's gains are integers)."""
    v = float(value)
    return f"{v:.0f}" if v.is_integer() else f"{v:.4g}"


def ordered(names: Iterable[str]) -> list[str]:
    """Factor names in their stored order: the campaign file's (the store keeps key order)."""
    return list(dict.fromkeys(names))


def gains_text(gains: Mapping[str, float] | None) -> str:
    """``KP=80 KI=2 KL=500 KF=300`` (the campaign's factor order)."""
    if not gains:
        return "\u2014"
    return " ".join(f"{k}={gain(gains[k])}" for k in ordered(gains))


def duration(seconds: float | None) -> str:
    """``42.0 s``, ``12 min 5 s`` or ``3 h 2 min``."""
    if seconds is None:
        return "\u2014"
    if seconds < 120:
        return f"{seconds:.1f} s"
    minutes, secs = divmod(int(round(seconds)), 60)
    if minutes < 120:
        return f"{minutes} min {secs} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes} min"


def anchor(text: str) -> str:
    """A file- and id-safe slug of ``text`` (only ``[a-z0-9-]``)."""
    slug = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")
    return slug or "section"
