"""The campaign file (TOML): what to tune, on what, how, and when to stop (docs/campaigns.md).

A campaign names the backend (whose ``[backend]`` table its own options model validates, see
:mod:`taguchi_tune.backends.registry`), its controllable factors as data (any names, integer or
real, bounds, resolution, unit — :class:`taguchi_tune.control.factors.Factor`), its axes —
alone (``[axes.X]``) or in motor groups with one representative each (the paper's M2, M5, M7,
Section 4) — with initial gains and first level windows, the quality characteristic and S/N
type, the procedure (Design of Experiment I on representatives, optionally Design of
Experiment II on all axes together, each with its noise factor and tuning strategy), safety
limits and the seed. Everything is validated on load (pydantic, unknown keys rejected, no NaN or
infinity); errors name the key and its line (:func:`taguchi_tune.io.tomlfile.validate_model`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from taguchi_tune.backends.registry import lookup
from taguchi_tune.control.factors import Factor, check_factor_name
from taguchi_tune.control.identification import (
    IdentificationMove,
    move_label,
    move_peak_following_error,
)
from taguchi_tune.doe.sn import TUNING_SN_KINDS
from taguchi_tune.errors import InputError, location
from taguchi_tune.io.tomlfile import StrictModel, TomlDocument, load_toml, validate_model
from taguchi_tune.tuning.windows import StageRule

__all__ = [
    "CampaignConfig",
    "AxisConfig",
    "GroupConfig",
    "FactorConfig",
    "Group",
    "load_campaign",
    "campaign_from_dict",
    "check_campaign",
    "campaign_key",
    "placed",
    "where_in",
    "resolve_initial",
    "resolve_noise",
]


def _axis_name(name: str) -> str:
    return check_factor_name(name, "axis")


def _one_line(name: str) -> str:
    if not name.isprintable():
        raise ValueError("the campaign name must be one printable line")
    return name


def _unit(text: str) -> str:
    # A unit reaches the terminal, the report and figure labels: one short printable text.
    if not text or text != text.strip():
        raise ValueError("a unit is a non-empty text without leading or trailing blanks")
    if not text.isprintable():
        raise ValueError(f"unit {text!r} holds a character that is not printable")
    return text


def _printable(text: str) -> str:
    if not text.isprintable():
        raise ValueError(f"{text!r} holds a character that is not printable")
    return text


#: A display unit (``"mm"``, ``"pulse/50 ms"``): non-empty, printable, at most 32 characters.
Unit = Annotated[str, Field(max_length=32), AfterValidator(_unit)]


#: A factor or axis name, checked where it stands (so the error names its key and line).
FactorName = Annotated[str, AfterValidator(check_factor_name)]
AxisName = Annotated[str, AfterValidator(_axis_name)]


class _Strict(StrictModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class FactorConfig(_Strict):
    """One controllable factor: integer or real, bounds, resolution, unit, description."""

    integer: bool = True
    bounds: tuple[float, float] = (0.0, 1.0e6)
    resolution: float | None = Field(default=None, gt=0)
    unit: Annotated[str, Field(max_length=32), AfterValidator(_printable)] = ""
    description: Annotated[str, Field(max_length=200), AfterValidator(_printable)] = ""

    @model_validator(mode="after")
    def _ordered(self) -> FactorConfig:
        if self.bounds[0] >= self.bounds[1]:
            raise ValueError("bounds must be [lower, upper] with lower < upper")
        if self.integer and self.resolution is not None:
            # Ignored until now: an integer factor steps by 1, whatever its resolution says.
            raise ValueError("an integer factor steps by 1: remove its resolution, or set "
                             "integer = false for a real factor on that grid")
        return self

    def factor(self, name: str) -> Factor:
        """The :class:`Factor` this entry defines."""
        return Factor(name, self.integer, self.bounds[0], self.bounds[1], self.resolution,
                      self.unit, self.description)


class GroupConfig(_Strict):
    """Axes with identical motors: one representative is tuned alone (Design of Experiment I)."""

    motor: str | None = None
    axes: list[AxisName] = Field(min_length=1)
    representative: str | None = None
    initial: dict[str, float]
    windows: dict[str, list[float]]


class AxisConfig(_Strict):
    """One axis: its own initial gains and first windows, or only options of a grouped axis."""

    motor: str | None = None
    #: The starting gains, or ``"ini"``: read from the rig by the backend (the LinuxCNC
    #: backend reads them from the INI through the HAL's ``setp`` lines, docs/linuxcnc.md).
    initial: dict[str, float] | Literal["ini"] | None = None
    windows: dict[str, list[float]] | None = None


def _tuning_sn(kind: str) -> str:
    if kind not in TUNING_SN_KINDS:
        raise ValueError(f"unknown S/N kind {kind!r}; choose one of {', '.join(TUNING_SN_KINDS)}")
    return kind


class QualityConfig(_Strict):
    """The quality characteristic: which response, and which S/N ratio (Section 2, step 2)."""

    #: ``y`` (the paper's index of position and velocity errors) or any metric the backend
    #: returns, e.g. ``max_following_error``.
    response: Annotated[str, AfterValidator(lambda v: check_factor_name(v, "response"))] = "y"
    #: One of :data:`taguchi_tune.doe.sn.TUNING_SN_KINDS` (the S/N vocabulary's one place).
    sn: Annotated[str, AfterValidator(_tuning_sn)] = "smaller"


#: The window rule's thresholds, defined once (:class:`taguchi_tune.tuning.windows.StageRule`).
RuleConfig = StageRule


def _one_noise(noise: dict[str, list[float]]) -> dict[str, list[float]]:
    if len(noise) != 1:
        raise ValueError("give exactly one noise factor: {name = [level, level, ...]}")
    (name, levels), = noise.items()
    check_factor_name(name, "noise factor")
    if not levels:
        raise ValueError(f"noise factor {name} needs at least one level")
    return noise


#: Keys of ``[doe1]`` / ``[doe2]`` that are the strategy's, not the study's: left unset they
#: are absent, and the strategy's options model validates them (docs/campaigns.md,
#: "Strategies"; :func:`taguchi_tune.tuning.registry.strategy_options`). Typed ``Any`` here on
#: purpose: a peer refuses them, the Taguchi strategy checks their types and ranges.
StrategyKey = Any


def _legacy_defaults(section: Any, defaults: Mapping[str, Any]) -> Any:
    """A stored section of an earlier release with its strategy keys' old defaults left out.

    Earlier releases stored every key of the section, the Taguchi strategy's defaults
    included, whatever the strategy; a peer now refuses those keys. A section that holds all
    of them at exactly those values was written so (no person writes the whole default rule
    by hand): they are dropped, which changes nothing for any strategy.
    """
    if not isinstance(section, Mapping) or section.get("strategy", "taguchi") == "taguchi":
        return section
    if all(k in section and section[k] == v for k, v in defaults.items()):
        return {k: v for k, v in section.items() if k not in defaults}
    return section


class IdentificationConfig(_Strict):
    """``[doe1.identification]``: moves each study runs once at its starting gains, right after
    its baseline, for a strategy that fits the traces (the twin, docs/twin.md §6).

    Each move is a table of :mod:`taguchi_tune.control.identification` (``kind = "step"`` or
    ``"chirp"``), its amplitude in the backend's position units.
    """

    moves: list[IdentificationMove] = Field(min_length=1, max_length=12)


class Doe1Config(_Strict):
    """Design of Experiment I: each group's representative axis alone, stage after stage.

    ``array``, ``max_stages``, ``min_gain_db``, ``rule`` and the ``options`` table are the
    strategy's (the Taguchi strategy's defaults: :class:`taguchi_tune.tuning.taguchi.
    TaguchiOptions`); ``identification`` is the study's (:class:`IdentificationConfig`).
    """

    enabled: bool = True
    #: ``{name = [level, ...]}``: required, unless the backend declares its default levels for
    #: axis runs (:func:`resolve_noise`, docs/campaigns.md "Noise"). Empty until then: the
    #: file cannot leave it empty (exactly one noise factor).
    noise: dict[str, list[float]] = Field(default_factory=dict)
    strategy: str = "taguchi"
    array: StrategyKey = None
    max_stages: StrategyKey = None
    min_gain_db: StrategyKey = None
    rule: StrategyKey = None
    #: ``[doe1.options]``: the strategy's own settings, validated by the strategy when the
    #: campaign is loaded (docs/campaigns.md, "Strategies").
    options: dict[str, Any] = Field(default_factory=dict)
    #: ``[doe1.identification]``: moves run at the starting gains after the baseline.
    identification: IdentificationConfig | None = None

    _noise = field_validator("noise")(_one_noise)

    @model_validator(mode="before")
    @classmethod
    def _stored(cls, data: Any) -> Any:
        return _legacy_defaults(data, {"array": "auto", "max_stages": 4, "min_gain_db": 0.5,
                                       "rule": StageRule().model_dump()})


#: Design of Experiment II's fine-tuning (the Taguchi strategy's options there unless the file
#: sets them, :class:`taguchi_tune.tuning.registry.StudyContext` ``defaults``): two stages, any
#: gain counts, windows move by their own step and narrow by half, never grow (the paper's
#: Table 5: KP 160/180/200 -> 170/180/190 or 200/210/220); and the paper's additive optimum at
#: confirmation. Fine-tuning windows are narrow, their level means differ by little more than
#: the noise, and a parabola's vertex through them extrapolates the noise (the study: 48.30
#: against 48.25 dB in the paper's layout, 7 repetitions; docs/results.md). A ``[doe2.rule]``
#: table replaces this rule as a whole.
DOE2_TAGUCHI_OPTIONS: dict[str, Any] = {
    "max_stages": 2,
    "min_gain_db": 0.0,
    "rule": StageRule(step_growth=1.0, narrow_factor=2.0, accelerate=1.0, weak_fraction=0.15,
                      bend_narrows=False, max_rise=0.0, precursor=False, trip_ceiling=False,
                      refine_before_stop=False, miss_margin_db=0.0, weak_follow=False,
                      last_stage_refines=False, recentre_best_run=False,
                      joint_narrow=2.0).model_dump(),
    "vertex": "off",
}


#: Design of Experiment II's twin (the twin strategy's options there unless the file sets
#: them; docs/twin.md §7): half the machine runs of the Taguchi strategy's two fine-tuning
#: stages (2 x (9 + 1) x 3 = 60); no gate on the model alone, because on the machine path
#: the axis's own lag is a small part of its following error (the loads the mechanism puts
#: on the drive are most of it, and the residual carries them); a trust region of half a
#: window span around the best measured gains, as a ball (the Design of Experiment I gains
#: stand near the stability boundary, every loop gain raised at once trips where each alone
#: holds, and a machine run that trips stops every axis); and 300 gain sets a search pass
#: (a machine-path move is about six times a Design-of-Experiment-I stroke).
DOE2_TWIN_OPTIONS: dict[str, Any] = {"budget": 30, "max_nrmse": 2.0, "growth": None,
                                     "reach": 0.5, "shape": "ball", "samples": 300}


def doe2_defaults(strategy: str) -> Mapping[str, Any]:
    """The options ``strategy`` takes in Design of Experiment II unless the file sets them."""
    return {"taguchi": DOE2_TAGUCHI_OPTIONS, "twin": DOE2_TWIN_OPTIONS}.get(strategy, {})


class Doe2Config(_Strict):
    """Design of Experiment II: all axes together on the machine path (Section 5).

    ``stages`` (the strategy's ``max_stages``), ``min_gain_db``, ``rule`` and the ``options``
    table are the strategy's (the Taguchi strategy's defaults here:
    :data:`DOE2_TAGUCHI_OPTIONS`).
    """

    enabled: bool = False
    #: ``"per-axis"``: each axis's gains on the same columns of one array per stage (the
    #: paper's Table 5); ``"joint"``: every axis's gains on columns of their own; ``"both"``.
    #: ``"paper"``, the name files and stores written before used, reads as ``"per-axis"``.
    mode: Literal["per-axis", "joint", "both"] = "per-axis"
    #: As ``[doe1] noise``, for machine runs (the backend's default levels when omitted).
    noise: dict[str, list[float]] = Field(default_factory=dict)
    strategy: str = "taguchi"
    stages: StrategyKey = None
    min_gain_db: StrategyKey = None
    #: First windows: the Design of Experiment I gains at the centre, spaced by this many of the
    #: finest Design of Experiment I steps (the paper's Table 5 spaces KP by 20 around 200
    #: after a finest Design of Experiment I step of 10, Table 4).
    step_factor: float = Field(default=2.0, gt=0)
    rule: StrategyKey = None
    #: ``[doe2.options]``: the strategy's own settings (docs/campaigns.md, "Strategies").
    options: dict[str, Any] = Field(default_factory=dict)

    _noise = field_validator("noise")(_one_noise)

    @field_validator("mode", mode="before")
    @classmethod
    def _old_mode(cls, value: Any) -> Any:
        # Files and stores written before name the per-axis layout after the paper.
        return "per-axis" if value == "paper" else value

    @model_validator(mode="before")
    @classmethod
    def _stored(cls, data: Any) -> Any:
        return _legacy_defaults(data, {k: DOE2_TAGUCHI_OPTIONS[k]
                                       for k in ("min_gain_db", "rule")} | {"stages": 2})


class SafetyConfig(_Strict):
    """Safety limits sent with every request; a backend that cannot enforce one refuses.

    ``not_at_rest``: what an experiment whose axis does not come to rest is
    (docs/campaigns.md, "Coming to rest"): ``"report"`` (a measurement, named in every
    output) or ``"trip"`` (a trip, scored with the trip penalty, so every strategy steers
    away from it). It is the loop's, not a limit sent to the backend.
    """

    following_error_limit: float | None = Field(default=None, gt=0)
    not_at_rest: Literal["report", "trip"] = "report"

    def limits(self) -> dict[str, float]:
        """The limits that are set, as sent in each request."""
        return {k: float(v) for k, v in self.model_dump(exclude={"not_at_rest"}).items()
                if v is not None}


class ReferenceConfig(_Strict):
    """Published results to compare with (only where the campaign asks for it)."""

    source: Literal["lee-kim-2000"]


class BackendTable(BaseModel):
    """The ``[backend]`` table: ``kind`` plus the kind's own keys (validated by its model)."""

    model_config = ConfigDict(extra="allow", frozen=True)

    kind: str = "simulator"


