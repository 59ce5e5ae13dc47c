"""The motion envelope: how far the chair moves in each of the six simulator DOFs (DESIGN.md
s.7), alone and combined (``wscli envelope``, the "What the chair can do" section).

**Single-DOF excursions.** From a neutral pose (home by default) one DOF moves, the other five
held: surge, sway, heave of o2 in {n10}; roll, pitch, yaw in R = Rz(yaw) Ry(pitch) Rx(roll)
R_home. The excursion is the largest u such that every pose between the neutral one and it is
reachable on the home branch within the limits, judged by continuation: every pose along the
way is solved for all its inverse-kinematics solutions (:func:`wscli.kinematics.ik.
home_candidates`), and the path follows the one nearest where it was heading, as ``wscli
motion`` does. It is walked in coarse steps (STEP), all twelve directions in one batch, and
its end bisected to RESOLVE (1e-4 m, 0.01 deg). Where the chair is level on a design with
shared joints, a continuum of actuator sets reaches each pose and the one farthest inside the
limits is taken (:func:`wscli.kinematics.ik.home_ik`); there the motion is along the
continuum and only reachability is asked.

What stops it: an actuator limit (which, and which bound); the loss of the home branch (the
solution followed continues on another assembly mode); or the end of the solution followed
(no solution beyond, or only a jump away): a singularity, named by the smallest of the four
indicators at the last pose reached (the outer 3-RRS's type II is its fold). A DOF the chair
cannot make at all from the neutral pose with the other five held (its excursion is 0 within
the resolution) is "cannot move alone", with the rank of d(pose)/d(actuators) there.

**Combined ranges.** The extreme of each DOF (and of the tilt) over the whole reachable set:
the best of seeded random actuator sets and the box's 64 corners, polished by a compass search
inside the box (a local optimum of a smooth function over the box; the start is the best of
many), with the pose that reaches it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wscli.kinematics import continuation, ik
from wscli.kinematics.dofs import ACTUATORS, DOF_NAMES, dofs
from wscli.kinematics.jacobians import SINGULARITY_KINDS, nearest_kind, singularity, spm_jacobian
from wscli.kinematics.simulator import Simulator
from wscli.rotations import matrix_from_rpy, rpy_from_matrix

#: Coarse step of the walk and the resolution of the end, for translations [m] and
#: rotations [rad] (DOFs 0-2 and 3-5).
STEP = np.array([0.005] * 3 + [np.deg2rad(0.5)] * 3)
RESOLVE = np.array([1e-4] * 3 + [np.deg2rad(0.01)] * 3)
#: How far each DOF is looked at: 2 m, roll and pitch to 89.9 deg, yaw to 180 deg.
REACH = np.array([2.0] * 3 + list(np.deg2rad([89.9, 89.9, 180.0])))
#: The coarse step along a continuum (a level chair on a design with shared joints), where
#: each failed step costs a search along the continuum: 1 cm, 1 deg (a gap in the reachable
#: poses narrower than one step can be stepped over; elsewhere STEP).
STEP_LEVEL = np.array([0.01] * 3 + [np.deg2rad(1.0)] * 3)
#: A step is a jump (not one continuous motion) when the nearest solution is farther from the
#: extrapolation than JUMP_FACTOR times the last step's own change, and than JUMP_SHARE of an
#: actuator span.
JUMP_FACTOR = 4.0
JUMP_SHARE = 2e-3
RANDOM_SAMPLES = 100_000
COMPASS_ITERATIONS = 80
STARTS = 8  # compass searches per objective, from its best samples


@dataclass(frozen=True)
class Neutral:
    """The pose the excursions start from: o2 (3,) [m], rpy (3,) [rad] from home, R (3, 3),
    its actuators q (6,)."""

    o2: np.ndarray
    rpy: np.ndarray
    R: np.ndarray
    q: np.ndarray


class NotReachable(Exception):
    """The neutral pose (or ``--at`` point) cannot be reached."""


def neutral_pose(sim: Simulator, offset=None, rpy=None, position=None) -> Neutral:
    """The neutral pose: home, or ``position`` (absolute o2 [m]) and ``rpy`` [rad] from the home
    orientation. Raises NotReachable with the reason."""
    home = sim.home
    o2 = home.o2[0] if position is None else np.asarray(position, dtype=float)
    rpy = np.zeros(3) if rpy is None else np.asarray(rpy, dtype=float)
    R = matrix_from_rpy(rpy) @ home.R[0]
    if position is None and not rpy.any():
        return Neutral(o2, rpy, R, sim.machine.home.copy())
    sol = ik.home_ik(sim, o2[None], R)
    if sol.status[0] != ik.REACHABLE:
        raise NotReachable(f"the neutral pose is not reachable: {ik.STATUS_NAMES[sol.status[0]]}")
    return Neutral(o2, rpy, R, sol.q[0])


def poses_along(sim: Simulator, neutral: Neutral, dof: np.ndarray, u: np.ndarray):
    """Poses with DOF dof[i] moved by u[i] from the neutral pose (the other five held).
    dof (K,) int, u (K,) -> o2 (K, 3), R (K, 3, 3)."""
    x = np.tile(np.concatenate([neutral.o2, neutral.rpy]), (len(u), 1))
    x[np.arange(len(u)), dof] += u
    return x[:, :3], matrix_from_rpy(x[:, 3:]) @ sim.home.R[0]


@dataclass
class _Direction:
    dof: int
    sign: float
    step: float = 0.0
    coarse: float = 0.0  # the longest step along it
    u: float = 0.0  # last reached
    q: np.ndarray | None = None  # actuators there
    move: np.ndarray | None = None  # last step's change of q
    fail_u: float | None = None
    fail: tuple | None = None  # (status, candidate q)
    fail_prediction: np.ndarray | None = None
    done: bool = False


def _solve(sim: Simulator, o2, R, predicted=None, search: bool = True):
    """Per pose: its candidates (list of (K_i, 6)), within-limit and home-branch flags, and
    whether the pose is level (a continuum: only reachability counts). ``predicted`` (K, 6):
    where the path is heading; the continuation's Newton corrector gives the solution it
    reaches from there, inside the limits (the root search can miss solutions near a singular
    pose). Only where it does not converge, and with ``search``, is every solution searched
    for (the root search, limits not applied), to tell a limit from another mode or the end of
    the solutions."""
    m = sim.machine
    need = np.ones(len(o2), dtype=bool)
    rows, q = np.zeros(0, dtype=int), np.zeros((0, 6))
    if predicted is not None:
        qn, ok = continuation.correct(sim, predicted, o2, R)
        rows, q, need = np.flatnonzero(ok), qn[ok], ~ok
    corrected = np.ones(len(q), dtype=bool)  # reached by the corrector from the prediction
    level = ik.is_level(m, o2, R)
    # Without ``search`` only the level poses are searched: along a continuum the Newton
    # corrector follows one actuator set of it, and another may still be inside the limits.
    idx = np.flatnonzero(need & (level | search))
    if len(idx):
        r, c = ik.home_candidates(sim, o2[idx], R[idx])
        rows, q = np.concatenate([rows, idx[r]]), np.concatenate([q, c])
        corrected = np.concatenate([corrected, np.zeros(len(r), dtype=bool)])
    within, home = continuation.flags(sim, q, o2[rows], R[rows])
    order = np.argsort(rows, kind="stable")
    rows, q, within, home = rows[order], q[order], within[order], home[order]
    corrected = corrected[order]
    cut = np.searchsorted(rows, np.arange(len(o2) + 1))
    return [(q[a:b], within[a:b], home[a:b], corrected[a:b])
            for a, b in zip(cut[:-1], cut[1:], strict=True)], level


def _choose(m, options, q_prev, move, level: bool, du_share: float, fresh: bool = False):
    """("ok" | "limit" | "other mode" | "none" | "jump", q) for one pose given where the path
    was and its last change (scaled by du_share, the step's length in coarse steps); with
    ``fresh`` (no change seen yet) the corrector's solution is taken as it is (Newton from the
    last actuators converges to the solution nearest them), and any other counts as a jump
    beyond JUMP_SHARE."""
    q, within, home, corrected = options
    if not len(q):
        return "none", None
    span = m.upper - m.lower
    if level:  # a continuum: any home-branch solution within the limits will do
        ok = within & home
        if ok.any():
            k = np.flatnonzero(ok)[np.argmin(np.max(np.abs(q[ok] - q_prev) / span, axis=1))]
            return "ok", q[k]
    predicted = q_prev + move * du_share
    gap = np.max(np.abs(q - predicted) / span, axis=1)
    k = int(np.argmin(gap))
    last = float(np.max(np.abs(move) / span)) * du_share
    allowed = JUMP_SHARE if fresh else max(JUMP_SHARE * max(du_share, 1e-3), JUMP_FACTOR * last)
    if fresh and corrected[k]:
        allowed = np.inf
    if not level and gap[k] > allowed:
        return "jump", q[k]
    if not within[k]:
        return "limit", q[k]
    if not home[k]:
        return "other mode", q[k]
    return "ok", q[k]


def _continue(sim: Simulator, neutral: Neutral, directions: list[_Direction]) -> None:
    """Adaptive continuation along every direction at once: each direction tries a step
    ahead (its prediction the last step's rate of change, its correction by Newton and the
    root search); a step that succeeds is taken and the next one doubled (up to its coarse
    step), one that fails is halved, and a direction ends when its step falls below RESOLVE
    (the end is then known to RESOLVE). The first try is RESOLVE itself: a DOF the chair
    cannot make alone ends there, at 0."""
    m = sim.machine
    free = bool(ik.is_level(m, neutral.o2[None], neutral.R[None])[0])
    probe = np.array([d.sign * RESOLVE[d.dof] for d in directions])
    o2, R = poses_along(sim, neutral, np.array([d.dof for d in directions]), probe)
    level = ik.is_level(m, o2, R)
    trial = {}
    for i, d in enumerate(directions):
        d.q, d.move = neutral.q.copy(), np.zeros(6)
        d.coarse = float((STEP_LEVEL if level[i] else STEP)[d.dof])
        d.step = d.coarse
        trial[id(d)] = RESOLVE[d.dof]
    first = True
    while True:
        active = [d for d in directions if not d.done]
        if not active:
            return
        ahead = np.array([min(trial[id(d)], REACH[d.dof] - d.u) for d in active])
        u = np.array([d.u for d in active]) + ahead
        dof = np.array([d.dof for d in active])
        share = ahead / np.array([d.coarse for d in active])
        predicted = np.array([d.q + d.move * sh for d, sh in zip(active, share, strict=True)])
        o2, R = poses_along(sim, neutral, dof, np.array([d.sign for d in active]) * u)
        per_pose, level = _solve(sim, o2, R, predicted, search=False)
        for i, d in enumerate(active):
            if ahead[i] <= 0.0:  # the end of the search
                d.done = True
                continue
            history = first or not d.move.any()
            status, q = _choose(m, per_pose[i], d.q, d.move, bool(level[i]) or (free and first),
                                share[i], history)
            if status == "ok":
                d.move, d.q, d.u = (q - d.q) / share[i], q, u[i]
                trial[id(d)] = min(2.0 * ahead[i], d.coarse)
                if d.fail_u is not None and d.fail_u <= d.u * (1 + 1e-12):
                    d.fail_u = None  # the failed pose itself, retried from nearer: reached
                elif d.fail_u is not None:  # never past a failed pose without retrying it
                    trial[id(d)] = min(trial[id(d)], d.fail_u - d.u)
            else:
                d.fail_u, d.fail = u[i], (status, q)
                d.fail_prediction = predicted[i]
                if ahead[i] <= RESOLVE[d.dof] * (1 + 1e-9):
                    d.done = True
                trial[id(d)] = 0.5 * ahead[i]
        first = False
    _classify(sim, neutral, directions)


def _classify(sim: Simulator, neutral: Neutral, directions: list[_Direction]) -> None:
    """Why each direction ended: every solution of its first pose not reached (the root
    search, limits not applied), judged as a step from the last pose reached."""
    m = sim.machine
    ended = [d for d in directions if d.fail_u is not None]
    if not ended:
        return
    o2, R = poses_along(sim, neutral, np.array([d.dof for d in ended]),
                        np.array([d.sign * d.fail_u for d in ended]))
    per_pose, level = _solve(sim, o2, R, None, search=True)
    for i, d in enumerate(ended):
        share = (d.fail_u - d.u) / d.coarse
        status, q = _choose(m, per_pose[i], d.q, d.move, bool(level[i]), share,
                            not d.move.any())
        # Reached by the root search within the limits, but not by the continuation: the
        # solution followed ends (the one found is elsewhere).
        d.fail = ("jump", q) if status == "ok" else (status, q)


def _kind(sim: Simulator, q: np.ndarray, length: float) -> tuple[str, dict]:
    """The nearest kind of singularity at actuators q (6,): its name and all four indicators."""
    m = sim.machine
    fk = sim.fk(q[None])
    jac = spm_jacobian(m, q[None], fk.outer.o, fk.outer.R, fk.inner.o, fk.inner.R)
    ind = singularity(m, jac, length)
    name, _ = nearest_kind(ind, 0)
    return name, {k: float(getattr(ind, k)[0]) for k in SINGULARITY_KINDS}


def _deg_or_m(dof: int, x: float) -> float:
    return float(np.rad2deg(x)) if dof >= 3 else float(x)


def _end(sim: Simulator, d: _Direction, motions: dict, rank, length: float) -> dict:
    m = sim.machine
    unit = "deg" if d.dof >= 3 else "m"
    value = d.sign * d.u
    out = {"value": _deg_or_m(d.dof, value), "theta_deg": np.rad2deg(d.q[:3]).tolist(),
           "r": d.q[3:].tolist()}
    name = DOF_NAMES[d.dof]
    if d.fail_u is None:
        out["stopped_by"] = (f"nothing within the search ({_deg_or_m(d.dof, REACH[d.dof]):g} "
                             f"{unit})")
        return out
    status, q = d.fail
    span = m.upper - m.lower
    tol = np.maximum(2e-3 * span, 2.0 * np.abs(d.move) * RESOLVE[d.dof] / d.coarse)
    at_limit = np.flatnonzero(np.minimum(d.q - m.lower, m.upper - d.q) <= tol)
    if len(at_limit) and (d.u > 2.0 * RESOLVE[d.dof] or status == "limit"):
        status = "limit"
    elif len(at_limit) and _pushed_out(sim, d, at_limit):
        status = "limit"  # a neutral pose on a limit that this motion would cross at once
        at_limit = _pushed_out(sim, d, at_limit)
    if d.u <= 2.0 * RESOLVE[d.dof] * (1 + 1e-9) and status != "limit":
        how = {"coupled": "it comes only combined with other motions",
               "none": "no actuator motion gives any of it",
               "alone": "to first order it can, but the exact motion drifts in the other DOFs "
                        "at second order (a singular pose)"}.get(motions.get(name), "")
        out["stopped_by"] = "cannot move alone"
        out["detail"] = (f"from this pose the chair cannot {name} with the other five DOFs "
                         f"held: {how} (rank {rank} of 6 here)")
        return out
    if status == "limit":
        # The actuators at a limit at the end (within what one resolution step moves them):
        # on a continuum the best actuator set has two or more there at once.
        hit = at_limit
        if not len(hit) and q is not None:
            hit = [int(np.argmax(np.maximum(m.lower - q, q - m.upper) / span))]
        names = []
        for j in hit:
            bound = "max" if m.upper[j] - d.q[j] < d.q[j] - m.lower[j] else "min"
            lim = (m.upper if bound == "max" else m.lower)[j]
            lv = float(np.rad2deg(lim)) if j < 3 else float(lim)
            names.append((f"{ACTUATORS[j]} {bound}", f"{ACTUATORS[j]} reaches its {bound} "
                          f"{lv:g} {'deg' if j < 3 else 'm'}"))
        out["stopped_by"] = "actuator limit: " + ", ".join(n for n, _ in names)
        out["detail"] = "; ".join(t for _, t in names)
        return out
    if status == "other mode":
        out["stopped_by"] = "home branch lost"
        out["detail"] = "beyond, the solution followed lies on another assembly mode"
        return out
    if status == "none" and _turned_legs(sim, d):
        legs = ", ".join(map(str, _turned_legs(sim, d)))
        out["stopped_by"] = "not resolved"
        out["detail"] = (f"along this DOF the chair turns about the revolute axis of leg(s) "
                         f"{legs}, where the inverse kinematics has a curve of solutions that "
                         f"its root search does not follow; the excursion shown is a lower "
                         f"bound")
        return out
    kind, values = _kind(sim, d.q, length)
    out["stopped_by"] = ("the fold" if kind == "outer_direct" else
                         f"singularity: {SINGULARITY_KINDS[kind]}")
    out["detail"] = ("the solution followed ends here (" + ("no solution beyond" if status ==
                     "none" else "the nearest one beyond is a jump away") + "); indicators "
                     "at the end: " + ", ".join(f"{k} {v:.2g}" for k, v in values.items()))
    return out


def _pushed_out(sim: Simulator, d: _Direction, at_limit) -> list[int]:
    """The actuators on a limit that the motion, to first order (the least-norm actuator
    rates of the forward Jacobian at the end), drives across it."""
    from wscli.kinematics.dofs import pose_jacobian

    m = sim.machine
    J = pose_jacobian(sim, d.q)
    if not np.isfinite(J).all():
        return []
    want = np.zeros(6)
    want[d.dof] = d.sign
    rate, *_ = np.linalg.lstsq(J, want, rcond=None)
    if np.abs(J @ rate - want).max() > 1e-6:  # not a motion the chair makes to first order
        return []
    span = m.upper - m.lower
    out = []
    for j in at_limit:
        upper = m.upper[j] - d.q[j] < d.q[j] - m.lower[j]
        if (rate[j] if upper else -rate[j]) > 1e-9 * span[j]:
            out.append(int(j))
    return out


def _turned_legs(sim: Simulator, d: _Direction) -> list[int]:
    """Legs whose revolute axis the failing pose's rotation (from home) keeps: R R_j || R_j."""
    from wscli.analysis.maps import degenerate_legs

    if d.dof < 3 or d.fail_u is None:
        return []
    x = np.zeros(3)
    x[d.dof - 3] = d.sign * d.fail_u
    return degenerate_legs(matrix_from_rpy(x))


