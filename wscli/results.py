"""The result folder: its schema (file names, report keys, array files) and how it is written
and read. Everything that crosses the folder goes through here, so ``wscli render`` and
``wscli report`` need nothing but this module and plain data.

A folder is written whole or not at all: all files go into a hidden staging folder next to the
target, each fsynced, ``report.json`` last. Only then does the staging folder replace the
target (two renames: the previous result is moved aside, the new one takes its name, the old
one is deleted). An interrupted or failed run leaves the previous result untouched; a folder
holding ``report.json`` is always complete.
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
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from wscli.errors import UsageError

# -- the schema -------------------------------------------------------------------------------

REPORT = "report.json"
REPORT_MD = "report.md"
#: The dense workspace: binary STL, binary PLY, and a sample of its points.
WORKSPACE_STL = "workspace.stl"
WORKSPACE_PLY = "workspace.ply"
WORKSPACE_POINTS = "workspace_points.ply"
#: The paper procedure's envelope and its 2-face points.
PAPER_ENVELOPE_STL = "paper_envelope.stl"
PAPER_POINTS = "paper_points.ply"
#: Voxel solids (``origin``, ``h``, and ``dense`` / ``paper``, bit-packed) and the singularity
#: maps with the home pose's joints (see :func:`wscli.analysis.maps.to_arrays`), and the
#: actuator-load grid (``loads_*``, :class:`wscli.analysis.loads.Loads`) with a dynamics section.
GRIDS = "grids.npz"
MAPS = "maps.npz"
#: The constrained workspace (a design with a constraints section).
CONSTRAINED_STL = "constrained_workspace.stl"
#: The closed meshes by name, as render draws them.
MESHES = {"workspace": WORKSPACE_STL, "paper_envelope": PAPER_ENVELOPE_STL,
          "constrained": CONSTRAINED_STL}
#: The pictures, in the order the report shows them.
WORKSPACE_VIEWS = "workspace_views.png"
PAPER_ENVELOPE_VIEWS = "paper_envelope_views.png"
SECTIONS = "sections.png"
MECHANISM_HOME = "mechanism_home.png"
DEGENERATE_MAP = "singularity_maps.png"
ACTUATOR_MAP = "actuator_map.png"
LOADS_MAP = "actuator_loads.png"
ENVELOPE = "envelope.png"
CAPABILITY = "capability.png"
ORIENTATIONS = "orientation_workspace.png"
CONSTRAINED_BINDING = "constrained_binding.png"
CONSTRAINED_ACTUATORS = "constrained_actuator_map.png"
#: The report keys of the capability stage (wscli.analysis.capability).
CAPABILITY_KEYS = ("orientation_workspace", "tilt_limited", "dexterous",
                   "constant_orientation")


def singularity_map(indicator: str) -> str:
    """The picture of one singularity indicator's task-space maps."""
    return f"singularity_{indicator}.png"


#: The ``report.json`` keys scripts rely on (issue 3), first and in this order; everything
#: else is extra.
TOP_KEYS = ("name", "volume_m3", "volume_error_m3", "mesh", "paper", "paper_missed_fraction",
            "assembled_fraction", "bbox_min", "bbox_max", "centroid", "timings_s")


def finite(obj):
    """A report with NaN and infinities replaced by None (JSON has neither) and NumPy scalars
    made plain."""
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def encode_report(report: dict) -> bytes:
    """``report.json`` bytes (strict JSON: a NaN left in the report is an error)."""
    return (json.dumps(report, indent=2, allow_nan=False) + "\n").encode()


def encode_grids(origin: np.ndarray, h: float, solids: dict[str, np.ndarray]) -> bytes:
    """``grids.npz``: the voxel solids (name -> (nx, ny, nz) bool) on one grid."""
    return encode_npz({"origin": origin, "h": np.array(h), **solids})


@dataclass
class Folder:
    """What a result folder holds, read back: the report, the meshes (trimesh), the grids and
    maps (named arrays, empty when absent) and the names of its pictures."""

    path: Path
    report: dict
    meshes: dict = field(default_factory=dict)
    grids: dict = field(default_factory=dict)
    maps: dict = field(default_factory=dict)
    pictures: list[str] = field(default_factory=list)


