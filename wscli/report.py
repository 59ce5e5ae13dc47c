"""Every word wscli says about a result: the notes stored in report.json, the reading and the
whole ``report.md`` page, and the summary printed in the terminal.

Everything here is formatted from the report (plain data, as report.json holds it); nothing is
computed that the sweep did not measure, so every number on the page can be traced to a key
of report.json. This module loads no kinematics and no numba.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from wscli import results

#: The pictures in the order the page shows them, with a caption each.
PICTURES = (
    (results.WORKSPACE_VIEWS, "The dense (true) workspace of o2: isometric, top, front, side."),
    (results.PAPER_ENVELOPE_VIEWS, "The paper-method envelope, drawn the same way."),
    (results.SECTIONS, "Cross-sections: dense workspace filled, paper-method outline dashed."),
    (results.MECHANISM_HOME, "The mechanism at its home pose inside the workspace."),
    (results.singularity_map("conditioning"), "Local conditioning index at constant orientation."),
    (results.singularity_map("type_1"), "Type I (inverse) indicator at constant orientation."),
    (results.singularity_map("type_2"), "Type II (direct) indicator at constant orientation."),
    (results.singularity_map("coupling"), "Coupling indicator (split of the terminal twist)."),
    (results.DEGENERATE_MAP, "Why there is no constant-orientation map."),
    (results.ACTUATOR_MAP, "The outer actuator box: assembly on the home branch and the fold."),
    (results.ENVELOPE, "The motion envelope: each DOF alone from home, and its range anywhere."),
    (results.CAPABILITY, "Where the chair goes at limited tilt: contours of the least tilt "
                         "reachable at each point (5, 10, 20 deg by default) inside the "
                         "workspace, with the dexterous and constant-orientation volumes."),
    (results.ORIENTATIONS, "The orientations the chair takes with o2 at home: the largest "
                           "tilt towards each azimuth, and the torsion range at each tilt."),
    (results.CONSTRAINED_BINDING, "The built machine's workspace (joint stops, solid links, "
                                  "chair, floor), its boundary coloured by what bounds it, "
                                  "inside the ideal workspace's outline."),
    (results.CONSTRAINED_ACTUATORS, "Slices of the actuator box coloured by the first "
                                    "constraint violated there."),
    (results.LOADS_MAP, "Actuator efforts: holding the chair (static) and the worst case of the "
                        "acceleration spec (peak)."),
)


#: An extreme point this far beyond the mesh's extent [m] is said to be (below: rounding).
MESH_SHORT_M = 1e-3


def _mesh_short(dense: dict) -> str:
    """The extreme points beyond the mesh by more than MESH_SHORT_M, as "29 mm (highest),
    15 mm (+x)" (largest first), or "" where none is (or the mesh was not measured)."""
    far = sorted(((e["beyond_mesh_m"], n) for n, e in (dense.get("extremes") or {}).items()
                  if e.get("beyond_mesh_m", 0.0) > MESH_SHORT_M), reverse=True)
    return ", ".join(f"{1e3 * d:.0f} mm ({n})" for d, n in far)


def _pct(x: float | None) -> str:
    return "n/a" if x is None else f"{100 * x:.2f} %"


def _num(x, fmt: str = ".4g") -> str:
    return "n/a" if x is None else format(x, fmt)


def _vec(v, fmt: str = "+.3f") -> str:
    return "n/a" if v is None else "(" + ", ".join(format(x, fmt) for x in v) + ")"


def notes(report: dict) -> list[str]:
    """Plain-language remarks a designer needs to read the numbers."""
    out = []
    af = report["assembled_fraction"]
    if af["outer"] < 1.0:
        out.append(f"Only {100 * af['outer']:.1f} % of the theta box assembles on the home "
                   f"branch: a fold (type II singularity) cuts it, and the dense workspace "
                   f"includes the images of that fold.")
    else:
        out.append("The whole theta box assembles on the home branch.")
    if af["inner"] < 1.0:
        out.append(f"Only {100 * af['inner']:.1f} % of the r box assembles on the home branch.")
    dense = report.get("dense")
    if dense:
        v = dense["volume"]
        seq, ratio = v["sequence"]["volume_m3"], v["observed_ratio"]
        out.append(
            f"Dense volume {v['value_m3']:.4g} m^3 +- {v['error_m3']:.2g} "
            f"({100 * v['relative_error']:.2f} %): the volume of the sub-voxel boundary "
            f"surface (workspace.stl encloses exactly this). The same surface at voxel "
            f"{2 * dense['voxel_m']:g} m from half the sampling density encloses "
            f"{seq[1]:.4g} m^3, at {4 * dense['voxel_m']:g} m from a quarter {seq[2]:.4g} "
            f"m^3" + (f" (ratio of successive changes {ratio:.2f}; 0.5 is first order, 0.25 "
                      f"second)" if ratio is not None else "")
            + "; the error is what that sequence leaves (see dense.volume.method).")
        ic = dense["interior_check"]
        out.append(f"{ic['outside_shell']} of {ic['assembled']} random assembled 6-D samples "
                   f"fell outside the boundary-sampled solid (0 means no missed boundary was "
                   f"found). The solid is taken to have no internal cavities.")
    paper = report.get("paper")
    if paper:
        out.append(f"Paper procedure: {paper['points']} points on {paper['two_faces']} "
                   f"two-faces, {paper['not_assembled']} do not assemble on the home branch "
                   f"(counted, left out of the surfaces).")
        if not paper["surfaces_close"]:
            out.append("The paper's surfaces do not enclose a region at this resolution: its "
                       "envelope volume is ill-defined; use the distance measure instead.")
    for name, sub in report.get("sub_workspaces", {}).items():
        if not sub["reliable"]:
            ic = sub["interior_check"]
            why = (f"{ic['outside_shell']} of {ic['assembled']} random samples fell outside "
                   f"its boundary-sampled solid" if ic["outside_shell"]
                   else "its error estimate exceeds its volume")
            if sub["interior_lattice_per_axis"]:
                why += (f"; its map has interior critical points that the interior lattice of "
                        f"{sub['interior_lattice_per_axis']} points per axis does not resolve")
            out.append(f"Sub-workspace {name}: not reliable ({why}).")
    if report.get("paper_missed_fraction") is not None:
        out.append(f"{100 * report['paper_missed_fraction']:.2f} % of the dense workspace "
                   f"volume lies outside the paper-method envelope.")
    return out


