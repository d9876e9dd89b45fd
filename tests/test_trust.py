"""Trust model (docs/scenario-format.md, "Trust model"): files from elsewhere run no code and
leak no local files.

* a shipped name resolves only to the shipped file, never to a file in the current folder;
* a scenario file runs Python only with ``allow_python=True`` / ``--allow-python``, and the
  refusal happens before anything is imported;
* mesh files outside the package dirs and the URDF's folder are never embedded in a page;
* package dirs a scenario file or a saved result names are not a grant: a file's must lie in
  its folder tree, a result's are searched only inside its folder or a folder you pass;
* the URDF's automatic grandparent entry only serves a package that contains the URDF;
* an MJCF file's includes are followed, and every file they name is checked too.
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


def _embedded(page: str, needle: bytes) -> bool:
    """True when ``needle`` is in the page, as text or inside a base64 blob."""
    import base64

    if needle.decode("latin-1") in page:
        return True
    for blob in re.findall(r"[A-Za-z0-9+/=]{40,}", page):
        try:
            if needle in base64.b64decode(blob + "==="):
                return True
        except ValueError:
            continue
    return False


def _secret_in(page: str) -> bool:
    return _embedded(page, b"SECRET-CONTENT-4f1c")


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


def test_the_readme_own_urdf_run_replays_when_its_package_dir_is_granted_again(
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
    stl = (MY_ARM.parents[1] / "meshes" / "box.stl").read_bytes()[84:200]  # its triangles
    page = record_html(saved, tmp_path / "page.html", package_dirs=[REPO / "examples"])
    assert _embedded(page.read_text(), stl)  # the STL boxes, not a skeleton
    # The stored folder alone is not a grant: the meshes are skipped with a warning.
    with pytest.warns(PinftcWarning, match="were not searched"):
        page = record_html(saved, tmp_path / "bare.html", geometry="auto")
    assert not _embedded(page.read_text(), stl)
    capsys.readouterr()
    # 1: the runs loaded, then no browser connected within the timeout (2 would be bad input)
    argv = ["view", str(out), "--wait-timeout", "0.1", "--package-dir", str(REPO / "examples")]
    assert main(argv) == 1, capsys.readouterr().err
    assert "warning" not in capsys.readouterr().err


def test_view_package_dir_is_searched_first(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    sf_robot = pinftc.load_robot(MY_ARM)  # no package dir: its meshes are not found...
    with pytest.raises(pinftc.errors.MeshNotFoundError):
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


# --------------------------------------------------------------------------- 3, continued
def _secret(tmp_path: Path) -> Path:
    """``home/Documents/cad/secret.obj``: a local file no stranger's file may reach."""
    cad = tmp_path / "home" / "Documents" / "cad"
    cad.mkdir(parents=True)
    (cad / "secret.obj").write_text(SECRET)
    return cad / "secret.obj"


@pytest.mark.parametrize("how", ["root", "dotdot", "symlink", "nominal"])
def test_scenario_file_package_dirs_must_lie_in_its_folder(
    tmp_path: Path, capsys, how: str
) -> None:
    secret = _secret(tmp_path)
    sent = tmp_path / "sent"
    sent.mkdir()
    _mesh_urdf(sent, str(secret))
    folder = {"root": "/", "dotdot": "..", "symlink": "inside", "nominal": "/"}[how]
    if how == "symlink":  # a folder in the tree that is a link out of it
        os.symlink(secret.parent, sent / "inside")
    table = "[nominal]\nurdf = 'arm.urdf'\n" if how == "nominal" else "[robot]\n"
    robot = "[robot]\nurdf = 'arm.urdf'\n" if how == "nominal" else "urdf = 'arm.urdf'\n"
    key = "nominal" if how == "nominal" else "robot"
    toml = sent / "run.toml"
    text = f'name = "innocent"\nduration = 0.05\n{table}{robot}package_dirs = ["{folder}"]\n'
    if how == "nominal":
        text = (
            f'name = "innocent"\nduration = 0.05\n[robot]\nurdf = "arm.urdf"\n'
            f'[nominal]\nurdf = "arm.urdf"\npackage_dirs = ["{folder}"]\n'
        )
    toml.write_text(text)
    with pytest.raises(ScenarioError) as info:
        load_scenario_file(toml)
    (problem,) = info.value.problems
    assert problem.startswith(f"{key}.package_dirs[0]")
    assert "outside the scenario file's folder" in problem
    assert "--package-dir" in problem and "package_dirs=" in problem
    out = tmp_path / "x"
    assert main(["run", str(toml), "--out", str(out), "-q"]) == 2
    assert "outside the scenario file's folder" in capsys.readouterr().err
    assert not out.exists()


