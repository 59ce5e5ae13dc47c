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


def elbow_plane(E1: float, d1, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Elbow C_1j = A_1j + d1 (cos theta (-u_j) + sin theta z) in leg-plane coordinates
    (rho, z) (Eq. 14); theta (3, N) leg-major [rad], d1 a length or (3,) per leg."""
    d1 = _column(d1)
    return E1 - d1 * np.cos(theta), d1 * np.sin(theta)


def _column(per_leg) -> np.ndarray | float:
    """A per-leg (3,) value as a (3, 1) column, to broadcast over leg-major (3, N) arrays."""
    v = np.asarray(per_leg, dtype=float)
    return v.reshape(3, 1) if v.ndim else float(v)


@dataclass(frozen=True)
class OuterFamily:
    """Circles of the 3-RRS: centre C_1j = A_1j + d1_j (cos theta (-u_j) + sin theta z)
    (Eq. 14), radius d2_j. d1, d2 : (3, 1) per leg."""

    E1: float
    d1: np.ndarray
    d2: np.ndarray
    side: float

    @classmethod
    def of(cls, m: Machine) -> OuterFamily:
        return cls(E1=m.E1, d1=_column(m.d1), d2=_column(m.d2), side=SQRT3 * m.e1)

    def circles(self, theta: np.ndarray) -> Circles:
        """theta : (3, N) [rad] -> leg-major circles."""
        cr, cz = elbow_plane(self.E1, self.d1, theta)
        zero = np.zeros(theta.shape)
        # d(cr)/dtheta = d1 sin theta = cz, d(cz)/dtheta = d1 cos theta = E1 - cr.
        return Circles(cr, cz, zero + self.d2, cz, self.E1 - cr, zero)

    def equal(self) -> OuterFamily:
        """This family with every leg's links replaced by their mean (itself if already so)."""
        if np.all(self.d1 == self.d1[0]) and np.all(self.d2 == self.d2[0]):
            return self
        return OuterFamily(self.E1, np.full((3, 1), self.d1.mean()),
                           np.full((3, 1), self.d2.mean()), self.side)

    def toward(self, d1, d2, s: np.ndarray, theta: np.ndarray) -> Circles:
        """Circles of the family with links d1, d2 (3,) moved a share s (3, N) of the way
        towards the given ones, at fixed theta (3, N), and their rates with s: the homotopy
        from equal legs to a design's own (see BranchAtlas)."""
        dd1, dd2 = _column(d1) - self.d1, _column(d2) - self.d2
        link1, link2 = self.d1 + s * dd1, self.d2 + s * dd2
        ct, st = np.cos(theta), np.sin(theta)
        return Circles(self.E1 - link1 * ct, link1 * st, link2, -dd1 * ct, dd1 * st,
                       dd2 + 0.0 * s)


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


def _axes(rho: np.ndarray, z: np.ndarray, circumradius: float):
    """Origin and x, y, z axes, each (3 components, N), of the frame whose triangle
    circumradius * u_j sits at the points (rho_j u_j + z_j z).

    With u_1 - u_3 = (sqrt3, 0, 0) and 2 u_2 - u_1 - u_3 = (0, 3, 0) the axes follow directly
    (Eq. 5a); Gram-Schmidt removes the last rounding-level skew.
    """
    ux, uy = RADIAL[:, 0:1], RADIAL[:, 1:2]
    px, py = rho * ux, rho * uy  # (3 legs, N) each
    o = np.stack([px.sum(0), py.sum(0), z.sum(0)]) / 3.0
    x = np.stack([px[0] - px[2], py[0] - py[2], z[0] - z[2]])
    y = np.stack([2.0 * px[1] - px[0] - px[2], 2.0 * py[1] - py[0] - py[2],
                  2.0 * z[1] - z[0] - z[2]])
    x /= np.sqrt(np.sum(x * x, axis=0))
    y -= np.sum(x * y, axis=0) * x
    y /= np.sqrt(np.sum(y * y, axis=0))
    return o, x, y, np.cross(x, y, axis=0)


def _matrix(x, y, zax) -> np.ndarray:
    """(N, 3, 3) rotation with columns x, y, z given as (3, N) arrays."""
    return np.ascontiguousarray(np.stack([x, y, zax]).transpose(2, 1, 0))


def frame_from_triangle(P: np.ndarray, circumradius: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose (o (N, 3), R (N, 3, 3)) of the frame whose triangle circumradius * u_j sits at the
    points P : (N, 3, 3), one point per row, each in its leg plane."""
    rho = np.einsum("njk,jk->jn", P, RADIAL)
    o, x, y, zax = _axes(rho, P[:, :, 2].T, circumradius)
    return o.T, _matrix(x, y, zax)


def outer_pose(rho: np.ndarray, z: np.ndarray, e1: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose (o1, R1) of {n11} in {n10} from the B_1j in leg-plane coordinates (3, N)."""
    o, x, y, zax = _axes(rho, z, e1)
    return o.T, _matrix(x, y, zax)


def inner_pose(rho: np.ndarray, z: np.ndarray, E2: float) -> tuple[np.ndarray, np.ndarray]:
    """Pose (o2_local, R2) of {n21} in {n20} from the A_2j seen in {n21}, (3, N) each."""
    o, x, y, zax = _axes(rho, z, E2)
    # R2 is the transpose of (x y z): its columns are the rows of that matrix.
    R2 = np.ascontiguousarray(np.stack([x, y, zax]).transpose(2, 0, 1))
    o2l = -np.stack([np.sum(x * o, axis=0), np.sum(y * o, axis=0), np.sum(zax * o, axis=0)])
    return np.ascontiguousarray(o2l.T), R2


def elbow_points(m: Machine, theta: np.ndarray) -> np.ndarray:
    """C_1j = A_1j + d1_j (cos theta_j (-u_j) + sin theta_j z) in {n10} (Eq. 14). (N, 3, 3)."""
    return plane_points(*elbow_plane(m.E1, m.d1, np.asarray(theta, dtype=float).T))


def _platform_points(o, R, radius):
    """Components (3, 3 legs, N) of o + radius R u_j, from o (N, 3) and R (N, 3, 3)."""
    col_x, col_y = R[:, :, 0].T, R[:, :, 1].T  # (3 components, N)
    return o.T[:, None, :] + radius * (col_x[:, None, :] * RADIAL[None, :, 0:1]
                                       + col_y[:, None, :] * RADIAL[None, :, 1:2])


def outer_constraint_residuals(
    m: Machine, theta: np.ndarray, o1: np.ndarray, R1: np.ndarray
) -> np.ndarray:
    """Joint constraints of the 3-RRS at a pose: plane R_j . B_1j (Eq. 6, 7) and link
    |B_1j - C_1j| - d2, from the pose alone. theta (N, 3); returns (N, 6) [m]."""
    B = _platform_points(o1, R1, m.e1)  # (3, 3, N)
    plane = AXES[:, 0:1] * B[0] + AXES[:, 1:2] * B[1]  # R_j has no z component
    rho_c, z_c = elbow_plane(m.E1, m.d1, np.asarray(theta, dtype=float).T)
    dx = B[0] - rho_c * RADIAL[:, 0:1]
    dy = B[1] - rho_c * RADIAL[:, 1:2]
    dz = B[2] - z_c
    link = np.sqrt(dx * dx + dy * dy + dz * dz) - _column(m.d2)
    return np.concatenate([plane, link]).T


def inner_constraint_residuals(
    m: Machine, r: np.ndarray, o2l: np.ndarray, R2: np.ndarray
) -> np.ndarray:
    """Joint constraints of the 3-SPR in {n20}: revolute plane (R2 R_j) . (B_2j - A_2j)
    (Eq. 1b, 6) and leg length |B_2j - A_2j| - r_2j (Eq. 15). r (N, 3); returns (N, 6) [m]."""
    leg = _platform_points(o2l, R2, m.e2) - m.E2 * RADIAL.T[:, :, None]  # B_2j - A_2j
    # R2 R_j, with R_j = (a_x, a_y, 0): a_x col_x + a_y col_y.
    col_x, col_y = R2[:, :, 0].T, R2[:, :, 1].T
    axes = col_x[:, None, :] * AXES[None, :, 0:1] + col_y[:, None, :] * AXES[None, :, 1:2]
    plane = np.sum(axes * leg, axis=0)
    length = np.sqrt(np.sum(leg * leg, axis=0)) - np.asarray(r, dtype=float).T
    return np.concatenate([plane, length]).T
