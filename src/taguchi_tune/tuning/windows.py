"""Level windows and the stage rule that moves and narrows them (the paper's Section 4, Table 4).

A *window* is the set of physical values a gain takes at levels 1, 2 and 3 of one stage. After a
stage, the S/N response of every factor decides its next window:

* **weak** factor (its S/N Delta below ``weak_delta_db``, or below ``weak_fraction`` of the
  strongest factor's Delta): the window is kept; a factor that does not matter yet gives no
  reason to move (the paper keeps KI 1/3/5 and KL 500/1000/1500 while KP and KF travel,
  stages 1-3 of Table 4).
* **edge** (preferred level 1 or 3 of a strong factor): the optimum may lie beyond the window, so
  the window is *shifted* to start at the preferred value and continue in the direction of
  improvement (KP 40/70/100 -> 100/130/160 -> 160/190/220). When the last step toward the edge
  raised the S/N by less than ``min_step_effect_db`` the step is too small to show the response
  and is *enlarged* by ``step_growth`` (KF 100/200/300 -> 300/600/900). A window that a bound
  stops from shifting is narrowed toward that bound instead.
* **memory** (from the second stage on, ``previous`` decisions): while a factor's preferred
  level stays at the same edge and the stage gained, its step grows geometrically by
  ``accelerate`` (the optimum is far: KP of M7 needs ~1000 from 60); when the preferred edge
  reverses, the optimum lies between the last two windows and the step is narrowed by
  ``narrow_factor`` around the preferred value; right after a narrowing the step is never
  enlarged (a shift keeps it). docs/campaigns.md gives the reasons for every constant.
* **trips** (``safety``, from the replayed history): an accelerated window's top stays within
  ``max_rise`` x the highest value run without a trip; a *precursor* (a noise level already
  worse at the preferred top level) stops acceleration; a value at which a stage's trips
  concentrated is a ceiling no later window reaches.
* **weak windows follow** once a strong factor narrows: narrowed around their preferred value
  (KI 1/3/5 -> 0/1/2) instead of kept.
* **interior** (preferred level 2): the optimum lies inside; the step is *narrowed* by
  ``narrow_factor`` around the preferred value (KP 160/190/220 -> 180/190/200,
  KF 900/1200/1500 -> 1100/1200/1300, stage 3 -> 4 of Table 4).

Integer gains are rounded and kept distinct, and every level stays within the gain's bounds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from taguchi_tune.control.factors import Factor, quantize
from taguchi_tune.errors import InputError

__all__ = ["Window", "StageRule", "Safety", "WindowDecision", "next_windows", "parabola_vertex",
           "recentre", "window_around"]


@dataclass(frozen=True)
class Window:
    """The physical values of one gain at the levels of a stage.

    Attributes
    ----------
    name
        The factor (gain) name, e.g. ``"KP"``.
    levels
        Values at level 1, 2, 3 (ascending, equally spaced unless a bound clipped them).
    integer
        Whether the gain only takes integer values (the DSP controller's gains do).
    lower, upper
        Bounds every level must respect.
    resolution
        Real-valued gains are rounded to multiples of it (``None``: not rounded).
    """

    name: str
    levels: tuple[float, ...]
    integer: bool = True
    lower: float = 0.0
    upper: float = math.inf
    resolution: float | None = None

    @classmethod
    def of(cls, factor: Factor, levels: Sequence[float]) -> Window:
        """A window of ``factor`` (its name, integrality, bounds and resolution)."""
        return cls(factor.name, tuple(float(v) for v in levels), factor.integer, factor.lower,
                   factor.upper, factor.resolution)

    def __post_init__(self) -> None:
        if len(self.levels) < 2:
            raise InputError(f"window of {self.name} needs at least two levels")
        if any(b <= a for a, b in zip(self.levels, self.levels[1:], strict=False)):
            raise InputError(f"levels of {self.name} must be strictly ascending: {self.levels}")
        if self.levels[0] < self.lower or self.levels[-1] > self.upper:
            raise InputError(
                f"levels of {self.name} {list(self.levels)} leave the bounds "
                f"[{self.lower}, {self.upper}]"
            )

    @property
    def step(self) -> float:
        """Mean spacing between adjacent levels."""
        return (self.levels[-1] - self.levels[0]) / (len(self.levels) - 1)

    def value(self, level: int) -> float:
        """Physical value at a 1-based level code."""
        return self.levels[level - 1]


class StageRule(BaseModel):
    """Parameters of the window rule, defined once (documented in the module docstring).

    A pydantic model: the Taguchi strategy's ``rule`` option (``[doe1.rule]``, ``[doe2.rule]``,
    docs/campaigns.md) is validated by it, unknown keys fail. The defaults are Design of
    Experiment I's; Design of Experiment II's fine-tuning rule is
    :data:`taguchi_tune.campaign.config.DOE2_TAGUCHI_OPTIONS`.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    weak_delta_db: float = Field(default=0.5, ge=0)
    weak_fraction: float = Field(default=0.05, ge=0, le=1)
    min_step_effect_db: float = Field(default=1.0, ge=0)
    step_growth: float = Field(default=3.0, ge=1)
    narrow_factor: float = Field(default=3.0, ge=1)
    accelerate: float = Field(default=3.0, ge=1)
    bend_narrows: bool = True
    memory: bool = True
    #: Trip-aware growth (docs/campaigns.md, step 6): an accelerated window's top stays within
    #: ``max_rise`` x the highest value run without a trip (0: no bound).
    max_rise: float = Field(default=1.75, ge=0)
    precursor: bool = True
    trip_ceiling: bool = True
    refine_before_stop: bool = True
    weak_follow: bool = True
    last_stage_refines: bool = True
    #: The joint design's first windows: the spacing divided by this around the start.
    joint_narrow: float = Field(default=1.0, ge=1)
    #: A confirmation this far below its additive prediction narrows by ``miss_narrow_factor``
    #: (0: never).
    miss_margin_db: float = Field(default=1.0, ge=0)
    miss_narrow_factor: float = Field(default=2.0, ge=1)
    #: When the best row is adopted, centre the narrowed windows on it (not only after a miss).
    recentre_best_run: bool = True


