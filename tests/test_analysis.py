"""Batch inverse kinematics, singularity maps and symmetry measures."""

import dataclasses

import numpy as np
import pytest
import trimesh
from helpers import random_actuators

from wscli.analysis import loads as LD
from wscli.analysis import maps as MP
from wscli.analysis import symmetry as SY
from wscli.geometry import AXES
from wscli.grid import Grid
from wscli.kinematics import ik
from wscli.kinematics.jacobians import spm_jacobian
from wscli.kinematics.simulator import Simulator
from wscli.rotations import matrix_from_euler_xyx, vee

PITCH_10 = matrix_from_euler_xyx(np.deg2rad([0.0, 10.0, 0.0]))


# -- home_ik --------------------------------------------------------------------------------


def test_home_ik_round_trips_forward_kinematics(sim):
    """IK of FK poses: every pose is reachable and the solution's FK gives the pose back."""
    m = sim.machine
    q = random_actuators(m, 400, seed=50)
    fk = sim.fk(q)
    ok = fk.assembled
    sol = ik.home_ik(sim, fk.o2[ok], fk.R[ok])
    assert np.all(sol.status == ik.REACHABLE)
    back = sim.fk(sol.q)
    assert np.abs(back.o2 - fk.o2[ok]).max() < 1e-9
    assert np.abs(back.R - fk.R[ok]).max() < 1e-9
    assert np.all((sol.q >= m.lower - 1e-12) & (sol.q <= m.upper + 1e-12))


def test_home_ik_agrees_with_the_pose_by_pose_solver(sims):
    """The batch solver keeps what solve_ik ranks first (home branch, within limits, nearest
    home) on random poses."""
    sim = sims["paper"]
    q = random_actuators(sim.machine, 12, seed=51)
    fk = sim.fk(q)
    sol = ik.home_ik(sim, fk.o2, fk.R)
    for k in range(len(q)):
        first = ik.solve_ik(sim, fk.o2[k], fk.R[k])[0]
        assert first.home_branch and first.within_limits
        np.testing.assert_allclose(sol.q[k], first.q, atol=1e-9)


def test_compiled_and_numpy_root_searches_agree(sims, monkeypatch):
    """On FK poses, half of them moved by up to 2 cm (so every status occurs)."""
    sim = sims["long-links"]
    rng = np.random.default_rng(52)
    fk = sim.fk(random_actuators(sim.machine, 600, seed=53))
    o2, R = fk.o2[fk.assembled], fk.R[fk.assembled]
    o2[::2] += rng.uniform(-0.02, 0.02, o2[::2].shape)
    fast = ik.home_ik(sim, o2, R)
    monkeypatch.setenv("WSCLI_KERNEL", "numpy")
    slow = ik.home_ik(sim, o2, R)
    assert len(set(fast.status.tolist())) >= 3  # the test sees several statuses
    np.testing.assert_array_equal(fast.status, slow.status)
    np.testing.assert_allclose(fast.q, slow.q, atol=1e-9)


def test_home_ik_says_why_a_pose_is_not_reached(sims):
    """A pose whose actuators lie beyond the limits is BEYOND_LIMITS; a pose far out of
    reach is NO_SOLUTION."""
    paper = sims["paper"]
    m = paper.machine
    wide = Simulator(dataclasses.replace(m, r_limits=(m.r_limits[0], m.r_limits[1] + 0.2)))
    # A tilted pose (a level one is degenerate) with two legs longer than the limit.
    r_max = m.r_limits[1][0]  # the same on every leg
    q = np.array([[*(m.home_theta + [0.05, -0.03, 0.02]), r_max + 0.05, r_max + 0.1,
                   r_max - 0.02]])
    fk = wide.fk(q)
    assert fk.assembled[0]
    far = fk.o2 + np.array([[0.0, 0.0, 10.0]])
    sol = ik.home_ik(paper, np.vstack([fk.o2, far]), fk.R[0])
    assert sol.status.tolist() == [ik.BEYOND_LIMITS, ik.NO_SOLUTION]
    assert np.isnan(sol.q).all()


