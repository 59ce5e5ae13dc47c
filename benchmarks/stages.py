"""Where a warm sweep's time goes: each stage's start, end and CPU, and how busy the cores are.

Prints one JSON line. Run: python benchmarks/stages.py CONFIG [--threads N] [--skip-pictures]

The sweep runs in this process (``wscli.pipeline.sweep``, the kernels cached: run a sweep
once first), its stages wrapped to record when they start and end. ``cpu_s`` of a stage is
the CPU this process and its children used while it ran: with ``--threads 1`` the stages run
one after another and that is the stage's own (numba's and manifold3d's threads, forked
picture workers included); with two, a stage's figure includes what ran beside it.
``busy_cores`` is the CPU used per 0.5 s of wall time (this process and its live children,
read from /proc every 0.1 s): on 2 cores, what it misses of 2 is idle. Compare runs at
similar ``spin_s`` (as in benchmarks/sweep.py): this machine's speed varies by 2x.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import threading
import time


def _cpu() -> float:
    r, c = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    return r.ru_utime + r.ru_stime + c.ru_utime + c.ru_stime


def _cpu_with_live_children() -> float:
    """This process's CPU and that of its children still running (/proc), in seconds."""
    tick, me, total = os.sysconf("SC_CLK_TCK"), os.getpid(), 0
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(pid) == me or int(fields[1]) == me:
            total += int(fields[11]) + int(fields[12])
    return total / tick


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--skip-pictures", action="store_true")
    args = ap.parse_args()
    from sweep import spin_s  # benchmarks/sweep.py, beside this file

    from wscli import pipeline
    from wscli.config import load_design

    spin = spin_s()
    record, plan = [], pipeline.plan

    def timed_plan(settings):
        out = []
        for s in plan(settings):
            def fn(*a, _f=s.fn, _name=s.name, **k):
                t0, c0 = time.perf_counter(), _cpu()
                try:
                    return _f(*a, **k)
                finally:
                    record.append((_name, t0, time.perf_counter(), _cpu() - c0))
            out.append(dataclasses.replace(s, fn=fn))
        return out

    pipeline.plan = timed_plan
    samples, stop = [], threading.Event()

    def sampler():
        while not stop.is_set():
            samples.append((time.perf_counter(), _cpu_with_live_children()))
            stop.wait(0.1)

    design = load_design(args.config)
    skip = frozenset({"pictures"}) if args.skip_pictures else frozenset()
    watcher = threading.Thread(target=sampler, daemon=True)
    watcher.start()
    start, cpu0 = time.perf_counter(), _cpu()
    pipeline.sweep(design, skip=skip, threads=args.threads)
    wall, cpu = time.perf_counter() - start, _cpu() - cpu0
    stop.set()
    watcher.join()
    busy = []
    for lo in range(int(wall / 0.5) + 1):
        inside = [(t, c) for t, c in samples if lo * 0.5 <= t - start < (lo + 1) * 0.5]
        if len(inside) >= 2:
            busy.append(round((inside[-1][1] - inside[0][1]) / (inside[-1][0] - inside[0][0]),
                              2))
    stages = [{"stage": n, "start_s": round(a - start, 2), "end_s": round(b - start, 2),
               "cpu_s": round(c, 2)} for n, a, b, c in sorted(record, key=lambda r: r[1])]
    print(json.dumps({"benchmark": "stages", "config": args.config, "threads": args.threads,
                      "wall_s": round(wall, 2), "cpu_s": round(cpu, 2), "spin_s": spin,
                      "stages": stages, "busy_cores": busy}))


if __name__ == "__main__":
    main()
