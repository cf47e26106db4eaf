"""Inverse and forward kinematics and the Jacobian of the Eclipse (the paper's section 3, Fig. 3).

Each PRS-type chain ``i`` is a column at angle ``phi_i`` on the guide of radius ``R``, a carriage
at height ``z_i`` on the column and, on the carriage, a revolute joint whose axis is tangent to
the guide; it carries a link of length ``l`` whose far end is the spherical joint ``p_i``. The
link swings in the vertical plane through the guide axis and the column, at ``psi_i`` below the
horizontal, pointing inwards::

    p_i = (R - l cos psi_i) (cos phi_i, sin phi_i, 0) + (0, 0, z_i - l sin psi_i)

So a chain positions its spherical joint in 3-D and the inverse kinematics is closed-form per
chain: the joint's azimuth is ``phi_i``, its distance from the axis gives ``psi_i`` and its height
``z_i``. Nine joint values for six pose coordinates: eight are actuated (M1-M8) and ``psi_3`` is
passive (Ryu et al. 1998); the two redundant actuators are what keep the machine away from
singularities and what create internal forces when their errors disagree.

Joint vectors are ordered ``[phi1, phi2, phi3, z1, z2, z3, psi1, psi2, psi3]`` (rad, mm, rad), so
the first eight are M1..M8. Twists are ``(v_nose, omega)`` in the machine frame (mm/s, rad/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from taguchi_tune.errors import InputError
from taguchi_tune.plant.eclipse._geometry import (
    EclipseGeometry,
    Pose,
    rotation_angles,
    rotation_matrix,
)

__all__ = [
    "JointVector",
    "forward_kinematics",
    "forward_kinematics_array",
    "inverse_kinematics",
    "inverse_kinematics_array",
    "jacobian_array",
    "platform_joint_positions",
]

_DEFAULT = EclipseGeometry()
_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class JointVector:
    """The nine joint values of one pose: columns, carriages, links.

    Parameters
    ----------
    phi_rad
        Column angles on the guide, chains 1-3 (M1-M3).
    z_mm
        Carriage heights, chains 1-3 (M4-M6).
    psi_rad
        Link angles below the horizontal, chains 1-3 (M7, M8 actuated; chain 3 passive).
    """

    phi_rad: tuple[float, float, float]
    z_mm: tuple[float, float, float]
    psi_rad: tuple[float, float, float]

    @property
    def values(self) -> NDArray[np.float64]:
        """All nine values, ``[phi1..3, z1..3, psi1..3]``."""
        return np.array([*self.phi_rad, *self.z_mm, *self.psi_rad])

    @property
    def actuated(self) -> NDArray[np.float64]:
        """The eight actuated joint values M1..M8."""
        return self.values[:8]

    @property
    def passive_rad(self) -> float:
        """The passive revolute angle of chain 3."""
        return self.psi_rad[2]

    @classmethod
    def from_array(cls, q: NDArray[np.float64]) -> JointVector:
        """Build from a 9-vector ordered as :attr:`values`."""
        v = [float(x) for x in q]
        return cls((v[0], v[1], v[2]), (v[3], v[4], v[5]), (v[6], v[7], v[8]))


def _skew_cross(d: NDArray[np.float64], u: NDArray[np.float64]) -> NDArray[np.float64]:
    """``d x u`` of vectors ``(N, 3)``: ``np.cross``'s products and differences, in its order
    (so the same bits), without its axis handling, which costs more than the arithmetic here."""
    d0, d1, d2 = d[:, 0], d[:, 1], d[:, 2]
    u0, u1, u2 = u[:, 0], u[:, 1], u[:, 2]
    out = np.empty(np.broadcast_shapes(d.shape, u.shape))
    out[:, 0] = d1 * u2 - d2 * u1
    out[:, 1] = d2 * u0 - d0 * u2
    out[:, 2] = d0 * u1 - d1 * u0
    return out


def platform_joint_positions(
    poses: NDArray[np.float64], geometry: EclipseGeometry = _DEFAULT
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Spherical-joint positions ``(N, 3, 3)`` and rotations ``(N, 3, 3)`` of poses ``(N, 6)``.

    ``poses`` rows are ``[x, y, z, tilt, side, spin]`` (mm, rad) of the spindle nose.
    """
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    rot = rotation_matrix(poses[:, 3], poses[:, 4], poses[:, 5])
    # The nose is at -h along the platform z axis, so the centre is h along it from the nose.
    centre = poses[:, :3] + geometry.nose_offset_mm * rot[:, :, 2]
    joints = centre[:, None, :] + np.einsum("nij,kj->nki", rot, geometry.platform_joints_mm())
    return joints, rot


