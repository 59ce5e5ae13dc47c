"""Where to sample an actuator box: its faces, edges and corners, and the fold that cuts it.

A 3-box sampled on an n x n x n lattice (n = 4k + 1) keeps only the lattice points on its
surface; each sample carries a *level* (0, 1 or 2: its lattice indices are all multiples of
2**level), so the points of level >= 1 are the same surface at half the density and those of
level 2 at a quarter. The fold is found on lattice lines along each axis: where a line leaves
the home branch, bisection locates the last point that still assembles.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass
from itertools import product

import numpy as np

#: Bisection steps on a lattice line: the fold is located to 2**-30 of a lattice step.
FOLD_BISECTIONS = 30
#: Lattice points per axis searched for the fold at most (the search evaluates n**3 points).
FOLD_LATTICE = 65


@dataclass(frozen=True)
class BoxSamples:
    """Samples of the boundary of the feasible part of a 3-box.

    q : (N, 3) actuator values; level : (N,) nesting level; on_fold : (N,) bool
    n : lattice points per axis; lost : how many lattice surface points did not assemble
    """

    q: np.ndarray
    level: np.ndarray
    on_fold: np.ndarray
    n: int
    lost: int


def lattice_size(span: float, step: float) -> int:
    """Smallest n = 4k + 1 (k >= 2) with (n - 1) lattice steps no longer than ``step``."""
    k = max(2, int(np.ceil(span / step / 4.0 - 1e-9)))
    return 4 * k + 1


def lattice_indices(n: int, start: int = 0) -> np.ndarray:
    """(M, 3) integer indices of the cube lattice start .. n - 1 - start on each axis."""
    i = np.arange(start, n - start)
    return np.stack(np.meshgrid(i, i, i, indexing="ij"), axis=-1).reshape(-1, 3)


def lattice(lo, hi, n: int) -> np.ndarray:
    """(n**3, 3) points of the n x n x n lattice of the box [lo, hi] (lo, hi: one value or
    (3,) per axis), ends included."""
    return lo + (hi - lo) * lattice_indices(n) / (n - 1)


def levels(idx: np.ndarray) -> np.ndarray:
    """(N,) nesting level of integer lattice indices (N, d): 2 if all are multiples of 4, 1 if
    all are even, else 0."""
    # The columns' bitwise or is a multiple of 4 (of 2) exactly when each column is, negative
    # indices too (two's complement); 5 times faster than np.all over rows of three.
    low = np.zeros(len(idx), dtype=np.int64)
    for k in range(idx.shape[1]):
        low |= idx[:, k]
    low &= 3
    return np.where(low == 0, 2, np.where((low & 1) == 0, 1, 0))


def box_surface(lo, hi, n: int, edge_factor: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Lattice points on the surface of the box [lo, hi] (one value or (3,) per axis):
    (q (N, 3), level (N,)).

    The 12 edges (where two faces meet, and the surface has a crease) are sampled
    ``edge_factor`` times more densely than the faces.
    """
    inner = np.arange(1, n - 1)
    u, v = (w.ravel() for w in np.meshgrid(inner, inner, indexing="ij"))
    q, level = [], []
    for axis in range(3):
        others = [k for k in range(3) if k != axis]
        for side in (0, n - 1):
            idx = np.empty((u.size, 3), dtype=np.int64)
            idx[:, axis], idx[:, others[0]], idx[:, others[1]] = side, u, v
            q.append(lo + (hi - lo) * idx / (n - 1))
            level.append(levels(idx))
    edge_n = (n - 1) * edge_factor + 1
    for axis in range(3):
        # A corner lies on three edges: the four along x hold all eight, the others leave
        # their ends out, so that each point is sampled once.
        t = np.arange(edge_n) if axis == 0 else np.arange(1, edge_n - 1)
        for a, b in product((0, 1), repeat=2):
            e = np.empty((len(t), 3), dtype=np.int64)
            others = [k for k in range(3) if k != axis]
            e[:, axis] = t
            e[:, others[0]], e[:, others[1]] = a * (edge_n - 1), b * (edge_n - 1)
            q.append(lo + (hi - lo) * e / (edge_n - 1))
            level.append(levels(e[:, [axis]]))
    return np.concatenate(q), np.concatenate(level)