# -- maps -----------------------------------------------------------------------------------


def test_degenerate_orientations_are_recognised():
    assert MP.degenerate_legs(np.eye(3)) == [1, 2, 3]
    # Turning about leg 2's revolute axis keeps that axis: leg 2's planes stay parallel.
    axis = AXES[1]
    c, s = np.cos(0.2), np.sin(0.2)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    assert MP.degenerate_legs(np.eye(3) + s * K + (1 - c) * K @ K) == [2]
    assert MP.degenerate_legs(PITCH_10) == []


def test_orientation_points_are_reachable_at_that_orientation(sim):
    """Points found by pulling actuator sets onto R0 are confirmed by the inverse
    kinematics, an independent method."""
    pts = MP.orientation_points(sim, PITCH_10, seed=1, samples=40_000, keep=300)
    assert len(pts) > 100
    sol = ik.home_ik(sim, pts, PITCH_10)
    assert np.mean(sol.status == ik.REACHABLE) > 0.99


def _fd_forward(sim, q, h=1e-6):
    """Finite-difference forward Jacobian t2 = F qdot, one column per actuator (N, 6, 6)."""
    cols = []
    for k in range(6):
        dq = np.zeros(6)
        dq[k] = h
        p, m_ = sim.fk(q + dq), sim.fk(q - dq)
        v = (p.o2 - m_.o2) / (2 * h)
        w = vee((p.R - m_.R) / (2 * h) @ np.swapaxes(sim.fk(q).R, 1, 2))
        cols.append(np.concatenate([v, w], axis=1))
    return np.stack(cols, axis=2)


def test_conditioning_is_the_inverse_condition_number_of_the_scaled_fd_jacobian(sims):
    sim = sims["paper"]
    m = sim.machine
    q = m.home + np.array([[-0.1, 0.05, 0.08, 0.05, -0.1, 0.02], [0.1, -0.1, 0.0, 0.1, 0.0, -0.1]])
    fk = sim.fk(q)
    L = 0.5
    got = MP.indicators(sim, q, fk, L)["conditioning"]
    J = np.linalg.inv(_fd_forward(sim, q))
    J[:, :3] *= m.d1[:, None]
    J[:, :, 3:] /= L
    sv = np.linalg.svd(J, compute_uv=False)
    np.testing.assert_allclose(got, sv[:, -1] / sv[:, 0], rtol=1e-4)
    # and it depends on L (a dimensionless index needs one)
    assert not np.allclose(MP.indicators(sim, q, fk, 2 * L)["conditioning"], got, rtol=1e-3)


def test_indicators_at_home_and_at_constructed_singularities(sims):
    """Home: type I and II well away from 0, coupling and conditioning exactly 0 (the level
    chair is a coupling singularity); the fold: type II -> 0 (test_jacobians builds the
    fold by bisection); a stretched leg: type I -> 0."""
    sim = sims["paper"]
    m = sim.machine
    home = MP.indicators(sim, m.home[None], sim.home, m.e2)
    assert home["type_1"][0] > 0.3 and home["type_2"][0] > 0.1
    assert home["coupling"][0] < 1e-12 and home["conditioning"][0] == 0.0

    # A stretched leg: bisect theta_1 on the sign of leg 1's Phi_q (wider limits).
    wide = Simulator(dataclasses.replace(m, theta_limits=(np.deg2rad(5.0), np.deg2rad(175.0))))

    def at(th1):
        q = np.array([[th1, *m.home_theta[1:], *m.home_r]])
        fk = wide.fk(q)
        jac = spm_jacobian(m, q, fk.outer.o, fk.outer.R, fk.inner.o, fk.inner.R)
        return q, fk, jac.outer.Phi_q[0, 0]

    a, b = np.deg2rad(75.0), np.deg2rad(95.0)
    sa = np.sign(at(a)[2])
    assert sa != np.sign(at(b)[2])
    for _ in range(50):
        mid = 0.5 * (a + b)
        a, b = (mid, b) if np.sign(at(mid)[2]) == sa else (a, mid)
    q, fk, _ = at(a)
    ind = MP.indicators(wide, q, fk, m.e2)
    assert ind["type_1"][0] < 1e-9 and ind["type_2"][0] > 0.05
    assert ind["conditioning"][0] < 1e-6  # J blows up with Phi_q -> 0


