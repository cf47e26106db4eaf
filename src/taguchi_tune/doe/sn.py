"""Signal-to-noise ratios of the static Taguchi characteristics.

The paper (Lee & Kim 2000, Section 4, the equation after Table 3) uses the smaller-the-better
ratio ``eta = -10 log10((1/n) sum y^2)`` over the three feedrate (noise) levels of each run. The
other static ratios follow Phadke (1989), *Quality Engineering Using Robust Design*, Ch. 5, and
the formulas of Minitab's "Analyze Taguchi Design":

=============== ===================================================== ==========================
kind            formula                                               valid data
=============== ===================================================== ==========================
``smaller``     ``-10 log10(mean(y^2))``                              every y >= 0, not all 0
``larger``      ``-10 log10(mean(1 / y^2))``                          every y > 0
``nominal``     ``10 log10(ybar^2 / s^2)`` (type II)                  n >= 2, s > 0, ybar != 0
``nominal1``    ``-10 log10(s^2)`` (type I, "signed target")          n >= 2, s > 0
``nominal_adj`` ``10 log10((ybar^2 - s^2/n) / s^2)`` (Phadke's form)  n >= 2, s > 0, ybar^2 > s^2/n
``none``        no ratio: the analysis uses the run means only        -
=============== ===================================================== ==========================

``s^2`` is the sample variance (``n - 1`` in the denominator). Data that would give an
infinite or undefined ratio raise :class:`~taguchi_tune.errors.InputError`, never a NaN.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt

from taguchi_tune.errors import InputError, warn_extreme

__all__ = ["SN_KINDS", "TUNING_SN_KINDS", "SNKind", "check_kind", "mean_goal", "sn_label",
           "sn_ratio"]

SNKind = Literal["smaller", "larger", "nominal", "nominal1", "nominal_adj", "none"]

#: The S/N kinds understood by :func:`sn_ratio` and the analysis (``none``: means only).
SN_KINDS: tuple[str, ...] = ("smaller", "larger", "nominal", "nominal1", "nominal_adj", "none")

#: The kinds a campaign can tune with (``[quality] sn``): every S/N kind (``none`` has none).
TUNING_SN_KINDS: tuple[str, ...] = tuple(k for k in SN_KINDS if k != "none")

_LABELS = {
    "smaller": "Smaller is better",
    "larger": "Larger is better",
    "nominal": "Nominal is best (10*Log10(Ybar**2/s**2))",
    "nominal1": "Nominal is best (-10*Log10(s**2))",
    "nominal_adj": "Nominal is best (adjusted, 10*Log10((Ybar**2-s**2/n)/s**2))",
    "none": "Means only (no S/N ratio)",
}


def check_kind(kind: str) -> str:
    """Return ``kind`` if it is one of :data:`SN_KINDS`, else raise :class:`InputError`."""
    if kind not in SN_KINDS:
        raise InputError(f"unknown S/N kind {kind!r}; choose one of {', '.join(SN_KINDS)}")
    return kind


def sn_label(kind: str) -> str:
    """Human-readable name of an S/N kind, as Minitab prints it under the response table."""
    return _LABELS[check_kind(kind)]


def mean_goal(kind: str) -> Literal["min", "max"] | None:
    """Direction in which the *mean* should move for ``kind``.

    Smaller-the-better wants a small mean, larger-the-better a large one; the nominal kinds
    and ``none`` have no direction of their own (the nominal mean is brought to target with an
    adjustment factor, Phadke 1989 Sec. 5.3, the two-step optimisation).
    """
    check_kind(kind)
    if kind == "smaller":
        return "min"
    if kind == "larger":
        return "max"
    return None


#: An S/N beyond this many dB (a ratio of 1e10 between the signal and the noise) is legal but
#: extreme: with measured data it means a spread at the limit of double precision or a wrong
#: unit, and its level means would swamp every other run's.
EXTREME_SN_DB = 200.0


def _one_row(y: npt.NDArray[np.float64], kind: str, where: str) -> float:
    sn = _row_ratio(y, kind, where)
    if abs(sn) > EXTREME_SN_DB:
        warn_extreme(f"{where}S/N {sn:.1f} dB is extreme (beyond +-{EXTREME_SN_DB:g} dB: a "
                     "spread at the limit of the numbers' precision, or a wrong unit)")
    return sn


def _row_ratio(y: npt.NDArray[np.float64], kind: str, where: str) -> float:
    n = y.size
    if n == 0:
        raise InputError(f"{where}no observations to compute an S/N ratio from")
    if not np.all(np.isfinite(y)):
        raise InputError(f"{where}observations must be finite numbers")
    if kind == "smaller":
        if np.any(y < 0):
            raise InputError(f"{where}smaller-the-better S/N needs every observation >= 0 "
                             f"(got {float(y[np.argmax(y < 0)]):g}); for a signed response use "
                             "nominal1")
        msq = float(np.mean(y**2))
        if msq == 0.0:
            raise InputError(
                f"{where}all observations are 0: the smaller-the-better S/N would be +infinity"
            )
        return -10.0 * float(np.log10(msq))
    if kind == "larger":
        if np.any(y <= 0):
            raise InputError(f"{where}larger-the-better S/N needs every observation > 0")
        return -10.0 * float(np.log10(np.mean(1.0 / y**2)))
    # The nominal-the-best kinds need a sample variance.
    if n < 2:
        raise InputError(
            f"{where}nominal-the-best S/N needs at least 2 replicates or noise levels per run"
        )
    s2 = float(np.var(y, ddof=1))
    # Equal values, not s2 == 0: the mean of three 0.1s is 0.1 + 2e-17, so their computed
    # variance is 1e-33 and the S/N a meaningless 315 dB; identical replicates have no S/N.
    if s2 == 0.0 or bool(np.all(y == y.flat[0])):
        raise InputError(f"{where}the replicates are identical (s = 0): the S/N is infinite")
    ybar = float(np.mean(y))
    if kind == "nominal1":
        return -10.0 * float(np.log10(s2))
    if kind == "nominal":
        if ybar == 0.0:
            raise InputError(f"{where}the mean is 0: the nominal-the-best S/N is -infinity")
        return 10.0 * float(np.log10(ybar**2 / s2))
    # nominal_adj: Phadke's unbiased estimate of ybar^2 / s^2.
    num = ybar**2 - s2 / n
    if num <= 0.0:
        raise InputError(
            f"{where}ybar^2 <= s^2/n: the adjusted nominal-the-best S/N is undefined"
        )
    return 10.0 * float(np.log10(num / s2))


def sn_ratio(y: npt.ArrayLike, kind: str = "smaller", *,
             label: str | None = None) -> float | npt.NDArray[np.float64]:
    """Signal-to-noise ratio(s) in dB.

    Parameters
    ----------
    y
        Observations: a 1-D sequence (the replicates / noise levels of one run) or a 2-D array
        with one row per run and the replicates along the last axis.
    kind
        One of ``"smaller"`` (the paper's Sec. 4 equation), ``"larger"``, ``"nominal"``
        (type II), ``"nominal1"`` (type I), ``"nominal_adj"`` (Phadke's adjusted form).
        ``"none"`` has no ratio and is refused here; the analysis then uses the means.
    label
        What 1-D input is, for messages (``"run 3"``); 2-D input names its rows.

    Returns
    -------
    float or numpy.ndarray
        One ratio for 1-D input, an array of one ratio per row for 2-D input.

    Raises
    ------
    InputError
        For an unknown kind or data that would give an infinite or undefined ratio (a
        negative y or all zeros for smaller-the-better, ``y <= 0`` for larger-the-better, a
        single replicate or ``s = 0`` for nominal-the-best); the message names the row.

    Warns
    -----
    ExtremeValueWarning
        For a ratio beyond :data:`EXTREME_SN_DB` (legal, but a wrong unit or a spread at the
        limit of precision far more often than a real result).
    """
    check_kind(kind)
    if kind == "none":
        raise InputError("S/N kind 'none' has no ratio: the analysis uses the run means")
    arr = np.asarray(y, dtype=float)
    if arr.ndim == 1:
        return _one_row(arr, kind, f"{label}: " if label else "")
    if arr.ndim != 2:
        raise InputError(f"observations must be 1-D or 2-D, got {arr.ndim}-D")
    return np.array([_one_row(arr[i], kind, f"row {i + 1}: ") for i in range(arr.shape[0])],
                    dtype=float)
