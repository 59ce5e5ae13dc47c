"""The real machine's constraints (issue 13): each evaluation against an independent
brute-force computation built here, the constrained workspace against the ideal one and
against random 6-D samples, and the bad inputs."""

import json

import numpy as np
import pytest
import trimesh
import yaml
from helpers import CONFIGS
from scipy import ndimage
from typer.testing import CliRunner

from wscli.cli import app
from wscli.config import parse_design
from wscli.geometry import Machine
from wscli.kinematics import constraints as C
from wscli.kinematics.simulator import Simulator

runner = CliRunner()
BUILT = yaml.safe_load((CONFIGS / "paper-built.yaml").read_text())
PHI = np.deg2rad([-30.0, 90.0, 210.0])
U = np.stack([np.cos(PHI), np.sin(PHI), np.zeros(3)], axis=1)  # radial unit vectors u_j
AXES = np.array([[0.5, 0.5 * np.sqrt(3), 0.0], [1.0, 0.0, 0.0], [-0.5, 0.5 * np.sqrt(3), 0.0]])


def _design(**changes):
    data = yaml.safe_load((CONFIGS / "paper-built.yaml").read_text())
    for path, value in changes.items():
        node = data
        keys = path.split(".")
        for k in keys[:-1]:
            node = node.setdefault(k, {})
        if value is None:
            node.pop(keys[-1], None)
        else:
            node[keys[-1]] = value
    return parse_design(data, "test")


def _setup(design):
    sim = Simulator(Machine.from_design(design))
    return sim, C.from_design(design, sim)


def _samples(sim, n, seed):
    m = sim.machine
    q = np.random.default_rng(seed).uniform(m.lower, m.upper, (n, 6))
    fk = sim.fk(q, bulk=True)
    q = q[fk.assembled]
    return q, sim.fk(q, bulk=True)


DESIGNS = {
    "paper-built": {},
    # E2 != e1 and a raised, twisted inner base: the shared-joint shortcuts cannot hold.
    "general": {"geometry.E2": 0.42, "geometry.inner_base": {"offset_z": 0.05,
                                                             "twist_deg": 12.0},
                "constraints.elbow_deg": [60.0, 175.0],
                "constraints.spr_revolute_deg": [-40.0, 40.0],
                "constraints.chair": {"size": [0.3, 0.3, 0.5], "offset": [0.0, 0.0, 0.25]}},
}


