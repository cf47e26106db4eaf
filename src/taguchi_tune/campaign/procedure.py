"""The procedure a campaign file describes, as data: its studies in order (docs/campaigns.md).

:data:`PROCEDURE` is the campaign's phases in the order they run, each naming the studies it
opens and the earlier phase its studies start from; :func:`run_procedure` walks it, and the
engine only measures each study it is handed (:mod:`taguchi_tune.campaign.engine`).

* Design of Experiment I (the paper's Section 4): for every group, its representative axis alone
  (``mode="axis"``), from the group's initial gains and first windows, noise = ``[doe1]
  noise``. An ungrouped axis is a group of its own: a one-axis campaign is just this.
* Design of Experiment II (Section 5, when ``[doe2] enabled``): every axis together
  (``mode="machine"``), starting from Design of Experiment I: each axis gets its group's
  result, windows opened around them with ``step_factor`` times the finest step Design of
  Experiment I reached; the per-axis layout (each axis's gains on the same columns, the paper's
  Table 5) and/or the joint one, noise = ``[doe2] noise``.

Every study is measured first at its starting gains: Design of Experiment I at the initial
gains, Design of Experiment II at the initial gains (the baseline of the final comparison) and
then at the Design of Experiment I gains, from which its strategy starts.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from taguchi_tune.backends.base import ExperimentRequest
from taguchi_tune.campaign.config import (
    CampaignConfig,
    Doe1Config,
    Doe2Config,
    doe2_defaults,
)
from taguchi_tune.campaign.requests import (
    baseline_batch,
    batch_requests,
    identification_batch,
    identification_requests,
)
from taguchi_tune.control.factors import Factor
from taguchi_tune.control.identification import ChirpMove, StepMove
from taguchi_tune.errors import InputError
from taguchi_tune.tuning.base import (
    Batch,
    Decision,
    Gains,
    History,
    Measured,
    Measurement,
    Proposal,
    Stop,
    Strategy,
    StudySpec,
)
from taguchi_tune.tuning.registry import StudyContext, build_strategy
from taguchi_tune.tuning.windows import Window, window_around

__all__ = ["Study", "StudyOutcome", "Phase", "PROCEDURE", "run_procedure", "doe1_studies",
           "doe2_studies", "planned_requests", "doe2_baseline", "doe2_start", "LAYOUTS"]


@dataclass(frozen=True)
class Study:
    """One study: what it tunes, where it starts, and its strategy.

    ``group`` names the motor group of a Design of Experiment I study; ``mode_label`` the
    layout of a Design of Experiment II study as its key names it (:data:`LAYOUTS`:
    ``"paper"`` for the per-axis layout, ``"joint"``), or ``"initial"``. ``identification``
    holds the moves run at the baseline gains after the baseline (``[doe1.identification]``).
    """

    spec: StudySpec
    baseline: Gains
    baseline_name: str
    baseline_key: str
    strategy: Strategy
    group: str = ""
    mode_label: str = ""
    identification: tuple[StepMove | ChirpMove, ...] = ()

    def identification_batch(self) -> Batch | None:
        """The batch of the study's identification moves (``None``: it declares none)."""
        if not self.identification:
            return None
        return identification_batch(f"{self.spec.name} identification",
                                    f"{self.spec.key}/identify", self.baseline,
                                    self.identification)


@dataclass
class StudyOutcome:
    """Where a study ended (:meth:`taguchi_tune.campaign.loop.StudyLoop.run_study`).

    Its start, the adopted measurement, the strategy's stage facts and finest steps, the
    machine runs after the baseline, why it stopped, and — for callers that go on from it (a
    comparison study's curve, the strategies' tests) — the whole history, every decision and
    the baseline's measured batch.
    """

    study: Study
    start: Measurement
    result: Measurement
    stages: list[dict[str, Any]] = field(default_factory=list)
    finest_steps: dict[tuple[str, str], float] = field(default_factory=dict)
    machine_runs: int = 0
    stop_reason: str = ""
    history: History | None = None
    decisions: tuple[Decision, ...] = ()
    baseline: Measured | None = None


