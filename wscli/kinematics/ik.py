"""Inverse kinematics of the whole S-PM (paper Section 3.1, Eq. 7-15).

Given the terminal pose (o2, R), each inner platform joint B_2j = o2 + R e2 u_j is known (Eq. 5c).
With E2 = e1 the shared joint P_j = B_1j = A_2j lies on outer leg plane j (R_j . P = 0, Eq. 7)
and on the plane through B_2j normal to the inner revolute axis R R_j (Eq. 6, 8): a known line.
Three points on three lines forming an equilateral triangle of side sqrt3 e1 (Eq. 9) have up to
eight solutions (the paper's degree-8 polynomial, Eq. 13). Each gives theta from the planar
two-link leg, elbow out (Eq. 14), and r = |B_2j - A_2j| (Eq. 15).

The solutions are found by the same one-unknown reduction as the forward kinematics: for t_1
on line 1, the points of lines 2 and 3 at distance s follow in closed form (two each); the
remaining distance equation is a function of t_1 whose sign changes bracket the roots.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wscli.errors import WscliError
from wscli.geometry import AXES, RADIAL, Z_AXIS
from wscli.kinematics.mechanisms import (
    SQRT3,
    frame_from_triangle,
    inner_constraint_residuals,
    outer_constraint_residuals,
)
from wscli.kinematics.roots import sign_change_roots
from wscli.kinematics.simulator import Simulator
from wscli.tolerances import TOL


class IKUnsupported(WscliError):
    """The design is outside what the inverse kinematics solves."""


class IKContinuum(WscliError):
    """The pose is reached by a continuum of actuator sets: no finite list of solutions."""


@dataclass(frozen=True)
class IKSolution:
    """One inverse-kinematics solution: actuators and the outer platform pose it implies."""

    theta: np.ndarray  # (3,) [rad]
    r: np.ndarray  # (3,) [m]
    o1: np.ndarray  # (3,) [m]
    R1: np.ndarray  # (3, 3)
    within_limits: bool
    home_branch: bool
    residual: float  # largest joint-constraint residual of both mechanisms [m]

    @property
    def q(self) -> np.ndarray:
        return np.concatenate([self.theta, self.r])


def _lines(o2: np.ndarray, R: np.ndarray, e2: float):
    """Point p0_j (closest to the origin) and unit direction d_j of each line j. (3, 3) each."""
    B2 = o2 + (R @ (e2 * RADIAL).T).T
    w = (R @ AXES.T).T  # inner revolute axes in {n10}
    d = np.cross(AXES, w)
    norm = np.linalg.norm(d, axis=1)
    flat = norm < 1e-9
    if np.any(flat):
        # Inner revolute plane parallel to the outer leg plane (R turns R_j into itself, as at
        # the level pose): the joint lies in both planes only if they coincide, and then
        # anywhere in them.
        if np.all(np.abs(np.sum(AXES[flat] * B2[flat], axis=1)) < 1e-9):
            raise IKContinuum(
                "a continuum of actuator sets reaches this pose (a singular pose: with "
                "E2 = e1 a level terminal platform can only sit on the z axis, and there "
                "both mechanisms trade vertical motion)")
        return None
    d = d / norm[:, None]
    p0 = np.empty((3, 3))
    for j in range(3):  # three 3x3 solves, not a loop over samples
        A = np.stack([AXES[j], w[j], d[j]])
        p0[j] = np.linalg.solve(A, [0.0, w[j] @ B2[j], 0.0])
    return p0, d, B2


def _interval(p0, d, j: int, side: float):
    """Range of t_1 for which line j has points at distance s from P_1(t_1), or None."""
    w0 = p0[0] - p0[j]
    dd = d[j] @ d[0]
    A = dd * dd - 1.0
    B = 2.0 * (d[j] @ w0) * dd - 2.0 * (w0 @ d[0])
    C = (d[j] @ w0) ** 2 - w0 @ w0 + side * side
    if A > -1e-12:
        return None  # parallel lines: not a configuration of this machine
    disc = B * B - 4.0 * A * C
    if disc < 0.0:
        return None
    root = np.sqrt(disc)
    return sorted(((-B + root) / (2.0 * A), (-B - root) / (2.0 * A)))


def _partners(P1: np.ndarray, p0j: np.ndarray, dj: np.ndarray, side: float):
    """t_j of the two points on line j at distance s from each P1 (M, 3). returns (M,) x 2."""
    w = P1 - p0j
    b = w @ dj
    root = np.sqrt(np.maximum(b * b - np.sum(w * w, axis=1) + side * side, 0.0))
    return b + root, b - root


def _candidates(p0, d, side: float, samples: int) -> np.ndarray:
    """Brackets and bisects the roots in t_1. returns (K, 3) line parameters (unpolished)."""
    i2, i3 = _interval(p0, d, 1, side), _interval(p0, d, 2, side)
    if i2 is None or i3 is None:
        return np.empty((0, 3))
    lo, hi = max(i2[0], i3[0]), min(i2[1], i3[1])
    if lo >= hi:
        return np.empty((0, 3))
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)

    def g(phi, branch):
        t1 = mid + half * np.cos(phi)  # dense near the ends, where the roots change fastest
        P1 = p0[0] + t1[:, None] * d[0]
        t2 = _partners(P1, p0[1], d[1], side)[branch // 2]
        t3 = _partners(P1, p0[2], d[2], side)[branch % 2]
        P2, P3 = p0[1] + t2[:, None] * d[1], p0[2] + t3[:, None] * d[2]
        return np.stack([t1, t2, t3], axis=1), np.sum((P2 - P3) ** 2, axis=1) - side * side

    phi = np.linspace(0.0, np.pi, samples)
    found = []
    for branch in range(4):
        roots = sign_change_roots(lambda p, b=branch: g(p, b)[1], phi)
        if roots.size:
            found.append(g(roots, branch)[0])
    return np.concatenate(found) if found else np.empty((0, 3))


def _polish(t: np.ndarray, p0, d, side: float) -> np.ndarray:
    """Newton on the three distance equations in (t_1, t_2, t_3). (K, 3) -> (K, 3)."""
    pairs = ((0, 1), (1, 2), (2, 0))
    for _ in range(8):
        P = p0[None] + t[:, :, None] * d[None]
        F = np.stack([np.sum((P[:, i] - P[:, j]) ** 2, axis=1) - side**2 for i, j in pairs], 1)
        J = np.zeros((len(t), 3, 3))
        for k, (i, j) in enumerate(pairs):
            diff = P[:, i] - P[:, j]
            J[:, k, i] = 2.0 * diff @ d[i]
            J[:, k, j] = -2.0 * diff @ d[j]
        # A double root (two solutions merging) makes J singular: leave that candidate as
        # it is; the constraint check afterwards keeps it only if it is a solution.
        regular = np.abs(np.linalg.det(J)) > 1e-300
        step = np.zeros_like(t)
        step[regular] = np.linalg.solve(J[regular], F[regular, :, None])[..., 0]
        t = t - step
    return t


def solve_ik(sim: Simulator, o2: np.ndarray, R: np.ndarray) -> list[IKSolution]:
    """All real solutions for the terminal pose (o2 (3,) [m], R (3, 3)), home branch first.

    Solutions whose legs cannot reach their joint are dropped; every solution returned
    satisfies all joint constraints of both mechanisms to TOL.constraint_m, and is on the
    home branch when forward kinematics of its actuators gives back the pose.
    """
    m = sim.machine
    if not m.shared_joints:
        raise IKUnsupported(
            f"inverse kinematics needs E2 == e1 (shared joints A_2j = B_1j, paper Section 3.1); "
            f"this design has E2 = {m.E2} m, e1 = {m.e1} m")
    o2 = np.asarray(o2, dtype=float)
    R = np.asarray(R, dtype=float)
    side = SQRT3 * m.e1
    lines = _lines(o2, R, m.e2)
    if lines is None:
        return []
    p0, d, B2 = lines
    t = _candidates(p0, d, side, TOL.mode_samples)
    if len(t) == 0:
        return []
    t = _polish(t, p0, d, side)
    P = p0[None] + t[:, :, None] * d[None]  # (K, 3, 3) shared joints
    # Elbow-out leg angles (Eq. 14): angle of A->B from the inward direction, plus the angle
    # between A->B and the lower link.
    rho, z = np.einsum("kjx,jx->kj", P, RADIAL), P @ Z_AXIS
    L = np.hypot(m.E1 - rho, z)
    cos12 = (m.d1**2 + L**2 - m.d2**2) / (2.0 * m.d1 * L)
    reach = np.all(np.abs(cos12) <= 1.0, axis=1)
    theta = np.arctan2(z, m.E1 - rho) + np.arccos(np.clip(cos12, -1.0, 1.0))
    r = np.linalg.norm(B2[None] - P, axis=2)
    o1, R1 = frame_from_triangle(P, m.e1)
    R1t = np.swapaxes(R1, 1, 2)
    o2l = np.einsum("kij,kj->ki", R1t, o2[None] - o1)
    R2 = R1t @ R
    res = np.maximum(
        np.abs(outer_constraint_residuals(m, theta, o1, R1)).max(axis=1),
        np.abs(inner_constraint_residuals(m, r, o2l, R2)).max(axis=1),
    )
    keep = reach & (res <= TOL.constraint_m)
    theta, r, o1, R1, res = theta[keep], r[keep], o1[keep], R1[keep], res[keep]
    # Distinct solutions only (brackets on two branches can find the same root).
    q = np.concatenate([theta, r], axis=1)
    distinct = [k for k in range(len(q))
                if all(np.max(np.abs(q[k] - q[j])) > TOL.same_mode_rad for j in range(k))]
    q, o1, R1, res = q[distinct], o1[distinct], R1[distinct], res[distinct]
    if len(q) == 0:
        return []
    lo, hi = m.lower, m.upper
    within = np.all((q >= lo - TOL.limit_slack) & (q <= hi + TOL.limit_slack), axis=1)
    fk = sim.fk(q)
    home = fk.assembled & (np.linalg.norm(fk.o2 - o2, axis=1) < TOL.same_pose_m) & (
        np.linalg.norm(fk.R - R, axis=(1, 2)) < TOL.same_pose_rot)
    solutions = [IKSolution(q[k, :3], q[k, 3:], o1[k], R1[k], bool(within[k]), bool(home[k]),
                            float(res[k])) for k in range(len(q))]
    span = hi - lo
    solutions.sort(key=lambda s: (not s.home_branch, not s.within_limits,
                                  float(np.max(np.abs(s.q - m.home) / span))))
    return solutions
