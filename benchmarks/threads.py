"""What two Python threads cost against two processes on this machine: the same loop of small
NumPy operations (the kind a sweep's stages are made of) run twice one after the other, in two
threads at once, and in two forked processes at once. One JSON line: wall and CPU seconds of
each.

Two threads hand the interpreter lock to each other around every NumPy call; where that costs
more than the second core gains, stages side by side are better off in forked processes
(as the sweep's pictures are) than in threads (as its other stages are).

    python benchmarks/threads.py [--calls N] [--size M]
"""

from __future__ import annotations

import argparse
import json
import os
import threading
import time

import numpy as np


def work(calls: int, size: int) -> float:
    a = np.random.default_rng(0).random(size)
    total = 0.0
    for _ in range(calls):
        total += float((a * 1.0001 + 0.5)[0])
    return total


def timed(run) -> dict:
    wall, cpu = time.perf_counter(), os.times()
    run()
    after = os.times()
    used = (after.user - cpu.user) + (after.system - cpu.system) + (
        after.children_user - cpu.children_user) + (after.children_system - cpu.children_system)
    return {"wall_s": round(time.perf_counter() - wall, 3), "cpu_s": round(used, 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--calls", type=int, default=60_000)
    ap.add_argument("--size", type=int, default=20_000)
    args = ap.parse_args()
    job = (args.calls, args.size)

    def serial():
        work(*job)
        work(*job)

    def threads():
        pair = [threading.Thread(target=work, args=job) for _ in range(2)]
        for t in pair:
            t.start()
        for t in pair:
            t.join()

    def processes():
        pids = []
        for _ in range(2):
            pid = os.fork()
            if pid == 0:
                work(*job)
                os._exit(0)
            pids.append(pid)
        for pid in pids:
            os.waitpid(pid, 0)

    out = {"benchmark": "threads", "calls": args.calls, "size": args.size,
           "serial": timed(serial), "two_threads": timed(threads),
           "two_processes": timed(processes), "cpus": os.cpu_count()}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
