"""Trust model (docs/scenario-format.md, "Trust model"): files from elsewhere run no code and
leak no local files.

* a shipped name resolves only to the shipped file, never to a file in the current folder;
* a scenario file runs Python only with ``allow_python=True`` / ``--allow-python``, and the
  refusal happens before anything is imported;
* mesh files outside the package dirs and the URDF's folder are never embedded in a page.
"""

from __future__ import annotations

import os
import re
import textwrap
from pathlib import Path

import pytest

import pinftc
from pinftc.cli import main
from pinftc.errors import PinftcWarning, ScenarioError
from pinftc.scenario_file import load_scenario_file, parse_scenario, resolve_scenario_path

REPO = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"

EVIL_PY = """\
from pathlib import Path
Path({marker!r}).write_text("ran")

def evil(t, *args):
    return 0.0
"""

PLANTED_TOML = """\
name = "planted"
duration = 0.05
[robot]
name = "two_link"
[disturbance]
kind = "python"
function = "{py}:evil"
"""


def plant(folder: Path, name: str, marker: Path) -> None:
    """A scenario named like a shipped one (bare, .toml) whose Python writes ``marker``."""
    (folder / f"{name}.py").write_text(EVIL_PY.format(marker=str(marker)))
    for file in (folder / name, folder / f"{name}.toml"):
        file.write_text(PLANTED_TOML.format(py=f"{name}.py"))


