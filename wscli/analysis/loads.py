"""Actuator sizing: the efforts that hold the chair and the peak efforts of an acceleration
spec, over the constant-orientation workspace (paper Section 6, Eq. 51b; ``wscli loads``).

**Where.** The positions of o2 reachable at one terminal orientation (default the singularity
maps' XYX angles; ``dynamics.loads_euler_xyx_deg``): a 3-D grid of ``loads_resolution`` points
per axis (default the maps' ``volume_resolution``) over the set's extent (found as the
singularity maps find it, then padded), each point solved by home-branch inverse kinematics
within the limits. By default that is exactly the maps' grid of the global conditioning
index, and ``wscli sweep`` reuses its solutions. This stands in for the tilt-limited
workspace of the capability issue until that lands.

**What.** At rest the efforts are affine in the terminal acceleration a2 = (a_o2, eps_2):
Q = G + M a2 (:func:`wscli.dynamics.acceleration_map`), G holding gravity and the design's
workload. For the spec |a_o2| <= a and |eps_2| <= eps, each in any direction and both at
once, the worst case of actuator i is exactly |G_i| + a |M_i,lin| + eps |M_i,ang| (the
largest |G_i + M_i . a2| over the two balls). Per actuator: the maximum of |G_i| and of the
peak over the grid, with the pose where it occurs, and maps of both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from wscli.analysis import maps as singularity_maps
from wscli.dynamics import Bodies, acceleration_map
from wscli.kinematics import ik
from wscli.kinematics.dofs import ACTUATORS
from wscli.kinematics.jacobians import conditioning
from wscli.kinematics.rates import Configuration
from wscli.kinematics.simulator import Simulator
from wscli.rotations import matrix_from_euler_xyx

UNITS = ("N m", "N m", "N m", "N", "N", "N")
#: Points solved per batch (the dynamics' work arrays stay near 100 MB).
CHUNK = 4096


@dataclass
class Loads:
    """The sizing grid and its efforts.

    axes : three (n,) coordinate arrays [m]; status (n, n, n) ik status codes;
    static, peak : (n, n, n, 6) efforts [N m, N], NaN where not reachable;
    summary : the report's ``loads`` section.
    """

    axes: list[np.ndarray]
    status: np.ndarray
    static: np.ndarray
    peak: np.ndarray
    summary: dict

    def arrays(self) -> dict[str, np.ndarray]:
        """For maps.npz, each key prefixed ``loads_``."""
        out = {"loads_x": self.axes[0], "loads_y": self.axes[1], "loads_z": self.axes[2],
               "loads_status": self.status, "loads_static": self.static,
               "loads_peak": self.peak}
        return out


def sizing(sim: Simulator, bodies: Bodies, workload: np.ndarray, linear: float,
           angular: float, euler_xyx_deg, resolution: int, length: float, seed: int = 0,
           tell=lambda _: None, extent=None, solved: dict | None = None) -> Loads | str:
    """Static and peak efforts over the constant-orientation workspace at ``euler_xyx_deg``.

    linear [m/s^2], angular [rad/s^2]: the acceleration spec; extent: the padded box (lo, hi)
    of that set when already known (the singularity maps find the same one); solved: that
    grid already solved ({"axes", "points", "q", "status"}, the maps' 3-D grid at the same
    orientation and resolution). Returns the reason as a string where the orientation has no
    volume to size over."""
    m = sim.machine
    R0 = matrix_from_euler_xyx(np.deg2rad(np.asarray(euler_xyx_deg, dtype=float)))
    if m.shared_joints and singularity_maps.degenerate_legs(R0):
        return ("at this orientation the constant-orientation workspace has no volume (an "
                "inner revolute plane is parallel to its outer leg plane); choose a tilted "
                "dynamics.loads_euler_xyx_deg")
    if solved is not None:
        axes, grid = solved["axes"], solved["points"]
        sol = ik.HomeIK(solved["q"], solved["status"])
    elif extent is None:
        tell("finding the constant-orientation workspace")
        pts = singularity_maps.orientation_points(sim, R0, seed)
        if not len(pts):
            return ("no actuator set within the limits reaches this orientation on the home "
                    "branch")
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        pad = 0.2 * (hi - lo) + 0.005  # as the singularity maps pad it
        lo, hi = lo - pad, hi + pad
    else:
        lo, hi = (np.asarray(x, dtype=float) for x in extent)
    if solved is None:
        axes = [np.linspace(lo[k], hi[k], resolution) for k in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        tell("inverse kinematics on the grid")
        sol = ik.home_ik(sim, grid, R0)
    reach = np.flatnonzero(sol.status == ik.REACHABLE)
    if not len(reach):
        return (f"no point of the {resolution}^3 grid over the constant-orientation workspace "
                f"is reachable: the set is thinner than the grid spacing (raise "
                f"dynamics.loads_resolution)")
    static = np.full((len(grid), 6), np.nan)
    peak = np.full((len(grid), 6), np.nan)
    inv_kappa = np.full(len(grid), np.nan)
    tell("efforts")
    for s in range(0, len(reach), CHUNK):
        rows = reach[s:s + CHUNK]
        q = sol.q[rows]
        c = Configuration.of(m, q, sim.fk(q, bulk=True))
        G, M = acceleration_map(m, bodies, c, workload)
        inv_kappa[rows] = conditioning(m, c.jac, length)
        static[rows] = G
        peak[rows] = (np.abs(G) + linear * np.linalg.norm(M[:, :, :3], axis=2)
                      + angular * np.linalg.norm(M[:, :, 3:], axis=2))
    shape = (resolution,) * 3
    summary = _summary(grid, reach, static, peak, inv_kappa, euler_xyx_deg, resolution, linear,
                       angular, workload, sol.status)
    return Loads(axes, sol.status.reshape(shape), static.reshape(shape + (6,)),
                 peak.reshape(shape + (6,)), summary)


#: Efforts within this share of the largest are tied for it: the first of them (in grid order)
#: is where it is reported (the value reported is the largest itself). The largest effort is
#: often taken on a whole line of points, equal to rounding, and a plain argmax would pick one
#: of them by the last bits.
TIE = 1e-9


def _first_largest(v: np.ndarray) -> int:
    top = np.nanmax(v)
    return int(np.flatnonzero(v >= top - TIE * abs(top))[0])


def _summary(grid, reach, static, peak, inv_kappa, euler, n, linear, angular, workload,
             status) -> dict:
    per = {}
    for j, name in enumerate(ACTUATORS):
        s, p = np.abs(static[reach, j]), peak[reach, j]
        ks, kp = _first_largest(s), _first_largest(p)
        per[name] = {
            "unit": UNITS[j],
            "static_max": float(np.nanmax(s)), "static_max_at": grid[reach][ks].tolist(),
            "static_range": [float(np.nanmin(static[reach, j])),
                             float(np.nanmax(static[reach, j]))],
            "peak_max": float(np.nanmax(p)), "peak_max_at": grid[reach][kp].tolist(),
            "inverse_condition_at_peak": float(inv_kappa[reach][kp]),
        }
    return {
        "orientation_euler_xyx_deg": [float(x) for x in euler],
        "grid_per_axis": n,
        "grid_points_reachable": int(len(reach)),
        "status_counts": {ik.STATUS_NAMES[k]: int((status == k).sum()) for k in range(4)},
        "workload": {"force_N": workload[:3].tolist(), "torque_Nm": workload[3:].tolist()},
        "peak_acceleration": {"linear_m_s2": float(linear),
                              "angular_deg_s2": float(np.rad2deg(angular))},
        "actuators": per,
        "inverse_condition_range": [float(np.nanmin(inv_kappa[reach])),
                                    float(np.nanmax(inv_kappa[reach]))],
        "where": "the constant-orientation workspace at this orientation (a stand-in for the "
                 "tilt-limited workspace)",
        "method": "static: efforts at rest holding gravity and the workload (Eq. 51b); peak: "
                  "|static| + a |dQ/da| + eps |dQ/deps|, the exact worst case over the "
                  "directions of both accelerations at once",
    }


def orientation(design) -> tuple[float, float, float]:
    """The XYX angles [deg] the design is sized at."""
    return tuple(design.dynamics.loads_euler_xyx_deg or design.maps.euler_xyx_deg)


def resolution(design) -> int:
    """Grid points per axis the design is sized on (default the maps' 3-D grid's)."""
    return design.dynamics.loads_resolution or design.maps.volume_resolution


def of_design(sim: Simulator, design, tell=lambda _: None, task_maps=None) -> Loads | str:
    """:func:`sizing` with the design file's dynamics section. ``task_maps``: the singularity
    maps (:class:`wscli.analysis.maps.TaskMaps`); at the same orientation their extent is
    reused, and at the same resolution their 3-D grid's solutions too (the same grid: the
    same orientation, extent and points per axis)."""
    d = design.dynamics
    workload = np.concatenate([d.workload.force, d.workload.torque]).astype(float)
    euler = orientation(design)
    n = resolution(design)
    extent = solved = None
    if task_maps is not None and task_maps.summary and tuple(task_maps.euler_xyx_deg) == tuple(
            float(x) for x in euler):
        extent = (task_maps.summary["extent_min"], task_maps.summary["extent_max"])
        if task_maps.summary["grid_per_axis"] == n and "q" in task_maps.volume_grid:
            solved = task_maps.volume_grid
    length = design.maps.characteristic_length or sim.machine.e2  # as the maps'
    return sizing(sim, Bodies.from_section(d), workload, d.peak_acceleration.linear,
                  np.deg2rad(d.peak_acceleration.angular_deg), euler, n, length,
                  design.sweep.seed, tell, extent, solved)
