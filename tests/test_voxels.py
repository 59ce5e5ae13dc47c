"""The voxel-to-mesh pipeline on shapes of known volume, and the marking kernels against NumPy."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from wscli import mesh as M
from wscli import surface as S
from wscli.grid import Grid, coarsen_any, depth, fill
from wscli.sweep.marking import (
    PointSet,
    PoseSet,
    mark_pairs,
    mark_pairs_reference,
    mark_points,
    mark_triangles,
    nest,
)
from wscli.sweep.samples import box_surface, fold_points, levels


def _sphere(rng, n, radius):
    v = rng.normal(size=(n, 3))
    return radius * v / np.linalg.norm(v, axis=1, keepdims=True)


def _box(rng, n, half):
    half = np.asarray(half)
    p = rng.uniform(-1, 1, (n, 3)) * half
    k = rng.integers(0, 3, n)
    p[np.arange(n), k] = rng.choice([-1.0, 1.0], n) * half[k]
    return p


def _torus(rng, n, big, small):
    u, v = rng.uniform(0, 2 * np.pi, (2, n))
    ring = big + small * np.cos(v)
    return np.column_stack([ring * np.cos(u), ring * np.sin(u), small * np.sin(v)])


# Surface points dense enough that every voxel the surface crosses is hit (spacing << h / 2),
# and the exact volume of each shape. The box is turned off the grid axes.
SHAPES = {
    "ball": (lambda rng: _sphere(rng, 2_000_000, 0.5), 4.0 / 3.0 * np.pi * 0.5**3),
    "box": (lambda rng: Rotation.from_euler("xyz", [0.3, 0.5, 0.7]).apply(
        _box(rng, 2_000_000, [0.4, 0.3, 0.2])), 8 * 0.4 * 0.3 * 0.2),
    "torus": (lambda rng: _torus(rng, 3_000_000, 0.5, 0.2), 2 * np.pi**2 * 0.5 * 0.2**2),
}


@pytest.fixture(scope="module", params=[(s, h) for s in SHAPES for h in (0.02, 0.01)],
                ids=lambda p: f"{p[0]}-{p[1]}")
def shape(request):
    name, h = request.param
    make, exact = SHAPES[name]
    pts = make(np.random.default_rng(7))
    grid = Grid.around(pts.min(axis=0), pts.max(axis=0), h, 3 * h)
    hit = np.zeros(grid.shape, dtype=bool)
    assert mark_points(grid, hit, pts) == 0
    solid = fill(hit)
    # The sub-voxel surface from these exact surface points, on grids h, 2h and 4h (as for
    # the paper's triangles: only the voxel limits it).
    levels = []
    for k in (1, 2, 4):
        g = grid.coarser(k)
        s = fill(coarsen_any(hit, k)) if k > 1 else solid
        b = S.band(s)
        levels.append(S.reconstruct(g, s, S.outermost(g, b, pts), b, name, b).volume_m3)
    return name, exact, grid, pts, solid, S.volume(levels, h)


def test_volume_within_the_stated_error(shape):
    name, exact, _, _, _, vol = shape
    assert abs(vol.value_m3 - exact) <= vol.error_m3, (name, vol.value_m3, exact, vol.error_m3)
    # ... and far better than the voxels (0.75 area h / volume: 4.5 % for the ball at 2 cm;
    # the box's corners cost it most, 0.1 % at 2 cm).
    assert abs(vol.value_m3 - exact) < 2e-3 * exact


def test_raw_voxel_volume_is_biased_high_by_the_boundary_layer(shape):
    _, exact, grid, _, solid, vol = shape
    raw = solid.sum() * grid.h**3
    assert raw > exact > 0.0
    assert vol.value_m3 < raw  # the sub-voxel surface lies inside the voxel solid


def test_mesh_is_closed_outward_and_agrees_with_the_voxels(shape):
    name, exact, grid, pts, solid, _ = shape
    mesh = M.from_solid(solid, grid, name)  # (raises unless closed, consistent and positive)
    voxel = solid.sum() * grid.h**3
    assert abs(mesh.volume - voxel) <= 0.25 * mesh.area * grid.h
    # Outward normals: each face normal points away from the nearest point of the centre set
    # (the centre for the ball and box, the core circle for the torus).
    c = mesh.triangles_center
    if name == "torus":
        ring = c.copy()
        ring[:, 2] = 0
        ring = 0.5 * ring / np.linalg.norm(ring, axis=1, keepdims=True)
        away = c - ring
    else:
        away = c
    # (Staircase faces near an edge of the box can lean past 90 degrees from the true normal.)
    assert np.mean(np.einsum("ij,ij->i", mesh.face_normals, away) > 0) > 0.95
    # The mesh sits on the shape: every vertex within a voxel of a surface point.
    from scipy.spatial import cKDTree
    d, _ = cKDTree(pts[::10]).query(mesh.vertices)
    assert d.max() < 1.5 * grid.h


def test_contains_reads_the_voxel_of_each_point_and_false_outside_the_grid():
    """Against the definition, point by point: the voxel floor((p - origin) / h), False when
    any index leaves the grid (on either side of every axis)."""
    rng = np.random.default_rng(3)
    grid = Grid(np.array([-0.3, 0.1, -0.2]), 0.05, (7, 5, 9))
    mask = rng.random(grid.shape) < 0.5
    lo, hi = grid.origin, grid.origin + np.array(grid.shape) * grid.h
    pts = rng.uniform(lo - 0.12, hi + 0.12, (4000, 3))
    want = []
    for p in pts:
        i = [int(np.floor((p[k] - lo[k]) / grid.h)) for k in range(3)]
        want.append(all(0 <= i[k] < grid.shape[k] for k in range(3)) and bool(mask[tuple(i)]))
    assert np.array_equal(grid.contains(mask, pts), want)
    assert 0.05 < np.mean(want) < 0.5  # both answers, and points outside, are exercised


def test_fill_keeps_a_cavity_only_when_the_shell_is_closed():
    h = 0.05
    rng = np.random.default_rng(1)
    pts = _sphere(rng, 200_000, 0.5)
    grid = Grid.around(-np.ones(3) * 0.5, np.ones(3) * 0.5, h, 2 * h)
    hit = np.zeros(grid.shape, dtype=bool)
    mark_points(grid, hit, pts)
    closed = fill(hit).sum()
    hit_open = hit & ~(grid.centres(np.indices(grid.shape).reshape(3, -1).T)[:, 2] > 0.35
                       ).reshape(grid.shape)
    assert fill(hit_open).sum() < 0.5 * closed  # a hole in the shell lets the outside in


def test_mark_points_counts_and_marks_as_numpy():
    """Enough points to be split over threads in many pieces: the voxels marked and the count
    of points outside the grid equal a NumPy computation of both."""
    rng = np.random.default_rng(8)
    pts = rng.uniform(-1.3, 1.3, (2_000_000, 3))
    grid = Grid.around(-np.ones(3), np.ones(3), 0.05, 0.0)
    idx = np.floor((pts - grid.origin) / grid.h).astype(np.int64)
    inside = np.all((idx >= 0) & (idx < np.array(grid.shape)), axis=1)
    ref = np.zeros(grid.shape, dtype=bool)
    ref[tuple(idx[inside].T)] = True
    hit = np.zeros(grid.shape, dtype=bool)
    assert mark_points(grid, hit, pts) == int((~inside).sum()) > 100_000
    assert np.array_equal(hit, ref)


def _random_pairs(rng, a, b):
    o1 = rng.normal(0, 0.05, (a, 3))
    R1 = Rotation.random(a, random_state=3).as_matrix()
    p = rng.uniform(-0.5, 0.5, (b, 3))
    return o1, R1, p


def test_mark_pairs_equals_numpy_without_skipping():
    rng = np.random.default_rng(2)
    o1, R1, p = _random_pairs(rng, 300, 2000)
    grid = Grid.around(-np.ones(3), np.ones(3), 0.03, 0.0)
    ref = np.zeros(grid.shape, dtype=bool)
    out_ref = mark_pairs_reference(grid, ref, o1, R1, p)
    zeros6 = np.zeros((300, 3, 6))
    poses = PoseSet.build(rng.uniform(size=(300, 3)), 0.1, o1, R1, zeros6,
                            np.zeros((300, 3), np.int8))
    points = PointSet.build(rng.uniform(size=(2000, 3)), 0.1, p, np.full((2000, 2, 6), np.nan))
    hit = np.zeros(grid.shape, dtype=bool)
    marked, out, _ = mark_pairs(grid, hit, poses, points, twists=False)
    assert marked == 300 * 2000 and out == out_ref
    assert np.array_equal(hit, ref)


def test_mark_pairs_keeps_the_outermost_image_of_each_band_voxel():
    """The kernel's per-thread records, merged, equal the NumPy outermost of all images."""
    rng = np.random.default_rng(6)
    o1, R1, p = _random_pairs(rng, 200, 1500)
    grid = Grid.around(-np.ones(3), np.ones(3), 0.05, 0.0)
    x = (o1[:, None, :] + np.einsum("aij,bj->abi", R1, p)).reshape(-1, 3)
    hit = np.zeros(grid.shape, dtype=bool)
    mark_points(grid, hit, x)
    b = S.band(fill(hit))
    zeros6 = np.zeros((200, 3, 6))
    poses = PoseSet.build(rng.uniform(size=(200, 3)), 0.1, o1, R1, zeros6,
                          np.zeros((200, 3), np.int8))
    points = PointSet.build(rng.uniform(size=(1500, 3)), 0.1, p, np.full((1500, 2, 6), np.nan))
    marked = np.zeros(grid.shape, dtype=bool)
    _, _, rec = mark_pairs(grid, marked, poses, points, twists=False, band=b)
    # The hit mask too, inside the band (where the kernel derives it from the record) and out.
    assert np.array_equal(marked, hit) and (marked & (b.slot >= 0)).any()
    ref = S.outermost(grid, b, x)
    has = np.isfinite(ref.height)
    assert np.array_equal(np.isfinite(rec.height), has) and has.sum() > 1000
    assert np.allclose(rec.height[has], ref.height[has], atol=1e-12)
    assert np.allclose(rec.point[has], ref.point[has], atol=1e-12)


