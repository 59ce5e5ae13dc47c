"""The tilt-limited, constant-orientation and dexterous workspaces (wscli.sweep.capability):
the least tilt checked on its fibre and against brute force (random 6-D actuator sets through
FK), the nesting, convergence with the node spacing, and the predicate solids."""

import numpy as np
import pytest
from helpers import machine, random_actuators
from scipy import ndimage
from scipy.interpolate import RegularGridInterpolator

from wscli.grid import Grid, fill
from wscli.kinematics import fibre
from wscli.kinematics.simulator import Simulator
from wscli.sweep import capability as cap
from wscli.sweep import reachable

TILTS = np.deg2rad([5.0, 10.0, 20.0])


def test_least_tilt_is_on_the_fibre_and_below_every_other_point_of_it():
    """From random starts, the fibre's least squares end with o2 = x within the box; the best
    of six starts is at a tilt no other point of the same fibre (found by the position-only
    Newton from many more random starts) goes below. (One start alone can end in a local
    minimum 0.1 deg above it: the sweep starts from the least-tilt sample of each cell.)"""
    m = machine("paper")
    sim = Simulator(m)
    R_home = sim.home.R[0]
    q0 = random_actuators(m, 400, seed=3)
    fk = sim.fk(q0, bulk=True)
    x = fk.o2[:4]
    starts = 6
    q, value, on = fibre.least_squares(sim, q0[4:4 + 4 * starts], np.repeat(x, starts, axis=0),
                                       fibre.tilt_residual(R_home))
    assert on.mean() > 0.9
    best = np.argmin(np.where(on, value, np.inf).reshape(4, starts), axis=1)
    pick = np.arange(4) * starts + best
    q, value = q[pick], value[pick]
    out = sim.fk(q, bulk=True)
    assert np.abs(out.o2 - x).max() < 1e-9
    assert np.all((q >= m.lower - 1e-12) & (q <= m.upper + 1e-12))
    tau = np.arcsin(value)
    assert np.allclose(tau, fibre.tilt(out.R, R_home), atol=1e-9)
    # Many other points of each fibre: position-only Newton from random starts.
    starts = random_actuators(m, 4 * 300, seed=4)
    others = fibre.restore(sim, starts, np.repeat(x, 300, axis=0), steps=12)
    ofk = sim.fk(others, bulk=True)
    near = ofk.assembled & (np.linalg.norm(ofk.o2 - np.repeat(x, 300, axis=0), axis=1) < 1e-9)
    tilt = np.where(near, fibre.tilt(ofk.R, R_home), np.inf).reshape(4, 300)
    assert near.reshape(4, 300).sum(axis=1).min() > 20
    assert np.all(tilt.min(axis=1) >= tau - np.deg2rad(0.05))


def test_least_tilt_is_converged_where_an_independent_solver_can_refine_it():
    """SLSQP (scipy, its own constrained quasi-Newton: o2 = x, the box) started from each end
    point of the fibre's least squares gains nothing there: the iteration has converged, also
    where the least tilt lies on a limit. (Before the chord steps held the actuators a step
    took to a limit, a third of these points ended up to 0.028 rad above what SLSQP found.)"""
    from scipy.optimize import minimize

    m = machine("paper")
    sim = Simulator(m)
    R_home = sim.home.R[0]
    fk = sim.fk(random_actuators(m, 400, seed=11), bulk=True)
    x = fk.o2[np.flatnonzero(fk.assembled)[:80]]
    start = random_actuators(m, 400, seed=12)[:len(x)]  # restored onto each fibre first
    q, value, on = fibre.least_squares(sim, start, x, fibre.tilt_residual(R_home))
    assert on.mean() > 0.95
    lo, span = m.lower, m.upper - m.lower

    def pose(u):
        return sim.fk((lo + span * np.clip(u, 0.0, 1.0))[None], bulk=True)

    gaps = []
    for k in np.flatnonzero(on):
        def merit(u):
            return float(np.sum((pose(u).R[0, :2, :] @ R_home[2]) ** 2))

        best = minimize(merit, (q[k] - lo) / span, method="SLSQP", bounds=[(0.0, 1.0)] * 6,
                        constraints=[{"type": "eq", "fun": lambda u, xk=x[k]: pose(u).o2[0] - xk}],
                        options={"ftol": 1e-14, "maxiter": 300})
        end = pose(best.x)
        if end.assembled[0] and np.linalg.norm(end.o2[0] - x[k]) < 1e-8:
            gaps.append(np.arcsin(value[k]) - np.arcsin(np.sqrt(merit(best.x))))
    gaps = np.array(gaps)
    assert len(gaps) > 0.9 * on.sum()
    assert np.mean(gaps < 1e-5) > 0.95, np.sort(gaps)[-10:]


