"""Sub-voxel boundary surfaces: the workspace boundary where the samples put it, not on voxel
faces (NumPy and SciPy; the implicit function's loop compiled in :mod:`wscli.surface_kernels`).

A voxel solid (:mod:`wscli.grid`) knows its boundary to a voxel. The samples that made it know
it far better: where the boundary strata are sampled densely, the outermost samples lie on the
true boundary to a small fraction of a voxel. This module turns them into a surface:

1. A *band* of voxels around the solid's boundary, each with an outward normal (the gradient
   of the solid's smoothed signed distance, :func:`band`).
2. In every band voxel, the *outermost* sample along that normal (:func:`outermost`; the
   compiled marking kernels keep the same record while they mark pairs).
3. The envelope points: the outermost samples of the solid's boundary layer, less those that
   lie clearly below their neighbours' tangent planes (a voxel whose boundary part holds no
   sample keeps a point from deeper inside), with normals refitted to their like-facing
   neighbours (:func:`envelope`, :func:`refine_normals`).
4. An implicit function on the voxel centres near the boundary (:func:`field`): the weighted
   mean of the signed distances to the like-facing points' tangent planes (Hoppe et al.
   1992, SIGGRAPH; with Gaussian weights as in Kolluri 2005, IMLS); at a crease the larger
   (convex) or smaller (concave) of the two faces' values; outside the voxel solid the
   distance to the nearest tangent disc. What the voxels know stays true: a centre outside
   the solid is outside, one deeper than :data:`INSIDE_VOXELS` inside. Loose specks are
   dropped (:func:`despeckle`).
5. Marching cubes at level 0 (:func:`wscli.mesh.from_field`): a closed surface whose vertices
   lie on the estimated boundary. Its volume is the volume.

The estimate's error is measured, not assumed (:func:`volume`): the same reconstruction at
voxel 2h from half the samples and at 4h from a quarter form a sequence whose tail bounds the
error; tests check that bound on shapes of known volume (a ball, a box, a torus, a lens with
a sharp rim) and benchmarks/sweep.py against finer runs of the bundled designs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from wscli.geometry import lengths
from wscli.grid import Grid, Volume, coarsen_any

#: Half-width of the band of voxels that keep an outermost sample, in voxels.
BAND_VOXELS = 4
#: Smoothing of the signed distance whose gradient gives the band's normals, in voxels.
NORMAL_SIGMA = 1.0
#: Neighbours of a point in the implicit function, and how far they count, in voxels.
NEIGHBOURS = 12
REACH_VOXELS = 2.5
#: Width of the Gaussian weights of the implicit function, in voxels.
WEIGHT_VOXELS = 0.6
#: A point deeper than this below its like-facing neighbours' tangent planes is not on the
#: envelope [voxels]; like-facing: normals within about 45 deg.
OUTLIER_VOXELS = 0.25
LIKE_FACING = 0.7
#: Radius of the tangent disc of a point [voxels]: about the points' spacing (one per voxel
#: of the boundary layer), so that the discs cover the surface.
DISC_VOXELS = 0.75
#: Centres deeper than this inside the voxel solid are inside the surface [voxels].
INSIDE_VOXELS = 2.0


def signed_distance(solid: np.ndarray) -> np.ndarray:
    """(nx, ny, nz) float32: distance [voxels] from each voxel centre to the voxel boundary,
    positive outside, negative inside (+-0.5 in the layers next to it).

    One distance transform, to the centres of the inner layer (voxels of the solid with a
    face neighbour outside it): exact in that layer and next to it, within a few tenths of
    a voxel further out, which is all the band needs."""
    from wscli.distance import edt  # compiled: imported only where it is used

    outside = ~solid
    layer = solid & ndimage.binary_dilation(outside, border_value=1)
    d = edt(~layer).astype(np.float32)
    # Inside: the layer is at -0.5. Outside: the layer's centres are 1 voxel in from the
    # boundary's outside neighbours, so the first outside layer (d = 1) is at +0.5.
    return np.where(solid, -0.5 - d, d - 0.5)


@dataclass(frozen=True)
class Band:
    """The voxels within :data:`BAND_VOXELS` of a solid's boundary.

    slot : (nx, ny, nz) int32, the band index of each voxel, -1 outside the band
    index : (B, 3) voxel indices; normal : (B, 3) outward unit normals at their centres
    distance : (B,) signed distance [voxels] of :func:`signed_distance`; sd : all of it
    layer : (B,) the boundary layer: voxels of the solid with a neighbour outside it (across
    a face, an edge or a corner)
    """

    slot: np.ndarray
    index: np.ndarray
    normal: np.ndarray
    distance: np.ndarray
    sd: np.ndarray
    layer: np.ndarray

    @property
    def size(self) -> int:
        return len(self.index)


def band(solid: np.ndarray, width: float = BAND_VOXELS) -> Band:
    """The band of ``solid`` with normals from its Gaussian-smoothed signed distance."""
    sd = signed_distance(solid)
    index = np.argwhere(np.abs(sd) <= width)
    smooth = ndimage.gaussian_filter(sd, NORMAL_SIGMA, mode="nearest")
    grad = np.empty((len(index), 3))
    upper = np.array(solid.shape) - 1
    for axis in range(3):
        hi, lo = index.copy(), index.copy()
        hi[:, axis] = np.minimum(hi[:, axis] + 1, upper[axis])
        lo[:, axis] = np.maximum(lo[:, axis] - 1, 0)
        grad[:, axis] = (smooth[tuple(hi.T)] - smooth[tuple(lo.T)])
    norm = lengths(grad, keepdims=True)
    normal = np.divide(grad, norm, out=np.zeros_like(grad), where=norm > 0)
    slot = np.full(solid.shape, -1, dtype=np.int32)
    slot[tuple(index.T)] = np.arange(len(index), dtype=np.int32)
    around = ndimage.binary_dilation(~solid, np.ones((3, 3, 3), bool), border_value=1)
    layer = solid[tuple(index.T)] & around[tuple(index.T)]
    return Band(slot, index, normal, sd[tuple(index.T)], sd, layer)


@dataclass
class Outermost:
    """Per band voxel, the outermost sample along its normal: height (B,) its height n . x
    [m] (-inf where the voxel holds none) and point (B, 3) [m]."""

    height: np.ndarray
    point: np.ndarray

    @classmethod
    def empty(cls, size: int) -> Outermost:
        return cls(np.full(size, -np.inf), np.zeros((size, 3)))

    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """(slots (M,), points (M, 3)) of the voxels that hold a sample."""
        has = np.isfinite(self.height)
        return np.flatnonzero(has), self.point[has]


def outermost(grid: Grid, b: Band, points: np.ndarray) -> Outermost:
    """The outermost of (N, 3) points [m] in each band voxel (NumPy; the marking kernels keep
    the same record while marking pairs)."""
    rec = Outermost.empty(b.size)
    idx = grid.index(points)
    inside = np.all((idx >= 0) & (idx < np.array(grid.shape)), axis=1)
    slot = np.full(len(points), -1)
    slot[inside] = b.slot[tuple(idx[inside].T)]
    keep = slot >= 0
    s, p = slot[keep], np.asarray(points, float)[keep]
    h = np.einsum("ij,ij->i", b.normal[s], p)
    # The last of each slot after sorting by (slot, height) is its outermost point.
    order = np.lexsort((h, s))
    s, h, p = s[order], h[order], p[order]
    last = np.r_[s[1:] != s[:-1], True]
    rec.height[s[last]] = h[last]
    rec.point[s[last]] = p[last]
    return rec


def _weights(d: np.ndarray, sigma: float) -> np.ndarray:
    return np.where(np.isfinite(d), np.exp(-(d / sigma) ** 2), 0.0)


def _kernel(name: str):
    """The compiled ``name`` of :mod:`wscli.surface_kernels`, or this module's NumPy ``_name``
    where numba is missing or WSCLI_KERNEL=numpy asks for NumPy (as for the kinematics)."""
    from wscli.kinematics import batch

    if batch.compiled():
        from wscli import surface_kernels

        return getattr(surface_kernels, name)
    return globals()[f"_{name}"]


def envelope(grid: Grid, record: Outermost, b: Band) -> tuple[np.ndarray, np.ndarray, dict]:
    """The envelope points and their outward normals: the outermost samples of the solid's
    boundary layer (voxels of the solid with a neighbour outside it, edges and corners
    included), less those clearly below their like-facing neighbours' tangent planes."""
    slots, pts = record.points()
    in_layer = b.layer
    layer = in_layer[slots]
    slots, pts = slots[layer], pts[layer]
    normals = b.normal[slots]
    info = {"layer_voxels": int(in_layer.sum()), "layer_points": int(len(pts))}
    if len(pts) < 4:
        return pts, normals, {**info, "outliers": 0}
    h = grid.h
    tree = cKDTree(pts)
    d, j = tree.query(pts, k=NEIGHBOURS + 1, distance_upper_bound=REACH_VOXELS * h, workers=-1)
    d, j = d[:, 1:], j[:, 1:]  # without the point itself
    below = _kernel("below")(pts, normals, d, j, h)
    keep = below > -OUTLIER_VOXELS * h
    pts, normals = pts[keep], normals[keep]
    return pts, refine_normals(pts, normals, h), {**info, "outliers": int((~keep).sum())}


