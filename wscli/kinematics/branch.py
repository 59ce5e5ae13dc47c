"""The home branch of one mechanism over its actuator box (DESIGN.md section 6).

A real machine stays on the assembly mode connected to its home configuration. The atlas
finds that mode on a grid of the actuator box by flood fill: starting from home, each node
is reached by a checked continuation step (:func:`wscli.kinematics.triangle.track`) from a
neighbour already on the branch. A node is on the home branch when a chain of steps that
cross no fold and jump to no other mode connects it to home inside the box.

Forward kinematics of a sample is then one checked step from its nearest node on the branch,
predicted with the node's stored tangent dpsi/dq and corrected by Newton; samples that fail
that step are retried from the other corners of their cell with finer steps, and flagged
when none reaches them.
"""

from __future__ import annotations

import itertools
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from wscli.errors import EXIT_BAD_INPUT, WscliError
from wscli.kinematics.triangle import CircleFamily, newton, tangent, track
from wscli.tolerances import TOL

_CORNERS = np.array(list(itertools.product((0, 1), repeat=3)))  # (8, 3)
_NEIGHBOURS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
#: Samples per chunk: small enough that a chunk's arrays stay in cache.
CHUNK = 16384
#: Worker threads for large queries (NumPy releases the GIL inside its loops).
THREADS = max(1, min(2, os.cpu_count() or 1))
#: Corners of its cell a hard sample is tried from, nearest first.
HARD_CORNERS = 4


class HomeNotAssembled(WscliError):
    """The home actuator values do not assemble on the chosen mode: a property of the design
    file (the CLI names its ``home`` field)."""

    exit_code = EXIT_BAD_INPUT


def symmetric_solution(family: CircleFamily, q: float, upper: bool):
    """Unit vectors (c, s) of the symmetric pose at equal actuators q: every point at
    rho = s / sqrt3. ``upper`` picks the point above the circle centre (the platform above
    its base in the kernel's frame). Raises HomeNotAssembled when the circle cannot reach."""
    circ = family.circles(np.full((3, 1), q))
    rho = family.side / np.sqrt(3.0)
    cr, R = circ.cr[0, 0], circ.R[0, 0]
    h2 = R * R - (rho - cr) ** 2
    if h2 <= 0.0:
        raise HomeNotAssembled("the legs cannot reach the platform at the mean home value")
    dz = np.sqrt(h2) if upper else -np.sqrt(h2)
    return np.full((3, 1), (rho - cr) / R), np.full((3, 1), dz / R)


class _Homotopy:
    """A circle family whose 'actuators' s_j in [0, 1] carry leg j's links from those of
    ``start`` (equal legs) to those of ``end`` at fixed actuator values q."""

    def __init__(self, start, end, q: np.ndarray):
        self.start, self.end, self.q, self.side = start, end, q, end.side

    def circles(self, s: np.ndarray):
        return self.start.toward(self.end.d1, self.end.d2, s, np.broadcast_to(self.q, s.shape))