def single_dof(sim: Simulator, neutral: Neutral, length: float) -> dict:
    """The twelve excursions (six DOFs, both ways) from the neutral pose (see the module)."""
    directions = [_Direction(k, s) for k in range(6) for s in (-1.0, 1.0)]
    _continue(sim, neutral, directions)
    d0 = dofs(sim, neutral.q, length)
    motions, rank = d0.get("motions") or {}, d0.get("rank")
    out = {}
    for k, name in enumerate(DOF_NAMES):
        lo, hi = (_end(sim, d, motions, rank, length) for d in directions[2 * k:2 * k + 2])
        out[name] = {"min": lo["value"], "max": hi["value"],
                     "unit": "deg" if k >= 3 else "m",
                     "resolution": _deg_or_m(k, RESOLVE[k]),
                     "stopped_by": {"min": lo["stopped_by"], "max": hi["stopped_by"]},
                     "detail": {"min": lo.get("detail"), "max": hi.get("detail")},
                     "actuators": {"min": {"theta_deg": lo["theta_deg"], "r": lo["r"]},
                                   "max": {"theta_deg": hi["theta_deg"], "r": hi["r"]}}}
    return out


# -- combined ranges ------------------------------------------------------------------------


def _dof_values(sim: Simulator, fk) -> np.ndarray:
    """(N, 7): surge, sway, heave [m], roll, pitch, yaw, tilt [rad] from home, NaN where not
    assembled."""
    home = sim.home
    R_rel = fk.R @ home.R[0].T
    rpy = rpy_from_matrix(R_rel)
    tilt = np.arccos(np.clip(R_rel[:, 2, 2], -1.0, 1.0))
    out = np.concatenate([fk.o2 - home.o2[0], rpy, tilt[:, None]], axis=1)
    out[~fk.assembled] = np.nan
    return out


