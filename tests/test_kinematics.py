"""Forward kinematics and assembly modes: constraints, closed forms, branch, modes."""

import dataclasses

import numpy as np
import pytest
from helpers import machine, random_actuators

from wscli.geometry import RADIAL, box_of, lengths, turned_rows
from wscli.kinematics import branch
from wscli.kinematics.branch import BranchAtlas
from wscli.kinematics.mechanisms import (
    InnerFamily,
    OuterFamily,
    inner_constraint_residuals,
    outer_constraint_residuals,
)
from wscli.kinematics.triangle import (
    all_modes,
    cyclic_det,
    jacobian_psi,
    newton,
    points,
    residual,
    track,
)
from wscli.rotations import euler_xyx_from_matrix
from wscli.tolerances import TOL


def test_turned_rows_turns_each_row_by_each_rotation():
    rng = np.random.default_rng(5)
    R = rng.standard_normal((7, 4, 3, 3))  # any leading shape, any matrices
    V = np.vstack([RADIAL, rng.standard_normal((2, 3))])
    out = turned_rows(R, V)
    assert out.shape == (7, 4, 5, 3)
    for a, b, j in np.ndindex(7, 4, 5):
        assert np.allclose(out[a, b, j], R[a, b] @ V[j], rtol=0, atol=1e-14)


def test_lengths_are_numpys_norms_bit_for_bit():
    rng = np.random.default_rng(6)
    v = rng.standard_normal((50, 7, 3)) * np.logspace(-150, 150, 7)[:, None]
    assert np.array_equal(lengths(v), np.linalg.norm(v, axis=-1))
    assert np.array_equal(lengths(v[0], keepdims=True), np.linalg.norm(v[0], axis=1,
                                                                        keepdims=True))


def test_box_of_is_each_columns_min_and_max():
    x = np.random.default_rng(7).standard_normal((1001, 3))
    lo, hi = box_of(x)
    assert np.array_equal(lo, x.min(axis=0)) and np.array_equal(hi, x.max(axis=0))
    x[5, 1] = np.nan  # NaN propagates as numpy's does
    assert np.isnan(box_of(x)[0][1]) and np.isnan(np.min(x, axis=0)[1])


