"""The metrics a design study keeps: each a quantity of ``report.json`` (the landed issues'
report keys), with its error where the report states one, whether more is better, and the
sweep stages it needs. The study leaves the other optional stages out; they feed only their
own report keys, so every metric kept equals what ``wscli sweep`` reports
(tests/test_study.py compares two variants)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Metric:
    """value(report) -> (value, error or None); maximise: more is better; stages: the
    optional sweep stages (by key) it reads."""

    name: str
    value: Callable[[dict], tuple[float | None, float | None]]
    maximise: bool
    stages: tuple[str, ...]
    unit: str
    doc: str


def _get(rep: dict, *path):
    node = rep
    for p in path:
        if node is None:
            return None
        node = node[p] if isinstance(p, int) else node.get(p)
    return node


def _range(dof: str):
    def value(rep):
        e = _get(rep, "envelope", "single_dof", dof)
        return (None, None) if e is None else (e["max"] - e["min"], e.get("resolution"))

    return value


def _loads(kind: str, which: str):
    def value(rep):
        acts = _get(rep, "loads", "actuators")
        if not acts:
            return None, None
        names = ("theta_1", "theta_2", "theta_3") if kind == "torque" else ("r_1", "r_2", "r_3")
        return max(acts[k][which] for k in names), None

    return value


def _tilt(deg: float):
    def value(rep):
        for x in rep.get("tilt_limited") or []:
            if abs(x["tilt_deg"] - deg) < 1e-9:
                return x["volume_m3"], x["volume_error_m3"]
        return None, None

    return value


def _constrained(key: str, err: str | None):
    def value(rep):
        c = rep.get("constrained")
        if not c:
            return None, None
        return c[key], (c[err] if err else None)

    return value


_FIXED = [
    Metric("volume", lambda r: (r["volume_m3"], r["volume_error_m3"]), True, (), "m^3",
           "the dense (true) workspace's volume, `volume_m3` +- `volume_error_m3`"),
    Metric("assembled_fraction", lambda r: (r["assembled_fraction"]["box"], None), True, (), "",
           "share of the whole actuator box on the home branch, `assembled_fraction.box`"),
    Metric("paper_missed_fraction", lambda r: (r["paper_missed_fraction"], None), False, (), "",
           "share of the dense volume outside the paper method's envelope"),
    Metric("paper_volume", lambda r: (r["paper"]["volume_m3"], r["paper"]["volume_error_m3"]),
           True, (), "m^3", "the paper method's envelope volume"),
    Metric("gci", lambda r: (_get(r, "singularity", "task_space", "global_conditioning_index"),
                             None), True, (), "",
           "global conditioning index of the constant-orientation map "
           "(`singularity.task_space.global_conditioning_index`)"),
    Metric("mirror_iou", lambda r: (_get(r, "symmetry", "dense", "mesh_iou", "mirror_x"), None),
           True, (), "", "mesh IoU of the dense workspace with its x mirror"),
    Metric("tilt_max", lambda r: (_get(r, "envelope", "combined", "tilt", "max"), None), True,
           ("motion_envelope",), "deg", "the largest tilt reached anywhere"),
    *[Metric(f"{dof}_range", _range(dof), True, ("motion_envelope",),
             "m" if dof in ("surge", "sway", "heave") else "deg",
             f"{dof} alone from home, max - min (`envelope.single_dof.{dof}`)")
      for dof in ("surge", "sway", "heave", "roll", "pitch", "yaw")],
    Metric("constrained_volume", _constrained("volume_m3", "volume_error_m3"), True,
           ("constrained",), "m^3", "the constrained workspace's volume (a constraints "
                                    "section)"),
    Metric("constrained_share", _constrained("share_of_ideal", None), True, ("constrained",),
           "", "the constrained workspace's share of the ideal one"),
    Metric("peak_torque", _loads("torque", "peak_max"), False, ("loads",), "N m",
           "the largest crank torque of the acceleration spec (a dynamics section)"),
    Metric("peak_force", _loads("force", "peak_max"), False, ("loads",), "N",
           "the largest leg force of the acceleration spec"),
    Metric("static_torque", _loads("torque", "static_max"), False, ("loads",), "N m",
           "the largest crank torque holding the chair"),
    Metric("static_force", _loads("force", "static_max"), False, ("loads",), "N",
           "the largest leg force holding the chair"),
]
METRICS = {m.name: m for m in _FIXED}


def metric(name: str) -> Metric:
    """A metric by name, including ``tilt_limited_<phi>deg`` for any tilt."""
    if name in METRICS:
        return METRICS[name]
    if name.startswith("tilt_limited_") and name.endswith("deg"):
        deg = float(name[len("tilt_limited_"):-3])
        return Metric(name, _tilt(deg), True, ("capability",), "m^3",
                      f"the workspace at tilt <= {deg:g} deg (`tilt_limited`)")
    raise KeyError(name)


def metric_names(design: dict) -> list[str]:
    """Every metric a study of this design can keep (the tilt-limited ones at its
    capability.tilt_deg)."""
    tilts = [f"tilt_limited_{t:g}deg" for t in design["capability"]["tilt_deg"]]
    return [*METRICS, *tilts]


#: The optional stages a study leaves out unless a metric reads them; the pictures and the
#: constrained workspace's share outside the paper envelope always (no metric reads it).
OPTIONAL = ("motion_envelope", "capability", "constrained", "constrained_missed", "loads",
            "pictures")


def skipped(names: list[str]) -> frozenset:
    need = {s for n in names for s in metric(n).stages}
    return frozenset(s for s in OPTIONAL if s not in need)
