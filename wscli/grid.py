"""Voxel grids, solids by filling, and volumes with an error estimate (NumPy and SciPy only).

A voxel is *hit* when a sample lands in it. Where the samples cover a surface densely, the hit
voxels form a closed shell, and the solid is the shell plus everything the outside cannot reach
(:func:`fill`). A hit volume is biased high by about 0.75 x area x voxel size (the mean half-width
of a cube), so volumes are measured on nested grids h, 2h, 4h (a coarse voxel is hit when any of
its 8 children is, :func:`coarsen_any`) and extrapolated (:func:`richardson`).

The compiled kernels that mark voxels live in :mod:`wscli.sweep.marking`; this module loads no
numba, so meshing, symmetry, rendering and reporting can use grids without it.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np
from scipy import ndimage


@dataclass(frozen=True)
class Grid:
    """A regular voxel grid: voxel (i, j, k) spans origin + h (i, j, k) to origin + h (i + 1,
    j + 1, k + 1).

    origin : (3,) [m]; h : voxel edge [m]; shape : voxels per axis
    """

    origin: np.ndarray
    h: float
    shape: tuple[int, int, int]

    @classmethod
    def around(cls, lo: np.ndarray, hi: np.ndarray, h: float, pad: float, multiple: int = 4
               ) -> Grid:
        """A grid covering [lo - pad, hi + pad] whose shape is a multiple of ``multiple``, so the
        coarser nested grids (2h, 4h) tile it exactly."""
        lo = np.asarray(lo, float) - pad
        n = np.ceil((np.asarray(hi, float) + pad - lo) / h / multiple).astype(int) * multiple
        return cls(lo, float(h), tuple(int(v) for v in n))

    @property
    def voxels(self) -> int:
        return int(np.prod(self.shape))

    def coarser(self, k: int) -> Grid:
        """The nested grid of voxel k h."""
        return Grid(self.origin, self.h * k, tuple(s // k for s in self.shape))

    def centres(self, idx: np.ndarray) -> np.ndarray:
        """(N, 3) voxel centres [m] of (N, 3) integer indices."""
        return self.origin + (np.asarray(idx) + 0.5) * self.h

    def index(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) integer voxel indices of (N, 3) points (may lie outside the grid)."""
        return np.floor((np.asarray(points) - self.origin) / self.h).astype(np.int64)

    def contains(self, mask: np.ndarray, points: np.ndarray) -> np.ndarray:
        """(N,) True where a point falls in a True voxel of ``mask`` (False outside the grid)."""
        idx = self.index(points)
        inside = np.all((idx >= 0) & (idx < np.array(self.shape)), axis=1)
        out = np.zeros(len(idx), dtype=bool)
        i = idx[inside]
        out[inside] = mask[i[:, 0], i[:, 1], i[:, 2]]
        return out


# -- solids and volumes ----------------------------------------------------------------------


