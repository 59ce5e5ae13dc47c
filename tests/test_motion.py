"""Motion and forces (paper Sections 4-6, 8): rates, accelerations and efforts checked
independently of the paper's formulas, by finite differences of inverse and forward kinematics
and by energy."""

import json

import numpy as np
import pytest
from helpers import CONFIGS

from wscli.config import load_design
from wscli.dynamics import Bodies, acceleration_map, inverse_dynamics
from wscli.geometry import AXES, RADIAL, Machine
from wscli.kinematics.ik import home_ik
from wscli.kinematics.rates import Configuration, accelerations
from wscli.kinematics.simulator import Simulator
from wscli.motion import run, summary
from wscli.rotations import euler_motion, matrix_from_rpy, vee
from wscli.trajectory import load_trajectory

PAPER_PATH = CONFIGS / "trajectories" / "paper-section8.yaml"


@pytest.fixture(scope="module")
def paper():
    design = load_design(CONFIGS / "paper.yaml")
    sim = Simulator(Machine.from_design(design))
    return sim, Bodies.from_section(design.dynamics)


def _section8(t):
    """The paper's Section 8 path, written out here on its own: pose, twist, acceleration."""
    t = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
    p0, a = np.array([-0.19, 0.16, 0.45]), np.array([-0.015, 0.015, -0.02])
    angles = np.broadcast_to(np.deg2rad([5.8, 10.2, 2.6]), (len(t), 3))
    R, w, e = euler_motion("xyx", angles, np.zeros_like(angles), np.zeros_like(angles))
    o = p0 + 0.5 * a * t ** 2
    return o, R, np.concatenate([a * t, w], 1), np.concatenate([a + 0 * t, e], 1)


def _sinusoid(t):
    """A sinusoid in all six DOFs about a pose where the paper design is well conditioned."""
    t = np.atleast_1d(np.asarray(t, dtype=float))[:, None]
    centre = np.array([-0.494, -0.022, 0.407, -0.0028, 0.3997, 0.0138])
    amp = np.array([0.01, 0.01, 0.01, 0.01, 0.01, 0.01])
    f = 2 * np.pi * np.array([2.1, 1.5, 2.7, 1.8, 2.4, 1.2])  # fast: gyroscopic terms show
    x = centre + amp * np.sin(f * t)
    xd, xdd = amp * f * np.cos(f * t), -amp * f ** 2 * np.sin(f * t)
    R, w, e = euler_motion("zyx", x[:, 5:2:-1], xd[:, 5:2:-1], xdd[:, 5:2:-1])
    return x[:, :3], R, np.concatenate([xd[:, :3], w], 1), np.concatenate([xdd[:, :3], e], 1)


def _ik(sim, o, R):
    sol = home_ik(sim, o, R)
    assert (sol.status == 3).all()
    return sol.q


def _d(f, t, h):
    """Fourth-order central difference of f (array-valued) at t."""
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)


def _rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


@pytest.mark.parametrize("path", [_section8, _sinusoid])
@pytest.mark.parametrize("at", [0.2, 0.7])
def test_rates_match_finite_differences_of_ik(paper, path, at):
    sim, _ = paper
    m = sim.machine
    o, R, tw, acc = path(at)
    q = _ik(sim, o, R)
    c = Configuration.of(m, q, sim.fk(q))
    vel, accel = accelerations(m, c, tw, acc)
    h = 1e-4
    qdot_fd = _d(lambda s: _ik(sim, *path(s)[:2])[0], at, h)
    assert _rel(vel.qdot[0], qdot_fd) < 1e-6

    def qdot(s):
        o, R, tw, _ = path(s)
        q = _ik(sim, o, R)
        return accelerations(m, Configuration.of(m, q, sim.fk(q)), tw, 0 * tw)[0].qdot[0]

    assert _rel(accel.qdot[0], _d(qdot, at, h)) < 1e-6


# -- bodies, independently: positions and frames from forward kinematics ----------------

