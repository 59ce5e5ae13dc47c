"""``wscli motion``: the actuators' positions, rates, accelerations, efforts and power along a
trajectory of the chair (paper Sections 4-6 and 8), watched for where the machine cannot follow.

**Following the home branch.** Every step's pose is solved for all of its inverse-kinematics
solutions (:func:`wscli.kinematics.ik.home_candidates`, limits not applied). The start takes the
home-branch solution within the limits nearest home, as ``wscli ik``; each later step takes the
solution nearest the linear extrapolation of the two before, so the path never jumps between
solutions while the one it follows exists.

**Watching the path.** The motion is feasible up to the first step where one of these holds,
and that step and all after it are marked infeasible (NaN in the CSV), never computed as if
nothing happened:

* the followed solution leaves the actuator limits (which actuator, its value; the crossing
  time interpolated between the two steps);
* 1/kappa of the dimensionless inverse Jacobian (as the singularity maps) falls below the
  threshold (default 1e-3), with the nearest kind of singularity named;
* the home branch is lost: the followed solution is on another assembly mode (forward
  kinematics on the home branch does not give back the pose), or the nearest solution is a
  jump away from the extrapolation (the one followed has ended);
* the pose has no solution at all (beyond the legs' reach).

The rates (Eq. 32), accelerations (Eq. 33-38) and efforts (Eq. 51b) are then computed at the
feasible steps at once (:mod:`wscli.kinematics.rates`, :mod:`wscli.dynamics`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from wscli.dynamics import Bodies, inverse_dynamics
from wscli.kinematics import continuation
from wscli.kinematics.dofs import ACTUATORS
from wscli.kinematics.jacobians import (
    SINGULARITY_KINDS,
    conditioning,
    nearest_kind,
    singularity,
)
from wscli.kinematics.rates import Configuration, accelerations
from wscli.kinematics.simulator import Simulator
from wscli.rotations import euler_xyx_from_matrix, rpy_from_matrix
from wscli.trajectory import Trajectory

#: Default 1/kappa below which the path counts as singular.
KAPPA_MIN = 1e-3
#: A step whose nearest solution lies farther than this from the extrapolation of the two
#: before (in shares of each actuator's span, largest over actuators), and farther than
#: JUMP_FACTOR times the last step's own motion, is a jump to another solution.
JUMP_SHARE = 1e-3
JUMP_FACTOR = 4.0
@dataclass
class Stop:
    """Why the path stops being feasible at step ``step`` (the first infeasible one)."""

    step: int
    what: str  # "actuator limit", "singularity", "home branch lost", "unreachable"
    detail: str  # one plain sentence
    actuator: str | None = None
    value: float | None = None  # the actuator's value at ``step`` (deg or m)
    limit: float | None = None
    unit: str | None = None
    crossing_s: float | None = None
    extra: dict = field(default_factory=dict)

    def as_dict(self, t: np.ndarray) -> dict:
        out = {"what": self.what, "detail": self.detail, "at_step": self.step,
               "at_s": float(t[self.step])}
        for k in ("actuator", "value", "limit", "unit", "crossing_s"):
            if getattr(self, k) is not None:
                out[k] = getattr(self, k)
        out.update(self.extra)
        return out


class StartNotReachable(Exception):
    """The trajectory's first pose has no home-branch solution within the limits."""


def _scaled(m):
    return m.upper - m.lower


def _value(j: int, q: float) -> tuple[float, str]:
    return (float(np.rad2deg(q)), "deg") if j < 3 else (float(q), "m")


def _start_reason(m, q, within, home) -> str:
    if not len(q):
        return "no inverse-kinematics solution (beyond the legs' reach)"
    if not within.any():
        span = _scaled(m)
        excess = np.maximum(m.lower - q, q - m.upper) / span
        k = int(np.argmin(excess.max(axis=1)))
        j = int(np.argmax(excess[k]))
        v, unit = _value(j, q[k, j])
        lim, _ = _value(j, m.lower[j] if q[k, j] < m.lower[j] else m.upper[j])
        return (f"beyond the actuator limits (the nearest solution needs {ACTUATORS[j]} = "
                f"{v:.4g} {unit}, limit {lim:.4g} {unit})")
    return "reachable within the limits only on another assembly mode, not the home branch"


