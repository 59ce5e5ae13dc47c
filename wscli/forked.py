"""Calls spread over forked worker processes, for work that holds the interpreter lock
(matplotlib), so threads would not run it side by side.

The workers inherit the calls' arguments by fork instead of receiving pickled copies of
meshes and grids. The parent's objects are frozen out of the garbage collector's reach while
they run (a collection in a worker would touch, and so copy, every page they are on). A worker
must not enter a numba parallel loop (with numba's GNU OpenMP threading layer a forked child
that does is killed); the kernels split over threads (``batch.in_parts``) are safe there.
Where the platform cannot fork, or with one worker, or in a daemonic process, the calls run
here; the results are the same either way.

:func:`ahead` starts one call in a forked child and lets this process go on: ``wscli sweep``
builds the home-branch atlases there while it imports the sweep's modules.
"""

from __future__ import annotations

import gc
import multiprocessing as mp
import os
import pickle
import signal
import threading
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


class Ahead:
    """A call made ahead in a forked child while this process goes on (:func:`ahead`)."""

    def __init__(self, pid: int, fd: int):
        self._pid, self._fd = pid, fd
        self._sent = False  # the child sent all and left: reaped without a kill
        self._value = None

    def result(self):
        """The call's result, or None where the child raised or died: the caller then makes
        the call itself, and so raises what it raises, as it would without the child."""
        if self._fd >= 0:
            chunks = []
            try:
                while chunk := os.read(self._fd, 1 << 20):
                    chunks.append(chunk)
                self._sent = True
            finally:
                self.close()
            try:
                self._value = pickle.loads(b"".join(chunks)) if chunks else None
            except Exception:  # noqa: BLE001 - cut short: the caller computes it
                self._value = None
        return self._value

    def close(self) -> None:
        """Reap the child; stop it first unless it has sent its result."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
        if self._pid:
            if not self._sent:
                os.kill(self._pid, signal.SIGKILL)
            os.waitpid(self._pid, 0)
            self._pid = 0


def ahead(fn: Callable, *args) -> Ahead | None:
    """fn(*args) started in a forked child, to be taken with :meth:`Ahead.result` (pickled
    back through a pipe); None where that is not safe or not worth it: no fork on this
    platform, a daemonic process, one core, or other threads running (a lock one of them held
    at the fork would stay held in the child for ever). The child ignores Ctrl-C: the parent,
    interrupted, closes it."""
    if "fork" not in mp.get_all_start_methods() or mp.current_process().daemon or \
            (os.cpu_count() or 1) < 2 or threading.active_count() > 1:
        return None
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: the result, or nothing, then out without cleaning up
        code = 1
        try:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            os.close(r)
            try:
                data = pickle.dumps(fn(*args), protocol=pickle.HIGHEST_PROTOCOL)
            except BaseException:  # noqa: BLE001 - the parent makes the call and raises
                data = b""
            view = memoryview(data)
            while view:
                view = view[os.write(w, view):]
            code = 0
        finally:
            os._exit(code)
    os.close(w)
    return Ahead(pid, r)
