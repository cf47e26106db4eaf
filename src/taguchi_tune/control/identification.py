"""Identification moves: a smooth step out and back, or a tapered chirp (docs/twin.md §6).

A campaign may declare moves that excite the axis more richly than its strokes, run once at the
study's starting gains right after the baseline (which has just shown that those gains hold the
axis), so that the twin is fitted on them too. Each move is a relative position command that
starts and ends at rest where the axis stood, with bounded amplitude, speed and acceleration:

- ``step``: rest for ``lead_s``, a raised-cosine rise of ``amplitude`` over ``rise_s``, hold
  for ``hold_s``, the same fall back, hold again. A true step (one servo period) would put the
  whole amplitude on the following error at once and, through a velocity feed-forward, an
  output spike of ``FF1 · amplitude / period`` on the drive; the cosine rise bounds the speed
  at ``π · amplitude / (2 · rise_s)``.
- ``chirp``: ``amplitude · w(t) · sin(2π (f0 t + (f1 − f0) t² / (2 T)))`` over ``duration_s``
  ``T``, the linear sweep of frequency from ``f0_hz`` to ``f1_hz`` used to excite a servo
  loop's dynamics over a band (e.g. Ljung, *System Identification*, 2nd ed., §13.3), with a
  Tukey window ``w`` (raised-cosine tapers over ``taper`` of ``T`` at both ends) so that it
  starts and ends at rest, then ``lead_s`` at rest.

The moves are campaign-file tables (``[doe1.identification] moves = [...]``); what a move may
not do on a given machine (its speed above the axis's limit, its travel outside the soft limits)
is the backend's check, before anything runs (docs/backends.md).
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import ConfigDict, Field, TypeAdapter, ValidationError, model_validator

from taguchi_tune.errors import InputError
from taguchi_tune.io.tomlfile import StrictModel

__all__ = ["StepMove", "ChirpMove", "IdentificationMove", "move_command", "move_label",
           "move_peak_following_error", "move_peaks", "parse_move"]


class _Move(StrictModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class StepMove(_Move):
    """A step of ``amplitude`` (position units, either sign) out and back.

    Attributes
    ----------
    amplitude
        The step's height in the backend's position units (counts on the simulator).
    rise_s
        Raised-cosine rise (and fall) time.
    hold_s
        Time held at the top and, after the fall, at the start.
    lead_s
        Rest before the rise.
    """

    kind: Literal["step"]
    amplitude: float
    rise_s: float = Field(default=0.02, gt=0.0, le=5.0)
    hold_s: float = Field(default=0.5, gt=0.0, le=30.0)
    lead_s: float = Field(default=0.1, ge=0.0, le=10.0)

    @model_validator(mode="after")
    def _moves(self) -> StepMove:
        if self.amplitude == 0.0:
            raise ValueError("amplitude must not be 0 (the step would not move)")
        return self


class ChirpMove(_Move):
    """A linear chirp from ``f0_hz`` to ``f1_hz`` of ``amplitude`` (position units).

    Attributes
    ----------
    amplitude
        Peak position (either side of the start), position units.
    f0_hz, f1_hz
        Start and end frequency of the sweep (``f1_hz`` may be below ``f0_hz``).
    duration_s
        Length of the sweep.
    taper
        Fraction of the sweep tapered at each end (Tukey window), 0 < taper ≤ 0.5.
    lead_s
        Rest after the sweep (the last periods of the log, the axis settling).
    """

    kind: Literal["chirp"]
    amplitude: float = Field(gt=0.0)
    f0_hz: float = Field(gt=0.0)
    f1_hz: float = Field(gt=0.0)
    duration_s: float = Field(default=2.0, gt=0.0, le=60.0)
    taper: float = Field(default=0.1, gt=0.0, le=0.5)
    lead_s: float = Field(default=0.2, ge=0.0, le=10.0)


IdentificationMove = Annotated[StepMove | ChirpMove, Field(discriminator="kind")]


def move_label(move: StepMove | ChirpMove) -> str:
    """One line for people: ``step 200`` or ``chirp 50, 1–40 Hz over 3 s``."""
    if isinstance(move, StepMove):
        return f"step {move.amplitude:g} (rise {move.rise_s:g} s, hold {move.hold_s:g} s)"
    return (f"chirp {move.amplitude:g}, {move.f0_hz:g}–{move.f1_hz:g} Hz over "
            f"{move.duration_s:g} s")


def move_peak_following_error(move: StepMove | ChirpMove) -> float:
    """The following error a move can reach on an axis that holds it: the bound the
    campaign's ``following_error_limit`` must exceed (checked before anything runs).

    A step's error is at most its amplitude (the feedback lags the command, it does not move
    away from it); a chirp's, at frequencies past the loop's bandwidth, its peak-to-peak, twice
    its amplitude (the feedback in antiphase).
    """
    a = abs(move.amplitude)
    return a if isinstance(move, StepMove) else 2.0 * a


def move_command(move: StepMove | ChirpMove, ts_s: float) -> NDArray[np.float64]:
    """The move's command, one relative position per servo period of ``ts_s`` seconds.

    Starts at 0 (where the axis stands) and ends at 0, at rest at both ends.
    """
    if not ts_s > 0.0:
        raise ValueError(f"ts_s must be positive, got {ts_s!r}")
    if isinstance(move, StepMove):
        lead = np.zeros(round(move.lead_s / ts_s) + 1)
        k = max(2, round(move.rise_s / ts_s))
        rise = move.amplitude * 0.5 * (1.0 - np.cos(math.pi * np.arange(1, k + 1) / k))
        hold = max(1, round(move.hold_s / ts_s))
        return np.concatenate([lead, rise, np.full(hold, move.amplitude), rise[::-1][1:],
                               np.zeros(hold + 1)])
    n = max(4, round(move.duration_s / ts_s))
    t = np.arange(n + 1) * ts_s
    T = n * ts_s
    phase = 2.0 * math.pi * (move.f0_hz * t + (move.f1_hz - move.f0_hz) * t * t / (2.0 * T))
    # Tukey window: raised-cosine tapers over ``taper`` of the sweep at each end.
    edge = move.taper * T
    w = np.ones_like(t)
    lo, hi = t < edge, t > T - edge
    w[lo] = 0.5 * (1.0 - np.cos(math.pi * t[lo] / edge))
    w[hi] = 0.5 * (1.0 - np.cos(math.pi * (T - t[hi]) / edge))
    sweep = move.amplitude * w * np.sin(phase)
    sweep[0] = sweep[-1] = 0.0
    return np.concatenate([sweep, np.zeros(round(move.lead_s / ts_s) + 1)])


_ADAPTER: TypeAdapter[StepMove | ChirpMove] = TypeAdapter(IdentificationMove)


def parse_move(table: Any, where: str) -> StepMove | ChirpMove:
    """The move of an identification request's table (``extra["identification"]``).

    Raises
    ------
    InputError
        ``where``: what is wrong with the table (about ``doe1.identification.moves``).
    """
    try:
        return _ADAPTER.validate_python(table)
    except ValidationError as exc:
        err = exc.errors()[0]
        key = ".".join(map(str, err["loc"]))
        raise InputError(f"{where}: identification move {key + ': ' if key else ''}"
                         f"{err['msg']}", about=("doe1", "identification", "moves")) from None


def move_peaks(command: NDArray[np.float64], ts_s: float) -> tuple[float, float, float, float]:
    """Lowest and highest position, peak speed and peak acceleration of a sampled command
    (position units, units/s, units/s²), as a backend checks them against its limits."""
    v = np.diff(command) / ts_s
    a = np.diff(v) / ts_s
    return (float(command.min()), float(command.max()), float(np.max(np.abs(v))),
            float(np.max(np.abs(a))) if a.size else 0.0)
