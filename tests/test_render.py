"""Pictures, ``wscli render`` and ``wscli report``, and the analysis parts of the sweep report."""

import io
import re
from pathlib import Path
from types import SimpleNamespace

import matplotlib.image as mpimg
import numpy as np
import pytest
import trimesh
from helpers import DESIGNS, SWEEP_VOXEL
from scipy.spatial import cKDTree
from typer.testing import CliRunner

from wscli import render as drawing
from wscli import results
from wscli.analysis import maps as MP
from wscli.analysis import symmetry as SY
from wscli.cli import app
from wscli.report import summary
from wscli.results import REPORT_MD
from wscli.sweep.samples import levels

PICTURES = ["workspace_views.png", "paper_envelope_views.png", "sections.png",
            "singularity_conditioning.png", "singularity_type_1.png", "singularity_type_2.png",
            "singularity_coupling.png", "actuator_map.png", "mechanism_home.png",
            "actuator_loads.png",  # both bundled designs have a dynamics section
            "envelope.png", "capability.png", "orientation_workspace.png"]


def _image(data: bytes) -> np.ndarray:
    return mpimg.imread(io.BytesIO(data), format="png")


def _not_blank(img: np.ndarray) -> None:
    rgb = img[..., :3]
    assert np.mean(np.any(rgb < 0.9, axis=-1)) > 0.05  # more than 5 % of pixels drawn on
    q = (rgb * 255).astype(np.int64)
    assert len(np.unique(q[..., 0] * 65536 + q[..., 1] * 256 + q[..., 2])) > 50  # colours


@pytest.fixture(scope="module")
def folders(tmp_path_factory, swept):
    out = {}
    for name in DESIGNS:
        path = tmp_path_factory.mktemp(name) / "run"
        results.write_folder(path, swept[name].files, swept[name].report)
        out[name] = path
    return out


@pytest.mark.parametrize("name", DESIGNS)
def test_sweep_writes_every_picture_readable_and_not_blank(swept, name):
    files = swept[name].files
    for pic in PICTURES:
        img = _image(files[pic])
        assert img.shape[0] >= 300 and img.shape[1] >= 300
        _not_blank(img)


def test_render_redraws_from_the_folder_at_the_asked_size(folders):
    run = folders["paper"]
    result = CliRunner().invoke(app, ["render", str(run), "--views", "top", "--dpi", "60"])
    assert result.exit_code == 0, result.output
    one = _image((run / "workspace_views.png").read_bytes())
    assert one.shape[:2] == (round(5.2 * 60), round(6.0 * 60))  # one view: 6 x 5.2 in
    _not_blank(one)
    # Every picture scales with the dpi (the same figure drawn at twice the resolution).
    lo = drawing.render_folder(run, ["iso", "front"], 50)
    hi = drawing.render_folder(run, ["iso", "front"], 100)
    assert set(lo) == set(hi) == set(PICTURES)
    for pic in PICTURES:
        a, b = _image(lo[pic]).shape, _image(hi[pic]).shape
        assert abs(b[0] - 2 * a[0]) <= 2 and abs(b[1] - 2 * a[1]) <= 2, pic


def test_render_and_report_refuse_what_is_not_a_result(tmp_path, folders):
    runner = CliRunner()
    for args in (["render", str(tmp_path)], ["report", str(tmp_path)],
                 ["render", str(folders["paper"]), "--views", "top,back"],
                 ["render", str(folders["paper"]), "--dpi", "5"]):
        result = runner.invoke(app, args)
        assert result.exit_code == 2, args
        assert result.output.count("\n") == 1 and result.output.startswith("error: ")
    (tmp_path / "report.json").write_text("{not json")
    result = runner.invoke(app, ["report", str(tmp_path)])
    assert result.exit_code == 2 and "not valid JSON" in result.output


@pytest.mark.parametrize("name", DESIGNS)
def test_report_md_links_existing_pictures_and_states_the_numbers(folders, swept, name):
    run = folders[name]
    (run / REPORT_MD).unlink()
    result = CliRunner().invoke(app, ["report", str(run)])
    assert result.exit_code == 0, result.output
    text = (run / REPORT_MD).read_text()
    assert text == swept[name].files[REPORT_MD].decode()  # the sweep's page, redone
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert set(links) == set(PICTURES)
    assert all((run / f).is_file() for f in links)
    rep = swept[name].report
    for section in ("## Reading", "## Design", "## Workspace", "## Symmetry", "## Singularity"):
        assert section in text
    assert f"{rep['volume_m3']:.4f} +- {rep['volume_error_m3']:.4f}" in text
    gci = rep["singularity"]["task_space"]["global_conditioning_index"]
    assert format(gci, ".4g") in text


