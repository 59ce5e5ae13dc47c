"""Compiled (numba) kernels that mark the voxels hit by samples: points, triangles, and the
images x = o1 + R1 p of pairs of an outer pose and an inner point (Eq. 5b), marked pair by pair
without forming the product. :func:`mark_pairs_reference` is the NumPy version they are tested
against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from wscli.geometry import turned_rows
from wscli.grid import Grid
from wscli.kinematics import batch
from wscli.surface import Band, Outermost

_njit = numba.njit(cache=True, nogil=True)


@_njit
def _mark_points(points, origin, h, hit, start, stop):
    nx, ny, nz = hit.shape
    outside = 0
    for n in range(start, stop):
        i = int(np.floor((points[n, 0] - origin[0]) / h))
        j = int(np.floor((points[n, 1] - origin[1]) / h))
        k = int(np.floor((points[n, 2] - origin[2]) / h))
        if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz:
            hit[i, j, k] = True
        else:
            outside += 1
    return outside


@_njit
def _mark_points_outermost(points, origin, h, hit, slot, normal, best, best_at):
    """Serial (the record must not depend on thread timing): mark, and keep each band
    voxel's outermost point along its normal."""
    nx, ny, nz = hit.shape
    outside = 0
    for n in range(points.shape[0]):
        i = int(np.floor((points[n, 0] - origin[0]) / h))
        j = int(np.floor((points[n, 1] - origin[1]) / h))
        k = int(np.floor((points[n, 2] - origin[2]) / h))
        if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz:
            hit[i, j, k] = True
            s = slot[i, j, k]
            if s >= 0:
                t = normal[s, 0] * points[n, 0] + normal[s, 1] * points[n, 1] \
                    + normal[s, 2] * points[n, 2]
                if t > best[s]:
                    best[s] = t
                    best_at[s, 0] = points[n, 0]
                    best_at[s, 1] = points[n, 1]
                    best_at[s, 2] = points[n, 2]
        else:
            outside += 1
    return outside


def mark_points_outermost(grid: Grid, hit: np.ndarray, points: np.ndarray, band: Band
                          ) -> tuple[int, Outermost]:
    """:func:`mark_points`, and the outermost of the points in each band voxel (the compiled
    :func:`wscli.surface.outermost`). Returns (points outside the grid, the record)."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    best, best_at = np.full(band.size, -np.inf), np.zeros((band.size, 3))
    out = _mark_points_outermost(pts, grid.origin.astype(np.float64), grid.h, hit, band.slot,
                                 np.ascontiguousarray(band.normal, np.float64), best, best_at)
    return int(out), Outermost(best, best_at)


def mark_points(grid: Grid, hit: np.ndarray, points: np.ndarray) -> int:
    """Mark the voxels of (N, 3) points in ``hit``; returns how many fell outside the grid."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    origin = grid.origin.astype(np.float64)
    outside = np.zeros(batch.threads(), dtype=np.int64)

    def part(a: int, b: int, k: int) -> None:
        outside[k] += _mark_points(pts, origin, grid.h, hit, a, b)  # a worker takes many

    batch.in_parts(part, len(pts), least=50_000)
    return int(outside.sum())


@_njit
def _cell_least(flat, score, q, best, best_q):
    for n in range(flat.shape[0]):
        f = flat[n]
        if score[n] < best[f]:
            best[f] = score[n]
            for j in range(q.shape[1]):
                best_q[f, j] = q[n, j]


@_njit
def _paired_points(o, R, p, z, i, j, origin, h, nx, ny, nz, flat, c):
    for n in range(i.shape[0]):
        a, b = i[n], j[n]
        f = 0
        for r, size in ((0, nx), (1, ny), (2, nz)):
            # summed as np.einsum sums three terms (the first and the last, then the middle)
            x = o[a, r] + ((R[a, r, 0] * p[b, 0] + R[a, r, 2] * p[b, 2]) + R[a, r, 1] * p[b, 1])
            k = np.floor((x - origin[r]) / h)
            if not 0 <= k < size:
                f = -1
                break
            f = f * size + int(k)
        flat[n] = f
        c[n] = (R[a, 2, 0] * z[b, 0] + R[a, 2, 2] * z[b, 2]) + R[a, 2, 1] * z[b, 1]


