"""How far the chair moves along one axis with its orientation held: its surge and sway from
home with the home orientation kept (level on every bundled design), each to the first pose
it cannot reach on the home branch within the limits, or to a jump of the actuators (a step
onto another working mode or along a continuum is not a motion the machine makes)."""

from __future__ import annotations

import numpy as np

from wscli.kinematics import ik
from wscli.kinematics.simulator import Simulator

#: Coarse steps along each direction [m], the farthest distance looked at [m], and the
#: resolution the end is bisected to [m].
STEP = 0.005
REACH = 1.0
RESOLUTION = 1e-4
#: Largest actuator change per metre of chair motion [rad/m, m/m] that still counts as one
#: continuous motion between neighbouring samples; larger is a jump.
JUMP_RATE = 20.0


def excursion(sim: Simulator, start: np.ndarray, direction: np.ndarray, R: np.ndarray) -> dict:
    """The largest d such that every pose start + s direction (0 <= s <= d) at orientation R
    is reachable with actuators that change continuously along the way (sampled every STEP,
    the end bisected to RESOLUTION), and the actuators there. d = 0 when the start itself is,
    but no pose beyond it, reachable."""
    s = np.arange(0.0, REACH + STEP / 2, STEP)
    sol = ik.home_ik(sim, start + s[:, None] * direction, R)
    ok = sol.status == ik.REACHABLE
    if not ok[0]:
        return {"distance_m": None, "resolution_m": RESOLUTION,
                "note": "the inverse kinematics does not reach the start"}
    steps = np.abs(np.diff(sol.q, axis=0)).max(axis=1)
    ok[1:] &= steps <= JUMP_RATE * STEP  # NaN (unreachable) compares False
    bad = np.flatnonzero(~ok)
    if not len(bad):
        return {"distance_m": float(s[-1]), "resolution_m": RESOLUTION, "actuators": None,
                "note": f"reachable to the end of the search ({REACH:g} m)"}
    lo, hi = s[bad[0] - 1], s[bad[0]]
    q_end = sol.q[bad[0] - 1]
    while hi - lo > RESOLUTION:
        mid = 0.5 * (lo + hi)
        one = ik.home_ik(sim, (start + mid * direction)[None], R)
        if one.status[0] == ik.REACHABLE and (
                np.abs(one.q[0] - q_end).max() <= JUMP_RATE * (mid - lo) + 1e-9):
            lo, q_end = mid, one.q[0]
        else:
            hi = mid
    return {"distance_m": float(lo), "resolution_m": RESOLUTION,
            "theta_deg": [float(x) for x in np.rad2deg(q_end[:3])],
            "r": [float(x) for x in q_end[3:]]}


def held_orientation_excursions(sim: Simulator) -> dict:
    """Surge (+-x) and sway (+-y) of the chair from home with its home orientation held."""
    start, R = sim.home.o2[0], sim.home.R[0]
    out = {}
    for name, axis in (("surge", 0), ("sway", 1)):
        for sign, label in ((1.0, "+"), (-1.0, "-")):
            d = np.zeros(3)
            d[axis] = sign
            out[f"{label}{name}"] = excursion(sim, start, d, R)
    return out