@pytest.mark.parametrize("name", list(DESIGNS))
def test_joint_angles_against_vectors_built_from_the_joint_positions(name):
    """Joints rebuilt here from the poses (Eq. 3a, 3b, 14) close every link, and each joint
    angle is the angle between vectors built here from them (DESIGN.md s.8)."""
    design = _design(**DESIGNS[name])
    sim, hw = _setup(design)
    m = sim.machine
    q, fk = _samples(sim, 3000, 1)
    th, r = q[:, :3], q[:, 3:]
    A1 = m.E1 * U[None]
    C1 = A1 + m.d1[None, :, None] * (np.cos(th)[..., None] * -U[None]
                                     + np.sin(th)[..., None] * np.array([0, 0, 1.0]))
    o1, R1 = fk.outer.o, fk.outer.R
    tw, off = np.deg2rad(design.geometry.inner_base.twist_deg if design.geometry.inner_base
                         else 0.0), (design.geometry.inner_base.offset_z
                                     if design.geometry.inner_base else 0.0)
    Q = np.array([[np.cos(tw), -np.sin(tw), 0], [np.sin(tw), np.cos(tw), 0], [0, 0, 1]])
    B1 = o1[:, None] + np.einsum("nij,kj->nki", R1, m.e1 * U)
    A2 = (o1 + R1[:, :, 2] * off)[:, None] + np.einsum("nij,kj->nki", R1 @ Q, m.E2 * U)
    B2 = fk.o2[:, None] + np.einsum("nij,kj->nki", fk.R, m.e2 * U)
    np.testing.assert_allclose(np.linalg.norm(C1 - A1, axis=-1), np.broadcast_to(m.d1, th.shape),
                               atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(B1 - C1, axis=-1), np.broadcast_to(m.d2, th.shape),
                               atol=1e-7)
    np.testing.assert_allclose(np.linalg.norm(B2 - A2, axis=-1), r, atol=1e-7)
    J = C.joints(m, q, fk)
    for got, want in ((J.C1, C1), (J.B1, B1), (J.A2, A2), (J.B2, B2)):
        np.testing.assert_allclose(got, want, atol=1e-12)

    def unit(v):
        return v / np.linalg.norm(v, axis=-1, keepdims=True)

    def angle(a, b):
        return np.arccos(np.clip(np.sum(a * b, axis=-1), -1, 1))

    hq = m.home[None]
    hf = sim.fk(hq)
    up = np.einsum("nji,nkj->nki", R1, unit(B1 - C1))  # R1^T (B1 - C1) / d2, per leg
    hJ = C.joints(m, hq, hf)
    up0 = np.einsum("nji,nkj->nki", hf.outer.R, unit(hJ.B1 - hJ.C1))[0]
    Rb = R1 @ Q
    leg = np.einsum("nji,nkj->nki", Rb, unit(B2 - A2))
    leg0 = np.einsum("nji,nkj->nki", hf.outer.R @ Q, unit(hJ.B2 - hJ.A2))[0]
    elbow = angle(unit(A1 - C1), unit(B1 - C1))
    axis = np.einsum("nij,kj->nki", fk.R, AXES)
    z = fk.R[:, None, :, 2]
    back = unit(A2 - B2)
    rev = np.arctan2(np.sum(axis * np.cross(z, back), axis=-1), np.sum(z * back, axis=-1))
    h_axis = np.einsum("nij,kj->nki", hf.R, AXES)
    h_back = unit(hJ.A2 - hJ.B2)
    rev0 = np.arctan2(np.sum(h_axis * np.cross(hf.R[:, None, :, 2], h_back), axis=-1),
                      np.sum(hf.R[:, None, :, 2] * h_back, axis=-1))[0]
    want = {"rrs_spherical": angle(up, up0[None]), "spr_spherical": angle(leg, leg0[None]),
            "elbow": elbow, "spr_revolute": np.angle(np.exp(1j * (rev - rev0)))}
    got = C.joint_angles(hw, J)
    for k in want:
        np.testing.assert_allclose(got[k], want[k], atol=2e-7, err_msg=k)
    # The compiled margins hold the same angles against the limits.
    mg = C.fast_margins(hw, m, q, fk)
    for k, limit in (("rrs_spherical", hw.rrs_spherical_max),
                     ("spr_spherical", hw.spr_spherical_max)):
        cols = mg.kind == C.KINDS.index(k)
        np.testing.assert_allclose(mg.values[:, cols], limit - want[k], atol=2e-7)
    if hw.elbow is not None:
        cols = mg.kind == C.KINDS.index("elbow")
        lo, hi = hw.elbow
        np.testing.assert_allclose(mg.values[:, cols],
                                   np.minimum(elbow - lo, hi - elbow), atol=2e-7)