def paired_least(o: np.ndarray, R: np.ndarray, p: np.ndarray, z: np.ndarray, i: np.ndarray,
                 j: np.ndarray, grid: Grid, pooled: int, best: np.ndarray,
                 best_pair: np.ndarray) -> None:
    """:func:`cell_least` of the pairs (i[n], j[n]) of two pools: point o[i] + R[i] p[j],
    score arccos(R[i][2] . z[j]) (clipped to [-1, 1]), row (i + pooled, j + pooled); points
    outside ``grid`` are left out. The points and dot products in one loop, for what NumPy
    does with (n, 3, 3) copies of the pools' rows; the same numbers (the sums in np.einsum's
    order, the arccos NumPy's)."""
    flat, c = np.empty(len(i), dtype=np.int64), np.empty(len(i))
    _paired_points(np.ascontiguousarray(o, np.float64), np.ascontiguousarray(R, np.float64),
                   np.ascontiguousarray(p, np.float64), np.ascontiguousarray(z, np.float64),
                   np.ascontiguousarray(i, np.int64), np.ascontiguousarray(j, np.int64),
                   np.ascontiguousarray(grid.origin, np.float64), float(grid.h),
                   *map(int, grid.shape), flat, c)
    inside = np.flatnonzero(flat >= 0)
    pair = np.column_stack([i[inside], j[inside]]).astype(float) + pooled
    cell_least(flat[inside], np.arccos(np.clip(c[inside], -1.0, 1.0)), pair, best, best_pair)


def cell_least(flat: np.ndarray, score: np.ndarray, q: np.ndarray, best: np.ndarray,
               best_q: np.ndarray) -> None:
    """Per cell (flat index): keep in ``best``/``best_q`` (updated in place) the least score
    and its row of q, the first such row on a tie (serial, so no thread timing enters)."""
    _cell_least(np.ascontiguousarray(flat, np.int64), np.ascontiguousarray(score, np.float64),
                np.ascontiguousarray(q, np.float64), best, best_q)


@_njit
def _before(x, y, z, at) -> bool:
    """(x, y, z) before the point ``at`` (3,) lexicographically: of two images equally far
    out, the record keeps the first in this order, whichever thread met it first."""
    return x < at[0] or x == at[0] and (y < at[1] or y == at[1] and z < at[2])


#: Codes of the voxels outside the band in :func:`_mark_pairs` (band voxels hold their slot).
_NOT_HIT, _HIT = -1, -2


