"""The whole (3-RRS)+(3-SPR) simulator: branch-tracked forward kinematics of each mechanism and
of the S-PM by superposition (Eq. 4a, 5b), and all assembly modes of one configuration."""

from __future__ import annotations

import threading
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from wscli.checks import check_batch
from wscli.geometry import Machine
from wscli.kinematics import batch
from wscli.kinematics.branch import HARD_CORNERS, BranchAtlas, HomeNotAssembled
from wscli.kinematics.mechanisms import (
    InnerFamily,
    OuterFamily,
    inner_constraint_residuals,
    inner_pose,
    outer_constraint_residuals,
    outer_pose,
)
from wscli.kinematics.triangle import all_modes, points
from wscli.tolerances import TOL


class Memo:
    """Results of pure functions of one simulator, computed once and shared by the stages that
    ask for them (key -> value). A second caller of a key being computed waits for it rather
    than computing it again; different keys compute side by side."""

    def __init__(self) -> None:
        self._done: dict = {}
        self._locks: dict = {}
        self._lock = threading.Lock()

    def get(self, key: Hashable, compute: Callable[[], object]):
        with self._lock:
            lock = self._locks.setdefault(key, threading.Lock())
        with lock:
            if key not in self._done:
                self._done[key] = compute()
            return self._done[key]


@dataclass(frozen=True)
class Poses:
    """Platform poses of N samples; NaN where ``assembled`` is False.

    o : (N, 3) origin [m]; R : (N, 3, 3) rotation; assembled : (N,) bool
    residual : (N,) largest joint-constraint residual of the pose [m] (NaN where not assembled)
    """

    o: np.ndarray
    R: np.ndarray
    assembled: np.ndarray
    residual: np.ndarray


@dataclass(frozen=True)
class TerminalPoses:
    """Forward kinematics of the S-PM for N actuator sets (Eq. 4a, 5b).

    o2, R : terminal platform {n21} in the base {n10}; outer : {n11} in {n10};
    inner : {n21} in {n20}; assembled : both mechanisms on their home branch; q : (N, 6) the
    actuator sets.
    """

    o2: np.ndarray
    R: np.ndarray
    outer: Poses
    inner: Poses
    assembled: np.ndarray
    q: np.ndarray | None = None


@dataclass(frozen=True)
class _Mechanism:
    """What forward kinematics needs of one mechanism, for both the NumPy and compiled paths.

    radius : circumradius of the triangle the kernel solves (e1 outer, E2 inner)
    platform : circumradius of the moving platform's joints (e1 outer, e2 inner)
    link : d2 (outer; unused inner)
    """

    atlas: BranchAtlas
    kind: int
    params: tuple
    radius: float
    platform: float
    link: float
    pose: Callable
    residuals: Callable


def _use_compiled(n: int, bulk: bool = False) -> bool:
    """The compiled path for large batches (or any batch when ``bulk``: the caller is a long
    computation that has paid for the JIT anyway), unless WSCLI_KERNEL=numpy asks for NumPy."""
    return (bulk or n >= batch.MIN_BATCH) and batch.compiled()


def _flag(o, R, residual, ok):
    """Poses with samples that fail ``ok`` or the constraint tolerance set to NaN."""
    ok = ok & (residual <= TOL.constraint_m)
    o = np.where(ok[:, None], o, np.nan)
    R = np.where(ok[:, None, None], R, np.nan)
    return Poses(o, R, ok, np.where(ok, residual, np.nan))


def home_atlases(m: Machine) -> tuple[BranchAtlas, BranchAtlas]:
    """The home branches of the outer and the inner mechanism over their actuator boxes.

    Raises HomeNotAssembled when the home actuator values do not assemble."""
    try:
        outer = BranchAtlas(OuterFamily.of(m), *m.theta_limits, m.home_theta, upper_mode=True)
    except HomeNotAssembled as exc:
        raise HomeNotAssembled(f"outer 3-RRS: {exc}") from None
    try:
        # In {n21} the base joints sit above the platform exactly when it hangs below.
        inner = BranchAtlas(InnerFamily.of(m), *m.r_limits, m.home_r,
                            upper_mode=(m.mounting == "below"))
    except HomeNotAssembled as exc:
        raise HomeNotAssembled(f"inner 3-SPR: {exc}") from None
    return outer, inner