def test_capsule_distances_against_dense_point_sampling():
    """Segment-segment clearance (Ericson's closest points, compiled) against the least
    distance between 4001 points on each segment: within the sampling's own error."""
    rng = np.random.default_rng(7)
    n = 150
    S = rng.uniform(-0.5, 0.5, (n, 15, 3))
    E = S + rng.normal(size=(n, 15, 3)) * 0.4
    E[:50, 1] = S[:50, 1] + (E[:50, 0] - S[:50, 0]) * rng.uniform(0.2, 2.0, (50, 1))  # parallel
    E[50:60, 1] = S[50:60, 1]  # a point
    radius = np.r_[0.03, 0.05, np.zeros(13)]
    out = np.empty((n, 1))
    C._clearances(S, E, radius, np.array([[0, 1]]), 10.0, out)
    t = np.linspace(0, 1, 4001)
    for k in range(n):
        a = S[k, 0] + t[:, None] * (E[k, 0] - S[k, 0])
        b = S[k, 1] + t[:, None] * (E[k, 1] - S[k, 1])
        from scipy.spatial import cKDTree

        d = cKDTree(b).query(a)[0].min() - 0.08
        step = max(np.linalg.norm(E[k, 0] - S[k, 0]), np.linalg.norm(E[k, 1] - S[k, 1])) / 4000
        assert out[k, 0] <= d + 1e-12 and out[k, 0] >= d - step, (k, out[k, 0], d)


def _box_surface(half, n=121):
    """Points on the surface of the box |x| <= half, n per edge."""
    g = np.linspace(-1, 1, n)
    u, v = np.meshgrid(g, g, indexing="ij")
    pts = []
    for axis in range(3):
        for sign in (-1, 1):
            p = np.zeros((u.size, 3))
            others = [i for i in range(3) if i != axis]
            p[:, axis] = sign * half[axis]
            p[:, others[0]] = u.ravel() * half[others[0]]
            p[:, others[1]] = v.ravel() * half[others[1]]
            pts.append(p)
    return np.concatenate(pts)


def test_capsule_box_clearance_against_dense_sampling():
    """A capsule's clearance from the chair box (golden section on the box's signed
    distance) against points on the segment and on the box surface; a segment through the box
    has negative clearance."""
    from scipy.spatial import cKDTree

    half = np.array([0.3, 0.3, 0.4])
    surf = cKDTree(_box_surface(half))
    rng = np.random.default_rng(8)
    n = 300
    p = rng.uniform(-1.2, 1.2, (n, 3))
    q = p + rng.normal(size=(n, 3)) * 0.5
    out = np.array([C._segment_box(*p[k], *q[k], *half, C._GOLDEN_STEPS) for k in range(n)])
    t = np.linspace(0, 1, 2001)
    for k in range(n):
        pts = p[k] + t[:, None] * (q[k] - p[k])
        inside = np.all(np.abs(pts) <= half, axis=1)
        if inside.any():
            assert out[k] < 0, k
            continue
        d = surf.query(pts)[0].min()
        # The surface samples are 5 mm apart at most: the true distance is within 3.5 mm
        # below the sampled one.
        assert d - 0.0036 <= out[k] <= d + 1e-9, (k, out[k], d)


def test_chair_mesh_through_fcl_agrees_with_the_chair_box(tmp_path):
    """The same chair as a box (analytic) and as a closed mesh (python-fcl): the same
    clearances where apart, the same verdict where they touch."""
    box = trimesh.creation.box((0.6, 0.6, 0.8))
    path = tmp_path / "chair.stl"
    box.export(path)
    d_box = _design()
    d_mesh = _design(**{"constraints.chair": {"mesh": str(path), "offset": [0.0, 0.0, 0.4]}})
    sim, hw_box = _setup(d_box)
    hw_mesh = C.from_design(d_mesh, sim)
    q, fk = _samples(sim, 600, 3)
    a = C.fast_margins(hw_box, sim.machine, q, fk, ["chair"]).values
    b = C.fast_margins(hw_mesh, sim.machine, q, fk, ["chair"]).values
    apart = (a > 0) & (b > 0)
    assert apart.mean() > 0.3
    assert np.abs(a[apart] - b[apart]).max() < 2e-3
    assert ((a < 0) == (b < 0)).mean() > 0.995