class CampaignConfig(_Strict):
    """The whole campaign file."""

    name: Annotated[str, AfterValidator(_one_line)] = Field(default="campaign", min_length=1,
                                                            max_length=120)
    seed: int = 0
    #: Failed (not tripped) experiments are run again up to this many times.
    retries: int = Field(default=1, ge=0, le=10)
    backend: BackendTable = Field(default_factory=BackendTable)
    quality: QualityConfig = Field(default_factory=QualityConfig)
    factors: dict[FactorName, FactorConfig] = Field(min_length=1)
    groups: dict[str, GroupConfig] = Field(default_factory=dict)
    axes: dict[AxisName, AxisConfig] = Field(default_factory=dict)
    doe1: Doe1Config = Field(default_factory=Doe1Config)
    doe2: Doe2Config = Field(default_factory=Doe2Config)
    safety: SafetyConfig = Field(default_factory=SafetyConfig)
    reference: ReferenceConfig | None = None
    #: Display units for the report and status (override what the backend says).
    units: dict[str, Unit] = Field(default_factory=dict)
    #: Folder relative paths are resolved against (default: the campaign file's folder,
    #: recorded absolute in the store).
    base_dir: str | None = None

    @model_validator(mode="after")
    def _cross_checks(self) -> CampaignConfig:
        if not self.groups and not self.axes:
            raise ValueError("name at least one axis: [axes.NAME] or [groups.NAME]")
        seen: set[str] = set()
        for gname, group in self.groups.items():
            for axis in group.axes:
                if axis in seen:
                    raise ValueError(f"axis {axis} is in more than one group ({gname})")
                seen.add(axis)
        return self

    # ------------------------------------------------------------------ derived views
    @property
    def factor_list(self) -> tuple[Factor, ...]:
        """The factors as :class:`Factor`, in the campaign file's order."""
        return tuple(f.factor(n) for n, f in self.factors.items())

    @property
    def all_groups(self) -> dict[str, Group]:
        """Every group: the declared ones, then each ungrouped axis as a group of its own."""
        out: dict[str, Group] = {}
        for gname, g in self.groups.items():
            out[gname] = Group(gname, tuple(g.axes), g.representative or g.axes[0], g.motor,
                               dict(g.initial), {k: list(v) for k, v in g.windows.items()})
        grouped = {a for g in self.groups.values() for a in g.axes}
        for axis, a in self.axes.items():
            if axis in grouped:
                continue
            initial = a.initial if isinstance(a.initial, dict) else {}
            out[axis] = Group(axis, (axis,), axis, a.motor, initial,
                              {k: list(v) for k, v in (a.windows or {}).items()})
        return out

    @property
    def axis_names(self) -> list[str]:
        """Every axis, in the campaign file's order (groups first, then ungrouped axes)."""
        return [a for g in self.all_groups.values() for a in g.axes]

    def group_of(self, axis: str) -> Group:
        """The group an axis belongs to."""
        for group in self.all_groups.values():
            if axis in group.axes:
                return group
        raise KeyError(axis)

    def motor_of(self, axis: str) -> str | None:
        """The motor an axis names (its own entry first, then its group's)."""
        own = self.axes.get(axis)
        if own is not None and own.motor:
            return own.motor
        return self.group_of(axis).motor

    def axis_options(self) -> dict[str, dict[str, Any]]:
        """``{axis: {"motor": ...}}`` for the backend context."""
        return {a: ({"motor": m} if (m := self.motor_of(a)) else {}) for a in self.axis_names}

    def to_document(self) -> dict[str, Any]:
        """JSON form, in the file's key order (stored; :func:`campaign_from_dict` reads it).

        Each study's strategy keys are stored as the strategy runs them, defaults included
        (:func:`effective_section`): a campaign resumed by a later release whose defaults
        changed runs on as it started.
        """
        doc = self.model_dump(mode="json", exclude_none=True)
        doc["doe1"] = effective_section("doe1", self.doe1)
        doc["doe2"] = effective_section("doe2", self.doe2)
        for name, _ in _DESIGN_MODES:
            if not doc[name].get("noise", True):  # not given, and no default: a disabled
                del doc[name]["noise"]            # design's
        return doc


