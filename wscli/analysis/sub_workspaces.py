"""The sub-workspaces: where each mechanism alone takes its platform over its actuator box."""

from __future__ import annotations

from wscli.geometry import box_of
from wscli.kinematics.simulator import Simulator
from wscli.sweep.reachable import box_workspace


def _vec(v) -> list[float]:
    return [float(x) for x in v]


def measure_sub_workspaces(sim: Simulator, seed: int) -> dict:
    """The outer platform centre o1 over the theta box; o2 in {n20} over the r box."""
    machine = sim.machine
    out = {}
    for name, fk, (lo, hi) in (("outer_o1", sim.bulk_outer_fk, machine.theta_limits),
                               ("inner_o2_local", sim.bulk_inner_fk, machine.r_limits)):
        # The outer box's fold is the one the dense workspace searched (the same lattice).
        bw = box_workspace(fk, lo, hi, seed=seed, memo=sim.memo)
        lo, hi = box_of(bw.samples.o)
        missed = bw.stats["interior_check"]["outside_shell"]
        out[name] = {"volume": bw.volume.as_dict(), "volume_m3": bw.volume.value_m3,
                     "bbox_min": _vec(lo), "bbox_max": _vec(hi),
                     # Random interior samples outside the boundary-sampled solid mean its
                     # boundary was not captured (interior critical points, a leak): the volume
                     # is then not to be trusted.
                     "reliable": missed == 0 and bw.volume.value_m3 > bw.volume.error_m3,
                     **bw.stats}
    out["outer_o1"]["frame"] = "o1 in the base frame {n10}, over the theta box"
    out["inner_o2_local"]["frame"] = "o2 in the inner base frame {n20}, over the r box"
    return out
