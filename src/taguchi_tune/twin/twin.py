"""A fitted twin: simulate any gains at the campaign's noise levels (docs/twin.md, the API)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from taguchi_tune.control.metrics import sn_smaller
from taguchi_tune.errors import InputError
from taguchi_tune.twin.laws import Law
from taguchi_tune.twin.model import PARAMS, TwinModel
from taguchi_tune.twin.simulate import Stroke, run_lanes

__all__ = ["FitQuality", "MoveFit", "Twin", "TwinRun", "SweepResult"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class MoveFit:
    """Fit quality on one logged move: NRMSE of the following error (twin against measured,
    RMS of the difference over RMS of the measured), and whether the fit saw the move."""

    key: str
    noise: Mapping[str, float]
    in_fit: bool
    nrmse: float


@dataclass(frozen=True)
class FitQuality:
    """How well the twin fits, and whether to use it.

    Attributes
    ----------
    ok, reason
        Whether the twin fits (median held-out NRMSE within ``max_nrmse`` and the law
        reproduces the logged output); the reason in one line either way.
    moves
        Per logged move (held-out and fitted).
    law_check
        Largest deviation of the law replayed on the logged command and feedback from the
        logged output, relative to the output's range (``None``: no output logged).
    structures
        ``(mode, fit cost)`` of every model structure tried (the lowest cost is the twin's).
    """

    ok: bool
    reason: str
    moves: tuple[MoveFit, ...]
    law_check: float | None
    max_nrmse: float
    cost_s: float
    structures: tuple[tuple[str, float], ...] = ()
    #: The position-periodic disturbance's scan: period, variance explained, cost drop, kept.
    ripple: Mapping[str, float] = field(default_factory=dict)

    @property
    def held_out(self) -> tuple[MoveFit, ...]:
        """The moves the fit did not use."""
        return tuple(m for m in self.moves if not m.in_fit)

    @property
    def nrmse_median(self) -> float:
        """Median NRMSE over the held-out moves."""
        values = [m.nrmse for m in self.held_out]
        return float(np.median(values)) if values else math.nan

    @property
    def nrmse_max(self) -> float:
        """Largest NRMSE over the held-out moves."""
        values = [m.nrmse for m in self.held_out]
        return float(np.max(values)) if values else math.nan

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return {"ok": self.ok, "reason": self.reason, "max_nrmse": self.max_nrmse,
                "nrmse_median_held_out": self.nrmse_median,
                "nrmse_max_held_out": self.nrmse_max, "law_check": self.law_check,
                "fit_s": self.cost_s,
                "structures": [{"mode": m, "cost": c} for m, c in self.structures],
                "ripple": dict(self.ripple),
                "moves": [{"key": m.key, "noise": dict(m.noise), "in_fit": m.in_fit,
                           "nrmse": m.nrmse} for m in self.moves]}


@dataclass(frozen=True)
class TwinRun:
    """The twin's prediction of one experiment (metrics as the campaign computes them)."""

    gains: Mapping[str, float]
    noise: Mapping[str, float]
    y: float
    max_following_error: float
    rms_following_error: float
    tripped: bool
    t_s: Array
    command: Array
    feedback: Array
    output: Array


@dataclass(frozen=True)
class SweepResult:
    """Many gain sets at every noise level: ``[gain set, noise level]`` arrays and the S/N."""

    noise: tuple[Mapping[str, float], ...]
    y: Array
    max_following_error: Array
    rms_following_error: Array
    tripped: NDArray[np.bool_]
    sn: Array


def _noise_key(noise: Mapping[str, float]) -> tuple[tuple[str, float], ...]:
    return tuple(sorted((k, float(v)) for k, v in noise.items()))


@dataclass(frozen=True)
class Twin:
    """The calibrated twin of one axis: the backend's law on a fitted model.

    Attributes
    ----------
    axis, backend
        Which axis of which backend kind it stands for.
    law, factor_map
        The law with its fixed parameters, and campaign factor -> law parameter.
    model
        The fitted model (:mod:`taguchi_tune.twin.model`).
    strokes
        One logged command per noise level.
    quality
        The fit's quality on held-out moves (``quality.ok``).
    """

    axis: str
    backend: str
    law: Law
    factor_map: Mapping[str, str]
    factors: tuple[str, ...]
    model: TwinModel
    strokes: tuple[Stroke, ...]
    align: int
    fe_limit: float
    position_unit: str
    output_unit: str
    free: tuple[str, ...]
    quality: FitQuality
    n_sub: int = 4

    @property
    def ok(self) -> bool:
        """Whether the twin fits (see :class:`FitQuality`)."""
        return self.quality.ok

    @property
    def noise_levels(self) -> tuple[Mapping[str, float], ...]:
        """The noise levels the twin has a logged command for."""
        return tuple(s.noise for s in self.strokes)

    def parameters(self) -> list[dict[str, Any]]:
        """The model's parameters with units, the fitted ones marked."""
        return [{"name": p.name, "value": getattr(self.model, p.name),
                 "unit": p.unit_in(self.position_unit, self.output_unit),
                 "fitted": p.name in self.free, "meaning": p.doc} for p in PARAMS]

    def _law_params(self, gains: Mapping[str, float]) -> dict[str, float]:
        unknown = sorted(set(gains) - set(self.factor_map))
        if unknown:
            raise InputError(f"unknown gain {unknown[0]!r} (factors: {', '.join(self.factors)})")
        missing = [f for f in self.factors if f not in gains]
        if missing:
            raise InputError(f"gain {missing[0]} missing (factors: {', '.join(self.factors)})")
        for k, v in gains.items():
            if not (isinstance(v, int | float) and math.isfinite(v)):
                raise InputError(f"gain {k} must be a finite number, got {v!r}")
        return {self.factor_map[k]: float(v) for k, v in gains.items()}

    def _stroke_index(self, noise: Mapping[str, float]) -> int:
        want = _noise_key(noise)
        for i, s in enumerate(self.strokes):
            if _noise_key(s.noise) == want:
                return i
        levels = "; ".join(", ".join(f"{k} = {v:g}" for k, v in s.noise.items())
                           for s in self.strokes)
        raise InputError(f"no logged move at noise {dict(noise)} (the twin knows: {levels})")

    def simulate(self, gains: Mapping[str, float],
                 noise: Mapping[str, float] | None = None) -> TwinRun | list[TwinRun]:
        """The twin's run of ``gains`` at one noise level, or at every level (``noise=None``).

        Parameters
        ----------
        gains
            Every campaign factor, e.g. ``{"KP": 190, "KI": 3, "KL": 600, "KF": 1200}``.
        noise
            A noise level the campaign measured, e.g. ``{"feedrate": 4000}``.
        """
        params = self._law_params(gains)
        idx = list(range(len(self.strokes))) if noise is None else [self._stroke_index(noise)]
        res = run_lanes(self.law, [params] * len(idx), self.model, self.strokes, idx,
                        align=self.align, fe_limit=self.fe_limit, n_sub=self.n_sub,
                        traces=True)
        assert res.feedback is not None and res.output is not None
        runs = []
        for lane, i in enumerate(idx):
            s = self.strokes[i]
            n = int(res.n_run[lane])
            runs.append(TwinRun(
                gains=dict(gains), noise=dict(s.noise), y=float(res.y[lane]),
                max_following_error=float(res.max_following_error[lane]),
                rms_following_error=float(res.rms_following_error[lane]),
                tripped=bool(res.tripped[lane]),
                t_s=np.arange(n, dtype=np.float64) * s.ts_s,
                command=s.command[:n].copy(), feedback=res.feedback[lane, :n].copy(),
                output=res.output[lane, :n].copy()))
        return runs if noise is None else runs[0]

    def sweep(self, gain_sets: Sequence[Mapping[str, float]]) -> SweepResult:
        """Every gain set at every noise level in one kernel call; S/N smaller-the-better of y
        over the levels (``-inf`` where a level trips)."""
        params = [self._law_params(g) for g in gain_sets]
        n_lev = len(self.strokes)
        lanes = [p for p in params for _ in range(n_lev)]
        tabs = [i for _ in params for i in range(n_lev)]
        res = run_lanes(self.law, lanes, self.model, self.strokes, tabs, align=self.align,
                        fe_limit=self.fe_limit, n_sub=self.n_sub)
        shape = (len(params), n_lev)
        y = res.y.reshape(shape)
        tripped = res.tripped.reshape(shape)
        sn = np.array([-math.inf if tripped[i].any() else sn_smaller(y[i])
                       for i in range(len(params))])
        return SweepResult(noise=self.noise_levels, y=y,
                           max_following_error=res.max_following_error.reshape(shape),
                           rms_following_error=res.rms_following_error.reshape(shape),
                           tripped=tripped, sn=sn)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the axis, the law, the parameters with units, the fit quality."""
        return {"axis": self.axis, "backend": self.backend, "law": self.law.name,
                "law_settings": {k: v for k, v in self.law.full().items()
                                 if k not in self.factor_map.values()},
                "factors": dict(self.factor_map),
                "mode": self.model.mode, "parameters": self.parameters(),
                "noise_levels": [dict(n) for n in self.noise_levels],
                "ts_s": self.strokes[0].ts_s, "position_unit": self.position_unit,
                "output_unit": self.output_unit, "quality": self.quality.to_dict()}
