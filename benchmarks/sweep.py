"""``wscli sweep`` end to end on each bundled design: wall time, peak memory, time per stage,
and how close its volume and its mesh are to the truth.

Prints one JSON line. Run: python benchmarks/sweep.py [CONFIG ...] [--repeat N]
[--no-reference]

Each run is a separate process (``wscli sweep CONFIG --quiet --out TMP``), so its peak
resident memory is its own, and its wall time is what a user waits for (interpreter start
and imports included). The first run compiles the kernels into an empty numba cache (as on a
fresh install) and is reported as ``first_run_s``; the other figures are the best of the
following ``--repeat`` runs, with the kernels cached. ``cpu_s`` is the best run's CPU time
(its forked picture workers included): on 2 cores the wall time cannot fall below half of it.
``machine_speed`` times a fixed pure-Python loop before and after (``spin_s``): this machine's
speed varies by a third from day to day, so compare wall times at similar spin times.

The stages' times (``stages_s``) include the capability parts of issue 12 (tilt-limited,
dexterous, constant-orientation and orientation workspaces), whose whole sweep must stay
under 60 s on the paper design. Targets (issue 15, 2 cores): warm sweep at most 12 s on the
paper design and 25 s on long-links, first run at most 30 s; stated volume error at most
0.5 %, and the true error within it, measured against a reference computed here: the same
method at half the voxel (its own error stated too; the check is |V - V_ref| <= err +
err_ref); the median distance from the mesh's vertices to the true boundary at most 2 mm,
found by bisection along the vertex normals with an independent membership test
(benchmarks/boundary.py). Earlier targets kept: peak memory under 4 GiB.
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
TARGETS = {"wall_s": {"paper": 12.0, "long-links": 25.0}, "first_run_s": 30.0,
           "peak_gib": 4.0, "relative_error": 0.005, "median_vertex_distance_m": 0.002,
           # Issue 12: the whole sweep with the capability parts (the stage "capability").
           "with_capability_wall_s": {"paper": 60.0}}


def child(config: str, out: str) -> None:
    """Run the sweep in this process as the ``wscli`` command does (its entry point, and so
    its exit), then report this process's peak memory."""
    from wscli.__main__ import main as wscli

    start = time.perf_counter()
    sys.argv = ["wscli", "sweep", config, "--quiet", "--out", out]
    try:
        wscli()
    except SystemExit as exc:
        if exc.code:
            raise
    finally:
        wall = time.perf_counter() - start
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux: KiB
        sys.stderr.write(json.dumps({"wall_s": wall, "peak_bytes": peak}) + "\n")


def run_once(config: Path, out: Path, cold: bool = False) -> dict:
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as cache:
        if cold:
            env["NUMBA_CACHE_DIR"] = cache  # an empty cache: every kernel compiles
        start = time.perf_counter()
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        proc = subprocess.run([sys.executable, __file__, "--child", str(config), str(out)],
                              capture_output=True, text=True, check=False, env=env)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode:
        raise SystemExit(f"sweep failed on {config}: {proc.stderr.strip()}")
    stats = json.loads(proc.stderr.strip().splitlines()[-1])
    rep = json.loads((out / "report.json").read_text())
    # CPU seconds of the sweep and of the workers it forks (the pictures): on 2 cores the
    # wall time is at least half of it.
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "in_process_s": stats["wall_s"], "cpu_s": cpu,
            "peak_gib": stats["peak_bytes"] / 2**30, "report": rep}


def reference(config: Path, voxel: float) -> dict:
    """The dense volume at half the voxel, with its stated error."""
    from wscli.config import load_design
    from wscli.geometry import Machine
    from wscli.kinematics.simulator import Simulator
    from wscli.sweep import reachable

    design = load_design(config)
    sim = Simulator(Machine.from_design(design))
    cfg = design.sweep
    start = time.perf_counter()
    ws = reachable.compute(sim, 0.5 * voxel,
                           reachable.Density(cfg.point_spacing_voxels, cfg.pose_spacing_voxels),
                           cfg.interior_samples, cfg.seed)
    return {"voxel_m": 0.5 * voxel, "volume_m3": ws.volume.value_m3,
            "volume_error_m3": ws.volume.error_m3,
            "time_s": round(time.perf_counter() - start, 1)}