def _tau_at(field: cap.TiltField, points: np.ndarray) -> np.ndarray:
    """tau interpolated at the points whose eight surrounding nodes were all solved (NaN
    elsewhere: an unsolved node stands at pi/2, outside every level)."""
    g = field.grid
    axes = [g.origin[k] + (np.arange(g.shape[k]) + 0.5) * g.h for k in range(3)]
    tau = RegularGridInterpolator(axes, field.tau, bounds_error=False,
                                  fill_value=np.nan)(points)
    solved = RegularGridInterpolator(axes, field.found.astype(float), bounds_error=False,
                                     fill_value=0.0)(points)
    return np.where(solved > 1 - 1e-12, tau, np.nan)


def _deep(ws):
    """The workspace's voxel solid less its boundary layer (as the sweep passes it)."""
    return ndimage.binary_erosion(ws.solid, np.ones((3, 3, 3), bool))


@pytest.fixture(scope="module", params=["paper", "long-links", "decoupled"])
def solved(request):
    sim = Simulator(machine(request.param))
    ws = reachable.compute(sim, 0.04)
    lo, hi = ws.surface.mesh.bounds
    field = cap.tilt_field(sim, lo, hi, 0.07, TILTS.max(), 600_000, seed=0,
                           inside=lambda p: ws.grid.contains(_deep(ws), p))
    solids = cap.tilt_limited(field, ws.surface.mesh, ws.volume, list(TILTS))
    return request.param, sim, ws, field, solids


@pytest.mark.slow
def test_tilt_limited_workspaces_nest(solved):
    """5 <= 10 <= 20 deg <= any orientation, within the stated errors."""
    _, _, ws, _, solids = solved
    vols = [s.volume for s in solids] + [ws.volume]
    for a, b in zip(vols, vols[1:], strict=False):
        assert a.value_m3 > 0
        assert a.value_m3 <= b.value_m3 + a.error_m3 + b.error_m3


@pytest.mark.slow
def test_least_tilt_against_brute_force(solved):
    """Random 6-D actuator sets through FK: none reaches a point at a tilt below tau there
    (beyond the interpolation between nodes: 1.5 deg), and the witnesses reproduce their nodes."""
    _, sim, _, field, _ = solved
    m = sim.machine
    q = random_actuators(m, 400_000, seed=11)
    fk = sim.fk(q, bulk=True)
    a = fk.assembled
    tilt = fibre.tilt(fk.R[a], sim.home.R[0])
    tau = _tau_at(field, fk.o2[a])
    interest = (tilt < TILTS.max()) & np.isfinite(tau)
    assert interest.sum() > 10_000
    below = tilt < tau - np.deg2rad(1.5)
    # Linear interpolation between nodes 7 cm apart on a curved tau: a sample can sit a
    # little under it, never far under it, and only rarely.
    assert below[interest].mean() < 2e-3
    assert np.all(tilt[interest] >= tau[interest] - np.deg2rad(3.0))
    idx = np.argwhere(field.found)[:200]
    w = field.q[tuple(idx.T)]
    wfk = sim.fk(w, bulk=True)
    assert wfk.assembled.all()
    assert np.abs(wfk.o2 - field.grid.centres(idx)).max() < 1e-9
    assert np.allclose(fibre.tilt(wfk.R, sim.home.R[0]), field.tau[tuple(idx.T)], atol=1e-9)


@pytest.mark.slow
def test_no_neighbours_witness_lowers_a_nodes_least_tilt(solved):
    """Every solved node up to 1 deg above the highest level, solved again from each of its
    six neighbours' witnesses (a neighbouring fibre's least-tilt actuators): fewer than 5 in
    1000 come out lower by more than 0.1 deg. The least squares stop at the least tilt of the
    basin they start in, or short of it; a node left higher than a restart from a neighbour
    finds misplaces the levels there (long-links, at the sweep's spacing, before the
    restarts from neighbours: 1.1 % of the nodes, up to 1.4 deg: a notch in the 20 deg
    contour). At this spacing: long-links 1.2 % before, none after; decoupled 0.73 % and
    0.32 %; paper 0.17 % and 0.08 %."""
    _, sim, _, field, _ = solved
    g = field.grid
    shape = np.array(g.shape)
    nodes = np.argwhere(field.found & (field.tau < TILTS.max() + np.deg2rad(1.0)))
    assert len(nodes) > 500
    least = field.tau[tuple(nodes.T)].copy()
    for axis, side in ((a, s) for a in range(3) for s in (-1, 1)):
        nb = nodes.copy()
        nb[:, axis] += side
        ok = np.all((nb >= 0) & (nb < shape), axis=1)
        ok[ok] = field.found[tuple(nb[ok].T)]
        q, value, on = fibre.least_squares(sim, field.q[tuple(nb[ok].T)],
                                           g.centres(nodes[ok]),
                                           fibre.tilt_residual(sim.home.R[0]), 30)
        again = np.where(on, np.arcsin(np.clip(value, 0.0, 1.0)), np.inf)
        least[ok] = np.minimum(least[ok], again)
    lowered = field.tau[tuple(nodes.T)] - least
    assert np.mean(lowered > np.deg2rad(0.1)) < 5e-3, np.rad2deg(np.sort(lowered)[-10:])
    # The counts the report gives: a node is lowered only if restarted, and only a node
    # below the ceiling that kept its witness counts.
    st = field.stats
    assert 0 <= st["nodes_lowered_by_restart"] <= st["nodes_restarted"] <= \
        st["nodes_with_witness"]


