"""The optimum: preferred levels, additive prediction, confidence interval, interpolation.

Taguchi's additive model predicts the response at a level combination as the grand mean plus
the effects of the factors kept in the model (Phadke 1989, Sec. 3.3, Eq. 3.9; Roy 2010,
Ch. 7)::

    eta_opt = eta_bar + sum_F (eta_bar(F at its preferred level) - eta_bar)

and its 95 % confidence interval as (Roy 2010, Ch. 7; Ross 1996, Ch. 8)::

    CI = sqrt(F(0.05; 1, df_e) * Ve / n_eff),   n_eff = N / (1 + sum of the df of those factors)

The paper (Lee & Kim 2000, Sec. 4) adopts its best run (row 8 of Table 3) instead; whether the
additive optimum was among the runs is reported so that a confirmation run can be suggested.
For a numeric three-level factor the parabola through its three level means gives an
interpolated best value (its vertex), which tells a staged tuning where to move the window.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from taguchi_tune.doe.response import ResponseTable

__all__ = [
    "Interpolation",
    "Optimum",
    "additive_prediction",
    "confidence_halfwidth",
    "interpolate_peak",
    "preferred_levels",
]

Goal = Literal["min", "max"]


@dataclass(frozen=True)
class Interpolation:
    """Interpolated best value of one numeric three-level factor.

    Attributes
    ----------
    value
        Where to set the factor: the parabola's vertex (``status == "peak"``) or the better
        edge of the level range (the other statuses).
    status
        ``"peak"``: the vertex lies inside the level range; ``"beyond_range"``: the parabola
        has the right curvature but its vertex lies outside, ``value`` is clamped to the edge
        (the optimum is probably further out: move the level window); ``"no_peak"``: the
        parabola opens the wrong way (or is a line), so the best of the range is an edge.
    vertex
        Unclamped vertex of the parabola (None for a line).
    predicted
        The parabola's value at ``value``.
    """

    value: float
    status: Literal["peak", "beyond_range", "no_peak"]
    vertex: float | None
    predicted: float

    def to_dict(self) -> dict[str, object]:
        """JSON form."""
        return {
            "value": self.value,
            "status": self.status,
            "vertex": self.vertex,
            "predicted": self.predicted,
        }


@dataclass(frozen=True)
class Optimum:
    """The preferred level combination and what the additive model says about it.

    Attributes
    ----------
    levels
        Preferred level code of every factor (pooled ones included).
    in_model
        The factors whose effects enter the prediction (the unpooled ones).
    predicted_sn, predicted_mean
        Additive-model predictions at ``levels`` (``predicted_sn`` is None without S/N).
    ci95
        ``(lo, hi)`` around the prediction of the analysed quantity, None when ``df_e == 0``.
    ci95_of
        ``"sn"`` or ``"mean"``: which prediction ``ci95`` is about.
    in_runs
        Whether ``levels`` was one of the runs.
    best_run
        Label of the best run (highest S/N, or best mean without S/N).
    interpolated
        Factor -> :class:`Interpolation` for the numeric three-level factors.
    """

    levels: Mapping[str, int]
    in_model: tuple[str, ...]
    predicted_sn: float | None
    predicted_mean: float
    ci95: tuple[float, float] | None
    ci95_of: str
    in_runs: bool
    best_run: int
    interpolated: Mapping[str, Interpolation]

    def to_dict(self) -> dict[str, object]:
        """JSON form (docs/design.md Sec. 5 ``"optimum"``)."""
        return {
            "levels": dict(self.levels),
            "predicted_sn": self.predicted_sn,
            "predicted_mean": self.predicted_mean,
            "ci95": list(self.ci95) if self.ci95 is not None else None,
            "ci95_of": self.ci95_of,
            "in_runs": self.in_runs,
            "best_run": self.best_run,
            "in_model": list(self.in_model),
            "interpolated": {f: i.to_dict() for f, i in self.interpolated.items()},
        }


def preferred_levels(table: ResponseTable, goal: Goal) -> dict[str, int]:
    """Level code (1-based) with the largest (``goal="max"``) or smallest level average.

    Ties go to the lower level, the cheaper or more conservative setting by convention.
    """
    pick = np.argmax if goal == "max" else np.argmin
    return {f: int(pick(np.asarray(table.levels[f]))) + 1 for f in table.factors}


def additive_prediction(
    table: ResponseTable, levels: Mapping[str, int], factors: Sequence[str]
) -> float:
    """Grand mean plus the effects of ``factors`` at ``levels`` (Phadke 1989, Eq. 3.9)."""
    g = table.grand_mean
    return g + sum(table.levels[f][levels[f] - 1] - g for f in factors)


def confidence_halfwidth(ve: float, df_e: int, n_obs: int, df_in_model: int) -> float:
    """Half-width of Taguchi's 95 % confidence interval of an additive prediction.

    ``sqrt(F(0.05; 1, df_e) * Ve / n_eff)`` with ``n_eff = n_obs / (1 + df_in_model)``.
    """
    # scipy.stats.f.ppf's own function, without importing scipy.stats (~0.5 s of CPU).
    from scipy.special import fdtri

    f_crit = float(fdtri(1, df_e, 0.95))
    n_eff = n_obs / (1.0 + df_in_model)
    return float(np.sqrt(f_crit * ve / n_eff))


def interpolate_peak(x: Sequence[float], m: Sequence[float], goal: Goal) -> Interpolation:
    """Best value of a numeric factor from the parabola through three level means.

    Parameters
    ----------
    x
        The three physical level values (distinct, any spacing).
    m
        The level averages at those values.
    goal
        ``"max"`` for an S/N ratio (or a larger-the-better mean), ``"min"`` otherwise.
    """
    xa = np.asarray(x, dtype=float)
    ma = np.asarray(m, dtype=float)
    lo, hi = float(xa.min()), float(xa.max())
    # Fit on the levels mapped to [-1, 1]: well conditioned whatever the units (gains of 1e9
    # made the raw Vandermonde fit fail with LinAlgError).
    centre, half = (lo + hi) / 2.0, max((hi - lo) / 2.0, 1e-300)
    a, b, c = np.polyfit((xa - centre) / half, ma, 2)
    sign = -1.0 if goal == "max" else 1.0
    scale = max(float(np.ptp(ma)), float(np.abs(ma).max()), 1e-300)

    def at(t: float) -> float:
        u = (t - centre) / half
        return float(a * u * u + b * u + c)

    def better_edge() -> float:
        vals = (at(lo), at(hi))
        best = max(vals) if goal == "max" else min(vals)
        return lo if vals[0] == best else hi

    # Curvature negligible relative to the data: a straight line has no vertex.
    if abs(a) * 4.0 <= 1e-12 * scale:
        edge = better_edge()
        return Interpolation(edge, "no_peak", None, at(edge))
    vertex = float(centre + half * (-b / (2.0 * a)))
    if sign * a < 0:  # opens the wrong way: the vertex is the worst point
        edge = better_edge()
        return Interpolation(edge, "no_peak", vertex, at(edge))
    if lo <= vertex <= hi:
        return Interpolation(vertex, "peak", vertex, at(vertex))
    edge = min(max(vertex, lo), hi)
    return Interpolation(edge, "beyond_range", vertex, at(edge))
