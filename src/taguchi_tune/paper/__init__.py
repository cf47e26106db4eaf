"""Lee & Kim (2000): the paper's published numbers, in one place (docs/results.md).

Only the paper's own campaign (``[reference] source = "lee-kim-2000"``) compares with them.
"""

from __future__ import annotations

from typing import Any

__all__ = ["CITATION", "PAPER_FIG14", "PAPER_AVERAGES", "reference"]

CITATION = ("Lee & Kim (2000), Controller gain tuning of a simultaneous multi-axis PID control "
            "system using the Taguchi method, Control Engineering Practice 8, 949-958")

#: Fig. 14 (Section 5): per servomotor S/N increase (dB) and mean-y reduction (%) of the final
#: Taguchi tuning against the vendor's manual tuning.
PAPER_FIG14 = {
    "M1": (5.8, 47.4), "M2": (6.1, 49.2), "M3": (7.3, 56.5), "M4": (12.0, 75.7),
    "M5": (7.9, 59.7), "M6": (7.6, 57.6), "M7": (10.7, 70.6), "M8": (10.9, 71.9),
}
#: The averages of Fig. 14 (Section 5 and the abstract): 8.5 dB and 61.4 %.
PAPER_AVERAGES: dict[str, Any] = {
    "source": "lee-kim-2000",
    "citation": CITATION,
    "sn_increase_db": 8.5,
    "mean_reduction_pct": 61.4,
    "axes": {a: {"sn_increase_db": sn, "mean_reduction_pct": red}
             for a, (sn, red) in PAPER_FIG14.items()},
}


def reference(source: str) -> dict[str, Any]:
    """The published results a campaign file's ``[reference] source`` names."""
    if source != "lee-kim-2000":
        raise KeyError(source)
    return PAPER_AVERAGES
