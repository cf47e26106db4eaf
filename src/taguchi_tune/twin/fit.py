"""Fit the twin's model to logged traces by least squares (docs/twin.md §4).

1. **Law check.** The backend's law, replayed on each move's logged command and feedback with
   the move's gains, must reproduce the logged output (both feedback alignments are tried; the
   one that reproduces it is the backend's). A LinuxCNC output that plateaus at one value is a
   ``maxoutput`` set in the HAL, and is taken as such. A law that does not reproduce the output
   means a fixed controller setting the twin does not know: the twin says so (``ok`` false).
2. **Hold-out.** One finished move in three (in store order, the position rotating so that
   every noise level is held out) is held out; of the others at most ``max_fit_moves``,
   spread over the store, are fitted. Identification moves (no noise level: a step or chirp
   the campaign declared, docs/twin.md §6) are always fitted, never held out: the gate judges
   the twin on the campaign's motion, the one its predictions are about.
3. **Least squares** (:func:`scipy.optimize.least_squares`, trust-region reflective, inside the
   parameters' physical bounds, from several starts): the residual is the closed-loop twin's
   following error minus the measured one, per move over the measured RMS, every few periods.
   The first guess of the drive gain is a regression of the feedback's speed on the output.
4. **Quality**: NRMSE of the following error (RMS of twin minus measured over RMS of measured)
   on every move, the median over the held-out ones against ``max_nrmse``.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from taguchi_tune.errors import InputError
from taguchi_tune.twin.laws import N_LAW_STATE, Law, apply_law
from taguchi_tune.twin.model import PARAMS, TwinModel
from taguchi_tune.twin.ripple import MIN_GAIN, fit_ripple, scan_period
from taguchi_tune.twin.simulate import Stroke, run_lanes
from taguchi_tune.twin.traces import AxisTraces, Move
from taguchi_tune.twin.twin import FitQuality, MoveFit, Twin

__all__ = ["STRUCTURES", "Structure", "fit_traces", "fit_twin", "law_check", "nrmse", "refit"]

#: Finished moves a fit needs at least: two fitted, one held out (:func:`_split`).
MIN_MOVES = 3
#: Relative deviation of the replayed law from the logged output that still counts as the
#: same law (LinuxCNC's sampler prints 6 decimals; the stores keep float64).
LAW_TOLERANCE = 1e-3
_SPEC = {p.name: p for p in PARAMS}


def nrmse(model_error: np.ndarray, measured_error: np.ndarray) -> float:
    """RMS(twin − measured) / RMS(measured) of two following-error traces."""
    d = np.asarray(model_error) - np.asarray(measured_error)
    scale = math.sqrt(float(np.mean(np.square(measured_error))))
    return math.sqrt(float(np.mean(d * d))) / max(scale, 1e-300)


def _law_input(move: Move, align: int) -> np.ndarray:
    """The feedback the law read each period, from the logged one."""
    if align == 0:
        return move.feedback
    return np.concatenate([move.feedback[:1], move.feedback[:-1]])


def _integral_unit(law: Law) -> float:
    """Output per unit of the law's integrator state (0: the law integrates nothing)."""
    p = law.full()
    if law.name == "linuxcnc_pid":
        return p["Igain"]
    if law.name == "mmc":
        return p["KI"] / 2.0 ** p["shift"]
    return 1.0 if p["Ki"] != 0.0 else 0.0


def _replay(traces: AxisTraces, law: Law, m: Move, align: int,
            integ0: float) -> np.ndarray:
    fb = _law_input(m, align)
    st = np.zeros(N_LAW_STATE)
    st[0], st[1], st[7] = m.command[0], fb[0], m.command[0] - fb[0]
    if law.name == "pidf":
        st[1] = st[7]
    st[2] = integ0
    return apply_law(law, m.command, fb, traces.ts_s, state=st)


#: Periods at the start of a move the law check skips: its state before them is not logged.
_SKIP = 3


