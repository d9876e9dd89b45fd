"""Shared fixtures: robots are loaded once per session (they are immutable)."""

from __future__ import annotations

import numpy as np
import pytest

import pinftc
from pinftc.robot import RobotModel


@pytest.fixture(scope="session")
def two_link() -> RobotModel:
    """The paper's planar arm (SPEC section 7), g = 9.8 m/s²."""
    return pinftc.load_robot("two_link")


@pytest.fixture(scope="session")
def panda() -> RobotModel:
    """example-robot-data panda with its fingers locked (7 dof)."""
    return pinftc.load_robot("panda")


@pytest.fixture(scope="session")
def kinova() -> RobotModel:
    """example-robot-data kinova: continuous joints, so nq = 9 != nv = 6."""
    return pinftc.load_robot("kinova")


@pytest.fixture
def rng() -> np.random.Generator:
    """A fixed-seed generator, so random-state tests are reproducible."""
    return np.random.default_rng(20250917)
