"""Clearance between link capsules and a chair given as a closed mesh, by python-fcl (a BVH of
the mesh against fcl capsules), DESIGN.md s.8.

Why fcl: at the sweep's query counts it was the one library that agreed with a dense
brute-force check (capsule axes against 400,000 surface samples: within 6e-5 m) at
89 us a query on this machine; coal's functor took 47 us but in our use differed by up to
0.15 m, and trimesh's CollisionManager (fcl underneath, a mesh per capsule) 16 ms.

fcl measures the distance to the mesh's surface; a capsule wholly inside the closed mesh is
found by the winding number of its first end (the sum of the triangles' solid angles, van
Oosterom and Strackee) and counts as penetrating by that distance. Queries are made only
where the mesh's bounding box (whose clearance bounds the mesh's from below) is within the
clearance cap: elsewhere the box's clearance, clipped, stands.
"""

from __future__ import annotations

import numpy as np


def winding(mesh, points: np.ndarray) -> np.ndarray:
    """(N,) winding numbers of points about a closed mesh (1 inside, 0 outside)."""
    tri = np.asarray(mesh.triangles)  # (F, 3, 3)
    out = np.empty(len(points))
    for start in range(0, len(points), 256):
        p = points[start:start + 256]
        a, b, c = (tri[None, :, k, :] - p[:, None, :] for k in range(3))
        la, lb, lc = (np.linalg.norm(v, axis=-1) for v in (a, b, c))
        det = np.einsum("nfi,nfi->nf", a, np.cross(b, c))
        den = la * lb * lc + np.einsum("nfi,nfi->nf", a, b) * lc \
            + np.einsum("nfi,nfi->nf", b, c) * la + np.einsum("nfi,nfi->nf", c, a) * lb
        out[start:start + 256] = np.arctan2(det, den).sum(axis=1) / (2 * np.pi)
    return out


class _Scene:
    """The mesh's BVH and one fcl capsule per leg body, reused across queries."""

    def __init__(self, mesh):
        import fcl

        self.fcl = fcl
        bvh = fcl.BVHModel()
        bvh.beginModel(len(mesh.vertices), len(mesh.faces))
        bvh.addSubModel(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int32))
        bvh.endModel()
        self.mesh = fcl.CollisionObject(bvh, fcl.Transform())
        self.request = fcl.DistanceRequest()


_SCENES: dict[int, _Scene] = {}


def _frame(p: np.ndarray, q: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(length, rotation taking z to p->q, midpoint) of a segment."""
    d = q - p
    length = float(np.linalg.norm(d))
    z = d / max(length, 1e-300)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return length, np.column_stack([x, np.cross(z, x), z]), 0.5 * (p + q)


def mesh_clearances(hw, start: np.ndarray, end: np.ndarray, o2: np.ndarray, R: np.ndarray,
                    cap: float = 0.25) -> np.ndarray:
    """(N, Pc) clearance [m] of the capsules hw.chair_pairs from the chair mesh (in {n21};
    the chair frame o2 (N, 3), R (N, 3, 3))."""
    from wscli.kinematics import constraints as C

    mesh = hw.chair_mesh
    scene = _SCENES.setdefault(id(mesh), _Scene(mesh))
    fcl = scene.fcl
    lo, hi = mesh.bounds
    which = hw.chair_pairs
    N = len(start)
    out = np.empty((N, len(which)))
    # The bounding box's clearance first: a lower bound on the mesh's.
    C._chair_clearances(start, end, hw.radius, which, np.ascontiguousarray(o2),
                        np.ascontiguousarray(R), 0.5 * (lo + hi), 0.5 * (hi - lo), cap, 30, out)
    todo = np.argwhere(np.isfinite(out) & (out < cap))
    if not len(todo):
        return out
    n, k = todo[:, 0], todo[:, 1]
    body = which[k]
    # Into {n21}: R^T (x - o2).
    p = np.einsum("nji,nj->ni", R[n], start[n, body] - o2[n])
    q = np.einsum("nji,nj->ni", R[n], end[n, body] - o2[n])
    inside = winding(mesh, p) > 0.5
    for i in range(len(todo)):
        length, rot, mid = _frame(p[i], q[i])
        radius = float(hw.radius[body[i]])
        obj = fcl.CollisionObject(fcl.Capsule(max(radius, 1e-9), length),
                                  fcl.Transform(rot, mid))
        d = fcl.distance(scene.mesh, obj, scene.request, fcl.DistanceResult())
        if d > 0:  # apart from the surface: outside, or wholly inside (penetrating)
            d = -(d + 2 * radius) if inside[i] else d
        else:  # crossing the surface: penetrating, by an unknown depth
            d = -radius
        out[n[i], k[i]] = min(d, cap)
    return out