def combined(sim: Simulator, seed: int = 0, samples: int = RANDOM_SAMPLES) -> dict:
    """The extreme of each DOF and of the tilt over the reachable set (see the module)."""
    m = sim.machine
    rng = np.random.default_rng(seed)
    corners = np.array(np.meshgrid(*zip(m.lower, m.upper, strict=True), indexing="ij")
                       ).reshape(6, -1).T
    q = np.concatenate([corners, m.lower + rng.random((samples, 6)) * (m.upper - m.lower)])
    vals = _dof_values(sim, sim.fk(q, bulk=True))
    names = [*DOF_NAMES, "tilt"]
    starts, goals = [], []
    for k in range(7):
        col = vals[:, k]
        for sign in ((1.0,) if k == 6 else (-1.0, 1.0)):
            score = np.where(np.isfinite(col), sign * col, -np.inf)
            for i in np.argsort(score)[-STARTS:]:  # several starts: the basins differ
                starts.append(q[i])
                goals.append((k, sign))
    polished = _compass(sim, np.array(starts), goals)
    values = _dof_values(sim, sim.fk(polished, bulk=True))
    best, kept = [], []
    for g in range(0, len(goals), STARTS):
        k, sign = goals[g]
        v = np.where(np.isfinite(values[g:g + STARTS, k]), sign * values[g:g + STARTS, k],
                     -np.inf)
        best.append(polished[g + int(np.argmax(v))])
        kept.append(goals[g])
    out = {}
    for (k, sign), qb in zip(kept, best, strict=True):
        fk = sim.fk(qb[None], bulk=True)  # the path the search used (they differ at a fold)
        v = _dof_values(sim, fk)[0]
        entry = out.setdefault(names[k], {"unit": "deg" if k >= 3 else "m"})
        key = "max" if sign > 0 else "min"
        entry[key] = float(np.rad2deg(v[k])) if k >= 3 else float(v[k])
        entry[f"{key}_pose"] = {"o2": fk.o2[0].tolist(),
                                "rpy_deg": np.rad2deg(v[3:6]).tolist(),
                                "theta_deg": np.rad2deg(qb[:3]).tolist(), "r": qb[3:].tolist()}
    return out