def test_floor_lowest_points_against_sampled_bodies():
    """The lowest point of each moving body against points sampled on its surface: the
    capsules' end spheres and the chair box's corners."""
    sim, hw = _setup(_design())
    q, fk = _samples(sim, 200, 4)
    J = C.joints(sim.machine, q, fk)
    low = C.lowest_points(hw, J)
    start, end = C.capsules(hw, J)
    sphere = trimesh.creation.icosphere(3).vertices  # unit sphere points, 6 deg apart
    t = np.linspace(0, 1, 11)
    for body in range(3, 12):
        axis = start[:, body, None] + t[None, :, None] * (end - start)[:, body, None]
        pts = axis[:, :, None, :] + hw.radius[body] * sphere[None, None]
        z = pts[..., 2].reshape(len(q), -1).min(axis=1)
        # The lowest point is an end's lowest point: sampled to 1 - cos(6 deg) of the radius.
        np.testing.assert_allclose(low[:, body - 3], z, atol=3e-4)
    corners = _box_surface(hw.box_half, 11) + hw.box_centre
    z = (np.einsum("nij,kj->nki", fk.R, corners) + fk.o2[:, None])[..., 2].min(axis=1)
    np.testing.assert_allclose(low[:, 9], z, atol=1e-12)


def test_compiled_margins_equal_the_numpy_reference():
    for changes in DESIGNS.values():
        design = _design(**changes)
        sim, hw = _setup(design)
        q, fk = _samples(sim, 20000, 5)
        a = C.fast_margins(hw, sim.machine, q, fk)
        b = C.margins(hw, C.joints(sim.machine, q, fk))
        assert a.labels == b.labels
        np.testing.assert_allclose(a.values, b.values, atol=1e-12)


def test_home_has_zero_joint_angles_and_the_bundled_home_holds():
    sim, hw = _setup(_design())
    J = C.joints(sim.machine, sim.machine.home[None], sim.home)
    ang = C.joint_angles(hw, J)
    for k in ("rrs_spherical", "spr_spherical", "spr_revolute"):
        assert np.abs(ang[k]).max() < 1e-7
    assert C.fast_margins(hw, sim.machine, sim.machine.home[None], sim.home).least[0] >= 0


# -- the command line ------------------------------------------------------------------------


def test_fk_and_ik_report_each_pose_against_the_constraints():
    path = str(CONFIGS / "paper-built.yaml")
    r = runner.invoke(app, ["fk", path, "--theta-deg", "110,110,110", "--r", "1.25,1.25,1.25",
                            "--json"])
    assert r.exit_code == 0, r.output
    c = json.loads(r.stdout)["constraints"]
    assert c["ok"] and c["violated"] == [] and c["min_clearance_m"] > 0
    assert set(c["joint_angles_deg"]) == {"rrs_spherical", "spr_spherical", "elbow",
                                          "spr_revolute"}
    assert max(abs(v) for v in c["joint_angles_deg"]["spr_spherical"]) < 1e-5
    r = runner.invoke(app, ["fk", path, "--theta-deg", "100,110,120", "--r", "1.1,1.2,1.3",
                            "--json"])
    c = json.loads(r.stdout)["constraints"]
    assert not c["ok"] and any(v.startswith("chair/") for v in c["violated"])
    assert c["min_clearance_m"] < 0
    r = runner.invoke(app, ["ik", path, "--position", "0,0,0.4", "--euler-rpy-deg", "0,0,0",
                            "--json"])
    sols = json.loads(r.stdout)["solutions"]
    assert sols and all("constraints" in s for s in sols)


def _refused(tmp_path, data) -> str:
    path = tmp_path / "design.yaml"
    path.write_text(yaml.safe_dump(data))
    r = runner.invoke(app, ["check", str(path)])
    assert r.exit_code == 2, r.output
    assert r.output.count("\n") == 1 and "Traceback" not in r.output, r.output
    return r.output


