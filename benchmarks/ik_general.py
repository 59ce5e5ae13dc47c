"""Inverse and forward kinematics of general designs (issue 11), measured in one run.

Prints one JSON line. Run: python benchmarks/ik_general.py [CONFIG] [--poses N]

- home_ik_poses_per_s: batched home-branch IK on the general path (the outer platform pose
  reduction, compiled root search), on ``configs/decoupled.yaml`` by default; target 50,000.
- solve_ik_ms: all-solutions IK of one pose (both families of outer poses, the home-branch
  check of every solution), median and worst over 30 poses; target under 50 ms.
- fk_ratio: composed FK throughput on the general design over that on the paper design
  (compiled path, same batch); target at least 0.8.
The poses are the FK images of seeded random actuator sets inside the box, so every one is
reachable; the IK result is checked against them (its FK gives the pose back).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from wscli.config import load_design
from wscli.geometry import Machine
from wscli.kinematics import ik
from wscli.kinematics.simulator import Simulator

ROOT = Path(__file__).resolve().parents[1]
TARGETS = {"home_ik_poses_per_s": 50_000, "solve_ik_ms": 50.0, "fk_ratio": 0.8}


def _best(fn, repeats: int = 3) -> float:
    fn()  # compile and warm up
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", nargs="?", type=Path, default=ROOT / "configs" / "decoupled.yaml")
    ap.add_argument("--poses", type=int, default=100_000)
    args = ap.parse_args()
    sim = Simulator(Machine.from_design(load_design(args.config)))
    m = sim.machine
    rng = np.random.default_rng(0)
    q = rng.uniform(m.lower, m.upper, (args.poses, 6))
    fk = sim.fk(q, bulk=True)
    o2, R = fk.o2[fk.assembled], fk.R[fk.assembled]

    home = ik.home_ik(sim, o2, R)
    seconds = _best(lambda: ik.home_ik(sim, o2, R))
    good = home.status == ik.REACHABLE
    back = sim.fk(home.q[good], bulk=True)
    pose_error = float(max(np.abs(back.o2 - o2[good]).max(), np.abs(back.R - R[good]).max()))

    single = []
    for k in range(30):
        t = time.perf_counter()
        ik.solve_ik(sim, o2[k], R[k])
        single.append(1e3 * (time.perf_counter() - t))

    paper = Simulator(Machine.from_design(load_design(ROOT / "configs" / "paper.yaml")))
    # The paper design's level home: a three-dimensional continuum of actuator sets.
    t = time.perf_counter()
    try:
        ik.solve_ik(paper, paper.home.o2[0], paper.home.R[0])
    except ik.IKContinuum:
        pass
    level_ms = 1e3 * (time.perf_counter() - t)
    qp = rng.uniform(paper.machine.lower, paper.machine.upper, (args.poses, 6))
    # Interleaved rounds, best of each: the first passes in a process run slow (page faults,
    # the thread pool starting), whichever design comes first.
    general, first = [], []
    for _ in range(3):
        general.append(_best(lambda: sim.fk(q, bulk=True)))
        first.append(_best(lambda: paper.fk(qp, bulk=True)))
    general_rate, paper_rate = args.poses / min(general), args.poses / min(first)

    out = {
        "benchmark": "ik_general",
        "design": m.name,
        "machine": platform.machine(),
        "poses": int(len(o2)),
        "home_ik_poses_per_s": round(len(o2) / seconds),
        "home_ik_reachable": float(good.mean()),
        "home_ik_pose_error": pose_error,
        "solve_ik_ms": {"median": round(float(np.median(single)), 2),
                        "max": round(float(np.max(single)), 2),
                        "paper_level_home": round(level_ms, 2)},
        "fk_samples_per_s": {"general": round(general_rate), "paper": round(paper_rate)},
        "fk_ratio": round(general_rate / paper_rate, 3),
        "targets": TARGETS,
    }
    out["meets"] = {"home_ik_poses_per_s": out["home_ik_poses_per_s"] >= 50_000,
                    "solve_ik_ms_median": out["solve_ik_ms"]["median"] < 50.0,
                    "solve_ik_ms_max": out["solve_ik_ms"]["max"] < 50.0,
                    "fk_ratio": out["fk_ratio"] >= 0.8}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