def test_actuator_maps_show_the_fold_where_the_box_stops_assembling(sims):
    paper = MP.actuator_maps(sims["paper"], 41, 3, sims["paper"].machine.e2)
    assert paper.assembled.all() and np.nanmin(paper.fold) > 0.2
    ll = MP.actuator_maps(sims["long-links"], 81, 3, sims["long-links"].machine.e2)
    assert 0.2 < ll.assembled.mean() < 0.8
    # Assembled points next to a lost one are near the fold: their 1/kappa is far below the
    # box's typical value.
    a = ll.assembled
    edge = a & ~(np.roll(a, 1, 1) & np.roll(a, -1, 1) & np.roll(a, 1, 2) & np.roll(a, -1, 2))
    edge[:, [0, -1], :] = edge[:, :, [0, -1]] = False  # the box's own border is no fold
    inner = a & ~edge
    assert edge.any()
    assert np.nanmedian(ll.fold[edge]) < 0.25 * np.nanmedian(ll.fold[inner])


def test_task_maps_mark_unreachable_points_and_summarise(sims):
    sim = sims["paper"]
    tm = MP.task_maps(sim, (0.0, 10.0, 0.0), sim.machine.e2, 21, 2, 11, seed=0)
    assert tm.degenerate is None and len(tm.slices) == 4
    s = tm.summary
    assert 0 < s["global_conditioning_index"] <= s["conditioning_max"] <= 1
    assert s["conditioning_min"] <= s["global_conditioning_index"]
    assert not s["reaches_grid_edge"]
    for sl in tm.slices:
        reach = sl.status == ik.REACHABLE
        assert reach.any() and (~reach).any()
        for v in sl.values.values():
            assert np.isnan(v[~reach]).all() and np.isfinite(v[reach]).all()
    level = MP.task_maps(sim, (0.0, 0.0, 0.0), sim.machine.e2, 21, 2, 11)
    assert level.degenerate and "z axis" in level.degenerate and not level.slices


# -- symmetry -------------------------------------------------------------------------------


def _prism(offset_x=0.0):
    """A triangular prism symmetric under 120-deg turns and the x mirror (legs at -30, 90,
    210 deg), shifted along x."""
    ang = np.deg2rad([90.0, 210.0, 330.0])
    ring = np.column_stack([0.5 * np.cos(ang), 0.5 * np.sin(ang), np.zeros(3)])
    verts = np.vstack([ring, ring + [0.0, 0.0, 0.4]]) + [offset_x, 0.0, 0.1]
    faces = [[0, 2, 1], [3, 4, 5], [0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4], [2, 0, 3],
             [2, 3, 5]]
    mesh = trimesh.Trimesh(verts, faces)
    assert mesh.is_watertight and mesh.volume > 0
    return mesh


def test_mesh_iou_is_one_for_a_symmetric_solid_and_exact_for_a_shifted_box():
    assert all(abs(v - 1.0) < 1e-6 for v in SY.mesh_iou(_prism()).values())
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    box.apply_translation([0.3, 0.0, 0.0])  # x in [-0.2, 0.8]: mirror overlap [-0.2, 0.2]
    iou = SY.mesh_iou(box)
    assert iou["mirror_x"] == pytest.approx(0.4 / 1.6, abs=1e-6)
    far = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    far.apply_translation([2.0, 0.0, 0.0])
    assert SY.mesh_iou(far)["mirror_x"] == 0.0  # no overlap is a true 0, not an error