def test_report_reading_names_the_fold_and_the_paper_shortfall(swept):
    paper = swept["paper"].files[REPORT_MD].decode()
    ll = swept["long-links"].files[REPORT_MD].decode()
    assert "whole actuator box assembles" in paper and "finds this design's boundary" in paper
    assert "A fold cuts the outer actuator box" in ll and "misses part of the workspace" in ll


def test_degenerate_orientation_gets_a_picture_that_says_why(sims, swept):
    sim = sims["paper"]
    task = MP.task_maps(sim, (0.0, 0.0, 0.0), sim.machine.e2, 21, 2, 11)
    act = MP.actuator_maps(sim, 21, 1, sim.machine.e2)
    arrays = results.decode_npz(results.encode_npz(MP.to_arrays(task, act, MP.home_joints(sim))))
    pics = drawing.pictures(swept["paper"].report, {}, {}, arrays, dpi=50)
    assert "singularity_maps.png" in pics and "singularity_conditioning.png" not in pics
    _not_blank(_image(pics["actuator_map.png"]))


def test_decimation_is_for_drawing_only(swept):
    mesh = trimesh.load(io.BytesIO(swept["long-links"].files["workspace.stl"]), file_type="stl")
    V, F = drawing.decimate(np.asarray(mesh.vertices), np.asarray(mesh.faces), 5000)
    assert len(F) < 0.5 * len(mesh.faces) and len(F) < 8000
    assert np.abs(V.min(axis=0) - mesh.bounds[0]).max() < 4 * SWEEP_VOXEL
    assert np.abs(V.max(axis=0) - mesh.bounds[1]).max() < 4 * SWEEP_VOXEL
    # The measured mesh is untouched.
    assert swept["long-links"].report["mesh"]["faces"] == len(mesh.faces)


def test_decimation_reaches_its_target_and_keeps_a_thin_plate_two_sheets():
    # A cube turned 45 deg about z: its sides face between x and y, where (with the normals a
    # mesh has, a little noisy) each vertex's own main axis alternates between neighbours.
    # Clustering split by that axis kept 8 times the target; by the cell's axis about 1.5.
    cube = trimesh.creation.box(extents=(1.0, 1.0, 1.0)).subdivide_to_size(0.01)
    cube = trimesh.Trimesh(cube.vertices, cube.faces)
    cube.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 4, [0, 0, 1]))
    noisy = cube.vertex_normals + 1e-3 * np.random.default_rng(0).standard_normal((len(
        cube.vertices), 3))
    _, F = drawing.decimate(np.asarray(cube.vertices), np.asarray(cube.faces), 5000,
                            normals=noisy)
    assert len(F) < 2 * 5000
    # A plate far thinner than a cell: with normals its top and bottom stay apart (without,
    # they merge into the mid-plane).
    plate = trimesh.creation.box(extents=(1.0, 1.0, 0.004)).subdivide_to_size(0.01)
    plate = trimesh.Trimesh(plate.vertices, plate.faces)
    for normals, apart in ((np.asarray(plate.vertex_normals), True), (None, False)):
        V, _ = drawing.decimate(np.asarray(plate.vertices), np.asarray(plate.faces), 5000,
                                normals=normals)
        inner = np.all(np.abs(V[:, :2]) < 0.45, axis=1)
        assert bool(np.abs(V[inner, 2]).min() > 0.0019) == apart


# -- the analysis parts of report.json -----------------------------------------------------


@pytest.mark.parametrize("name", DESIGNS)
def test_symmetry_of_symmetric_designs_is_near_one_and_scales_with_the_voxel(swept, name):
    sym = swept[name].report["symmetry"]
    for key in ("dense", "paper"):
        s = sym[key]
        # The paper envelope of long-links is ill-posed (most 2-face points do not
        # assemble, its surfaces close only at coarse voxels): only roughly symmetric.
        low = 0.98 if key == "dense" else 0.8
        for t in ("rotate_120", "rotate_240", "mirror_x"):
            assert low < s["mesh_iou"][t] <= 1.0 and 0.8 < s["voxel_iou"][t] <= 1.0
        # The grid is aligned with the mirror plane: the voxel solid is mirror symmetric
        # (the samples are, up to rounding), and so, nearly, is its surface.
        assert s["voxel_iou"]["mirror_x"] > 0.999
        if key == "dense":
            assert s["mesh_iou"]["mirror_x"] > 0.995
        # |A n TA| = |T^-1 A n A|: the 240-deg IoU equals the 120-deg one exactly.
        assert s["mesh_iou"]["rotate_240"] == pytest.approx(s["mesh_iou"]["rotate_120"],
                                                            abs=1e-6)
        assert s["centroid_offset_from_z_axis_m"] < SWEEP_VOXEL
    dense = sym["dense"]
    assert min(dense["voxel_iou_at_2h"].values()) < min(dense["voxel_iou"].values())


