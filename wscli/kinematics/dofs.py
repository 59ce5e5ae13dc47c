"""The chair's degrees of freedom at a configuration, to first order: the forward Jacobian
d(pose)/d(actuators) by central differences of forward kinematics, its rank and singular
values, and which of the six simulator motions (DESIGN.md s.7) it can make there.

Central differences, not the inverse Jacobian (Eq. 32): where the machine is singular (the
paper design's level home is) the inverse does not exist, but the forward map does.
"""

from __future__ import annotations

import numpy as np

from wscli.kinematics.simulator import Simulator
from wscli.rotations import vee

#: The six motions of DESIGN.md s.7, in the order of the twist (v, omega) about {n10}'s axes.
DOF_NAMES = ("surge", "sway", "heave", "roll", "pitch", "yaw")
#: The six actuators, in the order of q.
ACTUATORS = ("theta_1", "theta_2", "theta_3", "r_1", "r_2", "r_3")
#: Actuator step of the central differences [rad, m].
STEP = 1e-6
#: A singular value below this share of the largest counts as zero (the differences are good
#: to about 1e-8 of it).
RANK_TOLERANCE = 1e-5


def pose_jacobian(sim: Simulator, q: np.ndarray, step: float = STEP) -> np.ndarray:
    """(6, 6) d(o2, rotation of R)/dq at one actuator set q (6,): rows v [m] then omega [rad]
    about {n10}'s axes, columns theta_1..3 [rad] then r_1..3 [m]. NaN where a neighbour does
    not assemble."""
    q = np.asarray(q, dtype=float)
    moves = np.concatenate([np.eye(6), -np.eye(6)]) * step + q
    fk = sim.fk(moves)
    plus, minus = slice(0, 6), slice(6, 12)
    dv = (fk.o2[plus] - fk.o2[minus]) / (2.0 * step)
    dR = vee(fk.R[plus] @ np.swapaxes(fk.R[minus], 1, 2)) / (2.0 * step)
    return np.concatenate([dv, dR], axis=1).T


def dofs(sim: Simulator, q: np.ndarray, length: float) -> dict:
    """Rank, singular values and the motions the chair can make at q, to first order.

    The Jacobian is made dimensionless as the maps' (crank rates times d1, angular velocity
    times ``length``). A motion is ``alone`` when it lies in the Jacobian's range (the chair
    can make it with the other five held), ``none`` when it is orthogonal to the range (no
    actuator motion gives any of it), else ``coupled`` (only together with others, as a
    sideways motion that comes with a tilt)."""
    m = sim.machine
    J = pose_jacobian(sim, q)
    if not np.isfinite(J).all():
        return {"rank": None, "singular_values": None, "motions": None, "missing": None,
                "note": "a neighbouring actuator set does not assemble on the home branch"}
    scaled = J.copy()
    scaled[3:] *= length
    scaled[:, :3] /= m.d1
    U, sv, _ = np.linalg.svd(scaled)
    rank = int(np.sum(sv > RANK_TOLERANCE * sv[0]))
    basis = U[:, :rank]  # the range: motions the actuators can make
    in_range = np.linalg.norm(basis.T, axis=0)  # |projection of each unit motion|
    motions = {}
    for k, name in enumerate(DOF_NAMES):
        motions[name] = ("alone" if in_range[k] > 1.0 - 1e-6 else
                         "none" if in_range[k] < 1e-6 else "coupled")
    return {
        "rank": rank,
        "singular_values": [float(s) for s in sv],
        "motions": motions,
        "share_in_range": {name: float(in_range[k]) for k, name in enumerate(DOF_NAMES)},
        "missing": [n for n, how in motions.items() if how != "alone"],
        "length_m": float(length),
    }

