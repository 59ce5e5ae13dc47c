"""Running a study on Dask distributed: every variant a task, results streamed into
``OUT/study.parquet`` (pyarrow) as they complete, resumable by design hash.

* The engine is an existing one: a ``LocalCluster`` of worker processes started by the
  command (one thread each: the kernels use the cores through numba), or any running
  scheduler (``--scheduler tcp://HOST:PORT``: ``dask scheduler`` / ``dask worker``,
  dask-jobqueue, dask-kubernetes). A worker imports wscli once and keeps its compiled numba
  kernels (cached on disk, loaded once per process) for every task it runs.
* One variant per task: a variant takes seconds (9 s at voxel 0.08 on this machine) against
  Dask's per-task cost of milliseconds, and a worker that dies loses only the variant it was
  running; the scheduler gives that task to another worker (Dask's own retry of tasks whose
  worker died).
* A variant that fails is a row with its status and reason (``invalid``,
  ``does_not_assemble``, ``failed``), never the study's end.
* The Parquet file is rewritten whole, atomically (a temporary file renamed over it), as
  variants complete (at most once a second, so that a large cluster's completions do not
  wait on it) and at the end: at any moment it is a valid file, and Ctrl-C or an error
  writes every finished row before the command stops (a killed client loses at most the
  last second's). A re-run skips the variants whose design hash is already in it.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path

from wscli.study.metrics import metric, skipped
from wscli.study.spec import Study, Variant

PARQUET = "study.parquet"
SPEC = "study.json"
STATUSES = ("ok", "does_not_assemble", "invalid", "failed")
#: The Parquet file is rewritten at most this often [s] (and at the end).
WRITE_EVERY_S = 1.0


def evaluate(payload: dict) -> dict:
    """One variant on a worker: the sweep at the study's fidelity (the stages its metrics do
    not read left out), and its row."""
    from wscli.analysis.constrained import HomeViolates
    from wscli.config import parse_design
    from wscli.errors import ConfigError, WscliError
    from wscli.kinematics.branch import HomeNotAssembled
    from wscli.pipeline import sweep

    start = time.perf_counter()
    row = {"variant": payload["index"], "hash": payload["hash"], **payload["values"],
           "status": "ok", "reason": None}
    names = payload["metrics"]
    for n in names:
        row[n] = row[f"{n}_error"] = None
    try:
        design = parse_design(payload["design"], f"variant {payload['index']}")
        rep = sweep(design, "both", None, skip=skipped(names)).report
        for n in names:
            v, e = metric(n).value(rep)
            row[n], row[f"{n}_error"] = v, e
    except ConfigError as exc:
        row["status"], row["reason"] = "invalid", f"{exc.field}: {exc.message}"
    except HomeViolates as exc:  # a machine that cannot stand at home
        row["status"], row["reason"] = "invalid", f"{exc.field}: {exc}"
    except HomeNotAssembled as exc:
        row["status"], row["reason"] = "does_not_assemble", f"home: {exc}"
    except WscliError as exc:
        row["status"], row["reason"] = "failed", str(exc)
    except Exception as exc:  # noqa: BLE001 - any failure is this variant's, recorded
        row["status"], row["reason"] = "failed", f"{type(exc).__name__}: {exc}"
    row["wall_s"] = time.perf_counter() - start
    row["worker_pid"] = os.getpid()
    return row


def _schema(study: Study):
    import pyarrow as pa

    fields = [pa.field("variant", pa.int64()), pa.field("hash", pa.string())]
    fields += [pa.field(p, pa.float64()) for p in study.parameters]
    fields += [pa.field("status", pa.string()), pa.field("reason", pa.string())]
    for n in study.metrics:
        fields += [pa.field(n, pa.float64()), pa.field(f"{n}_error", pa.float64())]
    fields += [pa.field("wall_s", pa.float64()), pa.field("worker_pid", pa.int64())]
    return pa.schema(fields)


def read_rows(out: Path) -> list[dict]:
    """The rows already in OUT/study.parquet (none if there is no file)."""
    path = Path(out) / PARQUET
    if not path.is_file():
        return []
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


def write_rows(out: Path, rows: list[dict], study: Study) -> None:
    """OUT/study.parquet holding ``rows``, atomically."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = _schema(study)
    table = pa.Table.from_pylist([{k: r.get(k) for k in schema.names} for r in rows],
                                 schema=schema)
    path = Path(out) / PARQUET
    tmp = path.with_name(f".{PARQUET}.tmp")
    pq.write_table(table, tmp)
    with open(tmp, "rb") as f:
        os.fsync(f.fileno())
    os.replace(tmp, path)


