"""Where the chair can go at limited orientations: the tilt-limited workspaces (o2 reachable
with tilt <= phi at any yaw), the constant-orientation workspaces and the dexterous ones
(every orientation with tilt <= phi and torsion |sigma| <= psi reachable), DESIGN.md s.7.

**Tilt-limited: a level set of the least tilt.** tau(x), the least tilt over the fibre of x
(every actuator set within the limits that puts o2 at x on the home branch,
:mod:`wscli.kinematics.fibre`), makes the tilt-limited workspace of every phi one level set,
W_phi = {x in W : tau(x) <= phi}, so the workspaces nest by construction. tau is found at
the nodes of a grid over the reachable workspace W: random actuator sets (random pairs of
outer and inner ones, their poses superposed) give each node's cell its sample of least tilt
(an upper bound on tau there, the brute-force estimate), and from it the fibre's least
squares find tau at the node itself; a node left above its neighbours is solved again from
their witnesses. Marching cubes of tau - phi on the nodes (linear along
each edge: tau is smooth where it is below the limits' reach) gives {tau <= phi} to a
fraction of a node spacing, and a manifold3d intersection with the reachable workspace's own
sub-voxel mesh cuts it where W ends first. The volume's error comes from the same
construction on every second and fourth node (the sequence of :func:`wscli.surface.volume`),
plus, where W's boundary bounds it, W's own error in proportion.

**Constant orientation and dexterous: a predicate solid.** At a fixed orientation the
workspace is where the home-branch inverse kinematics has a solution within the limits
(:func:`wscli.kinematics.ik.home_ik`); the dexterous workspace is where every orientation of a
set is reachable. :func:`predicate_solid` evaluates such a predicate at voxel centres, finds
the boundary between unlike neighbours by bisection, and builds the sub-voxel surface from
those boundary points (:func:`wscli.surface.reconstruct`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy import ndimage

from wscli import surface
from wscli.grid import Grid, Volume, fill
from wscli.kinematics import fibre, ik
from wscli.kinematics.simulator import Simulator
from wscli.mesh import MeshError, from_field
from wscli.sweep.marking import cell_least, mark_points, paired_least

#: Random actuator sets per batch of the forward seeds.
SEED_CHUNK = 500_000
#: Pairs per outer (and per inner) actuator set of the seeds' pools.
PAIRING = 4
#: Nodes whose seed tilt is above the largest phi by more than this keep the seed's value
#: (an upper bound on tau, far above every level asked for) [rad].
CEILING_MARGIN = np.deg2rad(8.0)

TILT_NOTE = (
    "The volume is that of {tau <= phi} (marching cubes of tau - phi on the grid nodes, "
    "tau the least tilt at each node, found by least squares over the node's fibre) "
    "intersected with the reachable workspace's sub-voxel mesh (manifold3d). Its error is "
    "measured on the same construction from every second and every fourth node (the "
    "self-similar sequence of the dense volume), plus, where the reachable workspace's "
    "boundary bounds it, that workspace's error in proportion to the volumes.")


@dataclass
class TiltField:
    """The least tilt tau [rad] at the nodes of ``grid`` (its voxel centres).

    tau : (nx, ny, nz); at nodes without a witness pi/2 within the workspace (outside every
    level), the nearest witness's beyond it; found : where the
    fibre's least squares converged; seed : the least sampled tilt of each node's cell (inf
    where no sample fell); q : (nx, ny, nz, 6) the witness actuators of each found node
    (NaN elsewhere); stats : counts for the report."""

    grid: Grid
    tau: np.ndarray
    found: np.ndarray
    seed: np.ndarray
    q: np.ndarray
    stats: dict


def _cell_bests(sim: Simulator, grid: Grid, samples: int, seed: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """Per cell of ``grid``: the least tilt of the random actuator sets whose o2 falls in it
    (inf where none) and that set (flat arrays over the cells).

    Each set is a random pair of an outer and an inner one, drawn from pools of assembled
    sets :data:`PAIRING` times smaller than the batch, and its pose their superposition
    (Eq. 4a, 5b): the mechanisms' FK is the cost, a superposition a small part of it. Each
    mechanism assembles or not by its own actuators alone, so the pairs are uniform over the
    assembled part of the box, as sets drawn whole and kept where they assemble would be."""
    m = sim.machine
    h = sim.home.R[0][2]  # tilt: arccos of (R R_home^T)[2, 2] = R[2] . h
    best = np.full(grid.voxels, np.inf)
    best_pair = np.full((grid.voxels, 2), np.nan)  # rows of the pools below, as floats
    rng = np.random.default_rng(seed)
    thetas, rs = [], []
    pooled = 0
    for start in range(0, samples, SEED_CHUNK):
        n = min(SEED_CHUNK, samples - start)
        k = max(n // PAIRING, 1)
        thetas.append(rng.uniform(m.lower[:3], m.upper[:3], (k, 3)))
        rs.append(rng.uniform(m.lower[3:], m.upper[3:], (k, 3)))
        outer = sim.outer_fk(thetas[-1], bulk=True)
        inner = sim.on_platform(sim.inner_fk(rs[-1], bulk=True), bulk=True)
        a, b = np.flatnonzero(outer.assembled), np.flatnonzero(inner.assembled)
        if len(a) and len(b):
            i, j = a[rng.integers(len(a), size=n)], b[rng.integers(len(b), size=n)]
            paired_least(outer.o, outer.R, inner.o, inner.R @ h, i, j, grid, pooled, best,
                         best_pair)
        pooled += k
    best_q = np.full((grid.voxels, 6), np.nan)
    won = np.flatnonzero(np.isfinite(best))
    i, j = best_pair[won].astype(np.int64).T
    best_q[won] = np.hstack([np.concatenate(thetas)[i], np.concatenate(rs)[j]])
    return best, best_q


def _paired_least(o, R, p, z, i, j, grid: Grid, pooled: int, best, best_pair) -> None:
    """NumPy reference of :func:`wscli.sweep.marking.paired_least`."""
    # np.take, not fancy indexing: 3 to 5 times faster on rows of a few numbers.
    R1 = np.take(R, i, axis=0)
    o2 = np.take(o, i, axis=0) + np.einsum("nij,nj->ni", R1, np.take(p, j, axis=0))
    c = np.einsum("nk,nk->n", R1[:, 2, :], np.take(z, j, axis=0))
    idx = grid.index(o2)
    inside = np.flatnonzero(np.all((idx >= 0) & (idx < np.array(grid.shape)), axis=1))
    flat = np.ravel_multi_index(tuple(np.take(idx, inside, axis=0).T), grid.shape)
    pair = np.column_stack([i[inside], j[inside]]).astype(float) + pooled
    cell_least(flat, np.arccos(np.clip(c[inside], -1.0, 1.0)), pair, best, best_pair)


#: A solved node whose tau exceeds the mean of its two neighbours along some axis by more
#: than this is solved again from its lowest neighbours' witnesses [rad]. Measured on the
#: sweeps' tilt fields (4 cm nodes) against a restart of every node from all six neighbours:
#: long-links had 194 of 17,444 nodes that a restart lowered by more than 0.1 deg (up to
#: 1.4 deg: a notch in the 20 deg contour), paper 27 of 10,049 (up to 0.58 deg). This flags
#: 463 and 30 nodes, lowers every one, and leaves 9 and 4 (up to 1.2 and 0.16 deg); 0.01
#: deg would flag more and leave as many above 0.1 deg.
RESTART_EXCESS = np.deg2rad(0.03)
#: From this many of its lowest neighbours' witnesses (from the lowest alone, a restart
#: that fails to reach the fibre gains nothing where the second would).
RESTARTS = 2


def _above_neighbours(tau: np.ndarray, found: np.ndarray, shape: tuple, below: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(nodes, neighbours): the found nodes with tau < ``below`` that stand above the mean
    of their two neighbours along an axis by RESTART_EXCESS, each once per one of its
    RESTARTS lowest found face neighbours (flat indices). A smooth tau has no such excess at
    the node spacing; a node left in a higher basin than its neighbours', or short of its
    least tilt, has; so has a ridge where two basins meet (there a restart gains nothing and
    the node keeps its value)."""
    t = np.where(found, tau, np.inf).reshape(shape)
    pad = np.pad(t, 1, constant_values=np.inf)
    inner = tuple(slice(1, -1) for _ in range(3))
    excess = np.full(shape, -np.inf)
    for axis in range(3):
        lo, hi = list(inner), list(inner)
        lo[axis], hi[axis] = slice(0, -2), slice(2, None)
        a, b = pad[tuple(lo)], pad[tuple(hi)]
        with np.errstate(invalid="ignore"):
            both = np.isfinite(a) & np.isfinite(b)
            excess = np.maximum(excess, np.where(both, t - 0.5 * (a + b), -np.inf))
    nodes = np.flatnonzero((excess > RESTART_EXCESS).ravel() & (t.ravel() < below))
    return lowest_neighbours(t, shape, nodes, RESTARTS)


