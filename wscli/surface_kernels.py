"""The sub-voxel surface's per-point loops, compiled: its implicit function at the band's
centres (:func:`field_values`), the envelope's outlier test (:func:`below`) and the normal
fit's covariances (:func:`covariances`). Each does what its NumPy reference in
:mod:`wscli.surface` (``_field_values``, ``_below``, ``_covariances``) does with (n, k, 3)
temporaries, one point per loop iteration over its neighbours, split over the cores
(:func:`wscli.kinematics.batch.in_parts`).

``surface.field`` took 1.74 CPU-s of a paper sweep over its 15 surfaces with the NumPy chain,
0.99 with this kernel (what is left is the neighbour query); on the dense workspace's band
(92,278 centres) the chain takes 0.36 CPU-s, the kernel 0.04. The same numbers to rounding
(sums in another order; 3e-17 m there); a test compares the two on shapes with and without
a sharp rim.

Downstream, rounding can tip one of the reconstruction's discrete choices where its input is
degenerate (the side of a crease whose other face's points lie in the nearest point's plane,
as on the paper's shared triangle edges; a fitted normal's orientation where it stands
across the voxel normal). On the bundled designs only the long-links paper envelope, the
noisiest surface (0.96 +- 0.13 m^3), moves: 0.959374 m^3 from the NumPy sums, 0.959337 from
these (0.03 % of its stated error, its error 0.1289 -> 0.1294 m^3), and its constant-
orientation workspace by 1e-6 of itself; the paper design's numbers and the dense workspaces
agree to 1e-12.
"""

from __future__ import annotations

import numpy as np

from wscli import surface
from wscli.kinematics import batch


@batch.njit
def _field_values(z, d, j, pts, normals, outside, sigma, disc_radius, like_facing, value, has,
                  start, stop):
    """surface._field_values for the centres start .. stop, into value and has."""
    k_max = d.shape[1]
    for i in range(start, stop):
        has[i] = False
        value[i] = 0.0
        if not np.isfinite(d[i, 0]):
            continue
        j0 = j[i, 0]
        n00, n01, n02 = normals[j0, 0], normals[j0, 1], normals[j0, 2]
        p00, p01, p02 = pts[j0, 0], pts[j0, 1], pts[j0, 2]
        total = weighted = total2 = weighted2 = below = 0.0
        disc = np.inf
        for k in range(k_max):
            dk = d[i, k]
            if not np.isfinite(dk):  # no further neighbour within reach
                continue
            jk = j[i, k]
            nk0, nk1, nk2 = normals[jk, 0], normals[jk, 1], normals[jk, 2]
            o0, o1, o2 = z[i, 0] - pts[jk, 0], z[i, 1] - pts[jk, 1], z[i, 2] - pts[jk, 2]
            dist = nk0 * o0 + nk1 * o1 + nk2 * o2
            r = dk / sigma
            w = np.exp(-(r * r))
            if n00 * nk0 + n01 * nk1 + n02 * nk2 > like_facing:
                total += w
                weighted += w * dist
            else:
                total2 += w
                weighted2 += w * dist
                below += w * (n00 * (pts[jk, 0] - p00) + n01 * (pts[jk, 1] - p01)
                              + n02 * (pts[jk, 2] - p02))
            a0, a1, a2 = o0 - dist * nk0, o1 - dist * nk1, o2 - dist * nk2
            beyond = max(np.sqrt(a0 * a0 + a1 * a1 + a2 * a2) - disc_radius, 0.0)
            disc = min(disc, np.hypot(dist, beyond))
        if not total > 1e-12:
            continue
        has[i] = True
        v = weighted / total
        if total2 > 1e-12:
            d2 = weighted2 / total2
            v = max(v, d2) if below < 0.0 else min(v, d2)
        value[i] = disc if outside[i] else v


