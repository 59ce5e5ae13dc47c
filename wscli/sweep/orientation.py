"""The orientation workspace at a point: every orientation the chair takes with o2 at x, on the
home branch within the limits (DESIGN.md s.7: tilt, its azimuth, Bonev's torsion).

The orientations at x are the image of the fibre of x (:mod:`wscli.kinematics.fibre`), a 3-D
set of actuators. Parameterised by the outer cranks theta (the inner map r -> p is one to one
on the home branch: given theta, the inner platform must put o2 at x, which fixes r), its
volume in (roll, pitch, yaw) is the integral over the theta box of |det d(rpy)/d(theta)|
along the fibre, where the r that goes with theta is within its limits. A seeded Monte Carlo
estimate of that integral gives the volume and its standard error.

The polar picture's largest tilt per azimuth and the torsion range per tilt are pushed out
by least squares on the fibre from the fibre's samples (towards the azimuth with the
across-component held; in torsion with the tilt held): each drawn point is an orientation
actually reached (its actuators solve o2 = x exactly within the limits), so each curve is
reached, a lower bound on the true extreme where the push stops short.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from wscli.errors import WscliError
from wscli.kinematics import fibre
from wscli.kinematics.simulator import Simulator
from wscli.rotations import rpy_from_matrix

#: Random theta of the Monte Carlo volume, the fibre's samples kept, azimuth and tilt bins.
VOLUME_SAMPLES = 4000
AZIMUTHS = 36
TILT_BINS = 12
#: Fibre samples whose orientations all agree to this [rad] are one orientation.
SINGLE_RAD = 1e-6
#: Weight of the held component in the push residuals.
_HOLD = 30.0


class NothingReachable(WscliError):
    """No actuator set within the limits puts o2 at the point on the home branch."""

    exit_code = 1


def tilt_azimuth_torsion(R_rel: np.ndarray) -> np.ndarray:
    """(N, 3) tilt, azimuth, torsion [rad] of R_rel = Rz(a) Ry(t) Rz(-a) Rz(s) (DESIGN.md
    s.7); the torsion as atan2(R10 - R01, R00 + R11), which holds at any tilt below pi."""
    tilt = np.arccos(np.clip(R_rel[:, 2, 2], -1.0, 1.0))
    az = np.arctan2(R_rel[:, 1, 2], R_rel[:, 0, 2])
    sigma = np.arctan2(R_rel[:, 1, 0] - R_rel[:, 0, 1], R_rel[:, 0, 0] + R_rel[:, 1, 1])
    return np.column_stack([tilt, az, sigma])


def _relative(sim: Simulator, R: np.ndarray) -> np.ndarray:
    return R @ sim.home.R[0].T


def fibre_samples(sim: Simulator, x: np.ndarray, count: int, seed: int) -> np.ndarray:
    """(M, 6) actuator sets on the fibre of x: the random sets nearest to x in o2, moved
    onto it by the position-only Newton (:func:`wscli.kinematics.fibre.restore`)."""
    m = sim.machine
    rng = np.random.default_rng(seed)
    q = rng.uniform(m.lower, m.upper, (20 * count, 6))
    fk = sim.fk(q, bulk=True)
    d = np.where(fk.assembled, np.linalg.norm(fk.o2 - x, axis=1), np.inf)
    near = np.argsort(d)[:count]
    near = near[np.isfinite(d[near])]
    if not len(near):
        return np.empty((0, 6))
    q = fibre.restore(sim, q[near], np.broadcast_to(x, (len(near), 3)).copy(), steps=12)
    out = sim.fk(q, bulk=True)
    on = out.assembled & (np.linalg.norm(out.o2 - x, axis=1) < fibre.ON_FIBRE)
    return q[on]


def _solve_inner(sim: Simulator, theta: np.ndarray, x: np.ndarray, r0: np.ndarray,
                 steps: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """r (N, 3) with o2(theta, r) = x (Newton on r alone, theta held), and whether it
    converged within the r box on the home branch."""
    m = sim.machine
    q = np.concatenate([theta, r0], axis=1)
    q = fibre.restore(sim, q, np.broadcast_to(x, (len(q), 3)).copy(), steps, hold=[0, 1, 2])
    fk = sim.fk(q, bulk=True)
    ok = fk.assembled & (np.linalg.norm(fk.o2 - x, axis=1) < fibre.ON_FIBRE)
    ok &= np.all((q[:, 3:] >= m.lower[3:]) & (q[:, 3:] <= m.upper[3:]), axis=1)
    return q[:, 3:], ok


def volume_rpy(sim: Simulator, x: np.ndarray, r_start: np.ndarray, samples: int, seed: int
               ) -> tuple[float, float, int]:
    """The volume of the orientation workspace in (roll, pitch, yaw) [rad^3] and its standard
    error, by Monte Carlo over the theta box (see the module note); and the samples valid."""
    m = sim.machine
    lo, hi = m.lower[:3], m.upper[:3]
    rng = np.random.default_rng(seed)
    theta = rng.uniform(lo, hi, (samples, 3))
    # Start r from the fibre sample nearest in theta (a good guess on the same branch): a
    # k-d tree, not the (samples, starts) distance matrix, which took 1.6 s.
    _, near = cKDTree(r_start[:, :3] / (hi - lo)).query(theta / (hi - lo))
    r0 = r_start[near, 3:]
    r, ok = _solve_inner(sim, theta, x, r0)
    box = float(np.prod(hi - lo))
    jac = np.zeros((samples, 3, 3))
    idx = np.flatnonzero(ok)
    if len(idx):
        base = rpy_from_matrix(_relative(sim, sim.fk(np.concatenate(
            [theta[idx], r[idx]], axis=1), bulk=True).R))
        step = 1e-6 * (hi - lo)
        for k in range(3):
            t = theta[idx].copy()
            t[:, k] += step[k]
            rk, okk = _solve_inner(sim, t, x, r[idx], steps=4)
            moved = rpy_from_matrix(_relative(sim, sim.fk(np.concatenate([t, rk], axis=1),
                                                          bulk=True).R))
            diff = (moved - base + np.pi) % (2 * np.pi) - np.pi
            jac[idx, :, k] = diff / step[k]
            ok[idx[~okk]] = False
    value = np.where(ok, np.abs(np.linalg.det(jac)), 0.0) * box
    return float(value.mean()), float(value.std(ddof=1) / np.sqrt(samples)), int(ok.sum())


def largest_tilt(sim: Simulator, q: np.ndarray, tat: np.ndarray, x: np.ndarray,
                 azimuths: int = AZIMUTHS) -> tuple[np.ndarray, np.ndarray]:
    """Per azimuth bin, the largest tilt reached (NaN where none) [rad]: the fibre sample of
    most tilt towards each bin's centre, pushed further that way."""
    centres = (np.arange(azimuths) + 0.5) * 2 * np.pi / azimuths - np.pi
    R_home = sim.home.R[0]
    starts, dirs = [], []
    for a in centres:
        towards = np.sin(tat[:, 0]) * np.cos(tat[:, 1] - a)
        starts.append(int(np.argmax(towards)))
        dirs.append(a)
    dirs = np.asarray(dirs)

    def residual(fk, a):
        z = fk.R @ R_home[2]  # (R R_home^T)[:, 2]
        a = a[:, 0]
        along = z[:, 0] * np.cos(a) + z[:, 1] * np.sin(a)
        across = -z[:, 0] * np.sin(a) + z[:, 1] * np.cos(a)
        return np.column_stack([_HOLD * across, along - 1.0])

    qs, _, on = fibre.least_squares(sim, q[starts], np.broadcast_to(x, (len(dirs), 3)).copy(),
                                    residual, params=dirs[:, None])
    pushed = tilt_azimuth_torsion(_relative(sim, sim.fk(qs[on], bulk=True).R))
    return centres, _binned_max(np.concatenate([tat, pushed]), azimuths)