class Group:
    """A motor group after normalisation (declared, or one ungrouped axis)."""

    __slots__ = ("name", "axes", "representative", "motor", "initial", "windows")

    def __init__(self, name: str, axes: tuple[str, ...], representative: str,
                 motor: str | None, initial: dict[str, float],
                 windows: dict[str, list[float]]) -> None:
        self.name = name
        self.axes = axes
        self.representative = representative
        self.motor = motor
        self.initial = initial
        self.windows = windows


def _where(doc: TomlDocument | None, path: tuple[str | int, ...]) -> str | None:
    return where_in(doc, path)


def where_in(doc: TomlDocument | None, path: tuple[str | int, ...]) -> str:
    """``file, line N, key 'a.b'`` of a campaign key (``key 'a.b'`` without a document)."""
    return doc.where(path) if doc is not None else location(key=".".join(map(str, path)))


def campaign_key(config: CampaignConfig, about: tuple[str, ...] | None) -> tuple[str, ...]:
    """The campaign key a refusal's ``about`` names (:class:`~taguchi_tune.errors.InputError`).

    Backends speak of axes and modes, not of the file's tables: ``("axis", "M5", "motor")``
    is the ``motor`` of axis M5's own table or of its group's, ``("noise", "axis")`` the
    noise of Design of Experiment I (``"machine"``: II). Anything else is a key already; no
    ``about`` is the ``[backend]`` table, whose backend refused.
    """
    if not about:
        return ("backend",)
    if about[0] == "axis" and len(about) >= 2:
        axis, rest = about[1], tuple(about[2:])
        own = config.axes.get(axis)
        if own is not None and (rest != ("motor",) or own.motor):
            return ("axes", axis, *rest)
        for gname, group in config.groups.items():
            if axis in group.axes:
                return ("groups", gname, *rest)
        return ("axes", axis, *rest)
    if about[0] == "noise":
        return ("doe2" if about[1:] == ("machine",) else "doe1", "noise")
    return tuple(about)