class Simulator:
    """Kinematics of one design. Building it finds the home branch of both mechanisms.

    Raises HomeNotAssembled when the home actuator values do not assemble.
    """

    #: The design's constraints (wscli.kinematics.constraints.Hardware), where a command
    #: attached them; None: the ideal machine.
    hardware = None

    def __init__(self, machine: Machine,
                 atlases: tuple[BranchAtlas, BranchAtlas] | None = None):
        """``atlases``: the :func:`home_atlases` of this machine, if already built (``wscli
        sweep`` builds them in a forked process while it imports the rest)."""
        self.machine = m = machine
        #: What the stages share: the fold of the outer actuator box (the dense workspace
        #: and the sub-workspaces search the same lattice for it), the points of a constant-
        #: orientation workspace (the maps, the loads and the orientations ask for one).
        self.memo = Memo()
        self.outer_atlas, self.inner_atlas = home_atlases(m) if atlases is None else atlases
        self.outer_family, self.inner_family = self.outer_atlas.family, self.inner_atlas.family
        self._outer = _Mechanism(self.outer_atlas, batch.OUTER, (m.E1, m.d1, m.d2), m.e1,
                                 m.e1, m.d2, outer_pose, outer_constraint_residuals)
        self._inner = _Mechanism(self.inner_atlas, batch.INNER, (m.e2,), m.E2, m.e2, 0.0,
                                 inner_pose, inner_constraint_residuals)

    # -- forward kinematics ------------------------------------------------------------

    def outer_fk(self, theta: np.ndarray, bulk: bool = False) -> Poses:
        """{n11} in {n10} on the home branch. theta : (N, 3) actuated angles [rad].

        bulk : use the compiled kernel whatever the batch size (see :func:`_use_compiled`)."""
        return self._mechanism_fk(self._outer, theta, bulk)

    def inner_fk(self, r: np.ndarray, bulk: bool = False) -> Poses:
        """{n21} in {n20} on the home branch. r : (N, 3) leg lengths [m]; bulk as outer_fk."""
        return self._mechanism_fk(self._inner, r, bulk)

    def bulk_outer_fk(self, theta: np.ndarray) -> Poses:
        """:meth:`outer_fk` on the compiled path whatever the batch size."""
        return self.outer_fk(theta, bulk=True)

    def bulk_inner_fk(self, r: np.ndarray) -> Poses:
        """:meth:`inner_fk` on the compiled path whatever the batch size."""
        return self.inner_fk(r, bulk=True)

    def on_platform(self, inner: Poses, bulk: bool = False) -> Poses:
        """Inner poses ({n21} in {n20}) carried into the outer platform frame {n11}: o = t +
        Q o_local, R = Q R2 with (t, Q) the inner base pose (the identity in the paper).
        bulk as :meth:`outer_fk`."""
        m = self.machine
        if m.inner_base_is_identity:
            return inner
        Q, t = m.inner_base_rotation, m.inner_base_offset
        if _use_compiled(len(inner.o), bulk):
            o, R = batch.carry(inner.o, inner.R, t, Q)
        else:
            o, R = t + inner.o @ Q.T, Q @ inner.R
        return Poses(o, R, inner.assembled, inner.residual)

    def bulk_inner_fk_on_platform(self, r: np.ndarray) -> Poses:
        """{n21} in {n11} on the home branch, compiled path (the inner sub-workspace as the
        outer platform carries it)."""
        return self.on_platform(self.inner_fk(r, bulk=True), bulk=True)

    def _mechanism_fk(self, mech: _Mechanism, q: np.ndarray, bulk: bool = False) -> Poses:
        q = check_batch(q, "theta" if mech is self._outer else "r", 3)
        if _use_compiled(len(q), bulk):
            o, R, res, ok, retry = batch.fast_fk(mech.atlas, mech.kind, mech.params,
                                                    mech.radius, mech.platform, mech.link, q.T,
                                                    HARD_CORNERS)
            idx = np.flatnonzero(retry)
            if idx.size:  # outside the actuator box: the NumPy path handles those
                again = self._numpy_fk(mech, q[idx])
                o[idx], R[idx], res[idx], ok[idx] = (again.o, again.R, again.residual,
                                                     again.assembled)
            return Poses(o, R, ok, res)
        return self._numpy_fk(mech, q)

    def _numpy_fk(self, mech: _Mechanism, q: np.ndarray) -> Poses:
        c, s, ok = mech.atlas.solve(q.T)
        rho, z = points(c, s, mech.atlas.family.circles(q.T))
        o, R = mech.pose(rho, z, mech.radius)
        res = np.abs(mech.residuals(self.machine, q, o, R)).max(axis=1)
        return _flag(o, R, res, ok)

    def fk(self, q: np.ndarray, bulk: bool = False) -> TerminalPoses:
        """Terminal pose by superposition: R = R1 Q R2, o2 = o1 + R1 (t + Q o2_local) (Eq. 4a,
        5b), with (t, Q) the inner base pose in {n11} (the identity in the paper).

        q : (N, 6) actuator sets (theta_1..3 [rad], r_1..3 [m]); bulk as :meth:`outer_fk`

        Example, the home pose of the bundled paper design (the level chair on the z axis):

        >>> from wscli.config import load_design
        >>> sim = Simulator(Machine.from_design(load_design()))
        >>> home = sim.fk(sim.machine.home)
        >>> home.o2.round(4).tolist(), bool(home.assembled[0])
        ([[0.0, 0.0, 0.329]], True)
        """
        q = check_batch(q, "q", 6)
        outer, inner = self.outer_fk(q[:, :3], bulk), self.inner_fk(q[:, 3:], bulk)
        carried = self.on_platform(inner, bulk)  # {n21} in {n11}: o = t + Q o_local, Q R2
        if _use_compiled(len(q), bulk):
            o2, R = batch.compose(outer.o, outer.R, carried.o, carried.R)
        else:
            o2 = outer.o + np.einsum("nij,nj->ni", outer.R, carried.o)
            R = outer.R @ carried.R
        return TerminalPoses(o2, R, outer, inner, outer.assembled & inner.assembled, q)

    def fk_moves(self, q: np.ndarray) -> TerminalPoses:
        """:meth:`fk` (bulk) of ``q`` (k, 6 m, 6), one-actuator moves of k actuator sets:
        row j + 6 i of each set moves actuator j alone (m = 1: forward difference quotients;
        m = 2: central ones). A move of a theta leaves the inner mechanism where the set has
        it, and a move of an r the outer, so each mechanism is solved at 3 m + 1 of the 6 m
        rows (its set's own values, once, and its moves): 14 solutions of 24 for central
        quotients, 8 of 12 for forward ones. FK is per sample, so the poses equal
        :meth:`fk`'s bit for bit; returns them as (6 m k) rows, set-major."""
        q = np.asarray(q, dtype=float)
        k, rows = q.shape[:2]
        j = np.arange(rows)
        outer_moves, inner_moves = j[j % 6 < 3], j[j % 6 >= 3]
        moved = len(outer_moves)
        # Row 0 moves theta_1 only, so its r are the set's own; row 3 moves r_1 only.
        outer = self.outer_fk(np.concatenate(
            [q[:, 3, :3], q[:, outer_moves, :3].reshape(-1, 3)]), bulk=True)
        inner = self.inner_fk(np.concatenate([q[:, 0, 3:], q[:, inner_moves, 3:].reshape(-1, 3)]),
                              bulk=True)
        carried = self.on_platform(inner, bulk=True)
        pick_outer = np.repeat(np.arange(k)[:, None], rows, axis=1)
        pick_inner = pick_outer.copy()
        pick_outer[:, outer_moves] = k + moved * np.arange(k)[:, None] + np.arange(moved)
        pick_inner[:, inner_moves] = k + moved * np.arange(k)[:, None] + np.arange(moved)
        a, b = _take(outer, pick_outer.ravel()), _take(inner, pick_inner.ravel())
        c = b if carried is inner else _take(carried, pick_inner.ravel())
        o2, R = batch.compose(a.o, a.R, c.o, c.R)
        return TerminalPoses(o2, R, a, b, a.assembled & b.assembled, q.reshape(-1, 6))

    @cached_property
    def home(self) -> TerminalPoses:
        """Forward kinematics at the home actuator values (one sample)."""
        return self.fk(self.machine.home[None])

    # -- diagnostics -------------------------------------------------------------------

    def outer_modes(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, int | None]:
        """All real assembly modes of the 3-RRS at one theta (3,) [rad].

        returns (o1 (K, 3), R1 (K, 3, 3), index of the home-branch mode or None)
        """
        return self._modes(self.outer_family, theta, outer_pose, self.machine.e1, self.outer_fk)

    def inner_modes(self, r: np.ndarray) -> tuple[np.ndarray, np.ndarray, int | None]:
        """All real assembly modes of the 3-SPR at one r (3,) [m]; as :meth:`outer_modes`."""
        return self._modes(self.inner_family, r, inner_pose, self.machine.E2, self.inner_fk)

    @staticmethod
    def _modes(family, q, pose, radius, fk):
        q = np.asarray(q, dtype=float).reshape(3, 1)
        circ = family.circles(q)
        psi = all_modes(circ, family.side)
        wide = circ.take(np.zeros(len(psi), dtype=np.intp))
        o, R = pose(*points(np.cos(psi.T), np.sin(psi.T), wide), radius)
        return o, R, _matching(o, R, fk(q.T))


def _take(p: Poses, rows: np.ndarray) -> Poses:
    """The poses of ``rows`` (integer indices), by np.take: several times faster than fancy
    indexing on rows of a few numbers."""
    return Poses(*(np.take(a, rows, axis=0) for a in (p.o, p.R, p.assembled, p.residual)))


def _matching(o: np.ndarray, R: np.ndarray, ref: Poses) -> int | None:
    """Index of the pose in (o, R) equal to the single reference pose, if any."""
    if not ref.assembled[0]:
        return None
    d = np.linalg.norm(o - ref.o[0], axis=1) + np.linalg.norm(R - ref.R[0], axis=(1, 2))
    hits = np.flatnonzero(d < TOL.same_pose_m)
    return int(hits[0]) if hits.size else None
