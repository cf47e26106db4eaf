"""The Taguchi analysis of one experiment: the facade :func:`analyze` and its result.

It follows the paper's analysis of Table 3 (Lee & Kim 2000, Sec. 4): an S/N ratio per run
over the noise levels, response tables of S/N and means (Fig. 7), the preferred level of each
factor, and — beyond the paper — an ANOVA with pooling, the additive prediction at the optimum
with its confidence interval, and a check whether that optimum was among the runs (for Table 3
it was not: the paper's pick, run 8, is KP3 KI2 KL1 KF3, the additive optimum KP3 KI1 KL1 KF3).

Choices where the issue is silent: with ``sn="none"`` the levels maximise the mean unless
``goal="min"``; with ``anova_on="raw"`` the levels follow the mean in the S/N kind's direction
(smaller: min, larger: max) and, for the nominal kinds, the S/N ratio (Taguchi's two-step
optimisation: the mean is brought to target afterwards by an adjustment factor).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

from taguchi_tune.doe.anova import AnovaTable, anova, is_orthogonal
from taguchi_tune.doe.optimum import (
    Interpolation,
    Optimum,
    additive_prediction,
    confidence_halfwidth,
    interpolate_peak,
    preferred_levels,
)
from taguchi_tune.doe.response import ResponseTable, response_table
from taguchi_tune.doe.sn import check_kind, mean_goal, sn_label, sn_ratio
from taguchi_tune.errors import InputError, location

if TYPE_CHECKING:
    import pandas as pd

__all__ = ["RunResult", "TaguchiAnalysis", "analyze", "format_analysis"]


@dataclass(frozen=True)
class RunResult:
    """One run: its label, level codes, observations, mean and S/N (None for ``"none"``)."""

    run: int
    levels: Mapping[str, int]
    y: tuple[float, ...]
    mean: float
    sn: float | None


@dataclass(frozen=True)
class TaguchiAnalysis:
    """Result of :func:`analyze`.

    Attributes
    ----------
    sn_type
        The S/N kind (``"smaller"`` ... ``"none"``).
    factors, responses
        Factor and response column names.
    runs
        One :class:`RunResult` per run.
    response_table
        ``{"sn": ResponseTable | None, "mean": ResponseTable}``.
    anova
        The :class:`~taguchi_tune.doe.anova.AnovaTable`.
    optimum
        The :class:`~taguchi_tune.doe.optimum.Optimum`.
    notes
        Human-readable findings (optimum not among the runs, saturated design, ...).
    level_values
        Physical level values per factor where known.
    """

    sn_type: str
    factors: tuple[str, ...]
    responses: tuple[str, ...]
    runs: tuple[RunResult, ...]
    response_table: Mapping[str, ResponseTable | None]
    anova: AnovaTable
    optimum: Optimum
    notes: tuple[str, ...]
    level_values: Mapping[str, tuple[float, ...]]

    @property
    def delta(self) -> dict[str, dict[str, float] | None]:
        """``{"sn": {F: delta}, "mean": {...}}`` (``"sn"`` None without S/N)."""
        return {k: (dict(t.delta) if t else None) for k, t in self.response_table.items()}

    @property
    def rank(self) -> dict[str, dict[str, int] | None]:
        """``{"sn": {F: rank}, "mean": {...}}``, rank 1 = largest delta."""
        return {k: (dict(t.rank) if t else None) for k, t in self.response_table.items()}

    @property
    def pooling_rule(self) -> str:
        """The pooling rule applied (:data:`~taguchi_tune.doe.anova.AUTO_POOLING_RULE`)."""
        return self.anova.pooling_rule

    def to_dict(self) -> dict[str, Any]:
        """The ``analyze --json`` document of docs/design.md Sec. 5 (plus notes, pooling_rule)."""
        runs = []
        for r in self.runs:
            item: dict[str, Any] = {"run": r.run, "levels": dict(r.levels), "mean": r.mean,
                                    "sn": r.sn}
            if self.level_values:
                item["values"] = {f: self.level_values[f][c - 1] for f, c in r.levels.items()
                                  if f in self.level_values}
            runs.append(item)
        tables = {k: ({f: list(t.levels[f]) for f in t.factors} if t else None)
                  for k, t in self.response_table.items()}
        return {
            "sn_type": self.sn_type,
            "factors": list(self.factors),
            "responses": list(self.responses),
            "runs": runs,
            "response_table": tables,
            "delta": self.delta,
            "rank": self.rank,
            "anova": self.anova.to_dict(),
            "optimum": self.optimum.to_dict(),
            "notes": list(self.notes),
            "pooling_rule": self.pooling_rule,
            "level_values": {f: list(v) for f, v in self.level_values.items()},
        }

    def to_pandas(self) -> dict[str, Any]:
        """Response tables as DataFrames: ``{"sn": df | None, "mean": df, "runs": df}``.

        Each response DataFrame has one column per factor and the index ``1..k`` (levels),
        ``"Delta"``, ``"Rank"`` — Minitab's layout; a factor with fewer levels gets NaN.
        """
        import pandas as pd

        out: dict[str, Any] = {}
        for key, t in self.response_table.items():
            if t is None:
                out[key] = None
                continue
            k = max(len(v) for v in t.levels.values())
            data = {f: [*t.levels[f], *([np.nan] * (k - len(t.levels[f]))), t.delta[f],
                        float(t.rank[f])] for f in t.factors}
            out[key] = pd.DataFrame(data, index=[*range(1, k + 1), "Delta", "Rank"])
        out["runs"] = pd.DataFrame(
            [{"run": r.run, **r.levels, "mean": r.mean, "sn": r.sn} for r in self.runs]
        ).set_index("run")
        return out

    def to_text(self) -> str:
        """Text report for the CLI: runs, both response tables, ANOVA, optimum, notes."""
        return format_analysis(self)


def _columns(
    table: pd.DataFrame | Mapping[str, Any], names: Sequence[str]
) -> dict[str, npt.NDArray[Any]]:
    out: dict[str, npt.NDArray[Any]] = {}
    available = list(table.keys())
    for name in names:
        if name not in available:
            raise InputError(f"no column {name!r}; columns are {', '.join(map(str, available))}",
                             location(column=name))
        out[name] = np.asarray(table[name])
    return out


def _check_codes(name: str, col: npt.NDArray[Any]) -> npt.NDArray[np.int_]:
    try:
        f = col.astype(float)
    except (TypeError, ValueError):
        raise InputError("level codes must be integers 1..k", location(column=name)) from None
    if not np.all(np.isfinite(f)) or not np.all(f == np.round(f)):
        raise InputError("level codes must be integers 1..k", location(column=name))
    c = f.astype(int)
    present = set(np.unique(c).tolist())
    k = max(present)
    if min(present) < 1 or present != set(range(1, k + 1)) or k < 2:
        raise InputError(
            f"level codes out of range: found {sorted(present)}, expected consecutive "
            "integers 1..k with k >= 2", location(column=name))
    return c


def _combo(levels: Mapping[str, int]) -> str:
    return " ".join(f"{f}{c}" for f, c in levels.items())


def analyze(
    table: pd.DataFrame | Mapping[str, Any],
    factors: Sequence[str],
    responses: Sequence[str],
    sn: str = "smaller",
    pool: str | Sequence[str] = "none",
    anova_on: str = "sn",
    level_values: Mapping[str, Sequence[float]] | None = None,
    goal: Literal["min", "max"] | None = None,
) -> TaguchiAnalysis:
    """Analyse an orthogonal-array experiment the Taguchi way.

    Parameters
    ----------
    table
        A ``pandas.DataFrame`` or a mapping column -> values, one row per run; an optional
        ``run`` column labels the runs (else 1..N).
    factors
        Factor columns, holding level codes 1..k (consecutive integers).
    responses
        Response columns: the replicates / noise levels of each run.
    sn
        S/N kind (:data:`~taguchi_tune.doe.sn.SN_KINDS`); ``"none"`` analyses the means.
    pool
        ``"none"``, ``"auto"`` or factor names to pool into the error
        (:func:`~taguchi_tune.doe.anova.anova`).
    anova_on
        ``"sn"``: ANOVA and prediction on one value per run (the S/N, or the mean for
        ``"none"``); ``"raw"``: on every observation, the replicates giving the error term.
    level_values
        Physical level values per factor (ascending, one per code) for the interpolation.
    goal
        Direction of the mean for ``sn="none"`` (default ``"max"``).

    Returns
    -------
    TaguchiAnalysis

    Raises
    ------
    InputError
        For unknown columns, bad level codes, invalid data for the S/N kind, bad options.
    """
    check_kind(sn)
    if anova_on not in ("sn", "raw"):
        raise InputError(f"anova_on must be 'sn' or 'raw', not {anova_on!r}")
    if goal not in (None, "min", "max"):
        raise InputError(f"goal must be 'min' or 'max', not {goal!r}")
    if not factors:
        raise InputError("no factor columns to analyse")
    if not responses:
        raise InputError("no response columns to analyse")
    codes = {f: _check_codes(f, c) for f, c in _columns(table, factors).items()}
    ycols = _columns(table, responses)
    try:
        y = np.column_stack([c.astype(float) for c in ycols.values()])
    except (TypeError, ValueError):
        raise InputError("responses must be numbers") from None
    if not np.all(np.isfinite(y)):
        raise InputError("responses must be finite numbers (no missing values)")
    n = y.shape[0]
    if n < 2:
        raise InputError("at least two runs are needed")
    labels = (np.asarray(table["run"]).astype(int).tolist() if "run" in table.keys()
              else list(range(1, n + 1)))
    values: dict[str, tuple[float, ...]] = {}
    for f, vals in (level_values or {}).items():
        if f in codes:
            vv = tuple(float(v) for v in vals)
            if len(vv) != int(codes[f].max()):
                raise InputError(f"{len(vv)} level values for {int(codes[f].max())} levels",
                                 location(column=f))
            values[f] = vv

    sn_vals: npt.NDArray[np.float64] | None = None
    if sn != "none":
        sn_vals = np.asarray([float(sn_ratio(y[i], sn, label=f"run {labels[i]}"))
                              for i in range(n)], dtype=float)
    means = y.mean(axis=1)
    t_mean = response_table(codes, means)
    t_sn = response_table(codes, sn_vals) if sn_vals is not None else None

    # What the ANOVA and the level choice work on (module docstring: choices).
    m_goal: Literal["min", "max"] = mean_goal(sn) or goal or "max"
    if anova_on == "raw":
        table_ = anova(codes, y, pool=pool, on="raw")
        use_sn = t_sn is not None and mean_goal(sn) is None
    else:
        table_ = anova(codes, sn_vals if sn_vals is not None else means, pool=pool,
                       on="sn" if sn_vals is not None else "mean")
        use_sn = t_sn is not None
    select = t_sn if use_sn and t_sn is not None else t_mean
    s_goal: Literal["min", "max"] = "max" if use_sn else m_goal
    levels = preferred_levels(select, s_goal)
    in_model = table_.unpooled
    pred_mean = additive_prediction(t_mean, levels, in_model)
    pred_sn = additive_prediction(t_sn, levels, in_model) if t_sn is not None else None
    ci_of = "mean" if (anova_on == "raw" or pred_sn is None) else "sn"
    centre = pred_mean if ci_of == "mean" else pred_sn
    ci = None
    if table_.error.df > 0 and table_.error.ms is not None and centre is not None:
        h = confidence_halfwidth(table_.error.ms, table_.error.df, table_.n_obs,
                                 sum(table_.rows[f].df for f in in_model))
        ci = (centre - h, centre + h)
    run_levels = [{f: int(codes[f][i]) for f in codes} for i in range(n)]
    in_runs = levels in run_levels
    if sn_vals is not None:
        best = int(np.argmax(sn_vals))
    else:
        best = int(np.argmax(means) if m_goal == "max" else np.argmin(means))
    interp: dict[str, Interpolation] = {}
    for f, vv in values.items():
        if len(vv) == 3 and len(set(vv)) == 3:
            interp[f] = interpolate_peak(vv, select.levels[f], s_goal)
    optimum = Optimum(levels=levels, in_model=in_model, predicted_sn=pred_sn,
                      predicted_mean=pred_mean, ci95=ci, ci95_of=ci_of, in_runs=in_runs,
                      best_run=labels[best], interpolated=interp)
    notes = _notes(optimum, run_levels[best], table_, codes, interp)
    runs = tuple(
        RunResult(run=labels[i], levels=run_levels[i], y=tuple(float(v) for v in y[i]),
                  mean=float(means[i]), sn=float(sn_vals[i]) if sn_vals is not None else None)
        for i in range(n)
    )
    return TaguchiAnalysis(
        sn_type=sn, factors=tuple(codes), responses=tuple(ycols), runs=runs,
        response_table={"sn": t_sn, "mean": t_mean}, anova=table_, optimum=optimum,
        notes=tuple(notes), level_values=values,
    )


def _notes(opt: Optimum, best_levels: Mapping[str, int], table: AnovaTable,
           codes: Mapping[str, npt.NDArray[np.int_]],
           interp: Mapping[str, Interpolation]) -> list[str]:
    notes: list[str] = []
    if not opt.in_runs:
        notes.append(
            f"The predicted optimum {_combo(opt.levels)} was not among the runs; the best run "
            f"is {opt.best_run} ({_combo(best_levels)}). Run a confirmation experiment at the "
            "optimum before adopting it.")
    elif dict(best_levels) != dict(opt.levels):
        notes.append(f"The predicted optimum {_combo(opt.levels)} was among the runs but is not "
                     f"the best run ({opt.best_run}); confirm it with a repeat run.")
    else:
        notes.append(f"The predicted optimum {_combo(opt.levels)} is the best run "
                     f"({opt.best_run}); a repeat run confirms it.")
    if table.error.df == 0:
        notes.append("The design is saturated (error df 0): F, p and the confidence interval "
                     "need pooling (pool='auto' or named factors) or replicates (anova 'raw').")
    if not is_orthogonal(codes):
        notes.append("The factor columns are not orthogonal: the sums of squares are not "
                     "additive and the error term is only the remainder.")
    for f, it in interp.items():
        if it.status == "beyond_range":
            notes.append(f"{f}: the parabola through the level means peaks outside the levels "
                         f"(at {it.vertex:.4g}); move the level window towards {it.value:.4g}.")
        elif it.status == "peak":
            notes.append(f"{f}: the parabola through the level means peaks at {it.value:.4g}.")
    return notes


def format_analysis(result: TaguchiAnalysis) -> str:
    """Render a :class:`TaguchiAnalysis` as the text report printed by ``taguchi-tune analyze``.

    The run table with S/N, the response tables in Minitab's layout ("Response Table for
    Signal to Noise Ratios" / "Response Table for Means"), the ANOVA table, the optimum with
    its prediction and confidence interval, and the notes.
    """
    has_sn = result.response_table["sn"] is not None
    head = f"{'Run':>4}  " + " ".join(f"{f:>5}" for f in result.factors)
    head += "".join(f"{r:>10}" for r in result.responses) + f"{'Mean':>11}"
    head += f"{'S/N (dB)':>10}" if has_sn else ""
    lines = [f"Taguchi analysis: {sn_label(result.sn_type)}", "", head]
    for r in result.runs:
        row = f"{r.run:>4}  " + " ".join(f"{r.levels[f]:>5d}" for f in result.factors)
        row += "".join(f"{v:>10.5g}" for v in r.y) + f"{r.mean:>11.5g}"
        row += f"{r.sn:>10.2f}" if r.sn is not None else ""
        lines.append(row)
    t_sn = result.response_table["sn"]
    if t_sn is not None:
        lines += ["", t_sn.to_text("Response Table for Signal to Noise Ratios",
                                   sn_label(result.sn_type), fmt=".2f")]
    t_mean = result.response_table["mean"]
    if t_mean is not None:
        lines += ["", t_mean.to_text("Response Table for Means", fmt=".5g")]
    lines += ["", result.anova.to_text(), f"Pooling rule: {result.pooling_rule}"]
    opt = result.optimum
    lines += ["", "Optimum (additive model over " + (", ".join(opt.in_model)) + ")",
              "  levels: " + _combo(opt.levels)]
    if result.level_values:
        lines.append("  values: " + ", ".join(
            f"{f}={result.level_values[f][c - 1]:g}" for f, c in opt.levels.items()
            if f in result.level_values))
    ci = (f"  95% CI [{opt.ci95[0]:.5g}, {opt.ci95[1]:.5g}] ({opt.ci95_of})"
          if opt.ci95 is not None else "  (no confidence interval: error df 0)")
    if opt.predicted_sn is not None:
        lines.append(f"  predicted S/N: {opt.predicted_sn:.2f} dB")
    lines.append(f"  predicted mean: {opt.predicted_mean:.5g}")
    lines.append(ci)
    lines.append(f"  among the runs: {'yes' if opt.in_runs else 'no'};  best run: {opt.best_run}")
    for f, it in opt.interpolated.items():
        lines.append(f"  interpolated {f}: {it.value:.5g} ({it.status})")
    if result.notes:
        lines += ["", "Notes:"] + [f"- {note}" for note in result.notes]
    return "\n".join(lines)