BAD = [
    ("constraints.link_radius.rrs_lower", -0.01, "constraints.link_radius.rrs_lower"),
    ("constraints.cylinder_length", -0.6, "constraints.cylinder_length"),
    ("constraints.chair.size", [0.6, -0.6, 0.8], "constraints.chair.size"),
    ("constraints.min_clearance", -0.001, "constraints.min_clearance"),
    ("constraints.elbow_deg", [120.0, 60.0], "constraints.elbow_deg"),
    ("constraints.spr_revolute_deg", [10.0, 10.0], "constraints.spr_revolute_deg"),
    ("constraints.rrs_spherical_max_deg", 0.0, "constraints.rrs_spherical_max_deg"),
]


@pytest.mark.parametrize("where,value,field", BAD, ids=[b[0] for b in BAD])
def test_bad_constraints_exit_2_naming_the_field(tmp_path, where, value, field):
    data = yaml.safe_load((CONFIGS / "paper-built.yaml").read_text())
    node = data
    keys = where.split(".")
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value
    assert field in _refused(tmp_path, data)


@pytest.mark.parametrize("what", ["missing", "unreadable", "open"])
def test_a_bad_chair_mesh_exits_2_naming_the_field(tmp_path, what):
    mesh = tmp_path / "chair.stl"
    if what == "unreadable":
        mesh.write_bytes(b"solid nothing\nthis is not an STL\n" + bytes(range(256)))
    elif what == "open":
        box = trimesh.creation.box((0.6, 0.6, 0.8))
        trimesh.Trimesh(box.vertices, box.faces[:-2]).export(mesh)
    data = yaml.safe_load((CONFIGS / "paper-built.yaml").read_text())
    data["constraints"]["chair"] = {"mesh": "chair.stl"}  # relative to the design file
    out = _refused(tmp_path, data)
    assert "constraints.chair.mesh" in out
    assert {"missing": "no such file", "unreadable": "", "open": "not watertight"}[what] in out


@pytest.mark.parametrize("where,value,words", [
    ("floor_z", 0.5, "floor"),
    ("spr_revolute_deg", [5.0, 10.0], "SPR revolute B_2"),
    ("min_clearance", 0.01, "chair/spr_cylinder_"),
])
def test_a_home_that_violates_a_constraint_cannot_start(tmp_path, where, value, words):
    """Exit 2 naming the constraint (the field) and the joint or bodies, for check and sweep."""
    data = yaml.safe_load((CONFIGS / "paper-built.yaml").read_text())
    data["constraints"][where] = value
    out = _refused(tmp_path, data)
    assert f"constraints.{where}" in out or where == "min_clearance" and "constraints.chair" in out
    assert words in out and "home" in out
    r = runner.invoke(app, ["sweep", str(tmp_path / "design.yaml"), "--quiet", "--out",
                            str(tmp_path / "out")])
    assert r.exit_code == 2 and words in r.output and not (tmp_path / "out").exists()


# -- the constrained workspace -----------------------------------------------------------------

VOXEL = 0.04  # the ideal workspace's voxel; margin-field nodes twice that


@pytest.fixture(scope="module")
def ideal():
    from wscli.sweep import reachable

    sim = Simulator(Machine.from_design(_design()))
    ws = reachable.compute(sim, VOXEL, reachable.Density(), interior=0)
    deep = ndimage.binary_erosion(ws.solid, np.ones((3, 3, 3), bool))
    return sim, ws, lambda p: ws.grid.contains(deep, p)


def _constrained(ideal, design, samples=250_000):
    from wscli.sweep import constrained as K

    sim, ws, inside = ideal
    hw = C.from_design(design, sim)
    lo, hi = ws.surface.mesh.bounds
    field = K.margin_field(sim, hw, lo, hi, 2 * VOXEL, samples, 0, inside)
    return hw, field, K.solids(field, ws.surface.mesh, ws.volume)


@pytest.fixture(scope="module")
def built(ideal):
    return _constrained(ideal, _design())


