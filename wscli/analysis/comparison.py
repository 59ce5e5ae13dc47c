"""How far the paper's procedure (Section 7) is from the true reachable workspace."""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from wscli.analysis.symmetry import checked, solid_of
from wscli.grid import Grid


def missed(dense: trimesh.Trimesh, paper: trimesh.Trimesh) -> dict:
    """What each solid has outside the other, by a manifold3d intersection of the two
    sub-voxel surfaces (|A \\ B| = |A| - |A n B|)."""
    a = solid_of(dense, "dense workspace")
    b = solid_of(paper, "paper envelope")
    both = checked(a ^ b, "dense workspace n paper envelope", True).volume()
    return {"dense_outside_paper_m3": a.volume() - both,
            "paper_outside_dense_m3": b.volume() - both,
            "missed_fraction": (a.volume() - both) / a.volume(),
            "paper_envelope_outside_dense_fraction": (b.volume() - both) / b.volume()}


#: Nearest triangles (by centroid) searched per point for its exact distance.
CANDIDATES = 12
#: Dense mesh vertices whose distance to the paper's surfaces is measured (a seeded sample:
#: the statistics need no more, and far points cost many candidate triangles each).
COMPARED = 3000


def distance_to_triangles(points: np.ndarray, triangles: np.ndarray,
                          max_edge: float | None = None) -> np.ndarray:
    """(N,) distance [m] from each point to the nearest of (T, 3, 3) triangles, exactly:
    point-triangle distances (trimesh) to the CANDIDATES triangles of nearest centroid, and,
    for the points where a triangle further off could still be nearer (its centroid within
    the best distance plus the largest centroid-to-vertex radius), to all such triangles."""
    # Split the triangles longer than ``max_edge``, so that no large one widens every
    # point's candidate set (the split triangles cover the same surface).
    edges = np.linalg.norm(triangles - np.roll(triangles, 1, axis=1), axis=2)
    limit = float(np.median(edges)) if max_edge is None else max_edge
    if edges.max() > limit:
        v, f = trimesh.remesh.subdivide_to_size(triangles.reshape(-1, 3),
                                                np.arange(3 * len(triangles)).reshape(-1, 3),
                                                max_edge=limit)
        triangles = v[f]
    centre = triangles.mean(axis=1)
    radius = float(np.linalg.norm(triangles - centre[:, None, :], axis=2).max())
    tree = cKDTree(centre)

    def exact(p, tri_idx):
        near = trimesh.triangles.closest_point(triangles[tri_idx], p)
        return np.linalg.norm(near - p, axis=1)

    best = np.full(len(points), np.inf)
    todo = np.arange(len(points))
    for k in (CANDIDATES, 8 * CANDIDATES):
        k = min(k, len(triangles))
        far, idx = tree.query(points[todo], k=k, workers=-1)
        far, idx = far.reshape(len(todo), k), idx.reshape(len(todo), k)
        d = exact(np.repeat(points[todo], k, axis=0), idx.ravel()).reshape(len(todo), k)
        best[todo] = np.minimum(best[todo], d.min(axis=1))
        if k == len(triangles):
            return best
        todo = todo[far[:, -1] < best[todo] + radius]
        if not len(todo):
            return best
    # The rest: every triangle whose centroid is within reach, in one batch.
    lists = tree.query_ball_point(points[todo], best[todo] + radius, workers=-1)
    counts = np.array([len(c) for c in lists])
    cand = np.concatenate([np.asarray(c, dtype=np.int64) for c in lists])
    d = exact(np.repeat(points[todo], counts, axis=0), cand)
    starts = np.r_[0, np.cumsum(counts)[:-1]]
    best[todo] = np.minimum(best[todo], np.minimum.reduceat(d, starts))
    return best


def compare(mesh: trimesh.Trimesh, triangles: np.ndarray, grid: Grid, outside: float) -> dict:
    """How far the dense boundary lies from the paper's surfaces: the distance from dense
    mesh vertices (a seeded sample of COMPARED) to the nearest of the triangulated 2-face
    surfaces (T, 3, 3)."""
    if not len(triangles):
        return {"distance_m": None}
    v = np.asarray(mesh.vertices)
    pick = np.random.default_rng(0).choice(len(v), min(COMPARED, len(v)), replace=False)
    dist = distance_to_triangles(v[pick], triangles)
    return {
        "paper_envelope_outside_dense_fraction": float(outside),
        "distance_dense_boundary_to_paper_surfaces_m": {
            "median": float(np.median(dist)), "p90": float(np.percentile(dist, 90)),
            "max": float(dist.max()),
            "within_two_voxels": float(np.mean(dist <= 2.0 * grid.h))},
        "distance_method": f"exact distance from each of {len(pick)} random dense mesh "
                           f"vertices (seeded) to the nearest triangle of the paper's "
                           f"triangulated 2-face grids",
    }