def fold_points(assembles: Callable[[np.ndarray], np.ndarray], lo: float, hi: float, n: int
                ) -> tuple[np.ndarray, np.ndarray]:
    """Points where lattice lines along each axis leave the feasible region (the fold).

    assembles : (N, 3) -> (N,) bool, True on the home branch. Returns (q (F, 3), level (F,)).
    A line is split at every change of feasibility between neighbours; each change is bisected
    to its last feasible point.
    """
    ok = assembles(lattice(lo, hi, n)).reshape(n, n, n)
    step = np.broadcast_to((np.asarray(hi) - np.asarray(lo)) / (n - 1), (3,))
    good, bad, line_levels = [], [], []
    for axis in range(3):
        a = np.moveaxis(ok, axis, -1)
        change = np.argwhere(a[..., 1:] != a[..., :-1])  # (C, 3): two transverse, one along
        idx = np.insert(change[:, :2], axis, change[:, 2], axis=1)  # back to (q1, q2, q3)
        first = lo + step * idx.astype(float)
        second = first.copy()
        second[:, axis] += step[axis]
        good_first = a[tuple(change.T)][:, None]
        good.append(np.where(good_first, first, second))
        bad.append(np.where(good_first, second, first))
        line_levels.append(levels(change[:, :2]))
    good, bad = np.concatenate(good), np.concatenate(bad)
    # All lines at once: each bisection step is one batch of forward kinematics.
    for _ in range(FOLD_BISECTIONS):
        mid = 0.5 * (good + bad)
        inside = assembles(mid)[:, None]
        good, bad = np.where(inside, mid, good), np.where(inside, bad, mid)
    return good, np.concatenate(line_levels)


def boundary(assembles: Callable[[np.ndarray], np.ndarray], lo: float, hi: float, n: int,
             surface: tuple[np.ndarray, np.ndarray, np.ndarray], memo=None,
             key: Hashable = None) -> BoxSamples:
    """The faces, edges and corners of the box that assemble, plus the fold (if any): the
    surface's points first, in their order, then the fold's.

    surface : (q, level) of :func:`box_surface` on the box's n-point lattice and whether each
    point assembles (the caller has their forward kinematics, which tell it). memo, key :
    where given (a :class:`wscli.kinematics.simulator.Memo` and a key naming the feasibility
    test), the fold is searched once per box and lattice and shared."""
    q, level, ok = surface
    lost = int((~ok).sum())
    q, level, on_fold = q[ok], level[ok], np.zeros(int(ok.sum()), dtype=bool)
    if lost or _cut(assembles, lo, hi):
        m = min(n, FOLD_LATTICE)
        if memo is None:
            fq, flevel = fold_points(assembles, lo, hi, m)
        else:
            fq, flevel = memo.get(("fold", key, _key(lo), _key(hi), m),
                                  lambda: _read_only(fold_points(assembles, lo, hi, m)))
        q, level = np.concatenate([q, fq]), np.concatenate([level, flevel])
        on_fold = np.concatenate([on_fold, np.ones(len(fq), dtype=bool)])
    return BoxSamples(q, level, on_fold, n, lost)


def _read_only(arrays: tuple) -> tuple:
    """The arrays, no longer writable: the memo hands the same ones to every caller."""
    for a in arrays:
        a.setflags(write=False)
    return arrays


def _key(bound) -> tuple:
    return tuple(float(x) for x in np.ravel(bound))


def _cut(assembles, lo, hi, n: int = 17) -> bool:
    """Whether a coarse interior lattice finds points off the home branch (a fold can cut the
    inside of the box even where all of its surface assembles)."""
    return not assembles(lattice(lo, hi, n)).all()
