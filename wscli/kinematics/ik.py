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

from wscli.checks import check_batch, check_point, check_rotations
from wscli.errors import WscliError
from wscli.geometry import AXES, RADIAL, Z_AXIS, lengths, turned_rows
from wscli.kinematics import batch
from wscli.kinematics import ik_general as general
from wscli.kinematics.mechanisms import (
    SQRT3,
    frame_from_triangle,
    inner_constraint_residuals,
    outer_constraint_residuals,
)
from wscli.kinematics.simulator import Simulator
from wscli.kinematics.triangle import cyclic_det, cyclic_solve
from wscli.tolerances import TOL


class IKContinuum(WscliError):
    """The pose is reached by a continuum of actuator sets: no finite list of solutions.

    solutions : for each branch of the continuum, its actuator set farthest inside the limits
    (:func:`wscli.kinematics.ik_general.best_heights`), ordered as :func:`solve_ik` orders.
    """

    def __init__(self, message: str, solutions: list | None = None):
        super().__init__(message)
        self.solutions = solutions or []


CONTINUUM = ("a continuum of actuator sets reaches this pose (a level chair: the outer "
             "platform can rise and fall with the inner legs following, and the chair stays)")
CONTINUUM_TURNED = ("a continuum of actuator sets reaches this pose (a singular pose: the "
                    "solutions run along a curve, as where the chair is turned about a leg's "
                    "revolute axis and mirrored legs share the motion)")