@pytest.mark.slow
def test_constrained_lies_within_the_ideal_workspace(ideal, built):
    from wscli.analysis.symmetry import EXACT_TOLERANCE_M, checked, manifold

    _, ws, _ = ideal
    hw, field, solids = built
    for g, s in solids.items():
        assert s.volume.value_m3 <= ws.volume.value_m3 * (1 + 1e-9), g
        if s.mesh is None:
            continue
        a = manifold(s.mesh.vertices, s.mesh.faces, g, EXACT_TOLERANCE_M)
        b = manifold(ws.surface.mesh.vertices, ws.surface.mesh.faces, "ideal",
                     EXACT_TOLERANCE_M)
        rest = checked(a - b, "outside", may_be_empty=True)
        assert rest.is_empty() or rest.volume() < 1e-6 * a.volume(), g
    # Together no larger than any one alone, within the errors.
    whole = solids["all"].volume
    for k in hw.kinds:
        assert whole.value_m3 <= solids[k].volume.value_m3 + whole.error_m3 + \
            solids[k].volume.error_m3, k


@pytest.mark.slow
def test_shrinkage_grows_as_a_limit_tightens(ideal):
    """SPR spherical joints alone at 45, 30 and 20 deg: the workspace shrinks each time, by
    more than the stated errors."""
    vols = []
    for limit in (45.0, 30.0, 20.0):
        design = _design(**{"constraints": {"spr_spherical_max_deg": limit}})
        _, _, solids = _constrained(ideal, design, 100_000)
        vols.append(solids["all"].volume)
    for a, b in zip(vols, vols[1:], strict=False):
        assert b.value_m3 < a.value_m3 - (a.error_m3 + b.error_m3), (a, b)


@pytest.mark.slow
def test_a_constraint_that_never_binds_leaves_the_volume_unchanged(ideal):
    """89 deg spherical limits where random configurations never tilt a joint past 60 deg
    (checked here): the constrained workspace is the ideal one within its error."""
    sim, ws, _ = ideal
    design = _design(**{"constraints": {"rrs_spherical_max_deg": 89.0,
                                        "spr_spherical_max_deg": 89.0}})
    hw = C.from_design(design, sim)
    q, fk = _samples(sim, 200_000, 9)
    ang = C.joint_angles(hw, C.joints(sim.machine, q, fk))
    assert max(ang["rrs_spherical"].max(), ang["spr_spherical"].max()) < np.deg2rad(60.0)
    _, _, solids = _constrained(ideal, design, 100_000)
    v = solids["all"].volume
    assert abs(v.value_m3 - ws.volume.value_m3) <= v.error_m3 + 1e-9


@pytest.mark.slow
def test_constrained_volume_against_brute_force(ideal, built):
    """Random 6-D actuator sets through FK, the ones clearing every constraint voxelised on
    the field's node grid: the solid holds them (a node of slack), and its volume lies
    between the voxels they fill completely and all they touch, within the stated error."""
    sim, ws, _ = ideal
    hw, field, solids = built
    s = solids["all"]
    g = field.grid
    hit = np.zeros(g.shape, dtype=bool)
    pts = []
    for seed in range(20, 28):
        q, fk = _samples(sim, 500_000, seed)
        ok = C.fast_margins(hw, sim.machine, q, fk).least >= 0
        pts.append(fk.o2[ok])
    pts = np.concatenate(pts)
    idx = g.index(pts)
    hit[tuple(idx.T)] = True
    hit = ndimage.binary_fill_holes(hit)
    # Brute force: hit voxels, less its own boundary layer (partly outside) at the low end.
    core = ndimage.binary_erosion(hit, np.ones((3, 3, 3), bool))
    low, high = core.sum() * g.h**3, hit.sum() * g.h**3
    v, err = s.volume.value_m3, s.volume.error_m3
    assert low - err <= v <= high + err, (low, v, high, err)
    # Every witness lies in the solid or within a node of it.
    slack = ndimage.binary_dilation(field.mu["all"] >= 0, np.ones((3, 3, 3), bool))
    assert (~g.contains(slack, pts)).mean() < 0.002


