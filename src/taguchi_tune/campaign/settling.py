"""How long the waits for rest before each move took (backends that report them).

A backend on a real rig waits, before each move, until the axes stand still (the LinuxCNC
backend: at most ``settle_s``, docs/backends.md, "One experiment", step 3) and reports
``settle_s`` (time waited) and ``settle_capped`` (the wait ended at its cap with an axis still
moving) per experiment. A campaign where many waits hit the cap is slower than its motion and
its experiments may start from an axis that still moves: ``status`` and the report say so.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ["settling", "settling_line"]


def settling(metrics: Iterable[Mapping[str, Any]]) -> dict[str, Any] | None:
    """``{"experiments", "mean_s", "max_s", "capped"}`` over the experiments that waited, or
    ``None`` when none reports a wait."""
    waits = [(float(m["settle_s"]), bool(m.get("settle_capped"))) for m in metrics
             if isinstance(m.get("settle_s"), int | float)]
    if not waits:
        return None
    times = [w for w, _ in waits]
    return {"experiments": len(waits), "mean_s": sum(times) / len(times), "max_s": max(times),
            "capped": sum(1 for _, c in waits if c)}


def settling_line(doc: Mapping[str, Any] | None) -> str:
    """One line for people: ``mean 0.12 s, longest 1.00 s; 51 of 93 ended at the cap ...``;
    empty without waits."""
    if not doc:
        return ""
    line = f"mean {doc['mean_s']:.2f} s, longest {doc['max_s']:.2f} s"
    if doc["capped"]:
        line += (f"; {doc['capped']} of {doc['experiments']} ended at the cap with an axis "
                 "still moving (settle_s; a tolerance below the encoder's resolution or a "
                 "dithering axis never reads still: raise settle_tolerance)")
    return line
