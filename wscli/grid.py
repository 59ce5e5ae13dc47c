"""Voxel grids and solids by filling (NumPy and SciPy only).

A voxel is *hit* when a sample lands in it. Where the samples cover a surface densely, the hit
voxels form a closed shell, and the solid is the shell plus everything the outside cannot reach
(:func:`fill`). A voxel solid is biased high by about 0.75 x area x voxel size (the mean
half-width of a cube): volumes are measured on the sub-voxel surface of :mod:`wscli.surface`,
never by counting voxels. Nested coarser grids (2h, 4h; a coarse voxel is hit when any of its
8 children is, :func:`coarsen_any`) give that surface's error.

The compiled kernels that mark voxels live in :mod:`wscli.sweep.marking`; this module loads no
numba, so meshing, symmetry, rendering and reporting can use grids without it.
"""

from __future__ import annotations

from dataclasses import dataclass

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
    def around(cls, lo: np.ndarray, hi: np.ndarray, h: float, pad: float, multiple: int = 4,
               mirror_x: bool = False) -> Grid:
        """A grid covering [lo - pad, hi + pad] whose shape is a multiple of ``multiple``, so the
        coarser nested grids (2h, 4h) tile it exactly.

        mirror_x : for a solid symmetric under x -> -x: x = 0 is the centre plane of a column
        of voxels, so voxel i and voxel :meth:`mirror_index` (i) are mirror images (a point
        at x = 0 and its mirror fall in the same voxel, which a grid plane at x = 0 would
        split by rounding). The columns past the mirror of the first are padding."""
        lo = np.asarray(lo, float) - pad
        hi = np.asarray(hi, float) + pad
        if mirror_x:
            m = int(np.ceil(max(-lo[0], hi[0]) / h - 0.5))
            lo[0], hi[0] = -(m + 0.5) * h, (m + 0.5) * h
        n = np.ceil((hi - lo) / h / multiple - 1e-9).astype(int) * multiple
        return cls(lo, float(h), tuple(int(v) for v in n))

    def mirror_index(self) -> int | None:
        """The i' = c - i that mirrors voxel columns in x = 0, if x = 0 is a voxel centre
        plane (:meth:`around` with ``mirror_x``), else None."""
        c = -2.0 * self.origin[0] / self.h - 1.0
        return int(round(c)) if abs(c - round(c)) < 1e-6 else None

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
        # A flat index (clipped: the points outside read some voxel, then count as False)
        # and np.take: fancy indexing by three index arrays is several times slower here.
        flat = np.ravel_multi_index(idx.T, self.shape, mode="clip")
        return np.take(mask.reshape(-1), flat) & inside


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
    from wscli.distance import edt  # compiled: the folder side of the layout loads no numba

    return edt(solid).astype(np.float32) * h


@dataclass(frozen=True)
class Volume:
    """A volume and its error, from a sequence of measurements (:func:`wscli.surface.volume`).

    value_m3 : the estimate (the first of the sequence); error_m3 : its stated error
    voxel_m : (L,) voxel sizes of the sequence; sequence_m3 : (L,) volumes measured at them
    density : (L,) sampling density of each, relative to the first (1 where the samples
    are exact surfaces); observed_ratio : (V1 - V2) / (V2 - V3), None if undefined
    method : how the error was formed, in words
    """

    value_m3: float
    error_m3: float
    voxel_m: tuple[float, ...]
    sequence_m3: tuple[float, ...]
    density: tuple[float, ...]
    observed_ratio: float | None
    method: str

    def as_dict(self) -> dict:
        return {"value_m3": self.value_m3, "error_m3": self.error_m3,
                "relative_error": self.error_m3 / self.value_m3 if self.value_m3 else None,
                "sequence": {"voxel_m": list(self.voxel_m),
                             "volume_m3": list(self.sequence_m3),
                             "sampling_density": list(self.density)},
                "observed_ratio": self.observed_ratio, "method": self.method}
