"""The capability section of ``wscli sweep``: the tilt-limited, dexterous and
constant-orientation workspaces of a design (:mod:`wscli.sweep.capability`), their volumes
with error bars, their mesh files and the arrays their pictures are drawn from."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from wscli.config import Design
from wscli.grid import Grid, Volume
from wscli.kinematics.simulator import Simulator
from wscli.mesh import encode
from wscli.rotations import matrix_from_rpy
from wscli.sweep import capability as cap

#: Voxels across the thinnest extent of a constant-orientation or dexterous solid, and the
#: most voxels in its grid.
ACROSS = 10
MAX_VOXELS = 40_000
#: ... and no finer than this share of the dense voxel.
FINEST_SHARE = 0.25
#: Random actuator sets seeding the least-tilt field by default: as many per node cell as
#: 2,000,000 give at 4 cm nodes (about 100 per cell on the paper design), at least 100,000.
SEEDS_AT_4CM = 2_000_000
MIN_SEEDS = 100_000
#: The probe around home that finds a constant-orientation workspace the Newton pull misses:
#: points per axis over +-PROBE_M [m].
PROBE = 9
PROBE_M = 0.3


@dataclass
class Capability:
    section: dict
    files: dict[str, bytes] = field(default_factory=dict)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)


def mesh_name(kind: str, value: float | tuple) -> str:
    """The mesh file of one solid, e.g. ``tilt_limited_10deg.stl``."""
    if isinstance(value, tuple):
        return f"{kind}_" + "_".join(f"{v:g}" for v in value) + "deg.stl"
    return f"{kind}_{value:g}deg.stl"


def _volume_entry(vol: Volume) -> dict:
    return {"volume_m3": vol.value_m3, "volume_error_m3": vol.error_m3,
            "volume": vol.as_dict()}


def _bounds(mesh: trimesh.Trimesh | None) -> dict:
    if mesh is None:
        return {"bbox_min": None, "bbox_max": None}
    lo, hi = mesh.bounds
    return {"bbox_min": [float(v) for v in lo], "bbox_max": [float(v) for v in hi]}


def _grid_over(lo: np.ndarray, hi: np.ndarray, finest: float = 0.0) -> Grid:
    """A grid over [lo, hi]: ACROSS voxels over the thinnest extent, but at most MAX_VOXELS
    and no finer than ``finest`` [m]."""
    extent = np.maximum(hi - lo, 1e-3)
    h = float(max(extent.min() / ACROSS, np.cbrt(np.prod(extent + 0.0) / MAX_VOXELS), finest))
    return Grid.around(lo, hi, h, 2.0 * h, multiple=4)


def constant_orientation(sim: Simulator, R_rel: np.ndarray, seed: int, finest: float = 0.0
                         ) -> tuple[dict, object]:
    """One constant-orientation workspace: (entry, PredicateSolid or None), on voxels no
    finer than ``finest`` [m]."""
    from wscli.analysis.maps import degenerate_legs, orientation_points

    R = R_rel @ sim.home.R[0]
    m = sim.machine
    legs = degenerate_legs(R) if m.shared_joints else []
    if legs:
        return {"degenerate": (
            f"the inner revolute plane of leg(s) {', '.join(map(str, legs))} is parallel to "
            f"its outer leg plane at this orientation, so the workspace has no volume (a "
            f"level chair reaches only a segment of the z axis)"),
            "volume_m3": 0.0, "volume_error_m3": 0.0, "mesh": None}, None
    pts = orientation_points(sim, R, seed)
    # Newton's pull needs the S-PM Jacobian, which a singular orientation (a level chair on
    # a design with rank 5 at home) does not have: a coarse probe around home finds those.
    probe = sim.home.o2[0] + np.stack(np.meshgrid(*[np.linspace(-PROBE_M, PROBE_M, PROBE)] * 3,
                                                  indexing="ij"), axis=-1).reshape(-1, 3)
    pts = np.concatenate([pts, probe[cap.reachable_at(sim, R)(probe)]])
    if not len(pts):
        return {"degenerate": "no actuator set within the limits reaches this orientation on "
                              "the home branch", "volume_m3": 0.0, "volume_error_m3": 0.0,
                "mesh": None}, None
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.2 * (hi - lo) + 0.005  # the seeds under-reach the set's edges
    solid = cap.predicate_solid(_grid_over(lo - pad, hi + pad, finest), cap.reachable_at(sim, R),
                                "constant-orientation workspace", cap.PREDICATE_NOTE)
    return {"degenerate": None, **_volume_entry(solid.volume), **solid.stats,
            **_bounds(None if solid.surface is None else solid.surface.mesh)}, solid


def dexterous(sim: Simulator, home_solid, phi: float, psi: float, finest: float = 0.0
              ) -> tuple[dict, object]:
    """The dexterous workspace for tilt phi and torsion psi [rad], searched over the
    home-orientation workspace (which it lies in)."""
    if home_solid is None or home_solid.surface is None:
        return {"empty": True, "reason": "the home orientation itself has no workspace of "
                                         "volume, so no position takes every orientation "
                                         "around it", "volume_m3": 0.0,
                "volume_error_m3": 0.0, "mesh": None}, None
    lo, hi = home_solid.surface.mesh.bounds
    rotations = cap.dexterous_set(phi, psi) @ sim.home.R[0]
    solid = cap.predicate_solid(_grid_over(lo, hi, finest), cap.reachable_at_all(sim, rotations),
                                "dexterous workspace", cap.PREDICATE_NOTE)
    empty = solid.surface is None
    return {"empty": empty, "reason": "no position of the home-orientation workspace takes "
                                      "every orientation of the set" if empty else None,
            "orientations_checked": len(rotations), **_volume_entry(solid.volume),
            **solid.stats}, solid


def combined(tilt: Capability, orient: Capability) -> Capability:
    """The capability section (tilt-limited, dexterous and constant-orientation workspaces,
    the orientation workspace at home, the tilt field) from its two independent parts, which
    the sweep runs side by side; files and arrays in a fixed order (tilt part first)."""
    limited, field = tilt.section["tilt_limited"], tilt.section["tilt_field"]
    out = Capability({
        "orientation_workspace": orient.section["orientation_workspace"],
        "tilt_limited": limited,
        "dexterous": orient.section["dexterous"],
        "constant_orientation": orient.section["constant_orientation"],
        "tilt_field": field,
        "note": cap.TILT_NOTE,
    })
    out.files = {**tilt.files, **orient.files}
    out.arrays = {**tilt.arrays, **orient.arrays}
    return out


def tilt_limited(sim: Simulator, design: Design, workspace: trimesh.Trimesh,
                 workspace_volume: Volume, voxel: float, inside=None,
                 tell=lambda _: None) -> Capability:
    """The tilt-limited workspaces (section keys ``tilt_limited``, ``tilt_field``), their
    meshes and the least-tilt field's arrays."""
    cfg = design.capability
    seed = design.sweep.seed
    tilts = sorted(np.deg2rad(cfg.tilt_deg))
    lo, hi = workspace.bounds
    spacing = cfg.node_spacing if cfg.node_spacing is not None else 2.0 * voxel
    samples = cfg.seed_samples if cfg.seed_samples is not None else int(np.clip(
        SEEDS_AT_4CM * (0.04 / spacing) ** 3, MIN_SEEDS, SEEDS_AT_4CM))
    field = cap.tilt_field(sim, lo, hi, spacing, max(tilts), samples, seed, inside=inside,
                           progress=tell)
    tell("tilt-limited meshes")
    solids = cap.tilt_limited(field, workspace, workspace_volume, tilts)
    out = Capability({})
    limited = []
    for s in solids:
        deg = float(np.rad2deg(s.tilt))
        name = mesh_name("tilt_limited", deg) if s.mesh is not None else None
        if name:
            out.files[name] = encode(s.mesh, "stl")
        limited.append({"tilt_deg": deg, "volume_m3": s.volume.value_m3,
                        "volume_error_m3": s.volume.error_m3, "mesh": name,
                        "share_of_workspace": s.volume.value_m3 / workspace_volume.value_m3,
                        "bounded_by_workspace_boundary": s.cut_by_workspace,
                        "volume": s.volume.as_dict(), **_bounds(s.mesh)})
    g = field.grid
    out.arrays = {"tau_rad": field.tau.astype(np.float32), "tau_origin": g.origin,
                  "tau_h": np.array(g.h), "home_o2": sim.home.o2[0],
                  "tilt_deg": np.array([x["tilt_deg"] for x in limited])}
    out.section = {"tilt_limited": limited, "tilt_field": field.stats}
    return out


