"""Issue 13's target: a constrained sweep takes at most twice the ideal sweep of the same
design, at default settings. Prints one JSON line.

Run: python benchmarks/constrained.py [--repeat N]

The ideal design is configs/paper.yaml, the constrained one configs/paper-built.yaml (the
same machine with the constraints section). Each run is a separate ``wscli sweep`` process,
the kernels already compiled (one run of each first warms the numba cache); the figures are
the best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
IDEAL, BUILT = ROOT / "configs" / "paper.yaml", ROOT / "configs" / "paper-built.yaml"
TARGET_RATIO = 2.0


def run(config: Path) -> tuple[float, dict]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "wscli", "sweep", str(config), "--quiet",
                        "--out", str(out)], check=True, capture_output=True)
        wall = time.perf_counter() - start
        return wall, json.loads((out / "report.json").read_text())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()
    for config in (IDEAL, BUILT):  # warm the compiled kernels' cache
        run(config)
    best = {}
    for config in (IDEAL, BUILT):
        runs = [run(config) for _ in range(max(1, args.repeat))]
        wall, rep = min(runs, key=lambda x: x[0])
        best[config.stem] = {"wall_s": round(wall, 2), "stages_s": rep["timings_s"]}
    c = rep["constrained"]
    ratio = best["paper-built"]["wall_s"] / best["paper"]["wall_s"]
    print(json.dumps({
        "benchmark": "constrained", "machine": {"cores": __import__("os").cpu_count(),
                                                 "python": platform.python_version()},
        "ideal": best["paper"], "constrained": best["paper-built"],
        "ratio": round(ratio, 3), "target_ratio": TARGET_RATIO,
        "target_met": ratio <= TARGET_RATIO,
        "constrained_volume_m3": c["volume_m3"], "constrained_volume_error_m3":
            c["volume_error_m3"], "share_of_ideal": c["share_of_ideal"]}))


if __name__ == "__main__":
    main()
