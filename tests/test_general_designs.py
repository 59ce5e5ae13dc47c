"""General designs of the family (E2 != e1, an inner base raised, lowered or twisted in {n11},
per-leg links and limits): forward kinematics against the joint constraints, the closed forms of
DESIGN.md s.4, IK/FK round trips, completeness of the IK against a many-start Newton solver, and
the S-PM Jacobian against finite differences."""

import dataclasses
from functools import cache

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from wscli.config import load_design
from wscli.geometry import AXES, Machine
from wscli.kinematics import ik
from wscli.kinematics.branch import HomeNotAssembled
from wscli.kinematics.jacobians import spm_jacobian
from wscli.kinematics.mechanisms import inner_constraint_residuals, outer_constraint_residuals
from wscli.kinematics.simulator import Simulator
from wscli.rotations import euler_xyx_from_matrix, vee

SQRT3 = np.sqrt(3.0)
#: u_j = (cos phi_j, sin phi_j, 0) at phi_j = -30, 90, 210 deg (DESIGN.md s.1), one per row;
#: computed here, not taken from wscli, so the first-principles checks stand on their own.
PHI = np.deg2rad([-30.0, 90.0, 210.0])
U = np.stack([np.cos(PHI), np.sin(PHI), np.zeros(3)], axis=1)
EZ = np.array([0.0, 0.0, 1.0])
CONSTRAINT = 1e-10  # [m], every returned pose's joint constraints
SAME = 1e-12  # NumPy and compiled paths, sample by sample
ROUND_TRIP = 1e-9  # IK(FK) and FK(IK) [rad, m]

PAPER = Machine.from_design(load_design())
DESIGNS = {
    "small-inner-base": {"E2": 0.7 / SQRT3},
    "raised-inner-base": {"inner_offset": 0.3},
    "lowered-inner-base": {"inner_offset": -0.3},
    "twisted-inner-base": {"inner_twist": np.deg2rad(20.0)},
    "per-leg-links": {"d1": np.array([0.6, 0.65, 0.58]), "d2": np.array([1.1, 1.05, 1.12])},
    "per-leg-r-limits": {"r_limits": (np.array([1.0, 1.0, 1.0]), np.array([1.5, 1.4, 1.5]))},
}
DESIGNS["everything"] = {k: v for changes in DESIGNS.values() for k, v in changes.items()
                         if k != "inner_offset"} | {"inner_offset": 0.3}


@cache
def general_sim(name: str) -> Simulator:
    """The simulator of one design of DESIGNS, built once per session."""
    return Simulator(dataclasses.replace(PAPER, name=name, **DESIGNS[name]))