def law_check(traces: AxisTraces, law: Law, align: int) -> tuple[float | None, list[float]]:
    """Replay the law on every move's logged command and feedback.

    Returns
    -------
    deviation, integ0
        The largest deviation from the logged output over the output's range (``None`` when
        no move logs its output), and per move the law's integrator state before the move
        (not logged, it carries over from the previous one): estimated from the output's
        constant offset, 0 without an output or an integral gain.
    """
    worst: float | None = None
    integ0 = []
    for m in traces.moves:
        lm = law.with_params(**traces.law_params(m.gains))
        unit = _integral_unit(lm)
        if m.output is None or m.status != "done":
            # A tripped move's output is cut to 0 when the drive is disabled: not the law.
            integ0.append(0.0)
            continue
        i0 = 0.0
        if unit != 0.0:
            d = m.output - _replay(traces, lm, m, align, 0.0)
            i0 = float(np.median(d[_SKIP:_SKIP + 20])) / unit
        mine = _replay(traces, lm, m, align, i0)
        scale = max(float(np.ptp(m.output)), 1e-12)
        dev = float(np.max(np.abs(mine[_SKIP:] - m.output[_SKIP:]))) / scale
        worst = dev if worst is None else max(worst, dev)
        integ0.append(i0)
    return worst, integ0


def _resolve_law(traces: AxisTraces) -> tuple[Law, int, float | None, list[float]]:
    """The law's fixed parameters and the feedback alignment that reproduce the output."""
    law = traces.law
    candidates = [law]
    outputs = [m.output for m in traces.moves if m.output is not None]
    if law.name == "linuxcnc_pid" and outputs:
        peak = max(float(np.max(np.abs(o))) for o in outputs)
        at_peak = sum(int(np.sum(np.abs(np.abs(o) - peak) <= 1e-9 * peak)) for o in outputs)
        if at_peak >= 3:  # a plateau: the HAL's maxoutput
            candidates.append(law.with_params(maxoutput=peak))
    best: tuple[Law, int, float | None, list[float]] | None = None
    for cand in candidates:
        for align in (traces.align, 1 - traces.align):
            dev, integ0 = law_check(traces, cand, align)
            if dev is None:
                return cand, traces.align, None, integ0
            if best is None or (best[2] is not None and dev < best[2]):
                best = (cand, align, dev, integ0)
    assert best is not None
    return best


def _split(moves: Sequence[Move], max_fit: int, recent: int = 0
           ) -> tuple[list[int], list[int]]:
    ident = [i for i, m in enumerate(moves) if m.status == "done" and not m.noise]
    fit, held = _split_strokes([m if i not in ident else None for i, m in enumerate(moves)],
                               max_fit, recent)
    return sorted(fit + ident), held