def _below(pts: np.ndarray, normals: np.ndarray, d: np.ndarray, j: np.ndarray, h: float
           ) -> np.ndarray:
    """(n,) how far each point lies above its like-facing neighbours' tangent planes (their
    weighted mean, 0 without any), from the neighbours' distances d and indices j (n, k) of
    a cKDTree query (inf and len(pts) where none is within reach). NumPy; the compiled kernel
    (:func:`wscli.surface_kernels.below`) computes the same to rounding."""
    found = np.isfinite(d)
    jj = np.where(found, j, 0)
    like = found & (np.einsum("nd,nkd->nk", normals, normals[jj]) > LIKE_FACING)
    w = np.where(like, _weights(d, WEIGHT_VOXELS * h), 0.0)
    rise = np.einsum("nkd,nkd->nk", normals[jj], pts[:, None, :] - pts[jj])
    total = w.sum(axis=1)
    return np.divide((w * rise).sum(axis=1), total, out=np.zeros(len(pts)), where=total > 0)


#: Neighbours and reach [voxels] of the normal fit; passes of it.
NORMAL_NEIGHBOURS = 10
NORMAL_REACH_VOXELS = 1.6
NORMAL_PASSES = 2


def least_eigenvector(cov: np.ndarray) -> np.ndarray:
    """Unit eigenvectors (N, 3) of the least eigenvalues of symmetric (N, 3, 3) matrices, in
    closed form: the eigenvalue by the trigonometric solution of the characteristic cubic
    (Smith, Comm. ACM 4(4) 1961), the vector as the longest cross product of two rows of
    cov - lambda I (each is orthogonal to the rows' span, the eigenvector). Six times faster
    than LAPACK's batched eigh here (0.05 s against 0.29 s for 200,000); where the least
    eigenvalue is (nearly) double its eigenvector is not one direction, and those rows go to
    eigh. Either sign; a test checks it against eigh."""
    a00, a11, a22 = cov[:, 0, 0], cov[:, 1, 1], cov[:, 2, 2]
    a01, a02, a12 = cov[:, 0, 1], cov[:, 0, 2], cov[:, 1, 2]
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = np.sqrt((b00 * b00 + b11 * b11 + b22 * b22
                 + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12)) / 6.0)
    det = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
           + a02 * (a01 * a12 - b11 * a02))
    safe = np.where(p > 0, p, 1.0)
    r = np.clip(0.5 * det / (safe * safe * safe), -1.0, 1.0)
    lam = q + 2.0 * p * np.cos(np.arccos(r) / 3.0 + 2.0 * np.pi / 3.0)
    m00, m11, m22 = a00 - lam, a11 - lam, a22 - lam
    # Rows (m00, a01, a02), (a01, m11, a12), (a02, a12, m22): r0 x r1, r0 x r2, r1 x r2.
    c = np.empty((3, 3, len(lam)))
    c[0] = (a01 * a12 - a02 * m11, a02 * a01 - m00 * a12, m00 * m11 - a01 * a01)
    c[1] = (a01 * m22 - a02 * a12, a02 * a02 - m00 * m22, m00 * a12 - a01 * a02)
    c[2] = (m11 * m22 - a12 * a12, a12 * a02 - a01 * m22, a01 * a12 - m11 * a02)
    n2 = (c * c).sum(axis=1)  # (3, N)
    best = np.argmax(n2, axis=0)
    at = np.arange(len(lam))
    vec, longest = c[best, :, at], n2[best, at]
    # |r_i x r_j| is about the product of the two larger gaps; far below p^2, a double root.
    single = longest > (1e-6 * p * p) ** 2
    vec /= np.sqrt(np.where(single, longest, 1.0))[:, None]
    if not single.all():
        vec[~single] = np.linalg.eigh(cov[~single])[1][:, :, 0]
    return vec


