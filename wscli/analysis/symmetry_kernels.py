"""The voxel IoU's loop, compiled: random points of a solid's voxels moved by each transform
and looked up in the unmoved grid (:func:`moved_hits`), what :func:`wscli.analysis.symmetry.
voxel_iou` does in NumPy with (n, 3) temporaries of every point, once per transform, split
over the cores (:func:`wscli.kinematics.batch.in_parts`).

The long-links workspace's (427,940 voxels, 4 points each, three transforms) took 0.87 s
in NumPy, most of it making and filling those arrays. The points are drawn from the same
random stream in the same order, and each is moved and floored as NumPy does (a product
with a 3 x 3 matrix sums in another order, which could tip a point lying within rounding of
a voxel face, about 1e-16 of them); a test compares the counts with NumPy's.
"""

from __future__ import annotations

import numpy as np

from wscli.kinematics import batch


@batch.njit
def _moved_hits(voxels, random, per_voxel, origin, h, transforms, solid, hits, start, stop):
    """For voxels start .. stop of ``voxels`` (m, 3) and their ``per_voxel`` points (rows
    k per_voxel .. of ``random`` (m per_voxel, 3) in [0, 1)): into hits[t] the points that
    transform t moves into a True voxel of ``solid``."""
    nx, ny, nz = solid.shape
    for t in range(transforms.shape[0]):
        T = transforms[t]
        count = 0
        for k in range(start, stop):
            for s in range(per_voxel):
                r = random[k * per_voxel + s]
                p0 = origin[0] + (voxels[k, 0] + r[0]) * h
                p1 = origin[1] + (voxels[k, 1] + r[1]) * h
                p2 = origin[2] + (voxels[k, 2] + r[2]) * h
                i = np.floor((p0 * T[0, 0] + p1 * T[0, 1] + p2 * T[0, 2] - origin[0]) / h)
                j = np.floor((p0 * T[1, 0] + p1 * T[1, 1] + p2 * T[1, 2] - origin[1]) / h)
                m = np.floor((p0 * T[2, 0] + p1 * T[2, 1] + p2 * T[2, 2] - origin[2]) / h)
                if 0 <= i < nx and 0 <= j < ny and 0 <= m < nz and solid[int(i), int(j), int(m)]:
                    count += 1
        hits[t] += count


def moved_hits(voxels: np.ndarray, random: np.ndarray, per_voxel: int, origin: np.ndarray,
               h: float, transforms: np.ndarray, solid: np.ndarray) -> np.ndarray:
    """(t,) how many of the points ``origin + (voxel + random) h`` (``per_voxel`` rows of
    ``random`` per row of ``voxels``, in order) each transform (t, 3, 3) moves into a True
    voxel of ``solid`` (False outside the grid)."""
    voxels = np.ascontiguousarray(voxels, dtype=np.int64)
    random = np.ascontiguousarray(random, dtype=np.float64)
    transforms = np.ascontiguousarray(transforms, dtype=np.float64)
    solid = np.ascontiguousarray(solid, dtype=np.bool_)
    origin = np.ascontiguousarray(origin, dtype=np.float64)
    parts = np.zeros((batch.threads(), len(transforms)), dtype=np.int64)
    batch.in_parts(lambda a, b, w: _moved_hits(voxels, random, per_voxel, origin, float(h),
                                               transforms, solid, parts[w], a, b),
                   len(voxels), least=20_000)
    return parts.sum(axis=0)