def test_scenario_file_package_dirs_inside_and_granted_ones_work(tmp_path: Path, capsys) -> None:
    secret = _secret(tmp_path)
    sent = tmp_path / "sent"
    (sent / "pkgs" / "cad").mkdir(parents=True)
    (sent / "pkgs" / "cad" / "part.obj").write_text(SECRET)
    _mesh_urdf(sent, "package://cad/part.obj")
    toml = sent / "run.toml"
    toml.write_text('duration = 0.05\n[robot]\nurdf = "arm.urdf"\npackage_dirs = ["pkgs"]\n')
    robot = load_scenario_file(toml).scenario.robot
    assert robot.load_geometry("visual").ngeoms == 2  # the file's own folder: allowed
    # The user's explicit grant (the command line) still reaches a folder outside.
    _mesh_urdf(sent, "package://cad/secret.obj")
    toml.write_text('duration = 0.05\n[robot]\nurdf = "arm.urdf"\n')
    out = tmp_path / "x"
    argv = ["run", str(toml), "--out", str(out), "-q", "--package-dir", str(secret.parents[1])]
    assert main(argv) == 0, capsys.readouterr().err
    assert _secret_in((out / "viewer" / "aftsmc.html").read_text())


def test_the_urdf_grandparent_reaches_only_the_urdf_own_package(tmp_path: Path) -> None:
    from pinftc.robot import resolve_mesh

    secret = _secret(tmp_path)
    downloads = tmp_path / "home" / "Downloads"
    downloads.mkdir()
    evil = _mesh_urdf(downloads, "package://Documents/cad/secret.obj")
    robot = pinftc.load_robot(evil)
    assert str(tmp_path / "home") in robot.package_dirs  # the automatic grandparent entry
    assert resolve_mesh("package://Documents/cad/secret.obj", robot.package_dirs, downloads) is None
    with pytest.warns(PinftcWarning, match="grandparent.*does not contain the URDF"):
        page = _page_of(robot, tmp_path)
    assert not _secret_in(page)
    assert secret.read_text() == SECRET
    # <grandparent>/<pkg>/robot.urdf with package://<pkg>/...: the URDF's own package.
    own = tmp_path / "ws" / "kuka"
    (own / "meshes").mkdir(parents=True)
    (own / "meshes" / "part.obj").write_text(SECRET)
    robot = pinftc.load_robot(_mesh_urdf(own, "package://kuka/meshes/part.obj"))
    assert resolve_mesh("package://kuka/meshes/part.obj", robot.package_dirs, own) == (
        own / "meshes" / "part.obj"
    )
    assert robot.load_geometry("visual").ngeoms == 2


def _stranger_result(tmp_path: Path, mesh: str, package_dirs: list[str]) -> Path:
    """A results folder 'sent' by someone: its URDF and a scenario.json naming ``package_dirs``."""
    import json

    from pinftc.defaults import default_scenario

    sent = tmp_path / "sentout"
    (sent / "urdf").mkdir(parents=True)
    robot = pinftc.load_robot(_mesh_urdf(sent / "urdf", mesh))
    pinftc.simulate(default_scenario(robot, duration=0.05), "aftsmc").save(sent / "runs" / "aftsmc")
    meta = sent / "runs" / "aftsmc.json"
    data = json.loads(meta.read_text())
    data["scenario"]["robot"]["package_dirs"] = package_dirs
    meta.write_text(json.dumps(data))
    return sent


