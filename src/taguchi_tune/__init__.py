"""taguchi-tune: robust gain tuning of multi-axis servo systems with the Taguchi method.

The method is that of Lee & Kim, "Controller gain tuning of a simultaneous multi-axis PID control
system using the Taguchi method", Control Engineering Practice 8 (2000) 949-958.

The front door (docs/api.md)::

    import taguchi_tune as tt
    result = tt.tune("campaign.toml", store="x.sqlite")   # or a dict, or a CampaignConfig
    result.final_gains, result.to_pandas(), result.plot(), result.report("x.html")
    result = tt.resume("x.sqlite")
    twin = tt.fit_twin("x.sqlite")                         # docs/twin.md
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

if TYPE_CHECKING:
    from taguchi_tune.backends.base import ExperimentBackend
    from taguchi_tune.campaign.config import CampaignConfig
    from taguchi_tune.campaign.progress import Progress
    from taguchi_tune.campaign.results import CampaignResult
    from taguchi_tune.tuning.base import Strategy
    from taguchi_tune.twin import Twin

__all__ = ["__version__", "tune", "resume", "load_campaign", "fit_twin", "CampaignResult"]


def load_campaign(campaign: str | os.PathLike[str] | Mapping[str, Any]) -> CampaignConfig:
    """Validate a campaign file (or a mapping of the same content) into a :class:`CampaignConfig`.

    Raises
    ------
    InputError
        Naming the key (and line) of the first problem.
    """
    from taguchi_tune.campaign.config import campaign_from_dict
    from taguchi_tune.campaign.config import load_campaign as _load

    if isinstance(campaign, Mapping):
        return campaign_from_dict(campaign)
    return _load(os.fspath(campaign))[0]


def tune(campaign: str | os.PathLike[str] | Mapping[str, Any] | CampaignConfig, *,
         store: str | os.PathLike[str] | None = None, backend: ExperimentBackend | None = None,
         strategy: Strategy | None = None, progress: Progress | None = None) -> CampaignResult:
    """Run a campaign to its end in a new store and return its result.

    Parameters
    ----------
    campaign
        A campaign file, a mapping of the same content, or a :class:`CampaignConfig`.
    store
        The new store (default for a file: beside it with ``.sqlite``; required otherwise).
    backend
        An experiment backend object to use instead of the one the campaign names.
    strategy
        A tuning strategy object (a :class:`taguchi_tune.tuning.Strategy`) to run Design of
        Experiment I instead of the one the campaign names; the store names it
        ``object:NAME``, and :func:`resume` takes the same object (docs/api.md).
    progress
        Progress reporter (default: silent).

    Raises
    ------
    InputError
        A bad campaign, one the backend cannot run, an existing store, or a ``strategy``
        that is not a Strategy.
    CampaignFailed
        When a measurement gave no result (the store records why).
    """
    from taguchi_tune.campaign.results import CampaignResult
    from taguchi_tune.campaign.session import default_store_path, start_campaign

    if isinstance(campaign, os.PathLike):
        campaign = os.fspath(campaign)
    path = None if store is None else os.fspath(store)
    if path is None and isinstance(campaign, str):
        path = str(default_store_path(campaign))
    start_campaign(campaign, path, progress, backend, strategy)
    assert path is not None
    return CampaignResult.from_store(path)


def resume(store: str | os.PathLike[str], *, backend: ExperimentBackend | None = None,
           strategy: Strategy | None = None, retry_failed: bool = False,
           progress: Progress | None = None) -> CampaignResult:
    """Continue a campaign from its store (a complete one is just read) and return its result.

    Parameters
    ----------
    store
        The campaign's store.
    backend
        An experiment backend object to use instead of the one the campaign names.
    strategy
        The strategy object the campaign was started with (:func:`tune`'s ``strategy``).
    retry_failed
        Run failed experiments again first (after the rig was fixed).
    progress
        Progress reporter (default: silent).
    """
    from taguchi_tune.campaign.results import CampaignResult
    from taguchi_tune.campaign.session import resume_campaign

    resume_campaign(os.fspath(store), progress, backend, retry_failed=retry_failed,
                    strategy=strategy)
    return CampaignResult.from_store(store)


def fit_twin(store: str | os.PathLike[str], axis: str | None = None, runs: str = "axis",
             **options: Any) -> Twin:
    """Fit a calibrated twin of one axis to a campaign store's logged traces (docs/twin.md).

    Parameters
    ----------
    store
        A campaign store with servo-period traces (LinuxCNC; the simulator with ``[backend]
        servo_traces = true``).
    axis
        The axis (default: the store's only one).
    runs
        ``"axis"``: its single-axis experiments (Design of Experiment I); ``"machine"``: its
        moves in the machine runs (Design of Experiment II, docs/twin.md §7).
    options
        Fit options (:func:`taguchi_tune.twin.fit.fit_traces`).

    Returns
    -------
    Twin
        Its fitted parameters with units (``twin.parameters()``), its quality on held-out
        moves (``twin.ok``, ``twin.quality``) and ``twin.simulate(gains, noise)``.

    Raises
    ------
    InputError
        No such store or axis, no traces, traces with NaN or gaps.
    """
    from taguchi_tune.twin.fit import fit_twin as _fit

    return _fit(os.fspath(store), axis, runs, **options)


def __getattr__(name: str) -> Any:
    # ``tt.CampaignResult`` without importing the store at ``import taguchi_tune``.
    if name == "CampaignResult":
        from taguchi_tune.campaign.results import CampaignResult

        return CampaignResult
    raise AttributeError(name)
