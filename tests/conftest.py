"""Shared fixtures: robots are loaded once per session (they are immutable), and one wheel
of this checkout is built and installed once for the packaging tests."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _truths import PAPER_REF, exact_model_scenario

import pinftc
from pinftc.robot import RobotModel

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def two_link() -> RobotModel:
    """The paper's planar arm (docs/method.md §7), g = 9.8 m/s²."""
    return pinftc.load_robot("two_link")


@pytest.fixture(scope="session")
def panda() -> RobotModel:
    """example-robot-data panda with its fingers locked (7 dof)."""
    return pinftc.load_robot("panda")


@pytest.fixture(scope="session")
def kinova() -> RobotModel:
    """example-robot-data kinova: continuous joints, so nq = 9 != nv = 6."""
    return pinftc.load_robot("kinova")


@pytest.fixture(scope="session")
def exact_two_link_scenario(two_link: RobotModel) -> pinftc.Scenario:
    """Exact model, no fault, no disturbance: the paper's reference from q0 = (0.5, 0.5), 2 s."""
    return exact_model_scenario(
        two_link, PAPER_REF, q0=np.array([0.5, 0.5]), v0=np.zeros(2), duration=2.0
    )


@pytest.fixture
def rng() -> np.random.Generator:
    """A fixed-seed generator, so random-state tests are reproducible."""
    return np.random.default_rng(20250917)


@dataclass(frozen=True)
class InstalledWheel:
    """A wheel of this checkout, pip-installed (no dependencies) into its own folder.

    Attributes:
        wheel: The built ``pinftc-*.whl``.
        site: The folder it is installed into (``pip install --target``).
    """

    wheel: Path
    site: Path

    def run(self, code: str, cwd: Path) -> Any:
        """Run ``code`` in a fresh interpreter importing pinftc from :attr:`site`, from ``cwd``
        (not the repository); return what it printed, parsed as JSON."""
        out = subprocess.run(
            [sys.executable, "-c", code],
            capture_output=True,
            text=True,
            check=True,
            cwd=cwd,
            env={**os.environ, "PYTHONPATH": str(self.site)},
            timeout=60,
        ).stdout
        return json.loads(out)


@pytest.fixture(scope="session")
def installed_wheel(tmp_path_factory: pytest.TempPathFactory) -> InstalledWheel:
    """Build the wheel once per session and install it (a plain, non-editable install)."""
    dest = tmp_path_factory.mktemp("wheel")
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(dest), str(REPO)]
    if importlib.util.find_spec("hatchling") is not None:
        cmd.insert(4, "--no-build-isolation")
    subprocess.run(cmd, check=True, capture_output=True, timeout=300)
    (wheel,) = dest.glob("pinftc-*.whl")
    site = tmp_path_factory.mktemp("site")
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-index",
         "--target", str(site), str(wheel)],
        check=True,
        capture_output=True,
        timeout=120,
    )  # fmt: skip
    return InstalledWheel(wheel=wheel, site=site)