def placed(exc: InputError, config: CampaignConfig, doc: TomlDocument | None) -> InputError:
    """``exc`` naming its place in the campaign file (unchanged when it names one already)."""
    if exc.where is not None:
        return exc
    return InputError(exc.detail, where_in(doc, campaign_key(config, exc.about)), hint=exc.hint)


def check_campaign(config: CampaignConfig, doc: TomlDocument | None = None) -> None:
    """Cross-checks the models cannot make alone: names, windows and initial gains vs bounds.

    Raises
    ------
    InputError
        Naming the key (and its line when ``doc`` is given).
    """
    factors = {f.name: f for f in config.factor_list}
    for gname, group in config.groups.items():
        if group.representative is not None and group.representative not in group.axes:
            raise InputError(f"representative {group.representative!r} is not one of the "
                             f"group's axes {group.axes}",
                             _where(doc, ("groups", gname, "representative")))
    grouped = {a for g in config.groups.values() for a in g.axes}
    for axis, a in config.axes.items():
        if axis in grouped and (a.initial is not None or a.windows is not None):
            raise InputError(f"axis {axis} belongs to a group: its initial gains and windows "
                             "come from the group", _where(doc, ("axes", axis)))
    for g in config.all_groups.values():
        table = "groups" if g.name in config.groups else "axes"
        _check_group(g, factors, doc, (table, g.name))
    if not config.doe1.enabled and not config.doe2.enabled:
        raise InputError("the campaign plans no experiment: enable [doe1] or [doe2]",
                         _where(doc, ("doe1", "enabled")))
    # [units]: display units of the position, the velocity, the controller's output (traces
    # of that quantity) and each noise factor; any other key (a typo, a noise factor the
    # campaign does not have) would be silently ignored.
    noise = [*config.doe1.noise, *config.doe2.noise]
    for key in config.units:
        if key not in ("position", "velocity", "output", *noise):
            raise InputError(f"unknown unit key {key!r} (the keys are position, velocity, "
                             f"output and the noise factors: {', '.join(noise)})",
                             _where(doc, ("units", key)))
    check_strategies(config, doc)
    _check_identification(config, doc)
    lookup_backend_options(config, doc)