def _mm(metres: float) -> str:
    """A distance in millimetres below 10 cm (where metres to three places hide it)."""
    return f"{1000 * metres:.1f} mm" if abs(metres) < 0.1 else f"{metres:.3f} m"


def reading(rep: dict) -> list[str]:
    """A short plain-language reading of the numbers: what bounds the workspace, whether the
    paper's procedure missed anything, how symmetric it is, where the machine is weak."""
    out = []
    af = rep["assembled_fraction"]
    dense = rep.get("dense")
    if af["outer"] < 1.0:
        corners = len(af["outer_corners_not_assembled"])
        out.append(
            f"**A fold cuts the outer actuator box.** Only {_pct(af['outer'])} of the theta box "
            f"assembles on the home branch ({corners} of its 8 corners do not). Beyond the "
            f"fold the 3-RRS would have to change assembly mode, so that part of the box is "
            f"lost, and the fold's images bound part of the workspace (see the actuator map: "
            f"1/kappa falls to 0 along the grey edge).")
    elif af["inner"] >= 1.0:
        out.append("**The whole actuator box assembles on the home branch**, so the workspace "
                   "is bounded by actuator limits, not by a fold.")
    if af["inner"] < 1.0:
        out.append(f"**Part of the r box does not assemble on the home branch** (only "
                   f"{_pct(af['inner'])} does): the inner mechanism's fold bounds part of the "
                   f"workspace too.")
    if dense and dense.get("extremes"):
        parts = []
        for name, e in dense["extremes"].items():
            axis = max(range(3), key=lambda k: abs(e["direction"][k]))
            parts.append(f"{name} ({'xyz'[axis]} = {e['point'][axis]:+.3f} m): theta at "
                         f"{'/'.join(e['theta_at'])}, r at {'/'.join(e['r_at'])}")
        out.append("**What the extreme points are reached with** (legs 1/2/3): "
                   + "; ".join(parts) + ".")
        folds = [n for n, e in dense["extremes"].items() if "fold" in e["theta_at"]]
        if folds:
            out.append(f"The fold bounds the workspace at the {', '.join(folds)} extreme(s).")
        short = _mesh_short(dense)
        if short:
            out.append(f"**The mesh falls short of the reach at the workspace's rims and "
                       f"tips**: the extreme points lie beyond its extent by {short}. Each is "
                       f"a reachable configuration (its actuators above), so `workspace.stl` "
                       f"and the bounding box stop short of the reach there (the surface is "
                       f"sub-voxel, the voxel {dense['voxel_m']:g} m, but a sharp rim is the "
                       f"hardest place for it); the combined DOF ranges are the points'.")
    missed = rep.get("paper_missed_fraction")
    if missed is not None and dense:
        rel = dense["volume"]["relative_error"]
        c = rep["paper"]["comparison"]["distance_dense_boundary_to_paper_surfaces_m"]
        if missed <= 2 * rel:
            out.append(
                f"**The paper's procedure finds this design's boundary.** Its envelope misses "
                f"{_pct(missed)} of the true volume, within twice the volume error "
                f"({_pct(rel)}); the true boundary lies at median {_mm(c['median'])} from "
                f"the paper's surfaces.")
        else:
            out.append(
                f"**The paper's procedure misses part of the workspace:** {_pct(missed)} of the "
                f"true volume lies outside its envelope, and the true boundary lies up to "
                f"{_mm(c['max'])} from the paper's surfaces (median {_mm(c['median'])}). "
                f"{rep['paper']['not_assembled']} of its {rep['paper']['points']} two-face "
                f"points do not assemble on the home branch, and the 2-faces cannot see the "
                f"fold's images.")
    out += _home_reading(rep.get("home"))
    symmetry = rep.get("symmetry", {})
    sym = symmetry.get("dense") or symmetry.get("paper")
    kept = [t for t, ok in symmetry.get("design_symmetric", {}).items() if ok] if sym and \
        "design_symmetric" in symmetry else list(symmetry.get("transforms", {}))
    low = None
    if sym and kept:
        names = " and ".join(symmetry["transforms"][t] for t in kept)
        low = min(min(sym["mesh_iou"][t] for t in kept), min(sym["voxel_iou"][t] for t in kept))
        gap = 1 - min(sym["voxel_iou"][t] for t in kept)
        gap2 = 1 - min(sym["voxel_iou_at_2h"][t] for t in kept)
        scales = gap2 > 1.5 * gap
        lead = ("The design maps onto itself under 120/240-deg turns and the x mirror"
                if len(kept) == 3 else f"The design maps onto itself {names}")
        mesh_low = min(sym["mesh_iou"][t] for t in kept)
        out.append(
            f"**Symmetry.** {lead}, so the true IoU is 1; the sub-voxel mesh's IoUs are at "
            f"least {mesh_low:.4f}. The voxel solid's fall short by {100 * gap:.1f} % at voxel "
            f"{sym['voxel_m']:g} m and by {100 * gap2:.1f} % at twice that: "
            + ("the shortfall grows with the voxel, so it is the method's own error (the "
               "voxel staircase), not an asymmetry of the machine." if scales else
               "the shortfall does not grow with the voxel as a discretization error would; "
               "look for an asymmetry (of the home branch or of the sampling).")
            + (" The grid is aligned with the mirror plane, so the mirror IoUs measure the "
               "sampling alone." if "mirror_x" in kept else ""))
    if sym and sym.get("asymmetry"):
        parts = []
        for t, a in sym["asymmetry"].items():
            parts.append(f"{symmetry['transforms'][t]}: IoU {sym['voxel_iou'][t]:.3f} at h, "
                         f"{sym['voxel_iou_at_2h'][t]:.3f} at 2h; {a['not_mapping_m3']:.3g} "
                         f"m^3 does not map onto itself, against the method's own "
                         f"{a['method_error_m3']:.2g} m^3")
        broken = " or ".join(symmetry["transforms"][t] for t in sym["asymmetry"])
        out.append(f"**The design is not symmetric {broken}** (its legs differ, or its inner "
                   f"base is twisted), and its workspace measurably is not either: "
                   + "; ".join(parts) + ".")
    paper_sym = symmetry.get("paper")
    if sym is symmetry.get("dense") and paper_sym and low is not None:
        low_paper = min(min(paper_sym["mesh_iou"][t] for t in kept),
                        min(paper_sym["voxel_iou"][t] for t in kept))
        if low_paper < low - 0.01:
            out.append(
                f"The paper-method envelope is less symmetric (IoU down to {low_paper:.3f}), "
                f"although its points are symmetric (the 2-faces map onto each other): its "
                f"surfaces are ragged where points do not assemble, and which of their gaps "
                f"close on the voxel grid depends on the grid, which is not symmetric.")
    task = rep.get("singularity", {}).get("task_space", {})
    if task.get("degenerate"):
        out.append(f"**No constant-orientation map:** {task['degenerate']}.")
    elif task:
        lo, hi = task["reachable_min"], task["reachable_max"]
        span = [h - lo_ for lo_, h in zip(lo, hi, strict=True)]
        euler = _vec(task["orientation_euler_xyx_deg"], "g")
        size = (f"At XYX {euler} deg the reachable grid points span {span[0]:.3f} x "
                f"{span[1]:.3f} x {span[2]:.3f} m (volume about {task['volume_m3']:.2g} m^3")
        if rep.get("bbox_min") and rep.get("volume_m3"):
            wide = max(b - a for a, b in zip(rep["bbox_min"][:2], rep["bbox_max"][:2],
                                             strict=True))
            size += f", against {rep['volume_m3']:.3g} m^3 at any orientation)"
            if max(span[:2]) < 0.1 * wide:
                exc = (rep.get("home") or {}).get("excursions", {})
                level = max((v["distance_m"] or 0.0 for v in exc.values()), default=0.0)
                tail = (": sideways motion comes with tilt" if level < 2 * exc_resolution(exc)
                        else f"; with the home orientation it moves up to {level:.3f} m "
                             f"sideways (above)")
                size = ("**At this fixed chair orientation the machine hardly translates "
                        "sideways.** " + size + tail)
        else:
            size += ")"
        out.append(size + ".")
        gci, home = task["global_conditioning_index"], task["indicators_at_home"]
        cond = (f"Local conditioning 1/kappa there: mean (global index) {gci:.3g}, minimum "
                f"{task['conditioning_min']:.3g}, maximum {task['conditioning_max']:.3g}")
        if home["coupling"] < 1e-9:
            cond += (f"; at the level home the coupling indicator is {home['coupling']:.1g}: "
                     f"the level chair is a coupling singularity of this design, and 1/kappa "
                     f"is {home['conditioning']:.1g} there")
        out.append(cond + ".")
    act = rep.get("singularity", {}).get("actuator_space", {})
    if act and act.get("fold_closeness_min") is not None:
        out.append(f"In the mapped theta slices, 1/kappa of the 3-RRS constraint Jacobian "
                   f"reaches {act['fold_closeness_min']:.3g} (0 is the fold) and the leg "
                   f"indicator {act['type_1_min']:.3g} (0 is a stretched or folded leg).")
    for name, sub in rep.get("sub_workspaces", {}).items():
        if not sub["reliable"]:
            out.append(f"The sub-workspace {name} is flagged not reliable (see the notes).")
    return out


