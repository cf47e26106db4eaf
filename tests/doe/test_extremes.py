"""Legal but extreme numbers: the analysis gives the same answer in any units, never a crash."""

from __future__ import annotations

import pytest

from taguchi_tune.doe.optimum import interpolate_peak


@pytest.mark.parametrize("unit", [1e-9, 1.0, 1e9, 1e150, 1e290])
def test_interpolation_is_unit_free(unit: float) -> None:
    # The parabola through (40, 1), (70, 3), (100, 2) peaks at 75; in any unit the same.
    result = interpolate_peak([40 * unit, 70 * unit, 100 * unit], [1.0, 3.0, 2.0], "max")
    assert result.status == "peak"
    assert result.value == pytest.approx(75 * unit, rel=1e-9)
    assert result.predicted == pytest.approx(3.0416666666666665, rel=1e-9)


def test_interpolation_edges_and_lines() -> None:
    assert interpolate_peak([1e9, 2e9, 3e9], [1.0, 2.0, 3.0], "max").value == 3e9
    assert interpolate_peak([1e9, 2e9, 3e9], [1.0, 2.0, 3.0], "min").value == 1e9
    beyond = interpolate_peak([0.0, 1.0, 2.0], [1.0, 2.0, 2.5], "max")
    assert beyond.status == "beyond_range" and beyond.value == 2.0