def _chain_ik(
    p: NDArray[np.float64], geometry: EclipseGeometry
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Closed-form chain IK of joint positions ``(N, 3, 3)``: ``q (N, 9)``, ``rho``, ``cos psi``."""
    home = np.radians(np.asarray(geometry.home_angles_deg))
    raw = np.arctan2(p[..., 1], p[..., 0])
    # The branch nearest each chain's home angle keeps the columns' order on the guide.
    phi = home + (raw - home + math.pi) % (2.0 * math.pi) - math.pi
    rho = np.hypot(p[..., 0], p[..., 1])
    cpsi = (geometry.guide_radius_mm - rho) / geometry.link_length_mm
    psi = np.arccos(np.clip(cpsi, -1.0, 1.0))
    z = p[..., 2] + geometry.link_length_mm * np.sin(psi)
    return np.concatenate([phi, z, psi], axis=1), rho, cpsi


def _workspace_problem(
    q: NDArray[np.float64], rho: NDArray[np.float64], cpsi: NDArray[np.float64],
    geometry: EclipseGeometry,
) -> tuple[int, str] | None:
    """The first sample outside the workspace and what is wrong there, or ``None``."""
    lo, hi = np.radians(geometry.psi_limits_deg)
    psi, z = q[:, 6:9], q[:, 3:6]
    checks = [
        (rho < geometry.min_joint_radius_mm, "spherical joint {i} is on the guide axis (singular)"),
        (np.abs(cpsi) > 1.0, "spherical joint {i} is out of reach of its link"),
        ((psi < lo) | (psi > hi), "link {i} angle {psi:.1f} deg is outside "
         f"[{geometry.psi_limits_deg[0]:g}, {geometry.psi_limits_deg[1]:g}] deg"),
        ((z < geometry.stroke_min_mm) | (z > geometry.stroke_max_mm),
         "carriage {i} height {z:.1f} mm is outside the stroke "
         f"[{geometry.stroke_min_mm:g}, {geometry.stroke_max_mm:g}] mm"),
    ]
    bad = np.zeros(q.shape[0], dtype=bool)
    for mask, _ in checks:
        bad |= mask.any(axis=1)
    if not bad.any():
        return None
    n = int(np.argmax(bad))
    for mask, text in checks:
        if mask[n].any():
            i = int(np.argmax(mask[n]))
            return n, text.format(i=i + 1, psi=math.degrees(psi[n, i]), z=z[n, i])
    return None  # pragma: no cover - bad[n] implies one mask is set


def inverse_kinematics_array(
    poses: NDArray[np.float64], geometry: EclipseGeometry = _DEFAULT, check: bool = True
) -> NDArray[np.float64]:
    """Joint values ``(N, 9)`` of nose poses ``(N, 6)`` (rows ``[x, y, z, tilt, side, spin]``).

    Parameters
    ----------
    poses
        Nose poses, mm and rad.
    geometry
        The machine's dimensions and limits.
    check
        Raise for poses outside the workspace (off: compute anyway, e.g. inside iterations).

    Raises
    ------
    InputError
        With ``check``, when a pose is outside the workspace (names the first such pose).
    """
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    p, _ = platform_joint_positions(poses, geometry)
    q, rho, cpsi = _chain_ik(p, geometry)
    if check:
        problem = _workspace_problem(q, rho, cpsi, geometry)
        if problem is not None:
            n, text = problem
            raise InputError(
                f"outside the Eclipse workspace: {text}", Pose.from_array(poses[n]).describe()
            )
    return q


def inverse_kinematics(pose: Pose, geometry: EclipseGeometry = _DEFAULT) -> JointVector:
    """The nine joint values of a spindle-nose pose (8 actuated M1..M8, 1 passive).

    Parameters
    ----------
    pose
        Spindle-nose pose in the machine frame.
    geometry
        The machine's dimensions and limits.

    Returns
    -------
    JointVector
        Column angles, carriage heights and link angles of the three chains.

    Raises
    ------
    InputError
        When the pose is outside the workspace (a link out of reach or beyond its angle limits,
        a carriage outside its stroke, a joint on the guide axis); the message names the pose.
    """
    return JointVector.from_array(inverse_kinematics_array(pose.as_array()[None], geometry)[0])


def jacobian_array(
    poses: NDArray[np.float64], geometry: EclipseGeometry = _DEFAULT
) -> NDArray[np.float64]:
    """Joint rates per nose twist, ``(N, 9, 6)``: ``qdot = J @ (v_nose, omega)``.

    Per chain, ``pdot_i = v + omega x (p_i - nose)``; a component ``u . pdot_i`` is the row
    ``[u, (p_i - nose) x u]``. Inverting the chain's 3x3 map (columns ``rho t``, ``z``,
    ``l (sin psi r - cos psi z)``) gives ``phidot = t.pdot / rho``,
    ``psidot = r.pdot / (l sin psi)`` and ``zdot = z.pdot + cot psi r.pdot``.
    The first eight rows are the actuated joints M1..M8.

    Parameters
    ----------
    poses
        Nose poses ``(N, 6)``, rows ``[x, y, z, tilt, side, spin]`` (mm, rad).
    geometry
        The machine's dimensions.
    """
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    p, _ = platform_joint_positions(poses, geometry)
    q, _, _ = _chain_ik(p, geometry)
    n = poses.shape[0]
    d = p - poses[:, None, :3]
    jac = np.zeros((n, 9, 6))
    for i in range(3):
        phi, psi = q[:, i], q[:, 6 + i]
        r_hat = np.stack([np.cos(phi), np.sin(phi), np.zeros(n)], axis=1)
        t_hat = np.stack([-np.sin(phi), np.cos(phi), np.zeros(n)], axis=1)
        z_hat = np.broadcast_to(_Z, (n, 3))
        rho = np.hypot(p[:, i, 0], p[:, i, 1])
        row_t = np.concatenate([t_hat, _skew_cross(d[:, i], t_hat)], axis=1)
        row_r = np.concatenate([r_hat, _skew_cross(d[:, i], r_hat)], axis=1)
        row_z = np.concatenate([z_hat, _skew_cross(d[:, i], z_hat)], axis=1)
        jac[:, i] = row_t / rho[:, None]
        jac[:, 6 + i] = row_r / (geometry.link_length_mm * np.sin(psi))[:, None]
        jac[:, 3 + i] = row_z + (np.cos(psi) / np.sin(psi))[:, None] * row_r
    return jac


def _chain_points(q: NDArray[np.float64], geometry: EclipseGeometry) -> NDArray[np.float64]:
    """Spherical-joint positions ``(N, 3, 3)`` of joint vectors ``(N, 9)`` (forward, per chain)."""
    phi, z, psi = q[:, 0:3], q[:, 3:6], q[:, 6:9]
    radial = geometry.guide_radius_mm - geometry.link_length_mm * np.cos(psi)
    return np.stack(
        [radial * np.cos(phi), radial * np.sin(phi), z - geometry.link_length_mm * np.sin(psi)],
        axis=2,
    )


def _kabsch_pose(points: NDArray[np.float64], geometry: EclipseGeometry) -> NDArray[np.float64]:
    """The nose pose ``(N, 6)`` of the rigid platform best fitting joint positions ``(N, 3, 3)``."""
    centre = points.mean(axis=1)
    h = np.einsum("nki,kj->nij", points - centre[:, None, :], geometry.platform_joints_mm())
    u, _, vt = np.linalg.svd(h)
    det = np.sign(np.linalg.det(u @ vt))
    u[:, :, 2] *= det[:, None]
    rot = u @ vt
    nose = centre - geometry.nose_offset_mm * rot[:, :, 2]
    return np.column_stack([nose, *rotation_angles(rot)])


def _initial_guess(actuated: NDArray[np.float64], geometry: EclipseGeometry) -> NDArray[np.float64]:
    """A pose near the solution, from the actuated joints alone.

    Chains 1 and 2 are fully actuated, so their spherical joints are known; chain 3's lies on
    a circle (its passive angle), which meets the two spheres of the platform triangle's sides
    in two points: the mechanism's two assembly modes. Both are local minima of the triangle
    error over a grid of the passive angle; the one with the smaller sideways tilt is the
    machine's working mode (the other turns the platform on its side).
    """
    n = actuated.shape[0]
    grid = np.radians(np.linspace(1.0, 89.0, 353))
    q = np.repeat(np.concatenate([actuated, np.zeros((n, 1))], axis=1)[:, None, :], grid.size, 1)
    q[:, :, 8] = grid
    pts = _chain_points(q.reshape(-1, 9), geometry).reshape(n, grid.size, 3, 3)
    side = geometry.platform_radius_mm * math.sqrt(3.0)
    err = (np.linalg.norm(pts[:, :, 2] - pts[:, :, 0], axis=2) - side) ** 2 + (
        np.linalg.norm(pts[:, :, 2] - pts[:, :, 1], axis=2) - side
    ) ** 2
    padded = np.pad(err, ((0, 0), (1, 1)), constant_values=np.inf)
    local = (err <= padded[:, :-2]) & (err <= padded[:, 2:])
    ranked = np.argsort(np.where(local, err, np.inf), axis=1)[:, :2]
    rows = np.arange(n)
    cand = [_kabsch_pose(pts[rows, ranked[:, j]], geometry) for j in range(2)]
    usable = err[rows, ranked[:, 1]] < (0.05 * side) ** 2
    second = usable & (np.abs(cand[1][:, 4]) < np.abs(cand[0][:, 4]))
    return np.where(second[:, None], cand[1], cand[0])


def _rodrigues(w: NDArray[np.float64]) -> NDArray[np.float64]:
    theta = np.linalg.norm(w, axis=1)
    k = np.zeros_like(w)
    nz = theta > 0
    k[nz] = w[nz] / theta[nz, None]
    kx = np.zeros((w.shape[0], 3, 3))
    kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    kx[:, 1, 0], kx[:, 2, 0], kx[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    s, c = np.sin(theta)[:, None, None], np.cos(theta)[:, None, None]
    return np.eye(3) + s * kx + (1.0 - c) * (kx @ kx)


def forward_kinematics_array(
    actuated: NDArray[np.float64],
    geometry: EclipseGeometry = _DEFAULT,
    initial: NDArray[np.float64] | None = None,
    tol: float = 1e-12,
    max_iter: int = 30,
) -> NDArray[np.float64]:
    """Nose poses ``(N, 6)`` that best fit actuated joint values ``(N, 8)`` (least squares).

    Gauss-Newton on the pose over all eight actuated joints, the residuals weighted to mm (angles
    times the guide radius or the link length), so that joint values that disagree (tracking
    errors of the over-actuated axes) give the best-fit pose. ``initial`` (``(N, 6)``) seeds the
    iteration, e.g. with the commanded poses; without it a closed-form guess is used.

    Parameters
    ----------
    actuated
        Joint values M1..M8 ``(N, 8)`` (rad, mm, rad).
    geometry
        The machine's dimensions.
    initial
        Starting poses ``(N, 6)`` or ``None``.
    tol
        Stop when the largest pose update is below this (mm, rad).
    max_iter
        Most Gauss-Newton iterations.
    """
    actuated = np.atleast_2d(np.asarray(actuated, dtype=float))
    pose = (
        _initial_guess(actuated, geometry)
        if initial is None
        else np.atleast_2d(np.asarray(initial, dtype=float)).copy()
    )
    weights = np.array(
        [geometry.guide_radius_mm] * 3 + [1.0] * 3 + [geometry.link_length_mm] * 2
    )
    rot = rotation_matrix(pose[:, 3], pose[:, 4], pose[:, 5])
    nose = pose[:, :3].copy()
    for _ in range(max_iter):
        current = np.column_stack([nose, *rotation_angles(rot)])
        q = inverse_kinematics_array(current, geometry, check=False)[:, :8]
        jac = jacobian_array(current, geometry)[:, :8] * weights[None, :, None]
        resid = (actuated - q) * weights
        step = np.linalg.solve(
            np.einsum("nki,nkj->nij", jac, jac), np.einsum("nki,nk->ni", jac, resid)[..., None]
        )[..., 0]
        nose = nose + step[:, :3]
        rot = _rodrigues(step[:, 3:]) @ rot
        if np.max(np.abs(step)) < tol:
            break
    return np.column_stack([nose, *rotation_angles(rot)])


def forward_kinematics(
    joints: JointVector | NDArray[np.float64],
    geometry: EclipseGeometry = _DEFAULT,
    initial: Pose | None = None,
) -> Pose:
    """The spindle-nose pose of actuated joint values (numerical, least squares over M1..M8).

    Parameters
    ----------
    joints
        A :class:`JointVector` or the eight actuated values M1..M8 (rad, mm, rad).
    geometry
        The machine's dimensions.
    initial
        Optional starting pose for the iteration.

    Returns
    -------
    Pose
        The pose whose inverse kinematics best matches the joints (exactly, for consistent ones).
    """
    act = joints.actuated if isinstance(joints, JointVector) else np.asarray(joints, dtype=float)
    if act.shape != (8,):
        raise InputError(f"forward kinematics needs 8 actuated joint values, got {act.shape}")
    init = None if initial is None else initial.as_array()[None]
    return Pose.from_array(forward_kinematics_array(act[None], geometry, init)[0])
