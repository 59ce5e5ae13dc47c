"""The motion envelope (``wscli envelope``): the ends of the single-DOF excursions checked by
forward kinematics and the limits, the first-order prediction on the decoupled design, the
combined ranges against independent random samples."""

import json

import numpy as np
import pytest
from helpers import CONFIGS
from typer.testing import CliRunner

from wscli.analysis import envelope as env
from wscli.cli import app
from wscli.config import load_design
from wscli.geometry import Machine
from wscli.kinematics import continuation
from wscli.kinematics.dofs import ACTUATORS, DOF_NAMES, pose_jacobian
from wscli.kinematics.ik import solve_ik
from wscli.kinematics.simulator import Simulator
from wscli.rotations import rpy_from_matrix, vee


@pytest.fixture(scope="module")
def designs():
    out = {}
    for name in ("paper", "decoupled"):
        sim = Simulator(Machine.from_design(load_design(CONFIGS / f"{name}.yaml")))
        out[name] = (name, sim, env.envelope(sim, sim.machine.e2))
    return out


@pytest.fixture(params=["paper", "decoupled"])
def enveloped(request, designs):
    return designs[request.param]


def test_each_end_is_reached_within_the_limits(enveloped):
    """FK of the reported actuators gives the end pose; a named limit is where they are."""
    name, sim, out = enveloped
    m = sim.machine
    neutral = env.neutral_pose(sim)
    for k, dof in enumerate(DOF_NAMES):
        e = out["single_dof"][dof]
        for end in ("min", "max"):
            act = e["actuators"][end]
            q = np.concatenate([np.deg2rad(act["theta_deg"]), act["r"]])
            assert np.all(q >= m.lower - 1e-12) and np.all(q <= m.upper + 1e-12)
            u = np.deg2rad(e[end]) if k >= 3 else e[end]
            o2, R = env.poses_along(sim, neutral, np.array([k]), np.array([u]))
            fk = sim.fk(q[None])
            assert fk.assembled[0]
            assert np.abs(fk.o2[0] - o2[0]).max() < 1e-8, (name, dof, end)
            assert np.abs(vee(fk.R[0] @ R[0].T)).max() < 1e-8, (name, dof, end)
            stop = e["stopped_by"][end]
            if stop.startswith("actuator limit:"):
                span = m.upper - m.lower
                for part in stop.split(":", 1)[1].split(","):
                    act_name, bound = part.split()
                    j = ACTUATORS.index(act_name)
                    lim = m.upper[j] if bound == "max" else m.lower[j]
                    assert abs(q[j] - lim) <= 3e-3 * span[j], (name, dof, end, part)


def test_paper_home_makes_only_heave_alone(designs):
    name, sim, out = designs["paper"]
    single = out["single_dof"]
    assert single["heave"]["min"] < -0.1 and single["heave"]["max"] > 0.1
    for dof in ("surge", "sway", "roll", "pitch", "yaw"):
        assert single[dof]["stopped_by"] == {"min": "cannot move alone",
                                             "max": "cannot move alone"}
        assert abs(single[dof]["min"]) <= single[dof]["resolution"]
    # Independently: a level chair 1 mm off the z axis has no solution at all (DESIGN.md s.6).
    home = sim.home
    assert solve_ik(sim, home.o2[0] + [1e-3, 0.0, 0.0], home.R[0]) == []


def test_decoupled_surges_and_sways_to_first_order_as_the_jacobian_says(designs):
    name, sim, out = designs["decoupled"]  # rank 5 at home
    single = out["single_dof"]
    for dof in ("surge", "sway"):
        assert single[dof]["min"] < -0.05 and single[dof]["max"] > 0.05
    neutral = env.neutral_pose(sim)
    J = pose_jacobian(sim, neutral.q)  # d(pose)/dq by central differences of FK
    for k in (0, 1):
        errors = []
        for u in (2e-3, 1e-3):
            o2, R = env.poses_along(sim, neutral, np.array([k]), np.array([u]))
            q, ok = continuation.correct(sim, neutral.q[None], o2, R)
            assert ok[0]
            want = np.zeros(6)
            want[k] = 1.0
            errors.append(np.abs(J @ (q[0] - neutral.q) / u - want).max())
        assert errors[1] < 1e-2 and errors[1] < 0.75 * errors[0]  # first order, error O(u)


def test_combined_ranges_beat_independent_samples(enveloped):
    name, sim, out = enveloped
    m = sim.machine
    rng = np.random.default_rng(12345)
    q = m.lower + rng.random((30_000, 6)) * (m.upper - m.lower)
    fk = sim.fk(q, bulk=True)
    home = sim.home
    ok = fk.assembled
    R_rel = fk.R[ok] @ home.R[0].T
    vals = np.concatenate([fk.o2[ok] - home.o2[0], np.rad2deg(rpy_from_matrix(R_rel)),
                           np.rad2deg(np.arccos(np.clip(R_rel[:, 2, 2], -1, 1)))[:, None]], 1)
    for k, dof in enumerate([*DOF_NAMES, "tilt"]):
        c = out["combined"][dof]
        assert vals[:, k].max() <= c["max"] + 1e-9, (name, dof)
        if "min" in c:
            assert vals[:, k].min() >= c["min"] - 1e-9, (name, dof)
        pose = c["max_pose"]
        qq = np.concatenate([np.deg2rad(pose["theta_deg"]), pose["r"]])
        assert np.all(qq >= m.lower - 1e-12) and np.all(qq <= m.upper + 1e-12)
        back = sim.fk(qq[None], bulk=True)  # as the search evaluated it
        assert np.allclose(back.o2[0], pose["o2"], atol=1e-9)


def test_cli_json_keys_and_refusals():
    runner = CliRunner()
    r = runner.invoke(app, ["envelope", str(CONFIGS / "decoupled.yaml"), "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.stdout)
    for dof in DOF_NAMES:
        e = out["single_dof"][dof]
        assert {"min", "max", "unit", "stopped_by"} <= set(e)
        assert set(e["stopped_by"]) == {"min", "max"}
        assert e["unit"] == ("deg" if dof in ("roll", "pitch", "yaw") else "m")
        assert {"min", "max", "unit"} <= set(out["combined"][dof])
    r = runner.invoke(app, ["envelope", str(CONFIGS / "paper.yaml"), "--neutral",
                            "3,0,0.4,0,0,0"])
    assert r.exit_code == 1 and "not reachable" in r.stderr and "Traceback" not in r.output
    r = runner.invoke(app, ["envelope", "--neutral", "1,2,3"])
    assert r.exit_code == 2 and r.stderr.startswith("error: --neutral")
