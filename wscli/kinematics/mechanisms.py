"""The two 3-DOF mechanisms as instances of the triangle kernel, and their joint constraints.

* 3-RRS (outer): point j is the spherical joint B_1j, on the circle of radius d2 about the
  elbow C_1j(theta_j) in leg plane j; the triangle has side sqrt3 e1 (Eq. 3b, 6, 7, 14).
* 3-SPR (inner), inverted: seen from the inner platform {n21}, the base joint A_2j lies in
  the platform's leg plane j on the circle of radius r_2j about B_2j; side sqrt3 E2
  (Eq. 1b, 6, 15). Solving gives {n20} in {n21}; inverting gives {n21} in {n20}.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wscli.geometry import AXES, RADIAL, Z_AXIS, Machine
from wscli.kinematics.triangle import Circles

SQRT3 = np.sqrt(3.0)


@dataclass(frozen=True)
class OuterFamily:
    """Circles of the 3-RRS: centre C_1j = A_1j + d1 (cos theta (-u_j) + sin theta z) (Eq. 14)."""

    E1: float
    d1: float
    d2: float
    side: float

    @classmethod
    def of(cls, m: Machine) -> OuterFamily:
        return cls(E1=m.E1, d1=m.d1, d2=m.d2, side=SQRT3 * m.e1)

    def circles(self, theta: np.ndarray) -> Circles:
        """theta : (3, N) [rad] -> leg-major circles."""
        c, s = np.cos(theta), np.sin(theta)
        zero = np.zeros(theta.shape)
        return Circles(self.E1 - self.d1 * c, self.d1 * s, zero + self.d2,
                       self.d1 * s, self.d1 * c, zero)


@dataclass(frozen=True)
class InnerFamily:
    """Circles of the inverted 3-SPR: centre B_2j = (e2, 0) in plane j of {n21}, radius r_2j."""

    e2: float
    side: float

    @classmethod
    def of(cls, m: Machine) -> InnerFamily:
        return cls(e2=m.e2, side=SQRT3 * m.E2)

    def circles(self, r: np.ndarray) -> Circles:
        """r : (3, N) [m] -> leg-major circles."""
        zero = np.zeros(r.shape)
        return Circles(zero + self.e2, zero, r, zero, zero, zero + 1.0)


def plane_points(rho: np.ndarray, z: np.ndarray) -> np.ndarray:
    """3-D points rho_j u_j + z_j z from leg-major plane coordinates (3, N) -> (N, 3, 3)."""
    return rho.T[..., None] * RADIAL + z.T[..., None] * Z_AXIS


def frame_from_triangle(P: np.ndarray, circumradius: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose (o, R) of the frame whose triangle circumradius * u_j sits at the points P_j.

    With u_1 - u_3 = (sqrt3, 0, 0) and 2 u_2 - u_1 - u_3 = (0, 3, 0) the frame axes follow
    directly; the result is orthonormal to the triangle residual (Eq. 5a).
    P : (N, 3, 3) points, one per row
    returns o (N, 3), R (N, 3, 3)
    """
    o = P.mean(axis=1)
    x = (P[:, 0] - P[:, 2]) / (SQRT3 * circumradius)
    y = (2.0 * P[:, 1] - P[:, 0] - P[:, 2]) / (3.0 * circumradius)
    # Gram-Schmidt removes the last rounding-level skew so R is orthonormal to machine precision.
    x = x / np.linalg.norm(x, axis=1, keepdims=True)
    y = y - np.sum(x * y, axis=1, keepdims=True) * x
    y = y / np.linalg.norm(y, axis=1, keepdims=True)
    return o, np.stack([x, y, np.cross(x, y)], axis=-1)


def outer_pose(rho: np.ndarray, z: np.ndarray, e1: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose (o1, R1) of {n11} in {n10} from the B_1j in leg-plane coordinates (3, N)."""
    return frame_from_triangle(plane_points(rho, z), e1)


def inner_pose(rho: np.ndarray, z: np.ndarray, E2: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose (o2_local, R2) of {n21} in {n20} from the A_2j seen in {n21}, (3, N) each."""
    o_inv, R_inv = frame_from_triangle(plane_points(rho, z), E2)
    R2 = np.swapaxes(R_inv, -1, -2)
    return -np.einsum("nij,nj->ni", R2, o_inv), R2


def elbow_points(m: Machine, theta: np.ndarray) -> np.ndarray:
    """C_1j = A_1j + d1 (cos theta_j (-u_j) + sin theta_j z) in {n10} (Eq. 14). (N, 3, 3)."""
    theta = np.asarray(theta, dtype=float).T
    return plane_points(m.E1 - m.d1 * np.cos(theta), m.d1 * np.sin(theta))


def outer_constraint_residuals(
    m: Machine, theta: np.ndarray, o1: np.ndarray, R1: np.ndarray
) -> np.ndarray:
    """Joint constraints of the 3-RRS at a pose: plane R_j . B_1j (Eq. 6, 7) and link
    |B_1j - C_1j| - d2, from the pose alone. returns (N, 6) [m]."""
    B = o1[:, None, :] + m.e1 * np.einsum("nik,jk->nji", R1, RADIAL)
    plane = np.einsum("njk,jk->nj", B, AXES)
    link = np.linalg.norm(B - elbow_points(m, theta), axis=-1) - m.d2
    return np.concatenate([plane, link], axis=1)


def inner_constraint_residuals(
    m: Machine, r: np.ndarray, o2l: np.ndarray, R2: np.ndarray
) -> np.ndarray:
    """Joint constraints of the 3-SPR in {n20}: revolute plane (R2 R_j) . (B_2j - A_2j)
    (Eq. 1b, 6) and leg length |B_2j - A_2j| - r_2j (Eq. 15). returns (N, 6) [m]."""
    B = o2l[:, None, :] + m.e2 * np.einsum("nik,jk->nji", R2, RADIAL)
    leg = B - m.E2 * RADIAL
    axes = np.einsum("nik,jk->nji", R2, AXES)
    plane = np.sum(axes * leg, axis=-1)
    length = np.linalg.norm(leg, axis=-1) - np.asarray(r, dtype=float)
    return np.concatenate([plane, length], axis=1)
