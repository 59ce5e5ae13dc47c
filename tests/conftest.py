"""Fixtures shared by the test files (plain helpers are in helpers.py)."""

import os

import pytest
from helpers import CONFIGS, DESIGNS, SWEEP_VOXEL, machine
from hypothesis import settings

from wscli.config import load_design
from wscli.kinematics.simulator import Simulator

os.environ.setdefault("MPLBACKEND", "Agg")
# No example database: a test run writes nothing into the checkout.
settings.register_profile("wscli", database=None, deadline=None)
settings.load_profile("wscli")


def pytest_collection_modifyitems(items):
    """A test that needs the whole sweeps of the ``swept`` fixture is slow."""
    for item in items:
        if "swept" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.slow)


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
