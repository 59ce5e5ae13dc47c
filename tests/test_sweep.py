"""``wscli sweep`` end to end on both bundled designs, at coarse voxels so the suite stays fast."""

import json

import numpy as np
import pytest
from helpers import CONFIGS, DESIGNS, reference
from helpers import SWEEP_VOXEL as H
from scipy.spatial import cKDTree
from typer.testing import CliRunner

from wscli import mesh as M
from wscli import results
from wscli.cli import app
from wscli.config import load_design
from wscli.errors import UsageError
from wscli.pipeline import Settings, stage_names, sweep
from wscli.results import TOP_KEYS
from wscli.sweep import reachable
from wscli.sweep.paper import two_faces


@pytest.fixture(scope="module", params=DESIGNS)
def res(request, swept):
    return request.param, swept[request.param]


def test_report_has_the_keys_scripts_rely_on(res):
    name, r = res
    rep = json.loads(json.dumps(r.report, allow_nan=False))  # plain JSON, no NaN
    assert rep["name"] == name
    assert rep["volume_m3"] > 0 and 0 < rep["volume_error_m3"] < 0.1 * rep["volume_m3"]
    assert len(rep["bbox_min"]) == len(rep["bbox_max"]) == len(rep["centroid"]) == 3
    assert set(rep["timings_s"]) >= {"kinematics", "dense workspace", "paper procedure"}
    assert rep["config"]["name"] == name and rep["version"]


def test_meshes_are_closed_and_agree_with_their_voxels(res):
    _, r = res
    # (Watertight, consistent and of positive volume by construction: mesh.from_field raises
    # otherwise, tests/test_hardening.py.) The mesh's own volume is the reported volume.
    for entry, vol in ((r.report["mesh"], r.report["volume_m3"]),
                       (r.report["paper"]["mesh"], r.report["paper"]["volume_m3"])):
        assert entry["agrees_with_reported"] and entry["volume_m3"] == pytest.approx(vol)
        # The sub-voxel surface lies inside the voxel solid it refines (whose boundary
        # stands up to a voxel outside the samples).
        assert entry["volume_m3"] < entry["voxel_solid_m3"]
    mesh = r.workspace.surface.mesh
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.is_volume


def test_dense_samples_come_from_poses_with_tiny_residuals(res, sims):
    name, r = res
    o2, q = reachable.image_points(r.workspace, 20_000, seed=3)
    fk = sims[name].fk(q)
    assert fk.assembled.all()
    assert np.nanmax(np.fmax(fk.outer.residual, fk.inner.residual)) < 1e-9
    assert np.abs(fk.o2 - o2).max() < 1e-9
    # and every sample lies in the solid it built
    assert r.workspace.grid.contains(r.workspace.solid, o2).all()


def test_symmetric_design_gives_a_symmetric_workspace(res):
    _, r = res
    lo, hi, c = (np.array(r.report[k]) for k in ("bbox_min", "bbox_max", "centroid"))
    assert abs(lo[0] + hi[0]) <= H  # mirror x -> -x
    assert np.all(np.abs(c[:2]) <= H)  # centroid on the z axis


def test_no_random_interior_sample_falls_outside(res):
    _, r = res
    ic = r.report["dense"]["interior_check"]
    assert ic["assembled"] > 0.5 * ic["samples"] and ic["outside_shell"] == 0


def test_paper_procedure_counts(res, sims):
    name, r = res
    p = r.report["paper"]
    assert p["two_faces"] == reference("paper")["section_7"]["two_faces"]
    # 7 theta values and 11 r values per axis: 3 x 49 + 9 x 77 + 3 x 121 points per corner set.
    assert p["points"] == 16 * (3 * 49 + 9 * 77 + 3 * 121)
    direct = sims[name].fk(r.paper.points.q)
    assert p["not_assembled"] == int((~direct.assembled).sum())
    assert p["max_residual_m"] < 1e-9


