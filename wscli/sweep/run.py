"""``wscli sweep``: both workspace methods, their meshes and measures, and the result folder.

Stages, each timed: kinematics (home branches), paper (Section 7 points and envelope), dense
(the true workspace), sub-workspaces (o1 over theta; o2 in {n20} over r), meshes, comparison
of the two methods, files. Everything goes into one report dictionary (``report.json``).
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull, cKDTree

from wscli import __version__
from wscli import mesh as M
from wscli.analysis import maps as MP
from wscli.analysis import symmetry as SY
from wscli.config import Design
from wscli.errors import WscliError
from wscli.geometry import Machine
from wscli.kinematics.ik import REACHABLE
from wscli.kinematics.simulator import Simulator
from wscli.report import REPORT_MD, markdown
from wscli.results import npz_bytes
from wscli.sweep import dense as D
from wscli.sweep import paper as P
from wscli.sweep import samples as S
from wscli.sweep import voxels as V

METHODS = ("both", "paper", "dense")
#: Lattice points per axis for the assembled fractions of the actuator boxes.
ASSEMBLY_LATTICE = 41
#: The ``report.json`` keys scripts rely on (issue 3); everything else is extra.
TOP_KEYS = ("name", "volume_m3", "volume_error_m3", "mesh", "paper", "paper_missed_fraction",
            "assembled_fraction", "bbox_min", "bbox_max", "centroid", "timings_s")


@dataclass
class Result:
    """What a sweep produced: the report and the files' contents by name."""

    report: dict
    files: dict[str, bytes] = field(default_factory=dict)
    dense: D.Dense | None = None
    paper: P.PaperPoints | None = None
    envelope: P.Envelope | None = None


class Stages:
    """Times named stages and tells ``progress`` (description) as they start."""

    def __init__(self, progress: Callable[[str], None]):
        self.progress = progress
        self.timings: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str) -> Iterator[Callable[[str], None]]:
        self.progress(name)
        start = time.perf_counter()
        try:
            yield lambda detail: self.progress(f"{name}: {detail}")
        finally:
            self.timings[name] = round(time.perf_counter() - start, 3)


def _vec(v) -> list[float]:
    return [float(x) for x in v]


def assembled_fraction(sim: Simulator) -> dict:
    """Share of each actuator box (a lattice) that assembles on the home branch."""
    m = sim.machine
    out = {"lattice_per_axis": ASSEMBLY_LATTICE}
    for name, fk, (lo, hi) in (("outer", sim.bulk_outer_fk, m.theta_limits),
                               ("inner", sim.bulk_inner_fk, m.r_limits)):
        out[name] = float(fk(S.lattice(lo, hi, ASSEMBLY_LATTICE)).assembled.mean())
        corners = np.array([[lo if (c >> k) & 1 == 0 else hi for k in range(3)]
                            for c in range(8)])
        ok = fk(corners).assembled
        scale = np.rad2deg if name == "outer" else (lambda x: x)
        key = "theta_deg" if name == "outer" else "r"
        out[f"{name}_corners_not_assembled"] = [
            {key: [round(float(v), 6) for v in scale(c)]} for c in corners[~ok]]
    out["box"] = out["outer"] * out["inner"]
    return out


def _volume_dict(vol: V.Volume) -> dict:
    d = vol.as_dict()
    d["relative_error"] = vol.error_m3 / vol.value_m3 if vol.value_m3 else None
    return d


def _mesh_entry(mesh, solid: np.ndarray, grid: V.Grid) -> dict:
    d = M.describe(mesh)
    voxel = float(solid.sum()) * grid.h**3
    d["voxel_volume_m3"] = voxel
    d["voxel_m"] = grid.h
    # Marching cubes at level 0.5 cuts the corners of the voxel staircase: the mesh volume is a
    # little below the voxel count, by at most about 0.25 x area x h.
    d["mesh_minus_voxel_m3"] = d["volume_m3"] - voxel
    d["agreement_bound_m3"] = 0.25 * d["area_m2"] * grid.h
    d["agrees_with_voxels"] = bool(abs(d["volume_m3"] - voxel) <= d["agreement_bound_m3"])
    return d