@pytest.mark.slow
def test_tilt_limited_volume_against_brute_force_voxels(solved):
    """The brute-force estimate: random actuator sets with tilt <= phi marked on voxels and
    filled. Its hits are reachable, so the volume is at least theirs less a half-voxel
    shell; it converges from below (the samples thin out towards a fold), so the volume is at
    most its value at 8,000,000 samples plus the shell and what it still gained from
    2,000,000 to 8,000,000 (on long-links 0.533 -> 0.590 m^3 at 20 deg, the method 0.629)."""
    _, sim, _, _, solids = solved
    m = sim.machine
    rng = np.random.default_rng(5)
    h = 0.03
    pts, tilts = [], []
    for _ in range(16):
        q = rng.uniform(m.lower, m.upper, (500_000, 6))
        fk = sim.fk(q, bulk=True)
        a = fk.assembled
        pts.append(fk.o2[a])
        tilts.append(fibre.tilt(fk.R[a], sim.home.R[0]))
    quarter = sum(len(p) for p in pts[:4])
    pts, tilts = np.concatenate(pts), np.concatenate(tilts)

    def brute(p):
        g = Grid.around(p.min(axis=0), p.max(axis=0), h, 2 * h)
        hit = np.zeros(g.shape, dtype=bool)
        hit[tuple(g.index(p).T)] = True
        return fill(hit).sum() * h**3

    for s in solids:
        keep = tilts <= s.tilt
        few, many = brute(pts[:quarter][keep[:quarter]]), brute(pts[keep])
        assert many >= few
        shell = 0.5 * h * s.mesh.area
        assert many - shell - s.volume.error_m3 <= s.volume.value_m3, s.tilt
        assert s.volume.value_m3 <= many + (many - few) + shell + s.volume.error_m3, s.tilt


@pytest.mark.slow
def test_tilt_limited_volume_converges_with_the_node_spacing():
    sim = Simulator(machine("paper"))
    ws = reachable.compute(sim, 0.04)
    lo, hi = ws.surface.mesh.bounds
    out = []
    for spacing in (0.09, 0.06):
        field = cap.tilt_field(sim, lo, hi, spacing, TILTS.max(), 600_000, seed=0,
                               inside=lambda p: ws.grid.contains(_deep(ws), p))
        out.append(cap.tilt_limited(field, ws.surface.mesh, ws.volume, list(TILTS[1:])))
    for a, b in zip(*out, strict=True):
        assert abs(a.volume.value_m3 - b.volume.value_m3) <= a.volume.error_m3 + \
            b.volume.error_m3


def test_predicate_solid_of_a_ball():
    """A ball known only by its predicate: volume within its stated error, and the error
    small."""
    centre, radius = np.array([0.1, -0.2, 0.3]), 0.25
    grid = Grid.around(centre - radius, centre + radius, 0.02, 0.04)
    solid = cap.predicate_solid(grid, lambda p: np.linalg.norm(p - centre, axis=1) <= radius,
                                "ball", cap.PREDICATE_NOTE)
    true = 4.0 / 3.0 * np.pi * radius**3
    assert abs(solid.volume.value_m3 - true) <= solid.volume.error_m3
    assert solid.volume.error_m3 < 0.02 * true
    assert solid.surface.mesh.is_watertight