#: How far beyond a sample's torsion the push aims [rad].
_TORSION_PULL = np.deg2rad(10.0)


def torsion_extremes(sim: Simulator, q: np.ndarray, tat: np.ndarray, x: np.ndarray,
                     edges: np.ndarray) -> np.ndarray:
    """Orientations reached (tilt, azimuth, torsion) (M, 3) at the least and the most torsion
    of each tilt bin: the bin's extreme samples pushed further in torsion with the tilt held
    at the sample's."""
    R_home = sim.home.R[0]
    b = np.clip(np.searchsorted(edges, tat[:, 0], side="right") - 1, 0, len(edges) - 2)
    starts, params = [], []
    for k in range(len(edges) - 1):
        rows = np.flatnonzero(b == k)
        if not len(rows):
            continue
        for pick, sign in ((rows[np.argmin(tat[rows, 2])], -1.0),
                           (rows[np.argmax(tat[rows, 2])], 1.0)):
            starts.append(pick)
            params.append((np.sin(tat[pick, 0]), tat[pick, 2] + sign * _TORSION_PULL))
    if not starts:
        return np.empty((0, 3))
    params = np.asarray(params)

    def residual(fk, p):
        R = fk.R @ R_home.T
        tilt_sin = np.hypot(R[:, 0, 2], R[:, 1, 2])
        sigma = np.arctan2(R[:, 1, 0] - R[:, 0, 1], R[:, 0, 0] + R[:, 1, 1])
        off = (sigma - p[:, 1] + np.pi) % (2 * np.pi) - np.pi
        return np.column_stack([_HOLD * (tilt_sin - p[:, 0]), off])

    qs, _, on = fibre.least_squares(sim, q[starts],
                                    np.broadcast_to(x, (len(starts), 3)).copy(), residual,
                                    params=params)
    return tilt_azimuth_torsion(_relative(sim, sim.fk(qs[on], bulk=True).R))


