"""Every script in examples/ runs to completion with a short duration (``--duration``)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

# Each example, its short-run argument and what its output must show.
CASES = {
    "paper_two_link.py": ("0.3", [r"AFTSMC, paper gains: status completed", r"tuned gains"]),
    "panda_fault_tolerance.py": ("0.6", [r"^aftsmc\s+\S+\s+\S+\s+0\.0%$", r"^ctc\s"]),
    "custom_urdf.py": ("0.4", [r"nq = 4, nv = 3", r"visual meshes: \['box\.stl'\]", "completed"]),
    "controller_plugin.py": (
        "0.3",
        [
            r"^my_pd imported before it is named: False$",
            r"^my_pd\s+\S+\s+\S+\s+\{'kp': 400\.0, 'kd': 40\.0\}$",
            r"^ctc\s",
        ],
    ),
    "control_loop.py": ("0.3", [r"300 control periods at 1000 Hz", r"rho_hat = "]),
    "fault_campaign.py": (
        "0.4",
        [r"^18 runs: 3 joint sets", r"^aftsmc\s+\d+", r"report: report\.md and 2 figures"],
    ),
    "mujoco_plant.py": (
        "0.3",
        [
            r"^mujoco\s+\S+\s+\S+\s+(0\.000e\+00|\d\.\d{3}e-(1[1-9]|[2-9]\d)) rad$",
            r"^mujoco \+ damping\s",
            "joint damping: 0.4 0.3 0.2",
        ],
    ),
}


def test_every_example_is_covered() -> None:
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(CASES)


@pytest.mark.parametrize("script", sorted(CASES))
def test_example_runs(script: str, tmp_path: Path) -> None:
    duration, patterns = CASES[script]
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / script), "--duration", duration],
        capture_output=True,
        text=True,
        cwd=tmp_path,  # examples must not depend on the working directory
        check=False,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    for pattern in patterns:
        assert re.search(pattern, proc.stdout, re.MULTILINE), (pattern, proc.stdout)