def test_mark_pairs_record_does_not_depend_on_how_the_pairs_are_split(monkeypatch):
    """Lattice images with a face normal along x: many distinct images in a voxel are equally
    far out. The record is the same on one thread, on two in one piece each, and on two
    taking pieces as they come (in whatever order the threads meet them)."""
    from wscli.kinematics import batch

    lattice = lambda n, d: np.stack(np.meshgrid(*[np.arange(n) * d] * 3, indexing="ij"),  # noqa: E731
                                    -1).reshape(-1, 3)
    o1 = lattice(7, 0.07) - 0.2
    R1 = np.broadcast_to(np.eye(3), (len(o1), 3, 3)).copy()
    p = lattice(10, 0.05) - 0.25
    grid = Grid.around(-0.6 * np.ones(3), 0.6 * np.ones(3), 0.1, 0.0)
    slot = np.arange(grid.voxels, dtype=np.int32).reshape(grid.shape)
    normal = np.tile([1.0, 0.0, 0.0], (grid.voxels, 1))
    band = S.Band(slot, np.argwhere(slot >= 0), normal, np.zeros(grid.voxels),
                  np.zeros(grid.shape, np.float32), np.zeros(grid.voxels, bool))
    rng = np.random.default_rng(4)
    poses = PoseSet.build(rng.uniform(size=(len(o1), 3)), 0.1, o1, R1,
                          np.zeros((len(o1), 3, 6)), np.zeros((len(o1), 3), np.int8))
    points = PointSet.build(rng.uniform(size=(len(p), 3)), 0.1, p,
                            np.full((len(p), 2, 6), np.nan))
    # Ties exist: voxels where several distinct images share the largest x.
    x = (o1[:, None, :] + p[None, :, :]).reshape(-1, 3)
    x = np.unique(x, axis=0)
    v = np.ravel_multi_index(tuple(np.floor((x - grid.origin) / grid.h).astype(int).T),
                             grid.shape)
    top = np.full(grid.voxels, -np.inf)
    np.maximum.at(top, v, x[:, 0])
    assert np.bincount(v[x[:, 0] == top[v]], minlength=grid.voxels).max() > 5

    run = batch.in_parts

    def record(threads: int, split: int):
        with monkeypatch.context() as m:
            m.setattr(batch, "threads", lambda: threads)
            m.setattr(batch, "in_parts",
                      lambda part, N, least=1, pieces=1: run(part, N, least, split))
            hit = np.zeros(grid.shape, dtype=bool)
            marked, _, rec = mark_pairs(grid, hit, poses, points, twists=False, band=band)
        return marked, hit, rec

    ref = record(1, 1)
    assert ref[0] == len(o1) * len(p)
    for threads, pieces in ((2, 1), (2, 16), (2, 16), (2, 64)):
        got = record(threads, pieces)
        assert got[0] == ref[0] and np.array_equal(got[1], ref[1])
        assert np.array_equal(got[2].height, ref[2].height)
        assert np.array_equal(got[2].point, ref[2].point)


