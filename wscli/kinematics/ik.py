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

import os
from dataclasses import dataclass

import numpy as np

from wscli.checks import check_batch, check_point, check_rotations
from wscli.errors import WscliError
from wscli.geometry import AXES, RADIAL, Z_AXIS
from wscli.kinematics import batch
from wscli.kinematics.mechanisms import (
    SQRT3,
    frame_from_triangle,
    inner_constraint_residuals,
    outer_constraint_residuals,
)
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
    """Point p0_j (closest to the origin) and unit direction d_j of each line j of one pose,
    (3, 3) each, or None. Where an inner revolute plane is parallel to its outer leg plane
    (R turns R_j into itself, as at the level pose) the joint lies in both planes only if they
    coincide, and then anywhere in them: a continuum, IKContinuum."""
    p0, d, ok = _batch_lines(o2[None], R[None], e2)
    if ok[0]:
        return p0[0], d[0]
    B2 = o2 + (R @ (e2 * RADIAL).T).T
    flat = np.linalg.norm(np.cross(AXES, (R @ AXES.T).T), axis=1) < 1e-9
    if np.all(np.abs(np.sum(AXES[flat] * B2[flat], axis=1)) < 1e-9):
        raise IKContinuum(
            "a continuum of actuator sets reaches this pose (a singular pose: with "
            "E2 = e1 a level terminal platform can only sit on the z axis, and there "
            "both mechanisms trade vertical motion)")
    return None


def _actuators(m, P: np.ndarray, o2: np.ndarray, R: np.ndarray):
    """Actuators and outer pose implied by shared joints P (K, 3, 3) of terminal poses o2
    (K, 3), R (K, 3, 3) (Eq. 14, 15), the largest joint-constraint residual of both
    mechanisms, and whether every leg reaches its joint.
    returns q (K, 6), o1 (K, 3), R1 (K, 3, 3), residual (K,) [m], reach (K,)"""
    # Elbow-out leg angles (Eq. 14): angle of A->B from the inward direction, plus the angle
    # between A->B and the lower link.
    rho, z = np.einsum("kjx,jx->kj", P, RADIAL), P @ Z_AXIS
    L = np.hypot(m.E1 - rho, z)
    cos12 = (m.d1**2 + L**2 - m.d2**2) / (2.0 * m.d1 * L)
    reach = np.all(np.abs(cos12) <= 1.0, axis=1)
    theta = np.arctan2(z, m.E1 - rho) + np.arccos(np.clip(cos12, -1.0, 1.0))
    B2 = o2[:, None, :] + m.e2 * np.einsum("nik,jk->nji", R, RADIAL)  # Eq. 5c
    r = np.linalg.norm(B2 - P, axis=2)
    o1, R1 = frame_from_triangle(P, m.e1)
    R1t = np.swapaxes(R1, 1, 2)
    o2l = np.einsum("kij,kj->ki", R1t, o2 - o1)
    res = np.maximum(
        np.abs(outer_constraint_residuals(m, theta, o1, R1)).max(axis=1),
        np.abs(inner_constraint_residuals(m, r, o2l, R1t @ R)).max(axis=1))
    return np.concatenate([theta, r], axis=1), o1, R1, res, reach


def solve_ik(sim: Simulator, o2: np.ndarray, R: np.ndarray) -> list[IKSolution]:
    """All real solutions for the terminal pose (o2 (3,) [m], R (3, 3)), home branch first.

    Solutions whose legs cannot reach their joint are dropped; every solution returned
    satisfies all joint constraints of both mechanisms to TOL.constraint_m, and is on the
    home branch when forward kinematics of its actuators gives back the pose.

    Example, the paper's Section 8 start pose on the bundled paper design:

    >>> from wscli.config import load_design
    >>> from wscli.geometry import Machine
    >>> from wscli.rotations import matrix_from_euler_xyx
    >>> sim = Simulator(Machine.from_design(load_design()))
    >>> R = matrix_from_euler_xyx(np.deg2rad([5.8, 10.2, 2.6]))
    >>> best = solve_ik(sim, np.array([-0.19, 0.16, 0.45]), R)[0]
    >>> np.rad2deg(best.theta).round(2).tolist(), best.r.round(4).tolist()
    ([104.0, 113.84, 115.85], [1.2953, 1.0593, 1.0704])
    >>> best.home_branch, best.within_limits
    (True, True)
    """
    m = sim.machine
    if not m.shared_joints:
        raise IKUnsupported(
            f"inverse kinematics needs E2 == e1 (shared joints A_2j = B_1j, paper Section 3.1); "
            f"this design has E2 = {m.E2} m, e1 = {m.e1} m")
    o2 = check_point(o2, "o2")
    R = check_rotations(R, "R")
    if R.shape != (3, 3):
        raise ValueError(f"R: expected shape (3, 3), got shape {R.shape}")
    side = SQRT3 * m.e1
    lines = _lines(o2, R, m.e2)
    if lines is None:
        return []
    p0, d = (np.broadcast_to(x, (1, 3, 3)) for x in lines)
    _, t = _batch_candidates(p0, d, side, TOL.mode_samples)
    if len(t) == 0:
        return []
    K = len(t)
    p0, d = np.broadcast_to(p0, (K, 3, 3)), np.broadcast_to(d, (K, 3, 3))
    t = _batch_polish(t, p0, d, side, steps=8)
    P = p0 + t[:, :, None] * d  # (K, 3, 3) shared joints
    q, o1, R1, res, reach = _actuators(m, P, np.broadcast_to(o2, (K, 3)),
                                       np.broadcast_to(R, (K, 3, 3)))
    keep = reach & (res <= TOL.constraint_m)
    q, o1, R1, res = q[keep], o1[keep], R1[keep], res[keep]
    # Distinct solutions only (brackets on two branches can find the same root).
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