def _compass(sim: Simulator, q: np.ndarray, goals) -> np.ndarray:
    """Compass search inside the box, one objective per start, all starts in one batch: try
    +-delta along each actuator, keep the best improvement, halve delta when none."""
    m = sim.machine
    span = m.upper - m.lower
    k = np.array([g[0] for g in goals])
    sign = np.array([g[1] for g in goals])
    n = len(q)

    def score(qs, rows):
        v = _dof_values(sim, sim.fk(qs, bulk=True))
        s = sign[rows] * v[np.arange(len(rows)), k[rows]]
        return np.where(np.isfinite(s), s, -np.inf)

    rows = np.arange(n)
    current = score(q, rows)
    delta = np.full(n, 0.05)
    moves = np.concatenate([np.eye(6), -np.eye(6)])
    for _ in range(COMPASS_ITERATIONS):
        trial = np.clip(q[:, None, :] + delta[:, None, None] * span * moves, m.lower, m.upper)
        s = score(trial.reshape(-1, 6), np.repeat(rows, 12)).reshape(n, 12)
        j = np.argmax(s, axis=1)
        better = s[rows, j] > current + 1e-15
        q[better] = trial[rows[better], j[better]]
        current[better] = s[rows[better], j[better]]
        delta[~better] *= 0.5
        if np.all(delta < 1e-7):
            break
    return q