def follow(sim: Simulator, traj: Trajectory) -> tuple[np.ndarray, Stop | None]:
    """Actuators along the path on the home branch: q (K, 6), NaN from the first step that
    cannot be followed, and the :class:`Stop` there (None if the whole path is followed).

    Raises StartNotReachable (with the reason) when the first pose cannot be reached."""
    m = sim.machine
    K = len(traj.t)
    rows, cand, within, home = continuation.classified(sim, traj.o2, traj.R)
    starts = np.searchsorted(rows, np.arange(K + 1))
    span = _scaled(m)
    q = np.full((K, 6), np.nan)
    first = slice(starts[0], starts[1])
    ok0 = within[first] & home[first]
    if ok0.any():
        c0 = cand[first][ok0]
        q[0] = c0[np.argmin(np.max(np.abs(c0 - m.home) / span, axis=1))]
    else:  # the root search can miss solutions near a singular pose: continue from home
        qn = _corrected(sim, traj, 0, m.home)
        if qn is None:
            raise StartNotReachable(_start_reason(m, cand[first], within[first], home[first]))
        q[0] = qn
    stop = None
    for k in range(1, K):
        here = slice(starts[k], starts[k + 1])
        options = cand[here]
        last_move = (q[k - 1] - q[k - 2]) if k >= 2 else np.zeros(6)
        # Where the root search offers nothing usable near the path, the continuation's
        # Newton corrector from the extrapolation (as wscli envelope) decides first.
        usable = within[here] & home[here]
        if len(options):
            gap = np.max(np.abs(options - (q[k - 1] + last_move)) / span, axis=1)
            near = usable & (gap <= max(JUMP_SHARE, JUMP_FACTOR * float(
                np.max(np.abs(last_move) / span))))
        else:
            near = usable
        if not near.any():
            qn = _corrected(sim, traj, k, q[k - 1] + last_move)
            if qn is not None and np.max(np.abs(qn - q[k - 1] - last_move) / span) <= max(
                    JUMP_SHARE, JUMP_FACTOR * float(np.max(np.abs(last_move) / span))):
                q[k] = qn
                continue
        if not len(options):
            stop = Stop(k, "unreachable", "the pose has no inverse-kinematics solution: it is "
                        "beyond the legs' reach")
            break
        predicted = q[k - 1] + last_move
        gap = np.max(np.abs(options - predicted) / span, axis=1)
        best = int(np.argmin(gap))
        step_move = float(np.max(np.abs(last_move) / span))
        if gap[best] > max(JUMP_SHARE, JUMP_FACTOR * step_move) and k >= 2:
            stop = Stop(k, "home branch lost", "the solution followed ends here (the nearest "
                        f"solution is {gap[best]:.3g} of an actuator span away from where the "
                        "path was heading): a fold or a singularity between the two steps")
            break
        chosen = options[best]
        if not within[here][best]:
            stop = _limit_stop(m, k, traj.t, q[k - 1], chosen)
            break
        if not home[here][best]:
            stop = Stop(k, "home branch lost", "the solution followed is on another assembly "
                        "mode here: forward kinematics on the home branch does not give back "
                        "the pose")
            break
        q[k] = chosen
    return q, stop


def _corrected(sim: Simulator, traj: Trajectory, k: int, predicted: np.ndarray):
    """Step k's actuators by the envelope's Newton corrector from ``predicted`` (inside the
    limits, on the home branch), or None where it does not converge."""
    qn, ok = continuation.correct(sim, predicted[None], traj.o2[k:k + 1], traj.R[k:k + 1])
    return qn[0] if ok[0] else None


def _limit_stop(m, k, t, before, after) -> Stop:
    """The actuator that leaves its limits between steps k-1 and k, and when (linear)."""
    span = _scaled(m)
    excess = np.maximum(m.lower - after, after - m.upper) / span
    j = int(np.argmax(excess))
    upper = after[j] > m.upper[j]
    lim = m.upper[j] if upper else m.lower[j]
    frac = (lim - before[j]) / (after[j] - before[j]) if after[j] != before[j] else 1.0
    crossing = float(t[k - 1] + np.clip(frac, 0.0, 1.0) * (t[k] - t[k - 1]))
    v, unit = _value(j, after[j])
    lv, _ = _value(j, lim)
    return Stop(k, "actuator limit", f"{ACTUATORS[j]} reaches its {'upper' if upper else 'lower'}"
                f" limit {lv:.4g} {unit} at about {crossing:.4g} s", ACTUATORS[j], v, lv, unit,
                crossing, {"bound": "max" if upper else "min"})