def test_union_identity_matches_manifold3d_union():
    """The IoU takes |A u B| = |A| + |B| - |A n B|; check it against the boolean union."""
    box = trimesh.creation.box(extents=(1.0, 0.6, 0.5))
    box.apply_translation([0.25, 0.1, 0.0])
    a = SY.manifold(box.vertices, box.faces, "box")
    b = a.transform(np.hstack([SY.TRANSFORMS["rotate_120"], np.zeros((3, 1))]))
    inter = (a ^ b).volume()
    assert (a + b).volume() == pytest.approx(a.volume() + b.volume() - inter, rel=1e-9)


def test_the_solid_for_the_booleans_stays_within_its_tolerance_of_the_mesh():
    """The booleans cut solids simplified to SIMPLIFY_TOLERANCE_M: fewer faces, every point of
    the simplified surface within the tolerance of the mesh, the volume within area x
    tolerance. A finely tessellated ball stands in for a workspace (faces 1.1 cm across)."""
    from wscli.analysis.comparison import distance_to_triangles

    ball = trimesh.creation.icosphere(subdivisions=6, radius=0.5)
    tol = SY.SIMPLIFY_TOLERANCE_M
    solid = SY.manifold(ball.vertices, ball.faces, "ball")
    exact = SY.manifold(ball.vertices, ball.faces, "ball", SY.EXACT_TOLERANCE_M)
    out = solid.to_mesh()
    simple = trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts))
    assert len(simple.faces) < 0.9 * len(ball.faces)
    assert exact.num_tri() == len(ball.faces)  # no face of a ball is coplanar with another
    distance = distance_to_triangles(simple.triangles_center, ball.triangles)
    assert distance.max() <= tol + 1e-6  # float32 vertices
    assert abs(solid.volume() - ball.volume) <= tol * ball.area


def test_broken_mesh_is_refused():
    box = trimesh.creation.box()
    with pytest.raises(SY.BooleanError):
        SY.mesh_iou(trimesh.Trimesh(box.vertices, box.faces[:-1], process=False))


def test_the_240_deg_iou_equals_the_120_deg_one_by_booleans():
    """mesh_iou does not run the 240-deg boolean: A n R240 A = R240 (R120 A n A). Checked here
    with the boolean on a solid without the symmetry."""
    import manifold3d as mf

    box = trimesh.creation.box((0.5, 0.3, 0.2))
    box.apply_translation((0.2, 0.05, 0.0))
    iou = SY.mesh_iou(box)
    a = mf.Manifold(mf.Mesh(vert_properties=box.vertices.astype(np.float32),
                            tri_verts=box.faces.astype(np.uint32)))
    T = np.hstack([SY.TRANSFORMS["rotate_240"], np.zeros((3, 1))])
    inter = (a ^ a.transform(T)).volume()
    assert 0.0 < iou["rotate_120"] < 0.9
    assert iou["rotate_240"] == pytest.approx(inter / (2 * a.volume() - inter), rel=1e-6)


def test_voxel_iou_matches_the_mesh_iou_of_the_same_solid():
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    box.apply_translation([0.3, 0.0, 0.5])
    grid = Grid.around(box.bounds[0], box.bounds[1], 0.02, 0.06)
    centres = grid.origin + (np.argwhere(np.ones(grid.shape, bool)) + 0.5) * grid.h
    lo, hi = box.bounds
    solid = np.all((centres > lo) & (centres < hi), axis=1).reshape(grid.shape)
    iou = SY.voxel_iou(solid, grid, seed=0)
    assert iou["mirror_x"] == pytest.approx(0.25, abs=0.01)
    sym = SY.symmetry(box, solid, grid, "box")
    assert sym["centroid_offset_from_z_axis_m"] == pytest.approx(0.3, abs=1e-9)