def _check_identification(config: CampaignConfig, doc: TomlDocument | None) -> None:
    """``[doe1.identification]``: only for a strategy that fits traces, and every move within
    the following-error limit (a move whose error alone would trip the axis is never sent)."""
    ident = config.doe1.identification
    if ident is None:
        return
    at = ("doe1", "identification")
    if not config.doe1.enabled:
        raise InputError("identification moves need Design of Experiment I: [doe1] is "
                         "disabled", _where(doc, at))
    from taguchi_tune.tuning.registry import lookup as strategy_kind

    if not strategy_kind(config.doe1.strategy).reads_traces:
        raise InputError(f"identification moves are fitted by the twin strategy; strategy "
                         f"{config.doe1.strategy!r} would run them and not read them "
                         "(set [doe1] strategy = \"twin\" or remove the table)",
                         _where(doc, at))
    limit = config.safety.following_error_limit
    for i, move in enumerate(ident.moves):
        peak = move_peak_following_error(move)
        if limit is not None and not peak < limit:
            why = ("a step's following error reaches its amplitude" if move.kind == "step"
                   else "a chirp's following error can reach twice its amplitude")
            raise InputError(f"identification move {i + 1} ({move_label(move)}) could reach a "
                             f"following error of {peak:g}, not below [safety] "
                             f"following_error_limit = {limit:g} ({why})",
                             _where(doc, (*at, "moves", i, "amplitude")))


