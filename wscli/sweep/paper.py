"""The paper's boundary-surface procedure (Section 7): images of the 2-faces of the actuator box.

Four actuators at their min or max, the other two swept at the configured steps: all
C(6, 2) x 2**4 = 240 two-faces, forward kinematics by superposition at each grid point. Each
2-face grid becomes a triangulated surface patch; the envelope is the region these patches
enclose, found by voxelizing the triangles (:func:`wscli.sweep.marking.mark_triangles`) and
filling. Points that do not assemble on the home branch are counted, and the triangles that
touch them are left out.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations, product

import numpy as np

from wscli.grid import Grid, Volume, fill
from wscli.kinematics.simulator import Simulator
from wscli.mesh import MeshError
from wscli.surface import PAPER_NOTE, Outermost, Surface, band, coarser, reconstruct
from wscli.surface import volume as surface_volume
from wscli.sweep.marking import mark_triangles

# -- the 2-face grid ------------------------------------------------------------------------


@dataclass(frozen=True)
class TwoFace:
    """One 2-face of the 6-D actuator box: actuators ``swept`` (two indices) on a grid, the other
    four at their min (0) or max (1) as in ``fixed``."""

    swept: tuple[int, int]
    fixed: tuple[int, ...]
    shape: tuple[int, int]
    start: int  # offset of its samples in the stacked sample array


def steps(lo: float, hi: float, step: float) -> np.ndarray:
    """Values lo, lo + step, ..., with hi always included (the last step may be shorter)."""
    count = int(np.floor((hi - lo) / step + 1e-9))
    values = lo + step * np.arange(count + 1)
    return values if np.isclose(values[-1], hi, rtol=0, atol=1e-12) else np.r_[values, hi]


def step_count(lo: float, hi: float, step: float) -> int:
    """len(steps(lo, hi, step)), without making the values (a tiny step would need them all)."""
    count = int(np.floor((hi - lo) / step + 1e-9)) + 1
    return count if np.isclose(lo + step * (count - 1), hi, rtol=0, atol=1e-12) else count + 1


def two_face_points(lower: np.ndarray, upper: np.ndarray, step: np.ndarray) -> int:
    """The number of points :func:`two_faces` makes, counted without making them."""
    n = [step_count(lower[k], upper[k], step[k]) for k in range(6)]
    return 2**4 * sum(n[i] * n[j] for i, j in combinations(range(6), 2))


def two_faces(lower: np.ndarray, upper: np.ndarray, step: np.ndarray
              ) -> tuple[np.ndarray, list[TwoFace]]:
    """All C(6, 2) x 2**4 = 240 two-faces of the actuator box at the paper's steps.

    lower, upper, step : (6,) per actuator. Returns (q (N, 6), faces); each face's samples are
    row-major over its two swept actuators.
    """
    blocks, faces, start = [], [], 0
    for swept in combinations(range(6), 2):
        rest = [k for k in range(6) if k not in swept]
        a = steps(lower[swept[0]], upper[swept[0]], step[swept[0]])
        b = steps(lower[swept[1]], upper[swept[1]], step[swept[1]])
        A, B = (v.ravel() for v in np.meshgrid(a, b, indexing="ij"))
        for fixed in product((0, 1), repeat=4):
            q = np.empty((A.size, 6))
            q[:, swept[0]], q[:, swept[1]] = A, B
            for k, side in zip(rest, fixed, strict=True):
                q[:, k] = upper[k] if side else lower[k]
            blocks.append(q)
            faces.append(TwoFace(swept, fixed, (a.size, b.size), start))
            start += A.size
    return np.concatenate(blocks), faces


def face_triangles(faces: list[TwoFace], ok: np.ndarray) -> np.ndarray:
    """(T, 3) sample indices of the triangles of every 2-face grid whose corners all assemble."""
    tris = []
    for f in faces:
        na, nb = f.shape
        ij = np.arange(na * nb).reshape(na, nb) + f.start
        a, b, c, d = ij[:-1, :-1], ij[1:, :-1], ij[1:, 1:], ij[:-1, 1:]
        tris.append(np.stack([a, b, c], axis=-1).reshape(-1, 3))
        tris.append(np.stack([a, c, d], axis=-1).reshape(-1, 3))
    tris = np.concatenate(tris)
    return tris[ok[tris].all(axis=1)]


# -- the procedure ---------------------------------------------------------------------------


@dataclass
class PaperPoints:
    """The procedure's points. q : (N, 6) actuators; o2 : (N, 3) [m] (NaN where not
    assembled); assembled : (N,); residual : (N,) [m]; faces; triangles : (T, 3) indices"""

    q: np.ndarray
    o2: np.ndarray
    assembled: np.ndarray
    residual: np.ndarray
    faces: list[TwoFace]
    triangles: np.ndarray

    def summary(self) -> dict:
        missing = ~self.assembled
        by_kind = {}
        for f in self.faces:
            kind = "".join("t" if k < 3 else "r" for k in f.swept)
            sl = slice(f.start, f.start + f.shape[0] * f.shape[1])
            entry = by_kind.setdefault({"tt": "theta-theta", "tr": "theta-r",
                                        "rr": "r-r"}[kind], {"faces": 0, "points": 0,
                                                             "not_assembled": 0})
            entry["faces"] += 1
            entry["points"] += f.shape[0] * f.shape[1]
            entry["not_assembled"] += int(missing[sl].sum())
        return {"two_faces": len(self.faces), "points": len(self.q),
                "not_assembled": int(missing.sum()), "by_swept_pair": by_kind,
                "triangles": len(self.triangles),
                "max_residual_m": float(np.nanmax(self.residual)) if self.assembled.any()
                else None}


def points(sim: Simulator, theta_step: float, r_step: float) -> PaperPoints:
    """The 2-face points at the paper's steps [rad, m] and their terminal positions."""
    m = sim.machine
    lower, upper = m.lower, m.upper
    step = np.r_[np.full(3, theta_step), np.full(3, r_step)]
    q, faces = two_faces(lower, upper, step)
    fk = sim.fk(q, bulk=True)
    residual = np.fmax(fk.outer.residual, fk.inner.residual)
    return PaperPoints(q, fk.o2, fk.assembled, residual, faces,
                       face_triangles(faces, fk.assembled))