#: The six face neighbours of a node, in the order -x, +x, -y, +y, -z, +z.
_FACES = np.array([[-1, 0, 0], [1, 0, 0], [0, -1, 0], [0, 1, 0], [0, 0, -1], [0, 0, 1]])


def lowest_neighbours(values: np.ndarray, shape: tuple, nodes: np.ndarray, count: int
                      ) -> tuple[np.ndarray, np.ndarray]:
    """(nodes, neighbours): each of ``nodes`` (flat indices into ``shape``) once per one of
    its ``count`` lowest face neighbours by ``values`` (N,), of those with a finite value (a
    tie to the first in :data:`_FACES`'s order); flat indices."""
    pad = np.pad(np.asarray(values, float).reshape(shape), 1, constant_values=np.inf)
    at = np.column_stack(np.unravel_index(nodes, shape))  # (k, 3)
    near = at[None, :, :] + _FACES[:, None, :]  # (6, k, 3)
    stack = pad[tuple(np.moveaxis(near + 1, -1, 0))]  # (6, k)
    order = np.argsort(stack, axis=0, kind="stable")[:count]  # (count, k)
    usable = np.isfinite(np.take_along_axis(stack, order, axis=0)).ravel()
    chosen = np.take_along_axis(near, order[..., None], axis=0).reshape(-1, 3)[usable]
    return np.tile(nodes, len(order))[usable], np.ravel_multi_index(tuple(chosen.T), shape)


