import os
from pathlib import Path

import numpy as np
import pytest

from wscli.config import load_design
from wscli.geometry import Machine
from wscli.kinematics.simulator import Simulator

os.environ.setdefault("MPLBACKEND", "Agg")

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
DESIGNS = ["paper", "long-links"]


def machine(name: str) -> Machine:
    return Machine.from_design(load_design(CONFIGS / f"{name}.yaml"))


@pytest.fixture(scope="session")
def sims() -> dict[str, Simulator]:
    return {name: Simulator(machine(name)) for name in DESIGNS}


@pytest.fixture(scope="session", params=DESIGNS)
def sim(request, sims) -> Simulator:
    return sims[request.param]


def random_actuators(m: Machine, n: int, seed: int) -> np.ndarray:
    """(n, 6) actuator sets uniform in the box."""
    return np.random.default_rng(seed).uniform(m.lower, m.upper, size=(n, 6))