def _home_reading(home: dict | None) -> list[str]:
    """What the chair can do at home, to first order, and level."""
    if not home:
        return []
    d, exc = home["dofs"], home["excursions"]
    out = []
    if d["rank"] is not None:
        none = [n for n, how in d["motions"].items() if how == "none"]
        coupled = [n for n, how in d["motions"].items() if how == "coupled"]
        parts = [f"cannot {_join(none)} at all"] if none else []
        if coupled:
            parts.append(f"can {_join(coupled)} only together with other motions")
        text = (f"**At home the chair has {d['rank']} of 6 degrees of freedom** to first order "
                f"(the Jacobian d(pose)/d(actuators) has rank {d['rank']}).")
        out.append(text + (" It " + " and ".join(parts) + " there." if parts else ""))
    dist = {k: v["distance_m"] for k, v in exc.items()}
    if any(v is None for v in dist.values()):
        out.append("**Surge and sway with the home orientation held were not measured:** the "
                   "inverse kinematics does not reach the home pose itself (see report.json "
                   "home.excursions).")
    elif max(dist.values()) < 2 * exc_resolution(exc):
        out.append("**The chair cannot surge or sway without tilting:** with its home "
                   "orientation held it reaches no pose off its home position sideways.")
    else:
        out.append(f"**With its home orientation held** the chair surges "
                   f"-{dist['-surge']:.3f} .. +{dist['+surge']:.3f} m and sways "
                   f"-{dist['-sway']:.3f} .. +{dist['+sway']:.3f} m from home.")
    return out


def exc_resolution(exc: dict) -> float:
    """The resolution [m] the excursion ends were found to (stored with them)."""
    return min((v.get("resolution_m", 1e-4) for v in exc.values()), default=1e-4)


def _sub_volume(sub: dict) -> str:
    """A sub-workspace's volume with its error; a value below its error (a thin set, whose
    extrapolation can even turn negative) as just that bound."""
    v, e = sub["volume_m3"], sub["volume"]["error_m3"]
    return f"below {e:.2g} m^3 (its error)" if v < e else f"{v:.4g} +- {e:.2g} m^3"


def _join(words: list[str]) -> str:
    return words[0] if len(words) == 1 else ", ".join(words[:-1]) + " or " + words[-1]


def _value(v, unit: str) -> str:
    """A design-table value: a number, a per-leg list, or a pair."""
    if isinstance(v, (int, float)):
        return f"{v:.6g} {unit}"
    if v and isinstance(v[0], (list, tuple)):
        return " / ".join(f"{a:g} .. {b:g}" for a, b in v) + f" {unit} (legs 1/2/3)"
    if len(v) == 2:
        return f"{v[0]:g} .. {v[1]:g} {unit}"
    return " / ".join(f"{x:.6g}" for x in v) + f" {unit} (legs 1/2/3)"