def least_per_node(nodes: np.ndarray, score: np.ndarray) -> np.ndarray:
    """Indices into ``nodes`` (k,) of each node's least ``score`` (k,), once per node (the
    first of a tie), in the order of the nodes."""
    order = np.lexsort((score, nodes))
    return order[np.r_[True, nodes[order][1:] != nodes[order][:-1]]]


def tilt_field(sim: Simulator, lo: np.ndarray, hi: np.ndarray, h: float, ceiling: float,
               samples: int, seed: int = 0, steps: int = 30,
               inside: Callable[[np.ndarray], np.ndarray] | None = None,
               progress: Callable[[str], None] = lambda _: None) -> TiltField:
    """tau on a grid of node spacing h over [lo, hi] (the reachable workspace's bounds),
    solved where the seed tilt is below ``ceiling`` + :data:`CEILING_MARGIN` [rad];
    ``inside`` (N, 3) -> (N,) tells the points surely inside the workspace (its voxel solid
    less the boundary layer: a node in a boundary voxel may lie just outside)."""
    grid = Grid.around(lo, hi, h, 2.0 * h, multiple=4)
    progress("forward seeds")
    best, best_q = _cell_bests(sim, grid, samples, seed)
    todo = np.flatnonzero(best < ceiling + CEILING_MARGIN)
    progress(f"least tilt at {len(todo)} nodes")
    R_home = sim.home.R[0]
    x = grid.centres(np.column_stack(np.unravel_index(todo, grid.shape)))
    q, value, on = fibre.least_squares(sim, best_q[todo], x, fibre.tilt_residual(R_home), steps)
    # The seed is a sample elsewhere in the node's cell: its tilt bounds nothing at the node.
    # A node that did not reach its fibre has no value yet; nor has a node inside the
    # workspace whose cell no sample reached (the workspace thins to its boundary, where few
    # random samples land).
    tau = np.where(np.isfinite(best), np.maximum(best, ceiling + CEILING_MARGIN), np.inf)
    tau[todo] = np.inf
    tau[todo[on]] = np.arcsin(np.clip(value[on], 0.0, 1.0))
    witness = np.full((grid.voxels, 6), np.nan)
    witness[todo[on]] = q[on]
    centres = grid.centres(np.argwhere(np.ones(grid.shape, dtype=bool)))
    within = np.ones(grid.voxels, dtype=bool) if inside is None else inside(centres)
    found = np.isfinite(witness[:, 0])
    if not found.any():
        raise MeshError("tilt-limited workspaces: no node reached its fibre")
    # Those are solved again from the nearest witness (its actuators are on a neighbouring
    # fibre), where that witness is below the ceiling.
    nearest = ndimage.distance_transform_edt(~found.reshape(grid.shape), return_distances=False,
                                             return_indices=True)
    nearest = np.ravel_multi_index(tuple(nearest), grid.shape).ravel()
    again = np.flatnonzero(within & ~np.isfinite(tau) | within & ~np.isfinite(best))
    again = again[~found[again] & (tau[nearest[again]] < ceiling + CEILING_MARGIN)]
    # And the solved nodes that stand above their neighbours (the least squares stop at the
    # least tilt of the basin they start in, or short of it), from the witnesses of their
    # RESTARTS lowest neighbours, in the same call.
    higher, lower = _above_neighbours(tau, found, grid.shape, ceiling + CEILING_MARGIN)
    lowered = 0
    if len(again) or len(higher):
        progress(f"least tilt at {len(again) + len(higher)} more nodes")
        start = np.concatenate([witness[nearest[again]], witness[lower]])
        q2, value2, on2 = fibre.least_squares(sim, start, centres[np.concatenate([again,
                                                                                  higher])],
                                              fibre.tilt_residual(R_home), steps)
        tau2 = np.where(on2, np.arcsin(np.clip(value2, 0.0, 1.0)), np.inf)
        nodes = np.concatenate([again, higher])
        # The least of each node's restarts, where below its own (the first of a tie).
        first = least_per_node(nodes, tau2)
        keep = first[np.isfinite(tau2[first]) & (tau2[first] < np.where(
            found[nodes[first]], tau[nodes[first]], np.inf))]
        tau[nodes[keep]], witness[nodes[keep]], found[nodes[keep]] = tau2[keep], q2[keep], True
        lowered = len(np.intersect1d(higher, nodes[keep]))
    # A node left without a witness inside the workspace is outside every level: no sample
    # says otherwise. Outside the workspace it takes its nearest witness's tau, so that the
    # workspace's own sub-voxel mesh, not the last node, cuts a level that reaches it.
    known = np.isfinite(tau)
    unwitnessed = int((within & ~known).sum())
    near = ndimage.distance_transform_edt(~known.reshape(grid.shape), return_distances=False,
                                          return_indices=True)
    filled = tau.reshape(grid.shape)[tuple(near)].ravel()
    tau = np.where(known, tau, np.where(within, np.pi / 2, filled)).reshape(grid.shape)
    stats = {"node_spacing_m": h, "nodes": grid.voxels, "seed_samples": samples,
             "nodes_with_seed": int(np.isfinite(best).sum()),
             "nodes_solved": int(len(todo) + len(again)),
             # Solved again from their lowest neighbours' witnesses, and lowered so.
             "nodes_restarted": int(len(np.unique(higher))),
             "nodes_lowered_by_restart": lowered,
             "nodes_with_witness": int(found.sum()),
             "nodes_inside_without_witness": unwitnessed}
    return TiltField(grid, tau, found.reshape(grid.shape), best.reshape(grid.shape),
                     witness.reshape(grid.shape + (6,)), stats)