def test_depth_skipping_does_not_change_the_solid():
    """As in the dense sweep: a sparse pass fills a solid, then a full pass skips the group
    pairs whose images all fall inside it. The filled result equals marking every pair."""
    rng = np.random.default_rng(4)
    o1, R1, p = _random_pairs(rng, 400, 3000)
    p *= 0.4 / np.linalg.norm(p, axis=1, keepdims=True).clip(0.2)  # a thick shell of points
    grid = Grid.around(-np.ones(3), np.ones(3), 0.04, 0.0)

    def sets(a, b):
        zeros6 = np.zeros((len(a), 3, 6))
        return (PoseSet.build(o1[a] * 10, 0.2, o1[a], R1[a], zeros6,
                                np.zeros((len(a), 3), np.int8)),
                PointSet.build(p[b], 0.1, p[b], np.full((len(b), 2, 6), np.nan)))

    everything = sets(np.arange(400), np.arange(3000))
    full = np.zeros(grid.shape, dtype=bool)
    mark_pairs(grid, full, *everything, twists=False)
    seed = np.zeros(grid.shape, dtype=bool)
    mark_pairs(grid, seed, *sets(np.arange(0, 400, 4), np.arange(0, 3000, 4)), twists=False)
    assert fill(seed).sum() < fill(full).sum()  # the sparse pass alone falls short
    marked, _, _ = mark_pairs(grid, seed, *everything, depth(fill(seed), grid.h),
                             twists=False)
    assert 0 < marked < 0.9 * 400 * 3000  # something was skipped, something was not
    assert np.array_equal(fill(seed), fill(full))


