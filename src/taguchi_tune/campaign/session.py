"""Start, resume and inspect a campaign stored in SQLite (``run`` / ``resume`` / ``status``).

The store keeps the validated configuration in the campaign file's order (and the file's text,
for people), so ``resume`` needs only the store — also for a store made from Python. Before the
store is even created, the backend checks the planned experiments
(:meth:`~taguchi_tune.backends.base.ExperimentBackend.check`): a campaign it cannot run is one
clear line and nothing is written.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from taguchi_tune.backends.base import ExperimentBackend, check_identification
from taguchi_tune.backends.registry import BackendContext, build_backend
from taguchi_tune.campaign._records import CampaignRecord, StageRecord
from taguchi_tune.campaign.config import (
    CampaignConfig,
    Doe1Config,
    campaign_from_dict,
    check_campaign,
    load_campaign,
    lookup_backend_options,
    placed,
    resolve_traces,
    where_in,
)
from taguchi_tune.campaign.engine import CampaignEngine
from taguchi_tune.campaign.procedure import planned_requests
from taguchi_tune.campaign.progress import Progress
from taguchi_tune.campaign.settling import settling
from taguchi_tune.campaign.store import CampaignStore
from taguchi_tune.campaign.trips import describe_trips, stage_trips
from taguchi_tune.errors import InputError
from taguchi_tune.io.tomlfile import TomlDocument
from taguchi_tune.tuning.base import OtherDecision, Strategy, read_decision
from taguchi_tune.tuning.registry import STUDY_KEYS, strategy_object

__all__ = ["start_campaign", "resume_campaign", "campaign_status", "default_store_path",
           "make_backend", "prepare"]


def default_store_path(campaign_file: str | Path) -> Path:
    """``campaign.toml`` -> ``campaign.sqlite`` beside it."""
    return Path(campaign_file).with_suffix(".sqlite")


def _state_dir(store_path: str | Path) -> Path:
    path = Path(store_path).resolve()
    return path.parent / f".{path.name}.state"


def make_backend(config: CampaignConfig, store_path: str | Path) -> ExperimentBackend:
    """The backend the campaign names, built through the backend registry.

    Relative paths in ``[backend]`` are resolved against the campaign file's folder
    (``config.base_dir``, recorded absolute in the store), else the store's folder.
    """
    options = lookup_backend_options(config)
    base = Path(config.base_dir) if config.base_dir else Path(store_path).resolve().parent
    context = BackendContext(base_dir=base, state_dir=_state_dir(store_path), seed=config.seed,
                             factors=config.factor_list, axes=config.axis_options(),
                             campaign=config.name)
    return build_backend(options, context)


def prepare(config: CampaignConfig, store_path: str | Path,
            backend: ExperimentBackend | None = None,
            doc: TomlDocument | None = None) -> ExperimentBackend:
    """The campaign's backend (or ``backend``), having checked every planned experiment.

    Everything that can be checked from the campaign and the backend's description is
    checked here, before a store exists: the backend's own check of the first experiment of
    every study (:meth:`~taguchi_tune.backends.base.ExperimentBackend.check`), the studies'
    designs, and the quality characteristic against the metrics the backend reports.

    Parameters
    ----------
    doc
        The campaign file, so that a refusal names its line and key.

    Raises
    ------
    InputError
        When the backend cannot run the campaign (unknown axis, factor, noise, mode, limit,
        response), naming the file, the line and the key.
    """
    try:
        # The studies' designs first: a refused array or strategy starts no backend.
        requests = planned_requests(config)
        backend = backend or make_backend(config, store_path)
    except InputError as exc:
        raise placed(exc, config, doc) from None
    try:
        check_identification(backend, requests)
        backend.check(requests)
        _check_response(config, backend, {r.mode for r in requests}, doc)
        _check_rest(config, backend, {r.mode for r in requests}, doc)
    except InputError as exc:
        backend.close()
        raise placed(exc, config, doc) from None
    except BaseException:
        backend.close()
        raise
    return backend


def _check_response(config: CampaignConfig, backend: ExperimentBackend, modes: set[str],
                    doc: TomlDocument | None) -> None:
    # A response no run reports would be found only after the baseline ran, as a campaign
    # that measured nothing; the backend says what it reports, so it is refused now.
    response = config.quality.response
    if response == "y":
        return
    for mode in sorted(modes):
        known = backend.responses(mode)
        if known is not None and response not in known:
            offer = ", ".join(("y", *known))
            raise InputError(f"the {backend.name} backend's {mode} runs do not report "
                             f"{response!r} (they report {offer})",
                             where_in(doc, ("quality", "response")))


def _check_rest(config: CampaignConfig, backend: ExperimentBackend, modes: set[str],
                doc: TomlDocument | None) -> None:
    # A rule that trips what does not come to rest is a promise about every run: one the
    # backend cannot check would pass such gains as measured, silently.
    if config.safety.not_at_rest != "trip":
        return
    for mode in sorted(modes):
        why = backend.checks_rest(mode)
        if why is not None:
            raise InputError(f'not_at_rest = "trip" needs {mode} runs that are checked for '
                             f"rest, and these are not: {why} (docs/campaigns.md, \"Coming "
                             "to rest\")", where_in(doc, ("safety", "not_at_rest")))


def _run(store: CampaignStore, config: CampaignConfig, backend: ExperimentBackend,
         progress: Progress | None) -> dict[str, Any]:
    try:
        return CampaignEngine(config, store, backend, progress).run()
    finally:
        backend.close()
        if progress is not None:
            progress.close()


def _running(config: CampaignConfig, name: str) -> CampaignConfig:
    """``config`` with Design of Experiment I run by the strategy registered as ``name``.

    The section's strategy keys were validated for the file's strategy when it was loaded; the
    strategy object carries its own options, so they are left out (and the store names the
    object's strategy, ``object:NAME``).
    """
    section = {k: v for k, v in config.doe1.model_dump().items() if k in STUDY_KEYS}
    doe1 = Doe1Config.model_validate(section | {"strategy": name, "options": {}})
    return config.model_copy(update={"doe1": doe1})


def start_campaign(campaign: str | Path | Mapping[str, Any] | CampaignConfig,
                   store_path: str | Path | None = None, progress: Progress | None = None,
                   backend: ExperimentBackend | None = None,
                   strategy: Strategy | None = None) -> dict[str, Any]:
    """Validate a campaign, check it with its backend, create its store and run it to the end.

    Parameters
    ----------
    campaign
        A campaign file, a mapping of the same content, or a :class:`CampaignConfig`.
    store_path
        The new store (default: the campaign file with ``.sqlite``; required otherwise).
    progress
        Progress reporter.
    backend
        A backend object to use instead of the one the campaign names.
    strategy
        A strategy object to run Design of Experiment I instead of the one the campaign names
        (:func:`~taguchi_tune.tuning.registry.strategy_object`).

    Raises
    ------
    InputError
        A bad campaign, one the backend cannot run, or a store that exists already.
    CampaignFailed
        When a measurement gave no result (the store says so).
    """
    if strategy is not None:
        with strategy_object(strategy) as name:
            return _start(campaign, store_path, progress, backend, name)
    return _start(campaign, store_path, progress, backend, None)


def _start(campaign: str | Path | Mapping[str, Any] | CampaignConfig,
           store_path: str | Path | None, progress: Progress | None,
           backend: ExperimentBackend | None, strategy: str | None) -> dict[str, Any]:
    text = ""
    doc: TomlDocument | None = None
    if isinstance(campaign, CampaignConfig):
        config = campaign
        check_campaign(config)  # the cross-checks a model made in Python has not been through
    elif isinstance(campaign, Mapping):
        config = campaign_from_dict(campaign)
        doc = TomlDocument(path="campaign", data=dict(campaign))
    else:
        config, doc = load_campaign(campaign)
        text = Path(campaign).read_text(encoding="utf-8")
        if config.base_dir is None:
            config = config.model_copy(
                update={"base_dir": str(Path(campaign).resolve().parent)})
    if strategy is not None:
        config = _running(config, strategy)
    if backend is None:
        # A twin study needs the servo-period log: turned on, or the campaign refused here,
        # before a store exists (a backend object given from Python logs what it logs).
        config = resolve_traces(config, doc)
    if store_path is None:
        if isinstance(campaign, CampaignConfig | Mapping):
            raise InputError("a campaign given as data needs a store path")
        store_path = default_store_path(campaign)
    path = Path(store_path)
    if path.exists():
        raise InputError(f"store {path} exists already",
                         hint=f"continue it with `taguchi-tune resume {path}`, or choose "
                              "another --store")
    state = _state_dir(path)
    fresh = not state.exists()
    try:
        backend = prepare(config, path, backend, doc)
        try:
            store = CampaignStore.create(path, config.name, config.to_document(), text)
        except BaseException:
            backend.close()
            raise
    except BaseException:
        # A refused campaign leaves nothing behind, not even the state folder its backend
        # made (the backend is closed by now: what it changed is undone).
        if fresh:
            _remove_state(state)
        raise
    with store:
        return _run(store, config, backend, progress)


def _remove_state(folder: Path) -> None:
    if not folder.is_dir():
        return
    if any(p.name.endswith("journal.json") for p in folder.iterdir()):
        return  # a record of machine changes not undone: the next run recovers from it
    shutil.rmtree(folder, ignore_errors=True)


def stored_config(store: CampaignStore) -> CampaignConfig:
    """The campaign's configuration as stored (in the campaign file's order)."""
    record = store.campaign()
    config = record.config
    if isinstance(config, str):  # pragma: no cover - defensive: written as a JSON object
        config = json.loads(config)
    return campaign_from_dict(config, f"{store.path} (stored campaign)", check_numbers=False)


def resume_campaign(store_path: str | Path, progress: Progress | None = None,
                    backend: ExperimentBackend | None = None,
                    retry_failed: bool = False,
                    strategy: Strategy | None = None) -> dict[str, Any]:
    """Continue a campaign from its store; a complete one just returns its summary.

    Parameters
    ----------
    store_path
        The store.
    progress
        Progress reporter.
    backend
        A backend object to use instead of the one the campaign names.
    retry_failed
        Put failed experiments back to pending first (after the rig was fixed).
    strategy
        The strategy object the campaign was started with (``start_campaign(strategy=...)``).
    """
    if strategy is not None:
        with strategy_object(strategy) as name:
            return _resume(store_path, progress, backend, retry_failed, name)
    return _resume(store_path, progress, backend, retry_failed, None)


def _resume(store_path: str | Path, progress: Progress | None,
            backend: ExperimentBackend | None, retry_failed: bool,
            strategy: str | None) -> dict[str, Any]:
    with CampaignStore.open(store_path) as store:
        record = store.campaign()
        if record.status == "complete" and record.summary is not None:
            return dict(record.summary)
        config = stored_config(store)
        if strategy is not None and config.doe1.strategy != strategy:
            raise InputError(f"the store's Design of Experiment I runs strategy "
                             f"{config.doe1.strategy!r}, not the object given ({strategy!r})")
        if retry_failed:
            store.retry_failed()
        elif record.status == "failed":
            store.set_campaign_status("running")
        runner = prepare(config, store_path, backend,
                         TomlDocument(path=str(store_path), data={}))
        return _run(store, config, runner, progress)


def campaign_status(store_path: str | Path) -> dict[str, Any]:
    """The summary of a store (read-only; works while a writer runs).

    A complete campaign gives its summary document; an unfinished one the stage it stopped in,
    the experiments by status and the best gains found so far; a failed one its reason.
    """
    with CampaignStore.open(store_path, readonly=True) as store:
        record = store.campaign()
        stages = store.stages()
        counts = store.counts()
        records = store.experiments()
    units = _units(record)
    waits = settling(r.metrics for r in records)
    extra = {"settling": waits} if waits else {}
    trips = stage_trips(stages, records)
    problems = [t.to_dict() for s in stages for t in trips[s.id][1]]
    decisions = {s.id: read_decision(s.decision) for s in stages}
    stage_docs = [{"index": s.index, "name": s.name, "role": s.kind, "study": s.study,
                   "parent": s.parent, "status": s.status,
                   "windows": (s.plan or {}).get("windows"),
                   "gain_db": None if (d := decisions[s.id]) is None else d.gain_db,
                   "gains": None if d is None else d.gains,
                   "decision": None if d is None else d.describe(),
                   "decision_as_stored": isinstance(d, OtherDecision),
                   "tripped": describe_trips(trips[s.id][1], trips[s.id][0], units)}
                  for s in stages]
    if record.status == "complete" and record.summary is not None:
        return {**record.summary, "complete": True, "stages": stage_docs,
                "counts": counts, "problems": problems, **extra}
    unfinished = [s for s in stages if s.status != "done"]
    stopped = unfinished[0].name if unfinished else (stages[-1].name if stages else None)
    failed = record.status == "failed"
    if failed and not counts.get("failed"):
        # Tripped experiments are final: retrying runs nothing, the campaign must change.
        advice = ("no experiment failed, so there is nothing to retry (tripped experiments "
                  "are final): change the campaign file as the failure says and run it into "
                  "a new store")
    elif failed:
        advice = ("fix the cause, then resume with retry_failed: the failed experiments "
                  "run again and the campaign continues")
    else:
        advice = (f"resume runs the {counts.get('pending', 0)} pending experiments and "
                  "continues from there")
    return {
        "campaign": record.name,
        "complete": False,
        "status": record.status,
        "failure": record.failure,
        "stopped_in": stopped,
        "next": advice,
        "best_gains_so_far": _best_so_far(stages),
        "stages": stage_docs,
        "counts": counts,
        "problems": problems,
        "machine_runs": len(records),
        "experiments": sum(len(r.request.axes) for r in records),
        "elapsed_s": record.elapsed_s,
        "eta": _eta(record.config, records, False),
        **extra,
    }


def _units(record: CampaignRecord) -> dict[str, str]:
    described = record.backend if isinstance(record.backend, Mapping) else {}
    config = record.config if isinstance(record.config, Mapping) else {}
    return {**dict(described.get("units") or {}), **dict(config.get("units") or {})}


def _best_so_far(stages: list[StageRecord]) -> dict[str, dict[str, float]] | None:
    """Per axis, the gains adopted by the last decided stage of its study, else its start.

    A campaign interrupted before any stage concluded still has its starting gains (the
    baseline's plan); ``None`` only before the first baseline was planned.
    """
    best: dict[str, dict[str, float]] = {}
    for s in stages:
        record = read_decision(s.decision)
        gains = None if record is None else record.gains
        if gains is None and s.kind == "baseline":
            gains = (s.plan or {}).get("gains")
        for axis, values in (gains or {}).items():
            best[str(axis)] = {str(k): float(v) for k, v in values.items()}
    return best or None


def _eta(config: Any, records: Any, complete: bool) -> dict[str, Any]:
    """The ``eta`` document of ``status``: progress against the experiment budget and the time
    left at the measured pace (:mod:`taguchi_tune.campaign.eta`)."""
    from taguchi_tune.campaign.eta import estimate, experiment_budget

    try:
        budget = experiment_budget(campaign_from_dict(config))
    except (InputError, ValueError, TypeError):
        budget = None  # a stored campaign this release cannot plan: progress without budget
    return estimate(budget, records, complete).to_dict()
