"""Singularity maps: task space at constant terminal orientation, and the outer actuator box.

**Task space.** For a fixed terminal orientation R0 the constant-orientation workspace is the
set of o2 with a home-branch inverse-kinematics solution within the limits (Eq. 7-15). It is
found in two steps. Random actuator sets near R0 are first pulled onto R0 exactly by Newton
steps on the orientation alone (least-norm, through the forward Jacobian J^-1 of Eq. 32), which
gives points of the set and its extent. Slices through that extent are then solved point by
point by :func:`wscli.kinematics.ik.home_ik`. Points without a solution keep their status
(no solution, beyond the limits, another assembly mode only) and are never shown as zero.

**Local conditioning index.** 1/kappa of the inverse Jacobian J (Eq. 32, qdot = J t2) made
dimensionless: the crank rates are scaled by the crank length d1 (so every actuator rate is
the speed of a point, in m/s) and the angular velocity by the characteristic length L (so
omega L is the speed a rotation gives a point at distance L). The default L is the chair's
joint radius e2. Where the split of the terminal twist does not exist (K singular), J does
not either and 1/kappa is 0. Its mean over the constant-orientation workspace is the global
conditioning index (Gosselin and Angeles).

**Indicators** (each zero exactly at its singularity, :func:`wscli.kinematics.jacobians.
singularity`): type I, an RRS leg stretched or folded; type II, a mechanism's constraint
Jacobian Phi_x singular (the worse of the two mechanisms); coupling, the split matrix K.

**Actuator space.** Slices of the outer theta box at fixed theta_3: where the 3-RRS assembles
on the home branch and the 1/kappa of its Phi_x, which falls to 0 at the fold that cuts the
box.

**The level chair is degenerate on designs with E2 = e1.** With R0 = I every inner revolute
plane is parallel to its outer leg plane, and o2 can only lie on the z axis (a line, no
volume; there both mechanisms trade vertical motion, a continuum of solutions). The same holds
for one leg when R0 turns about that leg's axis R_j: the set is then flat. Such orientations are
reported as degenerate and not mapped; the default orientation is a 10 deg pitch. Where the
inner base joints A_2j are not the outer platform joints (E2 != e1, an offset or twisted inner
base) the argument does not hold and every orientation is mapped; a level chair is still
reached by a continuum of actuator sets, and each map point takes the one of them farthest
inside the limits (:func:`wscli.kinematics.ik.home_ik`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from wscli.geometry import AXES, RADIAL
from wscli.kinematics import ik
from wscli.kinematics.jacobians import (
    condition_below,
    conditioning,
    inverse_conditioning,
    leg_indicator,
    outer_jacobians,
    singularity,
    spm_jacobian,
)
from wscli.kinematics.mechanisms import elbow_points
from wscli.kinematics.simulator import Simulator
from wscli.rotations import matrix_from_euler_xyx, rotation_angle, rotation_vector

#: Random actuator sets drawn to find the constant-orientation workspace, and how many of the
#: nearest in orientation are pulled onto it.
SEED_SAMPLES = 200_000
SEED_KEEP = 3000
_NEWTON_STEPS = 12
#: Orientation residual [rad] below which a pulled sample is on the constant-orientation set.
ON_ORIENTATION = 1e-10
#: Below this |sin| of the angle between R0 R_j and R_j, leg j's planes count as parallel.
DEGENERATE_SIN = 1e-3
#: Indicator names, in the order they are stored.
INDICATORS = ("conditioning", "type_1", "type_2", "coupling")
INDICATOR_TITLES = {
    "conditioning": "local conditioning index 1/kappa of J",
    "type_1": "type I (inverse): RRS leg stretched/folded",
    "type_2": "type II (direct): worse of the two mechanisms",
    "coupling": "coupling: split of the terminal twist (K)",
}


def degenerate_legs(R0: np.ndarray) -> list[int]:
    """Legs j (1-based) whose inner revolute plane is parallel to their outer leg plane at the
    terminal orientation R0 (R0 R_j parallel to R_j); see the module note."""
    turned = AXES @ R0.T
    sin = np.linalg.norm(np.cross(AXES, turned), axis=1)
    return [j + 1 for j in np.flatnonzero(sin < DEGENERATE_SIN)]


def indicators(sim: Simulator, q: np.ndarray, fk, length: float) -> dict[str, np.ndarray]:
    """All indicators of :data:`INDICATORS` at N assembled actuator sets with their FK."""
    m = sim.machine
    jac = spm_jacobian(m, q, fk.outer.o, fk.outer.R, fk.inner.o, fk.inner.R)
    ind = singularity(m, jac, length)
    return {
        "conditioning": conditioning(m, jac, length),
        "type_1": ind.outer_inverse,
        "type_2": np.minimum(ind.outer_direct, ind.inner_direct),
        "coupling": ind.coupling,
    }


def orientation_points(sim: Simulator, R0: np.ndarray, seed: int = 0,
                       samples: int = SEED_SAMPLES, keep: int = SEED_KEEP) -> np.ndarray:
    """Points o2 (M, 3) of the constant-orientation workspace at R0: the ``keep`` random
    actuator sets nearest to R0 in orientation, pulled onto R0 by least-norm Newton steps
    dq = pinv(J^-1 [omega rows]) log(R0 R^T), kept if they converge inside the box.

    R0 is rounded to 1e-12 first, and the result kept in ``sim.memo`` (read-only) for that
    R0 and the same arguments: the maps, the loads and the orientations stage ask for the
    same orientation by default, built by different products that differ by 1e-16, and
    stages run side by side, so the points must not depend on which asks first. A point
    pulled onto R0 to :data:`ON_ORIENTATION` does not tell the two apart."""
    R0 = np.round(np.asarray(R0, float), 12) + 0.0

    def compute() -> np.ndarray:
        pts = _orientation_points(sim, R0, seed, samples, keep)
        pts.setflags(write=False)
        return pts

    return sim.memo.get(("orientation points", tuple(R0.ravel()), seed, samples, keep),
                        compute)


def _orientation_points(sim: Simulator, R0: np.ndarray, seed: int, samples: int, keep: int
                        ) -> np.ndarray:
    m = sim.machine
    rng = np.random.default_rng(seed)
    q = m.lower + rng.random((samples, 6)) * (m.upper - m.lower)
    fk = sim.fk(q, bulk=True)
    angle = np.full(samples, np.inf)
    angle[fk.assembled] = rotation_angle(R0.T @ fk.R[fk.assembled])
    q = q[np.argsort(angle)[:min(keep, int(np.isfinite(angle).sum()))]]
    for _ in range(_NEWTON_STEPS):
        fk = sim.fk(q, bulk=True)
        a = fk.assembled
        q = q[a]
        if not len(q):
            break
        jac = spm_jacobian(m, q, fk.outer.o[a], fk.outer.R[a], fk.inner.o[a], fk.inner.R[a])
        ok = np.isfinite(jac.J).all(axis=(1, 2))
        ok[ok] = condition_below(jac.J[ok], 1e12)
        q, fk_R, J = q[ok], fk.R[a][ok], jac.J[ok]
        err = rotation_vector(R0 @ np.swapaxes(fk_R, 1, 2))  # spatial angular error
        forward = np.linalg.inv(J)[:, 3:, :]  # omega = forward qdot
        q = q + np.einsum("nij,nj->ni", np.linalg.pinv(forward), err)
        q = q[np.all((q >= m.lower) & (q <= m.upper), axis=1)]
    if not len(q):
        return np.empty((0, 3))
    fk = sim.fk(q, bulk=True)
    err = np.full(len(q), np.inf)
    err[fk.assembled] = np.linalg.norm(
        rotation_vector(R0 @ np.swapaxes(fk.R[fk.assembled], 1, 2)), axis=1)
    return fk.o2[err < ON_ORIENTATION]


@dataclass(frozen=True)
class Slice:
    """One planar map. ``plane`` is "z", "x" or "y" (the fixed coordinate, at ``at`` [m]);
    u, v : (nu,), (nv,) grid coordinates [m] along the other two axes (x, y; y, z; x, z);
    status : (nu, nv) int (ik status codes); values : indicator name -> (nu, nv), NaN where
    status is not REACHABLE."""

    plane: str
    at: float
    u: np.ndarray
    v: np.ndarray
    status: np.ndarray
    values: dict[str, np.ndarray]


_FREE = {"z": (0, 1), "x": (1, 2), "y": (0, 2)}
_FIXED = {"z": 2, "x": 0, "y": 1}


def _solve(sim, points, R0, length, keep: dict | None = None):
    """Status (N,) and indicator values (N,) of each point at orientation R0 (and, into
    ``keep``, the IK solution)."""
    sol = ik.home_ik(sim, points, R0)
    if keep is not None:
        keep["q"], keep["status"] = sol.q, sol.status
    reach = sol.status == ik.REACHABLE
    values = {k: np.full(len(points), np.nan) for k in INDICATORS}
    if reach.any():
        q = sol.q[reach]
        fk = sim.fk(q, bulk=True)
        for k, v in indicators(sim, q, fk, length).items():
            values[k][reach] = v
    return sol.status, values


def planar_slice(sim, R0, plane: str, at: float, lo, hi, n: int, length: float) -> Slice:
    """A map on the plane ``plane = at`` over [lo, hi] (3,) of the two free axes, n x n."""
    a, b = _FREE[plane]
    u, v = np.linspace(lo[a], hi[a], n), np.linspace(lo[b], hi[b], n)
    pts = np.zeros((n, n, 3))
    pts[..., a], pts[..., b] = np.meshgrid(u, v, indexing="ij")
    pts[..., _FIXED[plane]] = at
    status, values = _solve(sim, pts.reshape(-1, 3), R0, length)
    return Slice(plane, float(at), u, v, status.reshape(n, n),
                 {k: x.reshape(n, n) for k, x in values.items()})


@dataclass
class TaskMaps:
    """Constant-orientation maps and their summary (see the module note)."""

    euler_xyx_deg: tuple[float, float, float]
    length_m: float
    degenerate: str | None = None
    slices: list[Slice] = field(default_factory=list)
    summary: dict = field(default_factory=dict)
    #: The 3-D grid of the global index: axes (3 arrays), points (M, 3) and their home-branch
    #: IK (q (M, 6), status (M,)), kept for the actuator sizing at the same orientation.
    volume_grid: dict = field(default_factory=dict)


def task_maps(sim: Simulator, euler_xyx_deg, length: float, resolution: int, heights: int,
              volume_resolution: int, seed: int = 0, tell=lambda _: None) -> TaskMaps:
    """Horizontal slices at ``heights`` heights and vertical slices through the centre of the
    constant-orientation workspace, and the global conditioning index over a 3-D grid."""
    R0 = matrix_from_euler_xyx(np.deg2rad(np.asarray(euler_xyx_deg, dtype=float)))
    out = TaskMaps(tuple(float(x) for x in euler_xyx_deg), float(length))
    legs = degenerate_legs(R0) if sim.machine.shared_joints else []
    if legs:
        out.degenerate = (
            f"at this orientation the inner revolute plane of leg(s) "
            f"{', '.join(map(str, legs))} is parallel to the outer leg plane, so the "
            f"constant-orientation workspace has no volume (with the chair level it is a "
            f"segment of the z axis); choose a tilted orientation (maps.euler_xyx_deg)")
        return out
    tell("finding the constant-orientation workspace")
    pts = orientation_points(sim, R0, seed)
    if not len(pts):
        out.degenerate = ("no actuator set within the limits reaches this orientation on the "
                          "home branch")
        return out
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    # The seeds under-reach the set's edges: pad by a fifth of each extent (and 5 mm).
    pad = 0.2 * (hi - lo) + 0.005
    lo, hi = lo - pad, hi + pad
    tell("3-D grid for the global conditioning index")
    axes = [np.linspace(lo[k], hi[k], volume_resolution) for k in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    out.volume_grid = {"axes": axes, "points": grid}
    status, values = _solve(sim, grid, R0, length, out.volume_grid)
    reach = status == ik.REACHABLE
    if not reach.any():
        out.degenerate = (
            f"{len(pts)} points of the constant-orientation workspace were found, but no point "
            f"of the {volume_resolution}^3 map grid over them is reachable: the set is thinner "
            f"than the grid spacing (raise maps.volume_resolution, or tilt more)")
        return out
    cell = float(np.prod([(a[1] - a[0]) for a in axes]))
    centre = grid[reach].mean(axis=0)
    on_edge = _touches_edge(reach.reshape((volume_resolution,) * 3))
    cond = values["conditioning"][reach]
    imin = int(np.argmin(cond))
    out.summary = {
        "orientation_euler_xyx_deg": list(out.euler_xyx_deg),
        "characteristic_length_m": out.length_m,
        "extent_min": [float(x) for x in lo], "extent_max": [float(x) for x in hi],
        "reachable_min": [float(x) for x in grid[reach].min(axis=0)],
        "reachable_max": [float(x) for x in grid[reach].max(axis=0)],
        "grid_per_axis": volume_resolution,
        "grid_points_reachable": int(reach.sum()),
        "volume_m3": float(reach.sum() * cell),
        "volume_note": "grid count x cell volume on the 3-D grid; a coarse estimate",
        "reaches_grid_edge": bool(on_edge),
        "centroid": [float(x) for x in centre],
        "status_counts": {ik.STATUS_NAMES[k]: int((status == k).sum()) for k in range(4)},
        "global_conditioning_index": float(cond.mean()),
        "conditioning_min": float(cond[imin]),
        "conditioning_min_at": [float(x) for x in grid[reach][imin]],
        "conditioning_max": float(cond.max()),
        "indicator_min": {k: float(np.min(values[k][reach])) for k in INDICATORS},
        "indicators_at_home": {k: float(v[0]) for k, v in
                               indicators(sim, sim.machine.home[None], sim.home, length).items()},
    }
    # Horizontal slices at interior heights of the set's own extent; vertical ones through
    # its centre (x = 0 and y = 0 for an orientation that keeps the set on the z axis).
    plo, phi = pts.min(axis=0), pts.max(axis=0)
    zs = plo[2] + (np.arange(heights) + 0.5) / heights * (phi[2] - plo[2])
    planes = [("z", z) for z in zs] + [("x", centre[0]), ("y", centre[1])]
    for k, (plane, at) in enumerate(planes):
        tell(f"slice {k + 1} of {len(planes)}")
        out.slices.append(planar_slice(sim, R0, plane, at, lo, hi, resolution, length))
    return out


def _touches_edge(mask: np.ndarray) -> bool:
    """Whether a 3-D mask has True voxels on its outer faces (the grid cut the set)."""
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any()
                or mask[:, :, 0].any() or mask[:, :, -1].any())


@dataclass
class ActuatorMaps:
    """Slices of the outer theta box at fixed theta_3 values.

    theta_deg, theta2_deg : (n,) grids of theta_1 and theta_2; theta3_deg : (k,); assembled :
    (k, n, n)
    bool; fold : (k, n, n) 1/kappa of the 3-RRS Phi_x (NaN where not assembled); type_1 :
    (k, n, n) the leg indicator."""

    theta_deg: np.ndarray
    theta2_deg: np.ndarray
    theta3_deg: np.ndarray
    assembled: np.ndarray
    fold: np.ndarray
    type_1: np.ndarray


def actuator_maps(sim: Simulator, resolution: int, slices: int, length: float) -> ActuatorMaps:
    """Where the 3-RRS assembles on the home branch over its theta box, and how close to the
    fold (1/kappa of Phi_x -> 0) each assembled point is."""
    m = sim.machine
    lo, hi = m.theta_limits
    t = np.linspace(lo, hi, resolution)  # (resolution, 3): each leg's own range
    t3 = np.linspace(lo[2], hi[2], slices)
    g = np.stack(np.meshgrid(t3, t[:, 1], t[:, 0], indexing="ij"), axis=-1).reshape(-1, 3)[
        :, [2, 1, 0]]
    # g[:, 0] = theta_1 (fastest), g[:, 1] = theta_2, g[:, 2] = theta_3
    fk = sim.bulk_outer_fk(g)
    ok = fk.assembled
    fold = np.full(len(g), np.nan)
    type_1 = np.full(len(g), np.nan)
    if ok.any():
        jac = outer_jacobians(m, g[ok], fk.o[ok], fk.R[ok])
        fold[ok] = inverse_conditioning(jac.Phi_x, length)
        type_1[ok] = leg_indicator(m, jac.Phi_q)
    shape = (slices, resolution, resolution)  # [theta_3, theta_2, theta_1]
    return ActuatorMaps(np.rad2deg(t[:, 0]), np.rad2deg(t[:, 1]), np.rad2deg(t3),
                        ok.reshape(shape), fold.reshape(shape), type_1.reshape(shape))


def home_joints(sim: Simulator) -> dict[str, np.ndarray]:
    """Joint positions of the mechanism at home in {n10}, for drawing: A1 (base), C1
    (elbows), B1 (outer platform), A2 (inner base), B2 (chair), each (3, 3); o1, o2 (3,)."""
    m = sim.machine
    home = sim.home
    o1, R1, R = home.outer.o[0], home.outer.R[0], home.R[0]
    o2 = home.o2[0]
    return {
        "A1": m.E1 * RADIAL,
        "C1": elbow_points(m, m.home_theta[None])[0],
        "B1": o1 + m.e1 * RADIAL @ R1.T,
        "A2": o1 + (m.inner_base_offset + m.E2 * RADIAL @ m.inner_base_rotation.T) @ R1.T,
        "B2": o2 + m.e2 * RADIAL @ R.T,
        "o1": o1,
        "o2": o2,
    }


def to_arrays(task: TaskMaps, act: ActuatorMaps, joints: dict) -> dict[str, np.ndarray]:
    """Everything the pictures need, as flat named arrays (for ``maps.npz``)."""
    out = {"euler_xyx_deg": np.array(task.euler_xyx_deg), "length_m": np.array(task.length_m),
           "slices": np.array(len(task.slices)), "indicators": np.array(INDICATORS),
           "status_names": np.array(ik.STATUS_NAMES)}
    if task.degenerate:
        out["degenerate"] = np.array(task.degenerate)
    for k, s in enumerate(task.slices):
        out.update({f"slice{k}_plane": np.array(s.plane), f"slice{k}_at": np.array(s.at),
                    f"slice{k}_u": s.u, f"slice{k}_v": s.v,
                    f"slice{k}_status": s.status.astype(np.int8)})
        out.update({f"slice{k}_{name}": v.astype(np.float32) for name, v in s.values.items()})
    out.update({"act_theta_deg": act.theta_deg, "act_theta2_deg": act.theta2_deg,
                "act_theta3_deg": act.theta3_deg,
                "act_assembled": act.assembled, "act_fold": act.fold.astype(np.float32),
                "act_type_1": act.type_1.astype(np.float32)})
    out.update({f"home_{k}": np.asarray(v) for k, v in joints.items()})
    return out


def summary(task: TaskMaps, act: ActuatorMaps) -> dict:
    """The singularity section of the report."""
    return {
        "task_space": {"degenerate": task.degenerate, **task.summary,
                       "slices": [{"plane": sl.plane, "at_m": sl.at,
                                   "reachable_points": int((sl.status == ik.REACHABLE).sum()),
                                   "points": int(sl.status.size)} for sl in task.slices]},
        "actuator_space": actuator_summary(act),
        "indicators": dict(INDICATOR_TITLES),
    }


def actuator_summary(act: ActuatorMaps) -> dict:
    """Figures of the actuator-space maps for the report."""
    fold = act.fold[act.assembled]
    return {
        "theta3_deg": [float(x) for x in act.theta3_deg],
        "grid_per_axis": int(len(act.theta_deg)),
        "assembled_fraction_of_slices": float(act.assembled.mean()),
        "fold_closeness_min": float(fold.min()) if fold.size else None,
        "fold_closeness_note": "1/kappa of the 3-RRS constraint Jacobian Phi_x, dimensionless "
                               "with L; 0 at the fold (type II)",
        "type_1_min": float(np.nanmin(act.type_1)) if fold.size else None,
    }
