"""The trip penalty: one rule for every strategy and every measurement (docs/campaigns.md).

A tripped or failed experiment has no response, yet the S/N of its gain set must be defined,
finite and worse than anything that held the axis: a drive that trips is the worst outcome.
So each missing response counts as :data:`PENALTY_FACTOR` times the worst response measured in
its *reference* — larger-the-better: the smallest one divided by it — and the S/N is computed
on those values (Lee & Kim 2000 measure every run; the penalty is this project's rule, said
wherever a penalised S/N is shown):

* a stage of the Taguchi strategy: the stage's own responses of that axis (every row, every
  noise level), so its response table steers away from the gains that tripped;
* its confirmation: the stage it confirms and the confirmation's own responses;
* a baseline (a study's starting gains): its own responses at the other noise levels;
* a peer strategy: every response of that axis measured so far in the study.

For the smaller- and larger-the-better ratios, one of ``n`` noise levels missing makes the mean
square at least ``100 / n`` times the reference's worst squared (its inverse for larger), so with
three levels a penalised gain set scores at least 15 dB below any gain set that held the axis at
every level within the same reference. With nothing measured there is nothing to scale a
penalty to: :func:`penalise` refuses (the engine stops the campaign before that happens).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from taguchi_tune.doe.sn import mean_goal

__all__ = ["PENALTY_FACTOR", "penalise", "penalty_value"]

#: A missing response counts as this many times the worst measured response of its reference
#: (divided by it for larger-the-better).
PENALTY_FACTOR = 10.0


def penalty_value(reference: Sequence[float] | np.ndarray, sn: str) -> float:
    """The value a missing response counts as, given the measured ``reference`` responses.

    Parameters
    ----------
    reference
        Measured responses (NaN entries are ignored).
    sn
        The S/N type (docs/doe.md): ``"larger"`` takes the smallest magnitude divided by
        :data:`PENALTY_FACTOR`, every other type the largest magnitude times it.

    Raises
    ------
    ValueError
        When ``reference`` holds no measured (finite) value.
    """
    ref = np.abs(np.asarray(reference, dtype=float).ravel())
    ref = ref[np.isfinite(ref)]
    if ref.size == 0:
        raise ValueError("nothing was measured: no response to scale the trip penalty to")
    if mean_goal(sn) == "max":  # larger-the-better
        return float(ref.min()) / PENALTY_FACTOR
    return PENALTY_FACTOR * float(ref.max())


def penalise(values: Sequence[float] | np.ndarray, sn: str,
             reference: Sequence[float] | np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """``values`` with every missing (NaN) response replaced by the penalty, and how many.

    Parameters
    ----------
    values
        Responses, any shape; NaN where an experiment tripped or failed.
    sn
        The S/N type (see :func:`penalty_value`).
    reference
        The measured responses the penalty is scaled to; default ``values`` themselves.

    Raises
    ------
    ValueError
        When something is missing and the reference holds no measured value.
    """
    arr = np.array(values, dtype=float)
    missing = ~np.isfinite(arr)
    if missing.any():
        arr[missing] = penalty_value(arr if reference is None else reference, sn)
    return arr, int(missing.sum())
