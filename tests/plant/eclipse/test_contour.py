"""The contour error's distance search: the nearest segment of the commanded nose path in a
window around each sample, pruned by bounding boxes, gives exactly the distance of trying
every segment of the window (a plain scan, written here in numpy), to the last bit."""

from __future__ import annotations

import numpy as np
import pytest

from taguchi_tune.plant.eclipse import MachineModel
from taguchi_tune.plant.eclipse._contour import distance_to_polyline


def _every_segment(points: np.ndarray, polyline: np.ndarray, centre: np.ndarray,
                   window: int) -> np.ndarray:
    """Distance to the nearest segment starting within ``window`` vertices of the centre,
    every segment tried (the point's projection clamped to the segment)."""
    m = polyline.shape[0]
    out = np.empty(points.shape[0])
    for i, p in enumerate(points):
        lo = min(max(centre[i] - window, 0), max(m - 2, 0))
        hi = min(max(centre[i] + window, 0), max(m - 2, 0))
        s = np.arange(lo, hi + 1)
        a = polyline[s]
        b = polyline[np.minimum(s + 1, m - 1)] - a
        q = p - a
        denom = b[:, 0] * b[:, 0] + b[:, 1] * b[:, 1] + b[:, 2] * b[:, 2]
        dot = q[:, 0] * b[:, 0] + q[:, 1] * b[:, 1] + q[:, 2] * b[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(denom > 0.0, np.minimum(np.maximum(dot / denom, 0.0), 1.0), 0.0)
        d = q - t[:, None] * b
        d2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]
        out[i] = np.sqrt(d2.min()) if d2.size else np.inf
    return out


@pytest.mark.parametrize("feedrate", [0.6, 2.4])
@pytest.mark.parametrize("offset_mm", [0.0, 1e-9, 1e-4, 0.05, 3.0])
def test_the_machining_path_bit_for_bit(feedrate: float, offset_mm: float) -> None:
    # Noses on the path, a hair off it, a following error off it and far off it (where the
    # pruning keeps most blocks): every distance as the plain scan gives it.
    path = MachineModel().path(feedrate)
    poly = np.ascontiguousarray(path.poses[:, :3])
    centre = np.arange(0, poly.shape[0], 7, dtype=np.int64)
    rng = np.random.default_rng(int(feedrate * 10) + int(offset_mm * 1e9) % 1000)
    points = poly[centre] + rng.normal(0.0, offset_mm, (centre.size, 3)) if offset_mm else \
        poly[np.minimum(centre + 3, poly.shape[0] - 1)]
    for window in (300, 20):
        got = distance_to_polyline(points, poly, centre, window)
        want = _every_segment(points, poly, centre, window)
        assert got.view(np.int64).tolist() == want.view(np.int64).tolist()


def test_random_polylines_with_repeated_vertices_bit_for_bit() -> None:
    # Zero-length segments (a vertex repeated), one- and two-vertex polylines, centres off
    # either end, empty and whole-path windows.
    rng = np.random.default_rng(7)
    for _ in range(400):
        m = int(rng.integers(1, 90))
        poly = rng.normal(0.0, 1.0, (m, 3)).cumsum(axis=0)
        if m > 2:
            rep = rng.integers(1, m, m // 3)
            poly[rep] = poly[rep - 1]
        n = int(rng.integers(1, 30))
        points = rng.normal(0.0, 2.0, (n, 3)) + poly[rng.integers(0, m, n)]
        centre = rng.integers(-5, m + 5, n).astype(np.int64)
        window = int(rng.integers(0, 60))
        got = distance_to_polyline(points, poly, centre, window)
        want = _every_segment(points, poly, centre, window)
        assert got.view(np.int64).tolist() == want.view(np.int64).tolist()
