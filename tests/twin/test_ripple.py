"""The position-periodic disturbance (docs/twin.md §2, §4): a store simulated with a known one
gives its period back, and the smooth family fits it visibly worse.

(The harmonics' coefficients are not checked: fitted after the smooth parameters and without
refitting those, they come back biased on this short stroke; docs/twin.md says so.)"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from twin_stores import TRUE_MODEL, write_store

from taguchi_tune import fit_twin
from taguchi_tune.errors import InputError
from taguchi_tune.twin.model import TwinModel

PERIOD = 1.25  # mm: the disturbance repeats every 1.25 mm of travel
# Per harmonic (a, b, c, d): a load-like part (a, b) and a friction-like part that follows the
# direction of motion (c, d), as speeds in mm/s (velocity mode).
RIPPLE = (0.6, -0.3, 0.4, 0.2, 0.0, 0.25, -0.2, 0.0)


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_store(tmp_path_factory.mktemp("ripple") / "r.sqlite",
                       model=TRUE_MODEL.with_ripple(PERIOD, RIPPLE))


def test_the_fit_finds_the_period_of_a_known_disturbance(store: Path) -> None:
    twin = fit_twin(store, harmonics=2)
    smooth = fit_twin(store, harmonics=0)
    assert twin.ok, twin.quality.reason
    assert twin.quality.ripple["kept"] == 1.0
    # The 5 mm stroke holds four periods: the scan resolves the period to a few percent.
    assert twin.model.period == pytest.approx(PERIOD, rel=0.05)
    assert twin.quality.nrmse_median < 0.7 * smooth.quality.nrmse_median


def test_a_declared_period_is_used_and_fits(store: Path) -> None:
    twin = fit_twin(store, harmonics=2, period=PERIOD)
    smooth = fit_twin(store, harmonics=0)
    assert twin.model.period == PERIOD and twin.quality.ripple["kept"] == 1.0
    assert np.isnan(twin.quality.ripple["explained"])  # no scan ran
    assert twin.quality.nrmse_median < 0.7 * smooth.quality.nrmse_median


def test_a_disturbance_that_does_not_fit_the_family_is_refused() -> None:
    with pytest.raises(InputError, match="harmonics"):
        TwinModel(period=1.0, ripple=(1.0, 2.0, 3.0))
    with pytest.raises(InputError, match="period"):
        TwinModel(period=-1.0)