def orientation_lines(ow: dict) -> list[str]:
    """The orientation workspace at a point, in plain words."""
    at = ", ".join(f"{v:.3f}" for v in ow["at_m"])
    if ow["single_orientation"]:
        rpy = ", ".join(f"{round(v, 2) + 0.0:+.2f}" for v in ow["rpy_min_deg"])
        return [f"Orientations with o2 at ({at}) m (`orientation_workspace`): one only, roll, "
                f"pitch, yaw ({rpy}) deg. Every one of {ow['fibre_samples']} actuator sets "
                f"that put o2 there gives it (a continuum of actuator sets for one pose): "
                f"the chair cannot tilt or yaw at all at this point."]
    tilts = [t for t in ow["largest_tilt_by_azimuth"]["tilt_deg"] if t is not None]
    lo, hi = ow["rpy_min_deg"], ow["rpy_max_deg"]
    return [
        f"Orientations with o2 at ({at}) m (`orientation_workspace`):",
        f"- volume {ow['volume_deg3']:.4g} +- {ow['volume_error_deg3']:.2g} deg^3 in (roll, "
        f"pitch, yaw); roll {lo[0]:+.2f}..{hi[0]:+.2f}, pitch {lo[1]:+.2f}..{hi[1]:+.2f}, "
        f"yaw {lo[2]:+.2f}..{hi[2]:+.2f} deg",
        f"- tilt {ow['tilt_deg'][0]:.2f}..{ow['tilt_deg'][1]:.2f} deg; the largest tilt "
        f"reached over the azimuths {min(tilts):.2f}..{max(tilts):.2f} deg" if tilts else
        "- no tilt reached",
        f"- torsion {ow['torsion_deg'][0]:+.2f}..{ow['torsion_deg'][1]:+.2f} deg",
    ]


def capability_lines(rep: dict) -> list[str]:
    """The tilt-limited, dexterous and constant-orientation workspaces, in plain words."""
    total = rep.get("volume_m3")
    L = ["Where the chair can go without tilting far (at any yaw; `tilt_limited`, "
         "`capability.png`):", ""]
    for x in rep["tilt_limited"]:
        share = f", {100 * x['share_of_workspace']:.1f}% of the workspace" if total else ""
        L.append(f"- tilt <= {x['tilt_deg']:g} deg: {x['volume_m3']:.4f} +- "
                 f"{x['volume_error_m3']:.4f} m^3{share}"
                 + (f" (`{x['mesh']}`)" if x["mesh"] else " (empty)"))
    L += ["", "Where it can take every orientation with tilt <= phi and torsion within "
              "+-psi (`dexterous`):", ""]
    for x in rep["dexterous"]:
        what = (f"{x['volume_m3']:.3g} +- {x['volume_error_m3']:.2g} m^3" if not x["empty"]
                else f"empty: {x['reason']}")
        L.append(f"- phi {x['tilt_deg']:g} deg, psi {x['yaw_deg']:g} deg: {what}")
    L += ["", "Where it can go holding one orientation (`constant_orientation`):", ""]
    for x in rep["constant_orientation"]:
        rpy = ", ".join(f"{v:g}" for v in x["rpy_deg"])
        what = (f"no volume: {x['degenerate']}" if x.get("degenerate") else
                f"{x['volume_m3']:.3g} +- {x['volume_error_m3']:.2g} m^3")
        L.append(f"- roll, pitch, yaw ({rpy}) deg: {what}")
    return L


#: Plain names of the constraint kinds (wscli.kinematics.constraints.LABELS, kept here so
#: that the report needs no kinematics).
CONSTRAINT_LABELS = {"rrs_spherical": "RRS spherical joints", "spr_spherical":
                     "SPR spherical joints", "elbow": "RRS elbows", "spr_revolute":
                     "SPR revolutes", "interference": "link interference",
                     "chair": "chair interference", "floor": "floor",
                     "actuator_limits": "actuator limits (the ideal workspace's own boundary)"}


def constrained_lines(c: dict) -> list[str]:
    """The real machine's workspace beside the ideal one, in plain words."""
    sh = c["shrinkage"]
    L = [f"Of the ideal workspace ({c['ideal_volume_m3']:.4f} +- "
         f"{c['ideal_volume_error_m3']:.4f} m^3) the built machine keeps "
         f"**{c['volume_m3']:.4f} +- {c['volume_error_m3']:.4f} m^3, "
         f"{100 * c['share_of_ideal']:.1f}%** (`constrained`, `{c['mesh']}`)."
         if c["mesh"] else "The built machine keeps no workspace of volume.", ""]
    if c.get("binds_first"):
        first = c["binds_first"]
        L += [f"What binds first: **{CONSTRAINT_LABELS[first]}**, which alone costs "
              f"{100 * sh[first]['fraction']:.1f}% of the ideal volume.", ""]
    t = c.get("home_tightest")
    if t:
        amount = (f"{t['margin']:.3g} deg" if t["unit"] == "deg"
                  else f"{1000 * t['margin']:.3g} mm")
        L += [f"Tightest at home: {CONSTRAINT_LABELS[t['kind']]} at {t['at']}, with "
              f"{amount} to spare.", ""]
    L += ["| constraint | workspace with it alone [m^3] | volume lost | share of the "
          "boundary it bounds |", "|---|---|---|---|"]
    for k in c["kinds"]:
        x = sh[k]
        lost = max(x["fraction"], 0.0)
        L.append(f"| {CONSTRAINT_LABELS[k]} | {x['volume_m3']:.4f} +- "
                 f"{x['volume_error_m3']:.4f} | {100 * lost:.1f}% | "
                 f"{100 * c['binding'].get(k, 0.0):.1f}% |")
    a = sh["all"]
    L.append(f"| all together | {a['volume_m3']:.4f} +- {a['volume_error_m3']:.4f} | "
             f"{100 * max(a['fraction'], 0.0):.1f}% | "
             f"{100 * c['binding'].get('actuator_limits', 0.0):.1f}% by the actuator "
             f"limits |")
    ic = c["interior_check"]
    L += ["", f"Each constraint alone is solved on nodes {sh[c['kinds'][0]]['node_spacing_m']:g} "
              f"m apart, all together on {a['node_spacing_m']:g} m (`constrained_binding.png` "
              f"colours the boundary by what bounds it; `constrained_actuator_map.png` shows "
              f"the actuator box by the first violated constraint). Check: "
              f"{ic['outside_solid']} of {ic['samples']} random actuator sets that clear every "
              f"constraint put o2 more than {ic['slack_m']:g} m outside the solid."]
    if c.get("paper_missed_fraction") is not None:
        L.append(f"The paper method's envelope misses {100 * c['paper_missed_fraction']:.2f}% "
                 f"of the constrained workspace (it knows no constraint, so it holds the rest "
                 f"and more).")
    return L