def node_grid(grid: Grid, k: int) -> Grid:
    """The grid whose centres are every k-th centre of ``grid`` (marching cubes on them)."""
    return Grid(grid.origin - 0.5 * (k - 1) * grid.h, grid.h * k,
                tuple(int(np.ceil(s / k)) for s in grid.shape))


def level_mesh(field: TiltField, phi: float, k: int = 1) -> trimesh.Trimesh | None:
    """{tau <= phi} on every k-th node, a closed mesh (None if no node is below phi)."""
    f = (field.tau[::k, ::k, ::k] - phi).astype(np.float32)
    if not (f < 0).any():
        return None
    return from_field(f, node_grid(field.grid, k), f"tilt <= {np.rad2deg(phi):g} deg")


@dataclass
class TiltSolid:
    """One tilt-limited workspace: mesh (None if empty), volume, and what bounds it."""

    tilt: float
    mesh: trimesh.Trimesh | None
    volume: Volume
    cut_by_workspace: bool


def intersect(a: trimesh.Trimesh, b, what: str) -> trimesh.Trimesh | None:
    """a n b by manifold3d (None when empty); b a mesh, or a manifold3d solid already built
    (the workspace that every level is cut by)."""
    from wscli.analysis.symmetry import checked, manifold

    if isinstance(b, trimesh.Trimesh):
        b = manifold(b.vertices, b.faces, what)
    inter = checked(manifold(a.vertices, a.faces, what) ^ b, f"{what}: intersection",
                    may_be_empty=True)
    if inter.is_empty():
        return None
    mesh = inter.to_mesh()
    return trimesh.Trimesh(np.asarray(mesh.vert_properties)[:, :3],
                           np.asarray(mesh.tri_verts), process=False)