def is_result(run: Path) -> bool:
    return (Path(run) / REPORT).is_file()


def read_report(run: Path) -> dict:
    """The report of a result folder; UsageError if the folder holds none or it is not JSON."""
    run = Path(run)
    if not is_result(run):
        raise UsageError(f"{run}: not a wscli result folder (no {REPORT}); run wscli sweep")
    try:
        return json.loads((run / REPORT).read_text())
    except json.JSONDecodeError as exc:
        raise UsageError(f"{run / REPORT}: not valid JSON ({exc.msg}, line "
                         f"{exc.lineno})") from None


def read_folder(run: Path, meshes: bool = True) -> Folder:
    """A whole result folder (meshes loaded only with ``meshes``)."""
    run = Path(run)
    folder = Folder(run, read_report(run))
    if meshes:
        from wscli.mesh import load  # trimesh: only when the meshes are wanted

        folder.meshes = {name: load(run / f) for name, f in MESHES.items()
                         if (run / f).is_file()}
    for attr, name in (("grids", GRIDS), ("maps", MAPS)):
        if (run / name).is_file():
            setattr(folder, attr, decode_npz(run / name))
    folder.pictures = sorted(p.name for p in run.glob("*.png"))
    return folder


# -- writing ----------------------------------------------------------------------------------


def check_target(out: Path, marker: str = REPORT) -> None:
    """Refuse a target that exists and is not a wscli result folder (nothing is written);
    ``marker`` is the file such a folder holds (report.json, motion.json)."""
    if out.exists():
        if not out.is_dir():
            raise UsageError(f"--out {out}: exists and is not a folder")
        contents = [p for p in out.iterdir() if not p.name.startswith(".")]
        if contents and not (out / marker).is_file():
            raise UsageError(f"--out {out}: folder is not empty and holds no wscli result "
                             f"({marker}); choose another folder")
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


def write_folder(out: Path, files: dict[str, bytes], report: dict,
                 marker: str = REPORT) -> list[Path]:
    """Write ``files`` and ``report`` (as ``marker``, last) into ``out``, replacing a previous
    result only once everything is on disk. Returns the final paths."""
    out = Path(out)
    check_target(out, marker)
    stage = out.parent / f".{out.name}.partial-{os.getpid()}"
    old = out.parent / f".{out.name}.previous-{os.getpid()}"
    shutil.rmtree(stage, ignore_errors=True)
    stage.mkdir(parents=True)
    try:
        for name, data in files.items():
            _write(stage / name, data)
        _write(stage / marker, encode_report(report))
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
    return [out / name for name in [*files, marker]]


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


# -- array files ----------------------------------------------------------------------------


def encode_npz(arrays: dict[str, np.ndarray]) -> bytes:
    """Named arrays as compressed .npz bytes; boolean 3-D solids are bit-packed as
    '<name>_bits' and '<name>_shape' (read back by :func:`decode_npz`)."""
    flat = {}
    for name, a in arrays.items():
        a = np.asarray(a)
        if a.dtype == bool and a.ndim == 3:
            flat[f"{name}_bits"], flat[f"{name}_shape"] = np.packbits(a.ravel()), np.array(a.shape)
        else:
            flat[name] = a
    # Written entry by entry (as np.savez_compressed does): passing the names as keywords
    # would take an array named "file" or "allow_pickle" for that argument.
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as z:
        for name, a in flat.items():
            with z.open(f"{name}.npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(a), allow_pickle=False)
    return buf.getvalue()


def decode_npz(source: bytes | str | Path) -> dict[str, np.ndarray]:
    """An .npz file (a path, or its bytes) as a dict; packed boolean solids unpacked."""
    with np.load(io.BytesIO(source) if isinstance(source, bytes) else source,
                 allow_pickle=False) as z:
        data = {k: z[k] for k in z.files}
    for key in [k for k in data if k.endswith("_bits")]:
        name = key[: -len("_bits")]
        shape = tuple(int(s) for s in data.pop(f"{name}_shape"))
        bits = np.unpackbits(data.pop(key), count=int(np.prod(shape)))
        data[name] = bits.reshape(shape).astype(bool)
    return data
