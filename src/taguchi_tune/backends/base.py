"""The experiment-backend interface: requests in, outcomes out (docs/design.md section 4).

A backend runs the experiments of the Taguchi method, one row of the inner array at one level of
the noise factor each (Lee & Kim 2000, section 3, Table 3: 9 rows x 3 feedrates = 27
experiments per stage), on whatever does the work: the built-in simulator, an external program,
a person with a run sheet, a real drive. The engine never needs to know which.

The interface follows Optuna's small extension points (``BaseSampler``, ``BaseStorage``): one
abstract method, :meth:`ExperimentBackend.iter_results`, plus :meth:`~ExperimentBackend.describe`
and :meth:`~ExperimentBackend.close`; :meth:`~ExperimentBackend.run_batch` is built on them.
Backends that run one experiment at a time subclass :class:`SingleRunBackend` and write only
:meth:`SingleRunBackend.run_one`; the helper :func:`iter_parallel` runs them through a thread pool.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, Self, get_args

import numpy as np

if TYPE_CHECKING:
    from taguchi_tune.control.identification import ChirpMove, StepMove

__all__ = [
    "ExperimentBackend",
    "ExperimentOutcome",
    "ExperimentRequest",
    "Mode",
    "OutcomeStatus",
    "OUTCOME_STATUSES",
    "NO_MEASUREMENT",
    "SingleRunBackend",
    "IDENTIFICATION",
    "check_identification",
    "request_move",
    "iter_parallel",
]

Mode = Literal["axis", "machine"]
OutcomeStatus = Literal["done", "failed", "tripped"]
_MODES: tuple[str, ...] = get_args(Mode)
#: What an experiment can end as (the one list: the store's experiment statuses add
#: ``pending`` and ``running`` before it, :mod:`taguchi_tune.campaign._schema`).
OUTCOME_STATUSES: tuple[str, ...] = get_args(OutcomeStatus)
#: The outcomes without a measurement (penalised, docs/campaigns.md "Trips").
NO_MEASUREMENT: tuple[str, ...] = tuple(s for s in OUTCOME_STATUSES if s != "done")
_STATUSES = OUTCOME_STATUSES
#: The ``extra`` key of an identification move's request (docs/backends.md): the move's table
#: (:mod:`taguchi_tune.control.identification`), run instead of the campaign's motion.
IDENTIFICATION = "identification"


def _finite(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{what} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"{what} must be finite, got {number!r}")
    return number


@dataclass(frozen=True)
class ExperimentRequest:
    """One experiment to run: a gain set on one or more axes at one noise-factor level.

    Parameters
    ----------
    key
        Unique within the campaign, e.g. ``"doe1/M5/s2/r7/f3"`` (stage 2, inner-array row 7,
        third feedrate level); the store uses it to plan idempotently and resume.
    axes
        The axes that move, e.g. ``("M5",)`` in Design of Experiment I or ``("M1", ..., "M8")``
        in Design of Experiment II (section 5).
    gains
        ``axis -> {factor: value}`` in the campaign's factor order, e.g. the paper's Fig. 5
        gains ``{"KP": ..., "KI": ..., "KL": ..., "KF": ...}`` or LinuxCNC's ``{"Pgain": ...,
        "FF1": ...}`` (names are free; the backend's :meth:`ExperimentBackend.check` refuses
        those it does not know). Every axis in ``axes`` must have gains.
    noise
        The noise-factor levels in physical units, e.g. ``{"feedrate": 4000.0}`` (pulse/50 ms in
        Design of Experiment I, Table 2).
    mode
        ``"axis"`` (axes run alone, the fixed rod disconnected) or ``"machine"`` (all axes
        together on the machine path).
    extra
        Backend-specific options (JSON-serialisable), e.g. a path name or a seed.
    safety
        Safety limits every backend must enforce or refuse at :meth:`ExperimentBackend.check`,
        e.g. ``{"following_error_limit": 2000.0}`` in the backend's position units.

    Raises
    ------
    ValueError
        When a field is malformed (empty key, unknown gain name, non-finite value, ...).
    """

    key: str
    axes: tuple[str, ...]
    gains: Mapping[str, Mapping[str, float]]
    noise: Mapping[str, float] = field(default_factory=dict)
    mode: Mode = "axis"
    extra: Mapping[str, Any] = field(default_factory=dict)
    safety: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.key, str) or not self.key.strip():
            raise ValueError("an experiment key must be a non-empty string")
        axes = tuple(self.axes)
        if not axes or len(set(axes)) != len(axes):
            raise ValueError(f"experiment {self.key}: axes must be non-empty and distinct")
        object.__setattr__(self, "axes", axes)
        if self.mode not in _MODES:
            raise ValueError(f"experiment {self.key}: mode must be one of {_MODES}")
        gains: dict[str, dict[str, float]] = {}
        for axis in axes:
            if axis not in self.gains:
                raise ValueError(f"experiment {self.key}: no gains for axis {axis}")
            given = self.gains[axis]
            for name in given:
                if not isinstance(name, str) or not name:
                    raise ValueError(f"experiment {self.key}: factor names must be non-empty "
                                     f"strings, got {name!r}")
            # The caller's order (the campaign file's factor order) is kept everywhere.
            gains[axis] = {
                name: _finite(value, f"experiment {self.key}: {axis}.{name}")
                for name, value in given.items()
            }
        extra_axes = set(self.gains) - set(axes)
        if extra_axes:
            raise ValueError(f"experiment {self.key}: gains for axes not run: {sorted(extra_axes)}")
        noise = {k: _finite(v, f"experiment {self.key}: noise {k}") for k, v in self.noise.items()}
        safety = {k: _finite(v, f"experiment {self.key}: safety {k}")
                  for k, v in self.safety.items()}
        object.__setattr__(self, "safety", safety)
        object.__setattr__(self, "gains", gains)
        object.__setattr__(self, "noise", noise)
        object.__setattr__(self, "extra", dict(self.extra))

    def to_dict(self) -> dict[str, Any]:
        """The request as the JSON document of the external-program protocol (docs/backends.md)."""
        return {
            "key": self.key,
            "axes": list(self.axes),
            "gains": {axis: dict(g) for axis, g in self.gains.items()},
            "noise": dict(self.noise),
            "mode": self.mode,
            "extra": dict(self.extra),
            "safety": dict(self.safety),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ExperimentRequest:
        """Rebuild a request from :meth:`to_dict` output (e.g. read back from the store)."""
        return cls(
            key=data["key"],
            axes=tuple(data["axes"]),
            gains=data["gains"],
            noise=data.get("noise", {}),
            mode=data.get("mode", "axis"),
            extra=data.get("extra", {}),
            safety=data.get("safety", {}),
        )


@dataclass(frozen=True)
class ExperimentOutcome:
    """The result of one experiment, as a backend reports it.

    Parameters
    ----------
    status
        ``"done"`` (measured), ``"failed"`` (no usable measurement: crash, timeout, bad output) or
        ``"tripped"`` (the drive's following-error limit stopped the run, docs/design.md 3.2; the
        partial data may be kept in ``metrics``/``traces``).
    y
        The quality characteristic, e.g. the paper's index of aggregate position and velocity
        errors (section 3, the equation for y). Required and finite when ``status == "done"``.
        When only ``y_axes`` is given, ``y`` is their mean.
    y_axes
        Per-axis values of the characteristic for multi-axis experiments.
    metrics
        Other numbers worth keeping (max / RMS following error, contour error, ...).
    traces
        Logged signals, name -> 1-D array (optional; stored compressed).
    message
        Why it failed or tripped; free text otherwise.

    Raises
    ------
    ValueError
        For an unknown status, or a done outcome without a finite ``y``.
    """

    status: OutcomeStatus
    y: float | None = None
    y_axes: Mapping[str, float] | None = None
    metrics: Mapping[str, Any] = field(default_factory=dict)
    traces: Mapping[str, np.ndarray] | None = None
    message: str = ""

    def __post_init__(self) -> None:
        if self.status not in _STATUSES:
            raise ValueError(f"outcome status must be one of {_STATUSES}, got {self.status!r}")
        y_axes = None
        if self.y_axes is not None:
            y_axes = {str(a): _finite(v, f"y of axis {a}") for a, v in self.y_axes.items()}
            if not y_axes:
                raise ValueError("y_axes must not be empty")
        y = self.y
        if y is not None:
            y = _finite(y, "y")
        elif y_axes:
            y = math.fsum(y_axes.values()) / len(y_axes)
        if self.status == "done" and y is None:
            raise ValueError("a done outcome needs a finite y (or y_axes)")
        object.__setattr__(self, "y", y)
        object.__setattr__(self, "y_axes", y_axes)
        object.__setattr__(self, "metrics", dict(self.metrics))
        if self.traces is not None:
            traces = {str(k): np.asarray(v) for k, v in self.traces.items()}
            object.__setattr__(self, "traces", traces)

    @classmethod
    def failed(cls, message: str, **metrics: Any) -> ExperimentOutcome:
        """A failed outcome (no measurement).

        Parameters
        ----------
        message
            Why it failed.
        **metrics
            Numbers worth keeping anyway.
        """
        return cls(status="failed", message=message, metrics=metrics)


class ExperimentBackend(ABC):
    """Runs experiment requests and reports their outcomes.

    Contract (checked by ``tests/backends/conformance.py`` for every backend):

    * :meth:`iter_results` yields ``(index, outcome)`` exactly once for every request index, in
      the order the experiments *finish*, so that the caller can commit each result as it
      arrives (one transaction per experiment in the store).
    * A failing experiment never raises: it yields an outcome with ``status="failed"`` and a
      message. Only a condition that stops the whole batch may raise (e.g.
      :class:`~taguchi_tune.backends.manual.MeasurementsNeeded`), after the outcomes that are
      available have been yielded.
    * A done outcome has a finite ``y``.
    """

    #: Short name used in campaign files and reports.
    name: str = "backend"
    #: Whether an experiment gives the same outcome every time it is run with the same request
    #: (a seeded simulation). The store then need not sync each result to disk on its own: a
    #: result lost to a power cut is recomputed identically on resume (docs/store.md). Real
    #: machines and programs leave it ``False``: every result is synced as it arrives.
    deterministic: bool = False
    #: The identification moves it runs in place of the campaign's motion: the ``kind`` of a
    #: request's ``extra["identification"]`` table (``"step"``, ``"chirp"``;
    #: :mod:`taguchi_tune.control.identification`, docs/backends.md). None by default: such a
    #: request is refused before anything runs (:func:`check_identification`).
    identification_kinds: frozenset[str] = frozenset()

    @abstractmethod
    def iter_results(
        self, requests: Sequence[ExperimentRequest]
    ) -> Iterator[tuple[int, ExperimentOutcome]]:
        """Run ``requests``; yield ``(index into requests, outcome)`` as each one finishes."""

    def check(self, requests: Sequence[ExperimentRequest]) -> None:  # noqa: B027 - optional
        """Refuse, before anything runs or is written, requests this backend cannot run.

        Called once before the campaign's store is created, with the first experiments of
        every study (docs/backends.md, "check before run"): a study's later experiments have
        the same factors, axes, noise names, mode and safety limits. Implementations raise
        :class:`~taguchi_tune.errors.InputError` with one line naming the problem: an unknown
        axis, factor or noise name, a mode the backend cannot run, a safety limit it cannot
        enforce; its ``about`` names the campaign key (``("factors", "FF2")``), so that the
        refusal names the file, line and key. The default accepts everything.
        """

    def checks_rest(self, mode: str) -> str | None:
        """``None`` when every finished run of ``mode`` reports whether the axis came to rest
        (``rest_swing``, ``not_at_rest``: docs/campaigns.md, "Coming to rest"), otherwise why
        not, one clause (``[safety] not_at_rest = "trip"`` is refused at the door then). The
        default: no servo-period traces are read."""
        return f"the {self.name} backend reads no servo-period traces"

    def responses(self, mode: str) -> tuple[str, ...] | None:
        """The metrics, besides ``y``, that a measured outcome of ``mode`` runs carries.

        A campaign's ``[quality] response`` is checked against them before anything is
        written. ``None`` (the default): the backend cannot say before it runs (a program's
        own reply), and any name is accepted.
        """
        return None

    def describe(self) -> dict[str, Any]:
        """What this backend is and can do, as a JSON-serialisable document (for reports).

        Keys the report reads: ``name``; ``plant`` (one line: what is being tuned);
        ``units`` (``{"position": "counts", "velocity": ..., <noise name>: ...}``);
        ``details`` (``[[label, value], ...]`` shown as they are); ``traces`` and
        ``trace_period_s``, the traces it logs and their roles
        (:func:`taguchi_tune.backends.traces.describe_traces`, docs/backends.md).
        """
        return {"name": self.name}

    def close(self) -> None:  # noqa: B027 - optional hook, nothing to release by default
        """Release what the backend holds (processes, connections). Idempotent."""

    #: Called as ``on_start(index)`` when an experiment of the running batch really starts
    #: (possibly from a worker thread); set by :meth:`run_batch`.
    _on_start: Callable[[int], None] | None = None

    def notify_start(self, index: int) -> None:
        """Tell the caller that request ``index`` of the running batch starts now.

        Backends call it as each experiment begins (a batch backend for all at once); one that
        never does leaves the start time to be taken when the result arrives.
        """
        if self._on_start is not None:
            self._on_start(index)

    def run_batch(
        self,
        requests: Sequence[ExperimentRequest],
        on_result: Callable[[int, ExperimentOutcome], None] | None = None,
        on_start: Callable[[int], None] | None = None,
    ) -> list[ExperimentOutcome]:
        """Run ``requests`` and return their outcomes in the same order.

        Parameters
        ----------
        requests
            The experiments to run.
        on_result
            Called as ``on_result(index, outcome)`` after each experiment finishes (before the
            next result is collected), e.g. to commit it to the store.
        on_start
            Called as ``on_start(index)`` when an experiment starts (any thread).
        """
        outcomes: list[ExperimentOutcome | None] = [None] * len(requests)
        self._on_start = on_start
        try:
            self._collect(requests, outcomes, on_result)
        finally:
            self._on_start = None
        missing = [i for i, o in enumerate(outcomes) if o is None]
        if missing:
            raise RuntimeError(f"backend {self.name} returned no outcome for requests {missing}")
        return [o for o in outcomes if o is not None]

    def _collect(self, requests: Sequence[ExperimentRequest],
                 outcomes: list[ExperimentOutcome | None],
                 on_result: Callable[[int, ExperimentOutcome], None] | None) -> None:
        for index, outcome in self.iter_results(requests):
            outcomes[index] = outcome
            if on_result is not None:
                on_result(index, outcome)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _guarded(
    run_one: Callable[[ExperimentRequest], ExperimentOutcome], request: ExperimentRequest
) -> ExperimentOutcome:
    # The contract says a failing experiment never raises: a bug or an unexpected error in
    # one experiment becomes its failed outcome, the rest of the batch goes on.
    try:
        outcome = run_one(request)
    except Exception as exc:  # noqa: BLE001 - turned into a recorded failure
        return ExperimentOutcome.failed(f"{type(exc).__name__}: {exc}")
    if not isinstance(outcome, ExperimentOutcome):
        kind = type(outcome).__name__
        return ExperimentOutcome.failed(f"backend returned {kind}, not an ExperimentOutcome")
    return outcome


def iter_parallel(
    run_one: Callable[[ExperimentRequest], ExperimentOutcome],
    requests: Sequence[ExperimentRequest],
    max_workers: int = 1,
    on_start: Callable[[int], None] | None = None,
) -> Iterator[tuple[int, ExperimentOutcome]]:
    """Run ``run_one`` over ``requests`` on a thread pool; yield ``(index, outcome)`` as each ends.

    An exception raised by ``run_one`` becomes a failed outcome naming it. With
    ``max_workers == 1`` the requests run one after the other in order, in the calling thread.
    If the caller stops iterating, experiments not yet started are cancelled. ``on_start(index)``
    is called as each experiment begins (in the thread that runs it).

    Parameters
    ----------
    run_one
        Runs one experiment.
    requests
        The experiments, in order.
    max_workers
        Threads; 1 runs them in the calling thread.
    on_start
        Called with a request's index as it starts.
    """
    if max_workers < 1:
        raise ValueError("max_workers must be at least 1")

    def start(index: int, request: ExperimentRequest) -> ExperimentOutcome:
        if on_start is not None:
            on_start(index)
        return _guarded(run_one, request)

    if max_workers == 1:
        for index, request in enumerate(requests):
            yield index, start(index, request)
        return
    executor = ThreadPoolExecutor(max_workers=max_workers, thread_name_prefix="experiment")
    try:
        futures: dict[Future[ExperimentOutcome], int] = {
            executor.submit(start, index, request): index
            for index, request in enumerate(requests)
        }
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in sorted(done, key=futures.__getitem__):
                yield futures[future], future.result()
    finally:
        executor.shutdown(wait=True, cancel_futures=True)


class SingleRunBackend(ExperimentBackend):
    """A backend that runs one experiment at a time, ``workers`` of them in parallel.

    Subclasses implement :meth:`run_one`; :meth:`iter_results` runs it through
    :func:`iter_parallel`.

    Parameters
    ----------
    workers
        How many experiments may run at the same time (threads).
    """

    def __init__(self, workers: int = 1) -> None:
        if workers < 1:
            raise ValueError("workers must be at least 1")
        self.workers = workers

    @abstractmethod
    def run_one(self, request: ExperimentRequest) -> ExperimentOutcome:
        """Run one experiment and return its outcome (exceptions become failed outcomes)."""

    def iter_results(
        self, requests: Sequence[ExperimentRequest]
    ) -> Iterator[tuple[int, ExperimentOutcome]]:
        """Run the requests on ``workers`` threads; yield results as they finish."""
        return iter_parallel(self.run_one, requests, self.workers, self.notify_start)

    def describe(self) -> dict[str, Any]:
        """Name and number of parallel workers."""
        return {"name": self.name, "workers": self.workers}


def request_move(request: ExperimentRequest) -> StepMove | ChirpMove | None:
    """The identification move ``request`` asks for (its ``extra`` table, checked), or
    ``None`` for the campaign's own motion.

    Raises
    ------
    InputError
        A table that is no move, naming the experiment (about ``doe1.identification.moves``).
    """
    table = request.extra.get(IDENTIFICATION)
    if table is None:
        return None
    from taguchi_tune.control.identification import parse_move

    return parse_move(table, f"experiment {request.key}")


def check_identification(backend: ExperimentBackend,
                         requests: Sequence[ExperimentRequest]) -> None:
    """Refuse an identification move of a kind ``backend`` does not run (before anything
    runs, whatever the backend's own :meth:`~ExperimentBackend.check` does).

    Raises
    ------
    InputError
        Naming the move and the kinds the backend runs; about ``doe1.identification.moves``.
    """
    from taguchi_tune.errors import InputError

    kinds = backend.identification_kinds
    for r in requests:
        move = r.extra.get(IDENTIFICATION)
        if move is None:
            continue
        kind = move.get("kind") if isinstance(move, Mapping) else None
        if kind not in kinds:
            runs = (f"it runs {', '.join(sorted(kinds))} moves" if kinds else
                    "it runs no identification moves, only the campaign's motion")
            raise InputError(f"experiment {r.key}: the {backend.name} backend cannot run a "
                             f"{kind} identification move ({runs})",
                             about=("doe1", "identification", "moves"))