def _bodies(sim, q, rl, ru):
    """Mass centres (N, B, 3) and frames (N, B, 3, 3) of the 2 platforms and 12 leg bodies,
    from the FK poses alone (DESIGN.md s.9), without wscli.kinematics.rates."""
    m = sim.machine
    fk = sim.fk(q)
    o1, R1, o2, R = fk.outer.o, fk.outer.R, fk.o2, fk.R
    Q, t = m.inner_base_rotation, m.inner_base_offset
    R20, p20 = R1 @ Q, o1 + R1 @ t
    th = q[:, :3, None]
    z = np.array([0.0, 0.0, 1.0])
    A1 = m.E1 * RADIAL
    C = A1 + m.d1[None, :, None] * (-np.cos(th) * RADIAL + np.sin(th) * z)
    B1 = o1[:, None] + m.e1 * np.einsum("nij,kj->nki", R1, RADIAL)
    A2 = p20[:, None] + m.E2 * np.einsum("nij,kj->nki", R20, RADIAL)
    B2 = o2[:, None] + m.e2 * np.einsum("nij,kj->nki", R, RADIAL)
    delta = (B2 - A2) / np.linalg.norm(B2 - A2, axis=-1, keepdims=True)
    w = np.einsum("nij,kj->nki", R, AXES)

    def frame(x, zz):
        zz = zz / np.linalg.norm(zz, axis=-1, keepdims=True)
        x = x - np.sum(x * zz, -1, keepdims=True) * zz
        x = x / np.linalg.norm(x, axis=-1, keepdims=True)
        return np.stack([x, np.cross(zz, x), zz], axis=-1)

    ax = np.broadcast_to(AXES, C.shape)
    centres = np.concatenate([o1[:, None], o2[:, None], (A1 + C) / 2, (C + B1) / 2,
                              A2 + rl * delta, B2 - ru * delta], axis=1)
    frames = np.concatenate([R1[:, None], R[:, None], frame(ax, C - A1), frame(ax, B1 - C),
                             frame(w, delta), frame(w, delta)], axis=1)
    return centres, frames


def _mass_table(b: Bodies):
    masses = [b.outer_platform, b.chair] + [b.rrs_lower] * 3 + [b.rrs_upper] * 3 + [
        b.spr_cylinder] * 3 + [b.spr_piston] * 3
    return np.array([x.mass for x in masses]), np.array([x.inertia for x in masses])


def _energy(sim, b: Bodies, path, t, h=1e-4):
    """Kinetic plus potential energy at time t, body velocities by finite differences of the
    body poses along the path."""
    def poses(s):
        q = _ik(sim, *path(s)[:2])
        return _bodies(sim, q, b.cylinder_com, b.piston_com)

    c0, F0 = poses(t)
    cs = [poses(t + k * h) for k in (-2, -1, 1, 2)]
    v = (-cs[3][0] + 8 * cs[2][0] - 8 * cs[1][0] + cs[0][0]) / (12 * h)
    dF = (-cs[3][1] + 8 * cs[2][1] - 8 * cs[1][1] + cs[0][1]) / (12 * h)
    omega = vee(dF @ np.swapaxes(F0, -1, -2))
    mass, diag = _mass_table(b)
    local = np.einsum("nbji,nbj->nbi", F0, omega)
    kinetic = 0.5 * np.sum(mass * np.sum(v ** 2, -1)) + 0.5 * np.sum(diag * local ** 2)
    return kinetic + b.gravity * np.sum(mass * c0[..., 2])


@pytest.mark.parametrize("path, times", [(_section8, [0.1, 0.5, 0.8]),
                                         (_sinusoid, [0.15, 0.6, 1.1])])
def test_power_balance(paper, path, times):
    """sum effort . rate + workload power = d(kinetic + potential)/dt along the path."""
    sim, b = paper
    m = sim.machine
    workload = np.array([-20.0, -30.0, -60.0, -30.0, -30.0, 100.0])
    for t in times:
        o, R, tw, acc = path(t)
        q = _ik(sim, o, R)
        d = inverse_dynamics(m, b, Configuration.of(m, q, sim.fk(q)), tw, acc, workload)
        supplied = np.sum(d.efforts[0] * d.velocity.qdot[0]) + workload @ tw[0]
        rate = _d(lambda s: np.array([_energy(sim, b, path, s)]), t, 1e-3)[0]
        assert abs(supplied - rate) < 1e-6 * max(abs(rate), 1.0), (t, supplied, rate)


