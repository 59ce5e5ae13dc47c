"""How far the paper's procedure (Section 7) is from the true reachable workspace."""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from wscli.analysis.symmetry import checked, manifold
from wscli.grid import Grid
from wscli.sweep.paper import Envelope


def missed(dense: trimesh.Trimesh, paper: trimesh.Trimesh) -> dict:
    """What each solid has outside the other, by a manifold3d intersection of the two
    sub-voxel surfaces (|A \\ B| = |A| - |A n B|)."""
    a = manifold(dense.vertices, dense.faces, "dense workspace")
    b = manifold(paper.vertices, paper.faces, "paper envelope")
    both = checked(a ^ b, "dense workspace n paper envelope", True).volume()
    return {"dense_outside_paper_m3": a.volume() - both,
            "paper_outside_dense_m3": b.volume() - both,
            "missed_fraction": (a.volume() - both) / a.volume(),
            "paper_envelope_outside_dense_fraction": (b.volume() - both) / b.volume()}


def compare(mesh: trimesh.Trimesh, env: Envelope, grid: Grid, outside: float) -> dict:
    """How far the dense boundary lies from the paper's surfaces: distance from each dense
    mesh vertex to the nearest point on the triangulated 2-face surfaces."""
    if not len(env.surface_points):
        return {"distance_m": None}
    dist, _ = cKDTree(env.surface_points).query(mesh.vertices, workers=-1)
    return {
        "paper_envelope_outside_dense_fraction": float(outside),
        "distance_dense_boundary_to_paper_surfaces_m": {
            "median": float(np.median(dist)), "p90": float(np.percentile(dist, 90)),
            "max": float(dist.max()),
            "within_two_voxels": float(np.mean(dist <= 2.0 * grid.h))},
        "distance_method": "dense mesh vertices to paper-surface points spaced at most half a "
                           "voxel on the triangulated 2-face grids (one kept per voxel)",
    }