def _binned_max(tat: np.ndarray, azimuths: int) -> np.ndarray:
    b = np.floor((tat[:, 1] + np.pi) / (2 * np.pi) * azimuths).astype(int) % azimuths
    out = np.full(azimuths, -np.inf)
    np.maximum.at(out, b, tat[:, 0])
    return np.where(np.isfinite(out), out, np.nan)


@dataclass
class OrientationWorkspace:
    """The orientations reached at one point (see the module note)."""

    at: np.ndarray
    samples: int
    volume_rad3: float
    volume_error_rad3: float
    azimuth: np.ndarray  # (A,) bin centres [rad]
    max_tilt: np.ndarray  # (A,) [rad], NaN where none
    tilt_bins: np.ndarray  # (T + 1,) edges [rad]
    torsion_min: np.ndarray  # (T,) [rad], NaN where none
    torsion_max: np.ndarray
    tilt_range: tuple[float, float]
    torsion_range: tuple[float, float]
    rpy_min: np.ndarray
    rpy_max: np.ndarray

    @property
    def single(self) -> bool:
        """Whether every fibre sample has the same orientation (to :data:`SINGLE_RAD`): the
        fibre is a continuum of actuator sets for one pose, as at a level chair on the z
        axis of a design with E2 = e1."""
        return bool(np.max(self.rpy_max - self.rpy_min) < SINGLE_RAD)

    def as_dict(self) -> dict:
        deg = np.rad2deg
        k = 0.0 if self.single else (180.0 / np.pi) ** 3
        return {
            "at_m": [float(v) for v in self.at],
            "fibre_samples": self.samples,
            "single_orientation": self.single,
            "volume_deg3": self.volume_rad3 * k,
            "volume_error_deg3": self.volume_error_rad3 * k,
            "tilt_deg": [float(deg(v)) for v in self.tilt_range],
            "torsion_deg": [float(deg(v)) for v in self.torsion_range],
            "rpy_min_deg": [float(v) for v in deg(self.rpy_min)],
            "rpy_max_deg": [float(v) for v in deg(self.rpy_max)],
            "largest_tilt_by_azimuth": {
                "azimuth_deg": [float(v) for v in deg(self.azimuth)],
                "tilt_deg": [None if np.isnan(v) else float(v) for v in deg(self.max_tilt)]},
            "torsion_by_tilt": {  # sampled, then pushed in torsion
                "tilt_deg": [float(v) for v in deg(0.5 * (self.tilt_bins[1:]
                                                         + self.tilt_bins[:-1]))],
                "min_deg": [None if np.isnan(v) else float(v) for v in deg(self.torsion_min)],
                "max_deg": [None if np.isnan(v) else float(v) for v in deg(self.torsion_max)]},
            "note": ("orientations at o2 = at_m on the home branch within the limits: the "
                     "volume in (roll, pitch, yaw) by Monte Carlo over the theta box "
                     "(standard error); the largest tilt per azimuth and the torsion range "
                     "per tilt are orientations reached (sampled on the fibre, then pushed "
                     "out by least squares), lower bounds on the true extremes"),
        }


def orientation_workspace(sim: Simulator, x, seed: int = 0, samples: int = VOLUME_SAMPLES,
                          fibre_count: int = 2000) -> OrientationWorkspace:
    """The orientation workspace at x (3,) [m]."""
    x = np.asarray(x, dtype=float)
    q = fibre_samples(sim, x, fibre_count, seed)
    if not len(q):
        raise NothingReachable(
            f"no actuator set within the limits puts o2 at ({x[0]:g}, {x[1]:g}, {x[2]:g}) m "
            f"on the home branch: the point is outside the workspace")
    fk = sim.fk(q, bulk=True)
    tat = tilt_azimuth_torsion(_relative(sim, fk.R))
    rpy = rpy_from_matrix(_relative(sim, fk.R))
    vol, err, _ = volume_rpy(sim, x, q, samples, seed)
    az, max_tilt = largest_tilt(sim, q, tat, x)
    edges = np.linspace(0.0, max(float(np.nanmax(max_tilt)), float(tat[:, 0].max())) + 1e-9,
                        TILT_BINS + 1)
    tat = np.concatenate([tat, torsion_extremes(sim, q, tat, x, edges)])
    b = np.clip(np.searchsorted(edges, tat[:, 0], side="right") - 1, 0, TILT_BINS - 1)
    tmin, tmax = np.full(TILT_BINS, np.inf), np.full(TILT_BINS, -np.inf)
    np.minimum.at(tmin, b, tat[:, 2])
    np.maximum.at(tmax, b, tat[:, 2])
    return OrientationWorkspace(
        x, int(len(q)), vol, err, az, max_tilt, edges,
        np.where(np.isfinite(tmin), tmin, np.nan), np.where(np.isfinite(tmax), tmax, np.nan),
        (float(tat[:, 0].min()), float(max(tat[:, 0].max(), np.nanmax(max_tilt)))),
        (float(tat[:, 2].min()), float(tat[:, 2].max())), rpy.min(axis=0), rpy.max(axis=0))