class VoxelTooSmall(WscliError):
    """The voxel size would need more memory than the machine has."""

    exit_code = 2


#: Bytes per voxel of the dense grid at the peak of a sweep: hit masks (3), labels of the
#: fill (4), its mask (1), the distance transform with its feature indices (8 + 12), its
#: float32 copy (4), one point per shell voxel of the paper surfaces (12), with some slack.
BYTES_PER_VOXEL = 48
#: Share of the available memory a sweep may plan to use.
MEMORY_SHARE = 0.8


def available_memory() -> int:
    """Bytes of memory available to a new allocation (MemAvailable on Linux)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def check_memory(sim: Simulator, h: float, available: int | None = None) -> dict:
    """Estimate the voxel grid's memory before allocating it; raise VoxelTooSmall if it would
    not fit, naming the estimate and the smallest voxel that fits."""
    m = sim.machine
    qt, _ = S.box_surface(*m.theta_limits, 9)
    qr, _ = S.box_surface(*m.r_limits, 9)
    outer, inner = sim.bulk_outer_fk(qt), sim.bulk_inner_fk(qr)
    lo, hi = V.pair_bounds(outer.o[outer.assembled], outer.R[outer.assembled],
                           inner.o[inner.assembled])
    extent = (hi - lo) * 1.1  # the coarse lattice under-reaches the true bounds a little
    voxels = float(np.prod(np.ceil(extent / h) + 8))
    need = voxels * BYTES_PER_VOXEL
    have = available if available is not None else available_memory()
    if need > MEMORY_SHARE * have:
        smallest = float(np.cbrt(np.prod(extent) * BYTES_PER_VOXEL / (MEMORY_SHARE * have)))
        raise VoxelTooSmall(
            f"{h:g} m needs about {need / 2**30:.1f} GiB for the voxel grid of a "
            f"{extent[0]:.2f} x {extent[1]:.2f} x {extent[2]:.2f} m workspace "
            f"(available {have / 2**30:.1f} GiB); the smallest voxel that fits is about "
            f"{1.05 * smallest:.3g} m")
    # (The available memory is not reported: it changes from run to run, the report must not.)
    return {"voxel_grid_bytes": int(need)}


def stage_names(method: str) -> list[str]:
    """The stages :func:`sweep` reports for a method, in order, then the CLI's file writing."""
    dense = method in ("both", "dense")
    paper = method in ("both", "paper")
    return (["kinematics"] + ["dense workspace", "dense mesh"] * dense
            + ["paper procedure"] * paper + ["comparison"] * (dense and paper)
            + ["sub-workspaces", "symmetry", "singularity maps", "pictures", "writing files"])


