"""Forward-kinematics throughput against a naive one-pose-at-a-time scipy baseline.

Prints one JSON line. Run: python benchmarks/fk_throughput.py [CONFIG] [--samples N]

Our figures use the compiled kernel (wscli/kinematics/batch.py) that FK takes for
batches of MIN_BATCH samples or more; WSCLI_KERNEL=numpy measures the NumPy path instead.
The baseline solves each pose alone with scipy.optimize.fsolve on the same triangle
equations, started from the home solution (no branch tracking at all: it is the cheap
thing a first implementation would do). Our figures are branch-tracked and include the
constraint-residual check and pose assembly of every sample.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
from scipy.optimize import fsolve

from wscli.config import load_design
from wscli.geometry import Machine
from wscli.kinematics.mechanisms import inner_pose, outer_pose
from wscli.kinematics.simulator import Simulator
from wscli.kinematics.triangle import points, residual


def _rate(fn, n: int, repeats: int = 3) -> float:
    fn()  # warm caches and thread pool
    best = min(_timed(fn) for _ in range(repeats))
    return n / best


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def _naive(sim: Simulator, family, atlas, q: np.ndarray, pose, radius) -> tuple[float, float]:
    """Poses per second solving one pose at a time with fsolve; and its agreement with us."""
    psi0 = np.arctan2(atlas.home_cs[1][:, 0], atlas.home_cs[0][:, 0])

    def equations(psi, circ):
        c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]
        rho, z = points(c, s, circ)
        return residual(rho, z, family.side)[:, 0]

    out = np.empty((len(q), 3))
    best = np.inf
    for _ in range(3):  # best of three, as for our own figures: a conservative speedup
        t = time.perf_counter()
        for k in range(len(q)):  # the naive baseline: deliberately one pose at a time
            circ = family.circles(q[k].reshape(3, 1))
            psi = fsolve(equations, psi0, args=(circ,), xtol=1e-13)
            rho, z = points(np.cos(psi)[:, None], np.sin(psi)[:, None], circ)
            out[k] = pose(rho, z, radius)[0][0]
        best = min(best, time.perf_counter() - t)
    return len(q) / best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", nargs="?", default=None)
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--naive-samples", type=int, default=1000)
    args = ap.parse_args()

    t0 = time.perf_counter()
    sim = Simulator(Machine.from_design(load_design(args.config)))
    build = time.perf_counter() - t0
    m = sim.machine
    rng = np.random.default_rng(0)
    q = rng.uniform(m.lower, m.upper, size=(args.samples, 6))

    outer_rate = _rate(lambda: sim.outer_fk(q[:, :3]), len(q))
    inner_rate = _rate(lambda: sim.inner_fk(q[:, 3:]), len(q))
    composed_rate = _rate(lambda: sim.fk(q), len(q))

    few = q[: args.naive_samples]
    naive_outer, o1 = _naive(sim, sim.outer_family, sim.outer_atlas, few[:, :3], outer_pose, m.e1)
    naive_inner, o2 = _naive(sim, sim.inner_family, sim.inner_atlas, few[:, 3:], inner_pose, m.E2)
    naive_composed = 1.0 / (1.0 / naive_outer + 1.0 / naive_inner)
    # Where the naive solve lands on the home branch it must agree with us; count where not.
    ours = sim.fk(few)
    agree_outer = np.linalg.norm(o1 - ours.outer.o, axis=1) < 1e-8
    agree_inner = np.linalg.norm(o2 - ours.inner.o, axis=1) < 1e-8

    print(json.dumps({
        "benchmark": "fk_throughput",
        "design": m.name,
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version(),
                    "numpy": np.__version__},
        "samples": len(q),
        "kernel": os.environ.get("WSCLI_KERNEL", "auto"),
        "atlas_build_s": round(build, 3),
        "outer_solves_per_s": round(outer_rate),
        "inner_solves_per_s": round(inner_rate),
        "composed_poses_per_s": round(composed_rate),
        "outer_assembled_fraction": float(sim.outer_fk(q[:100000, :3]).assembled.mean()),
        "naive_outer_solves_per_s": round(naive_outer),
        "naive_inner_solves_per_s": round(naive_inner),
        "naive_composed_poses_per_s": round(naive_composed),
        "speedup_outer": round(outer_rate / naive_outer, 1),
        "speedup_inner": round(inner_rate / naive_inner, 1),
        "speedup_composed": round(composed_rate / naive_composed, 1),
        "naive_agrees_with_home_branch": {"outer": float(agree_outer.mean()),
                                          "inner": float(agree_inner.mean())},
        "target_speedup": 1000,
    }))


if __name__ == "__main__":
    main()