def _split_strokes(moves: Sequence[Move | None], max_fit: int, recent: int = 0
                   ) -> tuple[list[int], list[int]]:
    done = [i for i, m in enumerate(moves) if m is not None and m.status == "done"]
    # The newest moves are the ones nearest the gains the twin is asked about next: always
    # fitted (never held out nor dropped), when enough older ones are left to judge the fit.
    last = done[-recent:] if 0 < recent < len(done) - 2 else []
    older = [i for i in done if i not in last]
    # One move in three, the held-out position rotating (rows of a campaign run the noise
    # levels in order: every level is held out, none is only ever extrapolated to).
    held = [i for j, i in enumerate(older) if j % 3 == (2 + j // 3) % 3]
    rest = [i for i in older if i not in held]
    room = max(max_fit - len(last), 2)
    if len(rest) > room:
        pick = np.linspace(0, len(rest) - 1, room).round().astype(int)
        rest = [rest[i] for i in sorted(set(pick.tolist()))]
    return rest + last, held


def _quantum(moves: Sequence[Move]) -> float:
    """The feedback's quantisation step: the encoder's count in the backend's position unit.

    1 when every logged feedback is a whole number (encoder counts); otherwise the smallest
    step between logged values when every value is a whole multiple of it (a count scaled to
    mm, as LinuxCNC's encoder and most rigs log it: 0.001 mm, 1/2000 mm), to a thousandth of
    a count; else 0 (no quantisation seen).
    """
    fb = np.concatenate([m.feedback for m in moves])
    if np.all(fb == np.round(fb)):
        return 1.0
    span = float(np.max(fb) - np.min(fb))
    steps = np.abs(np.diff(fb))
    steps = steps[steps > 1e-9 * max(span, 1e-300)]
    if span <= 0.0 or steps.size == 0:
        return 0.0
    q = float(np.min(steps))
    if q > span / 100.0:
        return 0.0  # too coarse to be an encoder's count over these moves
    counts = fb / q
    if np.max(np.abs(counts - np.round(counts))) > 1e-3:
        return 0.0  # not every value within a thousandth of a count of a whole one
    # The count as the whole number of them that fits the span best (the smallest step may
    # carry a rounding error of its own).
    whole = np.round(counts)
    big = np.argmax(np.abs(whole))
    return float(fb[big] / whole[big]) if whole[big] != 0 else q


def _gain_guess(moves: Sequence[Move], ts: float) -> tuple[float, float]:
    """Drive gain and offset from a regression of the feedback's speed on the output a few
    periods before (the lag); the output is the law replayed where it is not logged."""
    xs, ys = [], []
    for m in moves:
        if m.output is None:
            continue
        v = np.diff(m.feedback) / ts
        lag = 3
        xs.append(m.output[: v.size - lag])
        ys.append(v[lag:])
    if not xs:
        return 1.0, 0.0
    x, y = np.concatenate(xs), np.concatenate(ys)
    a = np.vstack([x, np.ones_like(x)]).T
    (k, c), *_ = np.linalg.lstsq(a, y, rcond=None)
    return (float(k), float(c)) if k > 0 else (1.0, 0.0)


def _strokes(traces: AxisTraces, moves: Sequence[Move]) -> list[Stroke]:
    return [Stroke(noise=m.noise, command=m.command, fb0=float(m.feedback[0]), ts_s=traces.ts_s,
                   log_every=traces.log_every) for m in moves]


def _errors(law: Law, traces: AxisTraces, model: TwinModel, moves: Sequence[Move],
            strokes: Sequence[Stroke], align: int, n_sub: int,
            integ0: Sequence[float]) -> list[np.ndarray]:
    res = run_lanes(law, [traces.law_params(m.gains) for m in moves], model, strokes,
                    list(range(len(moves))), align=align, n_sub=n_sub, traces=True,
                    integ0=integ0)
    assert res.feedback is not None
    return [m.command - res.feedback[i, : m.command.size] for i, m in enumerate(moves)]


@dataclass(frozen=True)
class Structure:
    """One member of the model family to fit: its mode, fitted parameters, sub-steps."""

    mode: str
    free: tuple[str, ...]
    n_sub: int


#: A per-period discrete variant of the velocity structure replaces the best continuous fit
#: only at this fraction of its cost or less (:func:`_fit_traces`).
DISCRETE_GAIN = 0.8

#: What :func:`fit_traces` tries by default; the one with the lower fit residual is kept.
STRUCTURES = (
    Structure("velocity", ("gain", "offset", "tau1", "tau2", "deadband", "delay"), 4),
    Structure("speed_pi", ("gain", "kpv", "kiv", "tau1", "load", "coulomb", "delay"), 8),
)


def _ordered_lags(model: TwinModel) -> TwinModel:
    """A velocity model with its longer lag first (lags in series commute: one order names
    the fit)."""
    if model.mode == "velocity" and model.tau2 > model.tau1:
        return model.with_values({"tau1": model.tau2, "tau2": model.tau1})
    return model


def structure_label(model: TwinModel, n_sub: int) -> str:
    """A fitted structure's name: its mode, with "one step a period" where it is discrete
    and "dead band after the lags" where the droop acts on the motor's speed, in brackets."""
    default = next((s.n_sub for s in STRUCTURES if s.mode == model.mode), n_sub)
    details = (["one step a period"] if n_sub == 1 != default else []) + (
        ["dead band after the lags"] if model.deadband_after else [])
    return model.mode + (f" ({', '.join(details)})" if details else "")


def fit_traces(traces: AxisTraces, **options: Any) -> Twin:
    """Fit the model family to one axis's traces; the twin says whether it fits.

    See :func:`_fit_traces` for the options (``mode``, ``free``, ``n_sub``, ``max_fit_moves``,
    ``max_nrmse``, ``starts``, ``max_points``, ``max_nfev``).
    """
    with _one_blas_thread():
        return _fit_traces(traces, **options)


def _fit_traces(traces: AxisTraces, *, mode: str | None = None,
               free: Sequence[str] | None = None, n_sub: int | None = None,
               max_fit_moves: int = 12, max_nrmse: float = 0.10, starts: int = 2,
               max_points: int = 800, max_nfev: int = 40, harmonics: int = 4,
               period: float | None = None, recent: int = 0) -> Twin:
    """Fit the model family to one axis's traces; the twin says whether it fits.

    Parameters
    ----------
    traces
        From :func:`taguchi_tune.twin.traces.read_traces`.
    mode, free, n_sub
        One structure to fit: the model's mode, the parameters fitted (the others stay at
        their defaults) and the model's sub-steps per period. Default: every one of
        :data:`STRUCTURES`, keeping the one that fits the fitted moves best.
    max_fit_moves, max_nrmse, starts, max_points, max_nfev
        Moves fitted at most; the held-out median NRMSE a twin must reach to be ``ok``; the
        starts of the least squares (the best of four times as many screened); residual
        points per move; evaluations per least squares.
    harmonics, period
        Harmonics of the position-periodic disturbance (0: none; :mod:`.ripple`), and its
        spatial period in the position unit when the campaign declares it (default: the
        period the residual's scan finds).
    recent
        The newest finished moves always fitted (the twin strategy's most recent gains),
        counted in ``max_fit_moves``.
    """
    t0 = time.perf_counter()
    structures: tuple[Structure, ...]
    if mode is None and free is None and n_sub is None:
        structures = STRUCTURES
    else:
        default = next((s for s in STRUCTURES if s.mode == (mode or "velocity")), None)
        structures = (Structure(mode or "velocity",
                                tuple(free) if free is not None else
                                (default.free if default else ("gain", "delay")),
                                n_sub or (default.n_sub if default else 8)),)
    for st in structures:
        unknown = sorted(set(st.free) - set(_SPEC))
        if unknown:
            raise InputError(f"unknown twin parameter {unknown[0]!r}")
    law, align, dev, integ0 = _resolve_law(traces)
    fit_idx, held_idx = _split(traces.moves, max_fit_moves, recent)
    if not fit_idx or not held_idx:
        raise InputError(f"{traces.store}: axis {traces.axis} has "
                         f"{sum(m.status == 'done' for m in traces.moves)} finished moves; the "
                         f"twin needs at least {MIN_MOVES} (two to fit, one held out)")
    moves = traces.moves
    fit_moves = [moves[i] for i in fit_idx]
    fit_i0 = [integ0[i] for i in fit_idx]
    strokes = _strokes(traces, fit_moves)
    measured = [m.command - m.feedback for m in fit_moves]
    scales = [max(math.sqrt(float(np.mean(e * e))), 1e-300) for e in measured]
    steps = [max(1, e.size // max_points) for e in measured]
    k0, c0 = _gain_guess(fit_moves, traces.ts_s)
    vmax = max(float(np.max(np.abs(np.diff(m.command)))) for m in fit_moves) / traces.ts_s
    bounds = {"gain": (k0 / 4, k0 * 4), "offset": (-0.05 * vmax, 0.05 * vmax),
              "tau1": (0.0, 0.2), "tau2": (0.0, 0.05), "deadband": (0.0, 0.05 * vmax),
              "delay": (0.0, 1.0), "kpv": (1.0, 5000.0), "kiv": (0.0, 1e6),
              "coulomb": (0.0, 10.0 * vmax), "viscous": (0.0, 100.0),
              "res_hz": (1.0, 0.45 / traces.ts_s), "res_zeta": (0.0, 1.0),
              "accel_max": (0.0, 1e3 * vmax), "out_max": (0.0, 1e9), "quantum": (0.0, 1e3),
              "load": (-10.0 * vmax, 10.0 * vmax)}

    def residuals_of(model: TwinModel, n_sub: int, only: Sequence[int] | None = None
                     ) -> np.ndarray:
        pick = range(len(fit_moves)) if only is None else only
        errs = _errors(law, traces, model, [fit_moves[i] for i in pick],
                       [strokes[i] for i in pick], align, n_sub, [fit_i0[i] for i in pick])
        parts = []
        for e, i in zip(errs, pick, strict=True):
            r = (e[::steps[i]] - measured[i][::steps[i]]) / scales[i]
            parts.append(np.where(np.isfinite(r), r, 10.0) / math.sqrt(r.size))
        return np.concatenate(parts)

    tried: list[tuple[float, Structure, TwinModel]] = []
    variants: list[tuple[float, Structure, TwinModel]] = []
    for st in structures:
        base = TwinModel(mode=st.mode, gain=max(k0, 1e-12), quantum=_quantum(moves),
                         kpv=300.0 if st.mode == "speed_pi" else 0.0)
        # Nested: first without the parameters that make local minima (a dead band trades
        # against the drive gain), then with them, started from the first optimum, so the
        # richer model never fits worse than the simpler one.
        def res(model: TwinModel, n: int = st.n_sub) -> np.ndarray:
            return residuals_of(model, n)

        first_free = tuple(n for n in st.free if n not in _NESTED) or st.free
        model, cost = _least_squares(res, base, first_free, bounds, k0, starts, max_nfev,
                                     None)
        if first_free != st.free:
            model, cost = _least_squares(res, model, st.free, bounds, k0, 1, max_nfev, model)
        model = _ordered_lags(model)
        tried.append((cost, st, model))
        if model.mode == "velocity" and "deadband" in st.free:
            # Is the drive a per-period discrete chain (a HAL's lowpass -> deadzone -> integ,
            # a drive model at the servo rate), with the droop on its input or on the lagged
            # motor speed? Only one step a period reproduces such a chain to the micrometre.
            # Each refitted from this optimum (one start, a quarter of the sub-steps' cost)
            # and kept only where it fits clearly better (a fifth lower cost): a continuous
            # axis keeps its continuous model.
            for after in (0.0, 1.0):
                start = model.with_values({"deadband_after": after})
                alt, alt_cost = _least_squares(lambda m: residuals_of(m, 1), start, st.free,
                                               bounds, k0, 1, max_nfev, start)
                variants.append((alt_cost, replace(st, n_sub=1), _ordered_lags(alt)))
    cost, chosen, model = min(tried, key=lambda t: t[0])
    better = [v for v in variants if v[0] <= DISCRETE_GAIN * cost]
    if better:
        cost, chosen, model = min(better, key=lambda t: t[0])
    tried += variants
    n_sub, free = chosen.n_sub, chosen.free
    if model.deadband_after:
        free = (*free, "deadband_after")  # chosen by the fit
    ripple_doc: dict[str, float] = {}
    if harmonics > 0:
        smooth = model
        # The disturbance repeats along the campaign's strokes: its period and coefficients
        # come from them alone (an identification move's hold at rest, where friction holds
        # the axis against it, would shrink it; docs/twin.md §6).
        along = [i for i, m in enumerate(fit_moves) if m.noise] or list(range(len(fit_moves)))
        model, ripple_doc = _add_ripple(
            model, lambda m: residuals_of(m, n_sub, along), [fit_moves[i] for i in along],
            [measured[i] for i in along],
            _errors(law, traces, model, [fit_moves[i] for i in along],
                    [strokes[i] for i in along], align, n_sub, [fit_i0[i] for i in along]),
            harmonics, period, vmax, traces.ts_s)
        if model is not smooth:  # kept only when it generalises to the held-out moves
            held = [moves[i] for i in held_idx]
            h_strokes, h_i0 = _strokes(traces, held), [integ0[i] for i in held_idx]

            def held_nrmse(mdl: TwinModel) -> float:
                errs = _errors(law, traces, mdl, held, h_strokes, align, n_sub, h_i0)
                return float(np.median([nrmse(e, m.command - m.feedback)
                                        for e, m in zip(errs, held, strict=True)]))

            before, after = held_nrmse(smooth), held_nrmse(model)
            ripple_doc["held_out_nrmse_without"] = before
            ripple_doc["held_out_nrmse_with"] = after
            if not after <= before:
                model = smooth
                ripple_doc["kept"] = 0.0
    all_strokes = _strokes(traces, [moves[i] for i in fit_idx + held_idx])
    errs = _errors(law, traces, model, [moves[i] for i in fit_idx + held_idx], all_strokes,
                   align, n_sub, [integ0[i] for i in fit_idx + held_idx])
    fits = []
    for e, i in zip(errs, fit_idx + held_idx, strict=True):
        m = moves[i]
        fits.append(MoveFit(key=m.key, noise=m.noise, in_fit=i in fit_idx,
                            nrmse=nrmse(e, m.command - m.feedback)))
    fits.sort(key=lambda f: [m.key for m in moves].index(f.key))
    quality = replace(_judge(fits, dev, max_nrmse, law, time.perf_counter() - t0),
                      structures=tuple((structure_label(m, st.n_sub), c) for c, st, m in tried),
                      ripple=ripple_doc)
    levels: dict[tuple[tuple[str, float], ...], Stroke] = {}
    for m in moves:
        key = tuple(sorted(m.noise.items()))
        # An identification move (no noise level: not the campaign's motion) is fitted, never
        # a stroke the twin's predictions run.
        if m.status == "done" and m.noise and key not in levels:
            # The twin's runs start at rest on the command (no following error), not where
            # this one logged move happened to rest: that depends on the gains before it (a
            # dead band holds the axis anywhere within deadband / Pgain of the command), and
            # other gains would start from another gain set's resting error.
            levels[key] = Stroke(noise=m.noise, command=m.command, fb0=float(m.command[0]),
                                 ts_s=traces.ts_s, log_every=traces.log_every)
    ordered = tuple(levels[k] for k in sorted(levels))
    factors = tuple(traces.factor_map)
    return Twin(axis=traces.axis, backend=traces.backend, law=law,
                factor_map=traces.factor_map, factors=factors, model=model, strokes=ordered,
                align=align, fe_limit=traces.fe_limit, position_unit=traces.position_unit,
                output_unit=traces.output_unit, free=tuple(free), quality=quality,
                n_sub=n_sub)


def _add_ripple(model: TwinModel, residuals_of: Any, moves: Sequence[Move],
                measured: Sequence[np.ndarray], errors: Sequence[np.ndarray], harmonics: int,
                period: float | None, vmax: float,
                ts: float) -> tuple[TwinModel, dict[str, float]]:
    """The smooth model with the position-periodic disturbance, when it lowers the fit's cost
    by :data:`~taguchi_tune.twin.ripple.MIN_GAIN` (docs/twin.md §4)."""
    if period is None:
        resid = [m - e for m, e in zip(measured, errors, strict=True)]
        lam, explained = scan_period(moves, resid, harmonics)
    else:
        lam, explained = float(period), math.nan
    if lam <= 0.0:
        return model, {"period": 0.0, "explained": 0.0, "kept": 0.0}
    # A coefficient's finite-difference step: a hundredth of the peak speed, as an acceleration
    # through the speed loop's (or the period's) time scale where the disturbance is one.
    unit = {"velocity": 1.0, "speed_pi": max(model.kpv, 1.0), "torque": 1.0 / ts}[model.mode]
    fitted, cost0, cost = fit_ripple(residuals_of, model, lam, harmonics, 1e-2 * vmax * unit)
    gain = (cost0 - cost) / max(cost0, 1e-300)
    doc = {"period": lam, "explained": explained, "cost_drop": gain,
           "kept": float(gain >= MIN_GAIN)}
    return (fitted if gain >= MIN_GAIN else model), doc


#: Parameters fitted in a second pass, from the optimum without them.
_NESTED = ("deadband", "coulomb")


def _least_squares(residuals_of: Any, base: TwinModel, free: tuple[str, ...],
                   bounds: dict[str, tuple[float, float]], k0: float, starts: int,
                   max_nfev: int, warm: TwinModel | None) -> tuple[TwinModel, float]:
    """Least squares over ``free`` in coordinates scaled to their bounds, from ``warm`` or
    from the guess and random points screened by one evaluation each (each least squares
    costs about a hundred evaluations, a screen one)."""
    lo = np.array([bounds[n][0] for n in free])
    hi = np.array([bounds[n][1] for n in free])

    def model_of(x: np.ndarray) -> TwinModel:
        values = dict(zip(free, lo + np.clip(x, 0.0, 1.0) * (hi - lo), strict=True))
        return base.with_values(values)

    def residuals(x: np.ndarray) -> np.ndarray:
        return np.asarray(residuals_of(model_of(x)))

    span = np.where(hi > lo, hi - lo, 1.0)
    if warm is not None:
        pool = [np.clip((np.array([getattr(warm, n) for n in free]) - lo) / span, 0.0, 1.0)]
    else:
        rng = np.random.default_rng(0)
        guess = {"gain": k0, "tau1": 0.01, "delay": 0.5, "kpv": 300.0, "kiv": 2e4,
                 "offset": 0.0, "load": 0.0}
        first = np.array([(guess[n] - lo[i]) / span[i] if n in guess else 0.02
                          for i, n in enumerate(free)])
        pool = [first] + [rng.uniform(0.0, 1.0, first.size) for _ in range(4 * max(1, starts))]
        if "gain" in free:  # the regression's drive gain is a good guess: random starts keep it
            g = free.index("gain")
            for x in pool[1:]:
                x[g] = first[g]
    with np.errstate(over="ignore", invalid="ignore"):
        # A random start may give a model whose loop diverges: an infinite cost, not a warning
        # to the user (the best starts go on).
        costs = [float(np.sum(residuals(x) ** 2)) for x in pool]
    costs = [c if math.isfinite(c) else math.inf for c in costs]
    best = None
    for i in np.argsort(costs)[: max(1, starts)]:
        sol = least_squares(residuals, np.clip(pool[int(i)], 0.0, 1.0), bounds=(0.0, 1.0),
                            method="trf", x_scale=1.0, diff_step=1e-3, max_nfev=max_nfev)
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None
    return model_of(best.x), float(best.cost)


def _judge(fits: list[MoveFit], dev: float | None, max_nrmse: float, law: Law,
           cost_s: float) -> FitQuality:
    held = [f.nrmse for f in fits if not f.in_fit]
    median = float(np.median(held))
    if dev is not None and dev > LAW_TOLERANCE:
        reason = (f"the {law.name} law with the logged gains does not reproduce the logged "
                  f"output (off by {dev:.1%} of its range): a fixed controller setting differs "
                  "from the twin's")
        return FitQuality(False, reason, tuple(fits), dev, max_nrmse, cost_s)
    if not math.isfinite(median) or median > max_nrmse:
        reason = (f"held-out following-error NRMSE {median:.1%} (median of {len(held)} moves) "
                  f"exceeds {max_nrmse:.0%}: the model family does not fit this axis")
        return FitQuality(False, reason, tuple(fits), dev, max_nrmse, cost_s)
    reason = (f"held-out following-error NRMSE {median:.1%} median, {max(held):.1%} worst "
              f"({len(held)} moves) within {max_nrmse:.0%}")
    return FitQuality(True, reason, tuple(fits), dev, max_nrmse, cost_s)


def refit(twin: Twin, **changes: float) -> Twin:
    """The same twin with model parameters replaced (what-if studies; the quality is kept)."""
    return replace(twin, model=twin.model.with_values(changes))


def _one_blas_thread() -> contextlib.AbstractContextManager[Any]:
    """One BLAS thread for the fit: its linear algebra is small (a Jacobian of a few thousand
    rows), and on a busy machine OpenBLAS's spinning threads made it four times slower
    (measured: 11.7 s against 3.2 s for the LinuxCNC example). threadpoolctl when installed."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def fit_twin(store: str | os.PathLike[str], axis: str | None = None, runs: str = "axis",
             **options: Any) -> Twin:
    """Fit the twin of one axis of a campaign store (the front door's ``tt.fit_twin``).

    Parameters
    ----------
    store
        A campaign store whose backend logged servo-period traces (LinuxCNC; the simulator
        with ``[backend] servo_traces = true``).
    axis
        The axis (default: the store's only one).
    runs
        ``"axis"`` (its single-axis experiments) or ``"machine"`` (its moves in the machine
        runs; :func:`taguchi_tune.twin.traces.read_traces`).
    options
        Passed to :func:`fit_traces` (``mode``, ``free``, ``max_nrmse`` ...).

    Returns
    -------
    Twin
        Check ``twin.ok`` / ``twin.quality.reason`` before tuning on it.
    """
    from taguchi_tune.twin.traces import read_traces

    return fit_traces(read_traces(store, axis, runs), **options)