#: Below this ratio of the smallest to the largest singular value of the two equations'
#: Jacobian in (a, b) a root counts as lying on a curve of roots (a continuum), not as an
#: isolated solution.
SINGULAR_ROOT = 1e-6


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
    (3, 3) each, or None where an inner revolute plane is parallel to its outer leg plane (R
    turns R_j into itself): the line does not exist, and the general solver takes the pose."""
    p0, d, ok = _batch_lines(o2[None], R[None], e2)
    return (p0[0], d[0]) if ok[0] else None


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
    B2 = o2[:, None, :] + m.e2 * turned_rows(R, RADIAL)  # Eq. 5c
    r = lengths(B2 - P)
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
    home branch when forward kinematics of its actuators gives back the pose (checked within
    the actuator box and BRANCH_MARGIN_CELLS atlas cells beyond it; a solution farther out is
    on no branch the machine can follow).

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
    o2 = check_point(o2, "o2")
    R = check_rotations(R, "R")
    if R.shape != (3, 3):
        raise ValueError(f"R: expected shape (3, 3), got shape {R.shape}")
    C, nz = general.coefficients(m, o2[None], R[None])
    if np.max(np.abs(nz)) < general.LEVEL:
        found = _continuum(sim, o2[None], R[None], C)
        solutions = _solutions(sim, o2, R, *found)
        if solutions:
            raise IKContinuum(CONTINUUM, solutions)
        return []
    lines = _lines(o2, R, m.e2) if m.shared_joints else None
    if lines is not None:
        return _solutions(sim, o2, R, *_line_candidates(m, o2, R, *lines))
    _, *found, singular = _general_candidates(sim, o2[None], R[None], C, nz, _full_grid(sim))
    solutions = _solutions(sim, o2, R, *found)
    if singular.any() and solutions:
        # Keep those farthest inside the limits first, as along a level chair's continuum.
        solutions.sort(key=lambda s: (not s.home_branch, -general.margin(m, s.q)))
        raise IKContinuum(CONTINUUM_TURNED, solutions[:CONTINUUM_KEEP])
    return solutions


def _line_candidates(m, o2, R, p0, d):
    """Solutions of the shared-joint reduction (Section 3.1, Eq. 7-13) for one pose:
    (q (K, 6), o1, R1, residual) of those whose legs reach and whose residual is small."""
    side = SQRT3 * m.e1
    p0, d = (np.broadcast_to(x, (1, 3, 3)) for x in (p0, d))
    _, t = _batch_candidates(p0, d, side, TOL.mode_samples)
    K = len(t)
    p0, d = np.broadcast_to(p0, (K, 3, 3)), np.broadcast_to(d, (K, 3, 3))
    t = _batch_polish(t, p0, d, side, steps=8)
    P = p0 + t[:, :, None] * d  # (K, 3, 3) shared joints
    q, o1, R1, res, reach = _actuators(m, P, np.broadcast_to(o2, (K, 3)),
                                       np.broadcast_to(R, (K, 3, 3)))
    keep = reach & (res <= TOL.constraint_m)
    return q[keep], o1[keep], R1[keep], res[keep]


def _full_grid(sim: Simulator) -> list[general.Grid]:
    """The (a, b) grids of both whole families of outer poses, made once per simulator."""
    if not hasattr(sim, "_ik_full_grid"):
        sim._ik_full_grid = [general.full_grid(sim.machine.e1, f)
                             for f in (general.TURNS, general.HALF_TURNS)]
    return sim._ik_full_grid


def _home_grid(sim: Simulator) -> list[general.Grid]:
    """An (a, b) grid over the outer platform poses of the home branch (its atlas nodes, with
    a margin; all of them turns about horizontal axes, the family of the level home), made
    once per simulator: where :func:`home_ik` looks."""
    if not hasattr(sim, "_ik_home_grid"):
        atlas = sim.outer_atlas
        poses = sim.outer_fk(atlas.q[:, atlas.ok].T)
        R1 = poses.R[poses.assembled]
        a = 0.5 * np.arctan2(2.0 * R1[:, 2, 1], R1[:, 1, 1] + R1[:, 2, 2])
        sb = np.sin(a) * R1[:, 1, 0] - np.cos(a) * R1[:, 2, 0]
        b = np.arctan2(sb, R1[:, 0, 0])
        pad = HOME_GRID_MARGIN
        sim._ik_home_grid = [general.Grid.over((a.min() - pad, a.max() + pad),
                                               (b.min() - pad, b.max() + pad), HOME_GRID,
                                               HOME_GRID, sim.machine.e1)]
    return sim._ik_home_grid


#: How far beyond the actuator box [atlas cells] solve_ik still checks a solution against
#: the home branch.
BRANCH_MARGIN_CELLS = 2
#: Along a continuum, the candidates kept per pose (those farthest inside the limits).
CONTINUUM_KEEP = 4
#: Nodes per axis of the (a, b) grid :func:`home_ik` searches on the general path, and the
#: margin [rad] it adds around the home branch's outer poses.
HOME_GRID = 25
HOME_GRID_MARGIN = 0.1


def _general_candidates(sim: Simulator, o2, R, C, nz, grids: list[general.Grid]):
    """Solutions by the outer platform pose (:mod:`wscli.kinematics.ik_general`) for N
    non-level poses, on the families of ``grids``: (pose index (K,), q (K, 6), o1, R1,
    residual, singular) of those whose legs reach and whose residual is small; ``singular``
    marks roots where the two equations' gradients are parallel, so that the roots form a
    curve: a continuum of actuator sets (a pose turned about a leg's axis, say)."""
    m = sim.machine
    P = general.across(nz)  # (N, 2, 3)
    PC = np.einsum("nij,njf->nif", P, C)
    found = []
    for grid in grids:
        rows, a, b = general.roots(PC, grid, m.e1)
        a, b = general.wrap(a, b)
        F, Fa, Fb = general.basis(a, b, m.e1, derivatives=True, family=grid.family)
        ja, jb = (np.einsum("kif,kf->ki", PC[rows], G) for G in (Fa, Fb))
        with np.errstate(divide="ignore", invalid="ignore"):  # ~ sigma_min / sigma_max of J
            ratio = np.abs(ja[:, 0] * jb[:, 1] - ja[:, 1] * jb[:, 0]) / (
                np.sum(ja * ja, axis=1) + np.sum(jb * jb, axis=1))
        singular = ~(ratio > SINGULAR_ROOT)  # the roots run along a curve here
        A = np.einsum("kjf,kf->kj", C[rows], F)
        n = nz[rows]
        Z = np.sum(n * A, axis=1) / np.sum(n * n, axis=1)
        o1, R1 = general.outer_pose(a, b, Z, m.e1, grid.family)
        q, res, reach = general.actuators_from_outer(m, o1, R1, o2[rows], R[rows])
        keep = reach & (res <= TOL.constraint_m)
        found.append((rows[keep], q[keep], o1[keep], R1[keep], res[keep], singular[keep]))
    return tuple(np.concatenate(parts) for parts in zip(*found, strict=True))


def _continuum(sim: Simulator, o2, R, C, grids: list[general.Grid] | None = None):
    """Level poses: for each root (a, b) of the three plane equations, the height of the outer
    platform farthest inside the limits, on the families of ``grids`` (by default the home
    branch's region and both whole families). (q, o1, R1, residual) for one pose, or with
    ``grids`` (pose index, q, o1, R1, residual) for many."""
    m = sim.machine
    found = []
    # One pose: the home branch's region first (its finer grid finds the best there), then the
    # whole families.
    for grid in grids or _home_grid(sim) + _full_grid(sim):
        rows, a, b = general.level_roots(C, grid, m.e1)
        a, b = general.wrap(a, b)
        Z, value = general.best_heights(m, a, b, o2[rows], R[rows], grid.family)
        # Per pose, the candidates farthest inside the limits (a region of roots gives many).
        order = np.lexsort((-value, rows))
        rows, a, b, Z, value = rows[order], a[order], b[order], Z[order], value[order]
        rank = np.arange(len(rows)) - np.searchsorted(rows, rows)
        ok = np.isfinite(Z) & (rank < CONTINUUM_KEEP)
        rows, a, b, Z = rows[ok], a[ok], b[ok], Z[ok]
        o1, R1 = general.outer_pose(a, b, Z, m.e1, grid.family)
        q, res, reach = general.actuators_from_outer(m, o1, R1, o2[rows], R[rows])
        keep = reach & (res <= TOL.constraint_m)
        found.append((rows[keep], q[keep], o1[keep], R1[keep], res[keep]))
    found = tuple(np.concatenate(parts) for parts in zip(*found, strict=True))
    return found if grids is not None else found[1:]


def _solutions(sim: Simulator, o2, R, q, o1, R1, res) -> list[IKSolution]:
    """Distinct solutions of one pose, each flagged within the limits and on the home branch
    (its forward kinematics gives back the pose), home branch first, then within the limits,
    then nearest home."""
    m = sim.machine
    # Distinct solutions only (brackets on two branches can find the same root).
    distinct = [k for k in range(len(q))
                if all(np.max(np.abs(q[k] - q[j])) > TOL.same_mode_rad for j in range(k))]
    q, o1, R1, res = q[distinct], o1[distinct], R1[distinct], res[distinct]
    if len(q) == 0:
        return []
    lo, hi = m.lower, m.upper
    within = np.all((q >= lo - TOL.limit_slack) & (q <= hi + TOL.limit_slack), axis=1)
    # The home branch is tracked over the actuator box (and a little beyond it): a solution
    # farther out is on no branch the machine can follow, and is not tracked there.
    margin = BRANCH_MARGIN_CELLS * (hi - lo) / (TOL.atlas_nodes - 1)
    near = np.all((q >= lo - margin) & (q <= hi + margin), axis=1)
    home = np.zeros(len(q), dtype=bool)
    if near.any():
        fk = sim.fk(q[near])
        home[near] = fk.assembled & (np.linalg.norm(fk.o2 - o2, axis=1) < TOL.same_pose_m) & (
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
    return batch.compiled()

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
    B2 = o2[:, None, :] + e2 * turned_rows(R, RADIAL)
    w = turned_rows(R, AXES)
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
    tolerance. (K, 3) -> (K, 3). Compiled (batch.polish, the same numbers) unless NumPy is
    asked for."""
    if use_compiled() and len(t) >= COMPILED_MIN_POSES:
        return batch.polish(t, p0, d, side, steps)
    pairs = ((0, 1), (1, 2), (2, 0))
    for _ in range(steps):
        P = p0 + t[:, :, None] * d
        F = np.stack([np.sum((P[:, i] - P[:, j]) ** 2, axis=1) - side**2 for i, j in pairs])
        # Row k of the Jacobian has entries in columns k and k + 1 (pair k joins points k and
        # k + 1): the cyclic matrix [[a0, b0, 0], [0, a1, b1], [b2, 0, a2]], solved by its
        # adjugate (triangle.cyclic_solve), not by LAPACK: 8 times faster on 3 x 3 systems.
        a, b = np.empty((2, 3, len(t)))
        for k, (i, j) in enumerate(pairs):
            diff = P[:, i] - P[:, j]
            a[k] = 2.0 * np.sum(diff * d[:, i], axis=1)
            b[k] = -2.0 * np.sum(diff * d[:, j], axis=1)
        # A double root (two solutions merging) makes J singular: leave that candidate as
        # it is; the constraint check afterwards keeps it only if it is a solution.
        regular = np.abs(cyclic_det(a, b)) > 1e-300
        step = np.where(regular, cyclic_solve(a, b, F), 0.0).T
        t = t - step
    return t


def home_candidates(sim: Simulator, o2, R, samples: int = BATCH_SAMPLES):
    """Every solution of N poses that :func:`home_ik` chooses from, limits not yet applied:
    level poses along their continuum (the heights farthest inside the limits), the others by
    the line kernel (shared joints) or by the outer platform pose (any design).

    returns (pose index (K,), q (K, 6)), each solution's legs reaching and its residual within
    TOL.constraint_m; a pose may have several, on any assembly mode."""
    m = sim.machine
    C, nz = general.coefficients(m, o2, R)
    level = np.max(np.abs(nz), axis=1) < general.LEVEL
    found = [(np.zeros(0, dtype=int), np.zeros((0, 6)))]
    idx = np.flatnonzero(level)
    if len(idx):
        rows, q, *_ = _continuum(sim, o2[idx], R[idx], C[idx], _home_grid(sim))
        found.append((idx[rows], q))
    rest = np.flatnonzero(~level)
    if m.shared_joints and len(rest):
        p0, d, ok = _batch_lines(o2[rest], R[rest], m.e2)
        lined = rest[ok]
        if len(lined):
            found.append(_line_home_candidates(m, o2, R, lined, p0[ok], d[ok], samples))
        rest = rest[~ok]  # a leg-axis turn: no line; the general path takes it
    if len(rest):
        rows, q, *_ = _general_candidates(sim, o2[rest], R[rest], C[rest], nz[rest],
                                          _home_grid(sim))
        found.append((rest[rows], q))
    return np.concatenate([f[0] for f in found]), np.concatenate([f[1] for f in found])


def is_level(m, o2, R) -> np.ndarray:
    """(N,) bool: poses reached by a continuum of actuator sets (a level chair on a design
    whose IK is degenerate there; :func:`home_candidates` takes their best heights)."""
    _, nz = general.coefficients(m, o2, R)
    return np.max(np.abs(nz), axis=1) < general.LEVEL


def on_home_branch(sim: Simulator, q, o2, R) -> np.ndarray:
    """(K,) bool: forward kinematics of q (K, 6) on the home branch gives back the poses
    o2 (K, 3), R (K, 3, 3)."""
    if len(q) == 0:
        return np.zeros(0, dtype=bool)
    fk = sim.fk(q, bulk=True)
    return fk.assembled & (np.linalg.norm(fk.o2 - o2, axis=1) < TOL.same_pose_m) & (
        np.linalg.norm(fk.R - R, axis=(1, 2)) < TOL.same_pose_rot)


def _home_ik_chunk(sim: Simulator, o2, R, samples: int):
    """Home-branch IK of a chunk of poses (:func:`home_candidates`, then the limits and the
    branch)."""
    m = sim.machine
    N = len(o2)
    status = np.full(N, NO_SOLUTION)
    q_out = np.full((N, 6), np.nan)
    rows, q = home_candidates(sim, o2, R, samples)
    if not len(rows):
        return q_out, status
    status[rows] = BEYOND_LIMITS
    within = np.all((q >= m.lower - TOL.limit_slack) & (q <= m.upper + TOL.limit_slack), 1)
    rows, q = rows[within], q[within]
    status[rows] = OTHER_MODE
    home = on_home_branch(sim, q, o2[rows], R[rows])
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


def _line_home_candidates(m, o2, R, idx, p0, d, samples: int):
    """The shared-joint reduction for poses idx whose lines p0, d exist: (pose index (K,),
    q (K, 6)) of the solutions whose legs reach and whose residual is small."""
    side = SQRT3 * m.e1
    rows, t = _batch_candidates(p0, d, side, samples)
    p0, d = p0[rows], d[rows]
    rows = idx[rows]
    t = _batch_polish(t, p0, d, side)
    P = p0 + t[:, :, None] * d
    q, _, _, res, reach = _actuators(m, P, o2[rows], R[rows])
    solution = reach & (res <= TOL.constraint_m)
    return rows[solution], q[solution]


def home_ik(sim: Simulator, o2: np.ndarray, R: np.ndarray,
            samples: int = BATCH_SAMPLES) -> HomeIK:
    """Inverse kinematics of N terminal poses, keeping the home-branch solution within the
    limits (Eq. 7-15 as :func:`solve_ik`, vectorized over poses). A level pose, reached by a
    continuum, keeps the actuator set of it farthest inside the limits.

    o2 : (N, 3) [m]; R : (3, 3) or (N, 3, 3) terminal orientation. Every solution returned
    satisfies all joint constraints to TOL.constraint_m and its forward kinematics on the home
    branch gives back the pose.
    """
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