@_njit
def _mark_pairs(o1, R1, p, a_coarse, a_fine, b_coarse, b_fine, a_centre, a_spread, a_turn,
                a_T, a_Tn, a_dT, a_status, b_centre, b_spread, b_L, b_Lmax, b_dL, slack, depth,
                origin, h, margin, code, normal, best, best_at, start, stop):
    """Mark o1[a] + R1[a] p[b] over all pairs, group pair by group pair, coarse then fine.

    Groups are numbered coarse first, then fine: a coarse group g spans fine groups
    a_coarse[g] .. a_coarse[g + 1] (numbered from 0 among the fine ones), a fine group f spans
    samples a_fine[f] .. a_fine[f + 1]; per-group arrays hold the C coarse entries, then the F
    fine ones. Returns (pairs marked, points outside the grid).

    ``code`` (nx, ny, nz) holds per voxel its band slot (>= 0) or, outside the band,
    :data:`_NOT_HIT` / :data:`_HIT`: one array to look up per image instead of a hit mask and
    a slot array (two cache misses: 5 to 12 % of the pass). A band voxel is hit when its
    record is, so its hit is not written here. An image in a band voxel is compared with its
    outermost point so far along its normal: each worker keeps its own record (best : (B,)
    heights, best_at : (B, 3) points, in voxel units), so no two threads write the same
    entry; ties go to the point first in :func:`_before`'s order, so the merged record does
    not depend on which thread met which pair. This call does the coarse groups
    start .. stop (:func:`wscli.kinematics.batch.in_parts`).

    A group pair (pose group a, point group b, by their centres) is skipped when all its
    images are interior, or fall inside the known solid:
    - interior: moving the outer pose inside its feasible cone carries the inner surface point
      into the moved copy of the inner workspace. g_k = <T_k, L> is the outward speed of the
      image per unit theta_k, with T_k = (w, Omega) the body twist of the outer pose along
      +theta_k (a_Tn = |T_k|) and L = (n, p x n) an outward normal line of the inner surface
      at p. On a face both rows of L are that face's line; on an edge of the r box (a crease)
      they are the two faces' lines, and the point is carried inside only if both speeds are
      positive. A free axis can move either way; an axis at its lower limit can only
      increase, one at its upper only decrease. Bounds over the pair: |g - g_centre| <=
      a_dT Lmax + |T| b_dL, times ``slack``.
    - inside the known solid: the centre image's voxel is deeper in ``depth`` (empty: no
      solid) than the pair's spread plus ``margin``, |x_ab - x_centre| <= |do| + |dR| |p_b| +
      |p_b - p_centre|.
    """
    nx, ny, nz = code.shape
    fx, fy, fz = float(nx), float(ny), float(nz)
    dx, dy, dz = depth.shape
    code_flat = code.reshape(-1)  # a view
    inv = 1.0 / h
    na, nb = a_coarse.shape[0] - 1, b_coarse.shape[0] - 1
    marked = outside = 0
    for ga in range(start, stop):
        fa0, nfa = na + a_coarse[ga], a_coarse[ga + 1] - a_coarse[ga]
        for gb in range(nb):
            fb0, nfb = nb + b_coarse[gb], b_coarse[gb + 1] - b_coarse[gb]
            # The coarse pair (m = -1), then its fine pairs. The skip test is written once,
            # here, not in a function: a call that passes the arrays counts a reference to
            # each of them (two atomic operations apiece), three quarters of its time.
            for m in range(-1, nfa * nfb):
                if m < 0:
                    ia, ib = ga, gb
                else:
                    ia, ib = fa0 + m // nfb, fb0 + m % nfb
                skip = False  # interior? (the docstring)
                Lmax = b_Lmax[ib]
                if Lmax > 0.0:
                    dL = b_dL[ib]
                    for k in range(3):
                        st = a_status[ia, k]
                        if st < 0:
                            continue
                        g0 = 0.0
                        g1 = 0.0
                        for d in range(6):
                            g0 += a_T[ia, k, d] * b_L[ib, 0, d]
                            g1 += a_T[ia, k, d] * b_L[ib, 1, d]
                        eps = slack * (a_dT[ia, k] * Lmax + a_Tn[ia, k] * dL)
                        up = g0 > eps and g1 > eps
                        down = g0 < -eps and g1 < -eps
                        if (st == 0 and (up or down)) or (st == 1 and up) or (st == 2 and down):
                            skip = True
                            break
                if not skip and dx > 0:  # inside the known solid?
                    ca, cb = a_centre[ia], b_centre[ib]
                    q0, q1, q2 = p[cb, 0], p[cb, 1], p[cb, 2]
                    i = int(np.floor((o1[ca, 0] + R1[ca, 0, 0] * q0 + R1[ca, 0, 1] * q1
                                      + R1[ca, 0, 2] * q2 - origin[0]) / h))
                    j = int(np.floor((o1[ca, 1] + R1[ca, 1, 0] * q0 + R1[ca, 1, 1] * q1
                                      + R1[ca, 1, 2] * q2 - origin[1]) / h))
                    k = int(np.floor((o1[ca, 2] + R1[ca, 2, 0] * q0 + R1[ca, 2, 1] * q1
                                      + R1[ca, 2, 2] * q2 - origin[2]) / h))
                    if 0 <= i < dx and 0 <= j < dy and 0 <= k < dz:
                        norm = np.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
                        radius = b_spread[ib] + a_spread[ia] + a_turn[ia] * (norm
                                                                            + b_spread[ib])
                        skip = depth[i, j, k] > radius + margin
                if skip:
                    if m < 0:
                        break  # none of its fine pairs
                    continue
                if m < 0:
                    continue
                sa, ea = a_fine[ia - na], a_fine[ia - na + 1]
                sb, eb = b_fine[ib - nb], b_fine[ib - nb + 1]
                for a in range(sa, ea):
                    # The pose in voxel units: 9 multiply-adds and 3 casts per point.
                    ox = (o1[a, 0] - origin[0]) * inv
                    oy = (o1[a, 1] - origin[1]) * inv
                    oz = (o1[a, 2] - origin[2]) * inv
                    b00, b01, b02 = R1[a, 0, 0] * inv, R1[a, 0, 1] * inv, R1[a, 0, 2] * inv
                    b10, b11, b12 = R1[a, 1, 0] * inv, R1[a, 1, 1] * inv, R1[a, 1, 2] * inv
                    b20, b21, b22 = R1[a, 2, 0] * inv, R1[a, 2, 1] * inv, R1[a, 2, 2] * inv
                    for b in range(sb, eb):
                        q0, q1, q2 = p[b, 0], p[b, 1], p[b, 2]
                        x = ox + b00 * q0 + b01 * q1 + b02 * q2
                        y = oy + b10 * q0 + b11 * q1 + b12 * q2
                        z = oz + b20 * q0 + b21 * q1 + b22 * q2
                        if 0.0 <= x < fx and 0.0 <= y < fy and 0.0 <= z < fz:
                            # One flat index, not three: a sixth less time per image.
                            idx = (int(x) * ny + int(y)) * nz + int(z)
                            s = code_flat[idx]
                            if s >= 0:
                                t = normal[s, 0] * x + normal[s, 1] * y + normal[s, 2] * z
                                if t > best[s] or t == best[s] and _before(x, y, z,
                                                                           best_at[s]):
                                    best[s] = t
                                    best_at[s, 0] = x
                                    best_at[s, 1] = y
                                    best_at[s, 2] = z
                            elif s == _NOT_HIT:
                                code_flat[idx] = _HIT  # both threads write the same
                        else:
                            outside += 1
                marked += (ea - sa) * (eb - sb)
    return marked, outside