class _DropSyncCancelNameError:
    """A logging filter for ``tornado.application``: drops the traceback of one known defect
    of ``distributed.utils.sync`` (seen in 2026.11). When Ctrl-C lands in ``sync`` before
    the coroutine it waits for has started, its ``cancel`` callback reads the still unassigned
    ``future`` and the event loop logs a ``NameError`` (harmless: there is nothing to cancel
    yet). Every other record passes."""

    def filter(self, record) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if not isinstance(exc, NameError) or "'future'" not in str(exc):
            return True
        tb = exc.__traceback__
        while tb is not None and tb.tb_next is not None:
            tb = tb.tb_next
        code = tb.tb_frame.f_code if tb is not None else None
        return not (code is not None and code.co_name == "cancel"
                    and code.co_filename.endswith(os.path.join("distributed", "utils.py")))


class _DropHeartbeatToClosedScheduler:
    """A logging filter for ``distributed.worker``: drops the traceback a worker logs when its
    heartbeat finds the scheduler's connection closed (``CommClosedError``). A local cluster's
    scheduler closes before its workers at the end of a study and after Ctrl-C; a worker whose
    heartbeat falls in between logged "Failed to communicate with scheduler during
    heartbeat." with a traceback (seen once in CI, after Ctrl-C), which tells the user
    nothing. A lost scheduler during a run still reaches the user as the client's error, and
    every other record passes."""

    def filter(self, record) -> bool:
        from distributed.comm.core import CommClosedError

        exc = record.exc_info[1] if record.exc_info else None
        return not (isinstance(exc, CommClosedError)
                    and record.getMessage().startswith("Failed to communicate with scheduler"))


def _filter_once(logger: str, kind: type) -> None:
    """A ``kind`` filter on the named logger, unless it has one."""
    import logging

    log = logging.getLogger(logger)
    if not any(isinstance(f, kind) for f in log.filters):
        log.addFilter(kind())


def dask_setup(worker) -> None:
    """Run by each worker of a local cluster as it starts (the cluster's ``preload`` names
    this module): installs :class:`_DropHeartbeatToClosedScheduler`."""
    _filter_once("distributed.worker", _DropHeartbeatToClosedScheduler)


def quiet_sync_cancel() -> None:
    """Install :class:`_DropSyncCancelNameError` once."""
    _filter_once("tornado.application", _DropSyncCancelNameError)