def sweep(design: Design, method: str = "both", voxel: float | None = None,
          progress: Callable[[str], None] = lambda _: None) -> Result:
    """Run the sweep of one design and return the report and the files to write."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {', '.join(METHODS)}")
    cfg = design.sweep
    h = float(voxel if voxel is not None else cfg.voxel)
    stages = Stages(progress)
    report: dict = {k: None for k in TOP_KEYS}
    report["name"] = design.name
    files: dict[str, bytes] = {}
    result = Result(report, files)

    with stages.stage("kinematics"):
        sim = Simulator(Machine.from_design(design))
        memory = check_memory(sim, h)
        report["assembled_fraction"] = assembled_fraction(sim)

    grid = None
    if method in ("both", "dense"):
        with stages.stage("dense workspace") as tell:
            density = D.Density(cfg.point_spacing_voxels, cfg.pose_spacing_voxels)
            dn = D.compute(sim, h, density, cfg.interior_samples, cfg.seed, tell)
            result.dense, grid = dn, dn.grid
        with stages.stage("dense mesh"):
            wmesh = M.from_solid(dn.solid, grid, "dense workspace mesh")
            mesh_info = _mesh_entry(wmesh, dn.solid, grid)
            files["workspace.stl"] = M.encode(wmesh, "stl")
            files["workspace.ply"] = M.encode(wmesh, "ply")
            pts, _ = D.image_points(dn, cfg.point_cloud, cfg.seed)
            files["workspace_points.ply"] = M.points_ply(pts)
        report.update({
            "volume_m3": dn.volume.value_m3,
            "volume_error_m3": dn.volume.error_m3,
            "mesh": mesh_info,
            "bbox_min": mesh_info["bbox_min"],
            "bbox_max": mesh_info["bbox_max"],
            "centroid": mesh_info["centroid"],
        })
        report["dense"] = {
            "volume": _volume_dict(dn.volume),
            "voxel_m": h,
            "grid_shape": list(grid.shape),
            "outer_samples": {"lattice_per_axis": dn.outer.n, "samples": len(dn.outer.q),
                              "fold_samples": int(dn.outer.on_fold.sum()),
                              "surface_points_not_assembled": dn.outer.lost},
            "inner_samples": {"lattice_per_axis": dn.inner.n, "samples": len(dn.inner.q),
                              "fold_samples": int(dn.inner.on_fold.sum()),
                              "surface_points_not_assembled": dn.inner.lost},
            "density": {"point_spacing_voxels": density.point_spacing,
                        "pose_spacing_voxels": density.pose_spacing,
                        "edge_factor": density.edge_factor,
                        "pose_edge_factor": density.pose_edge_factor},
            **dn.stats,
        }

    if method in ("both", "paper"):
        with stages.stage("paper procedure") as tell:
            tell("forward kinematics of the 2-faces")
            pp = P.points(sim, np.deg2rad(cfg.theta_step_deg), cfg.r_step)
            result.paper = pp
            good = pp.o2[pp.assembled]
            if not len(good):
                raise M.MeshError("paper procedure: no 2-face point assembles")
            if grid is None:
                grid = V.Grid.around(good.min(axis=0), good.max(axis=0), h, 3.0 * h)
            tell("envelope")
            env = P.envelope(pp, grid)
            result.envelope = env
            emesh = M.from_solid(env.solid, grid, "paper envelope mesh")
            files["paper_envelope.stl"] = M.encode(emesh, "stl")
            files["paper_points.ply"] = M.points_ply(good)
        closes = env.enclosed_fraction >= P.ENCLOSES
        report["paper"] = {
            **pp.summary(),
            "theta_step_deg": cfg.theta_step_deg,
            "r_step_m": cfg.r_step,
            "volume_m3": env.volume.value_m3,
            "volume_error_m3": env.volume.error_m3,
            "volume": _volume_dict(env.volume),
            "surfaces_close": bool(closes),
            "enclosed_fraction": env.enclosed_fraction,
            "outside_grid": env.outside_grid,
            "mesh": _mesh_entry(emesh, env.solid, grid),
        }
        if report["bbox_min"] is None:
            report["bbox_min"] = report["paper"]["mesh"]["bbox_min"]
            report["bbox_max"] = report["paper"]["mesh"]["bbox_max"]
            report["centroid"] = report["paper"]["mesh"]["centroid"]

    if method == "both":
        with stages.stage("comparison"):
            report["paper_missed_fraction"] = float(
                (dn.solid & ~env.solid).sum() / dn.solid.sum())
            report["paper"]["comparison"] = compare(wmesh, env, dn, grid)

    with stages.stage("sub-workspaces"):
        report["sub_workspaces"] = sub_workspaces(sim, cfg.seed)
        if result.dense is not None:
            report["dense"]["extremes"] = extremes(result.dense, sim.machine)

    meshes = {}
    if result.dense is not None:
        meshes["workspace"] = wmesh
    if result.envelope is not None:
        meshes["paper_envelope"] = emesh
    with stages.stage("symmetry") as tell:
        report["symmetry"] = symmetry_report(result, meshes, grid, cfg.seed, tell)

    from wscli import render  # matplotlib: imported when the pictures are near

    with stages.stage("singularity maps") as tell:
        mc = design.maps
        length = mc.characteristic_length or sim.machine.e2
        task = MP.task_maps(sim, mc.euler_xyx_deg, length, mc.resolution, mc.heights,
                            mc.volume_resolution, cfg.seed, tell)
        act = MP.actuator_maps(sim, mc.actuator_resolution, mc.actuator_slices, length)
        report["singularity"] = {
            "task_space": {"degenerate": task.degenerate, **task.summary,
                           "slices": [{"plane": sl.plane, "at_m": sl.at,
                                       "reachable_points": int(
                                           (sl.status == REACHABLE).sum()),
                                       "points": int(sl.status.size)} for sl in task.slices]},
            "actuator_space": MP.actuator_summary(act),
            "indicators": dict(MP.INDICATOR_TITLES),
        }
        map_arrays = MP.to_arrays(task, act, MP.home_joints(sim))
        files[render.MAPS] = npz_bytes(map_arrays)
        grid_arrays = {"origin": grid.origin, "h": np.array(grid.h)}
        if result.dense is not None:
            grid_arrays["dense"] = result.dense.solid
        if result.envelope is not None:
            grid_arrays["paper"] = result.envelope.solid
        files[render.GRIDS] = npz_bytes(grid_arrays)

    report["config"] = design.model_dump(mode="json")
    report["method"] = method
    report["memory_estimate"] = memory
    report["version"] = __version__
    report["notes"] = notes(report)
    with stages.stage("pictures"):
        # The pictures are drawn from exactly what the folder keeps (as wscli render does).
        files.update(render.pictures(_finite(report), meshes,
                                     render.load_npz_bytes(files[render.GRIDS]),
                                     render.load_npz_bytes(files[render.MAPS])))
    report["timings_s"] = stages.timings
    result.report = _finite(report)
    files[REPORT_MD] = markdown(result.report, [f for f in files if f.endswith(".png")]).encode()
    return result


def symmetry_report(result: Result, meshes: dict, grid: V.Grid, seed: int, tell) -> dict:
    """IoUs with the rotated and mirrored copies, for the dense workspace and the envelope."""
    out = {
        "expected_iou": 1.0,
        "transforms": {"rotate_120": "turned 120 deg about z", "rotate_240": "turned 240 deg "
                       "about z", "mirror_x": "mirrored x -> -x (the plane through leg 2)"},
        "note": "The design maps onto itself under these transforms (legs at -30, 90, 210 deg, "
                "the same limits on every leg), so the true workspace has IoU exactly 1 with "
                "each copy; what the values miss of 1 is the method's own error (voxel size, "
                "boundary sampling, marching cubes). Mesh IoU by manifold3d intersection "
                "(union by |A| + |B| - |A n B|); voxel IoU by moving random points of the "
                "solid and looking them up in the unmoved grid.",
    }
    for key, name, part in (("dense", "workspace", result.dense),
                            ("paper", "paper_envelope", result.envelope)):
        if part is not None:
            what = name.replace("_", " ")
            tell(what)
            out[key] = SY.symmetry(meshes[name], part.solid, grid, what, seed)
            out[key]["voxel_m"] = grid.h
    return out


def _finite(obj):
    """The report with NaN and infinities replaced by None (JSON has neither)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def compare(wmesh, env: P.Envelope, dn: D.Dense, grid: V.Grid) -> dict:
    """How far the dense boundary lies from the paper's surfaces: distance from each dense
    mesh vertex to the nearest point on the triangulated 2-face surfaces."""
    if not len(env.surface_points):
        return {"distance_m": None}
    dist, _ = cKDTree(env.surface_points).query(wmesh.vertices, workers=-1)
    return {
        "paper_envelope_outside_dense_fraction": float(
            (env.solid & ~dn.solid).sum() / max(env.solid.sum(), 1)),
        "distance_dense_boundary_to_paper_surfaces_m": {
            "median": float(np.median(dist)), "p90": float(np.percentile(dist, 90)),
            "max": float(dist.max()),
            "within_two_voxels": float(np.mean(dist <= 2.0 * grid.h))},
        "distance_method": "dense mesh vertices to paper-surface points spaced at most half a "
                           "voxel on the triangulated 2-face grids (one kept per voxel)",
    }


