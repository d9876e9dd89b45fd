"""Third-party arm descriptions as they come: grippers, keyframes, ROS checkouts, meshes.

Each fixture is a small file written here whose structure is the truth the test checks
against (joint tree, keyframe values, package layout, limits written in the file).
"""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc import defaults
from pinftc.cli import main
from pinftc.errors import ModelError, ModelStructureError, ParameterError, PinftcWarning

DATA = Path(__file__).parent / "data"
TETRA = DATA / "ros_packages" / "pinftc_test_description" / "meshes" / "tetra.stl"

_INERTIAL = (
    '<inertial><origin xyz="0.1 0 0"/><mass value="{m}"/>'
    '<inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>'
)


def _link(name: str, mass: float = 1.0, mesh: str | None = None) -> str:
    visual = f'<visual><geometry><mesh filename="{mesh}"/></geometry></visual>' if mesh else ""
    return f'<link name="{name}">{_INERTIAL.format(m=mass)}{visual}</link>'


def _joint(name: str, parent: str, child: str, kind: str = "revolute", effort: str = "50") -> str:
    return (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        '<origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>'
        f'<limit lower="-2" upper="2" effort="{effort}" velocity="5"/></joint>'
    )


def _urdf(path: Path, links: list[str], joints: list[str]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    body = "\n".join(['<link name="base"/>', *links, *joints])
    path.write_text(f'<?xml version="1.0"?>\n<robot name="{path.stem}">\n{body}\n</robot>\n')
    return path


def gripper_arm(folder: Path) -> Path:
    """j1-j2-j3 in series, then a hand with two fingers side by side (a fork of equal branches)."""
    links = [_link(n) for n in ("l1", "l2", "l3", "left", "right")]
    joints = [
        _joint("j1", "base", "l1", effort="11"),
        _joint("j2", "l1", "l2", effort="22"),
        _joint("j3", "l2", "l3", effort="33"),
        _joint("finger_left", "l3", "left", "prismatic"),
        _joint("finger_right", "l3", "right", "prismatic"),
    ]
    return _urdf(folder / "gripper_arm.urdf", links, joints)


# ----------------------------------------------------------------- 2. locking joints
def test_lock_branches_keeps_the_main_chain_and_locks_both_fingers(tmp_path: Path) -> None:
    urdf = gripper_arm(tmp_path)
    with pytest.raises(ModelStructureError) as info:
        pinftc.load_robot(urdf)
    message = str(info.value)
    # Every joint to lock, and how to say it on the command line and in Python.
    assert "(finger_left, finger_right)" in message
    assert "--lock finger_left finger_right" in message and "--lock-branches" in message
    assert "lock_branches=True" in message
    robot = pinftc.load_robot(urdf, lock_branches=True)
    assert robot.joint_names == ("j1", "j2", "j3")
    assert robot.locked_joints == ("finger_left", "finger_right")
    assert pinftc.load_robot(urdf, locked_joints=["finger_left", "finger_right"]).nv == 3


def test_the_main_chain_goes_on_past_a_shorter_side_branch(tmp_path: Path) -> None:
    # A camera pan joint on l1 beside the two-joint rest of the arm: only the camera locks.
    links = [_link(n) for n in ("l1", "l2", "l3", "camera")]
    joints = [
        _joint("j1", "base", "l1"),
        _joint("pan", "l1", "camera"),
        _joint("j2", "l1", "l2"),
        _joint("j3", "l2", "l3"),
    ]
    robot = pinftc.load_robot(_urdf(tmp_path / "cam.urdf", links, joints), lock_branches=True)
    assert robot.joint_names == ("j1", "j2", "j3")
    assert robot.locked_joints == ("pan",)
    assert pinftc.robot.off_chain_joints(robot.model) == []  # what is left is serial


def test_run_lock_options_on_the_command_line(tmp_path: Path, capsys) -> None:
    urdf = gripper_arm(tmp_path)
    common = ["--duration", "0.02", "--no-html", "-q", "--no-fail"]
    assert main(["run", "--robot", str(urdf), "--out", str(tmp_path / "a"), *common]) == 2
    err = capsys.readouterr().err
    assert "--lock finger_left finger_right" in err and "Traceback" not in err
    for option in (["--lock-branches"], ["--lock", "finger_left", "finger_right"]):
        out = tmp_path / option[0].strip("-")
        assert main(["run", "--robot", str(urdf), *option, "--out", str(out), *common]) == 0
        saved = pinftc.Result.load(out / "runs" / "aftsmc")
        assert saved.scenario["robot"]["locked_joints"] == ["finger_left", "finger_right"]
        assert np.asarray(saved.q).shape[1] == 3
    capsys.readouterr()
    # --lock adds to a listed arm's own locks (panda's fingers) and names unknown joints.
    rc = main(["run", "--robot", "panda", "--lock", "nosuch", "--out", str(tmp_path / "p")])
    err = capsys.readouterr().err
    assert rc == 2 and "unknown joint 'nosuch'" in err and "panda_joint7" in err
    # A scenario file's own arm locks joints in its [robot] table, not with --lock.
    rc = main(["run", "paper-two-link", "--lock", "joint2", "--out", str(tmp_path / "s")])
    err = capsys.readouterr().err
    assert rc == 2 and "--lock/--lock-branches must be given with --robot" in err


def test_run_replaces_a_files_robot_with_locked_joints(tmp_path: Path, capsys) -> None:
    # Two arm joints (the paper file's per-joint lists have 2 entries) and two fingers.
    links = [_link(n) for n in ("l1", "l2", "left", "right")]
    joints = [
        _joint("j1", "base", "l1"),
        _joint("j2", "l1", "l2"),
        _joint("finger_left", "l2", "left", "prismatic"),
        _joint("finger_right", "l2", "right", "prismatic"),
    ]
    urdf = _urdf(tmp_path / "two_fingers.urdf", links, joints)
    locked = ["finger_left", "finger_right"]
    sf = pinftc.load_scenario_file("paper-two-link", robot=str(urdf), locked_joints=locked)
    assert sf.scenario.robot.joint_names == ("j1", "j2")
    assert sf.scenario.robot.locked_joints == tuple(locked)
    out = tmp_path / "o"
    argv = ["run", "paper-two-link", "--robot", str(urdf), "--lock-branches", "--out", str(out)]
    assert main([*argv, "--duration", "0.02", "--no-html", "-q", "--no-fail"]) == 0
    saved = pinftc.Result.load(out / "runs" / "aftsmc")
    assert saved.scenario["robot"]["locked_joints"] == locked


# ----------------------------------------------------------------- 3. robots PATH
def test_robots_shows_a_file_given_by_path(tmp_path: Path, capsys) -> None:
    urdf = gripper_arm(tmp_path)
    assert main(["robots", str(urdf), "--lock-branches", "--json"]) == 0
    (entry,) = json.loads(capsys.readouterr().out)
    assert entry["source"] == "file" and entry["format"] == "urdf" and entry["dof"] == 3
    assert entry["effort_limit"] == [11.0, 22.0, 33.0]  # the <limit effort> written above
    assert entry["locked_joints"] == ["finger_left", "finger_right"]
    assert main(["robots", str(urdf), "--lock", "finger_left", "finger_right", "--joints"]) == 0
    table = capsys.readouterr().out
    assert "11 22 33" in table and "joints: j1, j2, j3" in table
    # Without the locks the file is refused with the one-line reason and exit 2.
    assert main(["robots", str(urdf)]) == 2
    assert "--lock-branches" in capsys.readouterr().err
    assert main(["robots", str(tmp_path / "missing.urdf")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["robots", "--lock-branches"]) == 2  # locks need the arms they apply to
    assert "must be given with a NAME or PATH" in capsys.readouterr().err


# ----------------------------------------------------------------- 5. home postures
MJCF = """\
<mujoco model="kf_arm">
  <compiler angle="radian" autolimits="true"/>
  <worldbody>
    <body name="l1">
      <joint name="a1" axis="0 0 1" range="-1 3"/>
      <inertial pos="0.2 0 0" mass="2" diaginertia="0.01 0.02 0.02"/>
      <body name="l2" pos="0.4 0 0">
        <joint name="a2" axis="0 1 0" range="-2 1"/>
        <inertial pos="0.2 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="a1" ctrlrange="-80 80"/>
    <motor joint="a2" ctrlrange="-40 40"/>
  </actuator>
  <keyframe>
    <key name="home" qpos="0.4 -0.9"/>
    <key name="flat" qpos="0.1 0.2"/>
  </keyframe>
</mujoco>
"""


@pytest.fixture
def keyframe_arm(tmp_path: Path) -> Path:
    path = tmp_path / "kf_arm.xml"
    path.write_text(MJCF)
    return path


def test_the_mjcf_home_keyframe_is_the_home_posture(keyframe_arm: Path) -> None:
    robot = pinftc.load_robot(keyframe_arm)
    np.testing.assert_array_equal(defaults.home_posture(robot), [0.4, -0.9])
    assert sorted(defaults.keyframes(robot)) == ["flat", "home", "qpos0"]
    scenario = defaults.default_scenario(robot, duration=0.1)
    np.testing.assert_array_equal(scenario.reference(0.0)[0], [0.4, -0.9])  # q_d(0) = home


def test_a_keyframe_of_an_arm_with_locked_fingers_keeps_the_arm_joints(tmp_path: Path) -> None:
    fingers = "".join(
        f'<body name="{n}"><joint name="{n}" type="slide" axis="0 1 0" range="0 0.04"/>'
        '<inertial pos="0 0 0" mass="0.1" diaginertia="0.001 0.001 0.001"/></body>'
        for n in ("finger_l", "finger_r")
    )
    xml = MJCF.replace('diaginertia="0.01 0.01 0.01"/>', f'diaginertia="0.01 0.01 0.01"/>{fingers}')
    xml = xml.replace('qpos="0.4 -0.9"', 'qpos="0.4 -0.9 0.02 0.03"')
    path = tmp_path / "hand.xml"
    path.write_text(xml.replace('qpos="0.1 0.2"', 'qpos="0.1 0.2 0 0"'))
    robot = pinftc.load_robot(path, lock_branches=True)
    assert robot.locked_joints == ("finger_l", "finger_r")
    np.testing.assert_array_equal(defaults.home_posture(robot), [0.4, -0.9])


def test_default_scenario_home_forms(keyframe_arm: Path) -> None:
    robot = pinftc.load_robot(keyframe_arm)

    def centre(home: object) -> np.ndarray:
        return defaults.default_scenario(robot, duration=0.1, home=home).reference(0.0)[0]

    np.testing.assert_array_equal(centre("flat"), [0.1, 0.2])
    np.testing.assert_array_equal(centre("middle"), [1.0, -0.5])  # (-1 + 3)/2, (-2 + 1)/2
    np.testing.assert_array_equal(centre([0.3, -0.2]), [0.3, -0.2])
    with pytest.raises(ParameterError, match=r"'flat', 'home', 'qpos0'"):
        defaults.default_scenario(robot, home="ready")
    with pytest.raises(ParameterError, match="2 finite joint angles"):
        defaults.default_scenario(robot, home=[0.1])
    with pytest.raises(ParameterError, match=r"home\[1\] \(a2\)"):
        defaults.default_scenario(robot, home=[0.0, 1.5])  # outside a2's range [-2, 1]


def test_a_keyframe_at_a_limit_is_moved_inside_with_a_warning(tmp_path: Path) -> None:
    path = tmp_path / "edge.xml"
    path.write_text(MJCF.replace('qpos="0.4 -0.9"', 'qpos="3 -0.9"'))
    robot = pinftc.load_robot(path)
    with pytest.warns(PinftcWarning, match=r"a1 3 -> 2.8"):
        home = defaults.home_posture(robot)
    np.testing.assert_allclose(home, [2.8, -0.9])  # 0.15 amplitude + 0.05 margin from 3


def test_run_home_option(keyframe_arm: Path, tmp_path: Path, capsys) -> None:
    common = ["--robot", str(keyframe_arm), "--duration", "0.02", "--no-html", "-q", "--no-fail"]
    for value, expected in (
        ("middle", [1.0, -0.5]),
        ("0.3,-0.2", [0.3, -0.2]),
        (None, [0.4, -0.9]),
    ):
        out = tmp_path / f"run-{value}"
        extra = [] if value is None else ["--home", value]
        assert main(["run", *common, *extra, "--out", str(out)]) == 0, capsys.readouterr().err
        saved = pinftc.Result.load(out / "runs" / "aftsmc")
        np.testing.assert_allclose(np.asarray(saved.q_ref)[0], expected, atol=1e-12)
    assert main(["run", *common, "--home", "ready", "--out", str(tmp_path / "bad")]) == 2
    err = capsys.readouterr().err
    assert "--home must be" in err and "'flat', 'home', 'qpos0'" in err
    assert main(["run", "paper-two-link", "--home", "middle", "--out", str(tmp_path / "f")]) == 2


# ----------------------------------------------------------------- 6. ROS checkouts
def _ros_checkout(root: Path, folder: str = "my_description") -> Path:
    package = root / "ws" / "src" / folder
    (package / "meshes").mkdir(parents=True)
    shutil.copy(TETRA, package / "meshes" / "link.stl")
    (package / "package.xml").write_text(
        '<?xml version="1.0"?>\n<package format="3">\n  <name>my_description</name>\n'
        "  <version>1.0.0</version>\n</package>\n"
    )
    links = [_link("l1", mesh="package://my_description/meshes/link.stl")]
    return _urdf(package / "urdf" / "arm.urdf", links, [_joint("j1", "base", "l1")])


@pytest.mark.parametrize("folder", ["my_description", "my_description-1.2-src"])
def test_package_uris_resolve_to_the_package_holding_the_urdf(
    tmp_path: Path, monkeypatch, folder: str
) -> None:
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    urdf = _ros_checkout(tmp_path, folder)
    (obj,) = pinftc.load_robot(urdf).load_geometry("visual").geometryObjects
    assert Path(obj.meshPath) == (urdf.parents[1] / "meshes" / "link.stl").resolve()
    # A URDF named by someone else's file, outside what you granted: still not read.
    import dataclasses

    stranger = dataclasses.replace(pinftc.load_robot(urdf), urdf_dir_granted=False)
    with pytest.warns(PinftcWarning, match="named by a result or scenario file"):
        assert stranger.load_geometry("visual").ngeoms == 0


def test_a_sibling_package_is_not_reached_through_package_xml(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    urdf = _ros_checkout(tmp_path)
    other = tmp_path / "ws" / "src" / "other_pkg"
    (other / "meshes").mkdir(parents=True)
    shutil.copy(TETRA, other / "meshes" / "secret.stl")
    (other / "package.xml").write_text("<package><name>other_pkg</name></package>")
    text = urdf.read_text()
    urdf.write_text(
        text.replace(
            "</robot>",
            _link("l2", mesh="package://other_pkg/meshes/secret.stl")
            + _joint("j2", "l1", "l2")
            + "</robot>",
        )
    )
    with pytest.warns(PinftcWarning, match=r"link 'l2': mesh 'package://other_pkg"):
        geom = pinftc.load_robot(urdf).load_geometry("visual")
    # Its own package's mesh is read, the sibling's never.
    assert [Path(o.meshPath).name for o in geom.geometryObjects] == ["link.stl"]


def test_package_xml_is_parsed_without_entities(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    urdf = _ros_checkout(tmp_path)
    (tmp_path / "name.txt").write_text("my_description")
    package_xml = urdf.parents[1] / "package.xml"
    package_xml.write_text(
        f'<?xml version="1.0"?>\n<!DOCTYPE package [<!ENTITY n SYSTEM "{tmp_path}/name.txt">]>\n'
        "<package><name>&n;</name></package>\n"
    )
    with pytest.raises(pinftc.errors.MeshNotFoundError):  # the entity is not fetched
        pinftc.load_robot(urdf).load_geometry("visual")
    package_xml.write_text("<package><name>my_description</name></package>")
    assert pinftc.load_robot(urdf).load_geometry("visual").ngeoms == 1


def test_a_scenario_files_urdf_does_not_reach_the_package_above_its_folder(
    tmp_path: Path, monkeypatch
) -> None:
    # Someone's folder unpacked inside your ROS package: its URDF names your package.
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    own = _ros_checkout(tmp_path)
    evil = own.parents[1] / "downloads" / "evil"
    evil.mkdir(parents=True)
    urdf = evil / "arm.urdf"
    urdf.write_text(own.read_text())  # package://my_description/meshes/link.stl
    (evil / "scenario.toml").write_text('duration = 0.1\n[robot]\nurdf = "arm.urdf"\n')
    # Named by you, the package above it is yours to use...
    assert pinftc.load_robot(urdf).load_geometry("visual").ngeoms == 1
    # ...named by the scenario file, it is outside that file's folder: not read.
    robot = pinftc.load_scenario_file(evil / "scenario.toml").scenario.robot
    with pytest.raises(pinftc.errors.MeshNotFoundError):
        robot.load_geometry("visual")
    # Granting the package's folder yourself makes it usable again.
    sf = pinftc.load_scenario_file(evil / "scenario.toml", package_dirs=[own.parents[1]])
    assert sf.scenario.robot.load_geometry("visual").ngeoms == 1


# ----------------------------------------------------------------- 7. a missing mesh
def test_one_missing_mesh_is_skipped_with_a_warning(tmp_path: Path) -> None:
    (tmp_path / "meshes").mkdir()
    shutil.copy(TETRA, tmp_path / "meshes" / "link_1.stl")
    links = [_link("l1", mesh="meshes/link_1.stl"), _link("l2", mesh="meshes/link_2.dae")]
    urdf = _urdf(
        tmp_path / "kr.urdf", links, [_joint("j1", "base", "l1"), _joint("j2", "l1", "l2")]
    )
    robot = pinftc.load_robot(urdf)
    with pytest.warns(PinftcWarning, match=r"link 'l2': mesh 'meshes/link_2.dae' not found"):
        geom = robot.load_geometry("visual")
    assert [Path(o.meshPath).name for o in geom.geometryObjects] == ["link_1.stl"]
    # The playback shows the arm with its other mesh (not no playback at all).
    from pinftc.viewer.scene import RunScene

    result = pinftc.simulate(defaults.default_scenario(robot, duration=0.02), "aftsmc")
    with pytest.warns(PinftcWarning, match="link_2.dae"):
        scene = RunScene(result, robot, geometry="auto")
    assert scene.geometry_kind == "visual"
    assert [p.node.rsplit("/", 1)[-1] for p in scene.parts["robot"]] == ["l1_0"]


# ----------------------------------------------------------------- 8. effort = 0
def test_zero_effort_warns_for_a_joint_left_unlocked(tmp_path: Path) -> None:
    links = [_link("l1"), _link("l2"), _link("f")]
    joints = [
        _joint("j1", "base", "l1"),
        _joint("j2", "l1", "l2", effort="0"),
        _joint("finger", "l2", "f", "prismatic", effort="0"),
    ]
    urdf = _urdf(tmp_path / "zero.urdf", links, joints)
    with pytest.warns(PinftcWarning, match=r"joint 'j2' has effort=\"0\"") as record:
        robot = pinftc.load_robot(urdf, locked_joints=["finger"])
    assert not [w for w in record if "'finger'" in str(w.message)]  # locked: no torque needed
    assert robot.effort_limit[1] == 0.0  # read as no limit, as the warning says
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pinftc.load_robot(
            _urdf(tmp_path / "ok.urdf", links[:2], joints[:1] + [_joint("j2", "l1", "l2")])
        )


# ----------------------------------------------------------------- 9. massless links
def test_massless_links_without_validation_are_a_typed_error(tmp_path: Path, capsys) -> None:
    links = [_link("upper_arm"), '<link name="forearm"/>', '<link name="hand"/>']
    joints = [
        _joint("j1", "base", "upper_arm"),
        _joint("j2", "upper_arm", "forearm"),
        _joint("j3", "forearm", "hand"),
    ]
    urdf = _urdf(tmp_path / "massless.urdf", links, joints)
    robot = pinftc.load_robot(urdf, validate=False)
    with pytest.raises(
        ModelError, match=r"joints j2, j3 move no mass.*massless links: forearm, hand"
    ):
        defaults.default_scenario(robot)
    rc = main(
        ["run", "--robot", str(urdf), "--no-validate", "--no-html", "--out", str(tmp_path / "o")]
    )
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "forearm, hand" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_a_scenario_files_robot_replaced_by_an_mjcf_file_in_this_folder(
    keyframe_arm: Path, monkeypatch
) -> None:
    monkeypatch.chdir(keyframe_arm.parent)  # "kf_arm.xml": a file name, not a robot name
    sf = pinftc.load_scenario_file("paper-two-link", robot="kf_arm.xml")
    assert sf.scenario.robot.joint_names == ("a1", "a2")
    assert sf.scenario.name == "paper-two-link-kf_arm"
