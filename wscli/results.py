"""Result files and folders: written whole or not at all.

All files go into a hidden staging folder next to the target, each fsynced, ``report.json``
last. Only then does the staging folder replace the target (two renames: the previous
result is moved aside, the new one takes its name, the old one is deleted). An interrupted
or failed run leaves the previous result untouched; a folder holding ``report.json`` is
always complete.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import signal
import tempfile
import time
from pathlib import Path

import numpy as np

from wscli.errors import UsageError

REPORT = "report.json"


def check_target(out: Path) -> None:
    """Refuse a target that exists and is not a wscli result folder (nothing is written)."""
    if out.exists():
        if not out.is_dir():
            raise UsageError(f"--out {out}: exists and is not a folder")
        contents = [p for p in out.iterdir() if not p.name.startswith(".")]
        if contents and not (out / REPORT).is_file():
            raise UsageError(f"--out {out}: folder is not empty and holds no wscli result "
                             f"({REPORT}); choose another folder")
    parent = out.parent if out.parent != Path("") else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot create {parent}: {exc.strerror}") from None
    if not os.access(parent, os.W_OK):
        raise UsageError(f"--out {out}: cannot write into {parent}")


def atomic_write(path: Path, data: bytes) -> None:
    """Write bytes to a temporary file in the same folder, then rename it into place."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _write(path: Path, data: bytes) -> None:
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def write_folder(out: Path, files: dict[str, bytes], report: dict) -> list[Path]:
    """Write ``files`` and ``report`` (as report.json, last) into ``out``, replacing a previous
    result only once everything is on disk. Returns the final paths."""
    out = Path(out)
    check_target(out)
    stage = out.parent / f".{out.name}.partial-{os.getpid()}"
    old = out.parent / f".{out.name}.previous-{os.getpid()}"
    shutil.rmtree(stage, ignore_errors=True)
    stage.mkdir(parents=True)
    try:
        for name, data in files.items():
            _write(stage / name, data)
        _write(stage / REPORT, (json.dumps(report, indent=2, allow_nan=False) + "\n").encode())
        with _no_interrupt():
            if out.exists():
                os.replace(out, old)
            os.replace(stage, out)
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        if old.exists() and not out.exists():
            os.replace(old, out)  # put the previous result back
        raise
    return [out / name for name in [*files, REPORT]]


@contextlib.contextmanager
def _no_interrupt():
    """Hold Ctrl-C (SIGINT) back while the folders are swapped, so that an interrupt cannot
    fall between the two renames; one that arrived meanwhile is dropped: the new result is
    complete by then. (Outside the main thread, or without pthread_sigmask: no-op.)"""
    try:
        previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    except (AttributeError, ValueError, OSError):
        yield
        return
    try:
        yield
    finally:
        try:
            signal.pthread_sigmask(signal.SIG_SETMASK, previous)
            time.sleep(0)  # let a pending KeyboardInterrupt surface here
        except KeyboardInterrupt:
            pass


def npz_bytes(arrays: dict) -> bytes:
    """Named arrays as compressed .npz bytes; boolean 3-D solids are bit-packed as
    '<name>_bits' and '<name>_shape' (read back by wscli.render.load_npz)."""
    flat = {}
    for name, a in arrays.items():
        a = np.asarray(a)
        if a.dtype == bool and a.ndim == 3:
            flat[f"{name}_bits"], flat[f"{name}_shape"] = np.packbits(a.ravel()), np.array(a.shape)
        else:
            flat[name] = a
    buf = io.BytesIO()
    np.savez_compressed(buf, **flat)
    return buf.getvalue()