def orientations(sim: Simulator, design: Design, voxel: float, tell=lambda _: None
                 ) -> Capability:
    """The constant-orientation and dexterous workspaces and the orientation workspace at
    home (section keys ``constant_orientation``, ``dexterous``, ``orientation_workspace``),
    with their meshes and the dexterous solids' arrays; none needs the reachable workspace."""
    cfg = design.capability
    seed = design.sweep.seed
    tilts = sorted(np.deg2rad(cfg.tilt_deg))
    out = Capability({})
    tell("constant-orientation workspaces")
    constant, home_solid = [], None
    for o in cfg.constant_orientation:
        R_rel = matrix_from_rpy(np.deg2rad(np.asarray(o.rpy_deg, float)))
        entry, solid = constant_orientation(sim, R_rel, seed, FINEST_SHARE * voxel)
        if solid is not None and solid.surface is not None:
            name = mesh_name("constant_orientation", tuple(o.rpy_deg))
            out.files[name] = encode(solid.surface.mesh, "stl")
            entry["mesh"] = name
        elif "mesh" not in entry:
            entry["mesh"] = None
        if np.allclose(o.rpy_deg, 0.0):
            home_solid = solid
        constant.append({"rpy_deg": list(o.rpy_deg), **entry})
    if home_solid is None and not any(np.allclose(o.rpy_deg, 0.0)
                                      for o in cfg.constant_orientation):
        _, home_solid = constant_orientation(sim, np.eye(3), seed, FINEST_SHARE * voxel)
    tell("dexterous workspaces")
    dex, last = [], home_solid
    psi = float(np.deg2rad(cfg.yaw_deg))
    for phi in tilts:
        deg = float(np.rad2deg(phi))
        if dex and dex[-1]["empty"]:
            dex.append({"tilt_deg": deg, "yaw_deg": cfg.yaw_deg, "empty": True,
                        "reason": f"already empty at tilt {dex[-1]['tilt_deg']:g} deg (the "
                                  f"set of orientations only grows)", "volume_m3": 0.0,
                        "volume_error_m3": 0.0, "mesh": None})
            continue
        entry, solid = dexterous(sim, last, phi, psi, FINEST_SHARE * voxel)
        if solid is not None and solid.surface is not None:
            name = mesh_name("dexterous", deg)
            out.files[name] = encode(solid.surface.mesh, "stl")
            entry["mesh"] = name
            out.arrays[f"dexterous_{len(dex)}_solid"] = solid.solid
            out.arrays[f"dexterous_{len(dex)}_origin"] = solid.grid.origin
            out.arrays[f"dexterous_{len(dex)}_h"] = np.array(solid.grid.h)
        else:
            entry["mesh"] = None
        dex.append({"tilt_deg": deg, "yaw_deg": cfg.yaw_deg, **entry})
        last = solid if solid is not None and solid.surface is not None else None
    tell("orientation workspace at home")
    from wscli.sweep.orientation import NothingReachable, orientation_workspace

    try:
        # Fewer samples for a coarse sweep (the volume's standard error says so).
        share = min(1.0, (0.02 / voxel) ** 2)
        orientations = orientation_workspace(
            sim, sim.home.o2[0], seed, samples=max(1000, int(4000 * share)),
            fibre_count=max(500, int(2000 * share))).as_dict()
    except NothingReachable as exc:  # pragma: no cover - home is reachable by construction
        orientations = {"error": str(exc)}
    out.section = {"orientation_workspace": orientations, "dexterous": dex,
                   "constant_orientation": constant}
    return out
