"""The motion envelope (issue 12, part 1), measured in one run.

Prints one JSON line. Run: python benchmarks/envelope.py

- envelope_s: ``wscli envelope``'s work (single-DOF excursions from home and the combined
  ranges) on each bundled design with the simulator built (kernels warm); target under 2 s.
- command_s: the whole ``wscli envelope`` process (imports, the home branch, the work).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from wscli.analysis.envelope import envelope
from wscli.config import load_design
from wscli.geometry import Machine
from wscli.kinematics.simulator import Simulator

ROOT = Path(__file__).resolve().parents[1]
TARGET_S = 2.0


def main() -> None:
    out = {"benchmark": "envelope", "target_s": TARGET_S}
    for name in ("paper", "long-links", "decoupled"):
        sim = Simulator(Machine.from_design(load_design(ROOT / "configs" / f"{name}.yaml")))
        envelope(sim, sim.machine.e2)  # warm
        t = time.perf_counter()
        res = envelope(sim, sim.machine.e2)
        out[f"{name}_envelope_s"] = round(time.perf_counter() - t, 3)
        out[f"{name}_alone"] = {k: [round(v["min"], 4), round(v["max"], 4)]
                                for k, v in res["single_dof"].items()}
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "wscli", "envelope",
                        str(ROOT / "configs" / f"{name}.yaml"), "--json"], check=True,
                       capture_output=True)
        out[f"{name}_command_s"] = round(time.perf_counter() - t, 3)
    out["met"] = all(out[f"{n}_envelope_s"] < TARGET_S for n in ("paper", "long-links",
                                                                 "decoupled"))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
