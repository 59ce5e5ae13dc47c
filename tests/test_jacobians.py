"""Jacobians against finite differences of the forward kinematics, and singularity indicators
on constructed singular configurations."""

import dataclasses

import numpy as np
from helpers import fold_pose, machine, random_actuators

from wscli.kinematics.jacobians import (
    condition_below,
    inverse_conditioning,
    outer_jacobians,
    singularity,
    spm_jacobian,
)
from wscli.kinematics.mechanisms import outer_constraint_residuals
from wscli.kinematics.simulator import Simulator
from wscli.rotations import vee

H = 1e-6


def _twist(plus_o, minus_o, plus_R, minus_R, R):
    v = (plus_o - minus_o) / (2 * H)
    w = vee((plus_R - minus_R) / (2 * H) @ np.swapaxes(R, 1, 2))
    return np.concatenate([v, w], axis=1)


def _jac(sim, q):
    res = sim.fk(q)
    return res, spm_jacobian(sim.machine, q, res.outer.o, res.outer.R, res.inner.o, res.inner.R)


def test_spm_inverse_jacobian_inverts_the_fk_derivative(sim):
    q = random_actuators(sim.machine, 30, seed=20)
    res, jac = _jac(sim, q)
    q, res_ok = q[res.assembled], res.assembled
    J = jac.J[res_ok]
    J_fwd = np.zeros((len(q), 6, 6))
    for k in range(6):
        dq = np.zeros(6)
        dq[k] = H
        a, b = sim.fk(q + dq), sim.fk(q - dq)
        J_fwd[:, :, k] = _twist(a.o2, b.o2, a.R, b.R, res.R[res_ok])
    np.testing.assert_allclose(J @ J_fwd, np.broadcast_to(np.eye(6), J.shape), atol=1e-6)


def test_mechanism_jacobians_match_finite_differences(sim):
    q = random_actuators(sim.machine, 30, seed=21)
    res, jac = _jac(sim, q)
    ok = res.assembled
    for k in range(3):
        dq = np.zeros(3)
        dq[k] = H
        for fk, mech, part, arg in ((sim.outer_fk, jac.outer, res.outer, q[:, :3]),
                                    (sim.inner_fk, jac.inner, res.inner, q[:, 3:])):
            a, b = fk(arg + dq), fk(arg - dq)
            t = _twist(a.o, b.o, a.R, b.R, part.R)
            lhs = np.einsum("nij,nj->ni", mech.Phi_x, t)[ok]
            rhs = np.zeros((ok.sum(), 6))
            rhs[:, k] = mech.Phi_q[ok, k]  # actuation row k; constraint rows stay zero
            np.testing.assert_allclose(lhs, rhs, atol=1e-7)


def test_home_is_regular_for_each_module_but_a_coupling_singularity(sims):
    """At the level home both modules move in {vz, wx, wy}: neither is singular, yet the
    stacked machine loses yaw and its split matrix is singular."""
    for sim in sims.values():
        m = sim.machine
        res, jac = _jac(sim, m.home[None])
        ind = singularity(m, jac, m.e1)
        assert ind.outer_inverse[0] > 0.3
        assert ind.outer_direct[0] > 0.1
        assert ind.inner_direct[0] > 0.1
        assert ind.coupling[0] < 1e-12
        assert np.isnan(jac.J).all()
        # A tilted pose is regular.
        q = m.home + np.array([-0.1, 0.05, 0.08, 0.05, -0.1, 0.02])
        ind = singularity(m, _jac(sim, q[None])[1], m.e1)
        assert ind.coupling[0] > 1e-3


def test_inverse_indicator_vanishes_at_a_stretched_leg():
    """Leg 1 of the paper design stretches straight near theta_1 = 82 deg: bisect on the sign
    of Phi_q and the type I indicator must go to zero while the direct one stays up."""
    m = dataclasses.replace(machine("paper"), theta_limits=(np.deg2rad(5.0), np.deg2rad(175.0)))
    sim = Simulator(m)

    def phi_q(th1):
        theta = np.array([[th1, m.home_theta[1], m.home_theta[2]]])
        p = sim.outer_fk(theta)
        assert p.assembled[0]
        return outer_jacobians(m, theta, p.o, p.R), p

    a, b = np.deg2rad(75.0), np.deg2rad(95.0)
    assert np.sign(phi_q(a)[0].Phi_q[0, 0]) != np.sign(phi_q(b)[0].Phi_q[0, 0])
    for _ in range(50):
        mid = 0.5 * (a + b)
        same = np.sign(phi_q(mid)[0].Phi_q[0, 0]) == np.sign(phi_q(a)[0].Phi_q[0, 0])
        a, b = (mid, b) if same else (a, mid)
    jac, _ = phi_q(a)
    assert abs(jac.Phi_q[0, 0]) / (m.d1[0] * m.d2[0]) < 1e-9
    assert inverse_conditioning(jac.Phi_x, m.e1)[0] > 0.1


def test_direct_indicator_vanishes_at_the_fold(sims):
    """Long-links at the fold (bisected onto it, see conftest.fold_pose): the 3-RRS direct
    indicator goes to zero there and its type I indicator does not."""
    sim = sims["long-links"]
    m = sim.machine
    theta, o1, R1 = fold_pose(sim)
    assert np.abs(outer_constraint_residuals(m, theta, o1, R1)).max() < 1e-10
    jac = outer_jacobians(m, theta, o1, R1)
    direct = inverse_conditioning(jac.Phi_x, m.e1)[0]
    home = sim.home
    home_direct = inverse_conditioning(
        outer_jacobians(m, m.home_theta[None], home.outer.o, home.outer.R).Phi_x, m.e1)[0]
    assert direct < 1e-4 * home_direct
    assert np.min(np.abs(jac.Phi_q) / (m.d1 * m.d2)) > 0.1


def test_condition_below_gives_numpys_booleans_at_every_condition_number():
    """condition_below(M, 1e12) against np.linalg.cond(M) < 1e12 on 6 x 6 matrices of known
    condition numbers from 1 to 1e17 (random singular vectors), many within 1 % of the
    limit, with an exactly singular one among them and without."""
    rng = np.random.default_rng(21)
    n = 4000
    kappa = np.concatenate([np.geomspace(1.0, 1e17, n // 2),
                            1e12 * rng.uniform(0.99, 1.01, n // 2)])
    U = np.linalg.qr(rng.normal(size=(n, 6, 6)))[0]
    V = np.linalg.qr(rng.normal(size=(n, 6, 6)))[0]
    s = np.geomspace(np.ones(n), 1.0 / kappa, 6, axis=1) * rng.uniform(0.1, 10.0, (n, 1))
    M = (U * s[:, None, :]) @ np.swapaxes(V, 1, 2)
    expected = np.linalg.cond(M) < 1e12
    assert 0.2 < expected.mean() < 0.8
    np.testing.assert_array_equal(condition_below(M, 1e12), expected)
    singular = np.concatenate([M, np.zeros((1, 6, 6))])
    np.testing.assert_array_equal(condition_below(singular, 1e12),
                                  np.linalg.cond(singular) < 1e12)