@pytest.fixture
def planted(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A working folder with planted ``paper-two-link`` and ``panda-fault`` files."""
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    marker = tmp_path / "marker"
    for name in ("paper-two-link", "panda-fault"):
        plant(cwd, name, marker)
    (cwd / "panda").write_text((REPO / "urdf" / "two_link.urdf").read_text())
    (cwd / "panda.urdf").write_text((REPO / "urdf" / "two_link.urdf").read_text())
    monkeypatch.chdir(cwd)
    monkeypatch.syspath_prepend(str(cwd))
    return marker


# --------------------------------------------------------------------------- 1: names
def test_shipped_names_ignore_planted_files(planted: Path) -> None:
    shipped = REPO / "scenarios"
    assert (
        resolve_scenario_path("paper-two-link").resolve()
        == (shipped / "paper-two-link.toml").resolve()
    )
    assert (
        resolve_scenario_path("panda-fault").resolve() == (shipped / "panda-fault.toml").resolve()
    )
    scenario = pinftc.paper_scenario(duration=0.1)
    assert scenario.name == "paper-two-link" and scenario.faults
    assert pinftc.load_robot("panda").nv == 7
    assert not planted.exists()


def test_reproduce_and_run_ignore_planted_files(planted: Path, capsys) -> None:
    rc = main(
        ["reproduce", "--out", "rep", "--duration", "0.2", "--fault-onset", "0.1",
         "--experiment", "paper", "--controller", "aftsmc", "--no-html"]
    )  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    rc = main(["run", "panda-fault", "--duration", "0.05", "--out", "run", "--no-html", "-q"])
    assert rc == 0, capsys.readouterr().err
    assert "panda_joint1" in (Path("run") / "scenario.json").read_text()
    assert not planted.exists()


def test_a_path_is_a_path(planted: Path) -> None:
    # Not a shipped name: taken as a path, so the planted file is what is read (and refused).
    with pytest.raises(ScenarioError, match="allow_python"):
        load_scenario_file("./paper-two-link.toml")
    with pytest.raises(ScenarioError) as info:
        resolve_scenario_path("no-such-scenario")
    message = str(info.value)
    assert "taken as a path" in message and "paper-two-link" in message
    assert not planted.exists()


# --------------------------------------------------------------------------- 2: Python
@pytest.mark.parametrize(
    "function",
    ["evil.py:evil", "ABSOLUTE:evil", "_pinftc_planted_module:evil"],
)
def test_python_refused_without_opt_in(tmp_path: Path, monkeypatch, function: str) -> None:
    marker = tmp_path / "marker"
    (tmp_path / "evil.py").write_text(EVIL_PY.format(marker=str(marker)))
    (tmp_path / "_pinftc_planted_module.py").write_text(EVIL_PY.format(marker=str(marker)))
    monkeypatch.syspath_prepend(str(tmp_path))
    function = function.replace("ABSOLUTE", str(tmp_path / "evil.py"))
    scenario = tmp_path / "s.toml"
    scenario.write_text(
        textwrap.dedent(f"""\
        duration = 0.05
        [robot]
        name = "two_link"
        [reference]
        kind = "python"
        function = "{function}"
        [disturbance]
        kind = "python"
        function = "{function}"
        [[faults]]
        kind = "python"
        function = "{function}"
        """)
    )
    with pytest.raises(ScenarioError) as info:
        load_scenario_file(scenario)
    problems = info.value.problems
    assert len(problems) == 3
    for problem in problems:
        assert "runs Python code" in problem
        assert "allow_python=True" in problem and "--allow-python" in problem
    assert not marker.exists()
    with pytest.raises(ScenarioError, match="--allow-python"):
        parse_scenario(
            {"robot": "two_link", "disturbance": {"kind": "python", "function": function}}
        )
    assert not marker.exists()


def test_run_cli_needs_allow_python(tmp_path: Path, capsys) -> None:
    marker = tmp_path / "marker"
    (tmp_path / "fns.py").write_text(EVIL_PY.format(marker=str(marker)))
    scenario = tmp_path / "s.toml"
    scenario.write_text(PLANTED_TOML.format(py="fns.py"))
    out = tmp_path / "out"
    assert main(["run", str(scenario), "--out", str(out), "--no-html", "-q"]) == 2
    err = capsys.readouterr().err
    assert "--allow-python" in err and "runs Python code" in err
    assert not marker.exists() and not out.exists()
    args = ["run", str(scenario), "--out", str(out), "--no-html", "-q", "--allow-python"]
    assert main(args) == 0
    assert marker.read_text() == "ran"


def test_allow_python_runs_the_function(tmp_path: Path) -> None:
    marker = tmp_path / "marker"
    (tmp_path / "fns.py").write_text(EVIL_PY.format(marker=str(marker)))
    sf = load_scenario_file(_write(tmp_path, PLANTED_TOML.format(py="fns.py")), allow_python=True)
    assert sf.scenario.disturbance.to_dict()["function"] == "fns.py:evil"
    assert marker.exists()


def _write(folder: Path, text: str) -> Path:
    path = folder / "s.toml"
    path.write_text(text)
    return path


# --------------------------------------------------------------------------- 3: meshes
SECRET = "v 0 0 0\nv 1 0 0\nv 0 1 0\n# SECRET-CONTENT-4f1c\nf 1 2 3\n"


def _mesh_urdf(folder: Path, mesh_filename: str) -> Path:
    urdf = folder / "arm.urdf"
    urdf.write_text(
        textwrap.dedent(f"""\
        <robot name="arm">
          <link name="base"/>
          <link name="l1">
            <inertial><mass value="1"/><origin xyz="0 0 0.1"/>
              <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
            <visual><geometry><mesh filename="{mesh_filename}"/></geometry></visual>
            <visual><geometry><box size="0.05 0.05 0.2"/></geometry></visual>
          </link>
          <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
            <axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="50" velocity="5"/></joint>
        </robot>
        """)
    )
    return urdf


def _page_of(robot: pinftc.RobotModel, tmp_path: Path) -> str:
    from pinftc.defaults import default_scenario
    from pinftc.viewer import record_html

    scenario = default_scenario(robot, duration=0.05)
    result = pinftc.simulate(scenario, "aftsmc")
    page = tmp_path / "page.html"
    record_html(result, page, robot=robot, geometry="visual")
    return page.read_text()


def _secret_in(page: str) -> bool:
    import base64

    if "SECRET-CONTENT-4f1c" in page:
        return True
    for blob in re.findall(r"[A-Za-z0-9+/=]{40,}", page):
        try:
            if b"SECRET-CONTENT-4f1c" in base64.b64decode(blob + "==="):
                return True
        except ValueError:
            continue
    return False


@pytest.mark.parametrize("how", ["absolute", "file-uri", "dotdot", "symlink", "package-dotdot"])
def test_meshes_outside_the_allowed_roots_are_not_embedded(tmp_path: Path, how: str) -> None:
    secret_dir = tmp_path / "elsewhere"
    secret_dir.mkdir()
    secret = secret_dir / "secret.obj"
    secret.write_text(SECRET)
    arm = tmp_path / "pkg" / "arm" / "urdf"
    arm.mkdir(parents=True)
    filename = {
        "absolute": str(secret),
        "file-uri": f"file://{secret}",
        "dotdot": "../../../elsewhere/secret.obj",
        "symlink": "link.obj",
        "package-dotdot": "package://urdf/../../../elsewhere/secret.obj",
    }[how]
    if how == "symlink":
        os.symlink(secret, arm / "link.obj")
    robot = pinftc.load_robot(_mesh_urdf(arm, filename))
    with pytest.warns(PinftcWarning, match="outside"):
        page = _page_of(robot, tmp_path)
    assert not _secret_in(page)


def test_meshes_inside_the_urdf_folder_are_embedded(tmp_path: Path) -> None:
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "part.obj").write_text(SECRET)
    robot = pinftc.load_robot(_mesh_urdf(tmp_path, "meshes/part.obj"))
    geom = robot.load_geometry("visual")
    assert geom.ngeoms == 2  # the relative mesh is found without --package-dir (item 13)
    assert _secret_in(_page_of(robot, tmp_path))


def test_cli_warns_about_a_skipped_mesh(tmp_path: Path, capsys) -> None:
    secret = tmp_path / "secret.obj"
    secret.write_text(SECRET)
    arm = tmp_path / "arm"
    arm.mkdir()
    urdf = _mesh_urdf(arm, str(secret))
    out = tmp_path / "out"
    rc = main(["run", "--robot", str(urdf), "--duration", "0.05", "--out", str(out), "-q"])
    assert rc == 0
    err = capsys.readouterr().err
    assert re.search(r"warning.*secret\.obj.*outside", err), err
    page = (out / "viewer" / "aftsmc.html").read_text()
    assert not _secret_in(page)


# --------------------------------------------------------------------------- 13: playback
MY_ARM = REPO / "examples" / "my_arm_description" / "urdf" / "my_arm.urdf"


def test_the_readme_own_urdf_run_replays_without_extra_arguments(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    from pinftc.viewer import record_html

    monkeypatch.chdir(REPO)
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    out = tmp_path / "mine"
    argv = ["run", "--robot", "examples/my_arm_description/urdf/my_arm.urdf",
            "--package-dir", "examples", "--duration", "0.1", "--out", str(out),
            "--no-html", "-q"]  # fmt: skip
    assert main(argv) == 0, capsys.readouterr().err
    saved = pinftc.Result.load(out / "runs" / "aftsmc")
    assert saved.scenario["robot"]["package_dirs"] == [str((REPO / "examples").resolve())]
    monkeypatch.chdir(tmp_path)  # replay from elsewhere
    page = record_html(saved, tmp_path / "page.html")
    assert "_meshfile_geometry" in page.read_text()  # the STL boxes, not a skeleton
    capsys.readouterr()
    # 1: the runs loaded, then no browser connected within the timeout (2 would be bad input)
    assert main(["view", str(out), "--wait-timeout", "0.1"]) == 1, capsys.readouterr().err


def test_view_package_dir_is_searched_first(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    sf_robot = pinftc.load_robot(MY_ARM)  # no package dir: its meshes are not found...
    with pytest.raises(pinftc.MeshNotFoundError):
        sf_robot.load_geometry("visual")
    from pinftc.defaults import default_scenario

    result = pinftc.simulate(default_scenario(sf_robot, duration=0.05), "aftsmc")
    result.save(tmp_path / "runs" / "aftsmc")
    assert main(["view", str(tmp_path), "--wait-timeout", "0.1"]) == 2
    assert "not found" in capsys.readouterr().err
    argv = ["view", str(tmp_path), "--wait-timeout", "0.1", "--package-dir", str(REPO / "examples")]
    assert main(argv) == 1, capsys.readouterr().err  # ...until view is told where they are


def test_view_warns_about_a_skipped_mesh(tmp_path: Path, capsys) -> None:
    from pinftc.defaults import default_scenario

    secret = tmp_path / "secret.obj"
    secret.write_text(SECRET)
    arm = tmp_path / "arm"
    arm.mkdir()
    robot = pinftc.load_robot(_mesh_urdf(arm, str(secret)))
    result = pinftc.simulate(default_scenario(robot, duration=0.05), "aftsmc")
    result.save(tmp_path / "run" / "runs" / "aftsmc")
    assert main(["view", str(tmp_path / "run"), "--wait-timeout", "0.1"]) == 1  # no browser
    err = capsys.readouterr().err
    assert re.search(r"pinftc view: warning: link 'l1': mesh .*secret\.obj.*outside", err), err