class BranchAtlas:
    """Home-branch solutions of one mechanism on a grid of its actuator box.

    family : the mechanism's circle family
    lower, upper : actuator limits, one value or (3,) per leg
    home : (3,) home actuator values
    upper_mode : which symmetric pose the home branch starts from (:func:`symmetric_solution`)

    lower, upper and the node spacing h are (3, 1) columns (one row per actuator axis).
    """

    def __init__(self, family: CircleFamily, lower, upper, home: np.ndarray,
                 upper_mode: bool, nodes: int = TOL.atlas_nodes):
        self.family = family
        self.lower = np.broadcast_to(np.asarray(lower, dtype=float), (3,)).reshape(3, 1)
        self.upper = np.broadcast_to(np.asarray(upper, dtype=float), (3,)).reshape(3, 1)
        self.n = nodes
        self.h = (self.upper - self.lower) / (nodes - 1)
        axes = [np.linspace(self.lower[k, 0], self.upper[k, 0], nodes) for k in range(3)]
        self.home_q = np.asarray(home, dtype=float).reshape(3, 1)
        self.home_cs, self.sign = self._home(upper_mode)
        grid = np.stack(np.meshgrid(*axes, indexing="ij"))
        self.q = grid.reshape(3, -1)  # (3, n^3), node k at flat index (i n + j) n + l
        # The plain jump test first; where it refuses steps the second-order allowance
        # accepts (a branch whose tangent prediction is near zero, e.g. SPR legs near vertical)
        # the atlas and every query use the allowance.
        self.curvature = 0.0
        try:
            rescuable = self._flood()
            plain = (self.c, self.s, self.ok)
        except HomeNotAssembled:
            plain = None
        # The allowance is kept only where it reaches more nodes; where the plain test
        # reached every node it cannot, and its flood (half the atlas's time) is not run. Nor
        # where no step of the plain flood was refused that the allowance would have taken
        # (every refusal a fold, a failed Newton, a step behind): the second flood would
        # take the same steps to the same nodes (long-links' outer box, cut by its fold).
        if plain is None or not plain[2].all() and rescuable:
            self.curvature = TOL.jump_curvature
            self._flood()
            if plain is not None and self.ok.sum() <= plain[2].sum():
                self.curvature = 0.0
                self.c, self.s, self.ok = plain
        G = np.full((3, 3, self.q.shape[1]), np.nan)
        on = np.flatnonzero(self.ok)
        G[:, :, on] = tangent(self.c[:, on], self.s[:, on], family.circles(self.q[:, on]))
        # One row per node, [q, c, s, G], so a query gathers each node with one row read.
        self._rows = np.ascontiguousarray(
            np.concatenate([self.q, self.c, self.s, G.reshape(9, -1)]).T)
        # Cells with at least one corner on the branch; a sample elsewhere is not on it.
        ok = self.ok.reshape(nodes, nodes, nodes)
        self._cell_ok = np.zeros((nodes - 1,) * 3, dtype=bool)
        for di, dj, dk in _CORNERS:
            self._cell_ok |= ok[di:nodes - 1 + di, dj:nodes - 1 + dj, dk:nodes - 1 + dk]

    # -- construction ------------------------------------------------------------------

    def _home(self, upper_mode: bool):
        """Continue from the symmetric pose at the mean home value to the home values. Legs
        with unequal links start on the family of their mean links and are then carried to
        their own at the home values (:class:`_Homotopy`)."""
        equal = getattr(self.family, "equal", None)
        start = self.family if equal is None else equal()
        q_mean = np.full((3, 1), float(self.home_q.mean()))
        c, s = symmetric_solution(start, float(q_mean[0, 0]), upper_mode)
        c, s, converged, det = newton(c, s, start.circles(q_mean), start.side)
        if not converged[0] or det[0] == 0.0:
            raise HomeNotAssembled("the symmetric home pose is singular")
        sign = float(np.sign(det[0]))
        c, s, ok = track(start, q_mean, (c, s), self.home_q, sign, steps=64)
        if not ok[0]:
            raise HomeNotAssembled(
                "the home values are not connected to the symmetric home pose without a fold")
        if start is not self.family:
            path = _Homotopy(start, self.family, self.home_q)
            c, s, ok = track(path, np.zeros((3, 1)), (c, s), np.ones((3, 1)), sign, steps=64)
            if not ok[0]:
                raise HomeNotAssembled(
                    "the home values are not connected without a fold to the home pose of the "
                    "same machine with equal legs (its mean links)")
        return (c, s), sign

    def _flat(self, idx: np.ndarray) -> np.ndarray:
        """Flat node numbers of grid indices idx : (3, M)."""
        return (idx[0] * self.n + idx[1]) * self.n + idx[2]

    def _flood(self) -> bool:
        """Track the branch from home over the grid, node to neighbouring node. Returns whether
        the jump test's allowance would have let through some step this flood refused."""
        n = self.n
        rescued: list[int] = []  # per refusing track: steps the allowance would have taken
        self.c = np.full(self.q.shape, np.nan)
        self.s = np.full(self.q.shape, np.nan)
        self.ok = np.zeros(self.q.shape[1], dtype=bool)
        start = np.clip(np.rint((self.home_q - self.lower) / self.h), 0, n - 1).astype(int)
        k = self._flat(start)
        c, s, ok = track(self.family, self.home_q, self.home_cs, self.q[:, k], self.sign,
                         steps=16, curvature=self.curvature, rescued=rescued)
        if not ok[0]:
            raise HomeNotAssembled("no grid node next to home is on the home branch")
        self.c[:, k], self.s[:, k], self.ok[k] = c, s, True
        fresh = start
        while fresh.shape[1]:
            # Every not-yet-reached neighbour of a freshly reached node, paired with it.
            src = np.repeat(fresh, len(_NEIGHBOURS), axis=1)
            dst = src + np.tile(_NEIGHBOURS.T, fresh.shape[1])
            inside = np.all((dst >= 0) & (dst < n), axis=0)
            src, dst = src[:, inside], dst[:, inside]
            fs, fd = self._flat(src), self._flat(dst)
            todo = ~self.ok[fd]
            src, dst, fs, fd = src[:, todo], dst[:, todo], fs[todo], fd[todo]
            if fd.size == 0:
                break
            reached = self._reach(fs, fd, rescued)
            fresh = dst[:, reached]
        return sum(rescued) > 0

    def _reach(self, fs: np.ndarray, fd: np.ndarray, rescued: list[int]) -> np.ndarray:
        """Track from nodes fs to their neighbours fd (pairs in the flood's order); a node
        reached from several neighbours keeps the solution from the first of them that
        tracks to it. Each node is tracked from its first neighbour, and only where that
        fails from the next: a node has up to six neighbours in the wavefront, so tracking
        every pair tracked each node about three times (measured: 209,088 pairs for the
        paper design's 71,874 nodes; the two atlases now take 0.43 CPU-s, 0.53 before). The
        atlas is the same, bit for bit (a test tracks every pair). Returns the index of the
        pair that reached each node reached, by node number."""
        chosen = np.zeros(fs.size, dtype=bool)
        untried = np.ones(fs.size, dtype=bool)
        while True:
            # The first untried pair of each node not yet reached, in the flood's order.
            _, first = np.unique(fd[untried], return_index=True)
            if not first.size:
                break
            pick = np.flatnonzero(untried)[first]
            a, b = fs[pick], fd[pick]
            c, s, ok = track(self.family, self.q[:, a], (self.c[:, a], self.s[:, a]),
                             self.q[:, b], self.sign, steps=2, curvature=self.curvature,
                             rescued=rescued)
            self.c[:, b[ok]], self.s[:, b[ok]] = c[:, ok], s[:, ok]
            self.ok[b[ok]] = True
            chosen[pick[ok]] = True
            untried[pick] = False
            untried &= ~self.ok[fd]
        return np.flatnonzero(chosen)[np.argsort(fd[chosen], kind="stable")]

    # -- queries -----------------------------------------------------------------------

    @property
    def node_fraction(self) -> float:
        """Share of the atlas's grid nodes on the home branch (not the share of the box: that
        is :func:`wscli.analysis.assembly.assembled_fraction`, measured by FK on a lattice)."""
        return float(self.ok.mean())

    def solve(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Home-branch points for actuator sets q : (3, N) (leg-major).

        returns (c, s, ok): unit vectors (3, N) of the points on their circles, NaN where
        the sample does not assemble on the home branch, and ok (N,) bool
        """
        q = np.ascontiguousarray(q, dtype=float)
        N = q.shape[1]
        c, s = np.empty((3, N)), np.empty((3, N))
        ok = np.empty(N, dtype=bool)
        bounds = [(i, min(i + CHUNK, N)) for i in range(0, N, CHUNK)]

        def work(b):
            c[:, b[0]:b[1]], s[:, b[0]:b[1]], ok[b[0]:b[1]] = self._solve_chunk(q[:, b[0]:b[1]])

        if len(bounds) > 1 and THREADS > 1:
            with ThreadPoolExecutor(THREADS) as pool:
                list(pool.map(work, bounds))
        else:
            for b in bounds:
                work(b)
        return c, s, ok

    def nearest_node(self, q: np.ndarray) -> np.ndarray:
        """Grid index (3, N) of the node nearest each q (3, N) (halves round up)."""
        return np.clip(np.floor((q - self.lower) / self.h + 0.5), 0, self.n - 1).astype(np.intp)

    def _solve_chunk(self, q: np.ndarray):
        node = self.nearest_node(q)
        rows = self._rows[self._flat(node)].T
        c, s, ok = track(self.family, rows[0:3], (rows[3:6], rows[6:9]), q, self.sign,
                         steps=1, tangent0=rows[9:18].reshape(3, 3, -1),
                         iterations=TOL.fast_iterations, curvature=self.curvature)
        if not ok.all():
            bad = np.flatnonzero(~ok)
            cell = np.clip(np.floor((q[:, bad] - self.lower) / self.h), 0, self.n - 2)
            bad = bad[self._cell_ok[tuple(cell.astype(np.intp))]]
            if bad.size:
                c[:, bad], s[:, bad], ok[bad] = self._solve_hard(q[:, bad])
        return c, s, ok

    def _solve_hard(self, q: np.ndarray):
        """Samples whose nearest node failed: try the nearest corners of their cell that are
        on the branch, with two substeps (more for samples outside the box)."""
        N = q.shape[1]
        c, s = np.full((3, N), np.nan), np.full((3, N), np.nan)
        ok = np.zeros(N, dtype=bool)
        t = (q - self.lower) / self.h
        cell = np.clip(np.floor(t), 0, self.n - 2).astype(np.intp)
        corners = cell[:, None, :] + _CORNERS.T[:, :, None]  # (3, 8, N)
        dist = np.linalg.norm(t[:, None, :] - corners, axis=0)  # (8, N) in cells
        dist[~self.ok[self._flat(corners)]] = np.inf
        order = np.argsort(dist, axis=0, kind="stable")  # ties: lower corner number first
        for rank in range(HARD_CORNERS):
            pick = order[rank]
            d = dist[pick, np.arange(N)]
            todo = ~ok & np.isfinite(d)
            # Two substeps per cell of distance, per sample (grouped by that count).
            steps = 2 * np.maximum(np.ceil(np.where(todo, d, 0.0)), 1).astype(int)
            for n_steps in np.unique(steps[todo]):
                idx = np.flatnonzero(todo & (steps == n_steps))
                k = self._flat(corners[:, pick[idx], idx])
                ci, si, good = track(self.family, self.q[:, k], (self.c[:, k], self.s[:, k]),
                                     q[:, idx], self.sign, steps=int(n_steps),
                                     iterations=TOL.hard_iterations,
                                     curvature=self.curvature)
                c[:, idx[good]], s[:, idx[good]] = ci[:, good], si[:, good]
                ok[idx[good]] = True
        return c, s, ok