def field_values(z: np.ndarray, d: np.ndarray, j: np.ndarray, pts: np.ndarray,
                 normals: np.ndarray, outside: np.ndarray, h: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`wscli.surface._field_values`, compiled."""
    f = np.ascontiguousarray
    args = (f(z, float), f(d, float), f(j, np.int64), f(pts, float), f(normals, float),
            f(outside, bool), float(surface.WEIGHT_VOXELS * h), float(surface.DISC_VOXELS * h),
            float(surface.LIKE_FACING))
    value, has = np.empty(len(z)), np.empty(len(z), dtype=bool)
    batch.in_parts(lambda a, b, _: _field_values(*args, value, has, a, b), len(z), least=4096)
    return value, has


@batch.njit
def _below(pts, normals, d, j, sigma, like_facing, out, start, stop):
    """surface._below for the points start .. stop, into out."""
    k_max = d.shape[1]
    for i in range(start, stop):
        n0, n1, n2 = normals[i, 0], normals[i, 1], normals[i, 2]
        total = rise = 0.0
        for k in range(k_max):
            dk = d[i, k]
            if not np.isfinite(dk):
                continue
            jk = j[i, k]
            m0, m1, m2 = normals[jk, 0], normals[jk, 1], normals[jk, 2]
            if not n0 * m0 + n1 * m1 + n2 * m2 > like_facing:
                continue
            r = dk / sigma
            w = np.exp(-(r * r))
            total += w
            rise += w * (m0 * (pts[i, 0] - pts[jk, 0]) + m1 * (pts[i, 1] - pts[jk, 1])
                         + m2 * (pts[i, 2] - pts[jk, 2]))
        out[i] = rise / total if total > 0.0 else 0.0


def below(pts: np.ndarray, normals: np.ndarray, d: np.ndarray, j: np.ndarray, h: float
          ) -> np.ndarray:
    """:func:`wscli.surface._below`, compiled."""
    f = np.ascontiguousarray
    args = (f(pts, float), f(normals, float), f(d, float), f(j, np.int64),
            float(surface.WEIGHT_VOXELS * h), float(surface.LIKE_FACING))
    out = np.empty(len(pts))
    batch.in_parts(lambda a, b, _: _below(*args, out, a, b), len(pts), least=4096)
    return out


@batch.njit
def _covariances(pts, normals, d, j, sigma, like_facing, cov, usable, start, stop):
    """surface._covariances for the points start .. stop, into cov and usable."""
    k_max = d.shape[1]
    weight = np.empty(k_max)  # of each neighbour, 0 where it does not count
    for i in range(start, stop):
        n0, n1, n2 = normals[i, 0], normals[i, 1], normals[i, 2]
        total = c0 = c1 = c2 = 0.0
        count = 0
        for k in range(k_max):  # the weighted centre of the like-facing neighbours
            weight[k] = 0.0
            dk = d[i, k]
            if not np.isfinite(dk):
                continue
            jk = j[i, k]
            if not n0 * normals[jk, 0] + n1 * normals[jk, 1] + n2 * normals[jk, 2] > like_facing:
                continue
            r = dk / sigma
            w = np.exp(-(r * r))
            weight[k] = w
            total += w
            count += 1
            c0 += w * pts[jk, 0]
            c1 += w * pts[jk, 1]
            c2 += w * pts[jk, 2]
        for a in range(3):
            for b in range(3):
                cov[i, a, b] = 0.0
        usable[i] = count >= 5 and total > 0.0
        if not total > 0.0:
            continue
        c0, c1, c2 = c0 / total, c1 / total, c2 / total
        for k in range(k_max):  # their weighted scatter about it
            w = weight[k]
            if w == 0.0:
                continue
            jk = j[i, k]
            o0, o1, o2 = pts[jk, 0] - c0, pts[jk, 1] - c1, pts[jk, 2] - c2
            cov[i, 0, 0] += w * o0 * o0
            cov[i, 0, 1] += w * o0 * o1
            cov[i, 0, 2] += w * o0 * o2
            cov[i, 1, 1] += w * o1 * o1
            cov[i, 1, 2] += w * o1 * o2
            cov[i, 2, 2] += w * o2 * o2
        cov[i, 1, 0], cov[i, 2, 0], cov[i, 2, 1] = cov[i, 0, 1], cov[i, 0, 2], cov[i, 1, 2]


def covariances(pts: np.ndarray, normals: np.ndarray, d: np.ndarray, j: np.ndarray, h: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`wscli.surface._covariances`, compiled."""
    f = np.ascontiguousarray
    args = (f(pts, float), f(normals, float), f(d, float), f(j, np.int64),
            float(surface.NORMAL_REACH_VOXELS * h), float(surface.LIKE_FACING))
    cov, usable = np.empty((len(pts), 3, 3)), np.empty(len(pts), dtype=bool)
    batch.in_parts(lambda a, b, _: _covariances(*args, cov, usable, a, b), len(pts),
                   least=4096)
    return cov, usable
