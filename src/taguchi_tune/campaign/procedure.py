"""The procedure a campaign file describes, as studies (docs/campaigns.md).

* Design of Experiment I (the paper's Section 4): for every group, its representative axis alone
  (``mode="axis"``), from the group's initial gains (Table 1) and first windows (Table 2), noise
  = ``[doe1] noise``. An ungrouped axis is a group of its own: a one-axis campaign is just this.
* Design of Experiment II (Section 5, when ``[doe2] enabled``): every axis together
  (``mode="machine"``), from the Design of Experiment I gains (each axis gets its group's
  result), windows opened around them with ``step_factor`` times the finest step Design of
  Experiment I reached; the paper's layout (each axis's gains on the same columns, Table 5)
  and/or the joint one, noise = ``[doe2] noise``.

Every study is measured first at its starting gains: Design of Experiment I at the initial
gains, Design of Experiment II at the initial gains (the baseline of Fig. 14) and then at the
Design of Experiment I gains, from which its strategy starts.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from taguchi_tune.backends.base import ExperimentRequest
from taguchi_tune.campaign.config import (
    DOE2_TAGUCHI_OPTIONS,
    CampaignConfig,
    Doe1Config,
    Doe2Config,
)
from taguchi_tune.control.factors import Factor
from taguchi_tune.errors import InputError
from taguchi_tune.tuning.base import (
    Gains,
    History,
    Measurement,
    Proposal,
    Stop,
    Strategy,
    StudySpec,
)
from taguchi_tune.tuning.registry import StudyContext, build_strategy
from taguchi_tune.tuning.windows import Window, window_around

if TYPE_CHECKING:
    from taguchi_tune.campaign.engine import StudyOutcome

__all__ = ["Study", "doe1_studies", "doe2_studies", "planned_requests", "doe2_baseline"]


@dataclass(frozen=True)
class Study:
    """One study: what it tunes, where it starts, and its strategy.

    ``group`` names the motor group of a Design of Experiment I study; ``mode_label`` the
    layout of a Design of Experiment II study (``"paper"`` or ``"joint"``).
    """

    spec: StudySpec
    baseline: Gains
    baseline_name: str
    baseline_key: str
    strategy: Strategy
    group: str = ""
    mode_label: str = ""


def _noise(section: Doe1Config | Doe2Config) -> tuple[str, tuple[float, ...]]:
    ((name, levels),) = section.noise.items()
    return name, tuple(float(v) for v in levels)


def _windows(config: CampaignConfig, axes: list[str],
             source: Mapping[str, Mapping[str, list[float]]]) -> dict[tuple[str, str], Window]:
    return {(a, f.name): Window.of(f, source[a][f.name]) for a in axes for f in config.factor_list}


def _section(section: Doe1Config | Doe2Config) -> dict[str, Any]:
    return section.model_dump(mode="json")


def _strategy(section: Literal["doe1", "doe2"], name: str, context: StudyContext) -> Strategy:
    # A strategy refuses its options and its design without knowing the file: the refusal
    # names the study's section (``doe1.array``, ``doe2.strategy``), placed in the file by
    # the caller (:func:`taguchi_tune.campaign.config.placed`).
    try:
        return build_strategy(name, context)
    except KeyError as exc:
        raise InputError(str(exc.args[0]), about=(section, "strategy")) from None
    except InputError as exc:
        if exc.where is not None:
            raise
        # Untagged, a strategy's refusal is of its options table ("strategy gp: unknown
        # option(s) vertex") or of the study as a whole.
        about = exc.about or (("options",) if "option" in exc.detail else ())
        raise InputError(exc.detail, hint=exc.hint, about=(section, *about)) from None


def doe1_studies(config: CampaignConfig) -> list[Study]:
    """Design of Experiment I: one study per group, on its representative axis."""
    if not config.doe1.enabled:
        return []
    noise_name, levels = _noise(config.doe1)
    out = []
    for group in config.all_groups.values():
        axis = group.representative
        spec = StudySpec(f"DOE-I {axis}", f"doe1/{axis}", (axis,), config.factor_list,
                         noise_name, levels, "axis", config.quality.sn,
                         config.safety.following_error_limit or 0.0,
                         config.backend.model_dump())
        context = StudyContext(_windows(config, [axis], {axis: group.windows}),
                               _section(config.doe1), f"DOE-I {axis}", "per-axis", config.seed)
        out.append(Study(spec, {axis: dict(group.initial)}, f"DOE-I {axis} initial gains",
                         f"doe1/{axis}/initial", _strategy("doe1", config.doe1.strategy, context),
                         group=group.name))
    return out


def doe2_baseline(config: CampaignConfig) -> Gains:
    """Every axis at its group's initial gains (the vendor's tuning, Table 1)."""
    return {a: dict(config.group_of(a).initial) for a in config.axis_names}


def _doe2_spec(config: CampaignConfig, name: str, key: str) -> StudySpec:
    noise_name, levels = _noise(config.doe2)
    return StudySpec(name, key, tuple(config.axis_names), config.factor_list, noise_name, levels,
                     "machine", config.quality.sn)


def doe2_studies(config: CampaignConfig, doe1: Mapping[str, StudyOutcome]) -> list[Study]:
    """Design of Experiment II: the initial gains, then one study per layout (Section 5).

    The initial-gains measurement (the baseline of Fig. 14) is its own study without stages
    (a strategy that stops at once), so that every layout starts from the same
    Design-of-Experiment-I measurement.
    """
    axes = config.axis_names
    seeded: Gains = {}
    first: dict[tuple[str, str], Window] = {}
    factors: dict[str, Factor] = {f.name: f for f in config.factor_list}
    for a in axes:
        group = config.group_of(a)
        result = doe1.get(group.name)
        if result is not None:
            seeded[a] = dict(result.result.gains[group.representative])
            steps = {g: s for (_, g), s in result.finest_steps.items()}
        else:
            seeded[a] = dict(group.initial)
            steps = {}
        for g, value in seeded[a].items():
            f = factors[g]
            levels = group.windows[g]
            step = steps.get(g, (levels[-1] - levels[0]) / (len(levels) - 1))
            first[(a, g)] = window_around(value, config.doe2.step_factor * step,
                                          integer=f.integer, lower=f.lower, upper=f.upper,
                                          name=g, n=len(levels), resolution=f.resolution)
    modes: list[Literal["paper", "joint"]] = (["paper", "joint"] if config.doe2.mode == "both"
                                              else [config.doe2.mode])
    options = _section(config.doe2) | {"max_stages": config.doe2.stages}
    if config.doe2.strategy == "taguchi":
        options["options"] = DOE2_TAGUCHI_OPTIONS | dict(options.get("options") or {})
    out = [Study(_doe2_spec(config, "DOE-II initial gains", "doe2/baseline"),
                 doe2_baseline(config), "DOE-II initial gains", "doe2/initial",
                 _Measured(), mode_label="initial")]
    for mode in modes:
        label = "DOE-II paper" if mode == "paper" else "DOE-II joint"
        spec = _doe2_spec(config, label, f"doe2/{mode}")
        context = StudyContext(dict(first), options, label,
                               "per-axis" if mode == "paper" else "joint", config.seed)
        out.append(Study(spec, seeded, "DOE-II start (DOE-I gains)", "doe2/start",
                         _strategy("doe2", config.doe2.strategy, context), mode_label=mode))
    return out


class _Measured(Strategy):
    """A study that only measures its starting gains (no stages)."""

    name = "measure"

    def propose(self, history: History) -> Proposal:
        """Stop at once: the baseline is all there is to measure."""
        return Proposal(Stop("a measurement only"))

    def result(self, history: History) -> Measurement:
        """The baseline."""
        return history.start


def planned_requests(config: CampaignConfig) -> list[ExperimentRequest]:
    """The first experiments of every study: what the backend must accept before anything runs.

    Factors, axes, noise names, modes and safety limits are the same in every later
    experiment of the study, so a backend that accepts these accepts the campaign.
    """
    safety = config.safety.limits()
    out = []
    for study in doe1_studies(config):
        for j, v in enumerate(study.spec.noise_levels):
            out.append(ExperimentRequest(key=f"{study.baseline_key}/n{j + 1}",
                                         axes=study.spec.axes, gains=study.baseline,
                                         noise={study.spec.noise_name: v}, mode="axis",
                                         safety=safety))
    if config.doe2.enabled:
        spec = _doe2_spec(config, "DOE-II initial gains", "doe2")
        for j, v in enumerate(spec.noise_levels):
            out.append(ExperimentRequest(key=f"doe2/initial/n{j + 1}", axes=spec.axes,
                                         gains=doe2_baseline(config),
                                         noise={spec.noise_name: v}, mode="machine",
                                         safety=safety))
    return out
