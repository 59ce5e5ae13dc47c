"""Distances from a workspace mesh's vertices to the true boundary, found by bisection.

Independent of the sweep: a point x is reachable when some actuator set q in the box, on the
home branch, puts o2 at x (forward kinematics only). Membership is decided by a bound-
constrained Gauss-Newton search for that q (6 unknowns, 3 equations: the minimum-norm step,
with the actuators at a limit that the step would push past frozen), from the nearest images
of a 6-D lattice of the box; a residual below ``TOL_M`` is a witness, so "inside" is certain
and "outside" means no witness was found from any start. For each vertex v with outward
normal n, bisection on t finds the boundary crossing of v + t n within +-``SPAN`` voxels.

Run: python benchmarks/boundary.py CONFIG MESH [--voxel H] [--vertices N] [--above Z]
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np
import trimesh
from scipy.spatial import cKDTree

#: A residual below this is a witness that the point is reached [m].
TOL_M = 1e-9
#: Half-width of the bisection interval along the normal [voxels], and its resolution [m].
SPAN = 1.5
RESOLUTION_M = 2e-5
#: Lattice points per actuator for the starts; starts per point; Gauss-Newton iterations.
LATTICE = 9
STARTS = 16
ITERATIONS = 150
BACKTRACK = 6


def _images(sim, q):
    fk = sim.fk(q, bulk=True)
    o2 = np.where(fk.assembled[:, None], fk.o2, np.nan)
    return o2


def reached(sim, x: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """(N,) whether each target x (N, 3) is reached, searching from starts (N, S, 6)."""
    lo, hi = sim.machine.lower, sim.machine.upper
    n, s = starts.shape[:2]
    q = starts.reshape(-1, 6).copy()
    target = np.repeat(x, s, axis=0)
    eps = 1e-7 * (hi - lo)
    done = np.zeros(len(q), dtype=bool)
    for _ in range(ITERATIONS):
        o2 = _images(sim, q)
        r = o2 - target
        res = np.linalg.norm(r, axis=1)
        done |= res < TOL_M
        todo = ~done & np.isfinite(res)
        if not todo.any():
            break
        qt, rt = q[todo], r[todo]
        J = np.empty((len(qt), 3, 6))
        for k in range(6):
            moved = qt.copy()
            step = np.where(moved[:, k] + eps[k] > hi[k], -eps[k], eps[k])
            moved[:, k] += step
            J[:, :, k] = (_images(sim, moved) - (rt + target[todo])) / step[:, None]
        J = np.nan_to_num(J)
        dq = -np.einsum("nij,nj->ni", np.linalg.pinv(J), rt)
        # Freeze the actuators at a limit the step would push past, and step again.
        at_lo = (qt <= lo + eps) & (dq < 0)
        at_hi = (qt >= hi - eps) & (dq > 0)
        frozen = at_lo | at_hi
        Jf = np.where(frozen[:, None, :], 0.0, J)
        dq = -np.einsum("nij,nj->ni", np.linalg.pinv(Jf), rt)
        # Backtracking: near the fold a full step leaves the home branch (no assembly) or
        # overshoots (the Jacobian is singular there); halve it until the residual drops.
        now = np.linalg.norm(rt, axis=1)
        step = np.ones(len(qt))
        new = np.clip(qt + dq, lo, hi)
        for _ in range(BACKTRACK):
            res_new = np.linalg.norm(_images(sim, new) - target[todo], axis=1)
            bad = ~(res_new < now)
            if not bad.any():
                break
            step = np.where(bad, 0.5 * step, step)
            new = np.where(bad[:, None], np.clip(qt + step[:, None] * dq, lo, hi), new)
        q[todo] = new
    return done.reshape(n, s).any(axis=1)


def boundary_distances(sim, mesh: trimesh.Trimesh, h: float, count: int = 200,
                       seed: int = 0, above: float | None = None) -> dict:
    """Distances [m] from ``count`` random vertices of ``mesh`` to the true boundary along
    their normals (NaN where the crossing is not within +-SPAN voxels); with ``above``, only
    the vertices higher than z = above [m] whose normals point up (a top rim)."""
    rng = np.random.default_rng(seed)
    m = sim.machine
    axes = [np.linspace(m.lower[k], m.upper[k], LATTICE) for k in range(6)]
    lattice = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 6)
    images = _images(sim, lattice)
    ok = np.isfinite(images[:, 0])
    tree, lattice = cKDTree(images[ok]), lattice[ok]
    pool = np.arange(len(mesh.vertices))
    if above is not None:
        pool = pool[(mesh.vertices[:, 2] > above) & (mesh.vertex_normals[:, 2] > 0.5)]
    pick = rng.choice(pool, min(count, len(pool)), replace=False)
    v, n = mesh.vertices[pick], mesh.vertex_normals[pick]

    def member(t):
        x = v + t[:, None] * n
        _, idx = tree.query(x, k=STARTS)
        return reached(sim, x, lattice[idx])

    lo_t, hi_t = np.full(len(v), -SPAN * h), np.full(len(v), SPAN * h)
    inside_lo, inside_hi = member(lo_t), member(hi_t)
    valid = inside_lo & ~inside_hi  # a crossing within the interval
    while np.max(hi_t - lo_t) > RESOLUTION_M:
        mid = 0.5 * (lo_t + hi_t)
        inside = member(mid)
        lo_t = np.where(inside, mid, lo_t)
        hi_t = np.where(inside, hi_t, mid)
    t = np.where(valid, 0.5 * (lo_t + hi_t), np.nan)
    d = np.abs(t[valid])
    return {"vertices": int(len(v)), "crossing_found": int(valid.sum()),
            "median_m": float(np.median(d)) if len(d) else None,
            "p90_m": float(np.percentile(d, 90)) if len(d) else None,
            "max_m": float(d.max()) if len(d) else None,
            "mean_signed_m": float(np.mean(t[valid])) if len(d) else None}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config")
    ap.add_argument("mesh")
    ap.add_argument("--voxel", type=float, default=0.02)
    ap.add_argument("--vertices", type=int, default=200)
    ap.add_argument("--above", type=float, default=None,
                    help="only vertices above this z [m] with upward normals (a top rim)")
    args = ap.parse_args()
    from wscli.config import load_design
    from wscli.geometry import Machine
    from wscli.kinematics.simulator import Simulator

    sim = Simulator(Machine.from_design(load_design(args.config)))
    start = time.perf_counter()
    out = boundary_distances(sim, trimesh.load(args.mesh), args.voxel, args.vertices,
                             above=args.above)
    out["time_s"] = round(time.perf_counter() - start, 2)
    json.dump(out, sys.stdout)
    print()


if __name__ == "__main__":
    main()