#: Samples in t_1 per branch for :func:`home_ik` (cosine-spaced; :func:`solve_ik` uses
#: TOL.mode_samples). A root pair closer than the spacing can be missed; maps say so.
BATCH_SAMPLES = 384
_BATCH_CHUNK = 4096  # poses per chunk: (chunk, samples) work arrays stay near 12 MB
_BISECTIONS = 40  # on the cosine parameter; Newton polishes afterwards
#: Fewer poses than this stay on NumPy: a single ``wscli ik`` never waits for the compiler.
COMPILED_MIN_POSES = 64


def use_compiled() -> bool:
    """The compiled root search unless WSCLI_KERNEL=numpy asks for NumPy (as for FK)."""
    return batch.available() and os.environ.get("WSCLI_KERNEL", "auto") != "numpy"

#: :class:`HomeIK` status codes, from worst to best.
NO_SOLUTION, BEYOND_LIMITS, OTHER_MODE, REACHABLE = 0, 1, 2, 3
STATUS_NAMES = ("no solution", "beyond actuator limits", "other assembly mode only", "reachable")


@dataclass(frozen=True)
class HomeIK:
    """Inverse kinematics of N terminal poses on the home branch (:func:`home_ik`).

    q : (N, 6) actuators (NaN unless status == REACHABLE); status : (N,) int, one of
    NO_SOLUTION (no real solution: beyond the legs' reach or a singular pose), BEYOND_LIMITS
    (solutions exist, none within the actuator limits), OTHER_MODE (within the limits only on
    another assembly mode) or REACHABLE.
    """

    q: np.ndarray
    status: np.ndarray


def _batch_lines(o2: np.ndarray, R: np.ndarray, e2: float):
    """Per pose, the line of each shared joint P_j: on outer leg plane j (R_j . P = 0, Eq. 7)
    and on the plane through B_2j normal to the inner revolute axis R R_j (Eq. 6, 8).
    p0 (N, 3, 3) the points closest to the origin, d (N, 3, 3) unit directions, ``ok`` (N,)
    False where an inner revolute plane is parallel to its outer leg plane (no line)."""
    B2 = o2[:, None, :] + e2 * np.einsum("nik,jk->nji", R, RADIAL)
    w = np.einsum("nik,jk->nji", R, AXES)
    d = np.cross(AXES[None], w)
    norm = np.linalg.norm(d, axis=-1)
    ok = np.all(norm > 1e-9, axis=1)
    d = d / np.where(norm > 1e-9, norm, 1.0)[..., None]
    A = np.stack([np.broadcast_to(AXES, w.shape), w, d], axis=2)  # (N, 3 lines, 3 rows, 3)
    rhs = np.stack([np.zeros(w.shape[:2]), np.sum(w * B2, axis=-1), np.zeros(w.shape[:2])], -1)
    A[~ok] = np.eye(3)
    p0 = np.linalg.solve(A, rhs[..., None])[..., 0]
    return p0, d, ok


def _batch_interval(p0, d, j: int, side: float):
    """Range (lo, hi) of t_1 for which line j has points at distance s from P_1(t_1), for N
    poses; NaN where there is none (or the lines are parallel)."""
    w0 = p0[:, 0] - p0[:, j]
    dd = np.sum(d[:, j] * d[:, 0], axis=-1)
    A = dd * dd - 1.0
    dw = np.sum(d[:, j] * w0, axis=-1)
    B = 2.0 * dw * dd - 2.0 * np.sum(w0 * d[:, 0], axis=-1)
    C = dw**2 - np.sum(w0 * w0, axis=-1) + side * side
    disc = B * B - 4.0 * A * C
    bad = (A > -1e-12) | (disc < 0.0)
    A = np.where(bad, -1.0, A)
    root = np.sqrt(np.maximum(disc, 0.0))
    a, b = (-B + root) / (2.0 * A), (-B - root) / (2.0 * A)
    return np.where(bad, np.nan, np.minimum(a, b)), np.where(bad, np.nan, np.maximum(a, b))


