"""The fibre least squares' compiled step and the per-cell seed kernel, each against an
independent computation: the step against the NumPy/LAPACK version it replaces (SVD of the
stacked rows) and against its defining properties; the per-cell minimum against a sort."""

import numpy as np
import pytest

from wscli.kinematics import fibre
from wscli.sweep.marking import cell_least


def _inputs(nr: int, k: int = 4000, seed: int = 3):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(k, nr, 6))
    C = rng.normal(size=(k, 3, 6))
    C[::7, 2] = 2.0 * C[::7, 0]  # a rank-deficient position Jacobian
    C[::11, :, 1] = 0.0  # an actuator that does not move o2
    r = rng.normal(size=(k, nr))
    c = 1e-3 * rng.normal(size=(k, 3))
    lam = 10.0 ** rng.uniform(-6, 3, k)
    u = rng.uniform(-0.2, 1.2, (k, 6)).clip(0.0, 1.0)  # a third at a limit
    good = rng.random(k) > 0.05
    return A, C, r, c, lam, u, good


@pytest.mark.parametrize("nr", [0, 2, 9])
@pytest.mark.parametrize("fixed", [None, [False, True, False, False, False, True]])
def test_compiled_step_equals_the_lapack_one(nr, fixed):
    A, C, r, c, lam, u, good = _inputs(nr)
    f = None if fixed is None else np.asarray(fixed)
    ref = fibre._step(A, C, r, c, lam, u, good, f)
    got = fibre.step(A, C, r, c, lam, u, good, f)
    scale = np.abs(ref).max(axis=1, keepdims=True) + 1e-12
    assert np.all(np.abs(got - ref) <= 1e-6 * scale)
    assert np.all(got[~good] == 0.0)
    if f is not None:
        assert np.all(got[:, f] == 0.0)


def test_compiled_step_restores_the_position_and_stays_in_its_null_space():
    """Away from the limits and with a full-rank C: C d = -c exactly (the least-norm
    restoring step plus a null-space step), and the objective falls along the null space."""
    A, C, r, c, lam, u, good = _inputs(2, seed=5)
    u = np.full_like(u, 0.5)
    full = np.linalg.matrix_rank(C) == 3
    d = fibre.step(A, C, r, c, np.full(len(u), 1e-9), u, good)
    keep = good & full
    assert np.abs(np.einsum("kij,kj->ki", C[keep], d[keep]) + c[keep]).max() < 1e-12
    # The null-space part minimises the linearised objective there: no null direction
    # lowers |r + A d| further (its gradient is orthogonal to the null space).
    _, _, Vt = np.linalg.svd(C[keep])
    Z = np.swapaxes(Vt[:, 3:], 1, 2)  # (k, 6, 3)
    grad = np.einsum("kai,ka->ki", A[keep], r[keep] + np.einsum("kai,ki->ka", A[keep], d[keep]))
    assert np.abs(np.einsum("kij,ki->kj", Z, grad)).max() < 1e-6


def test_cell_least_keeps_the_first_least_score_per_cell():
    rng = np.random.default_rng(0)
    n, cells = 50_000, 700
    flat = rng.integers(0, cells, n)
    score = np.round(rng.random(n), 3)  # ties happen
    q = rng.random((n, 6))
    best, best_q = np.full(cells, np.inf), np.full((cells, 6), np.nan)
    cell_least(flat, score, q, best, best_q)
    order = np.lexsort((np.arange(n), score, flat))  # by cell, score, then first
    f = flat[order]
    first = order[np.r_[True, f[1:] != f[:-1]]]
    assert np.array_equal(best[flat[first]], score[first])
    assert np.array_equal(best_q[flat[first]], q[first])
    assert np.isinf(best[np.setdiff1d(np.arange(cells), flat)]).all()


def _general_simulator():
    import yaml
    from helpers import CONFIGS

    from wscli.config import parse_design
    from wscli.geometry import Machine
    from wscli.kinematics.simulator import Simulator

    data = yaml.safe_load((CONFIGS / "paper.yaml").read_text())
    data["geometry"]["E2"] = 0.42  # E2 != e1, and a raised, twisted inner base
    data["geometry"]["inner_base"] = {"offset_z": 0.05, "twist_deg": 12.0}
    return Simulator(Machine.from_design(parse_design(data, "test")))


@pytest.mark.parametrize("rows", [6, 12])
@pytest.mark.parametrize("name", ["paper", "long-links", "general"])
def test_fk_of_one_actuator_moves_equals_fk_bit_for_bit(name, rows, sims):
    """Simulator.fk_moves solves each mechanism only where it moves, for forward (6 rows a
    set) and central (12) quotients; every pose, flag and residual equals plain FK of the
    same rows, including rows that do not assemble."""
    sim = _general_simulator() if name == "general" else sims[name]
    m = sim.machine
    rng = np.random.default_rng(5)
    u = rng.uniform(0.0, 1.0, (400, 6))
    u[:20], u[20:40] = 1.0, 0.0  # at a limit: one-sided moves
    eye = np.eye(6)
    moves = np.concatenate([np.minimum(u[:, None] + 1e-3 * eye, 1.0),
                            np.maximum(u[:, None] - 1e-3 * eye, 0.0)], axis=1)[:, :rows]
    q = m.lower + (m.upper - m.lower) * moves
    got, ref = sim.fk_moves(q), sim.fk(q.reshape(-1, 6), bulk=True)
    if name == "long-links":
        assert 0.2 < got.assembled.mean() < 0.95  # both kinds of rows are checked
    for a, b in ((got.o2, ref.o2), (got.R, ref.R), (got.assembled, ref.assembled),
                 (got.q, ref.q), (got.outer.o, ref.outer.o), (got.outer.R, ref.outer.R),
                 (got.outer.residual, ref.outer.residual), (got.inner.o, ref.inner.o),
                 (got.inner.R, ref.inner.R), (got.inner.assembled, ref.inner.assembled)):
        assert np.array_equal(a, b, equal_nan=True)


def test_inverse3_inverts():
    rng = np.random.default_rng(8)
    C = rng.standard_normal((500, 3, 6))
    G = C @ np.swapaxes(C, 1, 2)  # Gram matrices, as the chord steps form them
    X = fibre._inverse3(G)
    assert np.allclose(X, np.linalg.inv(G), rtol=1e-10, atol=0)
    assert np.abs(G @ X - np.eye(3)).max() < 1e-11
    # An all-zero Gram matrix, regularised as the chord steps do: LAPACK's 1e300 I, no NaN.
    tiny = np.broadcast_to(1e-300 * np.eye(3), (2, 3, 3))
    with np.errstate(all="raise"):
        assert np.array_equal(fibre._inverse3(tiny), np.linalg.inv(tiny))