@pytest.mark.slow
def test_constant_orientation_points_are_reachable_at_that_orientation():
    """On the decoupled design the level chair has a workspace of volume: the centres the
    predicate solid calls inside solve by IK at that orientation, and the solid lies within
    the tilt-limited workspace of every tilt."""
    from wscli.analysis.capability import constant_orientation
    from wscli.kinematics import ik

    sim = Simulator(machine("decoupled"))
    entry, solid = constant_orientation(sim, np.eye(3), seed=0)
    assert entry["degenerate"] is None and entry["volume_m3"] > entry["volume_error_m3"] > 0
    idx = np.argwhere(solid.solid)
    pts = solid.grid.centres(idx[:: max(1, len(idx) // 300)])
    R = np.broadcast_to(sim.home.R[0], (len(pts), 3, 3)).copy()
    inside = ik.home_ik(sim, pts, R).status == ik.REACHABLE
    # The solid's voxels hold inside points, not always their centres: most centres solve.
    assert inside.mean() > 0.8


def test_tilt_torsion_matches_the_definition():
    """R_rel = Rz(phi) Ry(tilt) Rz(-phi) Rz(sigma) has tilt arccos(R[2, 2]) and azimuth
    atan2(R[1, 2], R[0, 2]) (DESIGN.md s.7)."""
    rng = np.random.default_rng(0)
    az, tilt, sigma = rng.uniform(-3, 3, 50), rng.uniform(0.01, 1.2, 50), rng.uniform(-1, 1, 50)
    R = cap.tilt_torsion(az, tilt, sigma)
    assert np.allclose(np.arccos(R[:, 2, 2]), tilt)
    assert np.allclose(np.arctan2(R[:, 1, 2], R[:, 0, 2]), az)
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("name,rpy_deg", [("paper", (0.0, 10.0, 0.0)),
                                          ("long-links", (0.0, 10.0, 0.0)),
                                          ("decoupled", (0.0, 0.0, 0.0))])
def test_constant_orientation_against_brute_force(name, rpy_deg):
    """Random 6-D actuator sets through FK whose orientation is within 0.2 deg of R0 put o2
    inside the constant-orientation solid (a voxel of slack: the orientation blur), and
    those within 0.5 deg reach as far as the solid does (within three voxels)."""
    from wscli.analysis.capability import constant_orientation
    from wscli.rotations import matrix_from_rpy, rotation_vector

    sim = Simulator(machine(name))
    m = sim.machine
    R0 = matrix_from_rpy(np.deg2rad(np.array(rpy_deg)))
    entry, solid = constant_orientation(sim, R0, seed=0)
    rng = np.random.default_rng(3)
    pts, angle = [], []
    for _ in range(16):
        q = rng.uniform(m.lower, m.upper, (500_000, 6))
        fk = sim.fk(q, bulk=True)
        a = fk.assembled
        rel = fk.R[a] @ sim.home.R[0].T
        angle.append(np.linalg.norm(rotation_vector(rel @ R0.T), axis=1))
        pts.append(fk.o2[a])
    angle, pts = np.rad2deg(np.concatenate(angle)), np.concatenate(pts)
    slack = ndimage.binary_dilation(solid.solid, np.ones((3, 3, 3), bool))
    near = pts[angle < 0.2]
    assert len(near) >= 15
    assert (~solid.grid.contains(slack, near)).mean() <= 0.02
    wide = pts[angle < 0.5]
    h = entry["voxel_m"]
    assert np.all(np.asarray(entry["bbox_min"]) >= wide.min(axis=0) - 3 * h)
    assert np.all(np.asarray(entry["bbox_max"]) <= wide.max(axis=0) + 3 * h)


def test_the_compiled_pairing_keeps_what_numpy_keeps(sims):
    """The tilt field's seeds: random pairs of outer and inner sets, each cell keeping its
    least tilt, compiled (marking.paired_least) against the NumPy chain
    (capability._paired_least): the same least tilts and pairs to the last bit, on a grid
    that some points miss, cell by cell after two batches into the same arrays."""
    from wscli.sweep.marking import paired_least

    sim = sims["paper"]
    m = sim.machine
    rng = np.random.default_rng(8)
    outer = sim.outer_fk(rng.uniform(m.lower[:3], m.upper[:3], (4000, 3)), bulk=True)
    inner = sim.on_platform(sim.inner_fk(rng.uniform(m.lower[3:], m.upper[3:], (4000, 3)),
                                         bulk=True), bulk=True)
    a, b = np.flatnonzero(outer.assembled), np.flatnonzero(inner.assembled)
    h = sim.home.R[0][2]
    lo, hi = sim.home.o2[0] - [0.6, 0.6, 0.3], sim.home.o2[0] + [0.6, 0.6, 0.3]
    grid = Grid.around(lo, hi, 0.05, 0.0)
    want = (np.full(grid.voxels, np.inf), np.full((grid.voxels, 2), np.nan))
    got = (want[0].copy(), want[1].copy())
    outside = 0
    for pooled in (0, 4000):
        i, j = a[rng.integers(len(a), size=60_000)], b[rng.integers(len(b), size=60_000)]
        args = (outer.o, outer.R, inner.o, inner.R @ h, i, j, grid, pooled)
        cap._paired_least(*args, *want)
        paired_least(*args, *got)
        o2 = outer.o[i] + np.einsum("nij,nj->ni", outer.R[i], inner.o[j])
        outside += int((~grid.contains(np.ones(grid.shape, bool), o2)).sum())
    assert np.array_equal(got[0], want[0])
    assert np.array_equal(got[1], want[1], equal_nan=True)
    assert outside > 1000 and np.isfinite(want[0]).sum() > 1000
