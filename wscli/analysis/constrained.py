"""The constrained section of ``wscli sweep``: the real machine's workspace beside the ideal
one (:mod:`wscli.sweep.constrained`), what each constraint costs alone and together, which
binds where on the boundary, the actuator box coloured by the first violated constraint,
and the paper method's miss against it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from wscli.errors import WscliError
from wscli.grid import Volume
from wscli.kinematics import constraints as C
from wscli.kinematics.simulator import Simulator
from wscli.mesh import encode
from wscli.results import CONSTRAINED_STL as MESH
from wscli.sweep import constrained as K

#: Random actuator sets seeding the margin field: as many per node cell as 1,000,000 give
#: at 4 cm nodes (about 50 per cell on the paper design), at least 100,000.
SEEDS_AT_4CM = 1_000_000
MIN_SEEDS = 100_000
#: Points per axis of the actuator-space maps.
MAP_POINTS = 81

#: Where a home violation points in the design file.
FIELDS = {"rrs_spherical": "rrs_spherical_max_deg", "spr_spherical": "spr_spherical_max_deg",
          "elbow": "elbow_deg", "spr_revolute": "spr_revolute_deg",
          "interference": "link_radius", "chair": "chair", "floor": "floor_z"}


class HomeViolates(WscliError):
    """The home pose violates a constraint: such a design cannot start."""

    def __init__(self, field: str, message: str):
        super().__init__(message)
        self.field = field


def check_home(hw: C.Hardware | None, sim: Simulator) -> None:
    """Raise HomeViolates naming the constraint and the joint (or bodies) if home violates
    one."""
    if hw is None:
        return
    m = sim.machine
    mg = C.fast_margins(hw, m, m.home[None], sim.home)
    if not mg.values.shape[1]:
        return
    col = int(np.argmin(mg.values[0]))
    value = float(mg.values[0, col])
    if value >= 0.0:
        return
    kind = C.KINDS[mg.kind[col]]
    what = mg.labels[col]
    if kind in ("rrs_spherical", "spr_spherical", "elbow", "spr_revolute"):
        amount = f"by {np.rad2deg(-value):.3g} deg"
    else:
        amount = f"by {-value * 1000:.3g} mm"
    raise HomeViolates(f"constraints.{FIELDS[kind]}",
                       f"the home pose violates the {C.LABELS[kind]} limit at {what} "
                       f"({amount}); a machine that cannot stand at home cannot start")


@dataclass
class Constrained:
    section: dict
    files: dict[str, bytes] = field(default_factory=dict)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    mesh: trimesh.Trimesh | None = None


def _bounds(mesh) -> dict:
    if mesh is None:
        return {"bbox_min": None, "bbox_max": None}
    lo, hi = mesh.bounds
    return {"bbox_min": [float(v) for v in lo], "bbox_max": [float(v) for v in hi]}


def paper_missed(constrained: trimesh.Trimesh | None, paper: trimesh.Trimesh | None
                 ) -> float | None:
    """Share of the constrained workspace outside the paper method's envelope (the section's
    ``paper_missed_fraction``; a stage of its own, so that the constrained workspace need not
    wait for the paper procedure)."""
    if constrained is None or paper is None:
        return None
    from wscli.analysis.symmetry import BooleanError, checked, manifold, solid_of

    try:
        a = manifold(constrained.vertices, constrained.faces, "constrained workspace")
        b = solid_of(paper, "paper envelope")
        rest = checked(a - b, "constrained workspace less the paper envelope",
                       may_be_empty=True)
    except BooleanError:  # the comparison is a summary: without it the report says none
        return None
    return float(rest.volume() / a.volume()) if not rest.is_empty() else 0.0


def _tightest(home: C.Margins) -> dict | None:
    """The constraint nearest to binding at home: its name and margin [deg or m]."""
    if not home.values.shape[1]:
        return None
    col = int(np.argmin(home.values[0]))
    kind = C.KINDS[home.kind[col]]
    angle = kind in ("rrs_spherical", "spr_spherical", "elbow", "spr_revolute")
    value = float(home.values[0, col])
    return {"kind": kind, "at": home.labels[col],
            "margin": float(np.rad2deg(value)) if angle else value,
            "unit": "deg" if angle else "m"}


def actuator_maps(hw: C.Hardware, sim: Simulator, points: int = MAP_POINTS
                  ) -> dict[str, np.ndarray]:
    """The first violated constraint (index into KINDS, -1 none, -2 does not assemble) over
    theta_1 x theta_2 (theta_3 and r at home) and r_1 x r_2 (theta and r_3 at home)."""
    m = sim.machine
    out = {}
    for name, (a, b) in (("theta", (0, 1)), ("r", (3, 4))):
        ua = np.linspace(m.lower[a], m.upper[a], points)
        ub = np.linspace(m.lower[b], m.upper[b], points)
        A, B = np.meshgrid(ua, ub, indexing="ij")
        q = np.tile(m.home, (A.size, 1))
        q[:, a], q[:, b] = A.ravel(), B.ravel()
        fk = sim.fk(q, bulk=True)
        first = np.full(len(q), -2)
        ok = fk.assembled
        if ok.any():
            first[ok] = C.fast_margins(hw, m, q[ok], K._subset(fk, ok)).first_violated()
        scale = np.rad2deg if name == "theta" else (lambda v: v)
        out[f"{name}_a"], out[f"{name}_b"] = scale(ua), scale(ub)
        out[f"{name}_first"] = first.reshape(points, points).astype(np.int8)
    return out


def of_design(sim: Simulator, hw: C.Hardware, design, workspace: trimesh.Trimesh,
              workspace_volume: Volume, voxel: float, inside=None,
              tell=lambda _: None) -> Constrained:
    """The constrained section, its mesh file and its picture arrays (``paper_missed_fraction``
    None: :func:`paper_missed` tells it)."""
    lo, hi = workspace.bounds
    spacing = 2.0 * voxel
    samples = int(np.clip(SEEDS_AT_4CM * (0.04 / spacing) ** 3, MIN_SEEDS, SEEDS_AT_4CM))
    field = K.margin_field(sim, hw, lo, hi, spacing, samples, design.sweep.seed, inside,
                           progress=tell)
    tell("constrained meshes")
    solids = K.solids(field, workspace, workspace_volume)
    whole = solids[K.ALL]
    ideal = workspace_volume.value_m3
    shrinkage = {}
    for kind in hw.kinds:
        s = solids[kind]
        shrinkage[kind] = {"volume_m3": s.volume.value_m3, "volume_error_m3": s.volume.error_m3,
                           "volume_lost_m3": ideal - s.volume.value_m3,
                           "fraction": (ideal - s.volume.value_m3) / ideal,
                           "node_spacing_m": field.grids[kind].h}
    shrinkage["all"] = {"volume_m3": whole.volume.value_m3,
                        "volume_error_m3": whole.volume.error_m3,
                        "volume_lost_m3": ideal - whole.volume.value_m3,
                        "fraction": (ideal - whole.volume.value_m3) / ideal,
                        "node_spacing_m": field.grid.h}
    bind = K.binding(field, whole, hw.kinds)
    first = max(hw.kinds, key=lambda k: shrinkage[k]["volume_lost_m3"]) if hw.kinds else None
    out = Constrained({}, mesh=whole.mesh)
    if whole.mesh is not None:
        out.files[MESH] = encode(whole.mesh, "stl")
        out.arrays["face_kind"] = bind["face_kind"]
    tell("actuator-space map of the constraints")
    out.arrays.update(actuator_maps(hw, sim))
    out.arrays["kinds"] = np.array([C.KINDS.index(k) for k in hw.kinds], dtype=np.int8)
    home = C.fast_margins(hw, sim.machine, sim.machine.home[None], sim.home)
    out.section = {
        "volume_m3": whole.volume.value_m3,
        "volume_error_m3": whole.volume.error_m3,
        "mesh": MESH if whole.mesh is not None else None,
        "mesh_watertight": None if whole.mesh is None else bool(whole.mesh.is_watertight),
        "mesh_area_m2": None if whole.mesh is None else float(whole.mesh.area),
        "ideal_volume_m3": ideal,
        "ideal_volume_error_m3": workspace_volume.error_m3,
        "share_of_ideal": whole.volume.value_m3 / ideal,
        "bounded_by_workspace_boundary": whole.cut_by_workspace,
        "volume": whole.volume.as_dict(),
        **_bounds(whole.mesh),
        "kinds": list(hw.kinds),
        "shrinkage": shrinkage,
        "binds_first": first,
        "binding": bind["shares"],
        "paper_missed_fraction": None,
        "interior_check": K.interior_check(field, whole),
        "home_least_margin": {C.KINDS[k]: float(home.values[0, home.kind == k].min())
                              for k in np.unique(home.kind)},
        "home_tightest": _tightest(home),
        "field": field.stats,
        "note": K.NOTE,
    }
    return out
