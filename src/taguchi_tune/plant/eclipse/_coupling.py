"""How the connected platform loads the eight axes: inertia, gravity, internal forces.

With the fixed rod connected the axes are coupled through the spindle platform (the paper's
section 5). Everything is referred to the motor shafts so that it can be
added to the axis models of :mod:`taguchi_tune.plant`:

- ``Jm = diag(g) J`` (8 x 6) maps the nose twist ``(v [m/s], omega [rad/s])`` to motor speeds,
  ``g`` the motor radians per joint unit of each transmission.
- Virtual work: motor torques ``tau`` hold a platform wrench ``W`` when ``Jm^T tau = W``. The
  eight actuators are redundant for six coordinates, so the distribution is not unique; we take
  the least-squares (minimum-norm) one, ``tau = Jm (Jm^T Jm)^-1 W`` (the pseudo-inverse of
  ``Jm^T``), the usual choice for redundantly actuated parallel machines (Kim et al. 1997).
- Reflected inertia: platform kinetic energy ``1/2 t^T M6 t`` with ``t = Jm^+ qdot`` gives the
  joint-space inertia ``Mq = Jm^+T M6 Jm^+`` (8 x 8, kg·m²), configuration dependent.
- Gravity: the platform's weight at its centre gives the load torques ``Jm^+T W_gravity``.
- Internal forces: deviations of the axes from their commands that lie in the range of the
  Jacobian are a compatible motion of the rigid platform; the complement strains the
  structure. In joint units made commensurate (``S``: mm per joint unit, the guide radius for
  the column angles, 1 for the carriages, the link length for the link angles) the strain is
  ``P d`` with ``P = I - Js (Js^T Js)^-1 Js^T``, ``Js = S J``, ``d = S dq``, and the structure
  pushes back with ``f = -k_struct P d`` (N per mm at the joints). At the motors
  (``dq = G^-1 dtheta``, ``tau_m = G^-1 S f``) this is ``tau = -K (theta_a - theta_c)`` with
  ``K = k_struct G^-1 S P S G^-1`` (N·m/rad), zero when every axis tracks perfectly and for
  any compatible deviation ``Jm v``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from taguchi_tune.plant.eclipse._geometry import EclipseGeometry, rotation_matrix
from taguchi_tune.plant.eclipse._kinematics import jacobian_array

__all__ = [
    "CouplingModel",
    "joint_scale_mm",
    "gravity_torques",
    "internal_stiffness",
    "motor_jacobian",
    "platform_inertia",
    "reflected_inertia",
]

_G = 9.81
_DEFAULT = EclipseGeometry()


@dataclass(frozen=True)
class CouplingModel:
    """Stiffness and damping of the closed kinematic loop, felt at the motors.

    Parameters
    ----------
    k_struct_n_per_mm
        Structural stiffness against incompatible joint deviations, N per mm at the joints'
        levers: the series compliance of links, bearings and drive trains around the
        over-constrained loop (docs/eclipse-model.md gives the choice).
    damping_s
        Structural damping as a time constant: ``C = damping_s * K``.
    """

    k_struct_n_per_mm: float = 200.0
    damping_s: float = 0.002

    def __post_init__(self) -> None:
        if self.k_struct_n_per_mm < 0 or self.damping_s < 0:
            raise ValueError("CouplingModel stiffness and damping must be >= 0")


def motor_jacobian(
    poses: NDArray[np.float64], geometry: EclipseGeometry = _DEFAULT
) -> NDArray[np.float64]:
    """Motor speeds per nose twist ``(N, 8, 6)``: rad/s per (m/s, rad/s), axes M1..M8.

    Parameters
    ----------
    poses
        Nose poses ``(N, 6)``, rows ``[x, y, z, tilt, side, spin]`` (mm, rad).
    geometry
        The machine's dimensions.
    """
    jac = jacobian_array(poses, geometry)[:, :8].copy()
    jac[:, :, :3] *= 1000.0  # per mm/s -> per m/s
    return jac * geometry.motor_rad_per_unit()[None, :, None]


def platform_inertia(
    poses: NDArray[np.float64], geometry: EclipseGeometry = _DEFAULT
) -> NDArray[np.float64]:
    """Spatial inertia ``(N, 6, 6)`` of the platform for the nose twist, SI.

    The centre of mass is the platform centre ``c``; its velocity is ``v + omega x r`` with
    ``r = c - nose``, so ``M6 = m A^T A + diag(0, R I R^T)`` with ``A = [I, -[r]x]``.

    Parameters
    ----------
    poses
        Nose poses ``(N, 6)``, rows ``[x, y, z, tilt, side, spin]`` (mm, rad).
    geometry
        The machine's dimensions.
    """
    poses = np.atleast_2d(poses)
    rot = rotation_matrix(poses[:, 3], poses[:, 4], poses[:, 5])
    r = geometry.nose_offset_mm * 1e-3 * rot[:, :, 2]
    n = poses.shape[0]
    a = np.zeros((n, 3, 6))
    a[:, :, :3] = np.eye(3)
    skew = np.zeros((n, 3, 3))
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -r[:, 2], r[:, 1], -r[:, 0]
    skew[:, 1, 0], skew[:, 2, 0], skew[:, 2, 1] = r[:, 2], -r[:, 1], r[:, 0]
    a[:, :, 3:] = -skew
    m6 = geometry.platform_mass_kg * np.einsum("nki,nkj->nij", a, a)
    inertia = rot @ np.diag(geometry.platform_inertia_kgm2) @ np.swapaxes(rot, 1, 2)
    m6[:, 3:, 3:] += inertia
    return m6


def _pinv_t(jm: NDArray[np.float64]) -> NDArray[np.float64]:
    """``Jm (Jm^T Jm)^-1`` (N, 8, 6): the minimum-norm solution of ``Jm^T tau = W``."""
    gram = np.einsum("nki,nkj->nij", jm, jm)
    return np.swapaxes(np.linalg.solve(gram, np.swapaxes(jm, 1, 2)), 1, 2)


def reflected_inertia(
    poses: NDArray[np.float64], geometry: EclipseGeometry = _DEFAULT
) -> NDArray[np.float64]:
    """Joint-space (motor-referred) inertia of the platform ``(N, 8, 8)``, kg·m².

    Parameters
    ----------
    poses
        Nose poses ``(N, 6)``, rows ``[x, y, z, tilt, side, spin]`` (mm, rad).
    geometry
        The machine's dimensions.
    """
    jm = motor_jacobian(poses, geometry)
    p = _pinv_t(jm)
    return p @ platform_inertia(poses, geometry) @ np.swapaxes(p, 1, 2)


def gravity_torques(
    poses: NDArray[np.float64], geometry: EclipseGeometry = _DEFAULT
) -> NDArray[np.float64]:
    """Load torques ``(N, 8)`` of the platform's weight on M1..M8 (N·m, + joint direction).

    Parameters
    ----------
    poses
        Nose poses ``(N, 6)``, rows ``[x, y, z, tilt, side, spin]`` (mm, rad).
    geometry
        The machine's dimensions.
    """
    poses = np.atleast_2d(poses)
    rot = rotation_matrix(poses[:, 3], poses[:, 4], poses[:, 5])
    r = geometry.nose_offset_mm * 1e-3 * rot[:, :, 2]
    force = np.zeros_like(r)
    force[:, 2] = -geometry.platform_mass_kg * _G
    wrench = np.concatenate([force, np.cross(r, force)], axis=1)
    return np.einsum("nij,nj->ni", _pinv_t(motor_jacobian(poses, geometry)), wrench)


def joint_scale_mm(geometry: EclipseGeometry = _DEFAULT) -> NDArray[np.float64]:
    """mm per joint unit of M1..M8: guide radius (columns), 1 (carriages), link length."""
    return np.array([geometry.guide_radius_mm] * 3 + [1.0] * 3 + [geometry.link_length_mm] * 2)


def internal_stiffness(
    poses: NDArray[np.float64],
    geometry: EclipseGeometry = _DEFAULT,
    k_struct_n_per_mm: float = CouplingModel.k_struct_n_per_mm,
) -> NDArray[np.float64]:
    """``K = k_struct G^-1 S P S G^-1`` ``(N, 8, 8)``, N·m per motor rad (see module text).

    Symmetric, positive semi-definite, rank 2 (8 motors minus 6 pose coordinates); its null
    space is the range of ``Jm``, the deviations a rigid platform can follow.

    Parameters
    ----------
    poses
        Nose poses ``(N, 6)``, rows ``[x, y, z, tilt, side, spin]`` (mm, rad).
    geometry
        The machine's dimensions.
    k_struct_n_per_mm
        Structural stiffness at the joints' levers, N/mm.
    """
    scale = joint_scale_mm(geometry)
    js = jacobian_array(poses, geometry)[:, :8] * scale[None, :, None]
    proj = _pinv_t(js) @ np.swapaxes(js, 1, 2)
    comp = np.eye(8) - proj
    comp = 0.5 * (comp + np.swapaxes(comp, 1, 2))
    w = scale / geometry.motor_rad_per_unit()  # S G^-1: mm of joint lever per motor rad
    # N/mm * mm * mm = N*mm per motor rad; /1000 -> N*m per rad.
    return k_struct_n_per_mm * 1e-3 * comp * w[None, :, None] * w[None, None, :]
