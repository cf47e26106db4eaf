"""The comparison study file (TOML): validated at the door like a campaign file (docs/results.md).

One pydantic model (:class:`StudyModel`: strict types, unknown keys refused, no NaN or
infinity), read through :mod:`taguchi_tune.io.tomlfile`, so that every error names the file,
the line and the key (``study.toml, line 3, key 'budgets.0'``) and nothing runs. The cross
checks the model cannot make alone (the campaign file and its backend, plants that are axes of
the campaign, registered strategies, methods named by ``[best_known]`` and ``[doe2]``) name
their key the same way; an error inside the named campaign file names that file's line and key.

``campaign = "my.toml"`` (relative to the study file) runs the study on the user's own campaign:
its representative axes are the default plants, and every task runs its backend with its noise
levels, windows, initial gains, bounds and response. Without it, the packaged paper campaign.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from taguchi_tune.campaign.config import CampaignConfig, RuleConfig
from taguchi_tune.errors import InputError
from taguchi_tune.io.tomlfile import TomlDocument, load_toml, validate_model
from taguchi_tune.io.values import Name

__all__ = ["Method", "StudyFile", "StudyModel", "DOE2_BUDGETS", "load_study", "study_from_dict"]

#: Design of Experiment II's machine runs at the paper's budget, the start's 3 included:
#: 2 stages x (9 + 1) x 3 (paper layout) and 2 stages x (81 + 1) x 3 (joint L81).
DOE2_BUDGETS = {"paper": 63, "joint": 495}

#: The smallest budget: the baseline (3) and one Taguchi stage (9 rows x 3 + confirmation 3).
MIN_BUDGET = 33

Budget = Annotated[int, Field(ge=MIN_BUDGET, le=1_000_000)]
Design = Literal["paper", "joint"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class MethodTable(_Strict):
    """``[methods.NAME]``: a registered strategy and its settings."""

    strategy: Name | None = None
    #: The strategy's own settings (validated by the strategy when it is built).
    options: dict[str, Any] = Field(default_factory=dict)
    #: Taguchi only: the window rule's thresholds (the campaign file's ``[doe1.rule]``).
    rule: RuleConfig | None = None
    min_gain_db: float | None = Field(default=None, ge=0)
    array: str | None = None


class BestKnownTable(_Strict):
    """``[best_known]``: long runs that set the best-known S/N of each plant."""

    methods: list[Name] = Field(default_factory=list)
    budget: Budget | None = None
    repetitions: int = Field(default=2, ge=1, le=1000)


class Doe2Table(_Strict):
    """``[doe2]``: Design of Experiment II on the connected machine."""

    designs: list[Design] = Field(default_factory=list)
    repetitions: int | None = Field(default=None, ge=1, le=1000)
    budgets: dict[Design, Budget] = Field(default_factory=dict)
    #: A list for every design, or ``{design = [...]}``; default every method.
    methods: list[Name] | dict[Design, list[Name]] | None = None


class StudyModel(_Strict):
    """The whole study file."""

    #: The campaign file the study runs on (relative to the study file); default the packaged
    #: paper campaign.
    campaign: str | None = Field(default=None, min_length=1)
    #: Axes tuned alone; default the campaign's representative axes.
    plants: list[Name] | None = Field(default=None, min_length=1)
    budgets: list[Budget] = Field(default_factory=lambda: [123], min_length=1)
    repetitions: int = Field(default=10, ge=1, le=1000)
    heldout: int = Field(default=5, ge=1, le=1000)
    methods: dict[Name, MethodTable] = Field(min_length=1)
    best_known: BestKnownTable = Field(default_factory=BestKnownTable)
    doe2: Doe2Table = Field(default_factory=Doe2Table)


@dataclass(frozen=True)
class Method:
    """A method of the study: a registered strategy with its options."""

    name: str
    strategy: str
    options: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class StudyFile:
    """A validated study file (``campaign``: the campaign file's absolute path, or empty for the
    packaged paper campaign)."""

    plants: tuple[str, ...]
    budgets: tuple[int, ...]
    repetitions: int
    heldout: int
    methods: tuple[Method, ...]
    best_methods: tuple[str, ...] = ()
    best_budget: int = 0
    best_repetitions: int = 0
    doe2_designs: tuple[str, ...] = ()
    doe2_budgets: Mapping[str, int] = field(default_factory=dict)
    doe2_repetitions: int = 0
    doe2_methods: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    campaign: str = ""


def _campaign(model: StudyModel, doc: TomlDocument) -> tuple[str, CampaignConfig]:
    """The campaign file the study names (absolute path) and its configuration, checked as a
    campaign run checks it (:func:`taguchi_tune.campaign.session.prepare`: the file, then its
    backend's own check of the planned experiments), and refused unless its backend is a
    simulation (deterministic)."""
    from taguchi_tune.campaign.config import load_campaign
    from taguchi_tune.campaign.session import prepare
    from taguchi_tune.study.runner import paper_campaign

    if model.campaign is None:
        return "", paper_campaign()
    at = doc.where(("campaign",))
    path = (Path(doc.path).parent / model.campaign).resolve()
    if not path.is_file():
        raise InputError(f"campaign file {model.campaign!r} not found (looked for {path})", at)
    # A bad campaign names its own file, line and key.
    config, campaign_doc = load_campaign(path)
    backend = prepare(config, path.parent / ".compare.sqlite", None, campaign_doc)
    try:
        if not backend.deterministic:
            raise InputError(f"campaign {model.campaign!r} runs on the {backend.name} backend: "
                             "a comparison study runs every task many times, on a simulated "
                             "backend only (simulator, analytic)", at)
    finally:
        backend.close()
    return str(path), config


def _study(model: StudyModel, doc: TomlDocument) -> StudyFile:
    from taguchi_tune.tuning.registry import strategies

    campaign, config = _campaign(model, doc)
    axes = set(config.axis_names)
    named = f"the campaign {model.campaign!r}" if model.campaign else "the packaged campaign"
    plants = (list(model.plants) if model.plants is not None
              else [g.representative for g in config.all_groups.values()])
    for i, p in enumerate(plants):
        if p not in axes:
            raise InputError(f"plant {p!r} is not an axis of {named} "
                             f"({', '.join(sorted(axes))})", doc.where(("plants", i)))
    if not config.doe1.enabled:
        raise InputError(f"{named} has no Design of Experiment I ([doe1] enabled = false): "
                         "nothing to compare on", doc.where(("campaign",)))
    if model.doe2.designs and not config.doe2.enabled:
        raise InputError(f"{named} has no Design of Experiment II ([doe2] enabled = false)",
                         doc.where(("doe2", "designs")))
    known = set(strategies())
    methods = []
    for name, table in model.methods.items():
        strategy = table.strategy or name
        if strategy not in known:
            at = ("methods", name, "strategy") if table.strategy else ("methods", name)
            raise InputError(f"unknown strategy {strategy!r} (known: {', '.join(sorted(known))})",
                             doc.where(at))
        if strategy == "twin":
            # The twin fits servo-period traces: a campaign whose backend logs none is refused
            # here, as a campaign run refuses it (the runner turns the simulator's log on).
            from taguchi_tune.tuning.twin import traced_backend

            try:
                traced_backend(config.backend.model_dump(), "doe1")
            except InputError as exc:
                at = ("methods", name, "strategy") if table.strategy else ("methods", name)
                raise InputError(exc.detail, doc.where(at)) from None
        # Only what the file sets: the runner fills in each strategy's own defaults.
        options = table.model_dump(exclude_unset=True, exclude={"strategy"})
        methods.append(Method(name, strategy, options))
    names = set(model.methods)

    def known_methods(chosen: list[str], at: tuple[str | int, ...]) -> None:
        for i, m in enumerate(chosen):
            if m not in names:
                raise InputError(f"{m!r} is not a method of the study ({', '.join(names)})",
                                 doc.where((*at, i)))

    best = model.best_known
    known_methods(best.methods, ("best_known", "methods"))
    doe2 = model.doe2
    raw = doe2.methods if doe2.methods is not None else sorted(names)
    per: dict[str, tuple[str, ...]] = {}
    for d in doe2.designs:
        chosen = raw.get(d, sorted(names)) if isinstance(raw, dict) else raw
        known_methods(list(chosen), ("doe2", "methods", d) if isinstance(raw, dict)
                      else ("doe2", "methods"))
        per[d] = tuple(chosen)
    budgets2 = DOE2_BUDGETS | dict(doe2.budgets)
    return StudyFile(tuple(plants), tuple(model.budgets), model.repetitions, model.heldout,
                     tuple(methods), tuple(best.methods),
                     best.budget if best.budget is not None else 10 * max(model.budgets),
                     best.repetitions, tuple(doe2.designs),
                     {d: budgets2[d] for d in doe2.designs},
                     doe2.repetitions if doe2.repetitions is not None else model.repetitions,
                     per, campaign)


def study_from_dict(data: Mapping[str, Any], where: str = "study") -> StudyFile:
    """Validate a study given as a mapping (``where`` names it in messages).

    Raises
    ------
    InputError
        Naming the key of the first problem.
    """
    doc = TomlDocument(path=where, data=dict(data))
    doc.check_numbers()
    return _study(validate_model(StudyModel, doc), doc)


def load_study(path: str | Path) -> StudyFile:
    """Read and validate a study file.

    Raises
    ------
    InputError
        A file that is missing, not UTF-8, not TOML or not a valid study, naming the file, the
        line and the key.
    """
    doc = load_toml(path)
    return _study(validate_model(StudyModel, doc), doc)