@_njit
def _pair_bounds(o1, R1, p, lo, hi, start, stop):
    """Per-pose min and max of o1[a] + R1[a] p[b] over b, written into lo and hi (A, 3),
    for the poses start .. stop."""
    for a in range(start, stop):
        B = R1[a]
        for d in range(3):
            lo[a, d], hi[a, d] = np.inf, -np.inf
        for b in range(p.shape[0]):
            for d in range(3):
                v = o1[a, d] + B[d, 0] * p[b, 0] + B[d, 1] * p[b, 1] + B[d, 2] * p[b, 2]
                lo[a, d] = min(lo[a, d], v)
                hi[a, d] = max(hi[a, d], v)


def pair_bounds(o1: np.ndarray, R1: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(3,) min and (3,) max of o1[a] + R1[a] p[b] over all pairs."""
    lo, hi = np.empty((len(o1), 3)), np.empty((len(o1), 3))
    args = tuple(np.ascontiguousarray(a, dtype=np.float64) for a in (o1, R1, p)) + (lo, hi)
    batch.in_parts(lambda a, b, _: _pair_bounds(*args, a, b), len(o1), least=16)
    return lo.min(axis=0), hi.max(axis=0)


@_njit
def _raster(v, tris, t, spacing, origin, h, hit, slot, normal, best, best_at):
    """Mark the voxels of triangle t's barycentric lattice; returns points outside the grid.
    Where ``slot`` is not empty, also keep each band voxel's outermost lattice point along its
    normal (best, best_at : (B,), (B, 3) [m])."""
    nx, ny, nz = hit.shape
    track = slot.shape[0] > 0
    outside = 0
    a, b, c = v[tris[t, 0]], v[tris[t, 1]], v[tris[t, 2]]
    longest = max(np.sqrt(((b - a) ** 2).sum()), np.sqrt(((c - a) ** 2).sum()),
                  np.sqrt(((c - b) ** 2).sum()))
    steps = max(1, int(np.ceil(longest / spacing)))
    for i in range(steps + 1):
        for j in range(steps + 1 - i):
            u, w = i / steps, j / steps
            x = a[0] + u * (b[0] - a[0]) + w * (c[0] - a[0])
            y = a[1] + u * (b[1] - a[1]) + w * (c[1] - a[1])
            z = a[2] + u * (b[2] - a[2]) + w * (c[2] - a[2])
            ii = int(np.floor((x - origin[0]) / h))
            jj = int(np.floor((y - origin[1]) / h))
            kk = int(np.floor((z - origin[2]) / h))
            if 0 <= ii < nx and 0 <= jj < ny and 0 <= kk < nz:
                hit[ii, jj, kk] = True
                if track:
                    s = slot[ii, jj, kk]
                    if s >= 0:
                        height = normal[s, 0] * x + normal[s, 1] * y + normal[s, 2] * z
                        if height > best[s]:
                            best[s] = height
                            best_at[s, 0] = x
                            best_at[s, 1] = y
                            best_at[s, 2] = z
            else:
                outside += 1
    return outside


@_njit
def _mark_triangles(v, tris, spacing, origin, h, hit, slot, normal, best, best_at):
    """Every triangle's lattice, in triangle order (serial: the record must not depend on
    thread timing, and a parallel version compiled 3 s longer on a fresh install to save
    about 0.1 s of the paper procedure)."""
    outside = 0
    for t in range(tris.shape[0]):
        outside += _raster(v, tris, t, spacing, origin, h, hit, slot, normal, best, best_at)
    return outside


def mark_triangles(grid: Grid, hit: np.ndarray, vertices: np.ndarray, triangles: np.ndarray,
                   band: Band | None = None) -> tuple[int, Outermost | None]:
    """Mark every voxel a triangle passes through, by sampling each triangle on a barycentric
    lattice finer than half a voxel. vertices : (V, 3) [m]; triangles : (T, 3) indices.

    Returns (lattice points outside the grid, and with a ``band`` the outermost lattice point
    of each band voxel (:class:`wscli.surface.Outermost`), else None).
    """
    if band is None:
        slot, normal = np.zeros((0, 0, 0), np.int32), np.zeros((0, 3))
    else:
        slot, normal = band.slot, np.ascontiguousarray(band.normal, np.float64)
    best, best_at = np.full(len(normal), -np.inf), np.zeros((len(normal), 3))
    out = int(_mark_triangles(np.ascontiguousarray(vertices, dtype=np.float64),
                     np.ascontiguousarray(triangles, dtype=np.int64), 0.5 * grid.h,
                     grid.origin.astype(np.float64), grid.h, hit, slot, normal, best,
                     best_at))
    return out, (None if band is None else Outermost(best, best_at))


@dataclass(frozen=True)
class Nesting:
    """Samples sorted into groups of two nested sizes.

    order : permutation that sorts the samples; coarse : (C + 1,) fine-group offsets of each
    coarse group; fine : (F + 1,) sample offsets (sorted) of each fine group
    centre : (C + F,) sorted index of each group's representative sample, coarse then fine
    owner : (2, N) coarse and fine group (C + F numbering) of each sorted sample
    """

    order: np.ndarray
    coarse: np.ndarray
    fine: np.ndarray
    centre: np.ndarray
    owner: np.ndarray

    def deviation(self, values: np.ndarray) -> np.ndarray:
        """(C + F, ...) max over each group of |v - v[centre]| along the last axis, for sorted
        (N, ..., D) values; NaN values make it infinite."""
        out = np.zeros((len(self.centre),) + values.shape[1:-1])
        for owner in self.owner:
            dev = np.linalg.norm(values - values[self.centre[owner]], axis=-1)
            np.maximum.at(out, owner, np.nan_to_num(dev, nan=np.inf))
        return out


def nest(keys: np.ndarray, cell: float, tag: np.ndarray, ratio: int = 3) -> Nesting:
    """Group samples by the cells of ``keys`` (N, 3) of edge ``cell`` (fine) and ``ratio`` cell
    (coarse), never mixing samples with different ``tag`` (N,) integers."""
    fine = np.floor(keys / cell).astype(np.int64)
    fine -= fine.min(axis=0)
    coarse = fine // ratio
    cols = np.column_stack([tag, coarse, fine])
    order = np.lexsort(cols.T[::-1])
    cols = cols[order]
    new_fine = np.r_[True, np.any(cols[1:] != cols[:-1], axis=1)]
    new_coarse = np.r_[True, np.any(cols[1:, :4] != cols[:-1, :4], axis=1)]
    fine_start = np.r_[np.flatnonzero(new_fine), len(cols)]
    coarse_start = np.r_[np.flatnonzero(new_coarse[fine_start[:-1]]), len(fine_start) - 1]
    n_c = len(coarse_start) - 1
    sample_fine = np.repeat(np.arange(len(fine_start) - 1), np.diff(fine_start))
    fine_coarse = np.repeat(np.arange(n_c), np.diff(coarse_start))
    sample_coarse = fine_coarse[sample_fine]
    starts = [np.r_[fine_start[coarse_start[:-1]], len(cols)], fine_start]
    centre = np.concatenate([(s[:-1] + s[1:]) // 2 for s in starts])
    owner = np.stack([sample_coarse, n_c + sample_fine])
    return Nesting(order, coarse_start, fine_start, centre, owner)


@dataclass(frozen=True)
class PoseSet:
    """Outer poses sorted into nested groups, with what :func:`mark_pairs` needs to skip.

    o : (A, 3), R : (A, 3, 3) sorted poses; groups : their :class:`Nesting`
    spread, turn : (C + F,) max |o - o_centre| and Frobenius |R - R_centre| per group
    twist : (C + F, 3, 6) centre body twists along +theta_k; twist_norm : (C + F, 3) their
    lengths; twist_dev : (C + F, 3)
    status : (C + F, 3) int8: 0 free, 1 at its lower limit, 2 at its upper, -1 unknown
    (no twist: on the fold); a group is uniform in status by construction
    """

    o: np.ndarray
    R: np.ndarray
    groups: Nesting
    spread: np.ndarray
    turn: np.ndarray
    twist: np.ndarray
    twist_norm: np.ndarray
    twist_dev: np.ndarray
    status: np.ndarray

    @classmethod
    def build(cls, keys, cell, o, R, twist, status) -> PoseSet:
        tag = np.where(status.min(axis=1) < 0, 27, status.astype(np.int64) @ [1, 3, 9])
        g = nest(keys, cell, tag)
        o, R, twist, status = o[g.order], R[g.order], twist[g.order], status[g.order]
        st = status[g.centre].astype(np.int8)
        centre = twist[g.centre]
        return cls(o, R, g, g.deviation(o), g.deviation(R.reshape(-1, 9)), centre,
                   np.linalg.norm(centre, axis=2), g.deviation(twist), st)


@dataclass(frozen=True)
class PointSet:
    """Inner points sorted into nested groups.

    p : (B, 3) sorted points; groups : their :class:`Nesting`; spread : (C + F,)
    line : (C + F, 2, 6) outward normal lines of each centre (see :func:`_mark_pairs`);
    line_max : (C + F,) max |line| over the group, 0 where some sample has no usable normal
    (a corner of the r box, the fold); line_dev : (C + F,) max deviation of either line
    """

    p: np.ndarray
    groups: Nesting
    spread: np.ndarray
    line: np.ndarray
    line_max: np.ndarray
    line_dev: np.ndarray

    @classmethod
    def build(cls, keys, cell, p, line) -> PointSet:
        """line : (B, 2, 6) outward normal lines (twice the same on a face), NaN: none."""
        usable = ~np.isnan(line[:, :, 0]).any(axis=1)
        g = nest(keys, cell, np.where(usable, 0, 1))
        p, line, usable = p[g.order], line[g.order], usable[g.order]
        clean = np.nan_to_num(line)
        lmax = np.zeros(len(g.centre))
        bad = np.zeros(len(g.centre), dtype=bool)
        size = np.linalg.norm(clean, axis=2).max(axis=1)
        for owner in g.owner:
            np.maximum.at(lmax, owner, size)
            np.logical_or.at(bad, owner, ~usable)
        lmax[bad] = 0.0
        return cls(p, g, g.deviation(p), clean[g.centre], lmax, g.deviation(clean).max(axis=1))


#: Factor on the twist bounds, so that pairs next to a critical pair are kept as well.
TWIST_SLACK = 2.0


def mark_pairs(grid: Grid, hit: np.ndarray, poses: PoseSet, points: PointSet,
               depth: np.ndarray | None = None, twists: bool = True,
               band: Band | None = None) -> tuple[int, int, Outermost | None]:
    """Mark o1[a] + R1[a] p[b] for all pairs of poses and points (Eq. 5b).

    depth : distance [m] from each voxel centre to the outside of a solid already known to be
    reached, or None. A group pair is skipped only when all its images fall in voxels of that
    solid, or (``twists``) when a feasible outer motion pushes each of them outward, so it is
    interior. With a ``band``, also the outermost image in each of its voxels
    (:class:`wscli.surface.Outermost`; skipped pairs are interior, so it misses none).
    Returns (pairs marked, points that fell outside the grid, the record or None).
    """
    f8 = np.float64
    depth = np.zeros((0, 0, 0)) if depth is None else np.ascontiguousarray(depth, dtype=f8)
    a, b = poses.groups, points.groups
    status = poses.status if twists else np.full_like(poses.status, -1)
    # A skipped image's voxel centre lies within radius + a voxel diagonal of the centre's.
    margin = np.sqrt(3.0) * grid.h
    threads = batch.threads()
    if band is None:
        code, normal = np.full(grid.shape, _NOT_HIT, np.int32), np.zeros((0, 3))
    else:
        code, normal = band.slot.copy(), np.ascontiguousarray(band.normal, f8)
    code[hit & (code < 0)] = _HIT
    best = np.full((threads, len(normal)), -np.inf)
    best_at = np.zeros((threads, len(normal), 3))
    args = (np.ascontiguousarray(poses.o, f8), np.ascontiguousarray(poses.R, f8),
            np.ascontiguousarray(points.p, f8), a.coarse, a.fine, b.coarse, b.fine, a.centre,
            poses.spread, poses.turn, np.ascontiguousarray(poses.twist, f8),
            np.ascontiguousarray(poses.twist_norm, f8),
            np.ascontiguousarray(poses.twist_dev, f8), status, b.centre, points.spread,
            points.line, points.line_max, points.line_dev,
            TWIST_SLACK, depth, grid.origin.astype(f8), grid.h, margin, code, normal)
    counts = np.zeros((threads, 2), dtype=np.int64)

    def part(start: int, stop: int, k: int) -> None:
        counts[k] += _mark_pairs(*args, best[k], best_at[k], start, stop)

    # Coarse groups differ in cost by far (most pairs of some are skipped): many pieces.
    batch.in_parts(part, len(a.coarse) - 1, least=1, pieces=16)
    marked, outside = counts.sum(axis=0)
    hit |= code == _HIT
    if band is None:
        return int(marked), int(outside), None
    hit[tuple(band.index.T)] |= np.isfinite(best).any(axis=0)  # a band voxel's hits
    # The outermost over the threads (heights in voxel units, measured from the grid origin),
    # ties by the kernel's rule.
    height, at = best[0].copy(), best_at[0].copy()
    for their_height, their_at in zip(best[1:], best_at[1:], strict=True):
        x, y, z = their_at.T
        first = (x < at[:, 0]) | (x == at[:, 0]) & ((y < at[:, 1]) | (y == at[:, 1])
                                                     & (z < at[:, 2]))
        take = (their_height > height) | (their_height == height) & first
        height[take], at[take] = their_height[take], their_at[take]
    point = grid.origin + grid.h * at
    rec = Outermost(np.where(np.isfinite(height), np.einsum("ij,ij->i", normal, point),
                             -np.inf), point)
    return int(marked), int(outside), rec


def mark_pairs_reference(grid: Grid, hit: np.ndarray, o1: np.ndarray, R1: np.ndarray,
                         p: np.ndarray) -> int:
    """NumPy version of :func:`mark_pairs` without skipping (small inputs only)."""
    x = (o1[:, None, :] + turned_rows(R1, p)).reshape(-1, 3)
    idx = grid.index(x)
    inside = np.all((idx >= 0) & (idx < np.array(grid.shape)), axis=1)
    i = idx[inside]
    hit[i[:, 0], i[:, 1], i[:, 2]] = True
    return int((~inside).sum())