def test_paper_design_assembles_everywhere_and_the_paper_method_is_close(swept):
    rep = swept["paper"].report
    assert rep["assembled_fraction"]["outer"] == 1.0 and rep["paper"]["not_assembled"] == 0
    assert rep["paper_missed_fraction"] < 0.05
    d = rep["paper"]["comparison"]["distance_dense_boundary_to_paper_surfaces_m"]
    assert d["within_two_voxels"] > 0.95


def test_long_links_loses_part_of_the_box_and_its_fold_bounds_the_workspace(swept):
    r = swept["long-links"]
    rep = r.report
    af = rep["assembled_fraction"]
    assert 0.4 < af["outer"] < 0.8 and af["outer_corners_not_assembled"]
    assert rep["paper"]["not_assembled"] > 0
    assert rep["paper_missed_fraction"] > 0.3  # the paper's 2-faces miss the fold's images
    outer = r.workspace.outer
    assert rep["dense"]["outer_samples"]["fold_samples"] == outer.on_fold.sum() > 100
    # The images of the fold reach the boundary: many mesh vertices lie next to them.
    rng = np.random.default_rng(0)
    a = rng.choice(np.flatnonzero(outer.on_fold), 3000)
    b = rng.integers(0, len(r.workspace.inner.q), 3000)
    fold_images = (outer.o[a][:, None] + np.einsum("aij,bj->abi", outer.R[a],
                                                     r.workspace.inner.o[b[:200]])).reshape(-1, 3)
    mesh = M.from_solid(r.workspace.solid, r.workspace.grid)
    d, _ = cKDTree(fold_images).query(mesh.vertices)
    assert np.mean(d < 2 * H) > 0.05


def test_volume_converges_within_its_error_estimate(swept, sims):
    cfg = load_design(CONFIGS / "paper.yaml").sweep
    density = reachable.Density(cfg.point_spacing_voxels, cfg.pose_spacing_voxels)
    coarse = reachable.compute(sims["paper"], 0.05, density, cfg.interior_samples,
                               cfg.seed).volume
    fine = swept["paper"].report
    change = abs(coarse.value_m3 - fine["volume_m3"])
    assert change <= coarse.error_m3
    assert fine["volume_error_m3"] < coarse.error_m3


def test_same_config_same_numbers(swept):
    a = sweep(load_design(CONFIGS / "paper.yaml"), "both", H).report
    b = dict(swept["paper"].report)
    for rep in (a, b):
        rep.pop("timings_s")
    assert json.dumps(a) == json.dumps(b)  # the same numbers, in the same order


def test_box_face_lattice_and_two_faces():
    q, faces = two_faces(np.zeros(6), np.ones(6), np.full(6, 0.5))
    assert len(faces) == 240 and len(q) == 240 * 9
    for f in faces[:20]:
        block = q[f.start:f.start + 9]
        fixed = [k for k in range(6) if k not in f.swept]
        assert np.all(block[:, fixed] == np.array(f.fixed, dtype=float))


# -- files, export and the command line --------------------------------------------------

runner = CliRunner()


_MAPS = ["singularity_conditioning.png", "singularity_type_1.png", "singularity_type_2.png",
         "singularity_coupling.png", "actuator_map.png", "mechanism_home.png", "sections.png",
         "actuator_loads.png", "envelope.png"]
PICTURES_OF = {"both": ["workspace_views.png", "paper_envelope_views.png", *_MAPS,
                        "capability.png", "orientation_workspace.png"],
               "paper": ["paper_envelope_views.png", *_MAPS]}