@dataclass(frozen=True)
class WindowDecision:
    """What the rule did to one window, and why (for the store and the report)."""

    name: str
    action: str  # "keep" | "shift-up" | "shift-down" | "narrow"
    preferred_level: int
    preferred_value: float
    old: Window
    new: Window
    reason: str

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> WindowDecision:
        """The decision from its JSON form (:meth:`to_dict`).

        The JSON form keeps the levels only: the windows read back have no bounds and are
        integer when every level is a whole number (enough for people and the report; the
        strategy itself always rebuilds its windows from the history).
        """
        def window(levels: Sequence[float]) -> Window:
            values = tuple(float(v) for v in levels)
            return Window(str(data["name"]), values, all(v.is_integer() for v in values),
                          -math.inf, math.inf)

        return cls(str(data["name"]), str(data["action"]), int(data["preferred_level"]),
                   float(data["preferred_value"]), window(data["old_levels"]),
                   window(data["new_levels"]), str(data["reason"]))

    def to_dict(self) -> dict[str, object]:
        """Plain-JSON form."""
        return {
            "name": self.name,
            "action": self.action,
            "preferred_level": self.preferred_level,
            "preferred_value": self.preferred_value,
            "old_levels": list(self.old.levels),
            "new_levels": list(self.new.levels),
            "reason": self.reason,
        }


def _grain(window: Window) -> float | None:
    """The smallest distinct spacing of a window's levels (1 for integers, the resolution)."""
    return 1.0 if window.integer else window.resolution


def _make_levels(window: Window, start: float, step: float, n: int) -> tuple[float, ...]:
    values = [start + i * step for i in range(n)]
    grain = _grain(window)
    if grain is not None:
        rounded = [quantize(v, window.resolution, window.integer) for v in values]
        # Keep the levels distinct even when the step falls below the grain.
        for i in range(1, n):
            if rounded[i] <= rounded[i - 1]:
                rounded[i] = quantize(rounded[i - 1] + grain, window.resolution, window.integer)
        values = rounded
    return tuple(values)


def _fit(window: Window, levels: Sequence[float]) -> bool:
    return levels[0] >= window.lower and levels[-1] <= window.upper


