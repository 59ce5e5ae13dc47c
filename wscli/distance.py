"""The exact Euclidean distance transform of a voxel mask, compiled and split over the cores:
the same numbers as ``scipy.ndimage.distance_transform_edt`` (the distance from each nonzero
voxel's centre to the nearest zero one's, in voxels), in a fraction of its time.

scipy finds each voxel's nearest zero voxel (its feature transform) on one core and only then
the distances; here the squared distances are found directly, by the lower envelope of
parabolas along each axis in turn (Felzenszwalb & Huttenlocher, Theory of Computing 8, 2012),
one pass per axis, the lines of a pass split over threads. Every squared distance is a sum of
squared integers, found exactly (the envelope's crossings are compared in floating point, but
a crossing that rounding could misplace lies on a voxel, where the parabolas it separates take
the same value), so its square root is scipy's to the last bit; a test compares the two.
"""

from __future__ import annotations

import numba
import numpy as np
from scipy import ndimage

from wscli.kinematics import batch

_njit = numba.njit(cache=True, nogil=True)


@_njit
def _squared_lines(f, start, stop):
    """In place, along the last axis of f (L, n) for lines start .. stop: each line's squared
    distance f[p] = min over q of f[q] + (p - q)^2, from the values f (0 at zero voxels, inf
    elsewhere on the first pass; the previous pass's squared distances after it)."""
    n = f.shape[1]
    v = np.empty(n, dtype=np.int64)  # sources of the envelope's parabolas
    z = np.empty(n + 1)  # where each one starts
    line = np.empty(n)
    for r in range(start, stop):
        for q in range(n):
            line[q] = f[r, q]
        k = -1
        for q in range(n):
            fq = line[q]
            if fq == np.inf:  # no source here (an infinite parabola is never the lowest)
                continue
            if k < 0:
                k = 0
                v[0] = q
                z[0] = -np.inf
                z[1] = np.inf
                continue
            s = ((fq + q * q) - (line[v[k]] + v[k] * v[k])) / (2.0 * (q - v[k]))
            while s <= z[k]:  # z[0] = -inf ends this
                k -= 1
                s = ((fq + q * q) - (line[v[k]] + v[k] * v[k])) / (2.0 * (q - v[k]))
            k += 1
            v[k] = q
            z[k] = s
            z[k + 1] = np.inf
        if k < 0:  # a line without a source keeps inf
            continue
        j = 0
        for p in range(n):
            while z[j + 1] < p:
                j += 1
            d = p - v[j]
            f[r, p] = line[v[j]] + d * d


def _pass(f: np.ndarray) -> None:
    """:func:`_squared_lines` over every line of a C-contiguous (a, b, n) array."""
    lines = f.reshape(-1, f.shape[-1])
    batch.in_parts(lambda a, b, _: _squared_lines(lines, a, b), len(lines), least=64)


def edt(mask: np.ndarray) -> np.ndarray:
    """(nx, ny, nz) float64: ``scipy.ndimage.distance_transform_edt(mask)``, unit voxels.

    The NumPy fallback (numba missing, or WSCLI_KERNEL=numpy) and a mask without a zero voxel
    (no distance is defined; scipy's answer is kept) go to scipy."""
    mask = np.asarray(mask)
    if mask.ndim != 3 or not batch.compiled() or mask.all():
        return ndimage.distance_transform_edt(mask)
    f = np.where(mask, np.inf, 0.0)  # (x, y, z)
    _pass(f)  # along z
    f = np.ascontiguousarray(f.transpose(0, 2, 1))  # (x, z, y)
    _pass(f)  # along y
    f = np.ascontiguousarray(f.transpose(2, 1, 0))  # (y, z, x)
    _pass(f)  # along x
    np.sqrt(f, out=f)
    return np.ascontiguousarray(f.transpose(2, 0, 1))  # (x, y, z)
