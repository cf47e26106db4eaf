"""A fitted twin: simulate any gains at the campaign's noise levels (docs/twin.md, the API)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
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
    residual
        Per stroke, the measured following error the model does not reproduce (``None``:
        the model alone; :meth:`with_residual`).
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
    residual: tuple[Array | None, ...] | None = None
    residual_gains: Mapping[str, float] | None = None
    disturbance: tuple[Array | None, ...] | None = None
    #: The same twin with the residual carried the other way (:meth:`with_residual`,
    #: ``carry = "both"``): :meth:`sweep` gives the worse of the two.
    other: Twin | None = None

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
                        traces=True, residual=self.residual,
                        disturbance=self.disturbance)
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

    def sweep(self, gain_sets: Sequence[Mapping[str, float]],
              threads: int | None = None) -> SweepResult:
        """Every gain set at every noise level in one kernel call; S/N smaller-the-better of y
        over the levels (``-inf`` where a level trips). ``threads``: the kernel's worker
        threads (default: numba's thread count; the result is the same for any)."""
        params = [self._law_params(g) for g in gain_sets]
        n_lev = len(self.strokes)
        lanes = [p for p in params for _ in range(n_lev)]
        tabs = [i for _ in params for i in range(n_lev)]
        res = run_lanes(self.law, lanes, self.model, self.strokes, tabs, align=self.align,
                        fe_limit=self.fe_limit, n_sub=self.n_sub, residual=self.residual,
                        disturbance=self.disturbance, threads=threads)
        shape = (len(params), n_lev)
        y = res.y.reshape(shape)
        tripped = res.tripped.reshape(shape)
        fe_max = res.max_following_error.reshape(shape)
        fe_rms = res.rms_following_error.reshape(shape)
        if self.other is not None:
            # Two hypotheses of where the unmodelled error enters: the worse of the two.
            alt = self.other.sweep(gain_sets, threads)
            y, tripped = np.maximum(y, alt.y), tripped | alt.tripped
            fe_max = np.maximum(fe_max, alt.max_following_error)
            fe_rms = np.maximum(fe_rms, alt.rms_following_error)
        sn = np.array([-math.inf if tripped[i].any() else sn_smaller(y[i])
                       for i in range(len(params))])
        return SweepResult(noise=self.noise_levels, y=y, max_following_error=fe_max,
                           rms_following_error=fe_rms, tripped=tripped, sn=sn)

    def with_residual(self, moves: Sequence[Any], gains: Mapping[str, float] | None, *,
                      through_loop: bool = True, regularisation: float = 1e-2,
                      carry: str | None = None) -> Twin:
        """The twin completed by what it does not model, measured at ``gains``.

        The family is a smooth, low-order model; the machine's error also holds what repeats
        along the stroke at a feedrate (friction varying along the travel, torque ripple,
        cogging, run-out) and its measurement noise. Where the model's own error is large
        (low gains, no feed-forward) that part is small and the fit does not see it; near the
        optimum (high gains, the feed-forward cancelling the lag) it is most of the error, and
        a twin without it predicts errors ten times too small (docs/twin.md §4, "The
        residual"). Per noise level, with ``r = e_measured − e_model`` at ``gains``:

        1. ``through_loop``: the input disturbance ``d`` (a speed in the velocity mode, an
           acceleration otherwise, as the ripple) whose response through the model's closed
           loop at ``gains`` best gives ``r``: Wiener deconvolution by the loop's impulse
           response ``h`` (the linearised model: no dead band, friction, quantisation or
           limits), ``D = H* R / (|H|² + λ max|H|²)``. A disturbance that enters at the
           drive is attenuated by the loop gains and not cancelled by the feed-forward: it
           carries to other gains as the machine's would.
        2. What ``d`` leaves unexplained (measurement noise, the model's nonlinear
           remainder) is added to every prediction's following error as measured (its
           metrics and trip check, not the law's input).

        At ``gains`` the twin then reproduces the machine's following error exactly.

        Parameters
        ----------
        moves
            The logged moves (:class:`taguchi_tune.twin.traces.Move`), e.g. ``traces.moves``.
        gains
            A fully measured gain set (every noise level finished); ``None``: none.
        through_loop
            Step 1 (``False``: the whole residual is added as measured, as in step 2).
        carry
            ``"loop"`` (step 1 and 2), ``"measured"`` (step 2 alone) or ``"both"``: the
            loop's twin whose :meth:`sweep` gives the worse of the two at every noise level
            (:meth:`simulate` runs the loop's alone). A disturbance that enters inside the
            drive's own speed loop is neither attenuated by the position loop as much as step
            1 assumes nor as little as step 2 does; a tuner on a machine takes the cautious
            one. Overrides ``through_loop``.
        regularisation
            λ of the deconvolution.

        Raises
        ------
        InputError
            A noise level without a finished move at ``gains``, or a model that trips there.
        """
        base = replace(self, residual=None, residual_gains=None, disturbance=None,
                       other=None)
        if gains is None:
            return base
        if carry is not None:
            if carry not in ("loop", "measured", "both"):
                raise InputError(f"carry must be loop, measured or both, not {carry!r}")
            loop = base.with_residual(moves, gains, through_loop=carry != "measured",
                                      regularisation=regularisation)
            if carry != "both":
                return loop
            return replace(loop, other=base.with_residual(moves, gains, through_loop=False))
        want = {k: float(v) for k, v in gains.items()}
        anchors = []
        for stroke in self.strokes:
            key = _noise_key(stroke.noise)
            move = next((m for m in reversed(list(moves)) if m.status == "done"
                         and _noise_key(m.noise) == key
                         and {k: float(v) for k, v in m.gains.items()} == want), None)
            if move is None:
                raise InputError(f"no finished move at gains {want} and noise "
                                 f"{dict(stroke.noise)} to measure the twin's residual on")
            anchors.append(move)
        # The model runs each anchor move from where that move started (its logged resting
        # feedback), so that the residual holds what the model lacks, not the difference
        # between that start and the predictions' (at rest on the command, docs/twin.md §4).
        anchored = replace(base, strokes=tuple(
            replace(s, fb0=float(m.feedback[0])) for s, m in zip(self.strokes, anchors,
                                                                   strict=True)))
        measured: list[Array] = []
        model_error: list[Array] = []
        for stroke, move in zip(self.strokes, anchors, strict=True):
            run = anchored.simulate(want, stroke.noise)
            assert isinstance(run, TwinRun)
            if run.tripped:
                raise InputError(f"the twin trips at gains {want} (noise "
                                 f"{dict(stroke.noise)}) where the machine did not")
            n = min(move.command.size, run.command.size)
            measured.append(move.command[:n] - move.feedback[:n])
            model_error.append(run.command[:n] - run.feedback[:n])
        dist: tuple[Array | None, ...] | None = None
        if through_loop:
            dist = tuple(base._deconvolve(want, r - e, regularisation)
                         for r, e in zip(measured, model_error, strict=True))
            forced = replace(anchored, disturbance=dist).simulate(want)
            assert isinstance(forced, list)
            model_error = [run.command[:r.size] - run.feedback[:r.size]
                           for run, r in zip(forced, measured, strict=True)]
        residual = tuple(np.ascontiguousarray(m - e)
                         for m, e in zip(measured, model_error, strict=True))
        return replace(base, residual=residual, residual_gains=want, disturbance=dist)

    def _deconvolve(self, gains: Mapping[str, float], r: Array, lam: float) -> Array:
        """The input disturbance whose response through the linearised loop at ``gains``
        best gives the following error ``r`` (see :meth:`with_residual`)."""
        n = r.size
        linear = replace(self.model, deadband=0.0, coulomb=0.0, quantum=0.0, out_max=0.0,
                         accel_max=0.0, offset=0.0, load=0.0, period=0.0, ripple=())
        still = Stroke(self.strokes[0].noise, np.zeros(n), 0.0, self.strokes[0].ts_s,
                       self.strokes[0].log_every)
        # An impulse large enough that the law's own quantisation (a DAC word's rounding)
        # does not matter: its response's peak about a thousand position units.
        amplitude = 1.0
        h = np.zeros(n)
        for _ in range(3):
            impulse = np.zeros(n)
            impulse[0] = amplitude
            res = run_lanes(self.law, [self._law_params(gains)] * 2, linear, [still] * 2,
                            [0, 1], align=self.align, n_sub=self.n_sub, traces=True,
                            disturbance=[None, impulse])
            assert res.feedback is not None
            h = (res.feedback[0] - res.feedback[1]) / amplitude  # e = c − f, c still 0
            peak = float(np.max(np.abs(h))) * amplitude
            if not (math.isfinite(peak) and peak > 0.0) or 100.0 <= peak <= 1e4:
                break
            amplitude *= 1e3 / peak
        if not np.all(np.isfinite(h)):
            return np.zeros(n)
        m = 1 << int(2 * n - 1).bit_length()
        hf = np.fft.rfft(h, m)
        power = np.abs(hf) ** 2
        d = np.fft.irfft(np.conj(hf) * np.fft.rfft(r, m) / (power + lam * power.max()), m)
        return np.ascontiguousarray(d[:n])

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the axis, the law, the parameters with units, the fit quality."""
        return {"axis": self.axis, "backend": self.backend, "law": self.law.name,
                "law_settings": {k: v for k, v in self.law.full().items()
                                 if k not in self.factor_map.values()},
                "factors": dict(self.factor_map),
                "mode": self.model.mode, "n_sub": self.n_sub, "parameters": self.parameters(),
                "noise_levels": [dict(n) for n in self.noise_levels],
                "ts_s": self.strokes[0].ts_s, "position_unit": self.position_unit,
                "output_unit": self.output_unit, "quality": self.quality.to_dict(),
                "residual_at": None if self.residual_gains is None else dict(
                    self.residual_gains)}