def test_the_compiled_voxel_iou_counts_what_numpy_counts():
    """The voxel IoU's compiled loop against its NumPy reference, point for point: on a
    solid with no symmetry that fills the grid to its faces (moved points leave the grid)
    and has holes (moved points land in empty voxels inside), over several seeds, more
    voxels than one piece of the kernel's split (both cores run), and the analytic share of
    a box's mirror copy."""
    from wscli.analysis import symmetry_kernels

    grid = Grid(np.array([-0.3, -0.5, 0.0]), 0.01, (90, 70, 40))
    c = grid.centres(np.argwhere(np.ones(grid.shape, bool))).reshape(*grid.shape, 3)
    solid = (np.linalg.norm(c - [0.1, -0.1, 0.2], axis=-1) < 0.35) & \
        ~(np.linalg.norm(c - [0.2, 0.0, 0.25], axis=-1) < 0.08)
    solid[:, :, 0] = True  # a face of the grid
    matrices = np.array(list(SY.TRANSFORMS.values()))
    for seed in range(3):
        voxels = np.argwhere(solid)
        random = np.random.default_rng(seed).random((len(voxels) * SY.POINTS_PER_VOXEL, 3))
        want = SY._moved_hits(voxels, random, grid, matrices, solid)
        got = symmetry_kernels.moved_hits(voxels, random, SY.POINTS_PER_VOXEL, grid.origin,
                                          grid.h, matrices, solid)
        assert np.array_equal(got, want), seed
        assert 0 < want.min() and want.max() < len(random)  # neither all in nor all out
    assert len(np.argwhere(solid)) > 4 * 20_000

def test_global_index_and_volume_settle_with_the_grid(sims):
    """The 3-D grid's summary at two resolutions: the global conditioning index within 2 %,
    the constant-orientation volume within 5 % (measured: 0.00354 / 0.00349 and 1.720e-4 /
    1.707e-4 m^3 at 17 and 29 points per axis)."""
    sim = sims["paper"]
    a = MP.task_maps(sim, (0.0, 10.0, 0.0), sim.machine.e2, 9, 1, 17, seed=0).summary
    b = MP.task_maps(sim, (0.0, 10.0, 0.0), sim.machine.e2, 9, 1, 29, seed=0).summary
    assert a["global_conditioning_index"] == pytest.approx(b["global_conditioning_index"],
                                                           rel=0.02)
    assert a["volume_m3"] == pytest.approx(b["volume_m3"], rel=0.05)


def test_distance_to_triangles_is_exact_against_brute_force():
    from wscli.analysis.comparison import distance_to_triangles

    rng = np.random.default_rng(8)
    # Large triangles of mixed sizes: the nearest centroid is often not the nearest triangle.
    tri = rng.uniform(0.0, 1.0, (400, 3, 3)) * rng.uniform(0.05, 1.0, (400, 1, 1))
    pts = rng.uniform(0.0, 1.0, (200, 3))
    d = distance_to_triangles(pts, tri)
    ref = [np.linalg.norm(trimesh.triangles.closest_point(tri, np.repeat(p[None], 400, 0)) - p,
                          axis=1).min() for p in pts]
    assert np.allclose(d, ref, atol=1e-12)


def test_forked_calls_return_what_the_calls_return_in_order():
    from wscli import forked

    calls = [(np.linalg.norm, (np.full(3, float(k)),)) for k in range(7)]
    expected = [fn(*args) for fn, args in calls]
    assert forked.run(calls, workers=2) == expected
    assert forked.run(calls, workers=1) == expected
    assert forked._PENDING == []  # nothing left behind for the next call


