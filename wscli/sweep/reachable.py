"""The true reachable workspace of o2: the image of every actuator set within limits that
assembles on the home branch, by forward kinematics by superposition (Eq. 4a, 5b).

Structure used (DESIGN.md s.6): o2 = o1(theta) + R1(theta) p(r), with p the inner platform
centre in {n20}. Where the inner map r -> p is regular, a point with r inside the r box is
inside the workspace, so the boundary comes from r on the faces of the r box; likewise it
comes from theta on the boundary of the feasible theta set (box faces and the fold), except
at interior critical points, which a sparse random sample of the whole 6-D box checks. So the
samples are pairs (a boundary outer pose, a boundary inner point), their images mark voxels,
and the solid is the filled shell (:mod:`wscli.sweep.marking`, :mod:`wscli.grid`).

The pairs are marked in three nested passes (a quarter, half, then all of the samples along
every lattice direction). The later passes skip group pairs that are provably interior: a
feasible outer motion pushes every image outward (body twists against the outward normal
lines of the inner surface), or every image falls inside the solid the previous pass already
filled. The later passes also keep each band voxel's outermost image, from which
:mod:`wscli.surface` builds the sub-voxel boundary surface; the three densities give its
error (:func:`wscli.surface.volume`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wscli import surface
from wscli.errors import WscliError
from wscli.geometry import box_of, turned_rows
from wscli.grid import Grid, Volume, depth, fill
from wscli.kinematics.simulator import Simulator
from wscli.memory import budget
from wscli.rotations import vee
from wscli.sweep.marking import (
    PointSet,
    PoseSet,
    mark_pairs,
    mark_points,
    mark_points_outermost,
    pair_bounds,
)
from wscli.sweep.samples import (
    boundary,
    box_surface,
    lattice,
    lattice_indices,
    lattice_size,
    levels,
)

#: Finite-difference step for the pilot Lipschitz estimates, as a share of the actuator span.
_PILOT_STEP = 1e-4
#: The pilot rate is this percentile of the sampled rates: near a fold the rate has no bound
#: (the pose has no derivative there) and the fold is sampled by bisection instead.
_PILOT_PERCENTILE = 95.0
#: Safety factor on the pilot Lipschitz estimates.
_PILOT_SAFETY = 1.25
#: Edge of a fine sample group, in lattice steps; coarse groups are 3 times larger
#: (:func:`wscli.sweep.marking.nest`).
_GROUP_STEPS = 3


@dataclass(frozen=True)
class Density:
    """How densely the boundary is sampled for voxel size h (all spacings in voxels, as
    estimated by :func:`pilot_lipschitz`).

    point_spacing : image distance between lattice neighbours on the faces of the r box
    pose_spacing : displacement of a terminal point between neighbouring outer poses (the union
    of discrete copies scallops between them)
    edge_factor, pose_edge_factor : how many times denser the edges of the r box and of the
    theta box are sampled: the inner workspace has creases there, and a crease sweeps the
    boundary point by point, so it needs more points than a smooth face
    """

    point_spacing: float = 1.5
    pose_spacing: float = 3.0
    edge_factor: int = 8
    pose_edge_factor: int = 4


@dataclass
class Mapping:
    """Boundary samples of one mechanism and their images.

    q : (N, 3) actuators; level : (N,); on_fold : (N,); o : (N, 3); R : (N, 3, 3) or None
    n : lattice points per axis; lost : surface lattice points that did not assemble
    lipschitz : image distance per unit actuator change along a lattice direction (estimate)
    """

    q: np.ndarray
    level: np.ndarray
    on_fold: np.ndarray
    o: np.ndarray
    R: np.ndarray | None
    n: int
    lost: int
    lipschitz: float


def _assembles(fk: Callable) -> Callable[[np.ndarray], np.ndarray]:
    return lambda q: fk(q).assembled


def pilot_lipschitz(fk: Callable, lo: float, hi: float, lever: float, n: int = 9) -> float:
    """|d image / d q_k| over a lattice of the box and k = 1..3 (finite differences): its
    :data:`_PILOT_PERCENTILE` percentile, times a safety factor.

    The image of a pose is a point at distance up to ``lever`` from o: |do| + |dR| lever.
    """
    q = lattice(lo, hi, n)
    base = fk(q)
    ok = base.assembled
    eps = _steps(lo, hi)
    mid = np.broadcast_to(0.5 * (np.asarray(lo) + np.asarray(hi)), (3,))
    worst = 0.0
    for k in range(3):
        moved = q.copy()
        moved[:, k] -= eps[k] * np.sign(moved[:, k] - mid[k] + 1e-300)
        other = fk(moved)
        both = ok & other.assembled
        rate = np.linalg.norm(other.o[both] - base.o[both], axis=1)
        if lever:
            rate = rate + lever * np.linalg.norm(other.R[both] - base.R[both], axis=(1, 2))
        if rate.size:
            worst = max(worst, float(np.percentile(rate, _PILOT_PERCENTILE)) / eps[k])
    return _PILOT_SAFETY * worst


def sample_mechanism(fk: Callable, lo: float, hi: float, spacing: float, lever: float,
                     keep_rotation: bool, edge_factor: int = 1, memo=None) -> Mapping:
    """Boundary samples of a box whose images are at most ``spacing`` apart [m]; ``memo``
    (the simulator's, of which ``fk`` is a method) shares the fold search with other callers."""
    lip = pilot_lipschitz(fk, lo, hi, lever)
    n = lattice_size(float(np.max(np.asarray(hi) - np.asarray(lo))), spacing / max(lip, 1e-12))
    # The surface's forward kinematics tell which of its points assemble and are their
    # images: computed once (the fold's points, after them, are the only new ones).
    q, level = box_surface(lo, hi, n, edge_factor)
    surface = fk(q)
    on = surface.assembled
    # Keyed by the method's function, not the bound method: the memo is the simulator's
    # own, and a key holding the simulator would tie it to itself in a cycle.
    b = boundary(_assembles(fk), lo, hi, n, (q, level, on), memo, getattr(fk, "__func__", fk))
    o, R = surface.o, surface.R if keep_rotation else None
    if not on.all():  # as a rule all do: views then, not copies of millions of rows
        o, R = o[on], None if R is None else R[on]
    ok = np.ones(len(o), dtype=bool)
    if b.on_fold.any():
        fold = fk(b.q[b.on_fold])
        o = np.concatenate([o, fold.o])
        R = None if R is None else np.concatenate([R, fold.R])
        # Fold points assemble by construction; a few may not, re-checked here.
        ok = np.concatenate([ok, fold.assembled])
    keep = slice(None) if ok.all() else ok
    return Mapping(b.q[keep], b.level[keep], b.on_fold[keep], o[keep],
                   None if R is None else R[keep], n, b.lost, lip)


#: Interior lattice points per axis at most, where a map has interior critical points.
INTERIOR_LATTICE = 65


def with_interior(fk: Callable, mapped: Mapping, lo: float, hi: float) -> Mapping:
    """The samples plus the interior points of a lattice of the box (at most
    :data:`INTERIOR_LATTICE` per axis) that assemble."""
    n = min(mapped.n, INTERIOR_LATTICE)
    idx = lattice_indices(n, start=1)
    q = lo + (hi - lo) * idx / (n - 1)
    poses = fk(q)
    ok = poses.assembled
    level = levels(idx)
    R = None if mapped.R is None else np.concatenate([mapped.R, poses.R[ok]])
    return Mapping(np.concatenate([mapped.q, q[ok]]),
                   np.concatenate([mapped.level, level[ok]]),
                   np.concatenate([mapped.on_fold, np.zeros(int(ok.sum()), dtype=bool)]),
                   np.concatenate([mapped.o, poses.o[ok]]), R, mapped.n, mapped.lost,
                   mapped.lipschitz)


def regular(fk: Callable, lo: float, hi: float, n: int = 9) -> bool:
    """Whether the Jacobian determinant of q -> o keeps one sign over a lattice of the box."""
    q = lattice(lo, hi, n)
    eps = _steps(lo, hi)
    base = fk(q)
    cols = []
    ok = base.assembled
    for k in range(3):
        moved = q.copy()
        moved[:, k] += eps[k]
        out = fk(moved)
        ok = ok & out.assembled
        cols.append((out.o - base.o) / eps[k])
    det = np.linalg.det(np.stack(cols, axis=-1)[ok])
    return bool(np.all(det > 0) or np.all(det < 0))


def limit_status(q: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """(N, 3) int8: 0 where an actuator is strictly inside its range, 1 at lo, 2 at hi."""
    tol = 1e-12 * (hi - lo)
    return np.where(q <= lo + tol, 1, np.where(q >= hi - tol, 2, 0)).astype(np.int8)


def _steps(lo, hi) -> np.ndarray:
    """(3,) finite-difference step per actuator axis: a share of its span."""
    return np.broadcast_to(_PILOT_STEP * (np.asarray(hi) - np.asarray(lo)), (3,))


def _inward_step(status: np.ndarray, k: int, eps: np.ndarray) -> np.ndarray:
    """(N,) signed finite-difference step along axis k that stays inside the box."""
    return np.where(status[:, k] == 2, -eps[k], eps[k])


def body_twists(fk: Callable, mapped: Mapping, lo: float, hi: float
                ) -> tuple[np.ndarray, np.ndarray]:
    """Body twists (w, Omega) of the outer pose along +theta_k, by finite differences.

    returns (twist (N, 3, 6), status (N, 3) int8, -1 where a twist is not available: on the
    fold, where the pose has no derivative, or where the step leaves the home branch)
    """
    status = limit_status(mapped.q, lo, hi)
    status[mapped.on_fold] = -1
    twist = np.zeros((len(mapped.q), 3, 6))
    eps = _steps(lo, hi)
    Rt = np.swapaxes(mapped.R, 1, 2)
    for k in range(3):
        step = _inward_step(status, k, eps)
        moved = mapped.q.copy()
        moved[:, k] += step
        out = fk(moved)
        twist[:, k, :3] = np.einsum("nij,nj->ni", Rt, out.o - mapped.o) / step[:, None]
        twist[:, k, 3:] = vee(Rt @ out.R) / step[:, None]
        status[~out.assembled] = -1
    return np.nan_to_num(twist), status


def normal_lines(fk: Callable, mapped: Mapping, lo: float, hi: float) -> np.ndarray:
    """(N, 2, 6) outward normal lines (n, p x n) of the inner workspace's surface: on a face of
    the r box its normal twice, on an edge (a crease) the normals of its two faces; NaN at the
    corners and on the fold, where no such pair describes the surface."""
    status = limit_status(mapped.q, lo, hi)
    eps = _steps(lo, hi)
    J = np.empty((len(mapped.q), 3, 3))
    ok = ~mapped.on_fold
    for k in range(3):
        step = _inward_step(status, k, eps)
        moved = mapped.q.copy()
        moved[:, k] += step
        out = fk(moved)
        ok &= out.assembled
        J[:, :, k] = (out.o - mapped.o) / step[:, None]
    limited = status != 0
    count = limited.sum(axis=1)
    rows = np.arange(len(mapped.q))
    # The axes at a limit: the first and the last (the same one on a face).
    first = np.argmax(limited, axis=1)
    last = 2 - np.argmax(limited[:, ::-1], axis=1)
    lines = []
    for axis in (first, last):
        a, b = (axis + 1) % 3, (axis + 2) % 3
        n = np.cross(J[rows, :, a], J[rows, :, b])
        outward = np.where(status[rows, axis] == 2, 1.0, -1.0)
        n *= np.sign(np.einsum("ni,ni->n", n, J[rows, :, axis]) * outward)[:, None]
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        lines.append(np.concatenate([n, np.cross(mapped.o, n)], axis=1))
    line = np.stack(lines, axis=1)
    line[~(ok & (count >= 1) & (count <= 2))] = np.nan
    return line


class VoxelTooSmall(WscliError):
    """The voxel size would need more memory than the budget, or is too coarse to resolve
    the workspace."""

    exit_code = 2


#: Bytes per voxel of the dense grid at the peak of a sweep, measured: the peak resident
#: memory of the paper design's sweep grows by 119 B per voxel from a 2 cm to a 1 cm voxel
#: (1.8 to 9.7 million voxels; it includes the samples, which grow with the grid). Besides the
#: hit masks, fill labels and depth of the passes, the sub-voxel surface keeps per voxel its
#: signed distance and smoothed copy, band slots, implicit function and speck labels.
BYTES_PER_VOXEL = 120


def check_voxel_memory(sim: Simulator, h: float, available: int | None = None) -> dict:
    """Estimate the voxel grid's memory before allocating it; raise VoxelTooSmall if it would
    not fit, naming the estimate and the smallest voxel that fits."""
    qt, _ = box_surface(*sim.machine.theta_limits, 9)
    qr, _ = box_surface(*sim.machine.r_limits, 9)
    # NumPy FK and bounds (a few hundred samples): a refusal does not wait for the compiler.
    outer, inner = sim.outer_fk(qt), sim.on_platform(sim.inner_fk(qr))
    a, b = outer.assembled, inner.assembled
    x = outer.o[a][:, None, :] + turned_rows(outer.R[a], inner.o[b])
    lo, hi = x.reshape(-1, 3).min(axis=0), x.reshape(-1, 3).max(axis=0)
    extent = (hi - lo) * 1.1  # the coarse lattice under-reaches the true bounds a little
    if h > np.min(extent) / MIN_VOXELS_ACROSS:
        raise VoxelTooSmall(
            f"{h:g} m is too coarse: the workspace is about {np.min(extent):.2f} m across at "
            f"its thinnest and needs at least {MIN_VOXELS_ACROSS} voxels there; the largest "
            f"voxel is about {np.min(extent) / MIN_VOXELS_ACROSS:.3g} m")
    voxels = float(np.prod(np.ceil(extent / h) + 8))
    need = voxels * BYTES_PER_VOXEL
    have = budget(available)
    if need > have:
        smallest = float(np.cbrt(np.prod(extent) * BYTES_PER_VOXEL / have))
        raise VoxelTooSmall(
            f"{h:g} m needs about {need / 2**30:.1f} GiB for the voxel grid of a "
            f"{extent[0]:.2f} x {extent[1]:.2f} x {extent[2]:.2f} m workspace "
            f"(budget {have / 2**30:.1f} GiB); the smallest voxel that fits is about "
            f"{1.05 * smallest:.3g} m")
    # (The available memory is not reported: it changes from run to run, the report must not.)
    return {"voxel_grid_bytes": int(need)}


#: Fewest voxels across the workspace's thinnest extent (a coarser grid resolves nothing).
MIN_VOXELS_ACROSS = 10
#: Random actuator sets of the interior check per batch (about 1 KiB each at the peak of FK).
INTERIOR_CHUNK = 500_000


@dataclass
class Workspace:
    """The reachable workspace of o2 on one voxel grid.

    grid; solid (filled, finest grid); volume : the surface's, with its error; outer, inner :
    the samples
    stats : counts for the report
    surface : the sub-voxel boundary surface, whose volume is ``volume``
    """

    grid: Grid
    solid: np.ndarray
    volume: Volume
    outer: Mapping
    inner: Mapping
    stats: dict
    surface: surface.Surface


def compute(sim: Simulator, h: float, density: Density = Density(), interior: int = 100_000,
            seed: int = 0, progress: Callable[[str], None] = lambda _: None) -> Workspace:
    """The reachable workspace of o2 at voxel size h [m] (the ``dense`` method)."""
    (tlo, thi), (rlo, rhi) = sim.machine.theta_limits, sim.machine.r_limits
    # Inner points in the outer platform frame {n11} (Eq. 5b: o2 = o1 + R1 p).
    inner_fk = sim.bulk_inner_fk_on_platform
    progress("inner samples")
    inner = sample_mechanism(inner_fk, rlo, rhi, density.point_spacing * h, 0.0, False,
                             density.edge_factor)
    lever = float(np.linalg.norm(inner.o, axis=1).max())
    progress("outer samples")
    outer = sample_mechanism(sim.bulk_outer_fk, tlo, thi, density.pose_spacing * h, lever, True,
                             density.pose_edge_factor, sim.memo)
    inner_regular = regular(inner_fk, rlo, rhi)
    if not inner_regular:
        # r -> p folds inside the r box: its critical points can bound the workspace too, so
        # the inside of the r box is sampled as well (no normals there: nothing is skipped).
        inner = with_interior(inner_fk, inner, rlo, rhi)
    twist, status = body_twists(sim.bulk_outer_fk, outer, tlo, thi)
    line = normal_lines(inner_fk, inner, rlo, rhi)

    def sets(level: int) -> tuple[PoseSet, PointSet]:
        a = outer.level >= level
        b = inner.level >= level
        cell_t = _GROUP_STEPS * (thi - tlo) / (outer.n - 1) * 2**level
        cell_r = _GROUP_STEPS * (rhi - rlo) / (inner.n - 1) * 2**level
        return (PoseSet.build(outer.q[a], cell_t, outer.o[a], outer.R[a], twist[a], status[a]),
                PointSet.build(inner.q[b], cell_r, inner.o[b], line[b]))

    passes = {lvl: sets(lvl) for lvl in (2, 1, 0)}
    coarse_poses, coarse_points = passes[2]
    lo, hi = pair_bounds(coarse_poses.o, coarse_poses.R, coarse_points.p)
    pad = 4.0 * max(density.point_spacing, density.pose_spacing) * h + 2.0 * h
    stats: dict = {"pairs": {}}
    mirror_x = sim.machine.mirror_legs
    for _attempt in range(4):
        grid = Grid.around(lo, hi, h, pad, mirror_x=mirror_x)
        hit = np.zeros(grid.shape, dtype=bool)
        known, b = None, None
        solids, records, outside = {}, {}, 0
        for lvl in (2, 1, 0):
            progress(f"marking pairs, pass {3 - lvl} of 3")
            poses, points = passes[lvl]
            # The quarter-density pass marks everything: it is the solid the others build on,
            # and its boundary the band in which the later passes keep the outermost images.
            done, out, records[lvl] = mark_pairs(grid, hit, poses, points, known,
                                                 twists=lvl < 2, band=b)
            outside += out
            stats["pairs"][f"density_1/{2**lvl}"] = {"pairs": len(poses.o) * len(points.p),
                                                    "marked": done}
            if lvl:  # the sparser passes give the sampling error; their solid, depth
                solids[lvl] = fill(hit)
                known = depth(solids[lvl], h)
            if lvl == 2:
                # The band, and the quarter density's record in it (a cheap pass: 1/256 of
                # the pairs), for the order of convergence in the sampling density.
                b = surface.band(solids[2])
                *_, records[2] = mark_pairs(grid, hit, poses, points, None, twists=False,
                                            band=b)
        if outside == 0:
            break
        pad *= 2.0
    else:  # pragma: no cover - the bound above is generous; this guards the logic
        raise RuntimeError("workspace samples fell outside the voxel grid")

    progress("interior check")
    rng = np.random.default_rng(seed)
    shell_solid = fill(hit)
    assembled = outside_shell = 0
    # In chunks, so that any count runs in bounded memory (one chunk: the numbers of before).
    for start in range(0, interior, INTERIOR_CHUNK):
        n = min(INTERIOR_CHUNK, interior - start)
        q = np.column_stack([rng.uniform(tlo, thi, (n, 3)), rng.uniform(rlo, rhi, (n, 3))])
        fk = sim.fk(q, bulk=True)
        o2 = fk.o2[fk.assembled]
        assembled += int(fk.assembled.sum())
        outside_shell += int((~grid.contains(shell_solid, o2)).sum())
        mark_points(grid, hit, o2)

    progress("boundary surface")
    solid = fill(hit)
    final = surface.band(solid)
    fine = surface.reconstruct(grid, solid, records[0], b, "dense workspace mesh", final)
    # The self-similar sequence of the error: voxel 2h at half the sampling density, 4h at
    # a quarter (the same samples per voxel).
    lower = [surface.coarser(grid, solids[lvl], records[lvl], 2**lvl,
                             f"dense workspace mesh (1/{2**lvl} sampling density)")
             for lvl in (1, 2)]
    volume = surface.volume([fine.volume_m3] + [s.volume_m3 for s in lower], h)
    stats.update({
        "inner_map_regular": inner_regular,
        "interior_check": {"samples": interior, "assembled": assembled,
                           "outside_shell": outside_shell},
        "surface": fine.info,
        "voxel_solid_m3": float(solid.sum()) * h**3,
    })
    return Workspace(grid, solid, volume, outer, inner, stats, fine)


def image_points(d: Workspace, count: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A seeded random subsample of the sampled pairs: (o2 (count, 3) [m], q (count, 6)).

    Each point is o1 + R1 p of one outer and one inner boundary sample (Eq. 5b)."""
    rng = np.random.default_rng(seed)
    a = rng.integers(0, len(d.outer.q), count)
    b = rng.integers(0, len(d.inner.q), count)
    o2 = d.outer.o[a] + np.einsum("nij,nj->ni", d.outer.R[a], d.inner.o[b])
    return o2, np.concatenate([d.outer.q[a], d.inner.q[b]], axis=1)


@dataclass
class BoxWorkspace:
    """The image of one mechanism's actuator box (a sub-workspace), on its own voxel grid.

    grid; solid (finest); volume : its sub-voxel surface's; samples : boundary samples;
    stats; surface
    """

    grid: Grid
    solid: np.ndarray
    volume: Volume
    samples: Mapping
    stats: dict
    surface: surface.Surface


#: A sub-workspace's voxel: its smallest bounding-box extent over this many voxels, but no
#: finer than needed for about this many voxels in its bounding box.
_SUB_VOXELS_ACROSS = 32
_SUB_VOXELS_MAX = 4e6


def box_workspace(fk: Callable, lo: float, hi: float, interior: int = 20_000, seed: int = 0,
                  edge_factor: int = 4, memo=None) -> BoxWorkspace:
    """The region the origin of one mechanism's platform reaches over its actuator box
    (``memo``: as in :func:`sample_mechanism`)."""
    pilot = fk(lattice(lo, hi, 17))
    pts = pilot.o[pilot.assembled]
    extent = pts.max(axis=0) - pts.min(axis=0)
    h = float(max(extent.min() / _SUB_VOXELS_ACROSS, np.cbrt(np.prod(extent) / _SUB_VOXELS_MAX)))
    samples = sample_mechanism(fk, lo, hi, 0.5 * h, 0.0, False, edge_factor, memo)
    is_regular = regular(fk, lo, hi)
    if not is_regular:
        samples = with_interior(fk, samples, lo, hi)
    grid = Grid.around(*box_of(samples.o), h, 4.0 * h)
    # The sub-voxel surface, and the self-similar sequence of its error: voxel 2h from half
    # the sampling density, 4h from a quarter (surface.volume).
    levels, solid, fine = [], None, None
    for lvl in (0, 1, 2):
        g = grid.coarser(2**lvl)
        pts = samples.o[samples.level >= lvl]
        # Marked twice: the band comes from the filled solid, the record from the band.
        hit = np.zeros(g.shape, dtype=bool)
        mark_points(g, hit, pts)
        filled = fill(hit)
        b = surface.band(filled)
        _, record = mark_points_outermost(g, hit, pts, b)
        surf = surface.reconstruct(g, filled, record, b, f"sub-workspace (voxel {g.h:g} m)", b)
        levels.append(surf.volume_m3)
        if lvl == 0:
            solid, fine = filled, surf
    volume = surface.volume(levels, h)
    rng = np.random.default_rng(seed)
    inside = fk(rng.uniform(lo, hi, (interior, 3)))
    o = inside.o[inside.assembled]
    outside = int((~grid.contains(solid, o)).sum())
    stats = {"voxel_m": h, "lattice_per_axis": samples.n, "samples": len(samples.q),
             "interior_lattice_per_axis": None if is_regular else min(samples.n,
                                                                      INTERIOR_LATTICE),
             "fold_samples": int(samples.on_fold.sum()), "map_regular": is_regular,
             "interior_check": {"samples": interior, "assembled": int(inside.assembled.sum()),
                                "outside_shell": outside}}
    return BoxWorkspace(grid, solid, volume, samples, stats, fine)
