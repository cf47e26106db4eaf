"""The contour error's forward kinematics, compiled: the tool-tip positions of actual joints.

:func:`forward_nose` runs the Gauss-Newton iteration of
:func:`~taguchi_tune.plant.eclipse._kinematics.forward_kinematics_array` (a fixed number of
steps from the commanded poses) with the same arithmetic in the same order, so that every
result is bit for bit that function's nose position (docs/plant-model.md §7, "Contour
error"). The per-point work — rotation matrices, platform joints, the chains' inverse
kinematics, the Jacobian, the normal equations, the Rodrigues update — runs in compiled
loops (``nogil``: the contour error's threads run them in parallel); the few operations
whose bits are the library's own stay numpy calls on the whole batch between them:
``arctan2``, ``arccos`` and ``arcsin`` (numpy's vectorised versions round differently from
the C library's on some CPUs), the 6x6 solve (LAPACK) and the 3x3 products (BLAS).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray

from taguchi_tune.plant.eclipse._geometry import EclipseGeometry, rotation_angles, rotation_matrix

__all__ = ["forward_nose"]

@numba.njit(cache=True, nogil=True, error_model="numpy")
def _platform_points(
    nose: NDArray[np.float64], tilt: NDArray[np.float64], side: NDArray[np.float64],
    spin: NDArray[np.float64], joints_pf: NDArray[np.float64], h: float, radius: float,
    link: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Spherical joints ``p (n, 3, 3)``, their radii ``rho`` and clipped ``cos psi`` ``(n, 3)``.

    ``rotation_matrix`` then ``platform_joint_positions`` then the radial part of
    ``_chain_ik``, element by element in numpy's order (einsum's sum over j left to right).
    """
    n = nose.shape[0]
    p = np.empty((n, 3, 3))
    rho = np.empty((n, 3))
    cpsi = np.empty((n, 3))
    m = np.empty((3, 3))
    for i in range(n):
        cb, sb = math.cos(tilt[i]), math.sin(tilt[i])
        ca, sa = math.cos(side[i]), math.sin(side[i])
        cc, sc = math.cos(spin[i]), math.sin(spin[i])
        zero = 0.0  # rotation_matrix's zeros_like: multiplied, not dropped (signed zeros)
        r00, r01, r02 = cc, -sc, zero
        r20, r21, r22 = sa * sc, sa * cc, ca
        m[0, 0] = cb * r00 + sb * r20
        m[0, 1] = cb * r01 + sb * r21
        m[0, 2] = cb * r02 + sb * r22
        m[1, 0] = ca * sc
        m[1, 1] = ca * cc
        m[1, 2] = -sa
        m[2, 0] = -sb * r00 + cb * r20
        m[2, 1] = -sb * r01 + cb * r21
        m[2, 2] = -sb * r02 + cb * r22
        c0 = nose[i, 0] + h * m[0, 2]
        c1 = nose[i, 1] + h * m[1, 2]
        c2 = nose[i, 2] + h * m[2, 2]
        for k in range(3):
            p0 = c0 + ((m[0, 0] * joints_pf[k, 0] + m[0, 1] * joints_pf[k, 1])
                       + m[0, 2] * joints_pf[k, 2])
            p1 = c1 + ((m[1, 0] * joints_pf[k, 0] + m[1, 1] * joints_pf[k, 1])
                       + m[1, 2] * joints_pf[k, 2])
            p2 = c2 + ((m[2, 0] * joints_pf[k, 0] + m[2, 1] * joints_pf[k, 1])
                       + m[2, 2] * joints_pf[k, 2])
            p[i, k, 0], p[i, k, 1], p[i, k, 2] = p0, p1, p2
            r = math.hypot(p0, p1)
            rho[i, k] = r
            c = (radius - r) / link
            # np.clip: NaN passes through
            if c < -1.0:
                c = -1.0
            elif c > 1.0:
                c = 1.0
            cpsi[i, k] = c
    return p, rho, cpsi


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _normal_equations(
    actuated: NDArray[np.float64], nose: NDArray[np.float64], p: NDArray[np.float64],
    rho: NDArray[np.float64], raw: NDArray[np.float64], psi: NDArray[np.float64],
    home: NDArray[np.float64], weights: NDArray[np.float64], link: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``JᵀJ (n, 6, 6)`` and ``Jᵀr (n, 6)`` of one Gauss-Newton step (weighted rows M1..M8).

    The rest of ``_chain_ik`` (the branch of phi, the carriage height), ``jacobian_array``'s
    rows and numpy's einsum sums over the eight joints, left to right, from 0.
    """
    n = nose.shape[0]
    a_out = np.empty((n, 6, 6))
    b_out = np.empty((n, 6))
    jac = np.empty((8, 6))
    q = np.empty(8)
    two_pi = 2.0 * math.pi
    zero = 0.0
    for i in range(n):
        for c in range(3):
            phi = home[c] + (raw[i, c] - home[c] + math.pi) % two_pi - math.pi
            ps = psi[i, c]
            sin_psi = math.sin(ps)
            q[c] = phi
            q[3 + c] = p[i, c, 2] + link * sin_psi
            if c < 2:
                q[6 + c] = ps
            d0 = p[i, c, 0] - nose[i, 0]
            d1 = p[i, c, 1] - nose[i, 1]
            d2 = p[i, c, 2] - nose[i, 2]
            cphi, sphi = math.cos(phi), math.sin(phi)
            r0, r1, r2 = cphi, sphi, zero
            t0, t1, t2 = -sphi, cphi, zero
            z0, z1, z2 = zero, zero, 1.0
            # rows [u, d x u] (_skew_cross's products and differences)
            row_t = (t0, t1, t2, d1 * t2 - d2 * t1, d2 * t0 - d0 * t2, d0 * t1 - d1 * t0)
            row_r = (r0, r1, r2, d1 * r2 - d2 * r1, d2 * r0 - d0 * r2, d0 * r1 - d1 * r0)
            row_z = (z0, z1, z2, d1 * z2 - d2 * z1, d2 * z0 - d0 * z2, d0 * z1 - d1 * z0)
            rh = rho[i, c]
            lsin = link * sin_psi
            cot = math.cos(ps) / sin_psi
            for j in range(6):
                jac[c, j] = row_t[j] / rh * weights[c]
                jac[3 + c, j] = (row_z[j] + cot * row_r[j]) * weights[3 + c]
                if c < 2:
                    jac[6 + c, j] = row_r[j] / lsin * weights[6 + c]
        for r in range(6):
            # JᵀJ is symmetric bit for bit (each product commutes, the sums run in one order)
            for s in range(r, 6):
                acc = 0.0
                for k in range(8):
                    acc += jac[k, r] * jac[k, s]
                a_out[i, r, s] = acc
                a_out[i, s, r] = acc
            acc = 0.0
            for k in range(8):
                acc += jac[k, r] * ((actuated[i, k] - q[k]) * weights[k])
            b_out[i, r] = acc
    return a_out, b_out


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rodrigues_parts(
    nose: NDArray[np.float64], step: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The updated nose, the rotation step's axis matrix ``[k]x`` and ``(sin θ, 1 − cos θ)``."""
    n = nose.shape[0]
    new_nose = np.empty((n, 3))
    kx = np.zeros((n, 3, 3))
    sc = np.empty((n, 2))
    for i in range(n):
        for a in range(3):
            new_nose[i, a] = nose[i, a] + step[i, a]
        w0, w1, w2 = step[i, 3], step[i, 4], step[i, 5]
        # np.linalg.norm's reduction: left to right
        theta = math.sqrt((w0 * w0 + w1 * w1) + w2 * w2)
        k0 = k1 = k2 = 0.0
        if theta > 0.0:
            k0, k1, k2 = w0 / theta, w1 / theta, w2 / theta
        kx[i, 0, 1], kx[i, 0, 2], kx[i, 1, 2] = -k2, k1, -k0
        kx[i, 1, 0], kx[i, 2, 0], kx[i, 2, 1] = k2, -k1, k0
        sc[i, 0] = math.sin(theta)
        sc[i, 1] = 1.0 - math.cos(theta)
    return new_nose, kx, sc


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _rodrigues_matrix(
    kx: NDArray[np.float64], kk: NDArray[np.float64], sc: NDArray[np.float64],
) -> NDArray[np.float64]:
    """``I + sin θ [k]x + (1 − cos θ) [k]x²``, summed in ``_rodrigues``'s order."""
    n = kx.shape[0]
    out = np.empty((n, 3, 3))
    for i in range(n):
        s, c1 = sc[i, 0], sc[i, 1]
        for a in range(3):
            for b in range(3):
                eye = 1.0 if a == b else 0.0
                out[i, a, b] = (eye + s * kx[i, a, b]) + c1 * kk[i, a, b]
    return out


def forward_nose(
    actuated: NDArray[np.float64],
    initial: NDArray[np.float64],
    geometry: EclipseGeometry,
    iterations: int = 3,
) -> NDArray[np.float64]:
    """Nose positions ``(n, 3)`` of actuated joints ``(n, 8)`` after a fixed number of steps.

    Bit for bit ``forward_kinematics_array(actuated, geometry, initial, tol=0.0,
    max_iter=iterations)[:, :3]`` (docs/plant-model.md §7, "Contour error"); every point's
    result depends on its own inputs only, so callers may split the points over threads.

    Parameters
    ----------
    actuated
        Joint values M1..M8 ``(n, 8)`` (rad, mm, rad), finite.
    initial
        Starting poses ``(n, 6)`` (e.g. the commanded ones), ``[x, y, z, tilt, side, spin]``.
    geometry
        The machine's dimensions.
    iterations
        Gauss-Newton steps (always all of them: no early stop).
    """
    actuated = np.ascontiguousarray(actuated, dtype=np.float64)
    pose = np.atleast_2d(np.asarray(initial, dtype=np.float64))
    home = np.radians(np.asarray(geometry.home_angles_deg))
    joints_pf = np.ascontiguousarray(geometry.platform_joints_mm(), dtype=np.float64)
    radius, link = float(geometry.guide_radius_mm), float(geometry.link_length_mm)
    weights = np.array([radius] * 3 + [1.0] * 3 + [link] * 2)
    h = float(geometry.nose_offset_mm)
    rot = rotation_matrix(pose[:, 3], pose[:, 4], pose[:, 5])
    nose = np.ascontiguousarray(pose[:, :3])
    for _ in range(iterations):
        tilt, side, spin = (np.ascontiguousarray(a) for a in rotation_angles(rot))
        p, rho, cpsi = _platform_points(nose, tilt, side, spin, joints_pf, h, radius, link)
        raw = np.arctan2(p[..., 1], p[..., 0])
        psi = np.arccos(cpsi)
        a, b = _normal_equations(actuated, nose, p, rho, raw, psi, home, weights, link)
        step = np.linalg.solve(a, b[..., None])[..., 0]
        nose, kx, sc = _rodrigues_parts(nose, np.ascontiguousarray(step))
        rot = _rodrigues_matrix(kx, kx @ kx, sc) @ rot
    return nose