def _noise(section: Doe1Config | Doe2Config) -> tuple[str, tuple[float, ...]]:
    if not section.noise:
        # Only a campaign built around :func:`~taguchi_tune.campaign.config.resolve_noise`
        # gets here (a model validated alone): the file's loaders fill or refuse it.
        which = "doe1" if isinstance(section, Doe1Config) else "doe2"
        raise InputError("missing key noise: name the design's noise levels",
                         about=(which, "noise"))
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
        ident = config.doe1.identification
        out.append(Study(spec, {axis: dict(group.initial)}, f"DOE-I {axis} initial gains",
                         f"doe1/{axis}/initial", _strategy("doe1", config.doe1.strategy, context),
                         group=group.name,
                         identification=() if ident is None else tuple(ident.moves)))
    return out


def doe2_baseline(config: CampaignConfig) -> Gains:
    """Every axis at its group's initial gains (the campaign's starting point)."""
    return {a: dict(config.group_of(a).initial) for a in config.axis_names}


def _doe2_initial(config: CampaignConfig) -> Study:
    """Design of Experiment II's first study: the initial gains measured, no stages."""
    return Study(_doe2_spec(config, "DOE-II initial gains", "doe2/baseline"),
                 doe2_baseline(config), "DOE-II initial gains", "doe2/initial",
                 _Measured(), mode_label="initial")


def _doe2_spec(config: CampaignConfig, name: str, key: str) -> StudySpec:
    noise_name, levels = _noise(config.doe2)
    return StudySpec(name, key, tuple(config.axis_names), config.factor_list, noise_name, levels,
                     "machine", config.quality.sn, config.safety.following_error_limit or 0.0,
                     config.backend.model_dump())


def doe2_start(config: CampaignConfig,
               doe1: Mapping[str, tuple[Mapping[str, float], Mapping[str, float]]]
               ) -> tuple[Gains, dict[tuple[str, str], Window]]:
    """Where Design of Experiment II starts: every axis's gains and first windows (Section 5).

    Parameters
    ----------
    config
        The campaign.
    doe1
        Per group, the gains its Design of Experiment I study adopted and the finest step
        each gain ran with; a group without one starts from its initial gains.

    Returns
    -------
    (Gains, dict)
        Each axis at its group's result, and a window around each gain spaced by
        ``[doe2] step_factor`` times that finest step (the group's first window's step when
        there is none).
    """
    seeded: Gains = {}
    first: dict[tuple[str, str], Window] = {}
    factors: dict[str, Factor] = {f.name: f for f in config.factor_list}
    for a in config.axis_names:
        group = config.group_of(a)
        gains, steps = doe1.get(group.name, (group.initial, {}))
        seeded[a] = {g: float(v) for g, v in gains.items()}
        for g, value in seeded[a].items():
            f = factors[g]
            levels = group.windows[g]
            step = steps.get(g, (levels[-1] - levels[0]) / (len(levels) - 1))
            first[(a, g)] = window_around(value, config.doe2.step_factor * step,
                                          integer=f.integer, lower=f.lower, upper=f.upper,
                                          name=g, n=len(levels), resolution=f.resolution)
    return seeded, first


def doe2_studies(config: CampaignConfig, doe1: Mapping[str, StudyOutcome]) -> list[Study]:
    """Design of Experiment II: the initial gains, then one study per layout (Section 5).

    The initial-gains measurement (the baseline of Fig. 14) is its own study without stages
    (a strategy that stops at once), so that every layout starts from the same
    Design-of-Experiment-I measurement.
    """
    seeded, first = doe2_start(config, {
        group.name: (result.result.gains[group.representative],
                     {g: step for (_, g), step in result.finest_steps.items()})
        for group in config.all_groups.values()
        if (result := doe1.get(group.name)) is not None})
    modes: list[Literal["per-axis", "joint"]] = (["per-axis", "joint"]
                                                 if config.doe2.mode == "both"
                                                 else [config.doe2.mode])
    options = _section(config.doe2)
    defaults = doe2_defaults(config.doe2.strategy)
    out = [_doe2_initial(config)]
    for mode in modes:
        key = LAYOUTS[mode]
        label = f"DOE-II {key}"
        spec = _doe2_spec(config, label, f"doe2/{key}")
        context = StudyContext(dict(first), options, label, mode, config.seed, defaults)
        out.append(Study(spec, seeded, "DOE-II start (DOE-I gains)", "doe2/start",
                         _strategy("doe2", config.doe2.strategy, context), mode_label=key))
    return out


