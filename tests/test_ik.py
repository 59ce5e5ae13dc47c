"""Inverse kinematics: round trips with the forward kinematics, the paper's example, limits."""

import dataclasses

import numpy as np
import pytest
from helpers import CONFIGS, machine, random_actuators, reference

from wscli.kinematics import ik
from wscli.kinematics import ik_general as general
from wscli.kinematics.ik import IKContinuum, solve_ik
from wscli.kinematics.simulator import Simulator
from wscli.rotations import matrix_from_euler_xyx


def test_ik_of_fk_recovers_the_actuators(sim):
    q = random_actuators(sim.machine, 40, seed=30)
    res = sim.fk(q)
    for k in np.flatnonzero(res.assembled):
        sols = solve_ik(sim, res.o2[k], res.R[k])
        assert len(sols) <= 8
        assert sols[0].home_branch and sols[0].within_limits
        np.testing.assert_allclose(sols[0].q, q[k], atol=1e-9)
        np.testing.assert_allclose(sols[0].o1, res.outer.o[k], atol=1e-9)


def test_fk_of_every_ik_solution_is_the_pose(sim):
    """Every solution satisfies all joint constraints; the home-branch ones map back by FK."""
    q = random_actuators(sim.machine, 10, seed=31)
    res = sim.fk(q)
    for k in np.flatnonzero(res.assembled):
        for s in solve_ik(sim, res.o2[k], res.R[k]):
            assert s.residual < 1e-10
            if s.home_branch:
                back = sim.fk(s.q[None])
                np.testing.assert_allclose(back.o2[0], res.o2[k], atol=1e-9)
                np.testing.assert_allclose(back.R[0], res.R[k], atol=1e-9)


def test_paper_section8_pose_is_reachable_within_limits(sims):
    sim = sims["paper"]
    pose = reference("paper")["section_8"]
    R = matrix_from_euler_xyx(np.deg2rad(pose["start_euler_xyx_deg"]))
    sols = solve_ik(sim, np.array(pose["start_position_m"]), R)
    best = sols[0]
    assert best.home_branch and best.within_limits
    m = sim.machine
    # "with every actuator well inside its limits" (DESIGN.md s.2)
    margin = np.minimum(best.q - m.lower, m.upper - best.q) / (m.upper - m.lower)
    assert margin.min() > 0.05


def test_level_pose_is_a_continuum_on_the_axis_and_unreachable_off_it(sims):
    """With E2 = e1 the level terminal sits on the z axis (the parasitic offsets of the two
    modules cancel, DESIGN.md s.4), reached by a continuum of actuator sets."""
    sim = sims["paper"]
    with pytest.raises(IKContinuum) as err:
        solve_ik(sim, sim.home.o2[0], np.eye(3))
    # The set it lists first lies as far inside the limits as home does (mid-range: 0.5).
    best = err.value.solutions[0]
    assert best.home_branch and general.margin(sim.machine, best.q) > 0.49
    assert solve_ik(sim, sim.home.o2[0] + [0.05, 0.0, 0.0], np.eye(3)) == []


def test_far_pose_has_no_solution(sims):
    R = matrix_from_euler_xyx(np.deg2rad([5.0, 10.0, 2.0]))
    assert solve_ik(sims["paper"], np.array([3.0, 0.0, 0.4]), R) == []


@pytest.mark.parametrize("name", ["paper", "long-links"])
def test_general_solver_finds_what_the_line_kernel_finds(sims, name):
    """On shared joints (E2 = e1) both reductions apply: the solver by the outer platform pose
    finds the same solutions as the line kernel of Section 3.1, to 1e-9."""
    sim = sims[name]
    q = random_actuators(sim.machine, 40, seed=21)
    fk = sim.fk(q)
    for k in np.flatnonzero(fk.assembled):
        o2, R = fk.o2[k], fk.R[k]
        lines = ik._lines(o2, R, sim.machine.e2)
        line = ik._solutions(sim, o2, R, *ik._line_candidates(sim.machine, o2, R, *lines))
        C, nz = general.coefficients(sim.machine, o2[None], R[None])
        found = ik._general_candidates(sim, o2[None], R[None], C, nz, ik._full_grid(sim))
        gen = ik._solutions(sim, o2, R, *found[1:5])
        assert not found[5].any()  # random poses: isolated roots, no continuum
        assert len(line) == len(gen) >= 1
        for a, b in zip(line, gen, strict=True):
            np.testing.assert_allclose(a.q, b.q, atol=1e-9)
            assert (a.home_branch, a.within_limits) == (b.home_branch, b.within_limits)


