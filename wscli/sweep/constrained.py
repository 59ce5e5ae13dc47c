"""The constrained workspace: where o2 can go once joints have stops and bodies have size
(DESIGN.md s.8, :mod:`wscli.kinematics.constraints`).

**Why a field over the fibres, not the boundary strata.** The dense method samples the
boundary of a product of two 3-D feasible sets (outer x inner). Joint limits of one
mechanism keep that product (they would only add strata to each factor), but link
interference between the two mechanisms, the chair against the RRS links and the floor
under the chair depend on theta and r together: the feasible set is no longer a product, and
the new strata are 5-D sets whose images' envelopes sampling cannot reach. So, as for the
tilt-limited workspaces (:mod:`wscli.sweep.capability`), each point x asks its own fibre
(every actuator set putting o2 at x, :mod:`wscli.kinematics.fibre`):

    mu(x) = max over the fibre of x of min over the constraints of their margins

(angles in rad counted as metres at 1 m: the zero set does not depend on the scale), and the
constrained workspace is W_c = W n {mu >= 0}, W the ideal workspace. mu is found at the
nodes of a grid by least squares on the fibre, with the hinge residual max(0, delta - g_i)
over every constraint column i: zero exactly where every margin reaches delta, so the steps
push the binding constraints outward until they clear. Each node's value is the least
margin at its witness, a lower bound on mu (so W_c errs small, never large); marching cubes
of -mu on the nodes and a manifold3d intersection with W's sub-voxel mesh give the solid.
Each constraint kind alone is the same construction with that kind's columns only: its
shrinkage is what it costs by itself.

**How we know nothing is missed.** Every random 6-D sample that assembles and clears every
constraint is a witness: its point must lie in W_c. The stage counts the ones that do not
(within a node spacing), the constrained twin of the dense method's interior check.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy import ndimage

from wscli import surface
from wscli.grid import Grid, Volume
from wscli.kinematics import constraints as C
from wscli.kinematics import fibre
from wscli.kinematics.simulator import Simulator
from wscli.mesh import MeshError, from_field
from wscli.sweep.capability import SEED_CHUNK, least_per_node, lowest_neighbours, node_grid
from wscli.sweep.marking import cell_least

#: The group of every constraint together.
ALL = "all"
#: Margin the least squares aim for, in node spacings: past it a node is settled.
TARGET_SPACINGS = 1.0
#: Least-squares steps per node: FIRST_STEPS for every node, the rest for those whose least
#: margin is then above -HOPELESS_SPACINGS node spacings.
STEPS = 16
FIRST_STEPS = 5
HOPELESS_SPACINGS = 2.0
#: Value given to nodes inside the ideal workspace that no witness reached [m]: outside
#: every constrained solid.
NO_WITNESS = -1.0
#: A node outside the level next to a node inside it is solved again from the witnesses of
#: this many of its highest neighbours (one may fail to reach the fibre where the other
#: would not), in up to RESTART_ROUNDS rounds: each round those next to a node the last one
#: brought inside. The least squares stop at the best margin of the basin they start in, or
#: short of it. Measured on paper-built (the sweep's 4 cm nodes) against a restart of every
#: node below the target from all six neighbours: before, 334 of the 12,853 solved nodes
#: outside the level came inside (and 187 without a witness); after, 133, by a median 1.3 mm
#: of margin (and 188 without a witness, which these restarts do not reach). The volume rose
#: 3 %.
RESTARTS = 2
RESTART_ROUNDS = 3

NOTE = (
    "The constrained workspace is W n {mu >= 0}: mu(x) the best least margin over the "
    "actuator sets that put o2 at x, found at grid nodes by least squares over each node's "
    "fibre (a lower bound: the solid errs small), marching cubes of -mu intersected with the "
    "ideal workspace's sub-voxel mesh (manifold3d). Its error comes from the same "
    "construction on every second and fourth node, plus the ideal workspace's error in "
    "proportion where its boundary bounds the solid.")


@dataclass
class MarginField:
    """mu per group (ALL and each kind the design checks) at the nodes of ``grids[group]``
    (``grid`` for ALL, every second node of it for the kinds alone) [m];
    witness (nx, ny, nz, 6) of ALL (NaN where none); stats for the report; feasible (K, 3)
    the points of the random samples that clear every constraint (the interior check)."""

    grid: Grid
    mu: dict[str, np.ndarray]
    grids: dict[str, Grid]
    witness: np.ndarray
    feasible: np.ndarray
    stats: dict


def _columns(hw: C.Hardware, group: str) -> list[str]:
    return hw.kinds if group == ALL else [group]


def hinge_residual(hw: C.Hardware, sim: Simulator, kinds: list[str], target: float
                   ) -> Callable:
    """max(0, target - g_i) over every constraint column of ``kinds``: zero where each
    margin reaches target.

    The clearances are capped where the hinge is zero anyway: a clearance column is the core
    distance capped at ``cap``, less the least clearance, so past target + the least
    clearance it adds nothing (the values are the same as with the default cap). The
    bounding-sphere test then skips more pairs: a quarter of the margins' time, which is
    most of the constrained workspace's."""
    m = sim.machine
    cap = min(C.CLEARANCE_CAP, target + hw.min_clearance)

    def residual(fk, params=None) -> np.ndarray:
        g = C.fast_margins(hw, m, fk.q, fk, kinds, cap).values
        return np.maximum(target - np.nan_to_num(g, nan=-1.0), 0.0)

    return residual


