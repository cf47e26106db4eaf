"""The tool-tip contour error: how far the actual spindle nose is from the commanded path.

The actual nose is the forward kinematics (least squares over the eight actuated joints, the
over-actuated axes' disagreements averaged out) of the measured joint positions; its contour
error is the distance to the nearest point of the commanded nose path (the polyline of the
commanded samples), i.e. the error normal to the path, not the lag along it (docs/eclipse-model.md).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from taguchi_tune.plant.eclipse._forward import forward_nose
from taguchi_tune.plant.eclipse._geometry import EclipseGeometry
from taguchi_tune.plant.eclipse._path import JointPath

__all__ = ["contour_error_mm", "distance_to_polyline"]


#: Segments per bounding box of the distance search.
_BLOCK = 16
#: Slack (mm) of the bounding-box test: far above the rounding of a squared distance at the
#: machine's coordinates (hundreds of mm, ~1e-13 mm), far below a contour error.
_SLACK_MM = 1e-6


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _segment_d2(px: float, py: float, pz: float, polyline: NDArray[np.float64], s: int,
                m: int) -> float:
    """Squared distance from ``p`` to segment ``s`` of the polyline (``m`` vertices)."""
    e = min(s + 1, m - 1)
    ax, ay, az = polyline[s, 0], polyline[s, 1], polyline[s, 2]
    bx, by, bz = polyline[e, 0] - ax, polyline[e, 1] - ay, polyline[e, 2] - az
    qx, qy, qz = px - ax, py - ay, pz - az
    denom = bx * bx + by * by + bz * bz
    t = 0.0
    if denom > 0.0:
        t = min(max((qx * bx + qy * by + qz * bz) / denom, 0.0), 1.0)
    dx, dy, dz = qx - t * bx, qy - t * by, qz - t * bz
    return dx * dx + dy * dy + dz * dz


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _block_d2(px: float, py: float, pz: float, polyline: NDArray[np.float64], m: int, lo: int,
              hi: int, k: int, best: float) -> float:
    """The smaller of ``best`` and the squared distance to the segments of block ``k`` within
    the window ``lo..hi``."""
    for s in range(max(lo, k * _BLOCK), min(hi, (k + 1) * _BLOCK - 1) + 1):
        d2 = _segment_d2(px, py, pz, polyline, s, m)
        if d2 < best:
            best = d2
    return best


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _window_distance(
    points: NDArray[np.float64], polyline: NDArray[np.float64], centre: NDArray[np.int64],
    window: int,
) -> NDArray[np.float64]:
    n = points.shape[0]
    m = polyline.shape[0]
    # Bounding boxes of blocks of segments: a block whose box lies farther from the point
    # than the best segment found so far (plus a slack far above rounding) cannot hold the
    # nearest segment and is skipped. The minimum is exact: the same distance as trying
    # every segment of the window, in a seventh of the time (the nearest segment lies in the
    # centre's block or beside it).
    n_seg = max(m - 1, 1)
    n_blk = (n_seg + _BLOCK - 1) // _BLOCK
    box = np.empty((n_blk, 6))
    for k in range(n_blk):
        for d in range(3):
            box[k, d] = np.inf
            box[k, 3 + d] = -np.inf
        for s in range(k * _BLOCK, min((k + 1) * _BLOCK, n_seg)):
            for v in (s, min(s + 1, m - 1)):
                for d in range(3):
                    box[k, d] = min(box[k, d], polyline[v, d])
                    box[k, 3 + d] = max(box[k, 3 + d], polyline[v, d])
    out = np.empty(n)
    for i in range(n):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        lo = min(max(centre[i] - window, 0), max(m - 2, 0))
        hi = min(max(centre[i] + window, 0), max(m - 2, 0))
        first = min(max(centre[i], lo), hi) // _BLOCK  # the centre's block, searched first
        best = _block_d2(px, py, pz, polyline, m, lo, hi, first, np.inf)
        for k in range(lo // _BLOCK, hi // _BLOCK + 1):
            if k == first:
                continue
            gx = max(box[k, 0] - px, 0.0, px - box[k, 3])
            gy = max(box[k, 1] - py, 0.0, py - box[k, 4])
            gz = max(box[k, 2] - pz, 0.0, pz - box[k, 5])
            reach = math.sqrt(best) + _SLACK_MM
            if gx * gx + gy * gy + gz * gz <= reach * reach:
                best = _block_d2(px, py, pz, polyline, m, lo, hi, k, best)
        out[i] = math.sqrt(best)
    return out


def distance_to_polyline(
    points: NDArray[np.float64],
    polyline: NDArray[np.float64],
    centre: NDArray[np.int64],
    window: int,
) -> NDArray[np.float64]:
    """Distance of each point ``(n, 3)`` to the polyline ``(m, 3)`` near vertex ``centre[i]``.

    Only the segments starting within ``window`` vertices of ``centre[i]`` are searched: the
    actual nose lags or leads its command by far less than that, and a path that comes back on
    itself (the return from the tilt) must not be matched against its other pass. Every
    segment of the window is tried (compiled loop, exact minimum).
    """
    pts = np.ascontiguousarray(points, dtype=np.float64)
    if pts.shape[0] == 0:
        return np.zeros(0)
    return _window_distance(pts, np.ascontiguousarray(polyline, dtype=np.float64),
                            np.ascontiguousarray(centre, dtype=np.int64), int(window))


def contour_error_mm(
    path: JointPath,
    sample_index: NDArray[np.int64],
    actual_joints: NDArray[np.float64],
    geometry: EclipseGeometry,
    window: int = 300,
) -> NDArray[np.float64]:
    """Contour error (mm) at the given samples of a path from actual joint values ``(n, 8)``.

    Parameters
    ----------
    path
        The commanded path.
    sample_index
        Control-sample index of each actual measurement.
    actual_joints
        Actual actuated joint values M1..M8 (rad, mm, rad) at those samples.
    geometry
        The machine's dimensions.
    window
        Samples searched on either side of each sample (0.3 s at 1 ms: six times the lag of
        the slowest loop here, Table 1's KP 50 at Kv = 33/s, or of a 20 000-count following
        error at the columns' top speed).
    """
    if sample_index.size == 0:
        return np.zeros(0)
    finite = np.all(np.isfinite(actual_joints), axis=1)
    out = np.full(sample_index.size, np.nan)
    if not np.any(finite):
        return out
    # Gauss-Newton from the commanded pose: the joints deviate from it by a following error,
    # so three steps reach about 1e-5 mm, far below any contour error. Always three (no early
    # stop on the batch's largest step): each point's result then does not depend on which
    # other points share its call, so callers may split the points over threads. Compiled,
    # bit for bit forward_kinematics_array's nose (docs/plant-model.md §7, "Contour error").
    nose = forward_nose(actual_joints[finite], path.poses[sample_index[finite]], geometry,
                        iterations=3)
    out[finite] = distance_to_polyline(nose, path.poses[:, :3], sample_index[finite], window)
    return out
