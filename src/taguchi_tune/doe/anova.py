"""Analysis of variance of an orthogonal-array experiment, with pooling.

The factor sums of squares are computed from the level means, as in Taguchi's and Roy's
hand calculation (Roy 2010, *A Primer on the Taguchi Method*, 2nd ed., Ch. 6; Yang & El-Haik
2003, *Design for Six Sigma*, Sec. 13.4)::

    SS_F = sum_j  n_j * (mean_j - grand_mean)^2,     df_F = k_F - 1

where ``n_j`` is the number of observations at level ``j``. On an orthogonal array these are
the sequential (= adjusted) sums of squares of a main-effects linear model. The error term is
the remainder ``SS_total - sum SS_F`` with ``N - 1 - sum df_F`` degrees of freedom: the
unassigned columns when the analysis is on one value per run (the S/N ratios), plus the
replicate / noise variation when it is on the raw observations.

Percent contribution is ``100 SS / SS_total``; the pure percent (Roy's ``P``) is
``100 (SS - df Ve) / SS_total``, the error row taking the remainder, only when ``df_e > 0``.

Pooling moves a factor's SS and df into the error term (Roy 2010, Ch. 6, "pooling"). The
automatic rule (:data:`AUTO_POOLING_RULE`) follows Taguchi's guideline of pooling the weakest
factors until the error has about half of the total degrees of freedom.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from taguchi_tune.errors import InputError, location

__all__ = ["AUTO_POOLING_RULE", "AnovaRow", "AnovaTable", "anova", "f_sf", "is_orthogonal"]


def f_sf(x: float, dfn: float, dfd: float) -> float:
    """The F distribution's survival function ``P(F(dfn, dfd) > x)``: the ANOVA's p-value.

    The value of ``scipy.stats.f.sf`` (the same ``scipy.special.fdtrc`` inside, with its edge
    cases: NaN for a non-positive df or a NaN ``x``, 1 at or below 0, 0 at infinity), without
    importing ``scipy.stats``, which costs about half a second of CPU at every start of the
    command line (docs/benchmarks.md, "Outside the kernel").

    Parameters
    ----------
    x
        The F ratio ``MS_factor / Ve``.
    dfn, dfd
        Degrees of freedom of the factor and of the error term.

    Returns
    -------
    float
        The p-value (NaN where the F distribution is undefined).
    """
    from scipy.special import fdtrc  # lazily: only an analysis needs it

    if not (dfn > 0 and dfd > 0) or math.isnan(x):
        return math.nan
    if x <= 0:
        return 1.0
    if math.isinf(x):
        return 0.0
    return float(fdtrc(dfn, dfd, x))


#: The automatic pooling rule, as stated in the JSON output (``"pooling_rule"``).
AUTO_POOLING_RULE = (
    "auto: pool the factors with the smallest sums of squares, one at a time, while the error "
    "term has fewer than half of the total degrees of freedom; never pool a factor whose "
    "percent contribution is 10 % or more, and always keep at least one factor unpooled"
)

_AUTO_MAX_PERCENT = 10.0


@dataclass(frozen=True)
class AnovaRow:
    """One source of variation. ``f``, ``p`` and ``pure_percent`` are None where undefined."""

    df: int
    ss: float
    ms: float | None
    f: float | None
    p: float | None
    percent: float
    pure_percent: float | None
    pooled: bool = False

    def to_dict(self) -> dict[str, object]:
        """JSON form of the row (docs/design.md Sec. 5)."""
        return {
            "df": self.df,
            "ss": self.ss,
            "ms": self.ms,
            "f": self.f,
            "p": self.p,
            "percent": self.percent,
            "pure_percent": self.pure_percent,
            "pooled": self.pooled,
        }


@dataclass(frozen=True)
class AnovaTable:
    """ANOVA result: factor rows (pooled ones marked), the error and the total.

    Attributes
    ----------
    on
        ``"sn"`` (one S/N per run), ``"mean"`` (one mean per run, no S/N) or ``"raw"``
        (every observation).
    rows
        Factor name -> :class:`AnovaRow`, in factor order.
    error, total
        The error row (residual plus pooled factors) and the total row.
    pooled
        Names of the pooled factors.
    pooling_rule
        ``"none"``, ``"named: A, B"`` or :data:`AUTO_POOLING_RULE`.
    n_obs
        Number of values analysed (runs, or runs x replicates for ``"raw"``).
    """

    on: str
    rows: Mapping[str, AnovaRow]
    error: AnovaRow
    total: AnovaRow
    pooled: tuple[str, ...]
    pooling_rule: str
    n_obs: int

    @property
    def unpooled(self) -> tuple[str, ...]:
        """Factors kept in the model (those that enter the prediction)."""
        return tuple(f for f, r in self.rows.items() if not r.pooled)

    def to_dict(self) -> dict[str, object]:
        """JSON form: ``{"on", "rows": {F..., "error", "total"}, "pooled"}``."""
        rows: dict[str, object] = {f: r.to_dict() for f, r in self.rows.items()}
        rows["error"] = self.error.to_dict()
        rows["total"] = self.total.to_dict()
        return {"on": self.on, "rows": rows, "pooled": list(self.pooled)}

    def to_text(self) -> str:
        """Render as a table: Source, DF, SS, MS, F, P, % and pure %."""

        def num(x: float | None, fmt: str) -> str:
            return "" if x is None else format(x, fmt)

        head = f"{'Source':<12}{'DF':>4}{'SS':>13}{'MS':>13}{'F':>9}{'P':>8}{'%':>8}{'pure %':>8}"
        what = {"sn": "S/N ratios", "raw": "raw data", "mean": "run means"}.get(self.on, self.on)
        lines = [f"Analysis of Variance ({what})"]
        lines += ["", head]
        items = [(f, r) for f, r in self.rows.items()] + [("Error", self.error)]
        items.append(("Total", self.total))
        for name, r in items:
            label = f"({name})" if r.pooled else name
            lines.append(
                f"{label:<12}{r.df:>4}{r.ss:>13.6g}{num(r.ms, '.6g'):>13}{num(r.f, '.2f'):>9}"
                f"{num(r.p, '.3f'):>8}{r.percent:>8.2f}{num(r.pure_percent, '.2f'):>8}"
            )
        if self.pooled:
            lines.append(f"(pooled into error: {', '.join(self.pooled)})")
        return "\n".join(lines)


def is_orthogonal(codes: Mapping[str, Sequence[int] | npt.NDArray[np.int_]]) -> bool:
    """Whether every pair of factor columns is balanced (strength-2 orthogonal, in the sense
    that each level pair occurs ``n_a n_b / N`` times). Only then are the level-mean sums of
    squares additive, so that factors + error = total is a decomposition."""
    cols = {f: np.asarray(c, dtype=int) for f, c in codes.items()}
    names = list(cols)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            ka, kb = int(cols[a].max()), int(cols[b].max())
            counts = np.zeros((ka, kb))
            np.add.at(counts, (cols[a] - 1, cols[b] - 1), 1)
            expected = np.outer(counts.sum(1), counts.sum(0)) / cols[a].size
            if not np.allclose(counts, expected):
                return False
    return True


def _factor_ss(c: npt.NDArray[np.int_], v: npt.NDArray[np.float64], grand: float) -> float:
    ss = 0.0
    for j in np.unique(c):
        sel = v[c == j]
        ss += sel.size * (float(sel.mean()) - grand) ** 2
    return ss


def _auto_pool(ss: Mapping[str, float], df: Mapping[str, int], df_e: int, df_t: int,
               ss_t: float) -> list[str]:
    pooled: list[str] = []
    for name in sorted(ss, key=lambda f: ss[f]):
        if df_e * 2 >= df_t or len(pooled) == len(ss) - 1:
            break
        if ss_t > 0 and 100.0 * ss[name] / ss_t >= _AUTO_MAX_PERCENT:
            break
        pooled.append(name)
        df_e += df[name]
    return pooled


def anova(
    codes: Mapping[str, Sequence[int] | npt.NDArray[np.int_]],
    values: npt.ArrayLike,
    pool: str | Sequence[str] = "none",
    on: str = "sn",
) -> AnovaTable:
    """ANOVA of main effects on one value per run or on all observations.

    Parameters
    ----------
    codes
        Factor name -> level code (1..k) of each run.
    values
        Shape ``(runs,)`` (e.g. S/N ratios) or ``(runs, replicates)`` (raw observations;
        every observation then counts, and each run's code is repeated for its replicates).
    pool
        ``"none"``, ``"auto"`` (:data:`AUTO_POOLING_RULE`) or a sequence of factor names.
    on
        Label of what is analysed, ``"sn"``, ``"mean"`` or ``"raw"`` (stored in the result).

    Returns
    -------
    AnovaTable
        The table; F, p and the pure percentages are None where the error has no df.

    Raises
    ------
    InputError
        If a named factor to pool is unknown or every factor would be pooled.
    """
    v2 = np.asarray(values, dtype=float)
    if v2.ndim == 1:
        v2 = v2[:, None]
    reps = v2.shape[1]
    v = v2.reshape(-1)
    grand = float(v.mean())
    ss_t = float(np.sum((v - grand) ** 2))
    df_t = v.size - 1
    ss: dict[str, float] = {}
    df: dict[str, int] = {}
    for name, col in codes.items():
        c = np.repeat(np.asarray(col, dtype=int), reps)
        ss[name] = _factor_ss(c, v, grand)
        df[name] = int(np.unique(c).size) - 1
    resid_df = df_t - sum(df.values())
    if resid_df < 0:
        raise InputError(
            f"the design has {df_t} degrees of freedom but the factors need {sum(df.values())}"
        )
    # Round-off can make the remainder a tiny negative number on a saturated design.
    resid_ss = max(ss_t - sum(ss.values()), 0.0)

    if isinstance(pool, str) and pool == "none":
        pooled: list[str] = []
        rule = "none"
    elif isinstance(pool, str) and pool == "auto":
        pooled = _auto_pool(ss, df, resid_df, df_t, ss_t)
        rule = AUTO_POOLING_RULE
    else:
        names = [pool] if isinstance(pool, str) else list(pool)
        for name in names:
            if name not in ss:
                raise InputError(
                    f"cannot pool unknown factor {name!r}; factors are {', '.join(ss)}",
                    location(key="pool"),
                )
        pooled = [f for f in ss if f in names]
        rule = "named: " + ", ".join(pooled)
    if pooled and len(pooled) == len(ss):
        raise InputError("cannot pool every factor: at least one must stay in the model")

    df_e = resid_df + sum(df[f] for f in pooled)
    ss_e = resid_ss + sum(ss[f] for f in pooled)
    ve = ss_e / df_e if df_e > 0 else None

    def pct(x: float) -> float:
        return 100.0 * x / ss_t if ss_t > 0 else 0.0

    rows: dict[str, AnovaRow] = {}
    pure_sum = 0.0
    for name in ss:
        ms = ss[name] / df[name] if df[name] > 0 else 0.0
        if name in pooled:
            rows[name] = AnovaRow(df[name], ss[name], ms, None, None, pct(ss[name]), None, True)
            continue
        f_val = p_val = pure = None
        if ve is not None and df_e > 0:
            pure = pct(ss[name] - df[name] * ve)
            pure_sum += pure
            if ve > 0:
                f_val = ms / ve
                p_val = f_sf(f_val, df[name], df_e)
        rows[name] = AnovaRow(df[name], ss[name], ms, f_val, p_val, pct(ss[name]), pure)
    error = AnovaRow(
        df_e, ss_e, ve, None, None, pct(ss_e), (100.0 - pure_sum) if ve is not None else None
    )
    total = AnovaRow(df_t, ss_t, None, None, None, 100.0 if ss_t > 0 else 0.0,
                     100.0 if ve is not None else None)
    return AnovaTable(
        on=on,
        rows=rows,
        error=error,
        total=total,
        pooled=tuple(pooled),
        pooling_rule=rule,
        n_obs=int(v.size),
    )