@pytest.mark.parametrize("name", DESIGNS)
def test_extreme_points_reach_the_mesh_bounds(swept, name):
    rep = swept[name].report
    lo, hi = np.array(rep["bbox_min"]), np.array(rep["bbox_max"])
    for direction, e in rep["dense"]["extremes"].items():
        p = np.array(e["point"])
        assert np.all(p >= lo - SWEEP_VOXEL) and np.all(p <= hi + SWEEP_VOXEL)
        u = np.array(e["direction"])
        axis = int(np.argmax(np.abs(u)))
        bound = lo[axis] if u[axis] < 0 else hi[axis]
        assert abs(p[axis] - bound) < 2 * SWEEP_VOXEL, direction
        assert all(x in ("min", "max", "inside", "fold") for x in e["theta_at"] + e["r_at"])


@pytest.mark.parametrize("name", DESIGNS)
def test_the_extremes_are_reached_and_say_how_far_past_the_written_mesh(folders, swept, sims,
                                                                        name):
    """Each extreme point is reached (FK of its actuators puts o2 there, on the home branch)
    and its beyond_mesh_m is its reach past workspace.stl along its direction, as a CAD user
    measures the file: the surface stops short at sharp rims, by less than two voxels here.
    The report says so where any point is more than MESH_SHORT_M past."""
    from wscli.report import MESH_SHORT_M

    rep = swept[name].report
    stl = results.read_folder(folders[name]).meshes["workspace"]
    for e in rep["dense"]["extremes"].values():
        u = np.array(e["direction"])
        assert abs(e["beyond_mesh_m"] - (np.dot(e["point"], u) - (stl.vertices @ u).max())) < 1e-6
        assert e["beyond_mesh_m"] < 2 * SWEEP_VOXEL
        q = np.r_[np.deg2rad(e["theta_deg"]), e["r"]]
        fk = sims[name].fk(q[None])
        assert fk.assembled[0] and np.allclose(fk.o2[0], e["point"], atol=1e-9)
    far = max(e["beyond_mesh_m"] for e in rep["dense"]["extremes"].values()) > MESH_SHORT_M
    md = swept[name].files[REPORT_MD].decode()
    assert ("The mesh falls short of the reach" in md) == far
    lines = summary(rep, Path("out"), [])
    assert any(line.startswith("  extreme points beyond the mesh") for line in lines) == far


def test_extreme_points_are_the_best_of_all_pairs():
    """extreme_points prunes the pairs by a bound, in blocks of rows: its extremes are those
    of every pair, by brute force, on samples spread over several blocks."""
    from scipy.spatial.transform import Rotation

    from wscli.analysis import extremes as EX
    from wscli.config import load_design
    from wscli.geometry import Machine

    rng = np.random.default_rng(5)
    n_out = 7 * EX._ROWS + 3
    idx = rng.integers(-8, 9, (600, 3))
    inner = SimpleNamespace(o=0.1 * idx + 0.003 * rng.standard_normal((600, 3)),
                            q=rng.uniform(0.5, 0.7, (600, 3)), level=levels(idx))
    outer = SimpleNamespace(o=rng.standard_normal((n_out, 3)),
                            R=Rotation.random(n_out, random_state=6).as_matrix(),
                            q=rng.uniform(-0.5, 0.5, (n_out, 3)),
                            on_fold=np.zeros(n_out, dtype=bool))
    found = EX.extreme_points(SimpleNamespace(outer=outer, inner=inner),
                              Machine.from_design(load_design()))
    for e in found.values():
        u = np.array(e["direction"])
        best = (outer.o @ u)[:, None] + np.einsum("nji,j,bi->nb", outer.R, u, inner.o)
        assert np.dot(e["point"], u) == pytest.approx(best.max(), abs=1e-12)


def test_singularity_section_of_the_report(swept):
    for name in DESIGNS:
        s = swept[name].report["singularity"]
        t = s["task_space"]
        assert t["degenerate"] is None
        assert 0 < t["conditioning_min"] <= t["global_conditioning_index"] <= 1
        assert t["status_counts"]["reachable"] == t["grid_points_reachable"] > 0
        assert len(t["slices"]) == 7 and all(sl["reachable_points"] > 0 for sl in t["slices"])
        lo, hi = np.array(t["reachable_min"]), np.array(t["reachable_max"])
        assert np.all(np.array(t["extent_min"]) < lo) and np.all(hi < np.array(t["extent_max"]))
        home = t["indicators_at_home"]  # the level home: a coupling singularity only
        assert home["coupling"] < 1e-9 and home["type_1"] > 0.3 and home["type_2"] > 0.1
    assert swept["paper"].report["singularity"]["actuator_space"][
        "assembled_fraction_of_slices"] == 1.0
    assert swept["long-links"].report["singularity"]["actuator_space"][
        "fold_closeness_min"] < 0.05