def test_statics_are_the_gradient_of_potential_energy(paper):
    """At rest without workload the efforts balance gravity: Q = dV/dq, by differences of V
    over the actuators through forward kinematics."""
    sim, b = paper
    m = sim.machine
    o, R, *_ = _section8(0.3)
    q = _ik(sim, o, R)
    G, _ = acceleration_map(m, b, Configuration.of(m, q, sim.fk(q)), np.zeros(6))
    mass, _ = _mass_table(b)

    def V(qq):
        c, _ = _bodies(sim, qq[None], b.cylinder_com, b.piston_com)
        return b.gravity * np.sum(mass * c[0, :, 2])

    h = 1e-5
    grad = np.array([(V(q[0] + h * e) - V(q[0] - h * e)) / (2 * h) for e in np.eye(6)])
    assert _rel(G[0], grad) < 1e-6


@pytest.mark.parametrize("path, t", [(_section8, 0.6), (_sinusoid, 0.3)])
def test_efforts_match_virtual_work_with_finite_difference_jacobians(paper, path, t):
    """The whole effort vector against sum_b J_b^T W_b - J_2^T w with each body's Jacobian
    d(mass centre, rotation)/dq by central differences of forward kinematics, and the body
    accelerations by differences in time along the path."""
    sim, b = paper
    m = sim.machine
    workload = np.array([-20.0, -30.0, -60.0, -30.0, -30.0, 100.0])
    o, R, tw, acc = path(t)
    q = _ik(sim, o, R)[0]
    Q = inverse_dynamics(m, b, Configuration.of(m, q[None], sim.fk(q[None])), tw, acc,
                         workload).efforts[0]
    h = 1e-6
    plus = _bodies(sim, q + h * np.eye(6), b.cylinder_com, b.piston_com)
    minus = _bodies(sim, q - h * np.eye(6), b.cylinder_com, b.piston_com)
    c0, F0 = _bodies(sim, q[None], b.cylinder_com, b.piston_com)
    Jv = (plus[0] - minus[0]) / (2 * h)  # (6 actuators, B, 3)
    Jw = vee((plus[1] - minus[1]) / (2 * h) @ np.swapaxes(F0, -1, -2))
    # Body velocities and accelerations along the path, by differences in time.
    ht = 1e-3

    def state(s):
        qq = _ik(sim, *path(s)[:2])
        return _bodies(sim, qq, b.cylinder_com, b.piston_com)

    def vel(s):
        cs = [state(s + k * ht) for k in (-2, -1, 1, 2)]
        v = (-cs[3][0] + 8 * cs[2][0] - 8 * cs[1][0] + cs[0][0]) / (12 * ht)
        dF = (-cs[3][1] + 8 * cs[2][1] - 8 * cs[1][1] + cs[0][1]) / (12 * ht)
        return v[0], vee(dF @ np.swapaxes(state(s)[1], -1, -2))[0]

    v0, w0 = vel(t)
    vs = [vel(t + k * ht) for k in (-2, -1, 1, 2)]
    a = (-vs[3][0] + 8 * vs[2][0] - 8 * vs[1][0] + vs[0][0]) / (12 * ht)
    eps = (-vs[3][1] + 8 * vs[2][1] - 8 * vs[1][1] + vs[0][1]) / (12 * ht)
    mass, diag = _mass_table(b)
    F = F0[0]
    inertia = np.einsum("bij,bj,bkj->bik", F, diag, F)
    force = mass[:, None] * (a - b.g)
    moment = np.einsum("bij,bj->bi", inertia, eps) + np.cross(
        w0, np.einsum("bij,bj->bi", inertia, w0))
    P = np.einsum("kbi,bi->k", Jv, force) + np.einsum("kbi,bi->k", Jw[:, :, :], moment)
    P -= Jv[:, 1] @ workload[:3] + Jw[:, 1] @ workload[3:]
    assert _rel(Q, P) < 1e-5