def _least(hw: C.Hardware, sim: Simulator, q: np.ndarray, kinds: list[str]) -> np.ndarray:
    """(N,) the least margin of ``kinds`` at q (-inf where FK does not assemble)."""
    fk = sim.fk(q, bulk=True)
    g = C.fast_margins(hw, sim.machine, q, fk, kinds).values
    least = g.min(axis=1) if g.shape[1] else np.full(len(q), np.inf)
    return np.where(fk.assembled, least, -np.inf)


def _seeds(sim: Simulator, hw: C.Hardware, grid: Grid, groups: list[str], samples: int,
           seed: int) -> tuple[dict, dict, np.ndarray, int]:
    """Per group, per node cell: the largest least margin of the random actuator sets whose
    o2 falls in it (-inf where none) and that set; the points of the sets that clear every
    constraint; how many assembled."""
    m = sim.machine
    best = {g: np.full(grid.voxels, np.inf) for g in groups}  # less the best margin
    best_q = {g: np.full((grid.voxels, 6), np.nan) for g in groups}
    rng = np.random.default_rng(seed)
    shape = np.array(grid.shape)
    feasible, assembled = [], 0
    for start in range(0, samples, SEED_CHUNK):
        n = min(SEED_CHUNK, samples - start)
        q = rng.uniform(m.lower, m.upper, (n, 6))
        fk = sim.fk(q, bulk=True)
        a = fk.assembled
        assembled += int(a.sum())
        qa = q[a]
        fa = _subset(fk, a)
        mg = C.fast_margins(hw, m, qa, fa)
        kinds = mg.of_kind()
        least = mg.least
        feasible.append(fa.o2[least >= 0])
        idx = grid.index(fa.o2)
        ok = np.all((idx >= 0) & (idx < shape), axis=1)
        flat = np.ravel_multi_index(tuple(idx[ok].T), grid.shape)
        for g in groups:
            score = (least if g == ALL else kinds[g])[ok]
            cell_least(flat, -score, qa[ok], best[g], best_q[g])  # the greatest score
    return {g: -b for g, b in best.items()}, best_q, np.concatenate(feasible), assembled


def _subset(fk, keep: np.ndarray):
    """The forward kinematics of the samples ``keep`` (a mask) only (``fk`` itself where the
    mask keeps all: the seeds of a machine whose whole box assembles are not copied)."""
    from wscli.kinematics.simulator import Poses, TerminalPoses

    if keep.all():
        return fk

    def poses(p):
        return Poses(p.o[keep], p.R[keep], p.assembled[keep], p.residual[keep])

    return TerminalPoses(fk.o2[keep], fk.R[keep], poses(fk.outer), poses(fk.inner),
                         fk.assembled[keep], None if fk.q is None else fk.q[keep])


