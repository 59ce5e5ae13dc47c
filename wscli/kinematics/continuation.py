"""Following the home branch from pose to pose: the corrector a continuation uses, and every
solution of a batch of poses classified, shared by ``wscli motion`` and ``wscli envelope``.

The root search (:func:`wscli.kinematics.ik.home_candidates`) finds every solution of a pose
from nothing, but can miss the ones next to a singular pose (near-double roots). A
continuation knows where it was: :func:`correct` takes the actuators it predicts and brings
them onto the pose by Gauss-Newton on the home branch's forward kinematics.
"""

from __future__ import annotations

import numpy as np

from wscli.kinematics import ik
from wscli.kinematics.simulator import Simulator
from wscli.rotations import vee
from wscli.tolerances import TOL

#: Newton corrections of the continuation, and the pose residual [m, rad] it must reach.
NEWTON_STEPS = 8
NEWTON_TOL = 1e-11
_FD = 1e-7  # actuator step of the forward Jacobian's central differences [rad, m]


def pose_error(fk, o2, R) -> np.ndarray:
    """(K, 6) error of FK poses against target poses: position [m], then the spatial
    rotation vector of R fk.R^T [rad], small-angle."""
    return np.concatenate([o2 - fk.o2, vee(R @ np.swapaxes(fk.R, 1, 2))], axis=1)


def correct(sim: Simulator, q: np.ndarray, o2: np.ndarray, R: np.ndarray):
    """Continuation's corrector: from the predictions q (K, 6), Gauss-Newton on the home
    branch's forward kinematics towards the poses (least-norm steps through the
    central-difference forward Jacobian, so a singular neutral pose is no obstacle), kept
    inside the actuator box. returns q (K, 6) and converged (K,)."""
    m = sim.machine
    lo, hi = m.lower, m.upper  # inside the box: a solution beyond it is a limit anyway, and
    q = np.clip(np.array(q, dtype=float), lo, hi)  # FK beyond it takes the slow path
    K = len(q)
    done = np.zeros(K, dtype=bool)
    eye = np.eye(6)
    for _ in range(NEWTON_STEPS):
        fk = sim.fk(q, bulk=True)
        err = pose_error(fk, o2, R)
        ok = fk.assembled & np.isfinite(err).all(axis=1)
        done = ok & (np.abs(err).max(axis=1) < NEWTON_TOL)
        todo = np.flatnonzero(ok & ~done)
        if not len(todo):
            break
        up = np.minimum(q[todo, None, :] + _FD * eye, hi)  # one-sided at a bound
        down = np.maximum(q[todo, None, :] - _FD * eye, lo)
        h = (up - down)[:, np.arange(6), np.arange(6)]  # (k, 6)
        trial = sim.fk_moves(np.concatenate([up, down], axis=1))
        P = np.concatenate([trial.o2, vee(trial.R.reshape(-1, 3, 3) @ np.repeat(
            np.swapaxes(fk.R[todo], 1, 2), 12, axis=0))], axis=1).reshape(len(todo), 12, 6)
        Jf = np.swapaxes((P[:, :6] - P[:, 6:]) / h[..., None], 1, 2)  # (k, 6 pose, 6 q)
        good = np.isfinite(Jf).all(axis=(1, 2))
        step = np.zeros((len(todo), 6))
        step[good] = np.einsum("kij,kj->ki", np.linalg.pinv(Jf[good], rcond=1e-9),
                               err[todo][good])
        q[todo] = np.clip(q[todo] + step, lo, hi)
        q[todo[~good]] = np.nan
        if np.isnan(q).any():
            bad = np.isnan(q).any(axis=1)
            q[bad] = lo  # parked; never converged
    return q, done


def classified(sim: Simulator, o2: np.ndarray, R: np.ndarray):
    """Every solution of N poses (limits not applied), sorted by pose: rows (K,), q (K, 6),
    within the limits (K,), on the home branch (K,) (checked where forward kinematics tracks
    it: within the box and BRANCH_MARGIN_CELLS atlas cells beyond)."""
    rows, q = [], []
    for s in range(0, len(o2), CHUNK):
        r, c = ik.home_candidates(sim, o2[s:s + CHUNK], R[s:s + CHUNK])
        rows.append(r + s)
        q.append(c)
    rows, q = np.concatenate(rows), np.concatenate(q)
    order = np.argsort(rows, kind="stable")
    rows, q = rows[order], q[order]
    return (rows, q, *flags(sim, q, o2[rows], R[rows]))


def flags(sim: Simulator, q: np.ndarray, o2: np.ndarray, R: np.ndarray):
    """(within the limits, on the home branch) of solutions q (K, 6) of the poses o2, R."""
    m = sim.machine
    within = np.all((q >= m.lower - TOL.limit_slack) & (q <= m.upper + TOL.limit_slack), 1)
    margin = ik.BRANCH_MARGIN_CELLS * (m.upper - m.lower) / (TOL.atlas_nodes - 1)
    near = np.all((q >= m.lower - margin) & (q <= m.upper + margin), axis=1)
    home = np.zeros(len(q), dtype=bool)
    home[near] = ik.on_home_branch(sim, q[near], o2[near], R[near])
    return within, home


CHUNK = 4096  # poses per root search (its work arrays stay near 12 MB)