def tilt_limited(field: TiltField, workspace: trimesh.Trimesh, workspace_volume: Volume,
                 tilts: list[float]) -> list[TiltSolid]:
    """The tilt-limited workspace of every phi in ``tilts`` [rad]."""
    from wscli.analysis.symmetry import EXACT_TOLERANCE_M, solid_of

    # Not simplified: where the workspace bounds a level, the level's mesh has its faces.
    solid = solid_of(workspace, "reachable workspace", EXACT_TOLERANCE_M)
    out = []
    for phi in tilts:
        levels, meshes, cut = [], [], False
        for k in (1, 2, 4):
            raw = level_mesh(field, phi, k)
            mesh = None if raw is None else intersect(raw, solid,
                                                      f"tilt <= {np.rad2deg(phi):g} deg")
            levels.append(0.0 if mesh is None else float(mesh.volume))
            meshes.append(mesh)
            if k == 1 and raw is not None:
                cut = float(raw.volume) > levels[0] * (1 + 1e-6)
        vol = surface.volume(levels, field.grid.h, TILT_NOTE, (1.0, 1.0, 1.0))
        if cut and workspace_volume.value_m3 > 0:
            share = min(1.0, vol.value_m3 / workspace_volume.value_m3)
            vol = Volume(vol.value_m3, vol.error_m3 + share * workspace_volume.error_m3,
                         vol.voxel_m, vol.sequence_m3, vol.density, vol.observed_ratio,
                         vol.method)
        out.append(TiltSolid(phi, meshes[0], vol, cut))
    return out


# -- predicate solids: constant-orientation and dexterous workspaces -------------------------

#: Bisections of an edge between unlike voxel centres: the boundary to h / 2^6.
BISECTIONS = 6