def _rz(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _at(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R (N, 3, 3) applied to each row of v (3, 3) (one vector per leg) -> (N, 3, 3)."""
    return np.einsum("nik,jk->nji", R, v)


def _first_principles(m: Machine, q, o1, R1, o2, R) -> np.ndarray:
    """(N, 12) joint-constraint residuals [m] from the poses alone (DESIGN.md s.1, 2): outer
    plane R_j . B_1j and link |B_1j - C_1j| - d2_j, inner plane (R R_j) . (B_2j - A_2j) and leg
    |B_2j - A_2j| - r_j, with A_2j = o1 + R1 (t + Q E2 u_j) and B_2j = o2 + R e2 u_j in {n10}."""
    theta, r = q[:, :3], q[:, 3:]
    B1 = o1[:, None, :] + m.e1 * _at(R1, U)
    C1 = (m.E1 * U + m.d1[:, None] * (np.cos(theta)[..., None] * -U
                                      + np.sin(theta)[..., None] * EZ))
    outer_plane = np.einsum("jk,njk->nj", AXES, B1)
    link = np.linalg.norm(B1 - C1, axis=2) - m.d2
    t, Q = np.array([0.0, 0.0, m.inner_offset]), _rz(m.inner_twist)
    A2 = o1[:, None, :] + _at(R1, t + m.E2 * U @ Q.T)
    B2 = o2[:, None, :] + m.e2 * _at(R, U)
    leg = B2 - A2
    inner_plane = np.sum(_at(R, AXES) * leg, axis=2)
    length = np.linalg.norm(leg, axis=2) - r
    return np.concatenate([outer_plane, link, inner_plane, length], axis=1)


def _assert_rotations(R: np.ndarray):
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


@pytest.mark.parametrize("name", list(DESIGNS))
def test_fk_poses_satisfy_every_joint_constraint(name, monkeypatch):
    """FK (NumPy and compiled) satisfies both mechanisms' constraints; the paths agree."""
    sim = general_sim(name)
    m = sim.machine
    q = np.random.default_rng(101).uniform(m.lower, m.upper, size=(3000, 6))
    with monkeypatch.context() as patch:
        patch.setenv("WSCLI_KERNEL", "numpy")
        plain = sim.fk(q)
    compiled = sim.fk(q, bulk=True)
    for res in (plain, compiled):
        ok = res.assembled
        assert ok.sum() > 0.9 * len(q), f"{name}: only {ok.sum()} of {len(q)} assemble"
        assert np.isnan(res.o2[~ok]).all() and np.isnan(res.R[~ok]).all()
        o1, R1, o2l, R2 = res.outer.o[ok], res.outer.R[ok], res.inner.o[ok], res.inner.R[ok]
        _assert_rotations(res.R[ok])
        outer = outer_constraint_residuals(m, q[ok, :3], o1, R1)
        inner = inner_constraint_residuals(m, q[ok, 3:], o2l, R2)
        assert np.abs(outer).max() < CONSTRAINT and np.abs(inner).max() < CONSTRAINT
        own = _first_principles(m, q[ok], o1, R1, res.o2[ok], res.R[ok])
        worst = np.abs(own).max(axis=0)
        assert worst.max() < CONSTRAINT, f"{name}: residuals per constraint {worst}"
    np.testing.assert_array_equal(plain.assembled, compiled.assembled)
    ok = plain.assembled
    for a, b in ((plain.o2, compiled.o2), (plain.R, compiled.R),
                 (plain.outer.o, compiled.outer.o), (plain.outer.R, compiled.outer.R),
                 (plain.inner.o, compiled.inner.o), (plain.inner.R, compiled.inner.R)):
        np.testing.assert_allclose(a[ok], b[ok], rtol=0.0, atol=SAME)


@pytest.mark.parametrize("name", list(DESIGNS))
def test_closed_forms_hold_on_general_designs(name):
    """Outer pose obeys Eq. 16-18 and inner pose in {n20} Eq. 20 (with E2) on every design."""
    # Eq. 20 needs only the three SPR revolute planes, so it holds with per-leg links and limits
    # too (the 3-SPR has no per-leg geometry); the equal-leg designs are among those checked.
    sim = general_sim(name)
    m = sim.machine
    q = np.random.default_rng(102).uniform(m.lower, m.upper, size=(2000, 6))
    res = sim.fk(q)
    ok = res.assembled
    assert ok.sum() > 0.9 * len(q)
    for R, o, radius, kind in ((res.outer.R[ok], res.outer.o[ok], m.e1, "outer"),
                               (res.inner.R[ok], res.inner.o[ok], m.E2, "inner")):
        # Eq. 16c, 17a: alpha == lambda, on the matrix entries.
        np.testing.assert_allclose(R[:, 1, 0], R[:, 0, 1], atol=1e-12, err_msg=kind)
        np.testing.assert_allclose(R[:, 2, 0], -R[:, 0, 2], atol=1e-12, err_msg=kind)
        np.testing.assert_allclose(R[:, 2, 1], -R[:, 1, 2], atol=1e-12, err_msg=kind)
        angles = euler_xyx_from_matrix(R)
        tilted = np.abs(np.sin(angles[:, 1])) > 1e-3  # alpha, lambda separable
        assert tilted.sum() > 0.9 * len(R)
        a, b, lam = angles[tilted].T
        np.testing.assert_allclose(lam, a, atol=1e-9, err_msg=kind)
        sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
        X, Y, Z = o[tilted].T
        if kind == "outer":  # Eq. 16a, 16b, 18
            np.testing.assert_allclose(X, -radius * sa * sb, atol=CONSTRAINT)
            np.testing.assert_allclose(Y, radius * (ca**2 - sa**2 * cb - cb) / 2, atol=CONSTRAINT)
        else:  # Eq. 20, in {n20}, with E2
            D = 2.0 * (-sa**2 + ca**2 * cb)
            E2 = radius
            np.testing.assert_allclose(
                X, (E2 * sa * sb * (3 * (ca**2 - sa**2 * cb) - cb) + 2 * Z * sb * ca) / D,
                atol=CONSTRAINT)
            np.testing.assert_allclose(
                Y, (E2 * cb * (cb - ca**2 + sa**2 * cb) - 2 * E2 * sa**2 * sb**2
                    - 2 * Z * ca * sa * (1 + cb)) / D, atol=CONSTRAINT)


def _random_design(ratio, offset, twist_deg, d1_scale, d2_scale) -> Machine:
    return dataclasses.replace(
        PAPER, name="random", E2=ratio * PAPER.e1, inner_offset=offset,
        inner_twist=np.deg2rad(twist_deg), d1=PAPER.d1 * np.asarray(d1_scale),
        d2=PAPER.d2 * np.asarray(d2_scale))


def _not_level(R: np.ndarray) -> np.ndarray:
    """(N,) the chair is tilted: some inner revolute axis R R_j leaves the horizontal."""
    return np.max(np.abs(_at(R, AXES)[..., 2]), axis=1) > 1e-6


_scales = st.lists(st.floats(0.95, 1.05), min_size=3, max_size=3)


@settings(max_examples=12, deadline=None, database=None)
@example(ratio=1.0, offset=0.0, twist_deg=0.0, d1_scale=[1.0] * 3, d2_scale=[1.0] * 3, seed=0)
@example(ratio=0.75, offset=-0.4, twist_deg=-30.0, d1_scale=[0.95, 1.05, 1.0],
         d2_scale=[1.05, 0.95, 1.0], seed=1)
@example(ratio=0.875, offset=0.390625, twist_deg=0.0, d1_scale=[1.0, 0.951171875, 1.03125],
         d2_scale=[1.0, 0.982421875, 1.0], seed=1464)  # a sample with |J| ~ 3e6
@given(ratio=st.floats(0.75, 1.25), offset=st.floats(-0.4, 0.4),
       twist_deg=st.floats(-30.0, 30.0), d1_scale=_scales, d2_scale=_scales,
       seed=st.integers(0, 2**32 - 1))
def test_ik_and_fk_round_trip_on_random_designs(ratio, offset, twist_deg, d1_scale, d2_scale,
                                                seed):
    """IK(FK) recovers the actuators and FK(IK) the pose on random designs (solve, home_ik)."""
    m = _random_design(ratio, offset, twist_deg, d1_scale, d2_scale)
    try:
        sim = Simulator(m)
    except HomeNotAssembled:
        assume(False)
    q = np.random.default_rng(seed).uniform(m.lower, m.upper, size=(6, 6))
    res = sim.fk(q)
    keep = np.flatnonzero(res.assembled & _not_level(res.R))
    assume(len(keep) > 0)  # every sample a level pose or beyond a fold: nothing to invert
    # Near a singular pose the pose pins the actuators only to |J| times its own rounding
    # (~1e-15): there the actuator tolerance widens to 1e-13 |J| (|J| ~ 1e6 has been met).
    J = spm_jacobian(m, q, res.outer.o, res.outer.R, res.inner.o, res.inner.R).J
    gain = np.abs(J).max(axis=(1, 2))
    tol = np.where(np.isfinite(gain), np.maximum(ROUND_TRIP, 1e-13 * gain), 1e-6)
    for k in keep:
        sols = ik.solve_ik(sim, res.o2[k], res.R[k])
        gaps = [float(np.max(np.abs(s.q - q[k]))) for s in sols]
        assert gaps and min(gaps) < tol[k], (
            f"{m}: q {q[k].tolist()} not among the {len(sols)} solutions (gaps {gaps}, "
            f"tolerance {tol[k]:.3g})")
        home = [s for s in sols if s.home_branch]
        assert home
        back = sim.fk(np.array([s.q for s in home]))
        assert back.assembled.all()
        np.testing.assert_allclose(back.o2, np.broadcast_to(res.o2[k], back.o2.shape),
                                   atol=ROUND_TRIP)
        np.testing.assert_allclose(back.R, np.broadcast_to(res.R[k], back.R.shape),
                                   atol=ROUND_TRIP)
    batch = ik.home_ik(sim, res.o2[keep], res.R[keep])
    assert np.all(batch.status == ik.REACHABLE), batch.status
    # Several home-branch actuator sets may reach a pose: compare poses, not actuators.
    back = sim.fk(batch.q)
    assert back.assembled.all()
    np.testing.assert_allclose(back.o2, res.o2[keep], atol=ROUND_TRIP)
    np.testing.assert_allclose(back.R, res.R[keep], atol=ROUND_TRIP)


# -- completeness of the IK: a many-start Newton solver on the outer platform pose -------------

NEWTON_STARTS = 3000
NEWTON_STEPS = 60
NEWTON_MAX_STEP = 0.3  # [m, rad]
ROOT = 1e-12  # [m], a converged root


def _platform_equations(m: Machine, o1, R1, o2, R):
    """The six equations in the outer platform pose (o1 (K, 3), R1 (K, 3, 3)) for one terminal
    pose (o2 (3,), R (3, 3)), and their Jacobian by (do1, dw) with R1 -> exp([dw]) R1:
    outer planes R_j . (o1 + e1 R1 u_j) and inner revolute planes (R R_j) . (B_2j - A_2j),
    A_2j = o1 + R1 (t + Q E2 u_j). returns F (K, 6) [m], J (K, 6, 6)."""
    n = AXES @ R.T  # rows n_j = R R_j
    B2 = o2 + m.e2 * U @ R.T
    p = np.array([0.0, 0.0, m.inner_offset]) + m.E2 * U @ _rz(m.inner_twist).T  # in {n11}
    arm1, arm2 = m.e1 * _at(R1, U), _at(R1, p)  # R1 e1 u_j, R1 p_j
    F = np.concatenate([np.einsum("jk,njk->nj", AXES, o1[:, None, :] + arm1),
                        np.einsum("jk,njk->nj", n, B2 - o1[:, None, :] - arm2)], axis=1)
    J = np.empty((len(o1), 6, 6))
    J[:, :3, :3], J[:, 3:, :3] = AXES, -n
    J[:, :3, 3:] = np.cross(arm1, AXES)  # d(R_j . (w x a)) = w . (a x R_j)
    J[:, 3:, 3:] = -np.cross(arm2, n)
    return F, J


def _newton_roots(m: Machine, o2, R, seed: int):
    """Roots (o1 (K, 3), R1 (K, 3, 3)) of :func:`_platform_equations` reached by damped
    Newton from NEWTON_STARTS random starts (uniform o1 in a box, uniform R1 in SO(3))."""
    rng = np.random.default_rng(seed)
    o1 = rng.uniform([-1.5, -1.5, -1.0], [1.5, 1.5, 3.0], size=(NEWTON_STARTS, 3))
    R1 = Rotation.from_quat(rng.normal(size=(NEWTON_STARTS, 4))).as_matrix()
    for _ in range(NEWTON_STEPS):
        F, J = _platform_equations(m, o1, R1, o2, R)
        regular = np.abs(np.linalg.det(J)) > 1e-14
        step = np.zeros((len(o1), 6))
        step[regular] = -np.linalg.solve(J[regular], F[regular, :, None])[..., 0]
        big = np.max(np.abs(step), axis=1, keepdims=True)
        step *= np.minimum(1.0, NEWTON_MAX_STEP / np.maximum(big, 1e-300))
        o1 = o1 + step[:, :3]
        R1 = Rotation.from_rotvec(step[:, 3:]).as_matrix() @ R1
    F, _ = _platform_equations(m, o1, R1, o2, R)
    root = np.abs(F).max(axis=1) < ROOT
    return o1[root], R1[root]


def _feasible(m: Machine, o1, R1) -> np.ndarray:
    """(K,) every RRS leg reaches its joint (planar two-link distance from A_1j = E1 u_j to
    B_1j within [|d1 - d2|, d1 + d2]) and R1 tilts less than 90 deg."""
    B1 = o1[:, None, :] + m.e1 * _at(R1, U)
    L = np.linalg.norm(B1 - m.E1 * U, axis=2)
    reach = np.all((L >= np.abs(m.d1 - m.d2)) & (L <= m.d1 + m.d2), axis=1)
    return reach & (R1[:, 2, 2] > 0.0)


def _distinct(o1, R1, tol=1e-7):
    """One representative of each cluster of equal poses (o1, R1)."""
    keep = []
    for k in range(len(o1)):
        if not any(np.max(np.abs(o1[k] - o1[j])) < tol and np.max(np.abs(R1[k] - R1[j])) < tol
                   for j in keep):
            keep.append(k)
    return o1[keep], R1[keep]


@cache
def _completeness_cases():
    """For a few random designs and a few non-level poses each (FK of random actuators): the
    design, the actuators, the pose, the outer pose FK gives, the feasible distinct Newton
    roots, and solve_ik's solutions."""
    rng = np.random.default_rng(104)
    cases = []
    while len(cases) < 9:
        m = _random_design(rng.uniform(0.75, 1.25), rng.uniform(-0.4, 0.4),
                           rng.uniform(-30.0, 30.0), rng.uniform(0.95, 1.05, 3),
                           rng.uniform(0.95, 1.05, 3))
        try:
            sim = Simulator(m)
        except HomeNotAssembled:
            continue
        q = rng.uniform(m.lower, m.upper, size=(3, 6))
        res = sim.fk(q)
        for k in np.flatnonzero(res.assembled & _not_level(res.R)):
            o1, R1 = _newton_roots(m, res.o2[k], res.R[k], seed=len(cases))
            o1, R1 = _distinct(*(x[_feasible(m, o1, R1)] for x in (o1, R1)))
            cases.append((m, q[k], res.o2[k], res.R[k], res.outer.o[k], res.outer.R[k], o1,
                          R1, ik.solve_ik(sim, res.o2[k], res.R[k])))
    return cases


def _half_turn(R1: np.ndarray) -> np.ndarray:
    """(K,) R1 is not a turn about a horizontal axis (not Rx(a) Ry(b) Rx(a), DESIGN.md s.6)."""
    return np.abs(R1[:, 2, 0] + R1[:, 0, 2]) + np.abs(R1[:, 2, 1] + R1[:, 1, 2]) > 1e-6


def _same_pose(o1, R1, o1_ref, R1_ref) -> bool:
    return bool(np.max(np.abs(o1 - o1_ref)) < 1e-7 and np.max(np.abs(R1 - R1_ref)) < 1e-7)


def test_ik_finds_every_feasible_outer_platform_pose():
    """solve_ik returns every feasible root of the six platform equations (many-start Newton)."""
    cases = _completeness_cases()
    missed, roots, half_turns = [], 0, 0
    for m, q, o2, R, o1_fk, R1_fk, o1_roots, R1_roots, sols in cases:
        # The Newton solver itself: it finds the outer pose the forward kinematics gives.
        assert any(_same_pose(o1, R1, o1_fk, R1_fk) for o1, R1 in zip(o1_roots, R1_roots,
                                                                      strict=True))
        roots += len(o1_roots)
        half_turns += int(_half_turn(R1_roots).sum())
        for o1, R1 in zip(o1_roots, R1_roots, strict=True):
            if not any(_same_pose(s.o1, s.R1, o1, R1) for s in sols):
                missed.append(f"design E2={float(m.E2)!r} inner_offset={float(m.inner_offset)!r} "
                              f"inner_twist={float(m.inner_twist)!r} d1={m.d1.tolist()} "
                              f"d2={m.d2.tolist()}, q={q.tolist()} (o2={o2.tolist()}, "
                              f"R={R.tolist()}): root o1={o1.tolist()} "
                              f"R1={R1.tolist()} (half-turn: {bool(_half_turn(R1[None])[0])}); "
                              f"solve_ik gave o1 {[s.o1.tolist() for s in sols]}")
    assert not missed, f"{len(missed)} of {roots} roots missed:\n" + "\n".join(missed)
    # The seeded cases include a feasible half-turn root, so both families of outer rotations
    # that satisfy the plane constraints (DESIGN.md s.6) are exercised.
    assert half_turns >= 1


# -- the S-PM inverse Jacobian against finite differences --------------------------------------

H = 1e-6


@pytest.mark.parametrize("name", ["small-inner-base", "raised-inner-base", "lowered-inner-base",
                                  "twisted-inner-base", "everything"])
def test_spm_jacobian_inverts_the_finite_difference_twists(name):
    """J maps the FD terminal twist of each actuator perturbation e_k back to e_k."""
    sim = general_sim(name)
    m = sim.machine
    q = np.random.default_rng(105).uniform(m.lower, m.upper, size=(40, 6))
    res = sim.fk(q)
    J = spm_jacobian(m, q, res.outer.o, res.outer.R, res.inner.o, res.inner.R).J
    regular = res.assembled & _not_level(res.R) & np.isfinite(J).all(axis=(1, 2))
    # FD error in J @ twist grows like cond(J) * 1e-11: keep the well-conditioned samples.
    regular[regular] &= np.linalg.cond(J[regular]) < 1e4
    assert regular.sum() >= 20, f"{name}: only {regular.sum()} regular samples"
    q, J, R = q[regular], J[regular], res.R[regular]
    twists = np.empty((len(q), 6, 6))  # column k: terminal twist (v, omega) per unit q_k
    for k in range(6):
        dq = np.zeros(6)
        dq[k] = H
        plus, minus = sim.fk(q + dq), sim.fk(q - dq)
        assert plus.assembled.all() and minus.assembled.all()
        twists[:, :3, k] = (plus.o2 - minus.o2) / (2 * H)
        twists[:, 3:, k] = vee((plus.R - minus.R) / (2 * H) @ np.swapaxes(R, 1, 2))
    error = np.abs(J @ twists - np.eye(6)).max(axis=(1, 2))
    assert error.max() < 1e-6, f"{name}: worst {error.max():.3g} at q {q[np.argmax(error)]}"
    inverse = np.linalg.inv(J)
    relative = np.linalg.norm(twists - inverse, axis=(1, 2)) / np.linalg.norm(inverse, axis=(1, 2))
    assert relative.max() < 1e-6, f"{name}: twists differ from J^-1 by {relative.max():.3g}"


# -- the home branch of the inner 3-SPR, against a continuation of our own ----------------------


def _inner_equations(m: Machine, o, R2, r):
    """The six 3-SPR joint constraints in {n20} at poses (o (N, 3), R2 (N, 3, 3)): leg length
    |B_2j - A_2j| - r_j and revolute plane (R2 R_j) . (B_2j - A_2j), with A_2j = E2 u_j and
    B_2j = o + e2 R2 u_j; and their Jacobian by (do, dw), R2 -> exp([dw]) R2.
    returns F (N, 6) [m], J (N, 6, 6)."""
    arm = m.e2 * _at(R2, U)
    leg = o[:, None, :] + arm - m.E2 * U
    length = np.linalg.norm(leg, axis=2)
    n = _at(R2, AXES)
    F = np.concatenate([length - r, np.sum(n * leg, axis=2)], axis=1)
    unit = leg / length[..., None]
    J = np.empty((len(o), 6, 6))
    J[:, :3, :3], J[:, 3:, :3] = unit, n
    J[:, :3, 3:] = np.cross(arm, unit)
    J[:, 3:, 3:] = np.cross(n, leg) + np.cross(arm, n)  # n and arm both turn with R2
    return F, J


def _continue_inner(m: Machine, o, R2, r0, r1, steps: int = 100):
    """Follow inner poses (o, R2) at leg lengths r0 (N, 3) along straight lines to r1 by
    Newton in small steps. ok (N,) where every step converges (residual < 1e-12 m) and det J
    keeps its sign (no fold crossed). returns (o, R2, ok)."""
    ok = np.ones(len(o), dtype=bool)
    sign = np.sign(np.linalg.det(_inner_equations(m, o, R2, r0)[1]))
    for k in range(1, steps + 1):
        r = r0 + (r1 - r0) * (k / steps)
        for _ in range(6):
            F, J = _inner_equations(m, o, R2, r)
            x = -np.linalg.solve(J, F[..., None])[..., 0]
            o, R2 = o + x[:, :3], Rotation.from_rotvec(x[:, 3:]).as_matrix() @ R2
        F, J = _inner_equations(m, o, R2, r)
        ok &= (np.abs(F).max(axis=1) < ROOT) & (np.sign(np.linalg.det(J)) == sign)
    return o, R2, ok


def test_inner_home_branch_reaches_the_r_box_with_E2_close_to_e2():
    """Inner FK assembles wherever a fold-free continuation from home reaches with E2 near
    e2, where the inner legs stand nearly vertical at home (the atlas needs the jump test's
    second-order allowance there: TOL.jump_curvature)."""
    m = dataclasses.replace(PAPER, name="E2-near-e2", E2=0.35)  # E2/e1 = 0.76, E2/e2 = 1.01
    sim = Simulator(m)
    r = np.random.default_rng(106).uniform(*m.r_limits, size=(40, 3))
    home = sim.inner_fk(m.home_r[None])
    n = len(r)
    o, R2, reached = _continue_inner(m, np.repeat(home.o, n, 0), np.repeat(home.R, n, 0),
                                     np.repeat(m.home_r[None], n, 0), r)
    assert reached.sum() > 0.8 * n  # our own continuation: the branch covers the box
    fk = sim.inner_fk(r[reached])
    assert fk.assembled.all(), (
        f"inner FK assembles {fk.assembled.sum()} of {reached.sum()} samples that a fold-free "
        f"continuation from home reaches, e.g. r = {r[reached][~fk.assembled][0].tolist()}")
    np.testing.assert_allclose(fk.o, o[reached], atol=1e-9)
    np.testing.assert_allclose(fk.R, R2[reached], atol=1e-9)
