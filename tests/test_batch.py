"""The compiled forward kinematics against the NumPy path, sample by sample."""

import numpy as np
import pytest
from helpers import random_actuators

from wscli.kinematics import batch

pytestmark = pytest.mark.skipif(not batch.available(), reason="numba is not installed")


def _both(sim, q, which, monkeypatch):
    fk = sim.outer_fk if which == "outer" else sim.inner_fk
    fast = fk(q)
    with monkeypatch.context() as mp:
        mp.setenv("WSCLI_KERNEL", "numpy")
        slow = fk(q)
    return fast, slow


@pytest.mark.parametrize("which", ["outer", "inner"])
def test_compiled_equals_numpy(sim, which, monkeypatch):
    m = sim.machine
    q6 = random_actuators(m, max(batch.MIN_BATCH, 60_000), seed=40)
    q = q6[:, :3] if which == "outer" else q6[:, 3:]
    # A few samples just outside the box exercise the hand-back to the NumPy path.
    lo, hi = (m.lower[:3], m.upper[:3]) if which == "outer" else (m.lower[3:], m.upper[3:])
    q[:200] = lo - 0.01 * (hi - lo) * np.random.default_rng(41).uniform(0, 1, (200, 3))
    fast, slow = _both(sim, q, which, monkeypatch)
    np.testing.assert_array_equal(fast.assembled, slow.assembled)
    ok = fast.assembled
    assert np.isnan(fast.o[~ok]).all() and np.isnan(fast.R[~ok]).all()
    np.testing.assert_allclose(fast.o[ok], slow.o[ok], atol=1e-12)
    np.testing.assert_allclose(fast.R[ok], slow.R[ok], atol=1e-12)
    assert fast.residual[ok].max() < 1e-10


def test_compiled_composition_equals_numpy(sims, monkeypatch):
    sim = sims["paper"]
    q = random_actuators(sim.machine, batch.MIN_BATCH, seed=42)
    fast = sim.fk(q)
    monkeypatch.setenv("WSCLI_KERNEL", "numpy")
    slow = sim.fk(q)
    np.testing.assert_allclose(fast.o2, slow.o2, atol=1e-12)
    np.testing.assert_allclose(fast.R, slow.R, atol=1e-12)