def _covariances(pts: np.ndarray, normals: np.ndarray, d: np.ndarray, j: np.ndarray, h: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """One pass of :func:`refine_normals`: each point's weighted covariance (n, 3, 3) of its
    like-facing neighbours (d, j (n, k) of a cKDTree query, the point itself included), and
    whether it is usable (at least five of them, of positive weight). NumPy; the compiled
    kernel (:func:`wscli.surface_kernels.covariances`) computes the same to rounding."""
    found = np.isfinite(d)
    jj = np.where(found, j, 0)
    w0 = _weights(d, NORMAL_REACH_VOXELS * h)
    # np.take, not fancy indexing: several times faster on rows of three numbers.
    near = np.take(pts, jj, axis=0)  # (n, k, 3)
    like = found & (np.einsum("nd,nkd->nk", normals, np.take(normals, jj, axis=0))
                    > LIKE_FACING)
    w = np.where(like, w0, 0.0)
    total = w.sum(axis=1, keepdims=True)
    usable = (like.sum(axis=1) >= 5) & (total[:, 0] > 0)
    centre = (w[:, :, None] * near).sum(axis=1) / np.where(total > 0, total, 1.0)
    off = near - centre[:, None, :]
    # (w off)^T off as a batched matrix product: 3 times faster than the einsum.
    return np.matmul(np.swapaxes(w[:, :, None] * off, 1, 2), off), usable


def refine_normals(pts: np.ndarray, normals: np.ndarray, h: float) -> np.ndarray:
    """Normals fitted to the points: the least-variance direction of each point's like-facing
    neighbours (a weighted PCA), oriented as before, in :data:`NORMAL_PASSES` passes. Each
    pass drops the neighbours that face differently from the last estimate, so a crease is
    not blurred by the smoothed voxel normals (which round it off over two voxels)."""
    if len(pts) < NORMAL_NEIGHBOURS:
        return normals
    d, j = cKDTree(pts).query(pts, k=NORMAL_NEIGHBOURS,
                              distance_upper_bound=NORMAL_REACH_VOXELS * h, workers=-1)
    covariances = _kernel("covariances")
    for _ in range(NORMAL_PASSES):
        cov, usable = covariances(pts, normals, d, j, h)
        # A point with no like-facing neighbour keeps its normal (and has no covariance:
        # 0/0, on which eigh would fail).
        cov[~usable] = np.eye(3)
        fitted = least_eigenvector(cov)
        fitted *= np.sign(np.einsum("nd,nd->n", fitted, normals))[:, None]
        normals = np.where(usable[:, None], fitted, normals)
    return normals


def field(grid: Grid, b: Band, pts: np.ndarray, normals: np.ndarray,
          width: float = BAND_VOXELS) -> tuple[np.ndarray, dict]:
    """(nx, ny, nz) float32 implicit function [m], negative inside: the weighted mean signed
    distance to the points' tangent planes at the voxel centres where the surface can pass
    (from :data:`INSIDE_VOXELS` inside the voxel boundary to the first centres outside it);
    elsewhere (and at centres with no point within reach) the voxel solid's signed distance.
    ``b`` is the band of the solid."""
    sd = b.sd
    f = np.clip(sd, -width, width) * np.float32(grid.h)
    near = (b.distance >= -INSIDE_VOXELS - 0.5) & (b.distance <= 0.5)
    idx = b.index[near]
    if len(pts) == 0:
        return f, {"band_centres": int(len(idx)), "centres_without_points": int(len(idx))}
    z = grid.centres(idx)
    tree = cKDTree(pts)
    d, j = tree.query(z, k=NEIGHBOURS, distance_upper_bound=REACH_VOXELS * grid.h, workers=-1)
    outside = b.distance[near] > 0
    value, has = _kernel("field_values")(z, d, j, pts, normals, outside, grid.h)
    value = value[has]
    lim = width * grid.h
    f[tuple(idx[has].T)] = np.clip(value, -lim, lim)
    # What the voxels know for certain stays true: a voxel outside the solid holds no sample,
    # so its centre is outside (the tangent planes of a thin rim's faces would otherwise carry
    # the surface past its tip), and a centre deeper than the boundary layer is inside.
    tiny = np.float32(1e-3 * grid.h)
    clamped = int(((sd > 0) & (f <= 0)).sum() + ((sd < -INSIDE_VOXELS) & (f >= 0)).sum())
    f = np.where(sd > 0, np.maximum(f, tiny), f)
    f = np.where(sd < -INSIDE_VOXELS, np.minimum(f, -tiny), f)
    return f, {"band_centres": int(len(idx)), "centres_without_points": int((~has).sum()),
               "centres_clamped": clamped}


def _field_values(z: np.ndarray, d: np.ndarray, j: np.ndarray, pts: np.ndarray,
                  normals: np.ndarray, outside: np.ndarray, h: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The implicit function at the centres z (n, 3) from their NEIGHBOURS nearest points
    (distances d and indices j (n, k) of a cKDTree query, inf and len(pts) where none is
    within reach): (value (n,), has (n,)), the value meaningful where ``has`` (a point
    within reach, and weight on the like-facing ones); centres ``outside`` the voxel solid
    take their distance to the nearest tangent disc. NumPy; the compiled kernel
    (:func:`wscli.surface_kernels.field_values`) computes the same to rounding."""
    found = np.isfinite(d)
    jj = np.where(found, j, 0)
    # np.take, not fancy indexing: several times faster on rows of three numbers.
    near_pts, near_normals = np.take(pts, jj, axis=0), np.take(normals, jj, axis=0)
    # Only points facing like the nearest one: at a crease the two faces' planes are not
    # averaged (that would bulge it outward), the nearer face decides, as on the true solid.
    like = found & (np.einsum("nd,nkd->nk", near_normals[:, 0], near_normals) > LIKE_FACING)
    weight = _weights(d, WEIGHT_VOXELS * h)
    w = np.where(like, weight, 0.0)
    off = z[:, None, :] - near_pts  # (n, k, 3): from each point to the centre
    dist = np.einsum("nkd,nkd->nk", near_normals, off)
    total = w.sum(axis=1)
    has = found[:, 0] & (total > 1e-12)
    value = np.divide((w * dist).sum(axis=1), total, out=np.zeros(len(z)), where=has)
    # Near a crease the other face's points (unlike-facing) give a second plane. Inside the
    # intersection of two half-spaces (a convex crease: the other face lies below the
    # nearest point's plane) the signed distance is the larger of the two, in their union
    # (concave) the smaller: the nearest face alone misjudges a centre next to the rim.
    w2 = np.where(found & ~like, weight, 0.0)
    total2 = w2.sum(axis=1)
    other = total2 > 1e-12
    d2 = np.divide((w2 * dist).sum(axis=1), total2, out=np.zeros_like(total2), where=other)
    below = np.einsum("nd,nkd->nk", near_normals[:, 0], near_pts - near_pts[:, 0][:, None, :])
    convex = (w2 * below).sum(axis=1) < 0
    value = np.where(other, np.where(convex, np.maximum(value, d2), np.minimum(value, d2)),
                     value)
    # Outside the voxel solid a centre is outside the workspace (its voxel holds no sample),
    # and its distance to the surface is its distance to the nearest tangent disc: on a face
    # that is the tangent-plane distance, past a rim it is the distance to the rim, where a
    # face's plane extended would put the surface on top of the centre.
    along = lengths(off - dist[:, :, None] * near_normals)
    beyond = np.maximum(along - DISC_VOXELS * h, 0.0)
    disc = np.where(found, np.hypot(dist, beyond), np.inf).min(axis=1)
    return np.where(outside, disc, value), has


@dataclass
class Surface:
    """A sub-voxel boundary surface: mesh (trimesh, closed, outward normals) and what went
    into it (info: layer voxels and points, outliers dropped, band centres without points)."""

    mesh: object
    info: dict

    @property
    def volume_m3(self) -> float:
        return float(self.mesh.volume)


def reconstruct(grid: Grid, solid: np.ndarray, record: Outermost, b: Band,
                what: str = "surface", final: Band | None = None) -> Surface:
    """The sub-voxel surface of ``solid`` from the outermost samples ``record`` of band ``b``
    (the band of the same solid, or of an earlier one that the solid stays within); ``final``
    is the band of ``solid`` if already known."""
    from wscli.mesh import from_field

    if b.slot.shape != solid.shape:
        raise ValueError(f"band of shape {b.slot.shape} for a solid of shape {solid.shape}")
    final = band(solid) if final is None else final
    # The record's voxels, re-slotted into the final solid's band (normals from the final).
    slots, pts = record.points()
    s = final.slot[tuple(b.index[slots].T)]
    ok = s >= 0
    rec = Outermost.empty(final.size)
    rec.height[s[ok]] = np.einsum("ij,ij->i", final.normal[s[ok]], pts[ok])
    rec.point[s[ok]] = pts[ok]
    env, normals, info = envelope(grid, rec, final)
    f, more = field(grid, final, env, normals)
    f, specks = despeckle(f, grid.h)
    return Surface(from_field(f, grid, what), {**info, **more, "specks_removed": specks})


#: Connected parts of the inside (or enclosed parts of the outside) with fewer voxel centres
#: than this are specks, not workspace: where a rim thins below a voxel, its tip breaks into
#: isolated centres that marching cubes would close into loose bits (and a few tiny voids).
SPECK_CENTRES = 8


def despeckle(f: np.ndarray, h: float) -> tuple[np.ndarray, int]:
    """The implicit function with its specks' sign flipped (face-connected parts of f < 0,
    and enclosed parts of f >= 0, of fewer than :data:`SPECK_CENTRES` centres), and how many
    it flipped."""
    tiny = np.float32(1e-3 * h)
    flipped = 0
    for inside in (True, False):
        part = f < 0 if inside else f >= 0
        labels, n = ndimage.label(part)
        if n == 0:
            continue
        sizes = np.bincount(labels.ravel())
        small = sizes < SPECK_CENTRES
        small[0] = False
        if not inside:  # the outside that touches the border is the outside, whatever size
            for face in (labels[0], labels[-1], labels[:, 0], labels[:, -1], labels[:, :, 0],
                         labels[:, :, -1]):
                small[np.unique(face)] = False
        if inside:  # never the whole solid
            small[np.argmax(np.where(np.arange(len(sizes)) > 0, sizes, 0))] = False
        flip = small[labels]
        flipped += int(small.sum())
        f = np.where(flip, tiny if inside else -tiny, f)
    return f, flipped


def coarser(grid: Grid, solid: np.ndarray, record: Outermost, k: int, what: str = "surface"
            ) -> Surface:
    """The same reconstruction on the nested grid of voxel k h: the solid coarsened by any
    child (as hits coarsen; a majority solid would lose boundary voxels, and with them the
    outermost samples), the outermost of the record's points per coarse band voxel."""
    csolid, cgrid = coarsen_any(solid, k), grid.coarser(k)
    cb = band(csolid)
    return reconstruct(cgrid, csolid, outermost(cgrid, cb, record.points()[1]), cb,
                       f"{what} (voxel {cgrid.h:g} m)", cb)


SURFACE_NOTE = (
    "The volume is that of the sub-voxel boundary surface (the mesh file's own volume). Its "
    "error is measured on a self-similar sequence: the surface at voxel 2h from half the "
    "sampling density (the same samples per voxel), V2, and at voxel 4h from a quarter of "
    "it, V3, against this one, V1. Voxel size and sample spacing halve from each to the "
    "next. Where the sequence is monotone, with observed ratio r = (V1 - V2) / (V2 - V3) "
    "in (0, 1), the error left in V1 is the geometric tail |V1 - V2| R / (1 - R) with R = "
    "max(r, 0.5), i.e. at least |V1 - V2| (first order; second order would give r = "
    "0.25). Where it is not monotone yet, two surfaces may agree by chance, and the error "
    "is the larger of |V1 - V2| and |V2 - V3| / 2. On a ball, a box, a torus and a lens "
    "with a sharp rim (tests) the actual error stayed below the stated one.")


PAPER_NOTE = (
    "The volume is that of the sub-voxel boundary surface (the mesh file's own volume), "
    "traced on points of the paper's triangulated surfaces. The triangles are the "
    "procedure's surfaces exactly, so only the voxel size limits it: the same points on "
    "the grids of voxel 2h and 4h give V2 and V3, and the error follows from V1, V2, V3 as "
    "for the dense volume (a geometric tail where the sequence is monotone, at least "
    "|V1 - V2|; else the larger of |V1 - V2| and |V2 - V3| / 2).")


#: The smallest ratio of successive changes assumed: first order (see SURFACE_NOTE).
MIN_RATIO = 0.5


def volume(levels_m3: list[float], h: float, note: str = SURFACE_NOTE,
           density: tuple[float, ...] = (1.0, 0.5, 0.25)) -> Volume:
    """The volume of a sub-voxel surface and its error from the sequence ``levels_m3`` =
    [V1 (voxel h), V2 (2h), V3 (4h)] at sampling ``density`` (see SURFACE_NOTE)."""
    v1, v2, v3 = levels_m3
    change, before = v1 - v2, v2 - v3
    ratio = change / before if before else None
    if ratio is not None and 0.0 < ratio < 1.0:
        # Monotone: a geometric tail |V1 - V2| R / (1 - R), R no smaller than first order's.
        r = max(ratio, MIN_RATIO)
        err = abs(change) * r / (1.0 - r)
    else:
        # Not monotone (yet): two surfaces may agree by chance, so |V1 - V2| alone says
        # nothing; with first-order convergence the error of V1 is also about |V2 - V3| / 2.
        err = max(abs(change), 0.5 * abs(before))
    return Volume(v1, float(err), (h, 2.0 * h, 4.0 * h), (v1, v2, v3), density, ratio, note)