@dataclass
class MotionResult:
    """Everything ``wscli motion`` writes: per-step columns and the feasibility."""

    traj: Trajectory
    feasible: np.ndarray  # (K,) bool
    stop: Stop | None
    columns: dict[str, np.ndarray]  # name (with unit) -> (K,), NaN where infeasible
    kappa_min: float
    has_dynamics: bool
    limits: dict

    @property
    def feasible_until_s(self) -> float | None:
        idx = np.flatnonzero(self.feasible)
        return float(self.traj.t[idx[-1]]) if idx.size else None


def run(sim: Simulator, traj: Trajectory, bodies: Bodies | None, length: float,
        kappa_min: float = KAPPA_MIN) -> MotionResult:
    """Follow the path, then rates, accelerations, efforts and power at its feasible steps."""
    m = sim.machine
    K = len(traj.t)
    q, stop = follow(sim, traj)
    n = stop.step if stop else K
    fk = sim.fk(q[:n], bulk=True)
    config = Configuration.of(m, q[:n], fk)
    inv_kappa = conditioning(m, config.jac, length)
    ind = singularity(m, config.jac, length)
    low = np.flatnonzero(~(inv_kappa >= kappa_min))
    if low.size:
        k = int(low[0])
        name, value = nearest_kind(ind, k)
        stop = Stop(k, "singularity", f"1/kappa = {inv_kappa[k]:.3g} falls below "
                    f"{kappa_min:g}; nearest singularity: {SINGULARITY_KINDS[name]}", extra={
                        "inverse_condition": float(inv_kappa[k]), "kind": name,
                        "indicator": value})
        n = k
    config = config.take(slice(0, n))
    tw, acc = traj.twist[:n], traj.acceleration[:n]
    if bodies is not None:
        dyn = inverse_dynamics(m, bodies, config, tw, acc, traj.workload)
        vel, accel, Q = dyn.velocity, dyn.acceleration, dyn.efforts
    else:
        vel, accel = accelerations(m, config, tw, acc)
        Q = None
    # A jump that the extrapolation let through shows as a step the rates cannot explain:
    # the cubic Hermite rule dq = dt/2 (qd_0 + qd_1) + dt^2/12 (qdd_0 - qdd_1), exact to
    # O(dt^5), so a coarse step of a smooth path is not mistaken for one.
    if n >= 2:
        dq = np.diff(q[:n], axis=0)
        dt = np.diff(traj.t[:n])[:, None]
        qd, qdd = vel.qdot, accel.qdot
        hermite = 0.5 * dt * (qd[1:] + qd[:-1]) + dt ** 2 / 12.0 * (qdd[:-1] - qdd[1:])
        bad = np.flatnonzero(np.max(np.abs(dq - hermite) / _scaled(m), axis=1) > JUMP_SHARE)
        if bad.size:
            k = int(bad[0]) + 1
            stop = Stop(k, "home branch lost", "the actuators jump between two steps by more "
                        "than their rates explain: the path crossed to another solution")
            n = k
    feasible = np.zeros(K, dtype=bool)
    feasible[:n] = True
    cols = _columns(traj, q, vel, accel, Q, inv_kappa, n, feasible)
    limits = {"theta_deg": np.rad2deg(np.stack(m.theta_limits, axis=1)).tolist(),
              "r_m": np.stack(m.r_limits, axis=1).tolist()}
    return MotionResult(traj, feasible, stop, cols, kappa_min, bodies is not None, limits)


