"""Lee & Kim (2000): the paper's published numbers, in one place (docs/results.md).

The noise levels of its two designs (Sections 4 and 5), the vendor's gains it starts from
(Table 1) and its results (Fig. 14). The Eclipse simulator's adapter declares the first as its
default noise (:mod:`taguchi_tune.backends.simulator`), the simulated machine starts from the
second, and only the paper's own campaign (``[reference] source = "lee-kim-2000"``) compares
with the third. Generic code (tuning, campaign, studies, the Taguchi core) names none of them
(tests/test_paper_fenced.py).
"""

from __future__ import annotations

from typing import Any

__all__ = ["CITATION", "FEEDRATE_PULSE_50MS", "FEEDRATE_M_PER_MIN", "TABLE1_GAINS",
           "PAPER_FIG14", "PAPER_AVERAGES", "CAMPAIGN_FILE", "campaign_text", "reference"]

CITATION = ("Lee & Kim (2000), Controller gain tuning of a simultaneous multi-axis PID control "
            "system using the Taguchi method, Control Engineering Practice 8, 949-958")

#: Design of Experiment I's noise factor (Section 4, Table 2): the feedrate of an axis's full
#: stroke up and down, in encoder pulses per 50 ms (the logging period).
FEEDRATE_PULSE_50MS: tuple[float, ...] = (1350.0, 4000.0, 6800.0)
#: Design of Experiment II's noise factor (Section 5): the spindle nose's feedrate on the
#: machining path, m/min.
FEEDRATE_M_PER_MIN: tuple[float, ...] = (0.6, 1.2, 2.4)

#: Table 1 (the vendor's "Samsung method" gains): KP, KI, KL, KF per motor class.
TABLE1_GAINS: dict[str, tuple[float, float, float, float]] = {
    "CSMG-06": (50.0, 3.0, 1000.0, 100.0),
    "CSMG-04": (80.0, 4.0, 800.0, 100.0),
    "CSMG-02": (60.0, 2.0, 1000.0, 3.0),
}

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


#: The paper's campaign, packaged with the campaign layer (``campaign/data/``).
CAMPAIGN_FILE = "eclipse_paper.toml"


def campaign_text() -> str:
    """The packaged paper campaign file's text (the demo's, a comparison study's default)."""
    from importlib import resources

    return (resources.files("taguchi_tune.campaign") / "data" / CAMPAIGN_FILE).read_text()


def reference(source: str) -> dict[str, Any]:
    """The published results a campaign file's ``[reference] source`` names."""
    if source != "lee-kim-2000":
        raise KeyError(source)
    return PAPER_AVERAGES