@dataclass
class PredicateSolid:
    """A solid known by a predicate: grid, solid (voxels holding an inside point), surface
    (None if empty), volume, stats."""

    grid: Grid
    solid: np.ndarray
    surface: surface.Surface | None
    volume: Volume
    stats: dict


def _boundary_points(grid: Grid, inside: np.ndarray, predicate: Callable) -> np.ndarray:
    """Points on the boundary between face-neighbour centres of unlike predicate value, by
    bisection (the inside end of each final bracket)."""
    pts = []
    for axis in range(3):
        a = [slice(None)] * 3
        b = [slice(None)] * 3
        a[axis], b[axis] = slice(0, -1), slice(1, None)
        differ = inside[tuple(a)] != inside[tuple(b)]
        idx = np.argwhere(differ)
        if not len(idx):
            continue
        step = np.zeros(3, dtype=int)
        step[axis] = 1
        p, q = grid.centres(idx), grid.centres(idx + step)
        in_p = inside[tuple(idx.T)]
        lo = np.where(in_p[:, None], p, q)  # inside end
        hi = np.where(in_p[:, None], q, p)
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            ok = predicate(mid)
            lo = np.where(ok[:, None], mid, lo)
            hi = np.where(ok[:, None], hi, mid)
        pts.append(lo)
    return np.concatenate(pts) if pts else np.empty((0, 3))


def _one_level(grid: Grid, predicate: Callable, known: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray, int]:
    """(inside at the centres, boundary points, predicate calls) on one grid; ``known`` (the
    coarser level's verdict carried down, NaN where to evaluate) saves the deep inside and
    far outside."""
    centres = grid.centres(np.argwhere(np.ones(grid.shape, dtype=bool)))
    inside = np.zeros(grid.voxels, dtype=bool)
    todo = np.ones(grid.voxels, dtype=bool) if known is None else np.isnan(known.ravel())
    if known is not None:
        inside[~todo] = known.ravel()[~todo] > 0.5
    inside[todo] = predicate(centres[todo])
    inside = inside.reshape(grid.shape)
    pts = _boundary_points(grid, inside, predicate)
    return inside, pts, int(todo.sum() + BISECTIONS * len(pts))