def _columns(traj, q, vel, accel, Q, inv_kappa, n, feasible) -> dict[str, np.ndarray]:
    K = len(traj.t)

    def full(x):
        out = np.full((K,) + np.shape(x)[1:], np.nan)
        out[:n] = x[:n]
        return out

    cols = {"t_s": traj.t, "feasible": feasible.astype(float)}
    rpy = np.rad2deg(rpy_from_matrix(traj.R))
    xyx = np.rad2deg(euler_xyx_from_matrix(traj.R))
    for i, a in enumerate("xyz"):
        cols[f"{a}_m"] = traj.o2[:, i]
    for i, a in enumerate(("roll", "pitch", "yaw")):
        cols[f"{a}_deg"] = rpy[:, i]
    for i, a in enumerate(("alpha", "beta", "lambda")):
        cols[f"xyx_{a}_deg"] = xyx[:, i]
    for i, a in enumerate("xyz"):
        cols[f"v{a}_m_s"] = traj.twist[:, i]
    for i, a in enumerate("xyz"):
        cols[f"w{a}_deg_s"] = np.rad2deg(traj.twist[:, 3 + i])
    for i, a in enumerate("xyz"):
        cols[f"a{a}_m_s2"] = traj.acceleration[:, i]
    for i, a in enumerate("xyz"):
        cols[f"eps{a}_deg_s2"] = np.rad2deg(traj.acceleration[:, 3 + i])
    qf, qd, qdd = full(q), full(vel.qdot), full(accel.qdot)
    for j in range(3):
        cols[f"theta_{j + 1}_deg"] = np.rad2deg(qf[:, j])
    for j in range(3):
        cols[f"r_{j + 1}_m"] = qf[:, 3 + j]
    for j in range(3):
        cols[f"theta_dot_{j + 1}_deg_s"] = np.rad2deg(qd[:, j])
    for j in range(3):
        cols[f"r_dot_{j + 1}_m_s"] = qd[:, 3 + j]
    for j in range(3):
        cols[f"theta_ddot_{j + 1}_deg_s2"] = np.rad2deg(qdd[:, j])
    for j in range(3):
        cols[f"r_ddot_{j + 1}_m_s2"] = qdd[:, 3 + j]
    if Q is not None:
        Qf = full(Q)
        P = Qf * qd
        for j in range(3):
            cols[f"torque_{j + 1}_Nm"] = Qf[:, j]
        for j in range(3):
            cols[f"force_{j + 1}_N"] = Qf[:, 3 + j]
        for j in range(3):
            cols[f"power_theta_{j + 1}_W"] = P[:, j]
        for j in range(3):
            cols[f"power_r_{j + 1}_W"] = P[:, 3 + j]
    cols["inverse_condition"] = full(inv_kappa)
    return cols


def summary(res: MotionResult) -> dict:
    """motion.json: the feasibility and, per column, the peak |value| (with its time), the
    range and the RMS over the feasible steps."""
    t = res.traj.t
    f = res.feasible
    stats = {}
    for name, x in res.columns.items():
        if name in ("t_s", "feasible"):
            continue
        v = x[f]
        if not v.size or not np.isfinite(v).any():
            stats[name] = None
            continue
        k = int(np.nanargmax(np.abs(v)))
        stats[name] = {"peak": float(np.abs(v[k])), "peak_at_s": float(t[f][k]),
                       "min": float(np.nanmin(v)), "max": float(np.nanmax(v)),
                       "rms": float(np.sqrt(np.nanmean(v ** 2)))}
    return {
        "trajectory": res.traj.source,
        "form": res.traj.form,
        "steps": int(len(t)),
        "step_s": float(t[1] - t[0]) if len(t) > 1 else 0.0,
        "duration_s": float(t[-1] - t[0]),
        "feasible": bool(f.all()),
        "feasible_until_s": res.feasible_until_s,
        "feasible_steps": int(f.sum()),
        "stopped_by": res.stop.as_dict(t) if res.stop else None,
        "inverse_condition_threshold": res.kappa_min,
        "limits": res.limits,
        "workload": {"force_N": res.traj.workload[:3].tolist(),
                     "torque_Nm": res.traj.workload[3:].tolist()},
        "efforts": ("computed" if res.has_dynamics else
                    "not computed: the design has no dynamics section (masses)"),
        "columns": stats,
    }


def csv_bytes(columns: dict[str, np.ndarray]) -> bytes:
    """motion.csv: a header of column names (with units), one row per step; infeasible steps
    keep their pose and time and have nan in every actuator column."""
    names = list(columns)
    data = np.stack([np.asarray(columns[n], dtype=float) for n in names], axis=1)
    lines = [",".join(names)]
    fmt = ",".join(["%.9g"] * len(names))
    lines += [fmt % tuple(row) for row in data]
    return ("\n".join(lines) + "\n").encode()