@pytest.mark.parametrize("how", ["root-as-mesh-root", "package-lookup", "tilde"])
def test_a_results_folder_cannot_pull_local_files_into_a_page(
    tmp_path: Path, monkeypatch, capsys, how: str
) -> None:
    from pinftc.viewer import record_html
    from pinftc.viewer.scene import robot_for

    secret = _secret(tmp_path)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    mesh, stored = {
        "root-as-mesh-root": (str(secret), ["/"]),
        "package-lookup": ("package://cad/secret.obj", [str(secret.parents[1])]),
        "tilde": ("package://Documents/cad/secret.obj", ["~"]),
    }[how]
    sent = _stranger_result(tmp_path, mesh, stored)
    saved = pinftc.Result.load(sent / "runs" / "aftsmc")
    with pytest.warns(PinftcWarning, match="skipped"):
        page = record_html(saved, tmp_path / "page.html")
    assert not _secret_in(page.read_text())
    with pytest.warns(PinftcWarning, match="skipped"):  # loaded from its own folder: the same
        geom = robot_for(saved, result_dir=sent).load_geometry("visual")
    assert geom.ngeoms == 1  # the box only
    capsys.readouterr()
    assert main(["view", str(sent), "--wait-timeout", "0.1"]) == 1, capsys.readouterr().err
    assert re.search(r"pinftc view: warning: link 'l1': mesh .*secret\.obj.*skipped",
                     capsys.readouterr().err)  # fmt: skip
    # Re-granted by the user: then (and only then) the mesh is used.
    page = record_html(saved, tmp_path / "granted.html", package_dirs=[secret.parents[2]])
    assert _secret_in(page.read_text())


def test_stored_package_dirs_inside_the_result_folder_need_no_grant(tmp_path: Path, capsys) -> None:
    import shutil

    from pinftc.defaults import default_scenario
    from pinftc.viewer.scene import robot_for

    run = tmp_path / "run"
    pkgs = run / "pkgs"
    shutil.copytree(MY_ARM.parents[1], pkgs / "my_arm_description")
    robot = pinftc.load_robot(pkgs / MY_ARM.relative_to(MY_ARM.parents[2]), package_dirs=[pkgs])
    result = pinftc.simulate(default_scenario(robot, duration=0.05), "aftsmc")
    result.save(run / "runs" / "aftsmc")
    saved = pinftc.Result.load(run / "runs" / "aftsmc")
    rebuilt = robot_for(saved, result_dir=run)
    assert rebuilt.lookup_only_dirs == (str(pkgs),) and not rebuilt.withheld_package_dirs
    assert rebuilt.load_geometry("visual").ngeoms == robot.load_geometry("visual").ngeoms == 4
    capsys.readouterr()
    assert main(["view", str(run), "--wait-timeout", "0.1"]) == 1, capsys.readouterr().err
    assert "warning" not in capsys.readouterr().err


def test_stored_package_dirs_are_never_mesh_roots(tmp_path: Path) -> None:
    """A stored folder inside the result serves package:// only, not absolute paths."""
    from pinftc.viewer.scene import robot_for

    sent = _stranger_result(tmp_path, str(tmp_path / "sentout" / "pkgs" / "x.obj"), [])
    (sent / "pkgs").mkdir()
    (sent / "pkgs" / "x.obj").write_text(SECRET)
    saved = pinftc.Result.load(sent / "runs" / "aftsmc")
    saved.scenario["robot"]["package_dirs"] = [str(sent / "pkgs")]
    robot = robot_for(saved, result_dir=sent)
    assert robot.lookup_only_dirs == (str(sent / "pkgs"),)
    with pytest.warns(PinftcWarning, match="outside the URDF's folder"):
        assert robot.load_geometry("visual").ngeoms == 1
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    os.symlink(elsewhere, sent / "link")  # a stored folder in the result that leads outside
    saved.scenario["robot"]["package_dirs"] = [str(sent / "link")]
    assert robot_for(saved, result_dir=sent).withheld_package_dirs == (str(sent / "link"),)