def _carried(coarse_inside: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """The coarse verdict on the nested finer grid (2x), NaN within one coarse voxel of its
    boundary (to be evaluated there)."""
    fine = np.repeat(np.repeat(np.repeat(coarse_inside, 2, 0), 2, 1), 2, 2).astype(float)
    edge = ndimage.binary_dilation(coarse_inside, np.ones((3, 3, 3), bool)) & \
        ~ndimage.binary_erosion(coarse_inside, np.ones((3, 3, 3), bool), border_value=0)
    edge = np.repeat(np.repeat(np.repeat(edge, 2, 0), 2, 1), 2, 2)
    fine[edge] = np.nan
    out = np.full(shape, np.nan)
    s = tuple(min(a, b) for a, b in zip(shape, fine.shape, strict=True))
    out[: s[0], : s[1], : s[2]] = fine[: s[0], : s[1], : s[2]]
    return out


def _surface_of(grid: Grid, inside: np.ndarray, pts: np.ndarray, what: str):
    hit = inside.copy()
    mark_points(grid, hit, pts)
    solid = fill(hit)
    if not solid.any():
        return solid, None
    b = surface.band(solid)
    everything = np.concatenate([grid.centres(np.argwhere(inside)), pts])
    record = surface.outermost(grid, b, everything)
    try:
        return solid, surface.reconstruct(grid, solid, record, b, what, b)
    except MeshError:
        return solid, None


def predicate_solid(grid: Grid, predicate: Callable[[np.ndarray], np.ndarray], what: str,
                    note: str) -> PredicateSolid:
    """The solid where ``predicate`` (N, 3) -> (N,) bool holds, on ``grid`` (shape a multiple
    of 4), with its sub-voxel surface and the volume's error from the grids 2h and 4h."""
    levels, calls = [], 0
    known = None
    results = {}
    for k in (4, 2, 1):
        g = grid.coarser(k)
        inside, pts, n = _one_level(g, predicate, known)
        calls += n
        solid, surf = _surface_of(g, inside, pts, f"{what} (voxel {g.h:g} m)")
        results[k] = (inside, solid, surf, pts)
        levels.append(0.0 if surf is None else surf.volume_m3)
        # 4h and 2h are evaluated everywhere (a part thinner than 4h would vanish from the
        # coarsest level); h only within a 2h voxel of the 2h level's boundary.
        if k == 2:
            known = _carried(inside, grid.shape)
    inside, solid, surf, pts = results[1]
    vol = surface.volume(levels[::-1], grid.h, note, (1.0, 1.0, 1.0))
    return PredicateSolid(grid, solid, surf, vol, {
        "voxel_m": grid.h, "voxels": grid.voxels, "inside_centres": int(inside.sum()),
        "boundary_points": int(len(pts)), "predicate_calls": calls})


PREDICATE_NOTE = (
    "The volume is that of the sub-voxel surface through boundary points found by bisection "
    "between unlike neighbouring voxel centres (to 1/64 of a voxel). Its error is measured "
    "on the same construction at voxel 2h and 4h (the self-similar sequence of the dense "
    "volume).")


def reachable_at(sim: Simulator, R: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """The predicate of the constant-orientation workspace at R: a home-branch IK solution
    within the limits (:func:`wscli.kinematics.ik.home_ik`)."""

    def predicate(points: np.ndarray) -> np.ndarray:
        if not len(points):
            return np.zeros(0, dtype=bool)
        sol = ik.home_ik(sim, points, np.broadcast_to(R, (len(points), 3, 3)).copy())
        return sol.status == ik.REACHABLE

    return predicate


def reachable_at_all(sim: Simulator, rotations: np.ndarray
                     ) -> Callable[[np.ndarray], np.ndarray]:
    """The predicate of the dexterous workspace: every orientation of ``rotations`` (K, 3, 3)
    reachable (each tried only where all before it were)."""
    singles = [reachable_at(sim, R) for R in rotations]

    def predicate(points: np.ndarray) -> np.ndarray:
        ok = np.ones(len(points), dtype=bool)
        for one in singles:
            live = np.flatnonzero(ok)
            if not len(live):
                break
            ok[live] = one(points[live])
        return ok

    return predicate


def tilt_torsion(azimuth: np.ndarray, tilt: np.ndarray, torsion: np.ndarray) -> np.ndarray:
    """(N, 3, 3) R_rel = Rz(phi) Ry(tilt) Rz(-phi) Rz(sigma) (Bonev; DESIGN.md s.7)."""
    def rz(a):
        c, s = np.cos(a), np.sin(a)
        z, o = np.zeros_like(a), np.ones_like(a)
        return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1),
                         np.stack([z, z, o], -1)], -2)

    def ry(a):
        c, s = np.cos(a), np.sin(a)
        z, o = np.zeros_like(a), np.ones_like(a)
        return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1),
                         np.stack([-s, z, c], -1)], -2)

    a, t, s = (np.asarray(v, float) for v in (azimuth, tilt, torsion))
    return rz(a) @ ry(t) @ rz(-a) @ rz(s)


def dexterous_set(phi: float, psi: float, azimuths: int = 8) -> np.ndarray:
    """(K, 3, 3) relative orientations that stand for {tilt <= phi, |sigma| <= psi}: its
    boundary (tilt phi at ``azimuths`` azimuths and tilt 0, torsion -psi, 0, psi) and the
    half-tilt ring. The set is checked at these; the workspace is where all are reachable."""
    az = np.arange(azimuths) * 2 * np.pi / azimuths
    rows = [(0.0, 0.0, s) for s in (-psi, 0.0, psi)]
    for t in (0.5 * phi, phi):
        rows += [(a, t, s) for a in az for s in (-psi, 0.0, psi)]
    a, t, s = np.array(rows).T
    return tilt_torsion(a, t, s)
