"""URDFs with thousands of visuals (issue 8, item 12): the page is decided from the URDF text
before any geometry is loaded, and SIGTERM is honoured while geometry loads."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import pinftc
from pinftc.viewer.scene import MAX_GEOMETRY_ELEMENTS

REPO = Path(__file__).resolve().parent.parent


def many_visuals_urdf(folder: Path, count: int) -> Path:
    boxes = "".join(
        f'<visual><origin xyz="0 0 {i * 1e-4:.4f}"/><geometry><box size="0.02 0.02 0.02"/>'
        "</geometry></visual>"
        for i in range(count)
    )
    urdf = folder / f"many_{count}.urdf"
    urdf.write_text(
        textwrap.dedent(f"""\
        <robot name="many">
          <link name="base"/>
          <link name="l1">
            <inertial><mass value="1"/><origin xyz="0 0 0.1"/>
              <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
            {boxes}
            <collision><geometry><box size="0.05 0.05 0.2"/></geometry></collision>
          </link>
          <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
            <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="50" velocity="5"/></joint>
        </robot>
        """)
    )
    return urdf


def test_geometry_count_reads_the_urdf_text(tmp_path: Path) -> None:
    robot = pinftc.load_robot(many_visuals_urdf(tmp_path, 37))
    assert robot.geometry_count("visual") == 37
    assert robot.geometry_count("collision") == 1
    assert robot.load_geometry("visual").ngeoms == 37  # the count is what loading gives


def test_8000_visuals_cap_the_page_with_a_warning(tmp_path: Path) -> None:
    urdf = many_visuals_urdf(tmp_path, 8000)
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "pinftc.cli", "run", "--robot", str(urdf),
         "--duration", "0.1", "--out", str(out), "-q"],
        capture_output=True, text=True, timeout=120, check=False,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert (
        f"pinftc run: warning: robot 'many_8000' has 8000 visual geometry elements, more than "
        f"a playback page shows ({MAX_GEOMETRY_ELEMENTS}): not loaded for the page"
    ) in proc.stderr
    page = (out / "viewer" / "aftsmc.html").read_text()
    assert "pinftc" in page and len(page) < 2_000_000  # the collision box, not 8000 visuals


def test_explicit_visual_geometry_is_refused_when_too_large(tmp_path: Path) -> None:
    from pinftc.defaults import default_scenario
    from pinftc.viewer import record_html

    robot = pinftc.load_robot(many_visuals_urdf(tmp_path, MAX_GEOMETRY_ELEMENTS + 1))
    result = pinftc.simulate(default_scenario(robot, duration=0.05), "aftsmc")
    with pytest.raises(pinftc.errors.ModelError, match="geometry='auto'"):
        record_html(result, tmp_path / "p.html", robot=robot, geometry="visual")
    assert not (tmp_path / "p.html").exists()


SLOW_GEOMETRY = """
import sys, time
import pinftc.robot as robot_module

def slow(self, kind="visual"):
    print("loading geometry", file=sys.stderr, flush=True)
    time.sleep(60)

robot_module.RobotModel.load_geometry = slow
from pinftc.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_sigterm_is_honoured_while_geometry_loads(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-c", SLOW_GEOMETRY, "run", "--robot", "two_link",
         "--duration", "0.05", "--out", str(out), "-q"],
        stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONPATH": str(REPO)},
    )  # fmt: skip
    try:
        assert proc.stderr is not None
        assert proc.stderr.readline().strip() == "loading geometry"
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert rc == 143
    assert proc.stderr.read().strip() == "pinftc run: terminated"
    assert list(tmp_path.iterdir()) == []  # the staged folder is gone