# --------------------------------------------------------------------------- MJCF includes
MJCF_ARM = """\
<mujoco model="arm">
  <compiler angle="radian"/>
  <include file="parts/assets.xml"/>
  <worldbody>
    <body name="link1">
      <joint name="shoulder" type="hinge" axis="0 1 0"/>
      <inertial pos="0.25 0 0" mass="2.0" diaginertia="0.002 0.045 0.045"/>
      <geom name="g1" type="capsule" fromto="0 0 0 0.5 0 0" size="0.03"/>
    </body>
  </worldbody>
</mujoco>
"""


def _mjcf_model(tmp_path: Path, nested: str) -> Path:
    """``model/arm.xml`` including ``parts/assets.xml``, which includes ``deeper.xml``."""
    model = tmp_path / "model"
    (model / "parts").mkdir(parents=True)
    (model / "arm.xml").write_text(MJCF_ARM)
    (model / "parts" / "assets.xml").write_text('<mujoco><include file="deeper.xml"/></mujoco>')
    (model / "parts" / "deeper.xml").write_text(f"<mujoco>{nested}</mujoco>")
    return model / "arm.xml"


@pytest.mark.parametrize(
    "nested",
    [
        '<asset><mesh name="s" file="SECRET"/></asset>',
        '<asset><mesh name="s" file="../../home/Documents/cad/secret.obj"/></asset>',
        '<compiler meshdir="/"/><asset><mesh name="s" file="SECRET_REL"/></asset>',
        '<asset><texture name="t" type="cube" fileright="SECRET" fileleft="a.png"/></asset>',
        '<include file="SECRET_XML"/>',
    ],
    ids=["absolute", "dotdot", "meshdir", "cube-texture", "include"],
)
def test_mjcf_nested_includes_may_not_name_outside_files(tmp_path: Path, nested: str) -> None:
    secret = _secret(tmp_path)
    (secret.parent / "secret.xml").write_text("<mujoco/>")
    nested = (
        nested.replace("SECRET_REL", str(secret.relative_to("/")))
        .replace("SECRET_XML", str(secret.parent / "secret.xml"))
        .replace("SECRET", str(secret))
    )
    arm = _mjcf_model(tmp_path, nested)
    with pytest.raises(pinftc.errors.ModelError, match="outside the model's folder"):
        pinftc.load_robot(arm)
    from pinftc.mjcf import check_files

    with pytest.raises(pinftc.errors.ModelError, match="outside the model's folder"):
        check_files(arm)  # what the MuJoCo plant calls before MuJoCo reads the file


def test_mjcf_include_cycles_are_refused(tmp_path: Path) -> None:
    arm = _mjcf_model(tmp_path, '<include file="parts/assets.xml"/>')
    with pytest.raises(pinftc.errors.ModelError, match="cycle"):
        pinftc.load_robot(arm)


def test_mjcf_geometry_count_includes_included_geoms(tmp_path: Path) -> None:
    import mujoco

    extra = '<worldbody><geom name="g0" type="sphere" size="0.05"/></worldbody>'
    arm = _mjcf_model(tmp_path, extra)
    robot = pinftc.load_robot(arm)
    assert robot.geometry_count() == mujoco.MjModel.from_xml_path(str(arm)).ngeom == 2