def _centered(window: Window, center: float, step: float, n: int | None = None
              ) -> tuple[float, ...]:
    """``n`` levels (the window's count by default) of spacing ``step`` around ``center``, slid
    inside the bounds if needed; a step too wide for the bounds is narrowed to fit them, so no
    level ever leaves the factor's bounds."""
    n = len(window.levels) if n is None else n
    grain = _grain(window)
    if grain is not None:
        step = max(step, grain)
    if math.isfinite(window.lower) and math.isfinite(window.upper):
        span = (window.upper - window.lower) / (n - 1)
        if step > span:
            # The widest spacing the bounds hold; on a grain, rounded down onto it.
            step = span if grain is None else max(math.floor(span / grain + 1e-9) * grain, grain)
    start = center - step * (n - 1) / 2
    start = max(start, window.lower)
    start = min(start, window.upper - step * (n - 1))
    return _make_levels(window, start, step, n)


def _decide(window: Window, sn_means: Sequence[float], delta: float, strongest: float,
            rule: StageRule, previous: WindowDecision | None = None,
            gained: bool = False, safety: Safety | None = None) -> WindowDecision:
    n = len(window.levels)
    pref = int(max(range(n), key=lambda i: sn_means[i])) + 1
    value = window.value(pref)
    step = window.step

    def decision(action: str, levels: tuple[float, ...], reason: str) -> WindowDecision:
        return WindowDecision(window.name, action, pref, value, window,
                              replace(window, levels=levels), reason)

    if delta < rule.weak_delta_db or delta < rule.weak_fraction * strongest:
        return decision("keep", window.levels,
                        f"weak effect (Delta {delta:.2f} dB): window kept")
    if 1 < pref < n:
        new_step = step / rule.narrow_factor
        levels = _centered(window, value, new_step)
        return decision("narrow", levels,
                        f"interior optimum at level {pref}: step {step:g} -> "
                        f"{levels[1] - levels[0]:g} around {value:g}")
    # Preferred level at an edge, but the level means bend down with their parabola's vertex
    # inside the window: the optimum is inside, between the edge and the middle level.
    vertex = parabola_vertex(window, sn_means) if rule.bend_narrows else None
    if vertex is not None:
        levels = _centered(window, vertex, step / rule.narrow_factor)
        return decision("narrow", levels,
                        f"preferred level {pref} at the edge, but the response bends: vertex "
                        f"{vertex:g} inside the window, step {step:g} -> "
                        f"{levels[1] - levels[0]:g} around it")
    # Preferred level at an edge: shift beyond it, enlarging the step if the response is flat.
    toward = 1 if pref == n else -1
    last_gain = sn_means[pref - 1] - sn_means[pref - 1 - toward]
    before = previous.action if previous is not None and rule.memory else "keep"
    if before == ("shift-down" if toward > 0 else "shift-up"):
        # The preferred edge reversed: the optimum lies between the last two windows.
        levels = _centered(window, value, step / rule.narrow_factor)
        return decision("narrow", levels,
                        f"preferred edge reversed ({before} last stage): step {step:g} -> "
                        f"{levels[1] - levels[0]:g} around {value:g}")
    if before == "narrow":
        grow, factor, why = False, 1.0, "kept (never enlarged right after a narrowing)"
    elif before == ("shift-up" if toward > 0 else "shift-down") and gained:
        grow, factor = rule.accelerate > 1, rule.accelerate
        why = "same edge again and the stage gained"
        if rule.precursor and safety is not None and safety.precursor:
            grow, why = False, f"not enlarged: {safety.precursor}"
        elif toward > 0 and rule.max_rise > 0 and safety is not None \
                and safety.clean_top is not None:
            # Never raise a gain by acceleration beyond max_rise x the highest value that ran
            # without a trip (the plain shift's top is always allowed).
            room = (rule.max_rise * safety.clean_top - value) / (n - 1)
            if room < step * factor:
                factor = max(room / step, 1.0)
                why += (f", bounded by {rule.max_rise:g} x {safety.clean_top:g} run without "
                        "a trip")
    else:
        grow = last_gain < rule.min_step_effect_db
        factor, why = rule.step_growth, "flat response"
    grow = grow and factor > 1
    new_step = step * factor if grow else step
    start = value if toward > 0 else value - new_step * (n - 1)
    levels = _make_levels(window, start, new_step, n)
    if not _fit(window, levels) and grow:
        grow, new_step = False, step
        start = value if toward > 0 else value - new_step * (n - 1)
        levels = _make_levels(window, start, new_step, n)
    action = "shift-up" if toward > 0 else "shift-down"
    if _fit(window, levels):
        how = (f"step enlarged {step:g} -> {new_step:g} ({why})" if grow
               else f"step {step:g} kept" + (f" ({why})" if why.startswith("not") else ""))
        return decision(action, levels,
                        f"S/N still rising at level {pref} (+{last_gain:.2f} dB over the last "
                        f"step): window shifted {'up' if toward > 0 else 'down'}, {how}")
    # A bound stops the shift: narrow toward the bound around the preferred value.
    levels = _centered(window, value, step / rule.narrow_factor)
    return decision("narrow", levels,
                    f"preferred level {pref} at the bound: step narrowed around {value:g}")