def test_section8_stops_at_the_limit_and_says_so(paper):
    sim, b = paper
    h = sim.home
    traj = load_trajectory(PAPER_PATH, h.o2[0], h.R[0])
    res = run(sim, traj, b, sim.machine.e2)
    out = summary(res)
    stop = out["stopped_by"]
    assert stop["what"] == "actuator limit"
    k = stop["at_step"]
    # The last feasible step is within the limits; the crossing lies between the steps.
    assert res.feasible[:k].all() and not res.feasible[k:].any()
    assert np.isnan(res.columns["torque_1_Nm"][k:]).all()
    assert np.isfinite(res.columns["torque_1_Nm"][:k]).all()
    assert traj.t[k - 1] <= stop["crossing_s"] <= traj.t[k]
    j = int(stop["actuator"][-1]) - 1
    theta = res.columns[f"theta_{j + 1}_deg"][:k]
    assert np.all(theta >= stop["limit"] - 1e-9) or np.all(theta <= stop["limit"] + 1e-9)
    # Independently: the IK at the stop step is beyond the limits, the one before within.
    sol = home_ik(sim, traj.o2[k - 1:k + 1], traj.R[k - 1:k + 1])
    assert sol.status[0] == 3 and sol.status[1] != 3
    assert json.loads(json.dumps(out))["feasible_until_s"] == pytest.approx(traj.t[k - 1])


def test_acceleration_map_reproduces_the_efforts_at_rest():
    """Q = G + M a2 at rest: acceleration_map's columns are the efforts' own (a transposed
    or shifted M, as sizing reads it, would fail here)."""
    design = load_design(CONFIGS / "paper.yaml")
    sim = Simulator(Machine.from_design(design))
    b = Bodies.from_section(design.dynamics)
    m = sim.machine
    o, R, *_ = _section8(0.2)
    q = _ik(sim, o, R)
    c = Configuration.of(m, q, sim.fk(q))
    G, M = acceleration_map(m, b, c, np.zeros(6))
    a2 = np.array([[0.3, -0.2, 0.5, 0.1, -0.4, 0.2]])
    Q = inverse_dynamics(m, b, c, np.zeros((1, 6)), a2, np.zeros(6)).efforts
    assert _rel(Q[0], G[0] + M[0] @ a2[0]) < 1e-10


def test_rpy_sinusoid_file_matches_the_formula(tmp_path, paper):
    sim, _ = paper
    h = sim.home
    f = tmp_path / "s.yaml"
    f.write_text("duration: 1.0\nstep: 0.05\nsinusoids:\n  neutral: {offset: [0.0, 0.0, 0.1],"
                 " rpy_deg: [0.0, 5.0, 0.0]}\n  roll: {amplitude_deg: 3.0, frequency: 0.5}\n"
                 "  heave: {amplitude: 0.02, frequency: 1.0, phase_deg: 90}\n")
    traj = load_trajectory(f, h.o2[0], h.R[0])
    t = traj.t
    roll = np.deg2rad(3.0) * np.sin(np.pi * t)
    R = matrix_from_rpy(np.stack([roll, np.full_like(t, np.deg2rad(5.0)), 0 * t], 1))
    assert np.allclose(traj.R, R @ h.R[0], atol=1e-14)
    assert np.allclose(traj.o2[:, 2], h.o2[0, 2] + 0.1 + 0.02 * np.cos(2 * np.pi * t))


def test_a_pose_out_of_reach_stops_the_path(paper):
    """A path whose poses leave the legs' reach at step 10 stops there, with that reason."""
    from dataclasses import replace

    from wscli.motion import follow

    sim, b = paper
    h = sim.home
    traj = load_trajectory(PAPER_PATH, h.o2[0], h.R[0])
    o2 = traj.o2.copy()
    o2[10:, 2] = 3.0  # three metres up: no leg reaches
    q, stop = follow(sim, replace(traj, o2=o2))
    assert stop.what == "unreachable" and stop.step == 10
    assert np.isfinite(q[:10]).all() and np.isnan(q[10:]).all()