def markdown(rep: dict, pictures: list[str]) -> str:
    """The whole page. ``pictures``: the PNG files present in the folder."""
    cfg = rep["config"]
    g, lim, home = cfg["geometry"], cfg["limits"], cfg["home"]
    L = [f"# Workspace report: {rep['name']}", "",
         f"wscli {rep['version']}, method `{rep['method']}`. Units: metres, radians inside; "
         f"degrees where a name ends in `_deg`. Every number below is a key of `report.json`.",
         "", "## Reading", ""]
    if rep.get("envelope"):
        L += ["### What the chair can do", "", *chair_can_do(rep["envelope"]), "",
              *envelope_lines(rep["envelope"]), ""]
        if (rep.get("orientation_workspace") or {}).get("at_m"):
            L += [*orientation_lines(rep["orientation_workspace"]), ""]
        if rep.get("tilt_limited"):
            L += [*capability_lines(rep), ""]
        if rep.get("constrained"):
            L += ["### The built machine: joint stops, solid links, the chair and the floor",
                  "", *constrained_lines(rep["constrained"]), ""]
        L += ["### The workspace", ""]
    L += [f"- {line}" for line in reading(rep)]
    L += ["", "## Design", "", "| quantity | value |", "|---|---|"]
    for k, v in g.items():
        if k == "inner_base":
            L.append(f"| inner base {{n20}} in {{n11}} | offset z {v['offset_z']:g} m, twist "
                     f"{v['twist_deg']:g} deg |")
        else:
            L.append(f"| {k} | {_value(v, 'm')} |")
    L += [f"| theta limits | {_value(lim['theta_deg'], 'deg')} |",
          f"| r limits | {_value(lim['r'], 'm')} |",
          f"| home theta | {_vec(home['theta_deg'], 'g')} deg |",
          f"| home r | {_vec(home['r'], 'g')} m |",
          f"| mounting | {cfg['mounting']} |", ""]
    L += ["## Workspace", "", "| measure | value |", "|---|---|"]
    dense = rep.get("dense")
    if dense:
        v = dense["volume"]
        L += [f"| dense volume | {v['value_m3']:.4f} +- {v['error_m3']:.4f} m^3 "
              f"({_pct(v['relative_error'])}) |",
              f"| at voxel 2h, half the sampling / 4h, a quarter | "
              f"{v['sequence']['volume_m3'][1]:.4f} / {v['sequence']['volume_m3'][2]:.4f} m^3 |",
              f"| voxel | {dense['voxel_m']:g} m (the boundary surface is sub-voxel) |",
              f"| mesh | {rep['mesh']['faces']} faces, watertight {rep['mesh']['watertight']}, "
              f"area {rep['mesh']['area_m2']:.3f} m^2 |",
              f"| bounding box | {_vec(rep['bbox_min'])} .. {_vec(rep['bbox_max'])} m |",
              f"| centroid | {_vec(rep['centroid'])} m |",
              f"| interior check | {dense['interior_check']['outside_shell']} of "
              f"{dense['interior_check']['assembled']} random samples outside |"]
    paper = rep.get("paper")
    if paper:
        L += [f"| paper envelope | {paper['volume_m3']:.4f} +- {paper['volume_error_m3']:.4f} "
              f"m^3; {paper['not_assembled']} of {paper['points']} points not assembled |"]
    if rep.get("paper_missed_fraction") is not None:
        c = paper["comparison"]["distance_dense_boundary_to_paper_surfaces_m"]
        L += [f"| dense volume outside the paper envelope | {_pct(rep['paper_missed_fraction'])} "
              f"|", f"| dense boundary to paper surfaces | median {_mm(c['median'])}, p90 "
              f"{_mm(c['p90'])}, max {_mm(c['max'])} |"]
    af = rep["assembled_fraction"]
    L += [f"| actuator box assembled (outer / inner) | {_pct(af['outer'])} / "
          f"{_pct(af['inner'])} |"]
    for name, sub in rep.get("sub_workspaces", {}).items():
        flag = "" if sub["reliable"] else " (not reliable)"
        L.append(f"| sub-workspace {name} | {_sub_volume(sub)}{flag} |")
    L.append("")
    home = rep.get("home")
    if home:
        d = home["dofs"]
        L += ["## Degrees of freedom at home", ""]
        if d["rank"] is not None:
            L += [f"Rank {d['rank']} of the 6 x 6 Jacobian d(pose)/d(actuators) at home "
                  f"(crank rates times d1, angular velocity times {d['length_m']:.4g} m); "
                  f"singular values {', '.join(f'{x:.3g}' for x in d['singular_values'])}.",
                  "", "| motion | at home, to first order | share in the range |",
                  "|---|---|---|"]
            words = {"alone": "alone", "coupled": "only with other motions",
                     "none": "not at all"}
            for name, how in d["motions"].items():
                L.append(f"| {name} | {words[how]} | {d['share_in_range'][name]:.3f} |")
        L += ["", "With the home orientation held (excursions from home, to the first "
              "pose not reachable on the home branch within the limits):", "",
              "| direction | distance |", "|---|---|"]
        for k, v in home["excursions"].items():
            L.append(f"| {k} | {_num(v['distance_m'], '.4f')} m |")
        L.append("")
    sym = rep.get("symmetry")
    if sym:
        marks = sym.get("design_symmetric", dict.fromkeys(sym["transforms"], True))
        L += ["## Symmetry", "", sym["note"], "",
              f"Expected value where the design is symmetric: {sym['expected_iou']:g}.", "",
              "| workspace | transform | design symmetric | mesh IoU | voxel IoU | "
              "voxel IoU at 2h |", "|---|---|---|---|---|---|"]
        for key in ("dense", "paper"):
            if key in sym:
                for t, desc in sym["transforms"].items():
                    L.append(f"| {key} | {desc} | {'yes' if marks[t] else 'no'} | "
                             f"{sym[key]['mesh_iou'][t]:.4f} | "
                             f"{sym[key]['voxel_iou'][t]:.4f} | "
                             f"{sym[key]['voxel_iou_at_2h'][t]:.4f} |")
        for key in ("dense", "paper"):
            if key in sym and sym[key].get("asymmetry"):
                L += ["", f"{key}: the part that does not map onto itself, extrapolated from h "
                      f"and 2h, and the method's own error:", "",
                      "| transform | not mapping | method's error | at h | at 2h |",
                      "|---|---|---|---|---|"]
                for t, a in sym[key]["asymmetry"].items():
                    L.append(f"| {sym['transforms'][t]} | {a['not_mapping_m3']:.4g} m^3 | "
                             f"{a['method_error_m3']:.2g} m^3 | {a['not_mapping_at_h_m3']:.4g} | "
                             f"{a['not_mapping_at_2h_m3']:.4g} |")
        for key in ("dense", "paper"):
            if key in sym:
                L.append(f"\n{key}: centroid {sym[key]['centroid_offset_from_z_axis_m']:.2e} m "
                         f"from the z axis.")
        L.append("")
    sing = rep.get("singularity")
    if sing:
        t = sing["task_space"]
        L += ["## Singularity", ""]
        if t.get("degenerate"):
            L += [f"Constant-orientation maps: none ({t['degenerate']}).", ""]
        else:
            L += [f"Constant terminal orientation XYX {_vec(t['orientation_euler_xyx_deg'], 'g')}"
                  f" deg; characteristic length L = {t['characteristic_length_m']:.4g} m.", "",
                  "| measure | value |", "|---|---|",
                  f"| global conditioning index (mean 1/kappa) | "
                  f"{_num(t['global_conditioning_index'])} |",
                  f"| minimum 1/kappa found | {_num(t['conditioning_min'])} at "
                  f"{_vec(t['conditioning_min_at'])} m |",
                  f"| constant-orientation volume (grid {t['grid_per_axis']}^3) | "
                  f"{_num(t['volume_m3'], '.3g')} m^3 |",
                  f"| reachable grid points span | {_vec(t['reachable_min'])} .. "
                  f"{_vec(t['reachable_max'])} m |",
                  f"| map extent (padded) | {_vec(t['extent_min'])} .. {_vec(t['extent_max'])} m |"]
            for k, v in t["indicator_min"].items():
                L.append(f"| minimum of {sing['indicators'][k]} | {_num(v)} |")
            L.append("")
        a = sing["actuator_space"]
        share = a["assembled_fraction_of_slices"]
        L += [f"Actuator space: theta_3 slices at {_vec(a['theta3_deg'], 'g')} deg, "
              f"{a['grid_per_axis']}^2 points each; assembled {_pct(share)}; minimum fold "
              f"closeness {_num(a['fold_closeness_min'])}; minimum leg indicator "
              f"{_num(a['type_1_min'])}.", ""]
    if rep.get("loads"):
        L += ["## Actuator sizing", ""] + loads_lines(rep["loads"]) + [""]
    shown = [(f, c) for f, c in PICTURES if f in pictures]
    if shown:
        L += ["## Pictures", ""]
        for f, caption in shown:
            L += [f"**{caption}**", "", f"![{caption}]({f})", ""]
    if rep.get("notes"):
        L += ["## Notes", ""] + [f"- {n}" for n in rep["notes"]] + [""]
    if rep.get("timings_s"):
        L += ["## Time", "", ", ".join(f"{k} {v:.1f} s" for k, v in rep["timings_s"].items()),
              ""]
    return "\n".join(L)