@dataclass(frozen=True)
class Safety:
    """What the history says about where a gain trips the drive (docs/campaigns.md, step 6).

    Attributes
    ----------
    clean_top
        The highest value of the gain in an experiment set that ran at every noise level without
        a trip (``None``: unknown).
    ceiling
        The lowest value at which a stage's trips concentrated (every tripped row had the gain at
        its top level, above ``clean_top`` before that stage): never reached again.
    precursor
        Why acceleration stops, when a noise level's response already worsens at the preferred
        edge while the S/N still prefers it (empty: no precursor).
    """

    clean_top: float | None = None
    ceiling: float | None = None
    precursor: str = ""


def _below(decision: WindowDecision, ceiling: float) -> WindowDecision:
    """The decision's window kept strictly below ``ceiling`` (a value that tripped the drive).

    The window keeps its bottom and is compressed under the ceiling (slid down when the grain
    leaves no room); the ceiling becomes the window's upper bound from then on.
    """
    new = decision.new
    n = len(new.levels)
    cap = min(new.upper, ceiling - (_grain(new) or 0.01 * new.step))
    if new.levels[-1] <= cap:
        return replace(decision, new=replace(new, upper=cap)) if cap < new.upper else decision
    grain = _grain(new) or 0.0
    if cap - new.lower < (n - 1) * grain or cap <= new.lower:
        return decision
    proto = Window(new.name, (new.lower, cap), new.integer, new.lower, cap, new.resolution)
    start = new.levels[0]
    if start + (n - 1) * grain > cap:
        start = cap - (n - 1) * max(grain, new.step)
    start = max(start, new.lower)
    levels = _make_levels(proto, start, min(new.step, (cap - start) / (n - 1)), n)
    if not _fit(proto, levels):
        return decision
    return replace(decision, new=replace(new, levels=levels, upper=cap),
                   reason=f"{decision.reason}; kept below {ceiling:g}, where the drive tripped")


def next_windows(
    windows: Sequence[Window],
    sn_response: Mapping[str, Sequence[float]],
    rule: StageRule | None = None,
    previous: Sequence[WindowDecision | None] | None = None,
    gained: bool = False,
    safety: Sequence[Safety | None] | None = None,
) -> list[WindowDecision]:
    """Apply the stage rule to every window.

    Parameters
    ----------
    windows
        This stage's windows, one per factor.
    sn_response
        The S/N response table: for each factor, the mean S/N at each of its levels
        (the paper's Fig. 7 and 9).
    rule
        Thresholds and step factors; the defaults reproduce the moves of the paper's Table 4.
    previous
        The last stage's decision of each window (``None``: a first stage, or none kept):
        the rule's memory (edge kept, edge reversed, narrowed).
    gained
        Whether the stage just concluded raised the study's S/N.
    safety
        Per window, what the history says about trips (:class:`Safety`; ``None``: nothing).

    Returns
    -------
    list of WindowDecision
        One decision per window, in order, each with the next window.
    """
    rule = rule or StageRule()
    deltas = {w.name: max(sn_response[w.name]) - min(sn_response[w.name]) for w in windows}
    strongest = max(deltas.values()) if deltas else 0.0
    before = list(previous) if previous is not None else [None] * len(windows)
    known = list(safety) if safety is not None else [None] * len(windows)
    out = [_decide(w, sn_response[w.name], deltas[w.name], strongest, rule, p, gained, k)
           for w, p, k in zip(windows, before, known, strict=True)]
    weak = [deltas[w.name] < rule.weak_delta_db or deltas[w.name] < rule.weak_fraction * strongest
            for w in windows]
    if rule.weak_follow and any(d.action == "narrow" and not k for d, k in zip(out, weak,
                                                                               strict=True)):
        # The strong factors are being located: a weak factor's wide window now only spreads
        # interactions over their level means; it is narrowed around its preferred value.
        for i, d in enumerate(out):
            if weak[i]:
                w = d.old
                levels = _centered(w, d.preferred_value, w.step / rule.narrow_factor)
                if levels != w.levels:
                    out[i] = replace(d, action="narrow", new=replace(w, levels=levels),
                                     reason=f"weak effect (Delta {deltas[w.name]:.2f} dB), "
                                     f"strong factors narrowing: step {w.step:g} -> "
                                     f"{levels[1] - levels[0]:g} around {d.preferred_value:g}")
    if rule.trip_ceiling:
        out = [_below(d, k.ceiling) if k is not None and k.ceiling is not None else d
               for d, k in zip(out, known, strict=True)]
    return out