def test_designs_without_shared_joints_are_solved():
    """E2 != e1: the general solver returns the actuators the pose came from."""
    m = dataclasses.replace(machine("paper"), E2=0.4)
    sim = Simulator(m)
    q = random_actuators(m, 20, seed=22)
    fk = sim.fk(q)
    for k in np.flatnonzero(fk.assembled)[:10]:
        sols = solve_ik(sim, fk.o2[k], fk.R[k])
        assert min(np.abs(s.q - q[k]).max() for s in sols) < 1e-9


@pytest.mark.parametrize("name,twist", [("paper", 0.0), ("decoupled", 0.0), ("decoupled", 0.3)])
def test_the_compiled_best_heights_are_numpys(name, twist):
    """The level chair's best height along each continuum, compiled (batch.best_heights)
    against the NumPy search (general._best_heights): the same heights, margins to rounding,
    on both families of outer poses, for the paper's shared joints, a raised inner base and
    a raised and twisted one; level poses about home, searched over the whole reach and
    over a short span about Z = 0, where on some continua no height reaches."""
    from wscli.config import load_design
    from wscli.geometry import Machine
    from wscli.kinematics import batch

    m = dataclasses.replace(Machine.from_design(load_design(CONFIGS / f"{name}.yaml")),
                            inner_twist=twist)
    sim = Simulator(m)
    rng = np.random.default_rng(3)
    # With E2 = e1 the level chair stands on the z axis only (DESIGN.md s.4); raised, it
    # also moves sideways.
    side = 0.0 if m.shared_joints else 0.15
    o2 = sim.home.o2[0] + rng.uniform([-side, -side, -0.5], [side, side, 0.5], (20, 3))
    R = np.broadcast_to(sim.home.R[0], (20, 3, 3))
    C, nz = general.coefficients(m, o2, R)
    assert np.all(np.max(np.abs(nz), axis=1) < general.LEVEL)  # every pose level
    reach = float(np.max(m.d1 + m.d2)) + m.e1 + abs(m.inner_offset)
    seen = {general.TURNS: 0, general.HALF_TURNS: 0}
    found = unreached = 0
    for grid in ik._home_grid(sim) + ik._full_grid(sim):
        rows, a, b = general.level_roots(C, grid, m.e1)
        a, b = general.wrap(a, b)
        F = general.basis(a, b, m.e1, family=grid.family)
        # The whole reach, and a search about Z = 0 only, where the legs reach few heights.
        for span in (reach, 0.05):
            want_z, want_v = general._best_heights(m, a, b, o2[rows], R[rows], grid.family,
                                                   span)
            got_z, got_v = batch.best_heights(F, o2[rows], R[rows], m, general.HEIGHT_PASSES,
                                              span)
            assert np.array_equal(np.isnan(got_z), np.isnan(want_z))
            ok = ~np.isnan(want_z)
            assert np.abs(got_z - want_z)[ok].max(initial=0.0) <= 1e-12
            assert np.abs(got_v - want_v)[ok].max(initial=0.0) <= 1e-12
            assert np.all(got_v[~ok] == -np.inf) and np.all(want_v[~ok] == -np.inf)
            found, unreached = found + int(ok.sum()), unreached + int((~ok).sum())
        seen[grid.family] += len(rows)
    assert min(seen.values()) > 20 and found > 50 and unreached > 0, (seen, found, unreached)


@pytest.mark.parametrize("name", ["paper", "long-links"])
def test_the_compiled_newton_polish_is_numpys(sims, name, monkeypatch):
    """The line kernel's Newton polish of bracketed roots, compiled (batch.polish) against
    NumPy (ik._batch_polish with WSCLI_KERNEL=numpy): the same line parameters to the last
    bit on every candidate of assembled random poses, and the polished candidates are
    solutions (the three joints a triangle of side sqrt(3) e1, Eq. 10)."""
    from wscli.kinematics import batch

    sim = sims[name]
    q = random_actuators(sim.machine, 1500, seed=4)
    fk = sim.fk(q, bulk=True)
    p0, d, ok = ik._batch_lines(fk.o2[fk.assembled], fk.R[fk.assembled], sim.machine.e2)
    p0, d = p0[ok], d[ok]
    side = ik.SQRT3 * sim.machine.e1
    rows, t = ik._batch_candidates(p0, d, side, ik.BATCH_SAMPLES)
    p0, d = p0[rows], d[rows]
    assert len(t) >= ik.COMPILED_MIN_POSES
    got = batch.polish(t, p0, d, side, 3)
    monkeypatch.setenv("WSCLI_KERNEL", "numpy")
    want = ik._batch_polish(t, p0, d, side)
    assert np.array_equal(got, want, equal_nan=True)
    P = p0 + got[:, :, None] * d
    sides = np.linalg.norm(P - np.roll(P, -1, axis=1), axis=2)
    assert np.median(np.abs(sides - side)) < 1e-12