def coarsen_any(hit: np.ndarray, k: int) -> np.ndarray:
    """Hits on the nested grid of voxel k h: a coarse voxel is hit when any child is (the rule
    for hit shells, which must stay closed)."""
    nx, ny, nz = (s // k for s in hit.shape)
    return hit[: nx * k, : ny * k, : nz * k].reshape(nx, k, ny, k, nz, k).any(axis=(1, 3, 5))


def coarsen_majority(solid: np.ndarray, grid: Grid) -> tuple[np.ndarray, Grid]:
    """A solid on the nested grid of voxel 2h: a coarse voxel is solid when at least half of
    its 8 children are (the rule for filled solids, which keeps their volume unbiased)."""
    nx, ny, nz = (s // 2 for s in solid.shape)
    children = solid[: 2 * nx, : 2 * ny, : 2 * nz].reshape(nx, 2, ny, 2, nz, 2)
    return children.mean(axis=(1, 3, 5)) >= 0.5, grid.coarser(2)


def fill(hit: np.ndarray) -> np.ndarray:
    """The solid bounded by the hit voxels: every voxel that no face-connected path of empty
    voxels joins to the grid's border."""
    empty = ~hit
    labels, _ = ndimage.label(empty)
    border = np.unique(np.concatenate([
        labels[0].ravel(), labels[-1].ravel(), labels[:, 0].ravel(), labels[:, -1].ravel(),
        labels[:, :, 0].ravel(), labels[:, :, -1].ravel()]))
    outside = np.isin(labels, border[border > 0])
    return ~outside


def depth(solid: np.ndarray, h: float) -> np.ndarray:
    """Distance [m] from each voxel centre to the nearest centre outside ``solid`` (0 outside)."""
    return ndimage.distance_transform_edt(solid).astype(np.float32) * h


@dataclass(frozen=True)
class Volume:
    """A volume measured on nested grids and extrapolated.

    voxel_m : (L,) voxel sizes h, 2h, ...; voxel_m3 : (L,) solid volumes at those sizes
    value_m3 : the estimate; error_m3 : its estimated error (voxel part plus sampling part)
    voxel_error_m3, sampling_error_m3 : the two parts; sampling : how the second was formed
    """

    voxel_m: tuple[float, ...]
    voxel_m3: tuple[float, ...]
    value_m3: float
    error_m3: float
    voxel_error_m3: float
    sampling_error_m3: float = 0.0
    sampling: dict | None = None

    def as_dict(self) -> dict:
        return {"value_m3": self.value_m3, "error_m3": self.error_m3,
                "voxel_error_m3": self.voxel_error_m3,
                "sampling_error_m3": self.sampling_error_m3,
                "voxel_m": list(self.voxel_m), "voxel_volumes_m3": list(self.voxel_m3),
                "sampling": self.sampling, "method": RICHARDSON_NOTE,
                "relative_error": self.error_m3 / self.value_m3 if self.value_m3 else None}


RICHARDSON_NOTE = (
    "Voxel volumes V(h) on nested grids h, 2h, 4h are biased by about +0.75 x area x h. "
    "R = 2 V(h) - V(2h) removes the linear term; V(2h) and V(4h) are means over 8 alignments "
    "of the coarse grid on the fine one (this averages out aliasing). With R' = 2 V(2h) - "
    "V(4h), the voxel error is 2 |R - R'|: on a ball, a box and a torus (tests) the actual "
    "error of R stayed below 1.5 |R - R'|. "
    "Where samples, not the voxels, limit the result (dense method), the same is done at a "
    "half and a quarter of the sampling density: sampling can only miss volume, and with "
    "first-order convergence what the full density still misses is about the change D from "
    "half to full density, so the truth lies in [R, R + D]; the value is the middle, R + D / 2, "
    "and the sampling error D / 2 (the quarter density gives the observed ratio of successive "
    "changes, reported as a check of that assumption).")

#: Voxel error = this factor x |R - R'| (calibrated on shapes of known volume, see tests).
RICHARDSON_SAFETY = 2.0


def richardson(h: float, volumes: list[float]) -> Volume:
    """Volume from solid volumes on nested grids of voxel h, 2h, 4h (finest first)."""
    sizes = tuple(h * 2**k for k in range(len(volumes)))
    fine = 2.0 * volumes[0] - volumes[1]
    coarse = 2.0 * volumes[1] - volumes[2]
    err = RICHARDSON_SAFETY * abs(fine - coarse)
    return Volume(sizes, tuple(float(v) for v in volumes), float(fine), float(err), float(err))


def with_sampling(full: Volume, half: Volume, quarter: Volume | None = None) -> Volume:
    """``full`` corrected for what the sampling may still miss (see RICHARDSON_NOTE).

    The deficit assumes first-order convergence in the sampling density (each halving of the
    spacing gains half as much as the one before), so it equals the last change. The observed
    ratio of successive changes is reported, not used: it is noisy (0.43 at 2 cm and 0.9 at
    1 cm voxels on the paper design, whose two results agree within their errors)."""
    change = full.value_m3 - half.value_m3
    deficit = abs(change)
    info = {"full_m3": full.value_m3, "half_m3": half.value_m3, "deficit_m3": deficit}
    if quarter is not None:
        before = half.value_m3 - quarter.value_m3
        info.update(quarter_m3=quarter.value_m3,
                    observed_ratio=change / before if before else None)
    return Volume(full.voxel_m, full.voxel_m3, full.value_m3 + 0.5 * deficit,
                  full.voxel_error_m3 + 0.5 * deficit, full.voxel_error_m3, 0.5 * deficit,
                  info)


#: Alignments of the coarse grids on the fine one, in fine voxels, over which the coarse
#: volumes are averaged: all 8 for 2h, the 8 even ones for 4h.
ALIGNMENTS = {2: tuple(product((0, 1), repeat=3)), 4: tuple(product((0, 2), repeat=3))}


def _coarse_volume(hit: np.ndarray, h: float, k: int) -> float:
    """Mean filled volume on grids of voxel k h over the alignments of :data:`ALIGNMENTS`."""
    total = 0.0
    for off in ALIGNMENTS[k]:
        sub = hit[off[0]:, off[1]:, off[2]:]
        sub = np.pad(sub, [(0, (-n) % k) for n in sub.shape])
        total += float(fill(coarsen_any(sub, k)).sum())
    return total / len(ALIGNMENTS[k]) * (h * k) ** 3


def solid_volumes(hit: np.ndarray, h: float) -> tuple[np.ndarray, list[float]]:
    """The filled solid on the fine grid, and the volumes V(h), V(2h), V(4h) (the coarse ones
    averaged over grid alignments)."""
    solid = fill(hit)
    return solid, [float(solid.sum()) * h**3, _coarse_volume(hit, h, 2),
                   _coarse_volume(hit, h, 4)]
