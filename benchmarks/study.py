"""Design studies on Dask (issue 17): variants per minute at 1 and 2 workers, the scaling
efficiency, and the per-variant overhead against a bare ``wscli sweep`` of the same variant.
Prints one JSON line.

Run: python benchmarks/study.py [STUDY] [--variants N]

The study (default configs/studies/links.yaml, its first N variants, default 8) runs twice
from an empty folder, on a LocalCluster of 1 and then 2 worker processes (the kernels
already compiled: a bare sweep warms the numba cache first). Throughput counts the whole
command (cluster start included). Overhead: the mean wall time a variant takes on a worker
against one bare ``wscli sweep`` of the same variant in a fresh process (which also draws
the pictures the study leaves out), and the whole study's wall time against the sum of its
variants' times on the workers.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
TARGET_EFFICIENCY = 0.8


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("study", nargs="?", default=str(ROOT / "configs" / "studies" / "links.yaml"))
    ap.add_argument("--variants", type=int, default=8)
    args = ap.parse_args()
    import pyarrow.parquet as pq

    from wscli.study.spec import load_study

    spec = load_study(args.study)
    raw = yaml.safe_load(Path(args.study).read_text())
    raw["base"] = str((Path(args.study).parent / raw["base"]).resolve())
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # A subset: the first N variants of a random sampler over the same ranges.
        raw.update(sampler="random", samples=args.variants, seed=1)
        path = tmp / "study.yaml"
        path.write_text(yaml.safe_dump(raw))
        first = load_study(path).variants()[0]
        design = tmp / "variant.yaml"
        design.write_text(yaml.safe_dump(first.design))
        subprocess.run([sys.executable, "-m", "wscli", "sweep", str(design), "--quiet",
                        "--out", str(tmp / "warm")], check=True, capture_output=True)
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "wscli", "sweep", str(design), "--quiet",
                        "--out", str(tmp / "bare")], check=True, capture_output=True)
        bare = time.perf_counter() - start
        runs = {}
        for workers in (1, 2):
            out = tmp / f"w{workers}"
            start = time.perf_counter()
            subprocess.run([sys.executable, "-m", "wscli", "study", str(path), "--out", str(out),
                            "--quiet", "--workers", str(workers)], check=True,
                           capture_output=True)
            wall = time.perf_counter() - start
            rows = pq.read_table(out / "study.parquet").to_pylist()
            on_workers = sum(r["wall_s"] for r in rows)
            runs[workers] = {"wall_s": round(wall, 2), "variants": len(rows),
                             "variants_per_min": round(60 * len(rows) / wall, 2),
                             "mean_variant_s": round(on_workers / len(rows), 2),
                             "worker_busy_share": round(on_workers / (workers * wall), 3)}
    eff = runs[2]["variants_per_min"] / (2 * runs[1]["variants_per_min"])
    print(json.dumps({
        "benchmark": "study", "study": spec.name, "cores": os.cpu_count(),
        "fidelity": spec.fidelity, "metrics": spec.metrics, "runs": runs,
        "scaling_efficiency": round(eff, 3), "target_efficiency": TARGET_EFFICIENCY,
        "target_met": eff >= TARGET_EFFICIENCY,
        "bare_sweep_s": round(bare, 2),
        "per_variant_overhead_vs_bare": round(runs[1]["mean_variant_s"] / bare - 1, 3)}))


if __name__ == "__main__":
    main()