def envelope(sim: Simulator, length: float, neutral: Neutral | None = None,
             seed: int = 0) -> dict:
    """The report's ``envelope`` section: single-DOF excursions from the neutral pose (home by
    default) and the combined ranges over the reachable set (see the module)."""
    neutral = neutral or neutral_pose(sim)
    d0 = dofs(sim, neutral.q, length)
    is_home = bool(np.allclose(neutral.o2, sim.home.o2[0], atol=1e-12)
                   and not np.any(neutral.rpy))
    return {
        "neutral": {"is_home": is_home, "o2": neutral.o2.tolist(),
                    "rpy_deg": np.rad2deg(neutral.rpy).tolist(),
                    "theta_deg": np.rad2deg(neutral.q[:3]).tolist(),
                    "r": neutral.q[3:].tolist(), "rank": d0.get("rank"),
                    "motions": d0.get("motions")},
        "single_dof": single_dof(sim, neutral, length),
        "combined": combined(sim, seed),
        "method": "single DOF: continuation on the home branch within the limits (Newton "
                  "corrector from the extrapolated actuators, the root search along a "
                  "continuum), ends bisected to 1e-4 m / 0.01 deg; combined: best of "
                  f"{RANDOM_SAMPLES:,} seeded actuator sets and the box corners, polished by a "
                  "compass search (a local optimum)",
    }


def with_extremes(env: dict, extremes: dict, home_o2) -> dict:
    """The combined translation ranges improved by the dense workspace's extreme points
    (exact over its sampled pairs, the fold included): each end the farther of the two, with
    where it comes from."""
    out = dict(env, combined={k: dict(v) for k, v in env["combined"].items()})
    for dof, axis, ends in (("surge", 0, ("-x", "+x")), ("sway", 1, ("-y", "+y")),
                            ("heave", 2, ("lowest", "highest"))):
        c = out["combined"][dof]
        c.setdefault("source", {"min": "compass search", "max": "compass search"})
        for key, name, sign in (("min", ends[0], -1.0), ("max", ends[1], 1.0)):
            e = extremes[name]
            value = float(e["point"][axis] - home_o2[axis])
            if sign * value > sign * c[key]:
                c[key] = value
                c[f"{key}_pose"] = {"o2": e["point"], "theta_deg": e["theta_deg"], "r": e["r"]}
                c["source"][key] = "dense workspace extreme point"
    return out