def _study_defaults(name: str, section: Doe1Config | Doe2Config) -> Mapping[str, Any]:
    return doe2_defaults(section.strategy) if name == "doe2" else {}


def effective_section(name: Literal["doe1", "doe2"], section: Doe1Config | Doe2Config
                      ) -> dict[str, Any]:
    """A study's section with its strategy keys as the strategy runs them (defaults filled in).

    The section's own strategy keys (``[doe1] max_stages``, ``[doe2] stages``) stay in the
    section, every other option goes to its ``options`` table, in the model's order; options
    the strategy leaves unset (``None``) are left out.
    """
    from taguchi_tune.tuning.registry import strategy_options

    raw = section.model_dump(mode="json", exclude_none=True)
    options = strategy_options(section.strategy, raw, _study_defaults(name, section))
    if options is None:  # a strategy that checks its own keys: stored as the file has them
        return raw
    values = options.model_dump(mode="json", exclude_none=True)
    if name == "doe2" and "max_stages" in values:
        values["stages"] = values.pop("max_stages")
    own = set(type(section).model_fields) - {"options"}
    out: dict[str, Any] = {}
    for key in type(section).model_fields:
        if key == "options":
            out["options"] = {k: v for k, v in values.items() if k not in own}
        elif key in values:
            out[key] = values[key]
        elif key in raw:
            out[key] = raw[key]
    return out


def check_strategies(config: CampaignConfig, doc: TomlDocument | None = None) -> None:
    """Validate ``[doe1]`` and ``[doe2]``'s strategy keys with each strategy's options model.

    Every strategy refuses the keys it does not know (a peer refuses ``[doe1] max_stages``),
    here at load, before any study is planned.

    Raises
    ------
    InputError
        An unknown strategy, an unknown key or a bad value, naming the key (and its line).
    """
    from taguchi_tune.tuning.registry import strategy_options

    for name, section in (("doe1", config.doe1), ("doe2", config.doe2)):
        try:
            strategy_options(section.strategy, section.model_dump(mode="json"),
                             _study_defaults(name, section))
        except InputError as exc:
            raise InputError(exc.detail, _where(doc, (name, *(exc.about or ()))),
                             hint=exc.hint) from None