@pytest.mark.slow
def test_no_neighbours_witness_brings_a_node_inside_the_level(ideal, built):
    """Every node inside W but outside the level (mu < 0, or no witness) next to a node
    inside it, solved again from each of its six neighbours' witnesses: fewer than 12 % come
    inside, fewer than 1.5 % by more than a twentieth of the target margin. The least squares
    stop at the best margin of the basin they start in, or short of it; such a node is a
    piece of the constrained workspace missed (paper-built at the sweep's spacing: the
    restarts from neighbours raised its volume by 3 %, 1.4 times its stated error). At this
    spacing, of 315 and 310 such nodes: 18.4 % and 1.6 % before the restarts, 8.1 % and
    0.97 % after."""
    from wscli.sweep import constrained as K

    sim, _, inside = ideal
    hw, field, _ = built
    g = field.grid
    shape = np.array(g.shape)
    mu = field.mu["all"]
    w = field.witness
    have = np.isfinite(w[..., 0])
    centres = g.centres(np.argwhere(np.ones(g.shape, dtype=bool))).reshape(g.shape + (3,))
    within = inside(centres.reshape(-1, 3)).reshape(g.shape)
    near_inside = ndimage.binary_dilation(have & (mu >= 0))
    nodes = np.argwhere(within & near_inside & ~(have & (mu >= 0)))
    assert len(nodes) > 200
    target = K.TARGET_SPACINGS * g.h
    best = np.full(len(nodes), -np.inf)
    for axis, side in ((a, s) for a in range(3) for s in (-1, 1)):
        nb = nodes.copy()
        nb[:, axis] += side
        ok = np.all((nb >= 0) & (nb < shape), axis=1)
        ok[ok] = have[tuple(nb[ok].T)]
        _, value = K._solve(sim, hw, w[tuple(nb[ok].T)], centres[tuple(nodes[ok].T)],
                            hw.kinds, target, K.STEPS)
        best[ok] = np.maximum(best[ok], value)
    assert np.mean(best >= 0.0) < 0.12, (len(nodes), np.sort(best)[-10:])
    assert np.mean(best > 0.05 * target) < 0.015, (len(nodes), np.sort(best)[-10:])
    st = field.stats
    assert 0 <= st["nodes_raised_by_restart"]["all"] <= st["nodes_restarted"]["all"]


@pytest.mark.slow
def test_points_of_the_constrained_solid_have_feasible_witnesses(ideal, built):
    """The other direction: random points inside the constrained mesh are reached by an
    actuator set that clears every constraint (least squares on each point's fibre from the
    nearest node's witness), but for a boundary layer of one node."""
    from wscli.kinematics import fibre
    from wscli.sweep import constrained as K

    sim, ws, inside = ideal
    hw, field, solids = built
    mesh = solids["all"].mesh
    rng = np.random.default_rng(11)
    lo, hi = mesh.bounds
    cand = rng.uniform(lo, hi, (40000, 3))
    g = field.grid
    deep = ndimage.binary_erosion(field.mu["all"] >= 0, np.ones((3, 3, 3), bool))
    pts = cand[g.contains(deep, cand) & inside(cand)][:400]
    assert len(pts) >= 100
    # From the nearest node with a witness (the witnesses are on neighbouring fibres).
    have = np.isfinite(field.witness[..., 0])
    near = ndimage.distance_transform_edt(~have, return_distances=False, return_indices=True)
    idx = g.index(pts)
    nearest = tuple(near[(k, *idx.T)] for k in range(3))
    w = field.witness[nearest]
    q, _, on = fibre.least_squares(sim, w, pts, K.hinge_residual(hw, sim, hw.kinds, 0.01), 30)
    least = K._least(hw, sim, q, hw.kinds)
    ok = on & (least >= -1e-6)
    assert ok.mean() > 0.97, ok.mean()