def _coefficients(p0, d) -> np.ndarray:
    """Per-pose scalars that make :func:`_batch_g` cheap: with P1 = p0_1 + t_1 d_1, the
    distances from P1 to line j and from line 2 to line 3 are quadratics in the parameters.
    p0, d (..., 3, 3) -> (..., 12)."""
    dot = lambda a, b: np.sum(a * b, axis=-1)  # noqa: E731
    w2, w3 = p0[..., 0, :] - p0[..., 1, :], p0[..., 0, :] - p0[..., 2, :]
    c = p0[..., 1, :] - p0[..., 2, :]
    d1, d2, d3 = d[..., 0, :], d[..., 1, :], d[..., 2, :]
    return np.stack([dot(w2, d2), dot(d1, d2), dot(w2, w2), dot(w2, d1),
                     dot(w3, d3), dot(d1, d3), dot(w3, w3), dot(w3, d1),
                     dot(c, c), dot(c, d2), dot(d2, d3), dot(c, d3)], axis=-1)


def _batch_g(t1, k, side, branch, params=True):
    """Line parameters (..., 3) and the closing distance residual |P2 - P3|^2 - s^2 for t_1
    (...) of poses with coefficients k (..., 12) from :func:`_coefficients`."""
    ts = [t1]
    for base, sign in ((0, 1.0 - 2.0 * (branch // 2)), (4, 1.0 - 2.0 * (branch % 2))):
        b = k[..., base] + t1 * k[..., base + 1]  # (P1 - p0_j) . d_j
        ww = k[..., base + 2] + 2.0 * t1 * k[..., base + 3] + t1 * t1  # |P1 - p0_j|^2
        ts.append(b + sign * np.sqrt(np.maximum(b * b - ww + side * side, 0.0)))
    t2, t3 = ts[1], ts[2]
    # |c + t2 d2 - t3 d3|^2 with c = p0_2 - p0_3
    dist2 = (k[..., 8] + t2 * t2 + t3 * t3 + 2.0 * t2 * k[..., 9] - 2.0 * t3 * k[..., 11]
             - 2.0 * t2 * t3 * k[..., 10])
    return (np.stack(ts, axis=-1) if params else None), dist2 - side * side


def _batch_candidates(p0, d, side: float, samples: int):
    """All bracketed roots of N poses: (pose index (K,), line parameters (K, 3))."""
    lo2, hi2 = _batch_interval(p0, d, 1, side)
    lo3, hi3 = _batch_interval(p0, d, 2, side)
    lo, hi = np.fmax(lo2, lo3), np.fmin(hi2, hi3)
    live = np.flatnonzero(np.isfinite(lo) & np.isfinite(hi) & (lo < hi))
    mid, half = 0.5 * (lo[live] + hi[live]), 0.5 * (hi[live] - lo[live])
    phi = np.linspace(0.0, np.pi, samples)
    coef = _coefficients(p0[live], d[live])
    if use_compiled() and len(live) >= COMPILED_MIN_POSES:
        rows, t = batch.ik_roots(coef, mid, half, side, phi, _BISECTIONS)
        return live[rows], t
    rows, found = [], []
    for branch in range(4):
        _, g = _batch_g(mid[:, None] + half[:, None] * np.cos(phi), coef[:, None], side,
                        branch, params=False)
        n, j = np.nonzero(np.sign(g[:, :-1]) != np.sign(g[:, 1:]))
        a, b, ga = phi[j], phi[j + 1], g[n, j]
        ck, mk, hk = coef[n], mid[n], half[n]
        for _ in range(_BISECTIONS):
            c = 0.5 * (a + b)
            gc = _batch_g(mk + hk * np.cos(c), ck, side, branch, params=False)[1]
            left = np.sign(gc) == np.sign(ga)
            a, b, ga = np.where(left, c, a), np.where(left, b, c), np.where(left, gc, ga)
        rows.append(live[n])
        found.append(_batch_g(mk + hk * np.cos(0.5 * (a + b)), ck, side, branch)[0])
    return np.concatenate(rows), np.concatenate(found).reshape(-1, 3)


def _batch_polish(t, p0, d, side: float, steps: int = 3):
    """Newton on the three distance equations in (t_1, t_2, t_3), lines p0, d (K, 3, 3) per
    candidate; the bisected roots are already close, so a few steps reach the constraint
    tolerance. (K, 3) -> (K, 3)."""
    pairs = ((0, 1), (1, 2), (2, 0))
    for _ in range(steps):
        P = p0 + t[:, :, None] * d
        F = np.stack([np.sum((P[:, i] - P[:, j]) ** 2, axis=1) - side**2 for i, j in pairs], 1)
        J = np.zeros((len(t), 3, 3))
        for k, (i, j) in enumerate(pairs):
            diff = P[:, i] - P[:, j]
            J[:, k, i] = 2.0 * np.sum(diff * d[:, i], axis=1)
            J[:, k, j] = -2.0 * np.sum(diff * d[:, j], axis=1)
        # A double root (two solutions merging) makes J singular: leave that candidate as
        # it is; the constraint check afterwards keeps it only if it is a solution.
        regular = np.abs(np.linalg.det(J)) > 1e-300
        step = np.zeros_like(t)
        step[regular] = np.linalg.solve(J[regular], F[regular, :, None])[..., 0]
        t = t - step
    return t


def _home_ik_chunk(sim: Simulator, o2, R, samples: int):
    m = sim.machine
    N = len(o2)
    side = SQRT3 * m.e1
    p0, d, ok = _batch_lines(o2, R, m.e2)
    status = np.full(N, NO_SOLUTION)
    q_out = np.full((N, 6), np.nan)
    idx = np.flatnonzero(ok)
    if not len(idx):
        return q_out, status
    rows, t = _batch_candidates(p0[idx], d[idx], side, samples)
    rows = idx[rows]
    t = _batch_polish(t, p0[rows], d[rows], side)
    P = p0[rows] + t[:, :, None] * d[rows]
    q, _, _, res, reach = _actuators(m, P, o2[rows], R[rows])
    solution = reach & (res <= TOL.constraint_m)
    rows, q = rows[solution], q[solution]
    status[rows] = BEYOND_LIMITS
    within = np.all((q >= m.lower - TOL.limit_slack) & (q <= m.upper + TOL.limit_slack), 1)
    rows, q = rows[within], q[within]
    status[rows] = OTHER_MODE
    fk = sim.fk(q, bulk=True)
    home = fk.assembled & (np.linalg.norm(fk.o2 - o2[rows], axis=1) < TOL.same_pose_m) & (
        np.linalg.norm(fk.R - R[rows], axis=(1, 2)) < TOL.same_pose_rot)
    # A pose can have several home-branch solutions within the limits (working modes), and
    # two brackets may find the same one twice: keep the one nearest home, as solve_ik does.
    rows, q = rows[home], q[home]
    near = np.max(np.abs(q - m.home) / (m.upper - m.lower), axis=1)
    order = np.lexsort((near, rows))
    rows, q = rows[order], q[order]
    first = np.r_[True, rows[1:] != rows[:-1]][:len(rows)]
    status[rows[first]] = REACHABLE
    q_out[rows[first]] = q[first]
    return q_out, status


def home_ik(sim: Simulator, o2: np.ndarray, R: np.ndarray,
            samples: int = BATCH_SAMPLES) -> HomeIK:
    """Inverse kinematics of N terminal poses, keeping the home-branch solution within the
    limits (Eq. 7-15 as :func:`solve_ik`, vectorized over poses).

    o2 : (N, 3) [m]; R : (3, 3) or (N, 3, 3) terminal orientation. Every solution returned
    satisfies all joint constraints to TOL.constraint_m and its forward kinematics on the home
    branch gives back the pose.
    """
    m = sim.machine
    if not m.shared_joints:
        raise IKUnsupported(
            f"inverse kinematics needs E2 == e1 (shared joints A_2j = B_1j, paper Section 3.1); "
            f"this design has E2 = {m.E2} m, e1 = {m.e1} m")
    o2 = check_batch(o2, "o2", 3)
    R = check_rotations(R, "R")
    if R.shape not in ((3, 3), (len(o2), 3, 3)):
        raise ValueError(f"R: expected shape (3, 3) or ({len(o2)}, 3, 3), got shape {R.shape}")
    R = np.broadcast_to(R, (len(o2), 3, 3))
    q = np.full((len(o2), 6), np.nan)
    status = np.zeros(len(o2), dtype=int)
    for s in range(0, len(o2), _BATCH_CHUNK):
        q[s:s + _BATCH_CHUNK], status[s:s + _BATCH_CHUNK] = _home_ik_chunk(
            sim, o2[s:s + _BATCH_CHUNK], R[s:s + _BATCH_CHUNK], samples)
    return HomeIK(q, status)
