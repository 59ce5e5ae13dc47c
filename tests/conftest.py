"""Fixtures shared by the test files (plain helpers are in helpers.py).

The suite runs on two pytest-xdist workers (pyproject's addopts). Each worker's compiled
kernels then take one core (NUMBA_NUM_THREADS, set before numba loads), and the tests go in
groups: a test file's tests stay together (its module fixtures are built once), and every
test of the whole-sweep fixture ``swept`` shares one worker (the sweeps run once)."""

import os

if os.environ.get("PYTEST_XDIST_WORKER"):
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import pytest  # noqa: E402
from helpers import CONFIGS, DESIGNS, SWEEP_VOXEL, machine  # noqa: E402
from hypothesis import settings  # noqa: E402

from wscli.config import load_design  # noqa: E402
from wscli.kinematics.simulator import Simulator  # noqa: E402

os.environ.setdefault("MPLBACKEND", "Agg")
# No example database: a test run writes nothing into the checkout.
settings.register_profile("wscli", database=None, deadline=None)
settings.load_profile("wscli")


def pytest_collection_modifyitems(items):
    """A test that needs the whole sweeps of the ``swept`` fixture is slow; the xdist groups
    (see the module docstring)."""
    for item in items:
        if "swept" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.slow)
            item.add_marker(pytest.mark.xdist_group("swept"))
        else:
            item.add_marker(pytest.mark.xdist_group(item.path.name))


@pytest.fixture(scope="session")
def sims() -> dict[str, Simulator]:
    return {name: Simulator(machine(name)) for name in DESIGNS}


@pytest.fixture(scope="session", params=DESIGNS)
def sim(request, sims) -> Simulator:
    return sims[request.param]


@pytest.fixture(scope="session")
def swept():
    """One whole ``sweep`` (both methods) of each bundled design at SWEEP_VOXEL."""
    from wscli.pipeline import sweep

    return {name: sweep(load_design(CONFIGS / f"{name}.yaml"), "both", SWEEP_VOXEL)
            for name in DESIGNS}
