"""What several test files share: the bundled designs, random actuator sets, and a pose on the
fold of the long-link design. Fixtures live in conftest.py; this module holds plain
functions and constants, imported by name."""

import json
from pathlib import Path

import numpy as np

from wscli.config import load_design
from wscli.geometry import Machine
from wscli.kinematics.simulator import Simulator

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
DATA = Path(__file__).resolve().parent / "data"
DESIGNS = ["paper", "long-links"]
SWEEP_VOXEL = 0.04  # voxel edge of the test sweeps [m]: coarse, so the suite stays fast


def machine(name: str) -> Machine:
    return Machine.from_design(load_design(CONFIGS / f"{name}.yaml"))


def reference(name: str) -> dict:
    """Reference values from tests/data/<name>.json (the paper's, or an external solver's)."""
    return json.loads((DATA / f"{name}.json").read_text())


def random_actuators(m: Machine, n: int, seed: int) -> np.ndarray:
    """(n, 6) actuator sets uniform in the box."""
    return np.random.default_rng(seed).uniform(m.lower, m.upper, size=(n, 6))


def fold_pose(sim: Simulator):
    """An outer pose on the fold of a design whose theta box a fold cuts (long-links): walk
    from home towards the corner (lo, lo, hi) and bisect, each trial a Newton solve from the
    last solution on the home branch (converged, same determinant sign).
    returns theta (1, 3), o1 (1, 3), R1 (1, 3, 3)."""
    from wscli.kinematics.mechanisms import outer_pose
    from wscli.kinematics.triangle import newton, points

    m, atlas, family = sim.machine, sim.outer_atlas, sim.outer_family
    lo, hi = m.theta_limits
    end = np.array([lo[0], lo[1], hi[2]])

    def theta_at(t):
        return (m.home_theta + t * (end - m.home_theta)).reshape(3, 1)

    a, b = 0.0, 1.0
    c, s, ok = atlas.solve(theta_at(a))
    assert ok[0] and not atlas.solve(theta_at(b))[2][0]
    for _ in range(60):
        mid = 0.5 * (a + b)
        cm, sm, conv, det = newton(c, s, family.circles(theta_at(mid)), family.side, 60)
        if conv[0] and np.sign(det[0]) == atlas.sign:
            a, c, s = mid, cm, sm
        else:
            b = mid
    rho, z = points(c, s, family.circles(theta_at(a)))
    o1, R1 = outer_pose(rho, z, m.e1)
    return theta_at(a).T, o1, R1