#: ``[doe2] mode`` -> the name its study's keys, stage names and summary use. The per-axis
#: layout keeps ``paper``, the name it had when the mode was called so: experiment keys seed
#: the simulators' noise and a resumed store replays its stages by name, so a new name would
#: make every store written before unreadable to ``resume`` and change every result.
LAYOUTS: dict[str, str] = {"per-axis": "paper", "joint": "joint"}


@dataclass(frozen=True)
class Phase:
    """One step of the procedure: the studies it opens and what they start from.

    Parameters
    ----------
    name
        The campaign section (``"doe1"``, ``"doe2"``); its outcomes are filed under it.
    enabled
        Whether the campaign runs this phase.
    studies
        ``studies(config, earlier)``: the phase's studies in order; ``earlier`` is the
        outcomes of the phase named by ``start_from`` (empty when it did not run).
    label
        The name a study's outcome is filed under (its group, its layout).
    start_from
        The earlier phase whose results the studies start from, or ``None``.
    """

    name: str
    enabled: Callable[[CampaignConfig], bool]
    studies: Callable[[CampaignConfig, Mapping[str, StudyOutcome]], list[Study]]
    label: Callable[[Study], str]
    start_from: str | None = None


#: The campaign's procedure: Design of Experiment I on each group's representative, then
#: Design of Experiment II on every axis, started from Design of Experiment I's gains and finest
#: steps (docs/campaigns.md).
PROCEDURE: tuple[Phase, ...] = (
    Phase("doe1", lambda c: c.doe1.enabled, lambda c, _: doe1_studies(c), lambda s: s.group),
    Phase("doe2", lambda c: c.doe2.enabled, doe2_studies, lambda s: s.mode_label,
          start_from="doe1"),
)


def run_procedure(config: CampaignConfig, run: Callable[[Study], StudyOutcome],
                  procedure: tuple[Phase, ...] = PROCEDURE
                  ) -> dict[str, dict[str, StudyOutcome]]:
    """Run every study of ``procedure`` in order with ``run``; its outcomes by phase and label.

    A phase's studies are opened only once the phase it starts from has run, from that
    phase's outcomes. A phase the campaign does not run has no outcomes (``{}``).
    """
    done: dict[str, dict[str, StudyOutcome]] = {}
    for phase in procedure:
        done[phase.name] = {}
        if not phase.enabled(config):
            continue
        earlier = done.get(phase.start_from, {}) if phase.start_from else {}
        for study in phase.studies(config, earlier):
            done[phase.name][phase.label(study)] = run(study)
    return done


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

    Each is a baseline's request exactly as the study loop sends it (the same builder,
    :func:`taguchi_tune.campaign.requests.batch_requests`), and every identification move's
    (:func:`~taguchi_tune.campaign.requests.identification_requests`): Design of Experiment I's
    studies
    (their strategies built, so a refused option or array stops the campaign here) and Design of
    Experiment II's initial gains. Factors, axes, noise names, modes and safety limits are the
    same in every later experiment of the study, so a backend that accepts these accepts the
    campaign.
    """
    safety = config.safety.limits()
    studies = doe1_studies(config) + ([_doe2_initial(config)] if config.doe2.enabled else [])
    out = []
    for study in studies:
        out += batch_requests(study.spec, baseline_batch(study.baseline_name,
                                                         study.baseline_key, study.baseline),
                              safety)
        ident = study.identification_batch()
        if ident is not None:
            # The moves themselves: their kind, speed and travel are the backend's to refuse.
            out += identification_requests(study.spec, ident, safety)
    return out