@pytest.mark.slow
def test_sweep_of_the_built_design_reports_both_workspaces(tmp_path):
    """wscli sweep on configs/paper-built.yaml: report.json's constrained section (volume,
    error, mesh, shrinkage per constraint, binding shares), its mesh file, both pictures and
    the page's words; render redraws both pictures from the folder alone."""
    from wscli.mesh import load

    out = tmp_path / "run"
    r = runner.invoke(app, ["sweep", str(CONFIGS / "paper-built.yaml"), "--voxel", "0.08",
                            "--quiet", "--out", str(out)])
    assert r.exit_code == 0, r.output
    rep = json.loads((out / "report.json").read_text())
    c = rep["constrained"]
    assert c["mesh"] == "constrained_workspace.stl" and c["mesh_watertight"]
    assert 0 < c["volume_m3"] < rep["volume_m3"] and c["volume_error_m3"] > 0
    assert abs(load(out / c["mesh"]).volume - c["volume_m3"]) < 1e-6 * c["volume_m3"]
    assert set(c["shrinkage"]) == {*c["kinds"], "all"}
    for x in c["shrinkage"].values():
        assert set(x) >= {"volume_lost_m3", "fraction"}
        assert abs(x["volume_lost_m3"] - (rep["volume_m3"] - x["volume_m3"])) < 1e-12
    assert abs(sum(c["binding"].values()) - 1.0) < 1e-9
    assert c["binds_first"] in c["kinds"]
    # The share outside the paper envelope (a stage of its own, filled into the section),
    # from the two mesh files the sweep wrote.
    from wscli.analysis.symmetry import manifold

    a, b = (load(out / f) for f in (c["mesh"], "paper_envelope.stl"))
    ma, mb = (manifold(m.vertices, m.faces, "mesh") for m in (a, b))
    assert 0.0 <= c["paper_missed_fraction"] < 0.05
    assert abs(c["paper_missed_fraction"] - (ma - mb).volume() / ma.volume()) < 1e-6
    for png in ("constrained_binding.png", "constrained_actuator_map.png"):
        assert (out / png).stat().st_size > 10_000
    # The tightest at home: the chair box against a leg-1 or leg-3 cylinder, 2 mm to spare,
    # as the margins computed here say.
    sim, hw = _setup(_design())
    home = C.fast_margins(hw, sim.machine, sim.machine.home[None], sim.home)
    t = c["home_tightest"]
    assert t["kind"] == "chair" and t["at"] in ("chair/spr_cylinder_1", "chair/spr_cylinder_3")
    assert abs(t["margin"] - home.least[0]) < 1e-12 and 0 < t["margin"] < 0.005
    page = (out / "report.md").read_text()
    assert "The built machine" in page and "What binds first" in page
    assert "Tightest at home: chair interference" in page
    before = (out / "constrained_binding.png").read_bytes()
    (out / "constrained_binding.png").unlink()
    r = runner.invoke(app, ["render", str(out)])
    assert r.exit_code == 0, r.output
    assert (out / "constrained_binding.png").read_bytes() == before


@pytest.mark.parametrize("kind", [[0, 0, 0, 1, 1, 4, 4, 4, 6], [4, 0, 4, 1, 0], [5]])
def test_least_margin_of_each_kind_is_the_least_of_its_columns(kind):
    """Margins.of_kind against the least of each kind's columns, one by one: kinds in one
    run each (as the kernel lays them out), kinds apart, one column, and no rows."""
    kind = np.array(kind)
    for n in (7, 0):
        values = np.random.default_rng(len(kind)).normal(size=(n, len(kind)))
        values[:2, -1] = np.nan  # (a NaN margin: the least is NaN, as min's)
        got = C.Margins(values, kind, [""] * len(kind)).of_kind()
        assert set(got) == {C.KINDS[k] for k in kind}
        for k in set(kind.tolist()):
            want = np.array([row[kind == k].min() for row in values])  # NaN if one is
            assert np.array_equal(got[C.KINDS[k]], want, equal_nan=True)