def vertex_distances(config: Path, mesh: Path, voxel: float) -> dict:
    import trimesh
    from boundary import boundary_distances

    from wscli.config import load_design
    from wscli.geometry import Machine
    from wscli.kinematics.simulator import Simulator

    sim = Simulator(Machine.from_design(load_design(config)))
    return boundary_distances(sim, trimesh.load(str(mesh)), voxel)


def spin_s() -> float:
    """Seconds of a fixed pure-Python loop, the best of three: how fast this machine is right
    now (it varies from day to day and within a day here), so that figures of different
    days can be compared: 0.69 to 0.79 s on 2026-12-22, a slow day, when the paper design's
    warm sweep took 16 to 25 s."""
    best = float("inf")
    for _ in range(3):
        start = time.perf_counter()
        total = 0
        for i in range(20_000_000):
            total += i
        best = min(best, time.perf_counter() - start)
    return round(best, 2)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("configs", nargs="*", type=Path, default=DEFAULT)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--no-reference", action="store_true",
                    help="skip the finer reference run and the vertex distances")
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        child(*args.child)
        return
    sys.path.insert(0, str(Path(__file__).parent))
    designs = {}
    speed = {"spin_s_before": spin_s()}
    with tempfile.TemporaryDirectory() as tmp:
        for config in args.configs:
            out = Path(tmp) / config.stem
            first = run_once(config, out, cold=True)
            runs = [run_once(config, out) for _ in range(args.repeat)]
            best = min(runs, key=lambda r: r["wall_s"])
            rep = best["report"]
            v = rep["dense"]["volume"]
            rel = rep["volume_error_m3"] / rep["volume_m3"]
            entry = {
                "wall_s": round(best["wall_s"], 2),
                "wall_s_runs": [round(r["wall_s"], 2) for r in runs],
                "in_process_s": round(best["in_process_s"], 2),
                "cpu_s": round(best["cpu_s"], 1),
                "first_run_s": round(first["wall_s"], 2),
                "peak_gib": round(max(r["peak_gib"] for r in [first, *runs]), 3),
                "stages_s": rep["timings_s"],
                "volume_m3": rep["volume_m3"],
                "volume_error_m3": rep["volume_error_m3"],
                "relative_error": rel,
                "sequence_m3": v["sequence"]["volume_m3"],
                "observed_ratio": v["observed_ratio"],
                "mesh_volume_m3": rep["mesh"]["volume_m3"],
                "voxel_m": rep["dense"]["voxel_m"],
                "pairs_marked": rep["dense"]["pairs"],
            }
            limit = TARGETS["wall_s"].get(rep["name"])
            whole = TARGETS["with_capability_wall_s"].get(rep["name"])
            met = {
                "wall_s": None if limit is None else entry["wall_s"] <= limit,
                "with_capability_wall_s": None if whole is None else entry["wall_s"] <= whole,
                "first_run_s": entry["first_run_s"] <= TARGETS["first_run_s"],
                "peak_gib": entry["peak_gib"] < TARGETS["peak_gib"],
                "relative_error": rel <= TARGETS["relative_error"],
            }
            if not args.no_reference:
                ref = reference(config, entry["voxel_m"])
                entry["reference"] = ref
                entry["error_vs_reference_m3"] = rep["volume_m3"] - ref["volume_m3"]
                met["true_error_within_stated"] = bool(
                    abs(entry["error_vs_reference_m3"])
                    <= rep["volume_error_m3"] + ref["volume_error_m3"])
                d = vertex_distances(config, out / "workspace.stl", entry["voxel_m"])
                entry["vertex_to_boundary"] = d
                met["median_vertex_distance_m"] = (d["median_m"] is not None and d["median_m"]
                                                   <= TARGETS["median_vertex_distance_m"])
            entry["targets_met"] = met
            designs[rep["name"]] = entry
    speed["spin_s_after"] = spin_s()
    print(json.dumps({"benchmark": "sweep", "targets": TARGETS, "designs": designs,
                      "machine_speed": speed,
                      "cpus": os.cpu_count(), "machine": platform.machine(),
                      "python": platform.python_version()}))


if __name__ == "__main__":
    main()
