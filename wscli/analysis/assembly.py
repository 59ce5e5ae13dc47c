"""How much of each actuator box assembles on the home branch (DESIGN.md s.6).

Not the share of the branch atlas's nodes (``BranchAtlas.node_fraction``, the grid the branch
is tracked on): this is measured afresh, by forward kinematics on a lattice of the box.
"""

from __future__ import annotations

import numpy as np

from wscli.kinematics.simulator import Simulator
from wscli.sweep.samples import lattice

#: Lattice points per axis for the assembled fractions of the actuator boxes.
ASSEMBLY_LATTICE = 41


def assembled_fraction(sim: Simulator) -> dict:
    """Share of each actuator box (a lattice of ASSEMBLY_LATTICE points per axis) that
    assembles on the home branch, and the corners of each box that do not."""
    machine = sim.machine
    out = {"lattice_per_axis": ASSEMBLY_LATTICE}
    for name, fk, (lo, hi) in (("outer", sim.bulk_outer_fk, machine.theta_limits),
                               ("inner", sim.bulk_inner_fk, machine.r_limits)):
        out[name] = float(fk(lattice(lo, hi, ASSEMBLY_LATTICE)).assembled.mean())
        corners = np.array([[lo[k] if (c >> k) & 1 == 0 else hi[k] for k in range(3)]
                            for c in range(8)])
        ok = fk(corners).assembled
        scale = np.rad2deg if name == "outer" else (lambda x: x)
        key = "theta_deg" if name == "outer" else "r"
        out[f"{name}_corners_not_assembled"] = [
            {key: [round(float(v), 6) for v in scale(c)]} for c in corners[~ok]]
    out["box"] = out["outer"] * out["inner"]
    return out
