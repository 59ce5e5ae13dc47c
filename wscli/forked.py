"""Calls spread over forked worker processes, for work that holds the interpreter lock
(matplotlib), so threads would not run it side by side.

The workers inherit the calls' arguments by fork instead of receiving pickled copies of
meshes and grids. The parent's objects are frozen out of the garbage collector's reach while
they run (a collection in a worker would touch, and so copy, every page they are on). A worker
must not enter a numba parallel loop (with numba's GNU OpenMP threading layer a forked child
that does is killed); the kernels split over threads (``batch.in_parts``) are safe there.
Where the platform cannot fork, or with one worker, or in a daemonic process, the calls run
here; the results are the same either way.
"""

from __future__ import annotations

import gc
import multiprocessing as mp
import os
import signal
from collections.abc import Callable

#: The calls of the running :func:`run`, for its workers.
_PENDING: list = []


def _quiet_worker() -> None:
    """A worker leaves Ctrl-C to the parent: one that raised KeyboardInterrupt itself would
    die outside its task, and Pool.map would wait for it for ever. The parent, interrupted,
    leaves the pool, which terminates the workers."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _call(i: int):
    fn, args = _PENDING[i]
    return fn(*args)


def worker_count(n: int | None = None) -> int:
    """The workers :func:`run` uses for ``workers=n``: n, or by default one per core, at
    most two."""
    return min(2, os.cpu_count() or 1) if n is None else n


def run(calls: list[tuple[Callable, tuple]], workers: int | None = None) -> list:
    """[fn(*args) for fn, args in calls], on ``workers`` forked processes (default: one per
    core, at most two), in order; the first calls start first."""
    global _PENDING
    n = worker_count(workers)
    # A daemonic process (a Dask worker, say) may not have children: the calls run here.
    if n < 2 or len(calls) < 2 or "fork" not in mp.get_all_start_methods() or \
            mp.current_process().daemon:
        return [fn(*args) for fn, args in calls]
    _PENDING = calls
    # The parent's objects out of the collector's reach while the workers live: a worker's
    # collection would otherwise touch every one of them and so copy each page they are on
    # (a sweep's parent holds about a gigabyte). Inside a sweep, which has frozen what lived
    # before it (wscli.pipeline.sweep), they stay frozen until the sweep unfreezes them all.
    frozen = gc.get_freeze_count() > 0
    gc.freeze()
    try:
        with mp.get_context("fork").Pool(min(n, len(calls)), initializer=_quiet_worker) as pool:
            return pool.map(_call, range(len(calls)), chunksize=1)
    finally:
        if not frozen:
            gc.unfreeze()
        _PENDING = []
