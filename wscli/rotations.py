"""Rotation matrices and XYX Euler angles (paper Eq. 3c), batched over a leading axis."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from wscli.checks import check_matrices, check_rotations, check_vectors

# Below this |sin(beta)| the XYX angles alpha and lambda are not separable (beta = 0 is home).
_GIMBAL_EPS = 1e-12


def matrix_from_euler_xyx(angles: np.ndarray) -> np.ndarray:
    """R = Rx(alpha) @ Ry(beta) @ Rx(lambda) (Eq. 3c).

    angles : (..., 3) float, (alpha, beta, lambda) [rad]
    returns : (..., 3, 3) float
    """
    angles = check_vectors(angles, "angles")
    ca, cb, cl = np.cos(angles).T
    sa, sb, sl = np.sin(angles).T
    R = np.empty(angles.shape[:-1] + (3, 3))
    R[..., 0, 0] = cb.T
    R[..., 0, 1] = (sb * sl).T
    R[..., 0, 2] = (sb * cl).T
    R[..., 1, 0] = (sa * sb).T
    R[..., 1, 1] = (ca * cl - sa * cb * sl).T
    R[..., 1, 2] = (-ca * sl - sa * cb * cl).T
    R[..., 2, 0] = (-ca * sb).T
    R[..., 2, 1] = (sa * cl + ca * cb * sl).T
    R[..., 2, 2] = (-sa * sl + ca * cb * cl).T
    return R


def euler_xyx_from_matrix(R: np.ndarray) -> np.ndarray:
    """XYX angles of R, of the two sets (alpha, beta, lambda) and (alpha +- pi, -beta,
    lambda +- pi) the one with the smaller |alpha| + |lambda|, so a pose near the level one
    reads as small angles; where alpha and lambda are not separable (beta = 0 or pi),
    lambda = 0. A NaN matrix (a sample that did not assemble) gives NaN angles.

    R : (..., 3, 3) float
    returns : (..., 3) float [rad]
    """
    R = check_rotations(R, "R", allow_nan=True)
    # arctan2, not arccos(R00): arccos loses beta to rounding near 0 and pi (|sin beta| below
    # 1e-8 would read as beta = 0 while alpha and lambda still come from the regular branch).
    sin_beta = np.hypot(R[..., 1, 0], R[..., 2, 0])
    beta = np.arctan2(sin_beta, R[..., 0, 0])
    regular = sin_beta > _GIMBAL_EPS
    alpha = np.where(
        regular, np.arctan2(R[..., 1, 0], -R[..., 2, 0]), np.arctan2(R[..., 2, 1], R[..., 1, 1])
    )
    lam = np.where(regular, np.arctan2(R[..., 0, 1], R[..., 0, 2]), 0.0)
    alt_alpha = alpha - np.copysign(np.pi, alpha)
    alt_lam = lam - np.copysign(np.pi, lam)
    flip = regular & (np.abs(alt_alpha) + np.abs(alt_lam) < np.abs(alpha) + np.abs(lam))
    out = np.stack([np.where(flip, alt_alpha, alpha), np.where(flip, -beta, beta),
                    np.where(flip, alt_lam, lam)], axis=-1)
    out[np.isnan(R).any(axis=(-2, -1))] = np.nan  # a sample that did not assemble
    return out


def skew(v: np.ndarray) -> np.ndarray:
    """S(v) with S(v) @ h = v x h (Eq. 28). v : (..., 3) -> (..., 3, 3)."""
    v = check_vectors(v, "v")
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def vee(S: np.ndarray) -> np.ndarray:
    """Inverse of :func:`skew` on the skew part of S. (..., 3, 3) -> (..., 3)."""
    S = check_matrices(S, "S")
    return 0.5 * np.stack(
        [S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]],
        axis=-1,
    )


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (unit axis x angle, the matrix logarithm) of rotations.

    R : (N, 3, 3) float; returns : (N, 3) float [rad]
    """
    return Rotation.from_matrix(check_rotations(R, "R")).as_rotvec()


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Angles [rad] of rotations, the norm of :func:`rotation_vector`, without its axes:
    atan2(|vee(R)|, (tr R - 1) / 2), accurate at every angle (the arccos of the trace alone
    loses half the digits near 0 and pi). A seventh of the time of the rotation vectors on
    200,000 matrices; unchecked, for matrices that are rotations by construction.

    R : (N, 3, 3) float; returns : (N,) float [rad] in [0, pi]
    """
    return np.arctan2(np.linalg.norm(vee(R), axis=1),
                      0.5 * (R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0))


def matrix_from_rpy(angles: np.ndarray) -> np.ndarray:
    """R = Rz(yaw) @ Ry(pitch) @ Rx(roll) (DESIGN.md s.7: roll, pitch, yaw about {n10}'s axes).

    angles : (..., 3) float, (roll, pitch, yaw) [rad]; returns (..., 3, 3)
    """
    angles = check_vectors(angles, "angles")
    flat = angles.reshape(-1, 3)
    R = Rotation.from_euler("ZYX", flat[:, ::-1]).as_matrix()
    return R.reshape(angles.shape[:-1] + (3, 3))


def rpy_from_matrix(R: np.ndarray) -> np.ndarray:
    """(roll, pitch, yaw) of R = Rz(yaw) Ry(pitch) Rx(roll), pitch in [-90, 90] deg (at
    pitch +-90 deg roll and yaw are not separable: roll = 0). NaN for a NaN matrix.

    R : (..., 3, 3); returns (..., 3) [rad]
    """
    R = check_rotations(R, "R", allow_nan=True)
    pitch = np.arctan2(-R[..., 2, 0], np.hypot(R[..., 0, 0], R[..., 1, 0]))
    regular = np.hypot(R[..., 0, 0], R[..., 1, 0]) > _GIMBAL_EPS
    roll = np.where(regular, np.arctan2(R[..., 2, 1], R[..., 2, 2]), 0.0)
    yaw = np.where(regular, np.arctan2(R[..., 1, 0], R[..., 0, 0]),
                   np.arctan2(-R[..., 0, 1], R[..., 1, 1]))
    return np.stack([roll, pitch, yaw], axis=-1)


_AXIS = {"x": 0, "y": 1, "z": 2}


def _turns(axis: int, angle: np.ndarray) -> np.ndarray:
    """Rotations by ``angle`` (...,) about base axis 0, 1 or 2. (..., 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(np.shape(angle) + (3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3
    R[..., axis, axis] = 1.0
    R[..., i, i], R[..., i, j], R[..., j, i], R[..., j, j] = c, -s, s, c
    return R


def euler_motion(sequence: str, angles, rates, accelerations):
    """Rotation, angular velocity and angular acceleration in the base frame of
    R = R_a(x1) R_b(x2) R_c(x3) (each R_k about the base axis named by ``sequence``, e.g.
    "xyx" for Eq. 3c, "zyx" for Rz(yaw) Ry(pitch) Rx(roll) with x = (yaw, pitch, roll)).

    With u1 = a, u2 = R_a b, u3 = R_a R_b c: omega = sum xdot_k u_k and
    epsilon = sum xddot_k u_k + xdot_1 xdot_2 u1 x u2 + xdot_3 (xdot_1 u1 + xdot_2 u2) x u3.

    angles, rates, accelerations : (..., 3) [rad, rad/s, rad/s^2]
    returns R (..., 3, 3), omega (..., 3), epsilon (..., 3)
    """
    x, xd, xdd = (np.asarray(v, dtype=float) for v in (angles, rates, accelerations))
    k = [_AXIS[ch] for ch in sequence.lower()]
    Ra, Rb, Rc = (_turns(k[i], x[..., i]) for i in range(3))
    unit = np.eye(3)
    u1 = np.broadcast_to(unit[k[0]], x.shape)
    u2 = np.einsum("...ij,j->...i", Ra, unit[k[1]])
    Rab = Ra @ Rb
    u3 = np.einsum("...ij,j->...i", Rab, unit[k[2]])
    d = [xd[..., i:i + 1] for i in range(3)]
    dd = [xdd[..., i:i + 1] for i in range(3)]
    omega = d[0] * u1 + d[1] * u2 + d[2] * u3
    eps = (dd[0] * u1 + dd[1] * u2 + dd[2] * u3 + d[0] * d[1] * np.cross(u1, u2)
           + d[2] * np.cross(d[0] * u1 + d[1] * u2, u3))
    return Rab @ Rc, omega, eps