def start_client(scheduler: str | None, workers: int | None):
    """(client, cluster or None): an existing scheduler, or a LocalCluster of ``workers``
    processes (default: one per core)."""
    import logging

    from dask.distributed import Client, LocalCluster

    quiet_sync_cancel()

    if scheduler:
        try:
            return Client(scheduler, timeout="20s"), None
        except (OSError, TimeoutError, ValueError) as exc:
            from wscli.errors import UsageError

            raise UsageError(f"--scheduler: cannot reach {scheduler} ({exc})") from None
    cores = os.cpu_count() or 1
    n = workers or cores
    # Each worker's compiled kernels take its share of the cores (numba's threads), so that
    # the workers together do not oversubscribe the machine.
    threads = os.environ.get("WSCLI_WORKER_THREADS") or str(max(1, cores // n))
    env = {"NUMBA_NUM_THREADS": threads, "OMP_NUM_THREADS": threads,
           "OPENBLAS_NUM_THREADS": threads, "MKL_NUM_THREADS": threads}
    cluster = None
    try:
        with _ctrl_c_held() as held:
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR,
                                   env=env, preload=[__name__])  # each runs dask_setup below
        if held:  # a Ctrl-C while the cluster started: now it stops the study
            raise KeyboardInterrupt
        return Client(cluster), cluster
    except BaseException:
        if cluster is not None:
            cluster.close()
        raise


@contextlib.contextmanager
def _ctrl_c_held():
    """Ctrl-C held while the worker processes start, and told afterwards (the list it yields
    is not empty if one came).

    The workers leave Ctrl-C to this process, which stops the study and closes them: they
    start with SIGINT blocked (a signal mask is inherited by every thread and process started
    from this thread, and Python does not unblock it), so that none prints a KeyboardInterrupt
    of its own. Blocked, not ignored (as before), so that a Ctrl-C in those first seconds is
    not lost; a handler that only notes it takes one that lands on a thread started earlier
    (where the mask is not set), so that no KeyboardInterrupt is raised inside Dask's start.
    """
    seen: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield seen  # signals go to the main thread's handlers only: nothing to hold
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: seen.append(signum))
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield seen
    finally:
        if signal.SIGINT in signal.sigpending():  # one held: taken here, not delivered
            signal.sigwait({signal.SIGINT})
            seen.append(signal.SIGINT)
        signal.signal(signal.SIGINT, previous)
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def run(study: Study, out: Path, scheduler: str | None = None, workers: int | None = None,
        advance: Callable[[int, int], None] = lambda done, total: None) -> dict:
    """Every variant not yet in OUT/study.parquet, as Dask tasks; returns counts."""
    from dask.distributed import as_completed

    out.mkdir(parents=True, exist_ok=True)
    rows = read_rows(out)
    have = {r["hash"] for r in rows}
    variants: list[Variant] = study.variants()
    todo = [v for v in variants if v.hash not in have]
    total, done = len(variants), len(variants) - len(todo)
    advance(done, total)
    stats = {"variants": total, "already_done": done, "run": 0}
    if not todo:
        return stats
    client, cluster = start_client(scheduler, workers)
    futures, unsaved = [], 0
    try:
        payloads = [{"index": v.index, "values": v.values, "design": v.design,
                     "hash": v.hash, "metrics": study.metrics} for v in todo]
        futures = client.map(evaluate, payloads, pure=False, key=[f"variant-{v.index}-{v.hash}"
                                                                  for v in todo])
        last, cost, unsaved = 0.0, 0.0, 0
        # Results come with their futures (gathered on the client's event loop): the loop
        # waits on a condition, not in a ``sync`` call, where Ctrl-C would land in the middle
        # of Dask's own machinery.
        for _, row in as_completed(futures, with_results=True):
            rows.append(row)
            unsaved += 1
            done += 1
            stats["run"] += 1
            # Written as each row completes, but not more often than the writing's own cost
            # allows (a few times its duration, at least a second apart): on a large cluster
            # rows complete faster than a 10,000-row file is rewritten (0.15 s).
            if time.perf_counter() - last >= max(WRITE_EVERY_S, 5 * cost):
                t = time.perf_counter()
                write_rows(out, sorted(rows, key=lambda r: r["variant"]), study)
                last, cost, unsaved = time.perf_counter(), time.perf_counter() - t, 0
            advance(done, total)
    finally:
        if unsaved:  # the end, Ctrl-C or an error: every finished row is kept
            write_rows(out, sorted(rows, key=lambda r: r["variant"]), study)
        if futures:
            client.cancel(futures)
        client.close()
        if cluster is not None:
            cluster.close()
    return stats