def sub_workspaces(sim: Simulator, seed: int) -> dict:
    """The outer platform centre o1 over the theta box; o2 in {n20} over the r box."""
    m = sim.machine
    out = {}
    for name, fk, (lo, hi) in (("outer_o1", sim.bulk_outer_fk, m.theta_limits),
                               ("inner_o2_local", sim.bulk_inner_fk, m.r_limits)):
        bw = D.box_workspace(fk, lo, hi, seed=seed)
        pts = bw.samples.o
        missed = bw.stats["interior_check"]["outside_shell"]
        out[name] = {"volume": _volume_dict(bw.volume), "volume_m3": bw.volume.value_m3,
                     "bbox_min": _vec(pts.min(axis=0)), "bbox_max": _vec(pts.max(axis=0)),
                     # Random interior samples outside the boundary-sampled solid mean its
                     # boundary was not captured (interior critical points, a leak): the volume
                     # is then not to be trusted.
                     "reliable": missed == 0 and bw.volume.value_m3 > bw.volume.error_m3,
                     **bw.stats}
    out["outer_o1"]["frame"] = "o1 in the base frame {n10}, over the theta box"
    out["inner_o2_local"]["frame"] = "o2 in the inner base frame {n20}, over the r box"
    return out


def notes(report: dict) -> list[str]:
    """Plain-language remarks a designer needs to read the numbers."""
    out = []
    af = report["assembled_fraction"]
    if af["outer"] < 1.0:
        out.append(f"Only {100 * af['outer']:.1f} % of the theta box assembles on the home "
                   f"branch: a fold (type II singularity) cuts it, and the dense workspace "
                   f"includes the images of that fold.")
    else:
        out.append("The whole theta box assembles on the home branch.")
    if af["inner"] < 1.0:
        out.append(f"Only {100 * af['inner']:.1f} % of the r box assembles on the home branch.")
    dense = report.get("dense")
    if dense:
        v = dense["volume"]
        out.append(
            f"Dense volume {v['value_m3']:.4g} m^3 +- {v['error_m3']:.2g} "
            f"({100 * v['relative_error']:.2f} %): Richardson extrapolation over voxel sizes "
            f"{', '.join(f'{x:g}' for x in v['voxel_m'])} m (voxel error "
            f"{v['voxel_error_m3']:.2g} m^3), corrected for what the boundary sampling may still "
            f"miss, judged from quarter, half and full density (sampling error "
            f"{v['sampling_error_m3']:.2g} m^3).")
        ic = dense["interior_check"]
        out.append(f"{ic['outside_shell']} of {ic['assembled']} random assembled 6-D samples "
                   f"fell outside the boundary-sampled solid (0 means no missed boundary was "
                   f"found). The solid is taken to have no internal cavities.")
    paper = report.get("paper")
    if paper:
        out.append(f"Paper procedure: {paper['points']} points on {paper['two_faces']} "
                   f"two-faces, {paper['not_assembled']} do not assemble on the home branch "
                   f"(counted, left out of the surfaces).")
        if not paper["surfaces_close"]:
            out.append("The paper's surfaces do not enclose a region at this resolution: its "
                       "envelope volume is ill-defined; use the distance measure instead.")
    for name, sub in report.get("sub_workspaces", {}).items():
        if not sub["reliable"]:
            ic = sub["interior_check"]
            why = (f"{ic['outside_shell']} of {ic['assembled']} random samples fell outside "
                   f"its boundary-sampled solid" if ic["outside_shell"]
                   else "its error estimate exceeds its volume")
            if sub["interior_lattice_per_axis"]:
                why += (f"; its map has interior critical points that the interior lattice of "
                        f"{sub['interior_lattice_per_axis']} points per axis does not resolve")
            out.append(f"Sub-workspace {name}: not reliable ({why}).")
    if report.get("paper_missed_fraction") is not None:
        out.append(f"{100 * report['paper_missed_fraction']:.2f} % of the dense workspace "
                   f"volume lies outside the paper-method envelope.")
    return out