def chair_can_do(env: dict) -> list[str]:
    """The motion envelope in plain words: which DOFs the chair makes alone from the neutral
    pose, how far, and the largest ranges anywhere."""
    single = env["single_dof"]
    where = "home" if env["neutral"].get("is_home", True) else "the neutral pose"
    alone = [n for n, e in single.items() if e["max"] - e["min"] > 2 * e["resolution"]]
    stuck = [n for n in single if n not in alone]
    out = []
    if alone:
        parts = [f"{n} {single[n]['min']:+.3g} .. {single[n]['max']:+.3g} {single[n]['unit']}"
                 for n in alone]
        out.append(f"From {where} the chair makes {_join(alone)} on its own "
                   f"({'; '.join(parts)}).")
    if stuck:
        motions = env["neutral"].get("motions") or {}
        none = [n for n in stuck if motions.get(n) == "none"]
        some = [n for n in stuck if n not in none]
        why = []
        if some:
            why.append(f"{_join(some)} come{'s' if len(some) == 1 else ''} only combined with "
                       f"other motions there")
        if none:
            why.append(f"no actuator motion gives any {_join(none)} there")
        out.append(f"It cannot {_join(stuck)} from {where} with the other DOFs held: "
                   f"{'; '.join(why)} (rank {env['neutral']['rank']} of 6). How far they go from a "
                   f"tilted or offset neutral: `wscli envelope --neutral X,Y,Z,ROLL,PITCH,YAW`.")
    c = env["combined"]
    out.append(f"Anywhere in the workspace, with the other DOFs free: tilt up to "
               f"{c['tilt']['max']:.1f} deg, roll {c['roll']['min']:+.1f} .. "
               f"{c['roll']['max']:+.1f} deg, pitch {c['pitch']['min']:+.1f} .. "
               f"{c['pitch']['max']:+.1f} deg, yaw {c['yaw']['min']:+.1f} .. "
               f"{c['yaw']['max']:+.1f} deg; heave {c['heave']['min']:+.3f} .. "
               f"{c['heave']['max']:+.3f} m from home.")
    return [" ".join(out)]


def envelope_lines(env: dict) -> list[str]:
    """The motion envelope (report.json ``envelope``) as Markdown lines: a table of the
    single-DOF excursions and what stops them, then the combined ranges."""
    n = env["neutral"]
    home = "home" if n.get("is_home", True) else "the neutral pose"
    out = [f"From {home}: o2 = {_vec(n['o2'])} m, roll/pitch/yaw {_vec(n['rpy_deg'], '+.2f')} "
           f"deg (rank {n['rank']} of 6 there). Each DOF alone, the other five held, as far as "
           f"every pose on the way is reachable on the home branch within the limits:", "",
           "| DOF | min | max | stopped at min by | stopped at max by |", "|---|---|---|---|---|"]
    for name, e in env["single_dof"].items():
        fmt = ".4f" if e["unit"] == "m" else ".2f"
        lo, hi = e["min"] + 0.0, e["max"] + 0.0  # no -0.0000
        lo, hi = (0.0 if abs(x) < e["resolution"] / 2 else x for x in (lo, hi))
        out.append(f"| {name} | {lo:{fmt}} {e['unit']} | {hi:{fmt}} {e['unit']} | "
                   f"{e['stopped_by']['min']} | {e['stopped_by']['max']} |")
    # What stopped each motion, once each ("cannot move alone" is said above the table).
    notes = {d for e in env["single_dof"].values() for d in e["detail"].values()
             if d and not d.startswith("from this pose the chair cannot")}
    out += [""] + [f"- {d}" for d in sorted(notes)]
    out += ["", "Combined: each DOF's extreme anywhere in the workspace (the other five free):",
            "", "| DOF | min | max |", "|---|---|---|"]
    for name, c in env["combined"].items():
        fmt = ".4f" if c["unit"] == "m" else ".2f"
        lo = f"{c['min']:{fmt}} {c['unit']}" if "min" in c else "-"
        out.append(f"| {name} | {lo} | {c['max']:{fmt}} {c['unit']} |")
    return out


