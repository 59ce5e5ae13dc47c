"""The orientation workspace at a point (wscli.sweep.orientation, ``wscli envelope --at``):
the tilt-and-torsion angles, the Monte Carlo volume against an inverse-kinematics grid in
(roll, pitch, yaw), the reached extremes, and a point with nothing reachable."""

import json

import numpy as np
import pytest
from helpers import CONFIGS, machine
from typer.testing import CliRunner

from wscli.cli import app
from wscli.kinematics import ik
from wscli.kinematics.simulator import Simulator
from wscli.rotations import matrix_from_rpy
from wscli.sweep import orientation as ow
from wscli.sweep.capability import tilt_torsion


def test_tilt_azimuth_torsion_inverts_the_construction():
    rng = np.random.default_rng(1)
    a, t, s = rng.uniform(-3, 3, 200), rng.uniform(0.01, 1.4, 200), rng.uniform(-3, 3, 200)
    got = ow.tilt_azimuth_torsion(tilt_torsion(a, t, s))
    assert np.allclose(got[:, 0], t)
    assert np.allclose(got[:, 1], a)
    assert np.allclose(np.angle(np.exp(1j * (got[:, 2] - s))), 0.0, atol=1e-9)


@pytest.mark.slow
def test_volume_against_an_inverse_kinematics_grid():
    """On the decoupled design at home: the Monte Carlo volume against the count of a
    (roll, pitch, yaw) grid whose orientations solve by home-branch IK at the point, within
    the Monte Carlo error and the grid's half-cell shell."""
    sim = Simulator(machine("decoupled"))
    x = sim.home.o2[0]
    w = ow.orientation_workspace(sim, x, seed=0)
    assert w.volume_rad3 > 3 * w.volume_error_rad3 > 0
    n = 22
    lo, hi = w.rpy_min - 0.15 * (w.rpy_max - w.rpy_min), w.rpy_max + 0.15 * (w.rpy_max -
                                                                              w.rpy_min)
    axes = [np.linspace(lo[k], hi[k], n) for k in range(3)]
    rpy = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    R = matrix_from_rpy(rpy) @ sim.home.R[0]
    sol = ik.home_ik(sim, np.broadcast_to(x, (len(rpy), 3)).copy(), R)
    inside = (sol.status == ik.REACHABLE).reshape(n, n, n)
    cell = np.prod([(a[1] - a[0]) for a in axes])
    count = inside.sum() * cell
    # The grid's count is off by up to about half the boundary cells.
    boundary = (inside ^ np.roll(inside, 1, 0) | inside ^ np.roll(inside, 1, 1)
                | inside ^ np.roll(inside, 1, 2)).sum() * cell
    assert abs(count - w.volume_rad3) <= 3 * w.volume_error_rad3 + 0.5 * boundary
    # No reachable grid orientation lies beyond the reached ranges by more than a cell.
    step = np.array([a[1] - a[0] for a in axes])
    got = rpy[inside.ravel()]
    assert np.all(got >= w.rpy_min - 1.5 * step) and np.all(got <= w.rpy_max + 1.5 * step)


@pytest.mark.slow
def test_largest_tilt_is_reached_and_beyond_every_sample():
    """The largest tilt per azimuth is at least every fibre sample's tilt in that bin, and
    the pushed tilt is a pose IK solves at the point."""
    sim = Simulator(machine("decoupled"))
    x = sim.home.o2[0]
    q = ow.fibre_samples(sim, x, 1000, seed=2)
    fk = sim.fk(q, bulk=True)
    tat = ow.tilt_azimuth_torsion(fk.R @ sim.home.R[0].T)
    centres, best = ow.largest_tilt(sim, q, tat, x)
    binned = ow._binned_max(tat, len(centres))
    ok = np.isfinite(binned)
    assert ok.sum() > len(centres) // 2
    assert np.all(best[ok] >= binned[ok] - 1e-12)


def test_at_a_point_with_nothing_reachable_exits_1():
    r = CliRunner().invoke(app, ["envelope", str(CONFIGS / "paper.yaml"), "--at", "5,5,5"])
    assert r.exit_code == 1
    assert "--at" in r.output and "outside the workspace" in r.output
    assert "Traceback" not in r.output


@pytest.mark.slow
def test_envelope_at_gives_the_orientation_workspace_as_json():
    r = CliRunner().invoke(app, ["envelope", str(CONFIGS / "decoupled.yaml"), "--at",
                                 "0,0,0.629", "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)["orientation_workspace"]
    assert out["volume_deg3"] > 0 and out["at_m"] == [0.0, 0.0, 0.629]
    assert len(out["largest_tilt_by_azimuth"]["tilt_deg"]) == ow.AZIMUTHS