#: Directions of the extreme points reported (the support points of the workspace).
EXTREME_DIRECTIONS = {"highest": (0, 0, 1), "lowest": (0, 0, -1), "+x": (1, 0, 0),
                      "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0)}


def _limit_labels(q: np.ndarray, lo: float, hi: float, on_fold: bool = False) -> list[str]:
    span = hi - lo
    labels = ["min" if abs(v - lo) < 1e-9 * span + 1e-12 else
              "max" if abs(v - hi) < 1e-9 * span + 1e-12 else "inside" for v in q]
    if on_fold:
        labels = [x if x != "inside" else "fold" for x in labels]
    return labels


def extremes(dn: D.Dense, m: Machine) -> dict:
    """The sampled workspace's extreme point along each of EXTREME_DIRECTIONS and which
    actuator limits (or the fold) it is reached with: a reading of what bounds the workspace.

    Exact over all sampled pairs. For a direction u the best inner point for an outer pose is
    a vertex of the inner samples' convex hull. A first pass pairs every outer pose with the
    hull vertices of the coarsest nested inner lattice, a lower bound L_a of its best value;
    no pose can beat that by more than d, the largest distance from a hull vertex to the
    nearest coarse one. Only poses with L_a >= max L - d are then paired with the whole hull.
    """
    hull = ConvexHull(dn.inner.o).vertices
    coarse = dn.inner.level == dn.inner.level.max()  # the coarsest nested lattice
    sub = np.flatnonzero(coarse)[ConvexHull(dn.inner.o[coarse]).vertices]
    slack = float(cKDTree(dn.inner.o[sub]).query(dn.inner.o[hull])[0].max())
    out = {}
    for name, u in EXTREME_DIRECTIONS.items():
        u = np.asarray(u, dtype=float)
        w = np.einsum("nji,j->ni", dn.outer.R, u)  # R1^T u per outer pose
        base = dn.outer.o @ u
        lower = np.concatenate([np.max(w[s:s + 4096] @ dn.inner.o[sub].T, axis=1)
                                for s in range(0, len(w), 4096)]) + base
        cand = np.flatnonzero(lower >= lower.max() - slack)
        exact = np.concatenate([np.max(w[c] @ dn.inner.o[hull].T, axis=1)
                                for c in np.array_split(cand, max(1, len(cand) // 512))])
        a = int(cand[np.argmax(exact + base[cand])])
        b = int(hull[np.argmax(dn.inner.o[hull] @ w[a])])
        theta, r = dn.outer.q[a], dn.inner.q[b]
        point = dn.outer.o[a] + dn.outer.R[a] @ dn.inner.o[b]
        out[name] = {
            "direction": _vec(u),
            "point": _vec(point),
            "theta_deg": _vec(np.rad2deg(theta)),
            "r": _vec(r),
            "theta_at": _limit_labels(theta, *m.theta_limits, bool(dn.outer.on_fold[a])),
            "r_at": _limit_labels(r, *m.r_limits),
        }
    return out
