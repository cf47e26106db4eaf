"""Tuning strategies by name: ``[doe1] strategy = "..."`` -> options model and factory.

As for backend kinds (:mod:`taguchi_tune.backends.registry`), adding a strategy is one module
that calls :func:`register` with its pydantic options model and a ``build(options, context)``
function, plus one entry in the built-in table of :data:`_STRATEGIES` (or an entry point in the
group ``taguchi_tune.strategies``). The study's section of the campaign file is validated by the
strategy's own model (:func:`strategy_options`), so each strategy names and checks its own keys
and refuses every other one (docs/campaigns.md, "Strategies").
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, ValidationError

from taguchi_tune._registry import Registry
from taguchi_tune.errors import InputError
from taguchi_tune.io.tomlfile import lax_coercion
from taguchi_tune.tuning.base import Strategy
from taguchi_tune.tuning.windows import Window

__all__ = ["StudyContext", "StrategyKind", "NoOptions", "STUDY_KEYS", "OBJECT_PREFIX", "register",
           "lookup", "build_strategy", "strategies", "strategy_options", "strategy_object"]

#: Keys of a study's section that belong to the study, not to its strategy (docs/campaigns.md):
#: every other key of ``[doe1]`` / ``[doe2]`` and of their ``options`` table is the strategy's.
STUDY_KEYS = frozenset({"enabled", "noise", "strategy", "mode", "step_factor", "options",
                        "identification"})


@dataclass(frozen=True)
class StudyContext:
    """What a strategy is built from: the study's first windows and the campaign's options.

    Parameters
    ----------
    windows
        The first window of every slot ``(axis, factor)``, in the campaign's factor order
        (strategies that search a box use the windows' span inside the factors' bounds).
    options
        The campaign file's section of this study (``[doe1]`` or ``[doe2]``), as a mapping; its
        strategy keys are validated by the strategy's options model (:func:`strategy_options`).
    label
        Prefix of stage names, e.g. ``"DOE-I M5"``.
    design
        ``"per-axis"`` or ``"joint"`` (how a multi-axis study lays out its factors).
    seed
        For strategies that draw random numbers (derived from the campaign seed and study).
    defaults
        Option values this study takes unless the section sets them (Design of Experiment II's
        fine-tuning rule, :data:`taguchi_tune.campaign.config.DOE2_TAGUCHI_OPTIONS`).
    """

    windows: Mapping[tuple[str, str], Window]
    options: Mapping[str, Any] = field(default_factory=dict)
    label: str = ""
    design: Literal["per-axis", "joint"] = "per-axis"
    seed: int = 0
    defaults: Mapping[str, Any] = field(default_factory=dict)


class NoOptions(BaseModel):
    """The options model of a strategy without options: every key is refused."""

    model_config = ConfigDict(extra="forbid", frozen=True)


@dataclass(frozen=True)
class StrategyKind:
    """One registered strategy: its options model and ``build(options, context)``.

    ``options`` is ``None`` for a strategy registered the earlier way, ``build(context)``,
    which reads and checks its own keys from ``context.options``.
    """

    name: str
    options: type[BaseModel] | None
    build: Callable[..., Strategy]
    summary: str = ""
    #: Whether the strategy fits the experiments' traces (the twin): a study's identification
    #: moves (``[doe1.identification]``) are only run for such a strategy.
    reads_traces: bool = False


_STRATEGIES: Registry[StrategyKind] = Registry(
    "strategy", "taguchi_tune.strategies",
    {"taguchi": "taguchi_tune.tuning.taguchi", "twin": "taguchi_tune.tuning.twin",
     **{name: "taguchi_tune.tuning.peers" for name in ("random", "nelder-mead", "optuna", "gp")}})


def register(name: str, build: Callable[..., Strategy],
             options: type[BaseModel] | None = None, summary: str = "",
             reads_traces: bool = False) -> None:
    """Register a strategy.

    Parameters
    ----------
    name
        The name used in ``[doe1] strategy`` / ``[doe2] strategy``.
    build
        ``build(options, context) -> Strategy``, ``options`` an instance of ``options``; without
        an ``options`` model, ``build(context)`` (the earlier form: the strategy reads and
        refuses its own keys from ``context.options``).
    options
        Pydantic model of the strategy's keys (unknown keys forbidden; :class:`NoOptions` for
        a strategy without any).
    summary
        One line for docs and messages.
    reads_traces
        The strategy fits the experiments' traces (:attr:`StrategyKind.reads_traces`).
    """
    _STRATEGIES.register(name, StrategyKind(name, options, build, summary, reads_traces))


def strategies() -> list[str]:
    """Every known strategy name."""
    return _STRATEGIES.names()


def lookup(name: str) -> StrategyKind:
    """The registered strategy ``name`` (built-ins are imported on demand).

    Raises
    ------
    InputError
        For an unknown name (the message lists the known ones; about ``strategy``).
    """
    try:
        return _STRATEGIES.get(name)
    except KeyError as exc:
        raise InputError(str(exc.args[0]), about=("strategy",)) from None


def _flatten(section: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, tuple[str, ...]]]:
    """The strategy's keys of a study section, and where in the section each one stands.

    Keys of the section itself (``[doe1] max_stages``) and of its ``options`` table
    (``[doe1.options] vertex``) are one set of options; ``[doe2] stages`` is ``max_stages``.
    A key left unset (``None``) is absent.
    """
    flat: dict[str, Any] = {}
    origin: dict[str, tuple[str, ...]] = {}
    table = section.get("options") or {}
    if not isinstance(table, Mapping):
        raise InputError("options must be a table of the strategy's settings", about=("options",))
    for key, value in section.items():  # the section's own keys first, as the file has them
        if key in STUDY_KEYS or value is None:
            continue
        name = "max_stages" if key == "stages" else str(key)
        flat[name], origin[name] = value, (str(key),)
    for key, value in table.items():
        if str(key) in flat:
            raise InputError(f"{key} is given twice (in the section and in its options table)",
                             about=("options", str(key)))
        flat[str(key)], origin[str(key)] = value, ("options", str(key))
    return flat, origin


def strategy_options(name: str, section: Mapping[str, Any],
                     defaults: Mapping[str, Any] | None = None) -> BaseModel | None:
    """Validate a study section's strategy keys with the strategy ``name``'s options model.

    Parameters
    ----------
    name
        The strategy.
    section
        The study's section (``[doe1]`` / ``[doe2]`` as a mapping, its ``options`` table
        included); the study's own keys (:data:`STUDY_KEYS`) are left out.
    defaults
        Values taken for keys the section does not set.

    Returns
    -------
    pydantic.BaseModel or None
        The validated options; ``None`` for a strategy registered without a model (it checks
        its own keys when it is built).

    Raises
    ------
    InputError
        An unknown strategy, an unknown key, a bad value: one line naming the key, with
        ``about`` the key's path in the section (placed in the file by the caller).
    """
    kind = lookup(name)
    model = kind.options
    if model is None:
        return None
    flat, origin = _flatten(section)
    data = {**(defaults or {}), **flat}
    try:
        options = model.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = tuple(str(p) for p in err["loc"])
        path = (*origin.get(loc[0], (loc[0],)), *loc[1:]) if loc else ()
        if err["type"] == "extra_forbidden" and len(loc) == 1:
            known = ", ".join(model.model_fields) or "none"
            message = f"strategy {name}: unknown option {loc[0]} (its options: {known})"
        elif err["type"] == "extra_forbidden":
            message = f"strategy {name}: unknown option {'.'.join(loc)}"
        else:
            # As the file's other tables say it (the key is the refusal's ``about``).
            message = err["msg"].removeprefix("Value error, ")
            if "input" in err and not isinstance(err["input"], dict | list):
                message += f" (got {err['input']!r})"
        raise InputError(message, about=path) from None
    # The door's strictness (no true for 1, no "7" for 7), as for every table of the file.
    bad = lax_coercion(flat, options.model_dump(), ())
    if bad is not None:
        key = str(bad[0][0])
        raise InputError(bad[1],
                         about=(*origin.get(key, (key,)), *map(str, bad[0][1:])))
    return options


#: The name a strategy object given in Python runs under (:func:`strategy_object`).
OBJECT_PREFIX = "object:"


@contextmanager
def strategy_object(strategy: Strategy) -> Iterator[str]:
    """Register a strategy *object* for the duration of a ``with`` block; yield its name.

    What ``tt.tune(..., strategy=obj)`` runs (docs/api.md), as ``backend=obj`` runs a backend
    object: the object is the strategy of every study that names ``object:NAME`` (``NAME``
    its :attr:`Strategy.name`), with no options of its own (it carries them). A strategy is a
    pure function of the history, so one object serves several studies.

    Raises
    ------
    InputError
        When ``strategy`` is not a :class:`~taguchi_tune.tuning.base.Strategy`.
    """
    if not isinstance(strategy, Strategy):
        raise InputError(f"strategy must be a Strategy object (taguchi_tune.tuning.Strategy), "
                         f"got {type(strategy).__name__}")
    name = f"{OBJECT_PREFIX}{strategy.name}"
    entries = _STRATEGIES._entries  # this module's own table
    previous = entries.get(name)
    register(name, lambda options, context: strategy, NoOptions, "a strategy object")
    try:
        yield name
    finally:
        if previous is None:
            entries.pop(name, None)
        else:
            entries[name] = previous


def build_strategy(name: str, context: StudyContext) -> Strategy:
    """The strategy ``name`` for one study, its options validated from ``context.options``.

    Raises
    ------
    InputError
        For an unknown name or a refused option (:func:`strategy_options`).
    """
    kind = lookup(name)
    if kind.options is None:
        return kind.build(context)
    return kind.build(strategy_options(name, context.options, context.defaults), context)