@dataclass
class Envelope:
    """The region the paper's surfaces enclose, on a voxel grid.

    shell : voxels the triangles pass through; solid : filled (finest grid)
    surface : its sub-voxel boundary surface (:mod:`wscli.surface`); volume : that surface's
    volume with its error; enclosed_fraction : share of the solid not on the shell itself
    record : the outermost point on the triangles of each band voxel (the surface's samples)
    """

    shell: np.ndarray
    solid: np.ndarray
    surface: Surface
    volume: Volume
    enclosed_fraction: float
    record: Outermost
    outside_grid: int

    @property
    def surface_points(self) -> np.ndarray:
        """(M, 3) points on the triangles, at most one per band voxel [m]."""
        return self.record.points()[1]


#: The surfaces are said to enclose a region when filling adds at least this share of the
#: solid beyond the voxels the surfaces themselves pass through.
ENCLOSES = 0.05


def envelope(pp: PaperPoints, grid: Grid) -> Envelope:
    """Voxelize the triangulated 2-face surfaces on ``grid``, fill them, and trace the filled
    region's sub-voxel boundary on the triangles' outermost points."""
    shell = np.zeros(grid.shape, dtype=bool)
    vertices = np.nan_to_num(pp.o2)
    outside, _ = mark_triangles(grid, shell, vertices, pp.triangles)
    solid = fill(shell)
    if not solid.any():
        raise MeshError("paper envelope: the surfaces enclose nothing")
    b = band(solid)
    _, record = mark_triangles(grid, shell.copy(), vertices, pp.triangles, band=b)
    fine = reconstruct(grid, solid, record, b, "paper envelope mesh", b)
    # The triangles are the procedure's surfaces exactly: only the voxel size limits the
    # surface, so the sequence keeps the samples and coarsens the grid.
    lower = [coarser(grid, solid, record, k, "paper envelope mesh") for k in (2, 4)]
    volume = surface_volume([fine.volume_m3] + [s.volume_m3 for s in lower], grid.h,
                            PAPER_NOTE, density=(1.0, 1.0, 1.0))
    filled = solid.sum()
    enclosed = float((filled - shell.sum()) / filled) if filled else 0.0
    return Envelope(shell, solid, fine, volume, enclosed, record, outside)