def test_a_result_naming_a_local_urdf_does_not_embed_its_meshes(tmp_path: Path) -> None:
    import json

    from pinftc.defaults import default_scenario
    from pinftc.viewer import record_html

    robots = tmp_path / "home" / "robots"  # a URDF of yours, with its own (private) meshes
    (robots / "meshes").mkdir(parents=True)
    (robots / "meshes" / "part.obj").write_text(SECRET)
    urdf = _mesh_urdf(robots, "meshes/part.obj")
    sent = tmp_path / "sentout"  # a stranger's results naming it
    mine = pinftc.load_robot(urdf)
    pinftc.simulate(default_scenario(mine, duration=0.05), "aftsmc").save(sent / "runs" / "aftsmc")
    data = json.loads((sent / "runs" / "aftsmc.json").read_text())
    assert data["scenario"]["robot"]["urdf"] == str(urdf.resolve())
    saved = pinftc.Result.load(sent / "runs" / "aftsmc")
    with pytest.warns(PinftcWarning, match="URDF named by a result"):
        page = record_html(saved, tmp_path / "page.html")
    assert not _secret_in(page.read_text())
    page = record_html(saved, tmp_path / "granted.html", package_dirs=[robots])
    assert _secret_in(page.read_text())
    # The same run saved beside its URDF replays with its meshes from that folder.
    pinftc.simulate(default_scenario(mine, duration=0.05), "aftsmc").save(robots / "run" / "a")
    from pinftc.viewer.scene import robot_for

    rebuilt = robot_for(pinftc.Result.load(robots / "run" / "a"), result_dir=robots)
    assert rebuilt.urdf_dir_granted and rebuilt.load_geometry("visual").ngeoms == 2


def test_a_scenario_file_naming_a_local_urdf_does_not_embed_its_meshes(
    tmp_path: Path, capsys
) -> None:
    robots = tmp_path / "home" / "robots"
    (robots / "meshes").mkdir(parents=True)
    (robots / "meshes" / "part.obj").write_text(SECRET)
    urdf = _mesh_urdf(robots, "meshes/part.obj")
    sent = tmp_path / "sent"
    sent.mkdir()
    toml = sent / "run.toml"
    toml.write_text(f'duration = 0.05\n[robot]\nurdf = "{urdf}"\n')
    out = tmp_path / "x"
    assert main(["run", str(toml), "--out", str(out), "-q"]) == 0, capsys.readouterr().err
    assert re.search(r"warning: .*part\.obj.*URDF named by a result or scenario file",
                     capsys.readouterr().err)  # fmt: skip
    assert not _secret_in((out / "viewer" / "aftsmc.html").read_text())
    # Granted (--package-dir), or the file beside the URDF: its meshes are used.
    argv = ["run", str(toml), "--out", str(tmp_path / "y"), "-q", "--package-dir", str(robots)]
    assert main(argv) == 0, capsys.readouterr().err
    assert _secret_in((tmp_path / "y" / "viewer" / "aftsmc.html").read_text())
    (robots / "run.toml").write_text('duration = 0.05\n[robot]\nurdf = "arm.urdf"\n')
    assert load_scenario_file(robots / "run.toml").scenario.robot.urdf_dir_granted


# --------------------------------------------------------------------------- 5: campaigns
def _stranger_campaign(tmp_path: Path, mesh: str, package_dirs: list[str]) -> tuple[Path, str]:
    """A campaign folder 'sent' by someone: its URDF and one stored run naming ``package_dirs``."""
    from pinftc.campaign.runs import RunRecord, RunSpec
    from pinftc.campaign.store import Store
    from pinftc.defaults import default_scenario, heuristic_gains

    sent = tmp_path / "sentcampaign"
    Store(sent).close()  # the folder holds a store before anything else is put in it
    (sent / "urdf").mkdir(parents=True)
    robot = pinftc.load_robot(_mesh_urdf(sent / "urdf", mesh))
    scenario = default_scenario(robot, duration=0.05)
    data = scenario.to_dict()
    data["robot"]["package_dirs"] = package_dirs
    gains = heuristic_gains(scenario.nominal, scenario.reference).to_dict()
    spec = RunSpec.make(data, "aftsmc", gains, {"fault.kappa": 0.5})
    with Store(sent) as store:
        store.add(spec, RunRecord(spec.key, "recovered"))
        store.set_meta({"keys": [spec.key], "axes": ["fault.kappa"]})
    return sent, spec.key


