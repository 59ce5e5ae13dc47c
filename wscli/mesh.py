"""Boundary meshes of voxel solids (marching cubes, trimesh), their checks, and mesh files.

Marching cubes accepts anything and returns something: every mesh made here is checked to be
watertight, consistently wound and of positive volume (outward normals) before it is used.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from skimage import measure

from wscli.errors import WscliError
from wscli.grid import Grid

FORMATS = ("stl", "ply", "obj", "glb")


class MeshError(WscliError):
    """A mesh failed a check (not watertight, inconsistent winding, non-positive volume)."""


def from_solid(solid: np.ndarray, grid: Grid, what: str = "mesh") -> trimesh.Trimesh:
    """The boundary of a voxel solid as a closed triangle mesh with outward normals [m].

    The surface passes midway between voxel centres inside and outside (level 0.5 of the
    occupancy), so its volume matches the voxel count up to the corners it cuts.
    """
    # Level 0 of +-h/2 at the centres: midway between inside and outside centres.
    return from_field(np.where(solid, -0.5, 0.5).astype(np.float32) * np.float32(grid.h),
                      grid, what)


def from_field(f: np.ndarray, grid: Grid, what: str = "mesh") -> trimesh.Trimesh:
    """The level 0 surface of an implicit function sampled at the voxel centres (negative
    inside) as a closed triangle mesh with outward normals [m] (:mod:`wscli.surface`)."""
    if not (f < 0).any():
        raise MeshError(f"{what}: the solid is empty")
    top = float(max(f.max(), grid.h))
    padded = np.pad(f.astype(np.float32), 1, constant_values=top)
    # A value of exactly 0 puts a vertex on a grid node, shared by the triangles of several
    # cubes that then degenerate; nudged outward by far less than float32 resolution at 1 m.
    padded[padded == 0.0] = np.float32(1e-9 * grid.h)
    verts, faces, _, _ = measure.marching_cubes(padded, level=0.0, spacing=(grid.h,) * 3,
                                                method="lewiner")
    verts = verts + grid.origin - 0.5 * grid.h
    # Marching cubes makes one vertex per cube edge crossed: already merged. Merging by
    # position instead would join two crossings a hair apart on a sub-voxel surface and
    # break the surface there.
    mesh = trimesh.Trimesh(verts, faces, process=False)
    if mesh.volume < 0:
        mesh.invert()
    check(mesh, what)
    return mesh


def check(mesh: trimesh.Trimesh, what: str = "mesh") -> None:
    """Raise MeshError unless the mesh is watertight, consistently wound, of positive volume."""
    if not mesh.is_watertight:
        raise MeshError(f"{what}: not watertight")
    if not mesh.is_winding_consistent:
        raise MeshError(f"{what}: inconsistent face winding")
    if not mesh.volume > 0:
        raise MeshError(f"{what}: volume {mesh.volume:.6g} m^3 is not positive")


def describe(mesh: trimesh.Trimesh) -> dict:
    """Volume, area, counts, checks, bounds and centroid (of the enclosed solid) of a mesh."""
    return {
        "volume_m3": float(mesh.volume),
        "area_m2": float(mesh.area),
        "vertices": int(len(mesh.vertices)),
        "faces": int(len(mesh.faces)),
        "watertight": bool(mesh.is_watertight),
        "winding_consistent": bool(mesh.is_winding_consistent),
        "bbox_min": [float(v) for v in mesh.bounds[0]],
        "bbox_max": [float(v) for v in mesh.bounds[1]],
        "centroid": [float(v) for v in mesh.center_mass],
    }


def describe_surface(surface, solid: np.ndarray, grid: Grid, volume) -> dict:
    """:func:`describe` of a sub-voxel surface (:mod:`wscli.surface`), with the voxel solid it
    refines and the check that its volume is the reported one (``volume``, a Volume)."""
    d = describe(surface.mesh)
    d["voxel_m"] = grid.h
    d["voxel_solid_m3"] = float(solid.sum()) * grid.h**3
    d["surface"] = dict(surface.info)
    d["mesh_minus_reported_m3"] = d["volume_m3"] - volume.value_m3
    d["agrees_with_reported"] = bool(abs(d["mesh_minus_reported_m3"]) <= volume.error_m3)
    return d


def encode(mesh: trimesh.Trimesh, fmt: str, ascii: bool = False) -> bytes:
    """The mesh as file bytes. fmt : stl | ply | obj | glb; ascii : text STL/PLY (OBJ is
    always text, GLB always binary)."""
    if fmt not in FORMATS:
        raise ValueError(f"unknown mesh format {fmt!r}; choose one of {', '.join(FORMATS)}")
    if fmt == "stl":
        data = mesh.export(file_type="stl_ascii" if ascii else "stl")
    elif fmt == "ply":
        data = mesh.export(file_type="ply", encoding="ascii" if ascii else "binary")
    elif fmt == "obj":
        data = mesh.export(file_type="obj", include_normals=False, include_texture=False)
    else:
        data = trimesh.Scene(mesh).export(file_type="glb")
    return data.encode() if isinstance(data, str) else data


def points_ply(points: np.ndarray) -> bytes:
    """(N, 3) points [m] as a binary PLY point cloud."""
    return trimesh.PointCloud(np.asarray(points, dtype=float)).export(file_type="ply")


def load(path: Path) -> trimesh.Trimesh:
    """A mesh file as one Trimesh (scenes, as GLB loads, are concatenated)."""
    loaded = trimesh.load(str(path), force="mesh", process=True)
    if not isinstance(loaded, trimesh.Trimesh) or not len(loaded.faces):
        raise MeshError(f"{path}: holds no triangle mesh")
    return loaded
