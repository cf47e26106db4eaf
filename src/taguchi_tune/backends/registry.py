"""Backend kinds by name: ``[backend] kind = "..."`` -> options model and factory.

Adding a backend is one module that calls :func:`register` and one entry in the built-in table
of :data:`_KINDS` (or, for a backend in another package, an entry point in the group
``taguchi_tune.backends``). The campaign file's ``[backend]`` table is validated by the kind's own
pydantic model, so each backend names and checks its own keys (docs/backends.md).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from taguchi_tune._registry import Registry
from taguchi_tune.backends.base import ExperimentBackend
from taguchi_tune.control.factors import Factor

__all__ = ["BackendContext", "BackendKind", "register", "lookup", "kinds", "build_backend"]


@dataclass(frozen=True)
class BackendContext:
    """What a backend needs to know about the campaign it serves.

    Parameters
    ----------
    base_dir
        The campaign file's folder: relative paths in ``[backend]`` are resolved against it.
    state_dir
        A folder owned by this campaign, the same across ``resume`` (locks, recovery state).
    seed
        The campaign seed (simulated plants derive their noise from it).
    factors
        The campaign's factors, in the campaign file's order.
    axes
        The campaign's axes and their options (``{"M5": {"motor": "CSMG-04"}, ...}``).
    campaign
        The campaign's name (a run sheet's default file name derives from it).
    """

    base_dir: Path
    state_dir: Path
    seed: int = 0
    factors: Sequence[Factor] = ()
    axes: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    campaign: str = "campaign"


@dataclass(frozen=True)
class BackendKind:
    """One registered backend kind (:func:`register`'s arguments).

    Attributes
    ----------
    kind
        The name used in ``[backend] kind``.
    options
        Pydantic model of the ``[backend]`` table.
    build
        ``build(options, context) -> ExperimentBackend``.
    summary
        One line for ``--help`` and docs.
    initial
        Reads an axis's starting gains from the rig, or ``None``.
    noise
        The default noise levels per request mode, for a campaign file that gives none.
    """

    kind: str
    options: type[BaseModel]
    build: Callable[[Any, BackendContext], ExperimentBackend]
    summary: str = ""
    #: ``initial(options, base_dir, axis, factors) -> {factor: value}``: the starting gains an
    #: axis has on the rig (``[axes.X] initial = "ini"``, docs/campaigns.md); ``None`` where
    #: the backend cannot read them.
    initial: Callable[[Any, Path, str, Sequence[str]], dict[str, float]] | None = None
    #: ``{mode: {noise name: levels}}``: the noise levels a design of that request mode
    #: (``"axis"``, ``"machine"``) runs at when the campaign file gives none (docs/campaigns.md,
    #: "Noise"); empty where the backend has no defaults, and the file must name them.
    noise: Mapping[str, Mapping[str, Sequence[float]]] = field(default_factory=dict)


#: Built-in kinds, imported on first use (the simulator pulls in the compiled plant).
_KINDS: Registry[BackendKind] = Registry("backend kind", "taguchi_tune.backends", {
    "simulator": "taguchi_tune.backends.simulator",
    "external": "taguchi_tune.backends.external",
    "manual": "taguchi_tune.backends.manual",
    "analytic": "taguchi_tune.backends.analytic",
    "linuxcnc": "taguchi_tune.backends.linuxcnc",
})


def register(kind: str, options: type[BaseModel],
             build: Callable[[Any, BackendContext], ExperimentBackend], summary: str = "",
             initial: Callable[[Any, Path, str, Sequence[str]], dict[str, float]] | None = None,
             noise: Mapping[str, Mapping[str, Sequence[float]]] | None = None) -> None:
    """Register a backend kind.

    Parameters
    ----------
    kind
        The name used in ``[backend] kind``.
    options
        Pydantic model of the ``[backend]`` table (``kind`` included, unknown keys forbidden).
    build
        ``build(options, context) -> ExperimentBackend``.
    summary
        One line for ``--help`` and docs.
    initial
        Reads an axis's starting gains from the rig (``initial = "ini"``); optional.
    noise
        ``{mode: {name: levels}}``: default noise levels per request mode; optional.
    """
    _KINDS.register(kind, BackendKind(kind, options, build, summary, initial, dict(noise or {})))


def kinds() -> list[str]:
    """Every known backend kind."""
    return _KINDS.names()


def lookup(kind: str) -> BackendKind:
    """The registered kind ``kind`` (built-ins are imported on demand).

    Raises
    ------
    KeyError
        For an unknown kind (the message lists the known ones).
    """
    return _KINDS.get(kind)


def build_backend(options: BaseModel, context: BackendContext) -> ExperimentBackend:
    """Make the backend that ``options`` (a validated ``[backend]`` table) describes.

    Parameters
    ----------
    options
        The kind's options model, validated (its ``kind`` picks the factory).
    context
        What the backend needs to know about the campaign it serves.
    """
    kind = options.model_dump().get("kind")
    return lookup(str(kind)).build(options, context)