def recentre(decision: WindowDecision, value: float,
             why: str = "the additive prediction missed its confirmation") -> WindowDecision:
    """A narrowing decision's window moved to be centred on ``value`` (same step).

    Used when the best row was adopted (its measurement beat the confirmed additive optimum,
    or the additive model missed its confirmation): the next, narrower window is placed around
    the gains actually adopted, not around the level means that mispredicted them, so the next
    stage's rows surround the measured best point. Other decisions, or a value outside the old
    window, are returned unchanged.
    """
    old, new = decision.old, decision.new
    if decision.action != "narrow" or not old.levels[0] <= value <= old.levels[-1] \
            or value == decision.preferred_value:
        return decision
    levels = _centered(new, value, new.step)
    return replace(decision, new=replace(new, levels=levels),
                   reason=f"{decision.reason}; centred on the adopted {value:g} ({why})")


def parabola_vertex(window: Window, sn_means: Sequence[float]) -> float | None:
    """The vertex of the parabola through a 3-level window's S/N means, on the gain's grid.

    ``None`` unless the window has three levels, the parabola bends down (a maximum) and its
    vertex lies strictly inside the window (docs/campaigns.md, "the vertex refinement").
    """
    if len(window.levels) != 3 or len(sn_means) != 3:
        return None
    (x0, x1, x2), (m0, m1, m2) = window.levels, (float(v) for v in sn_means)
    # Divided differences of the interpolating parabola m(x) = a x^2 + b x + c.
    d01 = (m1 - m0) / (x1 - x0)
    d12 = (m2 - m1) / (x2 - x1)
    a = (d12 - d01) / (x2 - x0)
    if not a < 0:
        return None
    b = d01 - a * (x0 + x1)
    x = -b / (2 * a)
    if not x0 < x < x2:
        return None
    value = quantize(x, window.resolution, window.integer) if _grain(window) else x
    return float(min(max(value, window.lower), window.upper))


def window_around(
    value: float, step: float, *, integer: bool = True, lower: float = 0.0,
    upper: float = math.inf, name: str = "gain", n: int = 3, resolution: float | None = None,
) -> Window:
    """A window of ``n`` levels spaced ``step`` that contains ``value``.

    The value sits in the middle where the bounds allow, else at the end nearest the bound
    (the paper's Table 5 puts the Design of Experiment I gains at an edge level, e.g. KI 1 in
    1/3/5). Used to open Design of Experiment II around the Design of Experiment I result.
    """
    if math.isfinite(lower) and math.isfinite(upper):
        proto = Window(name, (lower, upper), integer, lower, upper, resolution)
    elif math.isfinite(lower):
        proto = Window(name, (lower, lower + 1.0), integer, lower, upper, resolution)
    else:
        proto = Window(name, (value - 1, value), integer, lower, upper, resolution)
    if integer:
        step = max(float(round(step)), 1.0)
    elif resolution is not None:
        step = max(quantize(step, resolution), resolution)
    half = (n - 1) // 2
    for start in (value - half * step, value, value - (n - 1) * step):
        levels = _make_levels(proto, start, step, n)
        if _fit(proto, levels):
            return Window(name, levels, integer, lower, upper, resolution)
    return Window(name, _centered(proto, value, step / 3.0, n), integer, lower, upper,
                  resolution)
