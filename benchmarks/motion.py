"""Motion and actuator sizing (issue 14), measured in one run.

Prints one JSON line. Run: python benchmarks/motion.py [CONFIG]

- trajectory_1000_s: ``wscli motion``'s work (home-branch IK of every step, the follower,
  rates, accelerations, efforts) for a 1,000-step sinusoid in all six DOFs about a
  well-conditioned pose of the paper design (configs/trajectories/sinusoids.yaml), kernels
  warm; target under 1 s. The path is feasible throughout, so every step is computed.
- section8_s: the same for the bundled paper Section 8 trajectory (401 steps; it stops at the
  theta_1 limit near 0.84 s).
- loads_s: ``wscli loads``'s work (the constant-orientation workspace found afresh, its 3-D
  grid solved, static and peak efforts), kernels warm; target under 10 s.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from wscli.config import load_design
from wscli.dynamics import Bodies
from wscli.geometry import Machine
from wscli.kinematics.simulator import Simulator
from wscli.motion import run
from wscli.trajectory import load_trajectory

ROOT = Path(__file__).resolve().parents[1]
TARGETS = {"trajectory_1000_s": 1.0, "loads_s": 10.0}
SINUSOID = ROOT / "configs" / "trajectories" / "sinusoids.yaml"

def _best(fn, repeats: int = 3):
    out = fn()  # compile and warm up
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("config", nargs="?", default=str(ROOT / "configs" / "paper.yaml"))
    args = ap.parse_args()
    from wscli.analysis import loads

    design = load_design(args.config)
    sim = Simulator(Machine.from_design(design))
    bodies = Bodies.from_section(design.dynamics)
    home = sim.home
    sinusoid = load_trajectory(SINUSOID, home.o2[0], home.R[0])
    section8 = load_trajectory(ROOT / "configs" / "trajectories" / "paper-section8.yaml",
                               home.o2[0], home.R[0])
    e2 = sim.machine.e2
    t_sin, res = _best(lambda: run(sim, sinusoid, bodies, e2))
    t_s8, res8 = _best(lambda: run(sim, section8, bodies, e2))
    t_loads, sized = _best(lambda: loads.of_design(sim, design), repeats=1)
    out = {
        "benchmark": "motion",
        "config": Path(args.config).name,
        "trajectory_steps": int(len(sinusoid.t)),
        "trajectory_feasible_steps": int(res.feasible.sum()),
        "trajectory_1000_s": round(t_sin, 4),
        "section8_steps": int(len(section8.t)),
        "section8_feasible_until_s": res8.feasible_until_s,
        "section8_s": round(t_s8, 4),
        "loads_s": round(t_loads, 3),
        "loads_points": sized.summary["grid_points_reachable"],
        "targets": TARGETS,
        "met": {"trajectory_1000_s": t_sin < TARGETS["trajectory_1000_s"],
                "loads_s": t_loads < TARGETS["loads_s"]},
        "machine": platform.machine(),
        "numpy": np.__version__,
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