def test_home_is_level_and_centred(sim):
    h = sim.home
    assert h.assembled[0]
    for R in (h.R[0], h.outer.R[0], h.inner.R[0]):
        np.testing.assert_allclose(R, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(h.o2[0, :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(h.outer.o[0, :2], 0.0, atol=1e-12)
    # Outer platform above the base, inner platform hanging below it (mounting: below).
    assert h.outer.o[0, 2] > 0.0 and h.inner.o[0, 2] < 0.0


def test_poses_satisfy_every_joint_constraint(sim):
    q = random_actuators(sim.machine, 5000, seed=1)
    res = sim.fk(q)
    m = sim.machine
    ok = res.assembled
    assert ok.sum() > 1000
    outer = outer_constraint_residuals(m, q[ok, :3], res.outer.o[ok], res.outer.R[ok])
    inner = inner_constraint_residuals(m, q[ok, 3:], res.inner.o[ok], res.inner.R[ok])
    assert np.abs(outer).max() < 1e-10
    assert np.abs(inner).max() < 1e-10
    for R in (res.outer.R[ok], res.inner.R[ok], res.R[ok]):
        np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape),
                                   atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    # Flagged samples carry no pose.
    assert np.all(np.isnan(res.o2[~ok]))


def test_superposition(sim):
    """Eq. 4a and 5b: R = R1 R2 and o2 = o1 + R1 o2_local."""
    res = sim.fk(random_actuators(sim.machine, 300, seed=2))
    ok = res.assembled
    np.testing.assert_allclose(res.R[ok], res.outer.R[ok] @ res.inner.R[ok], atol=1e-14)
    o2 = res.outer.o[ok] + np.einsum("nij,nj->ni", res.outer.R[ok], res.inner.o[ok])
    np.testing.assert_allclose(res.o2[ok], o2, atol=1e-14)


def test_outer_closed_form_relations(sim):
    """Eq. 16a-16c, 17a and 18a-18b on the 3-RRS poses."""
    m = sim.machine
    res = sim.outer_fk(random_actuators(m, 3000, seed=3)[:, :3])
    R, o = res.R[res.assembled], res.o[res.assembled]
    np.testing.assert_allclose(R[:, 1, 0], R[:, 0, 1], atol=1e-12)
    np.testing.assert_allclose(R[:, 2, 0], -R[:, 0, 2], atol=1e-12)
    np.testing.assert_allclose(R[:, 2, 1], -R[:, 1, 2], atol=1e-12)
    np.testing.assert_allclose(o[:, 0], -m.e1 * R[:, 0, 1], atol=1e-12)
    np.testing.assert_allclose(o[:, 1], m.e1 * (R[:, 1, 1] - R[:, 0, 0]) / 2, atol=1e-12)
    a, b, lam = euler_xyx_from_matrix(R).T
    regular = np.abs(np.sin(b)) > 1e-6
    np.testing.assert_allclose(a[regular], lam[regular], atol=1e-9)  # Eq. 17a
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    np.testing.assert_allclose(o[:, 0], -m.e1 * sa * sb, atol=1e-12)  # Eq. 18a
    np.testing.assert_allclose(o[:, 1], m.e1 * (ca**2 - sa**2 * cb - cb) / 2, atol=1e-12)


def test_inner_closed_form_relations(sim):
    """Eq. 19a and 20 on the 3-SPR poses in {n20}, and the inverse-pose form of DESIGN.md s.4."""
    m = sim.machine
    res = sim.inner_fk(random_actuators(m, 3000, seed=4)[:, 3:])
    R, o = res.R[res.assembled], res.o[res.assembled]
    np.testing.assert_allclose(R[:, 1, 0], R[:, 0, 1], atol=1e-12)
    np.testing.assert_allclose(R[:, 2, 0], -R[:, 0, 2], atol=1e-12)
    np.testing.assert_allclose(R[:, 2, 1], -R[:, 1, 2], atol=1e-12)
    a, b, _ = euler_xyx_from_matrix(R).T
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    D = 2 * (-sa**2 + ca**2 * cb)
    Z = o[:, 2]
    X = (m.E2 * sa * sb * (3 * (ca**2 - sa**2 * cb) - cb) + 2 * Z * sb * ca) / D
    Y = (m.E2 * cb * (cb - ca**2 + sa**2 * cb) - 2 * m.E2 * sa**2 * sb**2
         - 2 * Z * ca * sa * (1 + cb)) / D
    np.testing.assert_allclose(o[:, 0], X, atol=1e-10)
    np.testing.assert_allclose(o[:, 1], Y, atol=1e-10)
    Rt = np.swapaxes(R, 1, 2)
    o_inv = -np.einsum("nij,nj->ni", Rt, o)
    np.testing.assert_allclose(o_inv[:, 0], -m.E2 * Rt[:, 0, 1], atol=1e-12)
    np.testing.assert_allclose(o_inv[:, 1], m.E2 * (Rt[:, 1, 1] - Rt[:, 0, 0]) / 2, atol=1e-12)


def test_vectorised_equals_single_sample(sim):
    q = random_actuators(sim.machine, 40, seed=5)
    batch = sim.fk(q)
    for k in range(len(q)):
        one = sim.fk(q[k])
        assert one.assembled[0] == batch.assembled[k]
        if one.assembled[0]:
            np.testing.assert_allclose(one.o2[0], batch.o2[k], atol=1e-13)
            np.testing.assert_allclose(one.R[0], batch.R[k], atol=1e-13)


def test_paper_box_assembles_and_long_links_box_does_not(sims):
    q = random_actuators(sims["paper"].machine, 20000, seed=6)
    assert sims["paper"].fk(q).assembled.all()
    assert sims["paper"].outer_atlas.node_fraction == 1.0
    ll = sims["long-links"]
    frac = ll.outer_fk(random_actuators(ll.machine, 20000, seed=6)[:, :3]).assembled.mean()
    assert 0.3 < frac < 0.9
    assert ll.inner_atlas.node_fraction == 1.0


@pytest.mark.parametrize("which", ["outer", "inner"])
def test_all_modes_are_exactly_the_roots_newton_finds(sim, which):
    """all_modes against Newton from 3000 random starts, at home and at random actuators:
    every listed mode is a root, every root Newton finds is listed, and the home-branch
    pose is among them."""
    m = sim.machine
    rng = np.random.default_rng(7)
    q = np.vstack([m.home, random_actuators(m, 3, seed=8)])
    for qk6 in q:
        if which == "outer":
            family, qk, fk = sim.outer_family, qk6[:3], sim.outer_fk
            home_mode = sim.outer_modes(qk)[2]
        else:
            family, qk, fk = sim.inner_family, qk6[3:], sim.inner_fk
            home_mode = sim.inner_modes(qk)[2]
        if fk(qk).assembled[0]:
            assert home_mode is not None
        psi = all_modes(family.circles(qk.reshape(3, 1)), family.side)
        assert 0 < len(psi) <= 16
        listed = family.circles(np.repeat(qk[:, None], len(psi), axis=1))
        rho, z = points(np.cos(psi.T), np.sin(psi.T), listed)
        assert np.abs(residual(rho, z, family.side)).max() < 1e-12
        starts = rng.uniform(0, 2 * np.pi, size=(3, 3000))
        circ = family.circles(np.repeat(qk[:, None], 3000, axis=1))
        c, s, conv, _ = newton(np.cos(starts), np.sin(starts), circ, family.side, 40)
        found = np.arctan2(s[:, conv], c[:, conv]).T
        gap = np.abs((psi[None] - found[:, None] + np.pi) % (2 * np.pi) - np.pi).max(axis=2)
        assert gap.min(axis=1).max() < 1e-6  # every Newton root is listed
        assert gap.min(axis=0).max() < 1e-6  # every listed mode is found by Newton


@pytest.mark.parametrize("corner", [(0, 0, 1), (1, 0, 0), (0, 1, 0), (1, 1, 0), (0, 1, 1)])
def test_no_jump_across_the_fold(sims, corner):
    """Long-links: walk from home straight into the part of the box beyond the fold. Every
    pose returned is on the home branch (det sign of home, tiny residual) and varies
    continuously; past the fold the samples are flagged, not given another mode's pose."""
    sim = sims["long-links"]
    m = sim.machine
    lo, hi = m.theta_limits
    end = np.where(np.array(corner) == 1, hi, lo)  # tilting corners, cut off by the fold
    t = np.linspace(0.0, 1.0, 4001)[:, None]
    theta = m.home_theta + t * (end - m.home_theta)
    res = sim.outer_fk(theta)
    ok = res.assembled
    assert ok[0] and not ok[-1]
    last = np.flatnonzero(ok)[-1]
    assert ok[: last + 1].all()  # one connected run from home up to the fold
    # The same poses by fine continuation along the walk itself (the home branch by
    # definition): the atlas answer must be that one, not another mode's.
    atlas = sim.outer_atlas
    path_c, path_s, path_ok = track(sim.outer_family, np.repeat(atlas.home_q, len(t), axis=1),
                                    (np.repeat(atlas.home_cs[0], len(t), axis=1),
                                     np.repeat(atlas.home_cs[1], len(t), axis=1)),
                                    theta.T, atlas.sign, steps=400)
    assert path_ok[ok].all()
    c, s, _ = sim.outer_atlas.solve(theta[ok].T)
    np.testing.assert_allclose(c, path_c[:, ok], atol=1e-9)
    np.testing.assert_allclose(s, path_s[:, ok], atol=1e-9)
    circ = sim.outer_family.circles(theta[ok].T)
    rho, z = points(c, s, circ)
    det = cyclic_det(*jacobian_psi(c, s, circ, rho, z))
    assert np.all(np.sign(det) == sim.outer_atlas.sign)
    # The determinant falls towards zero as the walk nears the fold: this is a fold, not a
    # limit of the method.
    assert abs(det[-1]) < 0.05 * abs(det[0])


class _EveryPair(BranchAtlas):
    """The atlas's flood as it was first written: every (reached node, new neighbour) pair of a
    wavefront tracked, each new node keeping the first pair, in the flood's order, that
    tracked to it."""

    tracked = 0

    def _reach(self, fs, fd, rescued):
        c, s, ok = track(self.family, self.q[:, fs], (self.c[:, fs], self.s[:, fs]),
                         self.q[:, fd], self.sign, steps=2, curvature=self.curvature,
                         rescued=rescued)
        type(self).tracked += fs.size
        nodes, first = np.unique(fd[ok], return_index=True)
        pairs = np.flatnonzero(ok)[first]
        self.c[:, nodes], self.s[:, nodes] = c[:, pairs], s[:, pairs]
        self.ok[nodes] = True
        return pairs


@pytest.mark.parametrize("name", ["paper", "long-links"])
def test_the_atlas_flood_tracks_each_node_once_and_keeps_what_every_pair_gives(name, sims,
                                                                             monkeypatch):
    """The flood tracks a node from its first neighbour in the wavefront, and from the next
    only where that fails; the atlas is the one that tracking every pair gives, bit for bit.
    Long-links' outer box has a fold, so there pairs fail and are tried again."""
    sim = sims[name]
    m = sim.machine
    tracked = []

    def counted(*args, **kw):
        out = track(*args, **kw)
        if kw.get("steps") == 2:
            tracked.append((args[3].shape[1], int(out[2].sum())))
        return out

    monkeypatch.setattr(branch, "track", counted)
    atlas = BranchAtlas(sim.outer_family, *m.theta_limits, m.home_theta, upper_mode=True)
    monkeypatch.undo()
    pairs, reached = np.sum(tracked, axis=0)
    # One flood on both designs (paper's reaches every node, long-links' fold leaves the
    # allowance nothing to take): every node but the one next to home (tracked from home
    # itself) was reached by exactly one successful pair.
    assert reached == atlas.ok.sum() - 1
    _EveryPair.tracked = 0
    every = _EveryPair(sim.outer_family, *m.theta_limits, m.home_theta, upper_mode=True)
    # Measured: paper 104,544 pairs against 35,936; long-links 132,720 against 52,174.
    assert _EveryPair.tracked > 2.5 * pairs
    assert every.curvature == atlas.curvature
    np.testing.assert_array_equal(every.ok, atlas.ok)
    np.testing.assert_array_equal(every.c, atlas.c)
    np.testing.assert_array_equal(every.s, atlas.s)
    if name == "long-links":
        assert not atlas.ok.all() and pairs > reached


class _BothFloods(BranchAtlas):
    """The atlas as it was built before: the flood with the jump test's second-order
    allowance run wherever the plain one left nodes unreached."""

    floods = 0

    def _flood(self):
        type(self).floods += 1
        super()._flood()
        return True


class _CountedFloods(BranchAtlas):
    """The atlas as it is built now, counting its floods."""

    floods = 0

    def _flood(self):
        type(self).floods += 1
        return super()._flood()


def test_the_allowance_flood_runs_only_where_it_could_take_a_step_the_plain_one_refused():
    """Long-links' outer box is cut by its fold: the plain flood leaves 14,100 nodes
    unreached, and every step it refused there the allowance refuses too, so the second
    flood is not run; the atlas is the one that running it gives, bit for bit. Where the
    inner legs stand nearly vertical at home (E2 close to e2) the allowance does take steps
    the plain test refuses: there both floods run and the allowance is kept."""
    m = machine("long-links")
    _BothFloods.floods = 0
    both = _BothFloods(OuterFamily.of(m), *m.theta_limits, m.home_theta, upper_mode=True)
    assert _BothFloods.floods == 2
    _CountedFloods.floods = 0
    one = _CountedFloods(OuterFamily.of(m), *m.theta_limits, m.home_theta, upper_mode=True)
    assert not one.ok.all() and _CountedFloods.floods == 1
    assert both.curvature == one.curvature == 0.0
    for k in ("ok", "c", "s", "_rows", "_cell_ok"):
        np.testing.assert_array_equal(getattr(both, k), getattr(one, k))
    near = dataclasses.replace(machine("paper"), name="E2-near-e2", E2=0.35)
    inner = BranchAtlas(InnerFamily.of(near), *near.r_limits, near.home_r,
                        upper_mode=(near.mounting == "below"))
    assert inner.curvature == TOL.jump_curvature
