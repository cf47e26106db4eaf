"""Tuning strategies by name: ``[doe1] strategy = "..."`` -> a :class:`Strategy` for a study.

Adding a strategy is one module with a ``build(context) -> Strategy`` function and one entry in
the built-in table of :data:`_STRATEGIES` (or an entry point in the group
``taguchi_tune.strategies``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from taguchi_tune._registry import Registry
from taguchi_tune.tuning.base import Strategy
from taguchi_tune.tuning.windows import Window

__all__ = ["StudyContext", "register", "build_strategy", "strategies"]


@dataclass(frozen=True)
class StudyContext:
    """What a strategy is built from: the study's first windows and the campaign's options.

    Parameters
    ----------
    windows
        The first window of every slot ``(axis, factor)``, in the campaign's factor order
        (strategies that search a box use the windows' span inside the factors' bounds).
    options
        The campaign file's section of this study (``[doe1]`` or ``[doe2]``), as a mapping.
    label
        Prefix of stage names, e.g. ``"DOE-I M5"``.
    design
        ``"per-axis"`` or ``"joint"`` (how a multi-axis study lays out its factors).
    seed
        For strategies that draw random numbers (derived from the campaign seed and study).
    """

    windows: Mapping[tuple[str, str], Window]
    options: Mapping[str, Any] = field(default_factory=dict)
    label: str = ""
    design: Literal["per-axis", "joint"] = "per-axis"
    seed: int = 0


_STRATEGIES: Registry[Callable[[StudyContext], Strategy]] = Registry(
    "strategy", "taguchi_tune.strategies",
    {"taguchi": "taguchi_tune.tuning.taguchi", "twin": "taguchi_tune.tuning.twin",
     **{name: "taguchi_tune.tuning.peers" for name in ("random", "nelder-mead", "optuna", "gp")}})


def register(name: str, build: Callable[[StudyContext], Strategy]) -> None:
    """Register ``build(context) -> Strategy`` under ``name``."""
    _STRATEGIES.register(name, build)


def strategies() -> list[str]:
    """Every known strategy name."""
    return _STRATEGIES.names()


def build_strategy(name: str, context: StudyContext) -> Strategy:
    """The strategy ``name`` for one study.

    Raises
    ------
    KeyError
        For an unknown name (the message lists the known ones).
    """
    return _STRATEGIES.get(name)(context)
