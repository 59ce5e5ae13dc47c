"""The sub-voxel boundary surface (wscli.surface) on shapes of known volume: the stated error
covers the true one, vertices lie on the true boundary, meshes are closed, and a solid that
is mirror symmetric stays so on a grid aligned with its mirror plane."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from wscli import surface as S
from wscli.analysis.symmetry import mesh_iou
from wscli.grid import Grid, fill
from wscli.sweep.marking import mark_points

#: Samples per voxel face area on the boundary at full density (a lattice of the boundary
#: strata gives a few per voxel; random points need more to leave no hole in the shell).
DENSITY = 24


def _unit(rng, n):
    u = rng.normal(size=(n, 3))
    return u / np.linalg.norm(u, axis=1, keepdims=True)


# Each shape: (surface sampler (rng, n) -> (n, 3), signed distance (N, 3) -> (N,), volume,
# area). The lens is two spherical caps meeting at a sharp rim, like the workspace's.
def _ball(R=0.5):
    return (lambda rng, n: R * _unit(rng, n), lambda x: np.linalg.norm(x, axis=1) - R,
            4 / 3 * np.pi * R**3, 4 * np.pi * R**2)


def _box(a=(0.8, 0.6, 0.5)):
    a = np.array(a)
    areas = np.array([a[1] * a[2], a[0] * a[2], a[0] * a[1]])

    def sample(rng, n):
        face = rng.choice(6, n, p=np.repeat(areas, 2) / areas.sum() / 2)
        x = rng.uniform(-a / 2, a / 2, (n, 3))
        axis = face // 2
        x[np.arange(n), axis] = np.where(face % 2, 1, -1) * a[axis] / 2
        return x

    def sd(x):
        q = np.abs(x) - a / 2
        return np.linalg.norm(np.maximum(q, 0), axis=1) + np.minimum(q.max(axis=1), 0)

    return sample, sd, float(np.prod(a)), float(2 * areas.sum())


def _torus(R=0.5, r=0.2):
    def sample(rng, n):
        u, v = rng.uniform(0, 2 * np.pi, (2, 4 * n))
        keep = rng.uniform(size=4 * n) < (R + r * np.cos(v)) / (R + r)  # area-uniform
        u, v = u[keep][:n], v[keep][:n]
        return np.column_stack([(R + r * np.cos(v)) * np.cos(u),
                                (R + r * np.cos(v)) * np.sin(u), r * np.sin(v)])

    def sd(x):
        return np.hypot(np.hypot(x[:, 0], x[:, 1]) - R, x[:, 2]) - r

    return sample, sd, 2 * np.pi**2 * R * r**2, 4 * np.pi**2 * R * r


def _lens(R=0.6, d=0.4):
    cap = R - d

    def sample(rng, n):
        u = _unit(rng, 4 * n)
        u = u[R * np.abs(u[:, 2]) > d][:n]
        side = np.where(rng.uniform(size=len(u)) < 0.5, 1.0, -1.0)
        x = R * u
        x[:, 2] = side * (R * np.abs(u[:, 2]) - d)
        return x

    def sd(x):
        return np.maximum(np.linalg.norm(x - [0, 0, -d], axis=1),
                          np.linalg.norm(x - [0, 0, d], axis=1)) - R

    return sample, sd, 2 * np.pi * cap**2 * (3 * R - cap) / 3, 2 * 2 * np.pi * R * cap


SHAPES = {"ball": _ball(), "box": _box(), "torus": _torus(), "lens": _lens()}


def _surfaces(shape, h, seed=0):
    """The surface at voxel h from samples at full density, and the self-similar sequence:
    voxel 2h from a quarter of them (half the spacing on a surface), 4h from a sixteenth,
    with interior points as the dense method's pairs give. Returns (surface, Volume)."""
    sample, sd, _, area = shape
    rng = np.random.default_rng(seed)
    n = int(DENSITY * area / h**2)
    boundary = sample(rng, n)
    box = rng.uniform(-0.8, 0.8, (n, 3))
    interior = box[sd(box) < 0]
    grid = Grid.around(boundary.min(axis=0), boundary.max(axis=0), h, 3 * h)
    levels, fine = [], None
    for k in (1, 2, 4):
        pts = np.vstack([boundary[: n // k**2], interior[: len(interior) // k**2]])
        g = grid.coarser(k)
        hit = np.zeros(g.shape, dtype=bool)
        assert mark_points(g, hit, pts) == 0
        solid = fill(hit)
        b = S.band(solid)
        surf = S.reconstruct(g, solid, S.outermost(g, b, pts), b, "test", b)
        levels.append(surf.volume_m3)
        fine = fine or surf
    return fine, S.volume(levels, h)


@pytest.mark.parametrize("name", list(SHAPES))
@pytest.mark.parametrize("h", [0.02, 0.04])
def test_the_stated_error_covers_the_true_error(name, h):
    shape = SHAPES[name]
    surf, vol = _surfaces(shape, h)
    true = shape[2]
    assert surf.mesh.is_watertight and surf.mesh.is_winding_consistent
    assert vol.value_m3 == pytest.approx(surf.volume_m3, rel=1e-12)  # the mesh is the volume
    assert abs(vol.value_m3 - true) <= vol.error_m3, (vol.value_m3, true, vol.error_m3)
    # Sub-voxel: far below the voxel solid's own error (about 0.75 area h / volume).
    assert abs(vol.value_m3 - true) < 0.1 * 0.75 * shape[3] * h


@pytest.mark.parametrize("name", list(SHAPES))
def test_vertices_lie_on_the_true_boundary(name):
    shape = SHAPES[name]
    h = 0.02
    surf, _ = _surfaces(shape, h)
    dist = np.abs(shape[1](surf.mesh.vertices))
    assert np.median(dist) < 0.05 * h  # a millimetre at a 2 cm voxel
    assert np.percentile(dist, 99) < 0.5 * h


def test_outermost_keeps_the_outermost_point_of_each_band_voxel():
    rng = np.random.default_rng(3)
    grid = Grid(np.zeros(3), 0.1, (8, 8, 8))
    solid = np.zeros(grid.shape, dtype=bool)
    solid[2:6, 2:6, 2:6] = True
    b = S.band(solid)
    pts = rng.uniform(0.0, 0.8, (20_000, 3))
    rec = S.outermost(grid, b, pts)
    # Brute force: per band voxel, the point of largest n . x.
    idx = grid.index(pts)
    slot = b.slot[tuple(idx.T)]
    for s in rng.choice(np.flatnonzero(np.isfinite(rec.height)), 50, replace=False):
        mine = slot == s
        heights = pts[mine] @ b.normal[s]
        assert rec.height[s] == pytest.approx(heights.max())
        assert np.allclose(rec.point[s], pts[mine][np.argmax(heights)])


def test_band_normals_point_outward():
    grid = Grid(np.full(3, -1.0), 0.05, (40, 40, 40))
    c = grid.centres(np.argwhere(np.ones(grid.shape, dtype=bool))).reshape(40, 40, 40, 3)
    solid = np.linalg.norm(c, axis=-1) < 0.6
    b = S.band(solid)
    radial = grid.centres(b.index)
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    assert np.all(np.einsum("ij,ij->i", b.normal, radial) > 0.9)


def test_a_mirror_symmetric_solid_stays_symmetric_on_a_mirror_aligned_grid():
    rng = np.random.default_rng(5)
    pts = _box((0.7, 0.5, 0.4))[0](rng, 100_000) + [0.0, 0.1, 0.2]
    pts = pts[pts[:, 0] >= 0]
    pts = np.vstack([pts, pts * [-1, 1, 1]])  # a sample set closed under x -> -x
    grid = Grid.around(pts.min(axis=0) + [0.05, 0, 0], pts.max(axis=0), 0.03, 0.3,
                       mirror_x=True)
    c = grid.mirror_index()
    assert c is not None
    hit = np.zeros(grid.shape, dtype=bool)
    mark_points(grid, hit, pts)
    solid = fill(hit)
    assert np.array_equal(solid[: c + 1], solid[c::-1])
    assert not solid[c + 1:].any()  # the padding columns past the mirror stay empty
    b = S.band(solid)
    surf = S.reconstruct(grid, solid, S.outermost(grid, b, pts), b, "test", b)
    # The surface follows (ties between equidistant points may break either way, so not to
    # the last vertex): its mirror IoU, by manifold3d, is 1 within 1e-3.
    assert mesh_iou(surf.mesh)["mirror_x"] > 0.999
    mirrored = surf.mesh.vertices * [-1, 1, 1]
    assert np.median(cKDTree(surf.mesh.vertices).query(mirrored)[0]) < 1e-6


def test_least_eigenvector_in_closed_form_is_eighs():
    rng = np.random.default_rng(3)
    # Covariances of flat, line-like and round point clouds, turned at random, and exactly
    # double or triple least eigenvalues (which go to eigh).
    spread = rng.choice([1.0, 0.3, 1e-2, 1e-5], size=(20_000, 3))
    pts = rng.standard_normal((20_000, 10, 3)) * spread[:, None, :]
    turn = np.linalg.qr(rng.standard_normal((20_000, 3, 3)))[0]
    off = pts @ turn
    off -= off.mean(axis=1, keepdims=True)
    cov = np.matmul(np.swapaxes(off, 1, 2), off)
    cov[:3] = [np.eye(3), np.diag([2.0, 1.0, 1.0]), np.zeros((3, 3))]
    w, v = np.linalg.eigh(cov)
    got = S.least_eigenvector(cov)
    assert np.allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-12)
    # An eigenvector of the least eigenvalue: cov v = lambda v. Where the two least are
    # close (a cloud along a line: 4e-10 and 1e-9 beside 7e-4) the cross products lose
    # digits, to 2e-10 of cov's size at worst here: for a normal, nothing.
    scale = np.abs(w).max(axis=1)
    residual = np.linalg.norm(np.einsum("nij,nj->ni", cov, got) - w[:, :1] * got, axis=1)
    assert np.all(residual <= 1e-9 * scale + 1e-300)
    # Where the least eigenvalue is well apart, eigh's line to rounding.
    apart = (w[:, 1] - w[:, 0]) > 1e-3 * scale
    assert np.all(residual[apart] <= 1e-12 * scale[apart])
    assert np.abs(np.abs(np.einsum("nd,nd->n", got, v[:, :, 0]))[apart] - 1).max() < 1e-9


@pytest.mark.parametrize("name", ["lens", "torus"])
def test_the_compiled_field_is_numpys_to_rounding(name):
    """The implicit function's compiled kernel against the NumPy chain, on every band centre of
    a shape with a sharp rim (the crease rule) and one without, outside centres included."""
    from wscli import surface_kernels

    sample, _, _, area = SHAPES[name]
    h = 0.02
    rng = np.random.default_rng(5)
    pts = sample(rng, int(DENSITY * area / h**2))
    grid = Grid.around(pts.min(axis=0), pts.max(axis=0), h, 3 * h)
    hit = np.zeros(grid.shape, dtype=bool)
    mark_points(grid, hit, pts)
    solid = fill(hit)
    b = S.band(solid)
    env, normals, _ = S.envelope(grid, S.outermost(grid, b, pts), b)
    near = (b.distance >= -S.INSIDE_VOXELS - 0.5) & (b.distance <= 0.5)
    z = grid.centres(b.index[near])
    d, j = cKDTree(env).query(z, k=S.NEIGHBOURS, distance_upper_bound=S.REACH_VOXELS * h)
    outside = b.distance[near] > 0
    want, want_has = S._field_values(z, d, j, env, normals, outside, h)
    got, got_has = surface_kernels.field_values(z, d, j, env, normals, outside, h)
    assert np.array_equal(got_has, want_has)
    assert np.abs(got - want)[want_has].max() <= 1e-12 * h
    # Every rule ran: centres outside the solid, centres with no point within reach, and at
    # the lens's rim centres with unlike-facing neighbours (the torus has none).
    assert (outside & want_has).sum() > 100 and not want_has.all()
    nn = normals[np.where(np.isfinite(d), j, 0)]
    unlike = np.isfinite(d) & (np.einsum("nd,nkd->nk", nn[:, 0], nn) <= S.LIKE_FACING)
    assert ((unlike.any(axis=1) & want_has).sum() > 100) == (name == "lens")


def test_the_compiled_envelope_passes_are_numpys_to_rounding():
    """The envelope's outlier test and the normal fit's covariances, compiled against NumPy,
    on the lens's boundary layer (its rim has unlike-facing neighbours)."""
    from wscli import surface_kernels

    sample, _, _, area = SHAPES["lens"]
    h = 0.02
    pts = sample(np.random.default_rng(6), int(DENSITY * area / h**2))
    grid = Grid.around(pts.min(axis=0), pts.max(axis=0), h, 3 * h)
    hit = np.zeros(grid.shape, dtype=bool)
    mark_points(grid, hit, pts)
    b = S.band(fill(hit))
    slots, env = S.outermost(grid, b, pts).points()
    env, normals = env[b.layer[slots]], b.normal[slots[b.layer[slots]]]
    tree = cKDTree(env)
    d, j = tree.query(env, k=S.NEIGHBOURS + 1, distance_upper_bound=S.REACH_VOXELS * h)
    d, j = d[:, 1:], j[:, 1:]
    want = S._below(env, normals, d, j, h)
    assert np.abs(surface_kernels.below(env, normals, d, j, h) - want).max() <= 1e-12 * h
    assert (want < -S.OUTLIER_VOXELS * h).any() and (want > 0).any()  # both sides occur
    d, j = tree.query(env, k=S.NORMAL_NEIGHBOURS, distance_upper_bound=S.NORMAL_REACH_VOXELS * h)
    cov, usable = S._covariances(env, normals, d, j, h)
    got, got_usable = surface_kernels.covariances(env, normals, d, j, h)
    assert np.array_equal(got_usable, usable) and not usable.all()
    assert np.abs(got - cov)[usable].max() <= 1e-12 * np.abs(cov[usable]).max()
