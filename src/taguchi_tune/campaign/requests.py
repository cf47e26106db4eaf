"""A batch's experiment requests: the one key scheme and the one bounds and grid check.

The study loop (:class:`~taguchi_tune.campaign.loop.StudyLoop`) sends what
:func:`batch_requests` builds, and the check before a campaign runs
(:func:`taguchi_tune.campaign.procedure.planned_requests`) hands the backend the same requests
for every study's baseline (:func:`baseline_batch`), so that what a backend accepted is what it
is later asked to run (docs/design.md §4.2). The module imports neither the loop nor the
procedure: both import it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from taguchi_tune.backends.base import IDENTIFICATION, ExperimentRequest
from taguchi_tune.control.identification import ChirpMove, StepMove, move_label
from taguchi_tune.errors import RuntimeFailure
from taguchi_tune.tuning.base import Batch, Candidate, Gains, StudySpec

__all__ = ["experiment_key", "batch_requests", "baseline_batch", "identification_batch",
           "identification_requests"]


def experiment_key(batch: Batch, candidate: Candidate, level: int, prefix: str = "") -> str:
    """The key of ``candidate`` at noise level ``level`` (1-based): the one key scheme.

    ``{prefix}{batch.key}/{label}/n{level}``, or ``{prefix}{batch.key}/n{level}`` for an
    unlabelled candidate (a baseline, a single confirmation); docs/store.md, "Keys".
    """
    head = f"{prefix}{batch.key}"
    return f"{head}/{candidate.label}/n{level}" if candidate.label else f"{head}/n{level}"


def baseline_batch(name: str, key: str, gains: Gains) -> Batch:
    """The batch that measures a study's starting ``gains`` (one unlabelled candidate)."""
    return Batch("baseline", name, key, (Candidate(gains, ""),), {"gains": gains})


def batch_requests(spec: StudySpec, batch: Batch, safety: Mapping[str, float],
                   key_prefix: str = "") -> list[ExperimentRequest]:
    """A batch's experiments: every candidate at every noise level, with the safety limits.

    Parameters
    ----------
    spec
        The study: its factors (bounds and grid), axes, noise and mode.
    batch
        What the strategy proposed.
    safety
        The campaign's safety limits, sent with every request (``[safety]``).
    key_prefix
        Put before every key (a comparison study's repetition, ``"rep3/"``).

    Returns
    -------
    list of ExperimentRequest
        Candidate by candidate, noise level by noise level, keyed by :func:`experiment_key`.

    Raises
    ------
    RuntimeFailure
        When a candidate lies outside its factors' bounds or grid (nothing is run).
    """
    factors = {f.name: f for f in spec.factors}
    out = []
    for c in batch.candidates:
        for axis, gains in c.gains.items():
            for name, value in gains.items():
                f = factors.get(name)
                if f is not None and not (f.contains(value) and f.round(value) == value):
                    # A strategy bug must never reach a machine.
                    raise RuntimeFailure(f"{batch.name}: {axis}.{name} = {value!r} is "
                                         f"outside its bounds or grid; nothing was run")
        for j, level in enumerate(spec.noise_levels):
            out.append(ExperimentRequest(
                key=experiment_key(batch, c, j + 1, key_prefix),
                axes=spec.axes, gains=c.gains, noise={spec.noise_name: float(level)},
                mode=spec.mode, safety=dict(safety)))
    return out


def identification_batch(name: str, key: str, gains: Gains,
                         moves: Sequence[StepMove | ChirpMove]) -> Batch:
    """The batch of a study's identification moves, at its starting ``gains`` (one candidate
    per move, labelled ``m1``, ``m2``, ...; docs/twin.md §6)."""
    cands = tuple(Candidate(gains, f"m{i + 1}") for i in range(len(moves)))
    return Batch("identification", name, key, cands,
                 {"gains": gains, "moves": [m.model_dump(mode="json") for m in moves],
                  "labels": [move_label(m) for m in moves]},
                 note="identification: " + "; ".join(move_label(m) for m in moves))


def identification_requests(spec: StudySpec, batch: Batch, safety: Mapping[str, float],
                            key_prefix: str = "") -> list[ExperimentRequest]:
    """One experiment per identification move of ``batch``.

    Keyed ``{prefix}{batch.key}/{label}``; the move's table goes in ``extra`` under
    :data:`IDENTIFICATION`, and the noise is the study's first level (what a backend needs a
    speed for besides the move, e.g. LinuxCNC's return to the start after a trip).
    """
    moves = batch.plan["moves"]
    noise = {spec.noise_name: float(spec.noise_levels[0])}
    return [ExperimentRequest(key=f"{key_prefix}{batch.key}/{c.label}", axes=spec.axes,
                              gains=c.gains, noise=noise, mode=spec.mode,
                              extra={IDENTIFICATION: dict(move)}, safety=dict(safety))
            for c, move in zip(batch.candidates, moves, strict=True)]