def _solve(sim: Simulator, hw: C.Hardware, q0: np.ndarray, x: np.ndarray, kinds: list[str],
           target: float, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(witness q, least margin there) from q0 on the fibres of x; -inf where the fibre was
    not reached. A first few steps for every node, the rest only for the nodes that are
    within :data:`HOPELESS_SPACINGS` of clearing (deep inside a constraint, only the sign
    of a node's value shapes the solid)."""
    if not len(x):
        return np.empty((0, 6)), np.empty(0)
    residual = hinge_residual(hw, sim, kinds, target)
    q, _, on = fibre.least_squares(sim, q0, x, residual, FIRST_STEPS)
    value = np.where(on, _least(hw, sim, q, kinds), -np.inf)
    more = np.flatnonzero(on & (value < target) & (value > -HOPELESS_SPACINGS * target))
    if len(more) and steps > FIRST_STEPS:
        q2, _, on2 = fibre.least_squares(sim, q[more], x[more], residual, steps - FIRST_STEPS)
        v2 = np.where(on2, _least(hw, sim, q2, kinds), -np.inf)
        better = v2 > value[more]
        q[more[better]], value[more[better]] = q2[better], v2[better]
    return q, value


def margin_field(sim: Simulator, hw: C.Hardware, lo: np.ndarray, hi: np.ndarray, h: float,
                 samples: int, seed: int = 0,
                 inside: Callable[[np.ndarray], np.ndarray] | None = None,
                 steps: int = STEPS, progress: Callable[[str], None] = lambda _: None
                 ) -> MarginField:
    """mu of every group on a grid of node spacing h over [lo, hi] (the ideal workspace's
    bounds); ``inside`` tells the points surely inside the ideal workspace."""
    grid = Grid.around(lo, hi, h, 2.0 * h, multiple=4)
    groups = [ALL, *hw.kinds]
    progress("forward seeds and their margins")
    best, best_q, feasible, assembled = _seeds(sim, hw, grid, groups, samples, seed)
    target = TARGET_SPACINGS * h
    centres = grid.centres(np.argwhere(np.ones(grid.shape, dtype=bool)))
    within = np.ones(grid.voxels, dtype=bool) if inside is None else inside(centres)
    mu = {}
    witness = np.full((grid.voxels, 6), np.nan)
    # ALL first: from each node cell's best seed.
    todo = np.flatnonzero(np.isfinite(best[ALL]))
    progress(f"constraint margins at {len(todo)} nodes")
    q, value = _solve(sim, hw, best_q[ALL][todo], centres[todo], hw.kinds, target, steps)
    v = np.full(grid.voxels, -np.inf)
    v[todo] = value
    witness[todo[np.isfinite(value)]] = q[np.isfinite(value)]
    # Nodes inside W that no seed reached, or whose fibre was not reached, again from the
    # nearest witness (its actuators are on a neighbouring fibre).
    v, witness, again = _from_nearest(sim, hw, grid, v, witness, within, centres, hw.kinds,
                                      target, steps)
    v, witness, restarts, up = _from_higher_neighbours(sim, hw, grid, v, witness, within,
                                                       centres, hw.kinds, target, steps)
    mu[ALL] = v
    solved = {ALL: int(len(todo) + again)}
    restarted, raised = {ALL: restarts}, {ALL: up}
    # Each kind alone: a witness of ALL holds it already; elsewhere its own least squares.
    have = np.isfinite(witness[:, 0])
    at_witness = np.full((grid.voxels, len(hw.kinds)), -np.inf)
    if have.any():
        fk = sim.fk(witness[have], bulk=True)
        per = C.fast_margins(hw, sim.machine, witness[have], fk).of_kind()
        at_witness[have] = np.column_stack([per[k] for k in hw.kinds])
    # Each kind alone on every second node (its shrinkage is a summary, not a solid to
    # build on: a coarser field, with the error its own sequence then gives).
    sub = np.zeros(grid.shape, dtype=bool)
    sub[::2, ::2, ::2] = True
    sub = sub.ravel()
    for i, kind in enumerate(hw.kinds):
        vk = at_witness[:, i].copy()
        need = np.flatnonzero(sub & (vk < target) & np.isfinite(best[kind]))
        progress(f"{C.LABELS[kind]} alone at {len(need)} nodes")
        qk, valk = _solve(sim, hw, best_q[kind][need], centres[need], [kind], target, steps)
        vk[need] = np.maximum(vk[need], valk)
        wk = np.full((grid.voxels, 6), np.nan)
        wk[have] = witness[have]
        wk[need[np.isfinite(valk)]] = qk[np.isfinite(valk)]
        vk, wk, again = _from_nearest(sim, hw, grid, vk, wk, within & sub, centres, [kind],
                                      target, steps)
        vk, _, restarted[kind], raised[kind] = _from_higher_neighbours(
            sim, hw, grid, vk, wk, within & sub, centres, [kind], target, steps)
        mu[kind] = vk
        solved[kind] = int(len(need) + again)
    # Fill: a node inside W left without a witness is outside; beyond W it takes its nearest
    # witness's value, so that W's own sub-voxel mesh cuts a level that reaches it.
    out, grids = {}, {}
    for g, v in mu.items():
        gg = grid if g == ALL else node_grid(grid, 2)
        keep = np.ones(grid.voxels, bool) if g == ALL else sub
        v, inside_g = v[keep].reshape(gg.shape), within[keep].reshape(gg.shape)
        known = np.isfinite(v)
        grids[g] = gg
        if not known.any():
            out[g] = np.full(gg.shape, NO_WITNESS)
            continue
        near = ndimage.distance_transform_edt(~known, return_distances=False,
                                              return_indices=True)
        out[g] = np.where(known, v, np.where(inside_g, NO_WITNESS, v[tuple(near)]))
    stats = {"node_spacing_m": h, "nodes": grid.voxels, "seed_samples": samples,
             "seeds_assembled": assembled, "seeds_clearing_every_constraint": len(feasible),
             "target_margin_m": target, "nodes_solved": solved,
             "nodes_restarted": restarted, "nodes_raised_by_restart": raised,
             "nodes_inside_without_witness": int((within & ~np.isfinite(mu[ALL])).sum())}
    return MarginField(grid, out, grids, witness.reshape(grid.shape + (6,)), feasible, stats)


def _from_higher_neighbours(sim, hw, grid, v, witness, among, centres, kinds, target, steps):
    """Nodes of ``among`` outside the level (v < 0, or no witness) next to a node inside it,
    solved again from the witnesses of their RESTARTS highest neighbours, in rounds (see
    RESTARTS); each keeps the best of its values (every one is a lower bound on mu).
    Returns (v, witness, nodes restarted (once a round), nodes raised)."""
    v, witness = v.copy(), witness.copy()
    fresh = v >= 0
    restarts = raised = 0
    for _ in range(RESTART_ROUNDS):
        near = ndimage.binary_dilation(fresh.reshape(grid.shape)).ravel()
        nodes = np.flatnonzero(among & near & ~(v >= 0))
        have = np.isfinite(witness[:, 0])
        nodes, start = lowest_neighbours(np.where(have, -v, np.inf), grid.shape, nodes,
                                         RESTARTS)
        if not len(nodes):
            break
        q, value = _solve(sim, hw, witness[start], centres[nodes], kinds, target, steps)
        restarts += len(np.unique(nodes))
        # The best of each node's restarts, where above its own (the first of a tie).
        first = least_per_node(nodes, -value)
        keep = first[value[first] > v[nodes[first]]]
        v[nodes[keep]], witness[nodes[keep]] = value[keep], q[keep]
        raised += len(keep)
        fresh = np.zeros(grid.voxels, dtype=bool)
        fresh[nodes[keep][value[keep] >= 0]] = True
        if not fresh.any():
            break
    return v, witness, restarts, raised


def _from_nearest(sim, hw, grid, v, witness, among, centres, kinds, target, steps):
    """Nodes of ``among`` (inside W) without a witness solved again from their nearest
    witness; (v, witness, count)."""
    have = np.isfinite(witness[:, 0])
    if not have.any():
        return v, witness, 0
    nearest = ndimage.distance_transform_edt(~have.reshape(grid.shape), return_distances=False,
                                             return_indices=True)
    nearest = np.ravel_multi_index(tuple(nearest), grid.shape).ravel()
    again = np.flatnonzero(among & ~have)
    if not len(again):
        return v, witness, 0
    q, value = _solve(sim, hw, witness[nearest[again]], centres[again], kinds, target, steps)
    ok = np.isfinite(value)
    v = v.copy()
    v[again[ok]] = np.maximum(v[again[ok]], value[ok])
    witness = witness.copy()
    witness[again[ok]] = q[ok]
    return v, witness, int(len(again))


# -- solids ---------------------------------------------------------------------------------


@dataclass
class ConstrainedSolid:
    """One group's solid: mesh (None if empty), volume, whether W's boundary cuts it, and
    per face of the mesh whether it lies on W's boundary (else on the constraint's level)."""

    group: str
    mesh: trimesh.Trimesh | None
    volume: Volume
    cut_by_workspace: bool
    on_workspace: np.ndarray | None


def _intersect_tracked(a: trimesh.Trimesh, mb, what: str
                       ) -> tuple[trimesh.Trimesh | None, np.ndarray | None]:
    """a n b by manifold3d, and per output face whether it came from b (mb: b as a
    manifold3d solid marked as an original, built once for every level it cuts)."""
    from wscli.analysis.symmetry import checked, manifold

    ma = manifold(a.vertices, a.faces, what).as_original()
    inter = checked(ma ^ mb, f"{what}: intersection", may_be_empty=True)
    if inter.is_empty():
        return None, None
    mesh = inter.to_mesh()
    faces = np.asarray(mesh.tri_verts)
    ids, runs = np.asarray(mesh.run_original_id), np.asarray(mesh.run_index) // 3
    from_b = np.zeros(len(faces), dtype=bool)
    for k, oid in enumerate(ids):
        from_b[runs[k]:runs[k + 1]] = oid == mb.original_id()
    return trimesh.Trimesh(np.asarray(mesh.vert_properties)[:, :3], faces,
                           process=False), from_b


def solids(field: MarginField, workspace: trimesh.Trimesh, workspace_volume: Volume
           ) -> dict[str, ConstrainedSolid]:
    """Every group's solid, W n {mu >= 0}, with its volume and error."""
    from wscli.analysis.symmetry import EXACT_TOLERANCE_M, solid_of

    # Not simplified: where W bounds the solid, the solid's mesh has W's faces.
    solid = solid_of(workspace, "reachable workspace", EXACT_TOLERANCE_M).as_original()
    out = {}
    for g, mu in field.mu.items():
        what = "constrained workspace" if g == ALL else f"workspace with {C.LABELS[g]} alone"
        levels, first = [], None
        for k in (1, 2, 4):
            f = np.clip(-mu[::k, ::k, ::k], -1.0, 1.0).astype(np.float32)
            if not (f < 0).any():
                levels.append(0.0)
                if k == 1:
                    first = (None, None, False)
                continue
            try:
                raw = from_field(f, node_grid(field.grids[g], k), what)
            except MeshError:
                levels.append(0.0)
                continue
            mesh, on_ws = _intersect_tracked(raw, solid, what)
            levels.append(0.0 if mesh is None else float(mesh.volume))
            if k == 1:
                cut = mesh is not None and float(raw.volume) > levels[0] * (1 + 1e-6)
                first = (mesh, on_ws, cut)
        mesh, on_ws, cut = first if first is not None else (None, None, False)
        vol = surface.volume(levels, field.grids[g].h, NOTE, (1.0, 1.0, 1.0))
        if cut and workspace_volume.value_m3 > 0:
            share = min(1.0, vol.value_m3 / workspace_volume.value_m3)
            vol = Volume(vol.value_m3, vol.error_m3 + share * workspace_volume.error_m3,
                         vol.voxel_m, vol.sequence_m3, vol.density, vol.observed_ratio,
                         vol.method)
        out[g] = ConstrainedSolid(g, mesh, vol, cut, on_ws)
    return out


def interpolate(field: MarginField, group: str, points: np.ndarray) -> np.ndarray:
    """mu of ``group`` at points (N, 3), trilinear between the nodes."""
    g = field.grids[group]
    idx = (np.asarray(points, float) - g.centres(np.zeros((1, 3), int))[0]) / g.h
    return ndimage.map_coordinates(field.mu[group], idx.T, order=1, mode="nearest")


def binding(field: MarginField, solid: ConstrainedSolid, kinds: list[str]) -> dict:
    """Share of the constrained workspace's boundary area per binding constraint: faces on
    W's boundary are bound by the actuators ("actuator_limits", the box and the fold); the
    rest by the kind whose own mu is least at the face (N faces -> labels)."""
    mesh = solid.mesh
    if mesh is None:
        return {"shares": {}, "face_kind": np.zeros(0, dtype=np.int8)}
    area = mesh.area_faces
    label = np.full(len(area), -1, dtype=np.int8)  # -1: actuator limits
    level = ~solid.on_workspace
    if level.any() and kinds:
        centres = mesh.triangles_center[level]
        values = np.column_stack([interpolate(field, k, centres) for k in kinds])
        label[level] = np.array([C.KINDS.index(k) for k in kinds])[np.argmin(values, axis=1)]
    total = float(area.sum())
    shares = {"actuator_limits": float(area[label < 0].sum() / total)}
    for k in kinds:
        shares[k] = float(area[label == C.KINDS.index(k)].sum() / total)
    return {"shares": shares, "face_kind": label}


def interior_check(field: MarginField, solid: ConstrainedSolid) -> dict:
    """The random samples that clear every constraint against the solid: how many land more
    than a node spacing outside it (mu's nodes below zero all around them)."""
    pts = field.feasible
    g = field.grid
    inside = field.mu[ALL] >= 0
    slack = ndimage.binary_dilation(inside, np.ones((3, 3, 3), bool))
    outside = int((~g.contains(slack, pts)).sum()) if len(pts) else 0
    return {"samples": int(len(pts)), "outside_solid": outside,
            "slack_m": float(g.h)}