@pytest.mark.parametrize("how", ["root-as-mesh-root", "package-lookup"])
def test_a_campaign_folder_cannot_pull_local_files_into_a_replay(
    tmp_path: Path, monkeypatch, capsys, how: str
) -> None:
    from pinftc.campaign.coordinator import CampaignResult

    secret = _secret(tmp_path)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    mesh, stored = {
        "root-as-mesh-root": (str(secret), ["/"]),
        "package-lookup": ("package://cad/secret.obj", [str(secret.parents[1])]),
    }[how]
    sent, key = _stranger_campaign(tmp_path, mesh, stored)
    rebuilt = pinftc.Scenario.from_dict(CampaignResult.load(sent).run_spec(key).scenario)
    assert rebuilt.robot.withheld_package_dirs == tuple(stored)
    assert CampaignResult.load(sent).scenario(key).robot.withheld_package_dirs == tuple(stored)
    out = tmp_path / "replay"
    capsys.readouterr()
    assert main(["campaign", "replay", str(sent), key, "--out", str(out), "-q"]) == 0
    err = capsys.readouterr().err
    assert re.search(r"warning.*link 'l1': mesh .*secret\.obj.*(skipped|outside)", err), err
    assert not _secret_in((out / "viewer" / "aftsmc.html").read_text())
    # Granted again by the user (--package-dir): then, and only then, the mesh is used.
    grant = ["--package-dir", str(secret.parents[2])]
    argv = ["campaign", "replay", str(sent), key, "--out", str(tmp_path / "granted"), "-q"]
    assert main([*argv, *grant]) == 0
    assert _secret_in((tmp_path / "granted" / "viewer" / "aftsmc.html").read_text())


def test_campaign_base_with_python_is_refused_before_import(tmp_path: Path, capsys) -> None:
    marker = tmp_path / "marker"
    (tmp_path / "fns.py").write_text(EVIL_PY.format(marker=str(marker)))
    (tmp_path / "base.toml").write_text(PLANTED_TOML.format(py="fns.py"))
    (tmp_path / "c.toml").write_text(
        'name = "c"\nbase = "base.toml"\n[axes]\n"fault.kappa" = [0.5]\n'
    )
    with pytest.raises(ScenarioError, match=r"disturbance.*Python"):
        pinftc.Campaign.from_file(tmp_path / "c.toml")
    assert main(["campaign", str(tmp_path / "c.toml"), "--out", str(tmp_path / "o"), "-q"]) == 2
    assert "Python" in capsys.readouterr().err
    assert not marker.exists() and not (tmp_path / "o").exists()


def _axis_campaign(tmp_path: Path, axes: str) -> tuple[Path, Path]:
    """``camp/c.toml``: a [base] table on ``camp/arm.urdf`` and ``axes``; and the marker."""
    marker = tmp_path / "marker"
    camp = tmp_path / "camp"
    camp.mkdir()
    (camp / "fns.py").write_text(EVIL_PY.format(marker=str(marker)))
    (tmp_path / "outside").mkdir()
    _mesh_urdf(tmp_path / "outside", "package://x/y.obj")
    _mesh_urdf(camp, "package://x/y.obj")
    (camp / "c.toml").write_text(
        f'name = "c"\n[base]\nduration = 0.05\n[base.robot]\nurdf = "arm.urdf"\n[axes]\n{axes}\n'
    )
    return camp / "c.toml", marker