def test_nest_groups_are_nested_and_cover_every_sample():
    rng = np.random.default_rng(5)
    keys = rng.uniform(0, 1, (5000, 3))
    tag = rng.integers(0, 3, 5000)
    g = nest(keys, 0.05, tag, ratio=3)
    assert np.array_equal(np.sort(g.order), np.arange(5000))
    coarse_of_sample, fine_of_sample = g.owner
    n_c = len(g.coarse) - 1
    for c in range(n_c):
        fines = np.arange(g.coarse[c], g.coarse[c + 1])
        members = np.concatenate([np.arange(g.fine[f], g.fine[f + 1]) for f in fines])
        assert np.all(coarse_of_sample[members] == c)
        assert len(np.unique(tag[g.order][members])) == 1  # tags never mix
    assert np.all(fine_of_sample >= n_c)


def test_mark_triangles_hits_every_voxel_a_plane_crosses():
    h = 0.05
    grid = Grid(np.zeros(3), h, (20, 20, 20))
    v = np.array([[0.0, 0.0, 0.52], [0.999, 0.0, 0.52], [0.999, 0.999, 0.52], [0.0, 0.999, 0.52]])
    tris = np.array([[0, 1, 2], [0, 2, 3]])
    hit = np.zeros(grid.shape, dtype=bool)
    out, none = mark_triangles(grid, hit, v, tris)
    assert out == 0 and none is None
    assert hit[:, :, 10].all() and hit.sum() == 400
    # With a band: one outermost point per band voxel the plane crosses, on the plane.
    solid = np.zeros(grid.shape, dtype=bool)
    solid[:, :, :11] = True
    b = S.band(solid)
    out, rec = mark_triangles(grid, np.zeros(grid.shape, dtype=bool), v, tris, band=b)
    slots, pts = rec.points()
    assert len(slots) == 400 and np.allclose(pts[:, 2], 0.52)


def test_box_surface_levels_nest():
    n, ef = 9, 2
    q, level = box_surface(0.0, 1.0, n, edge_factor=ef)
    assert len(np.unique(q, axis=0)) == len(q)
    assert np.any((q == 0) | (q == 1), axis=1).all()
    on_edge = np.count_nonzero((q == 0) | (q == 1), axis=1) >= 2
    for k in range(3):
        # Faces: the inside of an ((n - 1) / 2**k + 1)-point lattice on each of 6 faces.
        m = (n - 1) // 2**k + 1
        assert np.sum((level >= k) & ~on_edge) == 6 * (m - 2) ** 2
        # Edges: ef times denser at every level; corners shared.
        e = (n - 1) * ef // 2**k + 1
        assert np.sum((level >= k) & on_edge) == 12 * (e - 2) + 8


def test_levels_follow_their_definition():
    # 2 where every index is a multiple of 4, 1 where every one is even, else 0; negative
    # indices and one to three columns included.
    rng = np.random.default_rng(3)
    for d in (1, 2, 3):
        idx = rng.integers(-40, 41, size=(5000, d))
        want = [2 if all(x % 4 == 0 for x in row) else 1 if all(x % 2 == 0 for x in row)
                else 0 for row in idx.tolist()]
        assert levels(idx).tolist() == want
        assert {0, 1, 2} <= set(want)


def test_fold_points_lie_on_the_edge_of_the_feasible_set():
    def inside(q):
        return np.linalg.norm(q - 0.5, axis=1) < 0.3

    q, level = fold_points(inside, 0.0, 1.0, 17)
    assert len(q) > 100
    assert np.abs(np.linalg.norm(q - 0.5, axis=1) - 0.3).max() < 1e-8
    assert inside(q).all()  # the last feasible point of each bisection