def loads_lines(ld: dict) -> list[str]:
    """The actuator-sizing section (report.json ``loads``) as Markdown lines."""
    if ld.get("degenerate"):
        return [f"No sizing grid: {ld['degenerate']}."]
    e = ", ".join(f"{x:g}" for x in ld["orientation_euler_xyx_deg"])
    pa, w, k = ld["peak_acceleration"], ld["workload"], ld["inverse_condition_range"]
    out = [f"Over the constant-orientation workspace at XYX ({e}) deg "
           f"({ld['grid_points_reachable']} reachable points of a {ld['grid_per_axis']}^3 grid), "
           f"with gravity and the workload F = {_vec(w['force_N'], 'g')} N, "
           f"T = {_vec(w['torque_Nm'], 'g')} N m on the chair. Peak: at rest, plus "
           f"{pa['linear_m_s2']:g} m/s^2 and {pa['angular_deg_s2']:g} deg/s^2 in the worst "
           f"directions at once. 1/kappa over these points: {k[0]:.3g} .. {k[1]:.3g}; "
           f"efforts grow without bound towards a singularity, so read each peak with the "
           f"1/kappa where it occurs.", "",
           "| actuator | largest static | at o2 [m] | static range | largest peak | "
           "at o2 [m] | 1/kappa there |", "|---|---|---|---|---|---|---|"]
    for name, a in ld["actuators"].items():
        u = a["unit"]
        out.append(f"| {name} | {a['static_max']:.4g} {u} | {_vec(a['static_max_at'])} | "
                   f"{a['static_range'][0]:.4g} .. {a['static_range'][1]:.4g} {u} | "
                   f"{a['peak_max']:.4g} {u} | {_vec(a['peak_max_at'])} | "
                   f"{a['inverse_condition_at_peak']:.3g} |")
    return out


def dofs_line(d: dict) -> str:
    """The chair's first-order motions at home (``dofs`` of report.json), as a designer names
    them."""
    if d["rank"] is None:
        return f"degrees of freedom not available ({d['note']})"
    groups = [(how, [n for n, h in d["motions"].items() if h == how])
              for how in ("alone", "coupled", "none")]
    words = {"alone": "alone", "coupled": "only combined with others", "none": "not at all"}
    sv = ", ".join(f"{x:.3g}" for x in d["singular_values"])
    return (f"rank {d['rank']} of 6 (singular values {sv}); "
            + "; ".join(f"{words[how]}: {', '.join(names)}" for how, names in groups if names))


def per_leg(values, fmt: str = ".6g") -> str:
    """One value, or three (legs 1/2/3) where they differ."""
    values = list(values)
    if all(v == values[0] for v in values):
        return format(values[0], fmt)
    return "/".join(format(v, fmt) for v in values) + " (legs 1/2/3)"


def vector(v) -> str:
    """A vector as (+x.xxxxxx, ...): rounded first, then + 0.0, so that a rounding-level
    -1e-17 prints as +0.000000, not -0.000000."""
    return "(" + ", ".join(f"{x:+.6f}" for x in np.round(np.ravel(v), 6) + 0.0) + ")"


