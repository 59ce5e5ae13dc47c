"""``wscli sweep`` end to end on each bundled design: wall time, peak memory, time per stage.

Prints one JSON line. Run: python benchmarks/sweep.py [CONFIG ...] [--repeat N]

Each run is a separate process (``wscli sweep CONFIG --quiet --out TMP``), so its peak
resident memory is its own. The first run of a design may include numba's compilation when
the on-disk cache is cold (a fresh install); it is reported as ``first_run_s`` and the
figures are the best of the following ``--repeat`` runs. Targets: the workspace (issue 3)
under 30 s, under 4 GiB, volume error estimate under 1 % of the volume; the analysis stage
(issue 4: symmetry, singularity maps, pictures) under 30 s. The workspace time is the wall
time less the analysis stages.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = [ROOT / "configs" / "paper.yaml", ROOT / "configs" / "long-links.yaml"]
TARGETS = {"workspace_s": 30.0, "peak_gib": 4.0, "relative_error": 0.01, "analysis_s": 30.0}
#: The stages of issue 4 ("this stage" of its speed target).
ANALYSIS_STAGES = ("symmetry", "singularity maps", "pictures")


def child(config: str, out: str) -> None:
    """Run the sweep in this process, then report this process's peak memory."""
    from wscli.cli import app

    start = time.perf_counter()
    try:
        app(["sweep", config, "--quiet", "--out", out], standalone_mode=False)
    finally:
        wall = time.perf_counter() - start
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
        sys.stderr.write(json.dumps({"wall_s": wall, "peak_bytes": peak}) + "\n")


def run_once(config: Path, out: Path) -> dict:
    proc = subprocess.run([sys.executable, __file__, "--child", str(config), str(out)],
                          capture_output=True, text=True, check=False)
    if proc.returncode:
        raise SystemExit(f"sweep failed on {config}: {proc.stderr.strip()}")
    stats = json.loads(proc.stderr.strip().splitlines()[-1])
    rep = json.loads((out / "report.json").read_text())
    return {"wall_s": stats["wall_s"], "peak_gib": stats["peak_bytes"] / 2**30, "report": rep}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("configs", nargs="*", type=Path, default=DEFAULT)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(*args.child)
        return
    designs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for config in args.configs:
            out = Path(tmp) / config.stem
            first = run_once(config, out)
            runs = [run_once(config, out) for _ in range(args.repeat)]
            best = min(runs, key=lambda r: r["wall_s"])
            rep = best["report"]
            rel = rep["volume_error_m3"] / rep["volume_m3"]
            analysis = sum(rep["timings_s"][k] for k in ANALYSIS_STAGES)
            entry = {
                "wall_s": round(best["wall_s"], 2),
                "workspace_s": round(best["wall_s"] - analysis, 2),
                "analysis_s": round(analysis, 2),
                "wall_s_runs": [round(r["wall_s"], 2) for r in runs],
                "first_run_s": round(first["wall_s"], 2),
                "peak_gib": round(max(r["peak_gib"] for r in [first, *runs]), 3),
                "stages_s": rep["timings_s"],
                "volume_m3": rep["volume_m3"],
                "volume_error_m3": rep["volume_error_m3"],
                "relative_error": rel,
                "voxel_error_m3": rep["dense"]["volume"]["voxel_error_m3"],
                "sampling_error_m3": rep["dense"]["volume"]["sampling_error_m3"],
                "voxel_m": rep["dense"]["voxel_m"],
                "pairs_marked": rep["dense"]["pairs"],
            }
            entry["targets_met"] = {
                "workspace_s": entry["workspace_s"] < TARGETS["workspace_s"],
                "analysis_s": entry["analysis_s"] < TARGETS["analysis_s"],
                "peak_gib": entry["peak_gib"] < TARGETS["peak_gib"],
                "relative_error": rel < TARGETS["relative_error"],
            }
            designs[rep["name"]] = entry
    print(json.dumps({"benchmark": "sweep", "targets": TARGETS, "designs": designs,
                      "cpus": os.cpu_count(), "machine": platform.machine(),
                      "python": platform.python_version()}))


if __name__ == "__main__":
    main()