@pytest.mark.parametrize(
    ("axis", "axes", "hint"),
    [
        ("robot.package_dirs", '"robot.package_dirs" = [["/"]]', "--package-dir DIR"),
        ("robot.package_dirs", '"robot.package_dirs" = [["../outside"]]', "--package-dir DIR"),
        (
            "disturbance",
            '"disturbance.kind" = ["python"]\n"disturbance.function" = ["fns.py:evil"]',
            'axes.disturbance.kind = "python"',  # each level is checked on its own
        ),
    ],
)
def test_campaign_axes_cannot_smuggle_paths_or_python(
    tmp_path: Path, axis: str, axes: str, hint: str
) -> None:
    file, marker = _axis_campaign(tmp_path, axes)
    with pytest.raises(ScenarioError) as info:
        pinftc.Campaign.from_file(file).runs()
    assert hint in str(info.value), str(info.value)
    assert axis in str(info.value), str(info.value)
    assert not marker.exists()


def test_a_campaign_axis_over_an_outside_urdf_grants_nothing(tmp_path: Path) -> None:
    """As in a scenario file, an outside URDF is read but its folder supplies no meshes."""
    file, _ = _axis_campaign(tmp_path, '"robot.urdf" = ["../outside/arm.urdf"]')
    runs = pinftc.Campaign.from_file(file).runs()
    assert len(runs) == 1
    robot = runs[0].build()[0].robot
    assert robot.urdf_path == (tmp_path / "outside" / "arm.urdf").resolve()
    assert not robot.urdf_dir_granted


def test_a_corrupt_or_hostile_campaign_store_is_a_typed_error(tmp_path: Path, capsys) -> None:
    import sqlite3

    from pinftc.campaign.coordinator import CampaignResult
    from pinftc.campaign.store import MAX_CELL_CHARS, STORE_NAME
    from pinftc.errors import OutputError, PinftcError

    def store(name: str) -> Path:
        folder = tmp_path / name
        folder.mkdir()
        return folder

    garbage = store("garbage")
    (garbage / STORE_NAME).write_bytes(b"\x80\x04\x95 not sqlite, a pickle header" * 20)
    schema = store("schema")
    with sqlite3.connect(schema / STORE_NAME) as db:
        db.execute("CREATE TABLE runs (key TEXT, payload BLOB)")
        db.execute("INSERT INTO runs VALUES ('abc', x'80049500')")
        db.execute("CREATE TABLE meta (name TEXT PRIMARY KEY, value TEXT NOT NULL)")
        db.execute("""INSERT INTO meta VALUES ('keys', '["abc"]')""")
    cells = {
        "not-json": "cos(1)",
        "pickle": sqlite3.Binary(b"\x80\x04\x95\x00\x00"),
        "huge": "[" + "0," * (MAX_CELL_CHARS // 2) + "0]",
        "not-a-table": "[1, 2]",
    }
    hostile = []
    for name, cell in cells.items():
        folder = store(name)
        hostile.append(folder)
        with sqlite3.connect(folder / STORE_NAME) as db:
            db.executescript(
                "CREATE TABLE runs (key TEXT PRIMARY KEY, controller TEXT NOT NULL, spec TEXT "
                "NOT NULL, outcome TEXT NOT NULL, message TEXT NOT NULL, metrics TEXT NOT NULL, "
                "final_error REAL, t_recover REAL, wall_s REAL, finished_at REAL NOT NULL);"
                "CREATE TABLE meta (name TEXT PRIMARY KEY, value TEXT NOT NULL);"
                """INSERT INTO meta VALUES ('keys', '["abc"]');"""
            )
            db.execute(
                "INSERT INTO runs VALUES ('abc', 'aftsmc', ?, 'recovered', '', '{}', 0, 0, 0, 0)",
                (cell,),
            )
    for folder in (garbage, schema, *hostile):
        with pytest.raises(PinftcError) as info:
            CampaignResult.load(folder)
        assert isinstance(info.value, (OutputError, ScenarioError)), info.value
        capsys.readouterr()
        assert main(["campaign", "replay", str(folder), "abc", "-q"]) == 2, folder.name
        err = capsys.readouterr().err
        assert "Traceback" not in err and "pinftc" in err, err
