"""How far the paper's procedure (Section 7) is from the true reachable workspace."""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from wscli.grid import Grid
from wscli.sweep.paper import Envelope
from wscli.sweep.reachable import Workspace


def missed_fraction(ws: Workspace, env: Envelope) -> float:
    """Share of the reachable volume (its voxel solid) outside the paper envelope."""
    return float((ws.solid & ~env.solid).sum() / ws.solid.sum())


def compare(mesh: trimesh.Trimesh, env: Envelope, ws: Workspace, grid: Grid) -> dict:
    """How far the dense boundary lies from the paper's surfaces: distance from each dense
    mesh vertex to the nearest point on the triangulated 2-face surfaces."""
    if not len(env.surface_points):
        return {"distance_m": None}
    dist, _ = cKDTree(env.surface_points).query(mesh.vertices, workers=-1)
    return {
        "paper_envelope_outside_dense_fraction": float(
            (env.solid & ~ws.solid).sum() / max(env.solid.sum(), 1)),
        "distance_dense_boundary_to_paper_surfaces_m": {
            "median": float(np.median(dist)), "p90": float(np.percentile(dist, 90)),
            "max": float(dist.max()),
            "within_two_voxels": float(np.mean(dist <= 2.0 * grid.h))},
        "distance_method": "dense mesh vertices to paper-surface points spaced at most half a "
                           "voxel on the triangulated 2-face grids (one kept per voxel)",
    }