def summary(rep: dict, target: Path, paths: list[Path]) -> list[str]:
    """The terminal summary of a sweep report, line by line."""
    out = []
    out.append(f"design {rep['name']}: results in {target}/")
    af = rep["assembled_fraction"]
    out.append(f"  actuator box on the home branch: outer {af['outer']:.1%}, "
               f"inner {af['inner']:.1%}")
    if rep["volume_m3"] is not None:
        d, mesh = rep["dense"], rep["mesh"]
        v = d["volume"]
        out.append(f"  dense workspace volume: {rep['volume_m3']:.4f} +- "
                   f"{rep['volume_error_m3']:.4f} m^3 ({v['relative_error']:.2%}; "
                   f"{v['sequence']['volume_m3'][1]:.4f} m^3 at voxel 2h from half the "
                   f"sampling)")
        out.append(f"  dense mesh (sub-voxel surface, voxel {d['voxel_m']:g} m): "
                   f"{mesh['faces']} faces, watertight {mesh['watertight']}, area "
                   f"{mesh['area_m2']:.3f} m^2, encloses {mesh['volume_m3']:.4f} m^3 (the "
                   f"reported volume)")
        out.append(f"  bounding box {vector(rep['bbox_min'])} .. {vector(rep['bbox_max'])} m, "
                   f"centroid {vector(rep['centroid'])} m")
        short = _mesh_short(d)
        if short:
            out.append(f"  extreme points beyond the mesh (it stops short at sharp rims): {short}")
        ic = d["interior_check"]
        out.append(f"  interior check: {ic['outside_shell']} of {ic['assembled']} random "
                   f"assembled samples outside the boundary-sampled solid")
    if rep["paper"] is not None:
        p = rep["paper"]
        out.append(f"  paper procedure: {p['points']} points on {p['two_faces']} two-faces, "
                   f"{p['not_assembled']} not assembled; envelope {p['volume_m3']:.4f} +- "
                   f"{p['volume_error_m3']:.4f} m^3, surfaces close: {p['surfaces_close']}")
    if rep["paper_missed_fraction"] is not None:
        c = rep["paper"]["comparison"]["distance_dense_boundary_to_paper_surfaces_m"]
        out.append(f"  paper method misses {rep['paper_missed_fraction']:.2%} of the dense "
                   f"volume; dense boundary to paper surfaces: median {_mm(c['median'])}, "
                   f"90% {_mm(c['p90'])}, max {_mm(c['max'])}")
    for name, sub in rep["sub_workspaces"].items():
        flag = "" if sub["reliable"] else "  NOT RELIABLE (see notes in report.json)"
        out.append(f"  sub-workspace {name}: {_sub_volume(sub)} ({sub['frame']}){flag}")
    marks = rep["symmetry"].get("design_symmetric")
    for key in ("dense", "paper"):
        if key in rep["symmetry"]:
            sym = rep["symmetry"][key]
            mesh, voxel = sym["mesh_iou"].values(), sym["voxel_iou"].values()
            kept = [t for t, ok in (marks or {}).items() if ok]
            what = ("1 for the true workspace of this symmetric design" if not marks else
                    f"the design is symmetric only under {', '.join(kept)}" if kept else
                    "the design has none of these symmetries")
            out.append(f"  symmetry ({key}): IoU with 120/240-deg turns and x mirror: mesh "
                       f"{min(mesh):.4f} .. {max(mesh):.4f}, voxel solid {min(voxel):.4f} .. "
                       f"{max(voxel):.4f} ({what}), centroid "
                       f"{sym['centroid_offset_from_z_axis_m']:.1e} m off the z axis")
    if rep.get("home"):
        out.append(f"  motions at home: {dofs_line(rep['home']['dofs'])}")
        exc = rep["home"]["excursions"]
        out.append("  with the home orientation held: " + ", ".join(
            f"{k} {_num(v['distance_m'], '.3f')} m" for k, v in exc.items()))
    task = rep["singularity"]["task_space"]
    if task["degenerate"]:
        out.append(f"  singularity maps: none at this orientation: {task['degenerate']}")
    else:
        euler = ", ".join(f"{x:g}" for x in task["orientation_euler_xyx_deg"])
        out.append(f"  constant orientation XYX ({euler}) deg: "
                   f"volume about {task['volume_m3']:.2g} m^3, global conditioning index "
                   f"{task['global_conditioning_index']:.3g}, minimum 1/kappa "
                   f"{task['conditioning_min']:.3g}")
    env = rep.get("envelope")
    if env:
        alone = [f"{n} {e['min']:+.3g}..{e['max']:+.3g} {e['unit']}"
                 for n, e in env["single_dof"].items()
                 if e["max"] - e["min"] > 2 * e["resolution"]]
        out.append("  from home, alone: " + (", ".join(alone) if alone else "none")
                   + f"; tilt anywhere up to {env['combined']['tilt']['max']:.1f} deg")
    if rep.get("tilt_limited"):
        out.append("  tilt-limited workspaces: " + ", ".join(
            f"tilt <= {x['tilt_deg']:g} deg {x['volume_m3']:.3f} +- {x['volume_error_m3']:.3f}"
            for x in rep["tilt_limited"]) + " m^3")
    c = rep.get("constrained")
    if c:
        first = c.get("binds_first")
        out.append(f"  constrained workspace (joint stops, solid links, chair, floor): "
                   f"{c['volume_m3']:.4f} +- {c['volume_error_m3']:.4f} m^3, "
                   f"{c['share_of_ideal']:.1%} of the ideal"
                   + (f"; binds first: {CONSTRAINT_LABELS[first]} (alone -"
                      f"{max(c['shrinkage'][first]['fraction'], 0):.1%})" if first else ""))
    ld = rep.get("loads")
    if ld and not ld.get("degenerate"):
        acts = ld["actuators"]
        torque = max(acts[k]["static_max"] for k in ("theta_1", "theta_2", "theta_3"))
        force = max(acts[k]["static_max"] for k in ("r_1", "r_2", "r_3"))
        ptorque = max(acts[k]["peak_max"] for k in ("theta_1", "theta_2", "theta_3"))
        pforce = max(acts[k]["peak_max"] for k in ("r_1", "r_2", "r_3"))
        out.append(f"  actuator sizing (constant orientation): holding torque up to "
                   f"{torque:.4g} N m, leg force up to {force:.4g} N; with the acceleration "
                   f"spec {ptorque:.4g} N m and {pforce:.4g} N")
    elif ld:
        out.append(f"  actuator sizing: none ({ld['degenerate']})")
    out.append("  time: " + ", ".join(f"{k} {v:.1f} s" for k, v in rep["timings_s"].items()))
    out.append("  files: " + ", ".join(p.name for p in paths))
    return out


def motion_lines(info: dict, target, paths) -> list[str]:
    """The terminal summary of ``wscli motion``."""
    out = [f"design {info['design']}: motion along {info['trajectory']} "
           f"({info['form'].replace('_', ' ')}, {info['steps']} steps of {info['step_s']:g} s)"]
    stop = info["stopped_by"]
    if stop is None:
        out.append(f"  feasible over the whole path ({info['duration_s']:g} s)")
    elif info["feasible_until_s"] is None:
        out.append(f"  NOT feasible from the start: {stop['what']}: {stop['detail']}")
        if stop["what"] == "singularity":
            out.append("  the start pose itself is singular (as the paper design's level home "
                       "is): start the path away from it (sinusoids.neutral, or another start)")
    else:
        until = info["feasible_until_s"]
        out.append(f"  NOT feasible after {until:g} s of {info['duration_s']:g} s: "
                   f"{stop['what']}: {stop['detail']}")
        out.append(f"  the {info['steps'] - info['feasible_steps']} steps from {stop['at_s']:g} s"
                   f" are marked infeasible in motion.csv (nan), not computed")
    cols = info["columns"]

    def peak(prefix, unit, n=3):
        best = max(((cols.get(f"{prefix}{j}{unit}") or {"peak": -1.0})["peak"], j)
                   for j in range(1, n + 1))
        c = cols.get(f"{prefix}{best[1]}{unit}")
        return None if c is None else (c["peak"], best[1], c["peak_at_s"])

    parts = []
    for label, prefix, unit, u in (("crank rate", "theta_dot_", "_deg_s", "deg/s"),
                                   ("leg rate", "r_dot_", "_m_s", "m/s"),
                                   ("torque", "torque_", "_Nm", "N m"),
                                   ("leg force", "force_", "_N", "N"),
                                   ("crank power", "power_theta_", "_W", "W"),
                                   ("leg power", "power_r_", "_W", "W")):
        p = peak(prefix, unit)
        if p is not None:
            parts.append(f"{label} {p[0]:.4g} {u} (actuator {p[1]}, {p[2]:g} s)")
    if parts:
        out.append("  peaks while feasible: " + "; ".join(parts))
    if info["efforts"] != "computed":
        out.append(f"  efforts: {info['efforts']}")
    k = cols.get("inverse_condition")
    if k:
        out.append(f"  1/kappa along the feasible part: {k['min']:.3g} .. {k['max']:.3g} "
                   f"(threshold {info['inverse_condition_threshold']:g})")
    out.append(f"  results in {target}/: " + ", ".join(p.name for p in paths))
    return out