@pytest.mark.slow
def test_cli_sweep_writes_a_complete_folder(tmp_path):
    out = tmp_path / "run"
    r = runner.invoke(app, ["sweep", str(CONFIGS / "paper.yaml"), "--voxel", "0.06",
                            "--quiet", "--out", str(out)])
    assert r.exit_code == 0, r.output
    names = {p.name for p in out.iterdir()}
    rep = json.loads((out / "report.json").read_text())
    solids = {x["mesh"] for key in ("tilt_limited", "dexterous", "constant_orientation")
              for x in rep[key] if x["mesh"]}
    assert names == {"report.json", "workspace.stl", "workspace.ply", "workspace_points.ply",
                     "paper_envelope.stl", "paper_points.ply", "grids.npz", "maps.npz",
                     "report.md", *PICTURES_OF["both"], *solids}
    assert list(rep)[:len(TOP_KEYS)] == list(TOP_KEYS)
    assert "dense workspace volume" in r.stdout
    stl = M.load(out / "workspace.stl")
    assert stl.is_watertight and abs(stl.volume - rep["mesh"]["volume_m3"]) < 1e-6 * stl.volume
    # A re-run replaces the folder's files; no staging folder is left behind.
    r = runner.invoke(app, ["sweep", str(CONFIGS / "paper.yaml"), "--voxel", "0.06",
                            "--method", "paper", "--quiet", "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert {p.name for p in out.iterdir()} == {"report.json", "paper_envelope.stl",
                                               "paper_points.ply", "grids.npz", "maps.npz",
                                               "report.md", *PICTURES_OF["paper"]}
    assert json.loads((out / "report.json").read_text())["volume_m3"] is None
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


@pytest.mark.parametrize("fmt,ascii_", [("stl", False), ("stl", True), ("ply", False),
                                        ("ply", True), ("obj", False), ("glb", False)])
def test_export_reloads_to_the_same_volume(tmp_path, swept, fmt, ascii_):
    src = tmp_path / "workspace.stl"
    src.write_bytes(swept["paper"].files["workspace.stl"])
    dst = tmp_path / f"copy.{fmt}"
    args = ["export", str(src), "--format", fmt, "--out", str(dst)] + (["--ascii"] if ascii_
                                                                       else [])
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    a, b = M.load(src), M.load(dst)  # (export itself refuses a copy that is not closed)
    assert abs(a.volume - b.volume) <= 1e-6 * a.volume


def test_export_refuses_bad_values(tmp_path):
    r = runner.invoke(app, ["export", str(tmp_path / "missing.stl")])
    assert r.exit_code == 2 and "no such file" in r.output
    (tmp_path / "m.stl").write_text("not a mesh")
    r = runner.invoke(app, ["export", str(tmp_path / "m.stl"), "--format", "fbx"])
    assert r.exit_code == 2 and "--format" in r.output


def test_sweep_refuses_a_foreign_folder_and_bad_values(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    r = runner.invoke(app, ["sweep", "--out", str(tmp_path), "--quiet"])
    assert r.exit_code == 2 and "holds no wscli result" in r.output
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]
    for args in (["--method", "fast"], ["--voxel", "-1"], ["--voxel", "0"]):
        r = runner.invoke(app, ["sweep", "--quiet", "--out", str(tmp_path / "x"), *args])
        assert r.exit_code == 2 and r.output.count("\n") == 1, r.output


def test_a_bad_flag_is_named_before_the_design_is_read(tmp_path):
    for args, flag in ((["--method", "fast"], "--method"), (["--voxel", "-1"], "--voxel")):
        r = runner.invoke(app, ["sweep", str(tmp_path / "missing.yaml"), "--quiet", *args])
        assert r.exit_code == 2 and r.stderr.startswith(f"error: {flag}:"), r.output


def test_a_failed_write_keeps_the_previous_result(tmp_path, monkeypatch):
    out = tmp_path / "res"
    results.write_folder(out, {"a.txt": b"old"}, {"name": "old"})
    calls = []

    def failing(path, data):
        calls.append(path)
        if len(calls) == 2:
            raise OSError("disk full")
        path.write_bytes(data)

    monkeypatch.setattr(results, "_write", failing)
    with pytest.raises(OSError):
        results.write_folder(out, {"a.txt": b"new", "b.txt": b"new"}, {"name": "new"})
    assert (out / "a.txt").read_bytes() == b"old"
    assert json.loads((out / "report.json").read_text()) == {"name": "old"}
    assert [p.name for p in tmp_path.iterdir()] == ["res"]


def test_check_target_messages(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(UsageError, match="not a folder"):
        results.check_target(f)


def test_inner_sub_workspace_volume_within_its_error_of_the_exact_integral(sims):
    """The inner map r -> p is regular on the r box (its Jacobian determinant keeps one sign),
    so the volume of its image is the integral of |det dp/dr| over the box: Gauss-Legendre
    quadrature of finite-difference Jacobians gives it to many digits."""
    sim = sims["paper"]
    lo, hi = (v[0] for v in sim.machine.r_limits)  # the same on every leg
    x, w = np.polynomial.legendre.leggauss(12)
    g, wg = lo + (hi - lo) * (x + 1) / 2, w * (hi - lo) / 2
    q = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    weight = np.einsum("i,j,k->ijk", wg, wg, wg).ravel()
    eps = 1e-6
    cols = []
    for k in range(3):
        a, b = q.copy(), q.copy()
        a[:, k] += eps
        b[:, k] -= eps
        cols.append((sim.inner_fk(a).o - sim.inner_fk(b).o) / (2 * eps))
    det = np.linalg.det(np.stack(cols, axis=-1))
    assert np.all(det < 0) or np.all(det > 0)
    exact = float((np.abs(det) * weight).sum())
    bw = reachable.box_workspace(sim.bulk_inner_fk, lo, hi)
    assert bw.stats["map_regular"]
    assert abs(bw.volume.value_m3 - exact) <= bw.volume.error_m3, (bw.volume, exact)
    assert bw.volume.error_m3 < 0.1 * exact


def test_a_boundary_sample_takes_one_forward_kinematics_and_keeps_its_own_image(sims,
                                                                               monkeypatch):
    """sample_mechanism on long-links' outer box (cut by a fold): the box surface's lattice
    goes through the forward kinematics once, and the fold search (samples.boundary) does not
    see it again; after the search only the fold's samples are new. Every sample's image and
    rotation are its own (the FK of its actuators)."""
    from wscli.kinematics.simulator import Simulator
    from wscli.sweep import samples

    sim = Simulator(sims["long-links"].machine)
    lo, hi = sim.machine.theta_limits
    calls, inside = [], []
    real = reachable.boundary
    monkeypatch.setattr(reachable, "boundary",
                        lambda *a: inside.append(1) or (real(*a), inside.clear())[0])

    def fk(q):
        calls.append((bool(inside), np.array(q)))
        return sim.bulk_outer_fk(q)

    m = reachable.sample_mechanism(fk, lo, hi, 0.02, 0.5, True, 2)
    surface, _ = samples.box_surface(lo, hi, m.n, 2)
    assert m.on_fold.sum() > 100 and m.lost > 0
    pilot = 4  # pilot_lipschitz: the lattice and its three moved copies
    outside = [q for within, q in calls[pilot:] if not within]
    # The surface, then the fold's points (of which the few that do not assemble are dropped).
    assert len(outside) == 2 and np.array_equal(outside[0], surface)
    fold = m.q[m.on_fold]
    assert len(fold) <= len(outside[1]) < 1.01 * len(fold)
    assert {tuple(r) for r in fold} <= {tuple(r) for r in outside[1]}
    assert not any(len(q) == len(surface) and np.array_equal(q, surface)
                   for within, q in calls if within)
    again = sim.bulk_outer_fk(m.q)
    assert again.assembled.all()
    assert np.array_equal(again.o, m.o) and np.array_equal(again.R, m.R)


def test_the_fold_is_searched_once_and_shared(sims, monkeypatch):
    """The dense workspace and the sub-workspaces search the outer box's fold on the same
    lattice: through the simulator's memo the second caller gets the first one's points (the
    same numbers as its own search), and the search runs once."""
    from wscli.kinematics.simulator import Memo, Simulator
    from wscli.sweep import samples

    sim = Simulator(sims["long-links"].machine)
    lo, hi = sim.machine.theta_limits
    alone = reachable.box_workspace(sim.bulk_outer_fk, lo, hi)
    searched = []
    real = samples.fold_points
    monkeypatch.setattr(samples, "fold_points", lambda *a: searched.append(1) or real(*a))
    first = reachable.sample_mechanism(sim.bulk_outer_fk, lo, hi, 0.01, 0.0, False, 1, sim.memo)
    shared = reachable.box_workspace(sim.bulk_outer_fk, lo, hi, memo=sim.memo)
    assert first.n >= samples.FOLD_LATTICE and shared.samples.n >= samples.FOLD_LATTICE
    assert len(searched) == 1 and first.on_fold.sum() > 100
    assert np.array_equal(shared.samples.q, alone.samples.q)
    assert shared.volume.value_m3 == alone.volume.value_m3
    # Callers of one key being computed wait for it; it is computed once.
    import threading
    import time

    memo, calls = Memo(), []
    threads = [threading.Thread(target=memo.get, args=("k", lambda: calls.append(1) or
                                                        time.sleep(0.05)))
               for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert calls == [1]


def test_the_two_methods_agree_where_the_paper_procedure_finds_the_boundary(swept):
    """Paper design: the paper envelope and the dense workspace are the same solid (the
    paper's surfaces bound it here), up to the chords of its coarse triangles: each has less
    than 2 % outside the other, their volumes agree within the two stated errors, and the
    booleans' parts add up (|P| = |D| - |D minus P| + |P minus D|)."""
    rep = swept["paper"].report
    p, c = rep["paper"], rep["paper"]["comparison"]
    assert c["paper_envelope_outside_dense_fraction"] < 0.02
    assert rep["paper_missed_fraction"] < 0.02
    assert abs(p["volume_m3"] - rep["volume_m3"]) <= p["volume_error_m3"] + rep["volume_error_m3"]
    parts = rep["volume_m3"] - c["dense_outside_paper_m3"] + c["paper_outside_dense_m3"]
    assert parts == pytest.approx(p["volume_m3"], rel=1e-6)
    assert p["surfaces_close"]


def test_stage_names_are_the_stages_the_sweep_times(swept):
    design = load_design(CONFIGS / "paper.yaml")
    assert stage_names(Settings(design))[:-1] == list(swept["paper"].report["timings_s"])
    assert stage_names(Settings(design, "paper")) == [
        "kinematics", "compiling kernels", "assembly", "motion envelope", "home motions",
        "paper procedure", "sub-workspaces",
        "symmetry", "singularity maps", "actuator loads", "pictures", "writing files"]


def test_a_stage_must_come_after_what_it_needs():
    """Registering a stage whose inputs no earlier stage makes fails at once, by name."""
    from wscli import pipeline

    def orphan(settings, tell, nonexistent):
        return None

    with pytest.raises(TypeError, match="nonexistent"):
        pipeline.stage("orphan")(orphan)
    assert "orphan" not in [s.name for s in pipeline.STAGES]


def test_mesh_vertices_lie_on_the_true_boundary(res, sims):
    """Bisection along the vertex normals with a membership test independent of the sweep
    (benchmarks/boundary.py: a bound-constrained search for actuators that reach the point):
    the sub-voxel surface is a small fraction of a voxel from the true boundary."""
    import sys

    sys.path.insert(0, str(CONFIGS.parent / "benchmarks"))
    from boundary import boundary_distances

    name, r = res
    d = boundary_distances(sims[name], r.workspace.surface.mesh, H, count=60, seed=1)
    assert d["crossing_found"] >= 0.8 * d["vertices"]
    # 6 mm at the tests' coarse 4 cm voxel and sampling (benchmarks/sweep.py: 0.1-0.3 mm at
    # the default 2 cm, where the target is 2 mm).
    assert d["median_m"] < 0.15 * H


def test_a_last_stage_fills_the_tail_and_the_forking_stage_waits_for_it(monkeypatch):
    """The scheduler, on stand-in stages: a ``last`` stage starts only once at most one other
    non-forking stage waits (here the report), beside the long stage still running, and the
    forking stage after it. The long stage waits for the last one to start: were the last
    one held back until the long one ended, the long one would time out."""
    import threading

    from wscli import pipeline
    from wscli.pipeline import Contents, Stage

    started: list[str] = []
    warm_started, warm_done = threading.Event(), threading.Event()

    def fn(name, body=lambda: None):
        def run(settings, tell, **inputs):
            started.append(name)
            return body()
        return run

    def long_stage():
        assert warm_started.wait(20.0), "the last stage did not start beside the long one"

    def warm():
        assert set(started) == {"head", "long", "short", "warm"}, started
        warm_started.set()
        warm_done.set()

    def pictures():
        assert warm_done.is_set()
        return pipeline.Pictures({})

    def s(name, f, needs=(), wants=(), **flags):
        return Stage(name, name, f, tuple(needs), tuple(wants), lambda _: True, True, **flags)

    stages = [s("head", fn("head")), s("long", fn("long", long_stage), ["head"]),
              s("short", fn("short"), ["head"]),
              s("report", fn("report", lambda: Contents({}, {})), ["long", "short"]),
              s("warm", fn("warm", warm), last=True),
              s("pictures", fn("pictures", pictures), ["report"], ["warm"], forks=True)]
    monkeypatch.setattr(pipeline, "plan", lambda settings: stages)
    monkeypatch.setattr(pipeline, "markdown", lambda report, pictures: "")
    sweep(load_design(CONFIGS / "paper.yaml"), threads=2)
    assert started == ["head", "long", "short", "warm", "report", "pictures"]


def test_a_sweep_keeps_what_lived_before_it_from_the_collector_and_gives_it_back(monkeypatch):
    """On stand-in stages: while a sweep runs, what lived before it is frozen out of the
    cyclic collector's reach (gc.freeze), a forking stage's own freeze and unfreeze
    (wscli.forked) do not undo that, and the sweep unfreezes everything when it ends. Out of
    a sweep, forked.run leaves nothing frozen."""
    import gc

    from wscli import forked, pipeline
    from wscli.pipeline import Contents, Stage

    seen = {}

    def probe(settings, tell):
        seen["during"] = gc.get_freeze_count()

    def report(settings, tell, probe):
        return Contents({}, {})

    def pictures(settings, tell, report):
        assert forked.run([(len, ([1],)), (len, ([1, 2],))], 2) == [1, 2]
        seen["after_fork"] = gc.get_freeze_count()
        return pipeline.Pictures({})

    def s(name, f, needs=(), **flags):
        return Stage(name, name, f, tuple(needs), (), lambda _: True, True, **flags)

    stages = [s("probe", probe), s("report", report, ["probe"]),
              s("pictures", pictures, ["report"], forks=True)]
    monkeypatch.setattr(pipeline, "plan", lambda settings: stages)
    monkeypatch.setattr(pipeline, "markdown", lambda report, pictures: "")
    gc.unfreeze()
    sweep(load_design(CONFIGS / "paper.yaml"), threads=2)
    assert seen["during"] > 1000  # the imported modules at least
    assert seen["after_fork"] >= seen["during"]
    assert gc.get_freeze_count() == 0
    assert forked.run([(len, ([1],)), (len, ([1, 2],))], 2) == [1, 2]
    assert gc.get_freeze_count() == 0


def test_stages_side_by_side_change_no_number(swept):
    """Stages run two at a time as their inputs appear; run one after another, in
    registration order, the sweep writes the same report and files."""
    from wscli import pipeline

    assert pipeline.THREADS > 1
    serial = sweep(load_design(CONFIGS / "paper.yaml"), "both", H, threads=1)
    both = swept["paper"]
    strip = lambda rep: json.dumps({k: v for k, v in rep.items() if k != "timings_s"},  # noqa: E731
                                   sort_keys=True, default=str)
    assert strip(serial.report) == strip(both.report)
    assert list(serial.report["timings_s"]) == list(both.report["timings_s"])
    for name, data in serial.files.items():
        if not name.endswith((".md", ".png")):
            assert data == both.files[name], name
