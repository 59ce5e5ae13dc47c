"""How symmetric a workspace is: intersection over union with its rotated and mirrored copies.

The design has the symmetry of its legs (at -30, 90 and 210 deg, DESIGN.md s.1): turning it by
120 or 240 deg about z, or mirroring it in the plane x = 0 (through leg 2), maps the machine
onto itself, so the true workspace maps onto itself too and every IoU below is exactly 1 for
it. What the measured values miss of 1 is the method's own error: the voxel size, the boundary
sampling and marching cubes, none of which share the design's symmetry.

Two independent measures: manifold3d booleans on the meshes (every input and result checked to
be a valid manifold of positive volume, since manifold3d returns empty or broken results
without raising), and the voxel solid, by moving random points of it and looking them up in
the unmoved grid (the samples move, the grid does not, so no resampling error enters).
"""

from __future__ import annotations

import atexit
import threading
import weakref

import manifold3d as mf
import numpy as np
import trimesh

from wscli import forked
from wscli.errors import WscliError
from wscli.grid import Grid, coarsen_majority


class BooleanError(WscliError):
    """A manifold3d input or result failed its check."""


def _turn(deg: float) -> np.ndarray:
    c, s = np.cos(np.deg2rad(deg)), np.sin(np.deg2rad(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


#: The transforms measured: name -> (3, 3) matrix acting on points.
TRANSFORMS = {
    "rotate_120": _turn(120.0),
    "rotate_240": _turn(240.0),
    "mirror_x": np.diag([-1.0, 1.0, 1.0]),
}
#: Random points per solid voxel for the voxel IoU.
POINTS_PER_VOXEL = 4


#: How far manifold3d may move the surface [m] when it collapses edges before a boolean
#: (``simplify``: the result keeps a subset of the vertices, and every surface moves by less
#: than this). A tenth of a millimetre: below the sub-voxel mesh's own median distance from
#: the boundary (0.1-0.2 mm) and a twentieth of its 2 mm target. It takes out the faces that
#: are nearly coplanar with their neighbours (85,272 -> 61,580 for the paper workspace) and a
#: quarter of the time of a boolean with a turned copy, or with another workspace. Measured
#: on both bundled designs: the 120-deg IoUs move by 3e-6, the paper design's missed
#: fraction by 1.4e-4 of itself. For the booleans whose volume alone is kept; a solid cut by
#: the workspace into a file of its own (a tilt level, the constrained workspace) is cut by
#: the exact workspace, so that its faces there are the workspace's.
SIMPLIFY_TOLERANCE_M = 1e-4
#: The same for the mirror's boolean: coplanar faces only, far below float32 precision at a
#: metre. A mirror-symmetric design's grid is mirror symmetric (issue 15), so its mesh nearly
#: is, and its mirror IoU misses 1 by 3e-4 only; a simplification, which is not symmetric,
#: would add a twentieth to that (1.6e-5), and the half boolean would gain nothing from it.
EXACT_TOLERANCE_M = 1e-7


def manifold(vertices: np.ndarray, faces: np.ndarray, what: str,
             tolerance: float = SIMPLIFY_TOLERANCE_M) -> mf.Manifold:
    """A checked manifold3d solid of a closed mesh, simplified to ``tolerance`` [m]; its
    volume is held to the bound that the tolerance gives (area x tolerance)."""
    mesh = mf.Mesh(vert_properties=np.ascontiguousarray(vertices, dtype=np.float32),
                   tri_verts=np.ascontiguousarray(faces, dtype=np.uint32))
    try:
        built = mf.Manifold(mesh)
    except getattr(mf, "ManifoldError", ()) as exc:  # manifold3d >= 4 raises, older reports
        raise BooleanError(f"{what}: manifold3d reports {exc}") from None
    whole = checked(built, what)
    merged = checked(whole.simplify(tolerance), f"{what} (simplified to {tolerance:g} m)")
    if abs(merged.volume() - whole.volume()) > tolerance * whole.surface_area():
        raise BooleanError(f"{what}: simplifying to {tolerance:g} m changed the volume from "
                           f"{whole.volume():.9g} to {merged.volume():.9g} m^3, more than "
                           "its area times the tolerance")
    return merged


#: The solids built of meshes, by the mesh's id and the tolerance: (a weak reference to the
#: mesh, its solid).
_SOLIDS: dict[tuple[int, float], tuple[weakref.ref, mf.Manifold]] = {}
_SOLIDS_LOCK = threading.Lock()
# Freed before the interpreter's teardown, which would report them as leaked.
atexit.register(_SOLIDS.clear)


def solid_of(mesh: trimesh.Trimesh, what: str, tolerance: float = SIMPLIFY_TOLERANCE_M
             ) -> mf.Manifold:
    """:func:`manifold` of a mesh, built once for each tolerance while the mesh lives: the
    dense workspace's is cut by the symmetry booleans, the comparison and every tilt-limited
    and constrained level (0.2 s each time), the paper envelope's by the first two. A sweep's
    meshes are not changed once built. Solids are not changed by booleans, so stages side by
    side share them."""
    key = (id(mesh), tolerance)
    with _SOLIDS_LOCK:
        known = _SOLIDS.get(key)
        if known is not None and known[0]() is mesh:
            return known[1]
        solid = manifold(mesh.vertices, mesh.faces, what, tolerance)
        _SOLIDS[key] = (weakref.ref(mesh, lambda _, k=key: _SOLIDS.pop(k, None)), solid)
        return solid


def checked(solid: mf.Manifold, what: str, may_be_empty: bool = False) -> mf.Manifold:
    """The solid, if manifold3d reports no error and it has positive volume (or is empty,
    where an empty result is a true answer: two valid inputs that do not overlap)."""
    if solid.status() != mf.Error.NoError:
        raise BooleanError(f"{what}: manifold3d reports {solid.status().name}")
    if may_be_empty and solid.is_empty():
        return solid
    if solid.is_empty() or not solid.volume() > 0.0:
        raise BooleanError(f"{what}: empty or non-positive volume ({solid.volume():.6g} m^3)")
    return solid


def _affine(name: str) -> np.ndarray:
    return np.hstack([TRANSFORMS[name], np.zeros((3, 1))])


def _intersection(mesh: trimesh.Trimesh, name: str, what: str) -> tuple[float, float]:
    """(|A n TA|, |A|) of a closed mesh A and its copy under transform ``name``.

    The mirror M maps A n MA onto MA n A, itself, and the plane x = 0 halves it: |A n MA| =
    2 |A+ n M A-| with A+, A- the parts of A at x >= 0 and x <= 0 (M A- lies at x >= 0).
    That boolean has half the faces of the whole one and takes half its time; a plane cut is
    cheap. This holds for every A, symmetric or not (a test checks it against the whole
    boolean). The mirror's solid is not simplified (EXACT_TOLERANCE_M)."""
    a = solid_of(mesh, what, EXACT_TOLERANCE_M if name == "mirror_x" else SIMPLIFY_TOLERANCE_M)
    if name == "mirror_x":
        pos, neg = (checked(p, f"{what} (half at x {side} 0)", True)
                    for p, side in zip(a.split_by_plane((1.0, 0.0, 0.0), 0.0), (">=", "<="),
                                       strict=True))
        # manifold3d's transform keeps a mirrored copy's normals outward.
        half = checked(pos ^ neg.transform(_affine(name)),
                       f"{what}: half intersection with {name}", True).volume()
        inter = 2.0 * half
    else:
        b = checked(a.transform(_affine(name)), f"{what} ({name})")
        inter = checked(a ^ b, f"{what}: intersection with {name}", True).volume()
    volume = a.volume()  # |TA| = |A|: an isometry
    if not 0.0 <= inter <= volume * (1 + 1e-9):
        raise BooleanError(f"{what}: intersection with {name} has volume {inter:.6g} m^3, "
                           f"outside [0, {volume:.6g}]")
    return float(inter), float(volume)


#: The booleans measured: A n R240 A = R240 (R120 A n A) (R240 R120 = I) has the volume of
#: the 120-deg one exactly, so that boolean is not run (tests check it with the boolean).
MEASURED = ("rotate_120", "mirror_x")

def mesh_ious(meshes: list[tuple[trimesh.Trimesh, str]], workers: int = 1
              ) -> list[dict[str, float]]:
    """IoU of each closed mesh (with its name) with each transformed copy, by manifold3d
    booleans. |A u TA| = |A| + |TA| - |A n TA|, |TA| = |A|: the union's boolean would double
    the time for the same number (a test checks the identity).

    workers : forked processes (:mod:`wscli.forked`). One by default: manifold3d runs a
    boolean on every core itself (3.7 s in place, 3.6 s on two forked processes, for the
    paper design's four), and in place the pipeline need not wait for the stages beside it
    before the booleans."""
    done = forked.run([(_intersection, (mesh, name, what)) for mesh, what in meshes
                       for name in MEASURED], workers)
    out = []
    for k in range(len(meshes)):
        iou = {name: inter / (2.0 * vol - inter)
               for name, (inter, vol) in zip(MEASURED, done[k * len(MEASURED):], strict=False)}
        iou["rotate_240"] = iou["rotate_120"]
        out.append({name: iou[name] for name in TRANSFORMS})
    return out


def mesh_iou(mesh: trimesh.Trimesh, what: str = "mesh") -> dict[str, float]:
    """IoU of a closed mesh with each transformed copy, by manifold3d booleans."""
    return mesh_ious([(mesh, what)])[0]


def voxel_iou(solid: np.ndarray, grid: Grid, seed: int = 0) -> dict[str, float]:
    """IoU of a voxel solid with each transformed copy: random points, POINTS_PER_VOXEL in
    each solid voxel, are moved and looked up in the unmoved grid. The share f that lands
    inside estimates |A n TA| / |A|; with |TA| = |A|, IoU = f / (2 - f). Compiled
    (:mod:`wscli.analysis.symmetry_kernels`) unless numba is missing or WSCLI_KERNEL=numpy;
    the same points and counts either way."""
    rng = np.random.default_rng(seed)
    voxels = np.argwhere(solid)
    random = rng.random((len(voxels) * POINTS_PER_VOXEL, 3))
    matrices = np.array(list(TRANSFORMS.values()))
    # numba only once a voxel IoU is measured: reading a result folder needs none of it.
    from wscli.kinematics import batch

    if batch.compiled():
        from wscli.analysis.symmetry_kernels import moved_hits

        hits = moved_hits(voxels, random, POINTS_PER_VOXEL, grid.origin, grid.h, matrices,
                          solid)
    else:
        hits = _moved_hits(voxels, random, grid, matrices, solid)
    f = hits / max(len(random), 1)
    return {name: float(f[t] / (2.0 - f[t])) for t, name in enumerate(TRANSFORMS)}


def _moved_hits(voxels: np.ndarray, random: np.ndarray, grid: Grid, transforms: np.ndarray,
                solid: np.ndarray) -> np.ndarray:
    """NumPy reference of :func:`wscli.analysis.symmetry_kernels.moved_hits`."""
    points = grid.origin + (np.repeat(voxels, POINTS_PER_VOXEL, axis=0) + random) * grid.h
    return np.array([np.count_nonzero(grid.contains(solid, points @ T.T)) for T in transforms])


def not_mapping(volume: float, iou: float) -> float:
    """|A \\ TA| from |A| and the IoU of A with its copy TA (|TA| = |A|): with |A n TA| = IoU
    |A u TA| and |A u TA| = 2 |A| - |A n TA|, it is |A| (1 - IoU) / (1 + IoU)."""
    return float(volume * (1.0 - iou) / (1.0 + iou))


def asymmetry(volume: float, sym: dict, name: str) -> dict:
    """What of a workspace of ``volume`` does not map onto itself under transform ``name``,
    told apart from the method's own error: the voxel measure at h and 2h, extrapolated (the
    method's part grows with the voxel, the design's does not)."""
    at_h = not_mapping(volume, sym["voxel_iou"][name])
    at_2h = not_mapping(volume, sym["voxel_iou_at_2h"][name])
    return {"not_mapping_m3": max(2.0 * at_h - at_2h, 0.0),
            "method_error_m3": abs(at_2h - at_h),
            "not_mapping_at_h_m3": at_h, "not_mapping_at_2h_m3": at_2h,
            "not_mapping_mesh_m3": not_mapping(volume, sym["mesh_iou"][name])}


def symmetry(mesh: trimesh.Trimesh, solid: np.ndarray, grid: Grid, what: str,
             seed: int = 0, iou: dict | None = None) -> dict:
    """Mesh and voxel IoUs, and the centroid's distance from the z axis, of one workspace
    (``iou``: its mesh IoUs, if already measured)."""
    c = mesh.center_mass
    return {
        "mesh_iou": mesh_iou(mesh, what) if iou is None else iou,
        "voxel_iou": voxel_iou(solid, grid, seed),
        # The same at twice the voxel: a shortfall from 1 that about doubles is the voxel's.
        "voxel_iou_at_2h": voxel_iou(*coarsen_majority(solid, grid), seed),
        "centroid_offset_from_z_axis_m": float(np.hypot(c[0], c[1])),
    }


NOTE = ("The design maps onto itself under these transforms (legs at -30, 90, 210 deg, the same "
        "limits on every leg), so the true workspace has IoU exactly 1 with each copy; what the "
        "values miss of 1 is the method's own error (voxel size, boundary sampling, marching "
        "cubes). Mesh IoU by manifold3d intersection (union by |A| + |B| - |A n B|; for the "
        "turns the solid is first simplified to 0.1 mm, which moves the IoU by about 3e-6); "
        "voxel IoU by moving random points of the solid and looking them up in the unmoved "
        "grid.")
NOTE_ASYMMETRIC = (
    "The design maps onto itself only under the transforms marked symmetric (the turns need "
    "three equal legs, the mirror equal legs 1 and 3 and an untwisted inner base); for those "
    "the true IoU is 1 and the shortfall is the method's own error. Under the others the "
    "workspace need not map onto itself: the volume that does not is measured on the voxel "
    "solid at h and 2h and extrapolated (the method's own part grows with the voxel, the "
    "design's does not), with the change from h to 2h as the method's error. Mesh IoU by "
    "manifold3d intersection (union by |A| + |B| - |A n B|; for the turns the solid is "
    "first simplified to 0.1 mm, which moves the IoU by about 3e-6); voxel IoU by moving "
    "random points of the solid and looking them up in the unmoved grid.")


def design_symmetries(machine) -> dict[str, bool]:
    """Which of TRANSFORMS map the design onto itself: the turns when all three legs are
    alike, the mirror x -> -x when legs 1 and 3 are and the inner base is not twisted."""
    return {"rotate_120": machine.equal_legs, "rotate_240": machine.equal_legs,
            "mirror_x": machine.mirror_legs}


def symmetry_report(parts: list[tuple[str, str, trimesh.Trimesh, np.ndarray, Grid, float]],
                    symmetric: dict[str, bool], seed: int = 0, tell=lambda _: None) -> dict:
    """The symmetry section of the report: for each (key, name, mesh, solid, grid, volume) of
    ``parts`` (the dense workspace, the paper envelope) its :func:`symmetry`, and for each
    transform under which the design is not symmetric (``symmetric``) its :func:`asymmetry`."""
    out = {
        "expected_iou": 1.0,
        "transforms": {"rotate_120": "turned 120 deg about z", "rotate_240": "turned 240 deg "
                       "about z", "mirror_x": "mirrored x -> -x (the plane through leg 2)"},
        "note": NOTE if all(symmetric.values()) else NOTE_ASYMMETRIC,
    }
    if not all(symmetric.values()):
        out["design_symmetric"] = dict(symmetric)
    tell("booleans")
    ious = mesh_ious([(mesh, name) for _, name, mesh, *_ in parts])
    for (key, name, mesh, solid, grid, volume), iou in zip(parts, ious, strict=True):
        tell(name)
        out[key] = symmetry(mesh, solid, grid, name, seed, iou)
        out[key]["voxel_m"] = grid.h
        broken = [t for t, ok in symmetric.items() if not ok]
        if broken:
            out[key]["asymmetry"] = {t: asymmetry(volume, out[key], t) for t in broken}
    return out