def resolve_traces(config: CampaignConfig, doc: TomlDocument | None = None) -> CampaignConfig:
    """The campaign with the servo-period log its twin studies need turned on.

    A study with ``strategy = "twin"`` needs a backend that logs servo-period traces
    (:func:`taguchi_tune.tuning.twin.traced_backend`); the simulator's ``servo_traces`` is
    written into ``[backend]`` when left out, so the store records what ran. A campaign run
    applies it before the store exists, unless it is given a backend object (whose traces
    are its own).

    Raises
    ------
    InputError
        A backend that logs no traces the twin reads, naming the key (and its line).
    """
    from taguchi_tune.tuning.twin import traced_backend

    table = config.backend.model_dump()
    update = dict(table)
    for name in ("doe1", "doe2"):
        section: Doe1Config | Doe2Config = getattr(config, name)
        if section.enabled and section.strategy == "twin":
            try:
                update = traced_backend(update, name)
            except InputError as exc:
                raise InputError(exc.detail, _where(doc, exc.about or ("backend",))) from None
    if update == table:
        return config
    return config.model_copy(update={"backend": BackendTable.model_validate(update)})


def _check_group(g: Group, factors: Mapping[str, Factor], doc: TomlDocument | None,
                 at: tuple[str, str]) -> None:
    for what, table in (("initial", g.initial), ("windows", g.windows)):
        for factor in table:
            if factor not in factors:
                raise InputError(f"unknown factor {factor!r} (factors: {', '.join(factors)})",
                                 _where(doc, (*at, what, factor)))
    for name, f in factors.items():
        if name not in g.windows:
            raise InputError(f"no first window for factor {name}", _where(doc, (*at, "windows")))
        if name not in g.initial:
            raise InputError(f"no initial value for factor {name}", _where(doc, (*at, "initial")))
        value = g.initial[name]
        where = _where(doc, (*at, "initial", name))
        if not f.contains(value):
            raise InputError(f"initial {name} = {value:g} lies outside its bounds "
                             f"[{f.lower:g}, {f.upper:g}]", where)
        if f.integer and not float(value).is_integer():
            raise InputError(f"{name} is an integer factor; initial value {value:g} is not",
                             where)
    for name, levels in g.windows.items():
        f = factors[name]
        where = _where(doc, (*at, "windows", name))
        if len(levels) < 2 or any(b <= a for a, b in zip(levels, levels[1:], strict=False)):
            raise InputError("a window needs at least two strictly ascending levels", where)
        if levels[0] < f.lower or levels[-1] > f.upper:
            raise InputError(f"window {levels} lies outside the bounds [{f.lower:g}, "
                             f"{f.upper:g}]", where)
        if f.integer and any(not float(v).is_integer() for v in levels):
            raise InputError(f"{name} is an integer factor; window {levels} is not", where)
        if not f.integer and f.resolution is not None \
                and any(f.round(v) != v for v in levels):
            raise InputError(f"window {levels} is not on {name}'s resolution "
                             f"{f.resolution:g}", where)
    lens = {len(v) for v in g.windows.values()}
    if len(lens) != 1:
        raise InputError("every window of a group needs the same number of levels",
                         _where(doc, (*at, "windows")))


def lookup_backend_options(config: CampaignConfig, doc: TomlDocument | None = None) -> BaseModel:
    """Validate the ``[backend]`` table with its kind's own options model.

    Raises
    ------
    InputError
        Unknown kind, unknown key, bad value — naming the key (and line).
    """
    table = config.backend.model_dump()
    try:
        kind = lookup(config.backend.kind)
    except KeyError as exc:
        raise InputError(str(exc.args[0]), _where(doc, ("backend", "kind"))) from None
    if doc is not None:
        sub = TomlDocument(path=doc.path, data={"backend": table}, lines=doc.lines)
        return validate_model(kind.options, sub, ("backend",))
    try:
        return kind.options.model_validate(table)
    except ValidationError as exc:
        err = exc.errors()[0]
        key = ".".join(str(p) for p in ("backend", *err["loc"]))
        raise InputError(err["msg"].removeprefix("Value error, "), key) from None