_AHEAD_SCRIPT = """
import os, sys, time
import numpy as np
from wscli import forked
from wscli.config import load_design
from wscli.geometry import Machine
from wscli.kinematics.simulator import home_atlases

def fails():
    raise RuntimeError("no")

def waits():
    time.sleep(60)

m = Machine.from_design(load_design(sys.argv[1]))
ahead = forked.ahead(home_atlases, m)
assert ahead is not None, "no child in a process without other threads"
pid = ahead._pid
got = ahead.result()
assert ahead.result() is got  # taken once
try:
    os.waitpid(pid, os.WNOHANG)
    raise AssertionError("child not reaped")
except ChildProcessError:
    pass
for a, b in zip(got, home_atlases(m), strict=True):
    assert a.curvature == b.curvature and a.sign == b.sign
    for k in ("q", "c", "s", "ok", "_rows", "_cell_ok"):
        assert np.array_equal(getattr(a, k), getattr(b, k), equal_nan=True), k
assert forked.ahead(fails).result() is None  # the caller then calls it and raises
slow = forked.ahead(waits)
t = time.perf_counter()
slow.close()  # not wanted: stopped, not waited for
assert time.perf_counter() - t < 5.0
import threading
threading.Thread(target=time.sleep, args=(1.0,)).start()
assert forked.ahead(home_atlases, m) is None  # another thread runs: no fork
print("ok")
"""


@pytest.mark.parametrize("name", ["paper", "long-links"])
def test_atlases_built_ahead_in_a_child_are_the_atlases_bit_for_bit(name):
    """``wscli sweep`` builds the home-branch atlases in a forked child while it imports the
    rest (:func:`wscli.forked.ahead`). In a fresh process (no other threads, as at the
    command's start): the child's atlases equal those built here, every array bit for bit;
    a child whose call raises gives None (the caller then builds them, and raises); a child
    not wanted is stopped at once; with another thread running, no child is started."""
    import subprocess
    import sys

    from helpers import CONFIGS

    proc = subprocess.run([sys.executable, "-c", _AHEAD_SCRIPT, str(CONFIGS / f"{name}.yaml")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr


def test_the_mirror_iou_from_half_the_solid_equals_the_whole_boolean():
    """The mirror's intersection is measured as 2 |A+ n M A-| (A+, A- the halves of A at
    x >= 0 and x <= 0). Checked against the boolean of the whole solid on a solid without
    the symmetry: two boxes across the plane, turned about two axes."""
    import manifold3d as mf

    a = trimesh.creation.box((0.5, 0.3, 0.2))
    a.apply_translation((0.15, 0.05, 0.0))
    b = trimesh.creation.box((0.2, 0.6, 0.3))
    b.apply_translation((-0.1, 0.1, 0.15))
    mesh = trimesh.boolean.union([a, b], engine="manifold")
    mesh.apply_transform(trimesh.transformations.euler_matrix(0.3, 0.2, 0.4))
    solid = mf.Manifold(mf.Mesh(vert_properties=mesh.vertices.astype(np.float32),
                                tri_verts=mesh.faces.astype(np.uint32)))
    T = np.hstack([SY.TRANSFORMS["mirror_x"], np.zeros((3, 1))])
    whole = (solid ^ solid.transform(T)).volume()
    inter, volume = SY._intersection(mesh, "mirror_x", "two boxes")
    assert 0.05 * volume < whole < 0.95 * volume  # neither empty nor the whole
    assert inter == pytest.approx(whole, rel=1e-6)
    assert volume == pytest.approx(solid.volume(), rel=1e-6)


def test_the_largest_effort_is_reported_where_it_is_first_reached():
    top = 930.173323047823
    # A tie to rounding (as on a line of grid points): the first, whichever is a bit larger.
    v = np.array([1.0, np.nan, top, top * (1 + 3e-16), 2.0, top * (1 + 1e-15)])
    assert LD._first_largest(v) == 2
    assert LD._first_largest(v[::-1]) == 0
    # A larger one later is no tie; nor is a negative effort (a static one of either sign).
    assert LD._first_largest(np.array([top, 1.0, top * (1 + 1e-6)])) == 2
    assert LD._first_largest(np.array([-5.0, -3.0, -3.0 - 1e-14])) == 1
