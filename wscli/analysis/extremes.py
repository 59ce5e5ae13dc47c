"""The extreme points of the reachable workspace and the actuator limits (or the fold) they
are reached with: what bounds the workspace in each direction."""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, cKDTree

from wscli.geometry import Machine
from wscli.sweep.reachable import Workspace


def _vec(v) -> list[float]:
    return [float(x) for x in v]


#: Directions of the extreme points reported (the support points of the workspace).
EXTREME_DIRECTIONS = {"highest": (0, 0, 1), "lowest": (0, 0, -1), "+x": (1, 0, 0),
                      "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0)}


def _limit_labels(q: np.ndarray, lo, hi, on_fold: bool = False) -> list[str]:
    """Per leg: at its min, its max, inside (or on the fold, for an outer pose there)."""
    lo, hi = np.broadcast_to(lo, (3,)), np.broadcast_to(hi, (3,))
    span = hi - lo
    labels = ["min" if abs(v - a) < 1e-9 * s + 1e-12 else
              "max" if abs(v - b) < 1e-9 * s + 1e-12 else "inside"
              for v, a, b, s in zip(q, lo, hi, span, strict=True)]
    if on_fold:
        labels = [x if x != "inside" else "fold" for x in labels]
    return labels


#: Outer poses per product with the inner hull's vertices: a block of values the size of the
#: second-level cache (128 x 1,225 coarse vertices: 1.2 MB on long-links; half as many rows
#: with all 10,081). Blocks of 4,096 and 512 rows, 40 MB each, were read back from memory for
#: their maxima and minima, and took three times as long (2.4-2.8 s against 0.7-1.3 s).
_ROWS = 128


def extreme_points(ws: Workspace, machine: Machine) -> dict:
    """The sampled workspace's extreme point along each of EXTREME_DIRECTIONS and which
    actuator limits (or the fold) it is reached with: a reading of what bounds the workspace.

    Exact over all sampled pairs. For a direction u the best inner point for an outer pose is
    a vertex of the inner samples' convex hull. A first pass pairs every outer pose with the
    hull vertices of the coarsest nested inner lattice, a lower bound L_a of its best value;
    no pose can beat that by more than d, the largest distance from a hull vertex to the
    nearest coarse one. Only poses with L_a >= max L - d are then paired with the whole hull.
    """
    hull = ConvexHull(ws.inner.o).vertices
    coarse = ws.inner.level == ws.inner.level.max()  # the coarsest nested lattice
    sub = np.flatnonzero(coarse)[ConvexHull(ws.inner.o[coarse]).vertices]
    slack = float(cKDTree(ws.inner.o[sub]).query(ws.inner.o[hull])[0].max())
    # Along -u every value is the negation of the one along u, exactly (IEEE negation): one
    # product per axis gives both directions' lower bounds (its row maxima and minima).
    lower = {}
    for name, u in EXTREME_DIRECTIONS.items():
        if name in lower:
            continue
        u = np.asarray(u, dtype=float)
        w = np.einsum("nji,j->ni", ws.outer.R, u)  # R1^T u per outer pose
        hi_, lo_ = [], []
        for s in range(0, len(w), _ROWS):
            values = w[s:s + _ROWS] @ ws.inner.o[sub].T
            hi_.append(values.max(axis=1))
            lo_.append(values.min(axis=1))
        base = ws.outer.o @ u
        lower[name] = np.concatenate(hi_) + base
        opposite = next(k for k, v in EXTREME_DIRECTIONS.items() if np.array_equal(v, -u))
        lower[opposite] = -np.concatenate(lo_) - base
    out = {}
    for name, u in EXTREME_DIRECTIONS.items():
        u = np.asarray(u, dtype=float)
        w = np.einsum("nji,j->ni", ws.outer.R, u)
        base = ws.outer.o @ u
        cand = np.flatnonzero(lower[name] >= lower[name].max() - slack)
        exact = np.concatenate([np.max(w[c] @ ws.inner.o[hull].T, axis=1)
                                for c in np.array_split(cand, max(1, len(cand) // (_ROWS // 2)))])
        a = int(cand[np.argmax(exact + base[cand])])
        b = int(hull[np.argmax(ws.inner.o[hull] @ w[a])])
        theta, r = ws.outer.q[a], ws.inner.q[b]
        point = ws.outer.o[a] + ws.outer.R[a] @ ws.inner.o[b]
        out[name] = {
            "direction": _vec(u),
            "point": _vec(point),
            "theta_deg": _vec(np.rad2deg(theta)),
            "r": _vec(r),
            "theta_at": _limit_labels(theta, *machine.theta_limits, bool(ws.outer.on_fold[a])),
            "r_at": _limit_labels(r, *machine.r_limits),
        }
    return out


def beyond_mesh(extremes: dict, vertices: np.ndarray) -> dict:
    """Each extreme point's reach past the mesh along its direction u [m]: p . u less the
    largest v . u of the mesh's vertices (its extent that way; > 0 where the reachable point
    lies beyond the mesh, < 0 where the mesh reaches further than any sample found). Where
    the workspace comes to a sharp rim or tip the sub-voxel surface can stop short of the
    reach the samples prove: measured on the paper design, 15 mm at its +-x rim at voxel
    0.02 m and 7 mm at 0.01 m, but 7 then 10 mm at +y and -2 then 12 mm at the top."""
    V = np.asarray(vertices, dtype=float)
    return {name: float(np.dot(e["point"], e["direction"]) - (V @ np.asarray(e["direction"])
                                                               ).max())
            for name, e in extremes.items()}