@pytest.mark.parametrize("name", DESIGNS)
def test_paper_points_map_onto_themselves(swept, name):
    """The 2-faces are permuted by the design's symmetries, so the assembled paper points are
    a symmetric set (to FK precision): any asymmetry of the envelope is the voxel grid's."""
    pp = swept[name].paper.points
    p = pp.o2[pp.assembled]
    tree = cKDTree(p)
    for T in SY.TRANSFORMS.values():
        assert tree.query(p @ T.T)[0].max() < 1e-6


def test_every_picture_cost_names_a_drawing_function():
    """The costs that order the pictures are keyed by function name: a renamed function would
    silently fall back to the default cost."""
    for name in drawing._COST:
        assert callable(getattr(drawing, name, None)), name


def test_the_singularity_maps_sharing_a_figure_draw_what_a_figure_of_their_own_draws(folders):
    """The four indicators' pictures are drawn in turn on one figure, changing its images,
    colour scale and titles, each drawing only those over the rest drawn once: each must be
    what its own figure, drawn whole and alone, shows (the last one's and the first one's
    scales and titles left nothing behind), pixel for pixel and byte for byte."""
    folder = results.read_folder(folders["paper"])
    names = [str(ind) for ind in folder.maps["indicators"]]
    shared = drawing.singularity_maps(folder.maps, names, folder.report, dpi=40)
    for name in names:
        alone = drawing.singularity_maps(folder.maps, [name], folder.report, dpi=40,
                                         redraw_all=True)
        key = results.singularity_map(name)
        assert np.array_equal(_image(shared[key]), _image(alone[key])), name
        assert shared[key] == alone[key], name
    assert len({shared[results.singularity_map(n)] for n in names}) == len(names)


def test_the_paper_envelope_title_says_where_its_surfaces_are_open():
    """Where a fold cuts the actuator box, some of the paper's two-face points do not
    assemble and its envelope has holes there: the title of its pictures says how many;
    where every point assembles (the paper design), it is the one line it was."""
    from wscli.render import paper_envelope_title

    report = {"name": "d", "paper": {"volume_m3": 0.9593535, "volume_error_m3": 0.1288846,
                                     "points": 19248, "not_assembled": 12924}}
    title = paper_envelope_title(report)
    assert title.splitlines() == [
        "d: paper-method envelope, volume 0.9594 +- 0.1289 m^3",
        "12,924 of its 19,248 two-face points do not assemble (a fold cuts the actuator box): "
        "its surfaces are open there"]
    report["paper"]["not_assembled"] = 0
    assert "\n" not in paper_envelope_title(report)


def test_the_mechanism_picture_cuts_and_projects_the_sub_voxel_mesh(folders, monkeypatch):
    """With the workspace mesh the section drawn is the mesh's own cut through the z axis
    (not the voxel layer's stairs) and the silhouette covers the mesh's projection; without
    it, the voxel solid's contours are drawn."""
    folder = results.read_folder(folders["paper"])
    mesh = folder.meshes["workspace"]
    figures = []
    monkeypatch.setattr(drawing, "_png", lambda fig, dpi, close=True: figures.append(fig))
    drawing.mechanism(folder.maps, folder.grids, folder.report, 50, mesh)
    drawing.mechanism(folder.maps, folder.grids, folder.report, 50)
    with_mesh, voxels = figures
    for ax, depth_axis in zip(with_mesh.axes[:2], (1, 0), strict=True):
        a, b = (0, 2) if depth_axis == 1 else (1, 2)
        loops = drawing.mesh_section(mesh, depth_axis, 0.0)
        assert loops
        drawn = [line.get_xydata() for line in ax.get_lines()]
        for loop in loops:
            assert any(len(d) == len(loop) + 1 and np.allclose(d[:-1], loop) for d in drawn)
        (fill,) = [c for c in ax.collections if isinstance(c, drawing.PolyCollection)]
        # The projected faces reach the mesh's extent in the view's plane (to the clustering).
        box = np.concatenate([p.vertices for p in fill.get_paths()])
        extent = np.ptp(mesh.vertices[:, [a, b]], axis=0)
        assert np.allclose(np.ptp(box, axis=0), extent, rtol=0.03)
    for ax in voxels.axes[:2]:
        assert not [c for c in ax.collections if isinstance(c, drawing.PolyCollection)]
