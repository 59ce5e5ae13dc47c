"""Inverse kinematics of every design of the family, by the outer platform pose.

Where the shared-joint reduction of paper Section 3.1 does not apply (E2 != e1, or an inner
base offset or twisted in {n11}), the unknown is the outer platform pose (o1, R1). Its three
joint-plane constraints (Eq. 6, 7) leave a three-parameter family (DESIGN.md s.4, Eq. 16-18):

    R1 = Rx(a) Ry(b) Rx(a),  X_o1 = -e1 sa sb,  Y_o1 = e1 (ca^2 - sa^2 cb - cb) / 2,  Z_o1 free.

The other three constraints put each chair joint B_2j (known from the terminal pose, Eq. 5c)
in the plane of its SPR revolute joint (Eq. 1b, 6): with n_j = R R_j the platform's revolute
axis and A_2j = o1 + R1 (t + Q E2 u_j) (Eq. 4 with the inner base pose (t, Q)),

    A_j(a, b) - n_jz Z = 0,   A_j = n_j . B_2j - n_jx X - n_jy Y - n_j . R1 (t + Q E2 u_j).

Each A_j is a fixed linear combination of twelve functions of (a, b) (1, X, Y and the nine
entries of R1), so a pose is twelve coefficients per leg and a grid of (a, b) is one matrix
product. Z enters linearly: its least-squares value Z = n_z . A / |n_z|^2 leaves two equations,
the components of A across n_z, whose common roots on the (a, b) torus are found by sign
changes on a grid and Newton. Then theta follows from each RRS leg (elbow out, Eq. 14) and r
from |B_2j - A_2j| (Eq. 15).

A level chair (R = Rz(psi): every n_j horizontal, n_z = 0) is special for every design: Z then
drops out, and where A(a, b) = 0 has a root the outer platform can rise and fall with the
inner legs following. A continuum of actuator sets reaches the pose; :func:`best_heights`
takes, along it, the one farthest inside the actuator limits.

The pair (a, b) and (a + pi, -b) give the same pose: a is taken in [-pi/2, pi/2).

The plane constraints reduce to R1[1,0] = R1[0,1] (sin(angle) n_z = 0 for R1's axis n), so
besides those turns about horizontal axes they hold for every half-turn, R1 = Rx(a) Ry(b)
Rx(pi - a) (DESIGN.md s.6's "half-turn" modes), with X and Y from the plane equations of legs
2 and 1. :func:`wscli.kinematics.ik.solve_ik` searches both families; the home branch lies on
the first.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from wscli.geometry import AXES, RADIAL, Z_AXIS, Machine, lengths, turned_rows
from wscli.kinematics import batch
from wscli.kinematics.mechanisms import inner_constraint_residuals, outer_constraint_residuals

#: The two families of outer platform rotations that satisfy the plane constraints: turns
#: about horizontal axes (Rx(a) Ry(b) Rx(a), the home branch's) and half-turns about any axis
#: (Rx(a) Ry(b) Rx(pi - a), DESIGN.md s.6).
TURNS, HALF_TURNS = 0, 1
#: Below this |n_z| (largest over the legs) the chair counts as level: the continuum case.
LEVEL = 1e-9
#: Newton on (a, b): iterations, largest step [rad], and |g| that counts as a root [m].
NEWTON_STEPS = 25
MAX_STEP = 0.1
ROOT_TOL = 1e-13
#: Nodes of a region of level-chair roots kept per pose (see level_roots).
REGION_NODES = 256
#: Heights Z sampled along a continuum, then refined around the best, twice.
HEIGHT_SAMPLES = 121
HEIGHT_REFINE = 21


def basis(a: np.ndarray, b: np.ndarray, e1: float, derivatives: bool = False,
          family: int = TURNS):
    """The twelve functions (1, X, Y, R1 row-major) of (a, b) on one of the two families,
    shape a.shape + (12,); with ``derivatives`` also their partials by a and by b."""
    if family == HALF_TURNS:
        return _half_turn_basis(a, b, e1, derivatives)
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    c2a, s2a, k = ca * ca - sa * sa, 2.0 * sa * ca, 1.0 + cb
    F = np.empty(np.shape(a) + (12,))
    F[..., 0] = 1.0
    F[..., 1] = -e1 * sa * sb
    F[..., 2] = 0.5 * e1 * (ca * ca - sa * sa * cb - cb)
    F[..., 3] = cb
    F[..., 4] = F[..., 6] = sa * sb
    F[..., 5] = ca * sb
    F[..., 7] = ca * ca - sa * sa * cb
    F[..., 8] = -0.5 * s2a * k
    F[..., 9] = -ca * sb
    F[..., 10] = 0.5 * s2a * k
    F[..., 11] = -sa * sa + ca * ca * cb
    if not derivatives:
        return F
    Fa, Fb = np.empty_like(F), np.empty_like(F)
    Fa[..., 0] = Fa[..., 3] = Fb[..., 0] = 0.0
    Fa[..., 1] = -e1 * ca * sb
    Fa[..., 2] = -0.5 * e1 * s2a * k
    Fa[..., 4] = Fa[..., 6] = ca * sb
    Fa[..., 5] = -sa * sb
    Fa[..., 7] = Fa[..., 11] = -s2a * k
    Fa[..., 8] = -c2a * k
    Fa[..., 9] = sa * sb
    Fa[..., 10] = c2a * k
    Fb[..., 1] = -e1 * sa * cb
    Fb[..., 2] = 0.5 * e1 * sb * (1.0 + sa * sa)
    Fb[..., 3] = -sb
    Fb[..., 4] = Fb[..., 6] = sa * cb
    Fb[..., 5] = ca * cb
    Fb[..., 7] = sa * sa * sb
    Fb[..., 8] = 0.5 * s2a * sb
    Fb[..., 9] = -ca * cb
    Fb[..., 10] = -0.5 * s2a * sb
    Fb[..., 11] = -ca * ca * sb
    return F, Fa, Fb


def _half_turn_basis(a, b, e1: float, derivatives: bool):
    """:func:`basis` on the half-turns R1 = Rx(a) Ry(b) Rx(pi - a). o1's X and Y follow from
    the plane constraints of legs 2 and 1: X = -e1 R1[0,1], and R_1 . (o1 + e1 R1 u_1) = 0."""
    ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
    c2a, s2a = ca * ca - sa * sa, 2.0 * sa * ca
    R = np.empty(np.shape(a) + (9,))
    R[..., 0] = cb
    R[..., 1] = R[..., 3] = sa * sb
    R[..., 2] = R[..., 6] = -ca * sb
    R[..., 4] = -ca * ca - sa * sa * cb
    R[..., 5] = R[..., 7] = 0.5 * s2a * (cb - 1.0)
    R[..., 8] = -sa * sa - ca * ca * cb
    parts = [R]
    if derivatives:
        Ra, Rb = np.empty_like(R), np.empty_like(R)
        Ra[..., 0] = 0.0
        Ra[..., 1] = Ra[..., 3] = ca * sb
        Ra[..., 2] = Ra[..., 6] = sa * sb
        Ra[..., 4] = s2a * (1.0 - cb)
        Ra[..., 5] = Ra[..., 7] = c2a * (cb - 1.0)
        Ra[..., 8] = -s2a * (1.0 - cb)
        Rb[..., 0] = -sb
        Rb[..., 1] = Rb[..., 3] = sa * cb
        Rb[..., 2] = Rb[..., 6] = -ca * cb
        Rb[..., 4] = sa * sa * sb
        Rb[..., 5] = Rb[..., 7] = -0.5 * s2a * sb
        Rb[..., 8] = ca * ca * sb
        parts += [Ra, Rb]
    out = []
    for k, Rk in enumerate(parts):
        F = np.empty(np.shape(a) + (12,))
        F[..., 0] = 1.0 if k == 0 else 0.0
        F[..., 3:] = Rk
        F[..., 1], F[..., 2] = _xy(Rk, e1)
        out.append(F)
    return tuple(out) if derivatives else out[0]


def _xy(R: np.ndarray, e1: float):
    """X, Y of o1 for a rotation R (..., 9) row-major that satisfies the plane constraints
    (linear in R, so it serves derivatives too): leg 2 gives X = -e1 R[0,1]; leg 1, with
    R_1 = (1/2, sqrt3/2, 0) and u_1 = (sqrt3/2, -1/2, 0), gives X/2 + sqrt3 Y/2 = -e1 R_1.R u_1."""
    X = -e1 * R[..., 1]
    s3 = np.sqrt(3.0)
    r1 = 0.25 * s3 * R[..., 0] - 0.25 * R[..., 1] + 0.75 * R[..., 3] - 0.25 * s3 * R[..., 4]
    return X, (-2.0 * e1 * r1 - X) / s3


def outer_pose(a: np.ndarray, b: np.ndarray, Z: np.ndarray, e1: float, family: int = TURNS):
    """(o1 (N, 3), R1 (N, 3, 3)) of the outer family at (a, b, Z) (Eq. 16-18)."""
    F = basis(a, b, e1, family=family)
    return np.stack([F[..., 1], F[..., 2], Z], axis=-1), F[..., 3:].reshape(F.shape[:-1] + (3, 3))


def coefficients(m: Machine, o2: np.ndarray, R: np.ndarray):
    """Per pose, the coefficients C (N, 3, 12) with A_j = C_j . basis(a, b), and n_z (N, 3)."""
    n = turned_rows(R, AXES)  # n_j = R R_j
    B2 = o2[:, None, :] + m.e2 * turned_rows(R, RADIAL)  # Eq. 5c
    w = m.inner_base_offset + m.E2 * RADIAL @ m.inner_base_rotation.T  # (3 legs, 3)
    C = np.empty((len(o2), 3, 12))
    C[:, :, 0] = np.sum(n * B2, axis=-1)
    C[:, :, 1], C[:, :, 2] = -n[:, :, 0], -n[:, :, 1]
    C[:, :, 3:] = -(n[:, :, :, None] * w[None, :, None, :]).reshape(len(o2), 3, 9)
    return C, n[:, :, 2]


def across(nz: np.ndarray) -> np.ndarray:
    """(N, 2, 3) two orthonormal rows perpendicular to each n_z (N, 3)."""
    u = nz / np.linalg.norm(nz, axis=1, keepdims=True)
    helper = np.where(np.abs(u[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    p1 = helper - np.sum(helper * u, axis=1, keepdims=True) * u
    p1 /= np.linalg.norm(p1, axis=1, keepdims=True)
    return np.stack([p1, np.cross(u, p1)], axis=1)


@dataclass(frozen=True)
class Grid:
    """A grid of (a, b) on one family with the basis at its nodes. a, b : (na,), (nb,);
    F : (12, na, nb)."""

    a: np.ndarray
    b: np.ndarray
    F: np.ndarray
    family: int = TURNS

    @classmethod
    def over(cls, a_range, b_range, na: int, nb: int, e1: float, family: int = TURNS) -> Grid:
        a, b = np.linspace(*a_range, na), np.linspace(*b_range, nb)
        A, B = np.meshgrid(a, b, indexing="ij")
        return cls(a, b, np.moveaxis(basis(A, B, e1, family=family), -1, 0).copy(), family)

    def values(self, coef: np.ndarray) -> np.ndarray:
        """(N, k, na, nb) combinations coef (N, k, 12) of the basis at the nodes."""
        N, k, _ = coef.shape
        out = coef.reshape(N * k, 12) @ self.F.reshape(12, -1)
        return out.reshape((N, k) + self.F.shape[1:])


def full_grid(e1: float, family: int = TURNS) -> Grid:
    """The whole (a, b) domain of a family, a little beyond it so that no root on its edge is
    lost."""
    return Grid.over((-0.5 * np.pi - 0.05, 0.5 * np.pi + 0.05), (-np.pi - 0.05, np.pi + 0.05),
                     97, 193, e1, family)


def _sign_cells(g: np.ndarray) -> np.ndarray:
    """(N, na - 1, nb - 1) cells over whose corners each of the k functions changes sign.
    g : (N, k, na, nb)."""
    pos = (g > 0.0).view(np.uint8)
    count = pos[..., :-1, :-1] + pos[..., 1:, :-1] + pos[..., :-1, 1:] + pos[..., 1:, 1:]
    return np.all((count > 0) & (count < 4), axis=1)


#: Dilating padded cells (N, na, nb) by this marks their four corner nodes.
_CORNERS_OF_CELL = np.zeros((3, 3, 3), dtype=bool)
_CORNERS_OF_CELL[1, 1:, 1:] = True


def _local_minima(v: np.ndarray) -> np.ndarray:
    """(N, na - 2, nb - 2) interior nodes of v (N, na, nb) below all eight neighbours."""
    inner = v[:, 1:-1, 1:-1]
    out = np.ones(inner.shape, dtype=bool)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di or dj:
                out &= inner < v[:, 1 + di:v.shape[1] - 1 + di, 1 + dj:v.shape[2] - 1 + dj]
    return out


#: Fewer poses than this stay on NumPy (no wait for the compiler on one ``wscli ik``).
COMPILED_MIN_POSES = 64


def use_compiled() -> bool:
    """The compiled root search unless WSCLI_KERNEL=numpy asks for NumPy (as for FK)."""
    return batch.compiled()


def _compiled_roots(PC: np.ndarray, grid: Grid, e1: float):
    return batch.outer_roots(PC, grid, e1, ROOT_TOL * max(1.0, e1), NEWTON_STEPS, MAX_STEP)


def roots(PC: np.ndarray, grid: Grid, e1: float):
    """All roots (a, b) of g = PC . basis (PC : (N, 2, 12)), by Newton from the grid's
    sign-change cells and from the local minima of |g| (two roots closer than a cell leave no
    sign change at its corners). returns (pose index (K,), a (K,), b (K,))."""
    if use_compiled() and len(PC) >= COMPILED_MIN_POSES:
        return _compiled_roots(PC, grid, e1)
    g = grid.values(PC)
    g2 = np.sum(g * g, axis=1)
    cells = _sign_cells(g)
    n, i, j = np.nonzero(cells)
    a = 0.5 * (grid.a[i] + grid.a[i + 1])
    b = 0.5 * (grid.b[j] + grid.b[j + 1])
    # Local minima of |g| that no qualifying cell touches (two roots within one cell).
    touched = ndimage.binary_dilation(np.pad(cells, ((0, 0), (0, 1), (0, 1))),
                                      structure=_CORNERS_OF_CELL)[:, 1:-1, 1:-1]
    nm, im, jm = np.nonzero(_local_minima(g2) & ~touched)
    n = np.concatenate([n, nm])
    a, b = np.concatenate([a, grid.a[im + 1]]), np.concatenate([b, grid.b[jm + 1]])
    a, b, ok = newton(PC[n], a, b, e1, family=grid.family)
    n, a, b = n[ok], a[ok], b[ok]
    # Two starts may find one root: keep it once.
    _, keep = np.unique(np.c_[n, np.round(a, 9), np.round(b, 9)], axis=0, return_index=True)
    keep.sort()
    return n[keep], a[keep], b[keep]


def newton(PC: np.ndarray, a: np.ndarray, b: np.ndarray, e1: float,
           steps: int = NEWTON_STEPS, family: int = TURNS):
    """Newton on the two equations PC (K, 2, 12) . basis(a, b) = 0, damped to MAX_STEP; each
    start stops once it is a root. returns (a, b, converged)."""
    a, b = np.array(a, dtype=float), np.array(b, dtype=float)
    tol = ROOT_TOL * max(1.0, e1)
    converged = np.zeros(len(a), dtype=bool)
    active = np.arange(len(a))
    for _ in range(steps + 1):
        if not active.size:
            break
        F, Fa, Fb = basis(a[active], b[active], e1, derivatives=True, family=family)
        P = PC[active]
        g = np.einsum("kif,kf->ki", P, F)
        done = np.all(np.abs(g) < tol, axis=1)
        converged[active[done]] = True
        keep = ~done
        active, P, g, Fa, Fb = active[keep], P[keep], g[keep], Fa[keep], Fb[keep]
        ja, jb = np.einsum("kif,kf->ki", P, Fa), np.einsum("kif,kf->ki", P, Fb)
        det = ja[:, 0] * jb[:, 1] - jb[:, 0] * ja[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            da = (jb[:, 1] * g[:, 0] - jb[:, 0] * g[:, 1]) / det
            db = (ja[:, 0] * g[:, 1] - ja[:, 1] * g[:, 0]) / det
        ok = np.isfinite(da) & np.isfinite(db)
        active, da, db = active[ok], da[ok], db[ok]
        big = np.maximum(np.abs(da), np.abs(db))
        scale = np.where(big > MAX_STEP, MAX_STEP / np.where(big > 0, big, 1.0), 1.0)
        a[active] -= scale * da
        b[active] -= scale * db
    return a, b, converged


def level_roots(C: np.ndarray, grid: Grid, e1: float, tol: float = 1e-10):
    """Roots (a, b) of all three A_j = 0 (a level chair: Z free). Gauss-Newton from the grid
    nodes that are strict local minima of |A|^2, plus every node where A vanishes already
    (where the roots fill a region, as on the z axis of a shared-joint design: then the
    grid's nodes stand for it). returns (pose index, a, b)."""
    A2 = np.sum(grid.values(C) ** 2, axis=1)  # (N, na, nb)
    zero = A2 < tol * tol
    n, i, j = np.nonzero(_local_minima(A2) & ~zero[:, 1:-1, 1:-1])
    # A region of roots stands for itself by about REGION_NODES nodes per pose, on a sub-grid
    # through the grid's centre (each candidate costs a search over heights).
    stride = np.maximum(1, np.ceil(np.sqrt(zero.sum(axis=(1, 2)) / REGION_NODES))).astype(int)
    I, J = np.ogrid[:zero.shape[1], :zero.shape[2]]
    s = stride[:, None, None]
    zero &= (I % s == (zero.shape[1] // 2) % s) & (J % s == (zero.shape[2] // 2) % s)
    nz_, iz, jz = np.nonzero(zero)
    n, a, b = (np.concatenate([n, nz_]), np.concatenate([grid.a[i + 1], grid.a[iz]]),
               np.concatenate([grid.b[j + 1], grid.b[jz]]))
    Cn = C[n]
    for _ in range(NEWTON_STEPS):
        F, Fa, Fb = basis(a, b, e1, derivatives=True, family=grid.family)
        r = np.einsum("kif,kf->ki", Cn, F)
        J = np.stack([np.einsum("kif,kf->ki", Cn, Fa), np.einsum("kif,kf->ki", Cn, Fb)], -1)
        JtJ = np.einsum("kia,kib->kab", J, J)
        Jtr = np.einsum("kia,ki->ka", J, r)
        det = JtJ[:, 0, 0] * JtJ[:, 1, 1] - JtJ[:, 0, 1] * JtJ[:, 1, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            da = (JtJ[:, 1, 1] * Jtr[:, 0] - JtJ[:, 0, 1] * Jtr[:, 1]) / det
            db = (JtJ[:, 0, 0] * Jtr[:, 1] - JtJ[:, 1, 0] * Jtr[:, 0]) / det
        big = np.maximum(np.abs(da), np.abs(db))
        scale = np.where(big > MAX_STEP, MAX_STEP / np.where(big > 0, big, 1.0), 1.0)
        ok = np.isfinite(da) & np.isfinite(db)
        a = np.where(ok, a - scale * np.where(ok, da, 0.0), a)
        b = np.where(ok, b - scale * np.where(ok, db, 0.0), b)
    r = np.einsum("kif,kf->ki", Cn, basis(a, b, e1, family=grid.family))
    keep = np.all(np.abs(r) < tol, axis=1)
    return n[keep], a[keep], b[keep]


def wrap(a: np.ndarray, b: np.ndarray):
    """The same outer poses with a in [-pi/2, pi/2) and b in [-pi, pi): (a, b) and
    (a + pi, -b) are one pose."""
    shift = np.floor((a + 0.5 * np.pi) / np.pi)
    a = a - shift * np.pi
    b = np.where(shift % 2 == 1, -b, b)
    return a, (b + np.pi) % (2.0 * np.pi) - np.pi


def actuators_from_outer(m: Machine, o1: np.ndarray, R1: np.ndarray, o2: np.ndarray,
                         R: np.ndarray):
    """Actuators implied by outer platform poses (o1 (K, 3), R1 (K, 3, 3)) for terminal poses
    (o2, R): theta elbow out (Eq. 14), r = |B_2j - A_2j| (Eq. 15); the largest joint
    constraint residual of both mechanisms and whether every RRS leg reaches its joint.
    returns q (K, 6), residual (K,) [m], reach (K,)."""
    B1 = o1[:, None, :] + m.e1 * turned_rows(R1, RADIAL)
    rho, z = np.einsum("kjx,jx->kj", B1, RADIAL), B1 @ Z_AXIS
    L = np.hypot(m.E1 - rho, z)
    with np.errstate(divide="ignore", invalid="ignore"):
        cos12 = (m.d1**2 + L**2 - m.d2**2) / (2.0 * m.d1 * L)
    reach = np.all(np.abs(cos12) <= 1.0, axis=1)
    theta = np.arctan2(z, m.E1 - rho) + np.arccos(np.clip(cos12, -1.0, 1.0))
    Q, t = m.inner_base_rotation, m.inner_base_offset
    R20 = R1 @ Q
    o20 = o1 + R1 @ t
    A2 = o20[:, None, :] + m.E2 * turned_rows(R20, RADIAL)
    B2 = o2[:, None, :] + m.e2 * turned_rows(R, RADIAL)
    r = lengths(B2 - A2)
    R20t = np.swapaxes(R20, 1, 2)
    o2l = np.einsum("kij,kj->ki", R20t, o2 - o20)
    res = np.maximum(
        np.abs(outer_constraint_residuals(m, theta, o1, R1)).max(axis=1),
        np.abs(inner_constraint_residuals(m, r, o2l, R20t @ R)).max(axis=1))
    return np.concatenate([theta, r], axis=1), res, reach


def margin(m: Machine, q: np.ndarray) -> np.ndarray:
    """(K,) the smallest distance of any actuator to its limits, as a share of its span
    (negative outside)."""
    span = m.upper - m.lower
    return np.min(np.minimum(q - m.lower, m.upper - q) / span, axis=-1)


def best_heights(m: Machine, a: np.ndarray, b: np.ndarray, o2: np.ndarray, R: np.ndarray,
                 family: int = TURNS) -> tuple[np.ndarray, np.ndarray]:
    """Along each continuum (a level chair: the outer pose (a, b) with any height Z), the Z
    whose actuators lie farthest inside the limits (largest :func:`margin`), among those
    that every leg reaches. a, b (K,); o2 (K, 3); R (K, 3, 3). returns (Z (K,), NaN where no
    height reaches, and its margin (K,))."""
    reach = float(np.max(m.d1 + m.d2)) + m.e1 + abs(m.inner_offset)
    if len(a) and batch.compiled():
        # The basis does not depend on Z: once per root (as outer_pose makes it per sample).
        return batch.best_heights(basis(a, b, m.e1, family=family), o2, R, m, HEIGHT_PASSES,
                                  reach)
    return _best_heights(m, a, b, o2, R, family, reach)


#: The samples of Z in each pass of best_heights: the whole reach, then three times around
#: the best so far (a step either side of it).
HEIGHT_PASSES = (HEIGHT_SAMPLES, HEIGHT_REFINE, HEIGHT_REFINE, HEIGHT_REFINE)


def _best_heights(m: Machine, a, b, o2, R, family: int, reach: float):
    """NumPy reference of the compiled :func:`wscli.kinematics.batch.best_heights`."""
    lo, hi = np.full(len(a), -reach), np.full(len(a), reach)
    best, value = np.full(len(a), np.nan), np.full(len(a), -np.inf)
    for count in HEIGHT_PASSES:
        Z = lo[:, None] + (hi - lo)[:, None] * np.linspace(0.0, 1.0, count)
        K, S = Z.shape
        o1, R1 = outer_pose(np.repeat(a, S), np.repeat(b, S), Z.ravel(), m.e1, family)
        q, _, ok = actuators_from_outer(m, o1, R1, np.repeat(o2, S, axis=0),
                                        np.repeat(R, S, axis=0))
        score = np.where(ok, margin(m, q), -np.inf).reshape(K, S)
        k = np.argmax(score, axis=1)
        found = np.isfinite(score[np.arange(K), k])
        step = (hi - lo) / (count - 1)
        best = np.where(found, Z[np.arange(K), k], np.nan)
        value = score[np.arange(K), k]
        lo, hi = np.where(found, best - step, lo), np.where(found, best + step, hi)
    return best, value