def load_campaign(path: str | Path) -> tuple[CampaignConfig, TomlDocument]:
    """Read, validate and cross-check a campaign file.

    Returns
    -------
    (CampaignConfig, TomlDocument)
        The validated configuration and the parsed document (its text goes into the store).
    """
    doc = load_toml(str(path))
    config = resolve_noise(validate_model(CampaignConfig, doc), doc)
    base = Path(config.base_dir) if config.base_dir else Path(path).resolve().parent
    config = resolve_initial(config, base, doc)
    check_campaign(config, doc)
    return config, doc


#: Each design's section and the mode of its requests (the key of a backend's default noise).
_DESIGN_MODES: tuple[tuple[Literal["doe1", "doe2"], str], ...] = (("doe1", "axis"),
                                                                   ("doe2", "machine"))


def resolve_noise(config: CampaignConfig, doc: TomlDocument | None = None) -> CampaignConfig:
    """The campaign with every omitted ``noise`` taken from the backend's declared levels.

    Generic configuration has no noise levels of its own: a design's ``noise`` is the file's,
    or the default levels the backend kind declares for that design's runs
    (:attr:`taguchi_tune.backends.registry.BackendKind.noise`, docs/campaigns.md "Noise").
    The levels are written into the campaign, so the store records the ones that ran.

    Raises
    ------
    InputError
        An enabled design without ``noise`` whose backend declares none (naming the key and
        its line), or an unknown backend kind.
    """
    missing = [(name, mode) for name, mode in _DESIGN_MODES if not getattr(config, name).noise]
    if not missing:
        return config
    try:
        kind = lookup(config.backend.kind)
    except KeyError as exc:
        raise InputError(str(exc.args[0]), _where(doc, ("backend", "kind"))) from None
    update: dict[str, Any] = {}
    for name, mode in missing:
        section: Doe1Config | Doe2Config = getattr(config, name)
        declared = kind.noise.get(mode)
        if declared:
            (noise, levels), = declared.items()
            update[name] = section.model_copy(
                update={"noise": {noise: [float(v) for v in levels]}})
        elif section.enabled:
            raise InputError(f"missing key noise: the {kind.kind} backend declares no default "
                             f"noise levels for {mode} runs; give [{name}] noise = "
                             "{name = [level, level, ...]}", _where(doc, (name, "noise")))
    return config.model_copy(update=update) if update else config


def resolve_initial(config: CampaignConfig, base_dir: Path,
                    doc: TomlDocument | None = None) -> CampaignConfig:
    """The campaign with every ``initial = "ini"`` replaced by the gains the backend reads.

    The values are read once, when the campaign is loaded, and stored with it: a ``resume``
    starts from the same gains even if the INI changed since.

    Raises
    ------
    InputError
        When the backend cannot read initial gains, or cannot find one (naming the key).
    """
    asking = [a for a, ax in config.axes.items() if ax.initial == "ini"]
    if not asking:
        return config
    options = lookup_backend_options(config, doc)
    kind = lookup(config.backend.kind)
    axes = dict(config.axes)
    for axis in asking:
        where = _where(doc, ("axes", axis, "initial"))
        if kind.initial is None:
            raise InputError(f"the {kind.kind} backend cannot read initial gains; give them",
                             where)
        try:
            values = kind.initial(options, base_dir, axis, list(config.factors))
        except InputError as exc:
            raise InputError(exc.detail, exc.where or where) from None
        axes[axis] = config.axes[axis].model_copy(update={"initial": values})
    return config.model_copy(update={"axes": axes})


def campaign_from_dict(data: Mapping[str, Any], where: str = "campaign",
                       check_numbers: bool = True) -> CampaignConfig:
    """Validate a campaign given as a mapping (from Python, or read back from a store).

    Parameters
    ----------
    data
        The campaign file's content.
    where
        How messages name it.
    check_numbers
        Refuse NaN, infinity and huge numbers and warn about extreme ones
        (:class:`~taguchi_tune.errors.ExtremeValueWarning`) exactly as for the file; a store's
        campaign, told once when it was created, passes ``False``.

    Raises
    ------
    InputError
        Naming the key of the first problem.
    """
    doc = TomlDocument(path=where, data=dict(data))
    if check_numbers:
        doc.check_numbers()
    config = resolve_noise(validate_model(CampaignConfig, doc), doc)
    config = resolve_initial(config, Path(config.base_dir or "."), doc)
    check_campaign(config, doc)
    return config
