"""Robot loading from any URDF (issue 2, part 2): names, package:// meshes, validation."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import pinftc
from pinftc.errors import (
    InvalidInertiaError,
    ModelStructureError,
    ParameterError,
    UnknownJointError,
    UnknownRobotError,
    URDFParseError,
)
from pinftc.robot import EXAMPLE_ROBOTS, SHIPPED_ROBOTS

DATA = Path(__file__).parent / "data"


@pytest.mark.parametrize("name", sorted(EXAMPLE_ROBOTS))
def test_every_example_robot_loads_as_a_serial_arm(name):
    robot = pinftc.load_robot(name)
    spec = EXAMPLE_ROBOTS[name]
    assert robot.nv >= 1
    assert len(robot.joint_names) == robot.nv  # 1-dof joints only
    assert not set(spec.locked_joints) & set(robot.joint_names)
    assert robot.urdf_path.is_file()
    assert robot.gravity == pytest.approx(9.81)
    # a serial chain: every joint hangs from the previous one
    assert list(robot.model.parents[1:]) == list(range(robot.model.njoints - 1))
    data = robot.model.createData()
    a = pin.aba(robot.model, data, robot.neutral(), np.zeros(robot.nv), np.zeros(robot.nv))
    assert np.all(np.isfinite(a))


@pytest.mark.parametrize("name", sorted(EXAMPLE_ROBOTS))
def test_every_example_robot_visual_mesh_resolves(name):
    """package:// URIs resolve through example-robot-data's share folder (issue 2, part 2)."""
    geom = pinftc.load_robot(name).load_geometry("visual")
    assert geom.ngeoms > 0
    meshes = [Path(obj.meshPath) for obj in geom.geometryObjects if obj.meshPath]
    missing = [str(p) for p in meshes if not p.is_file()]
    assert not missing


def test_robot_names_lists_shipped_and_example_robots():
    names = pinftc.robot_names()
    assert names == sorted(names)
    assert set(names) == set(SHIPPED_ROBOTS) | set(EXAMPLE_ROBOTS)


def test_panda_has_seven_dof_after_locking_fingers(panda):
    assert panda.nq == panda.nv == 7
    assert panda.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8))
    assert panda.locked_joints == ("panda_finger_joint1", "panda_finger_joint2")
    # unlocked, the two fingers branch off joint 7: refused, naming the sibling
    with pytest.raises(ModelStructureError, match=r"siblings: \['panda_finger_joint1'\]"):
        pinftc.load_robot("panda", locked_joints=())
    one_finger = pinftc.load_robot("panda", locked_joints=["panda_finger_joint2"])
    assert one_finger.nv == 8


def test_kinova_has_continuous_joints(kinova):
    assert (kinova.nq, kinova.nv) == (9, 6)
    assert not kinova.is_euclidean
    angles = np.array([0.3, 2.5, -1.0, 3.0, -2.9, 0.1])
    q = kinova.configuration(angles)
    assert q.shape == (9,)
    # round trip through pinocchio.integrate / difference (angles within (-π, π])
    np.testing.assert_allclose(kinova.angles(q), angles, atol=1e-12)
    # independent check: a continuous joint stores (cos θ, sin θ)
    model = kinova.model
    for j in range(1, model.njoints):
        if model.nqs[j] == 2:
            i, iv = model.idx_qs[j], model.idx_vs[j]
            np.testing.assert_allclose(q[i : i + 2], [np.cos(angles[iv]), np.sin(angles[iv])])


def test_shipped_urdf_by_name_and_by_path(two_link):
    by_path = pinftc.load_robot(two_link.urdf_path)
    assert by_path.joint_names == two_link.joint_names
    assert by_path.gravity == pytest.approx(9.81)  # a path gets the standard gravity
    assert pinftc.load_robot(two_link.urdf_path, gravity=9.8).gravity == pytest.approx(9.8)
    repo_urdf = Path(__file__).resolve().parents[1] / "urdf" / "two_link.urdf"
    assert repo_urdf.read_text() == two_link.urdf_path.read_text()


def test_gravity_argument_sets_the_model_gravity(two_link):
    robot = pinftc.load_robot("two_link", gravity=0.0)
    data = robot.model.createData()
    np.testing.assert_allclose(pin.computeGeneralizedGravity(robot.model, data, np.zeros(2)), 0.0)
    with pytest.raises(ParameterError, match="gravity"):
        pinftc.load_robot("two_link", gravity=-1.0)
    with pytest.raises(ParameterError, match="gravity"):
        pinftc.load_robot("two_link", gravity=float("nan"))


def test_panda_visual_meshes_resolve_to_existing_files(panda):
    geom = panda.load_geometry("visual")
    assert geom.ngeoms > 0
    paths = [Path(obj.meshPath) for obj in geom.geometryObjects]
    assert all(p.is_file() for p in paths), paths
    assert any(p.suffix == ".dae" for p in paths)
    # finger geometry stays attached after locking (reduced geometry)
    assert any("finger" in obj.name for obj in geom.geometryObjects)


def test_mesh_references_resolve_where_pinocchio_finds_them(panda):
    # yourdfpy's parse of the URDF and our package:// rule agree with Pinocchio's loader.
    refs = panda.mesh_references("visual")
    assert refs and all(uri.startswith("package://") for _, uri in refs)
    ours = {
        str(pinftc.robot.resolve_mesh(uri, panda.package_dirs, panda.urdf_path.parent).resolve())
        for _, uri in refs
    }
    theirs = {
        str(Path(obj.meshPath).resolve()) for obj in panda.load_geometry("visual").geometryObjects
    }
    assert ours == theirs


def test_two_link_visual_geometry_does_not_change_dynamics(two_link):
    geom = two_link.load_geometry("visual")
    assert geom.ngeoms == 5  # base cylinder, 2 links, 2 point-mass spheres
    assert [two_link.model.inertias[j].mass for j in (1, 2)] == [10.0, 1.0]
    with pytest.raises(ParameterError, match="visual"):
        two_link.load_geometry("mesh")


def test_ros_package_path_is_respected(monkeypatch):
    urdf = DATA / "mesh_arm.urdf"
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    with pytest.raises(pinftc.errors.MeshNotFoundError) as info:
        pinftc.load_robot(urdf).load_geometry("visual")
    assert info.value.uri == "package://pinftc_test_description/meshes/tetra.stl"
    assert info.value.link in str(info.value) and "ROS_PACKAGE_PATH" in str(info.value)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(DATA / "ros_packages"))
    robot = pinftc.load_robot(urdf)
    assert robot.package_dirs[0] == str(DATA / "ros_packages")
    (obj,) = robot.load_geometry("visual").geometryObjects
    expected = DATA / "ros_packages" / "pinftc_test_description" / "meshes" / "tetra.stl"
    assert Path(obj.meshPath).resolve() == expected.resolve()


def test_user_package_dirs_come_first(monkeypatch, tmp_path):
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    shutil.copytree(DATA / "ros_packages", tmp_path / "pkgs")
    robot = pinftc.load_robot(DATA / "mesh_arm.urdf", package_dirs=[tmp_path / "pkgs"])
    assert robot.package_dirs[0] == str(tmp_path / "pkgs")
    (obj,) = robot.load_geometry("visual").geometryObjects
    assert Path(obj.meshPath).is_relative_to(tmp_path / "pkgs")


def test_malformed_urdf_carries_the_parsers_reason():
    with pytest.raises(URDFParseError) as info:
        pinftc.load_robot(DATA / "no_limits.urdf")
    assert "does not specify limits" in info.value.reason
    assert "does not specify limits" in str(info.value)
    assert "j1" in str(info.value)
    assert info.value.path.endswith("no_limits.urdf")


def test_truncated_xml_is_a_parse_error():
    with pytest.raises(URDFParseError) as info:
        pinftc.load_robot(DATA / "truncated.urdf")
    assert "XML_ERROR" in info.value.reason


def test_missing_file_is_a_parse_error(tmp_path):
    with pytest.raises(URDFParseError, match="does not exist"):
        pinftc.load_robot(tmp_path / "nowhere.urdf")


def test_unknown_robot_name_lists_valid_names():
    with pytest.raises(UnknownRobotError) as info:
        pinftc.load_robot("pandaa")
    message = str(info.value)
    assert "pandaa" in message
    for name in ("panda", "two_link", "kinova", "ur5"):
        assert name in message
    assert info.value.choices == pinftc.robot_names()


def test_unknown_locked_joint_lists_joints():
    with pytest.raises(UnknownJointError) as info:
        pinftc.load_robot("panda", locked_joints=["panda_finger_joint3"])
    assert "panda_finger_joint3" in str(info.value)
    assert "panda_finger_joint1" in info.value.choices
    assert "panda_joint7" in info.value.choices


@pytest.mark.parametrize(
    ("urdf", "link", "words"),
    [
        ("zero_mass.urdf", "forearm", "mass"),
        ("negative_mass.urdf", "upper_arm", "mass"),
        ("not_psd.urdf", "forearm", "positive semi-definite"),
        ("triangle.urdf", "forearm", "triangle inequality"),
        ("singular_dynamics.urdf", "spindle", "forward dynamics are not finite"),
    ],
)
def test_invalid_inertia_names_the_link(urdf, link, words):
    with pytest.raises(InvalidInertiaError) as info:
        pinftc.load_robot(DATA / urdf)
    assert info.value.link == link
    assert repr(link) in str(info.value)
    assert words in str(info.value)


def test_invalid_model_loads_without_validation():
    robot = pinftc.load_robot(DATA / "zero_mass.urdf", validate=False)
    assert robot.model.inertias[2].mass == 0.0


def test_floating_base_is_refused():
    with pytest.raises(ModelStructureError, match="floating base"):
        pinftc.load_robot(DATA / "floating_base.urdf")


def test_branched_model_is_refused_and_names_the_siblings():
    with pytest.raises(ModelStructureError) as info:
        pinftc.load_robot(DATA / "branched.urdf")
    message = str(info.value)
    assert "branched" in message
    assert "j_right" in message
    assert "siblings: ['j_left']" in message  # the sibling the user must lock
    robot = pinftc.load_robot(DATA / "branched.urdf", locked_joints=["j_left"])
    assert robot.joint_names == ("j_trunk", "j_right")


def test_joint_index_and_configuration_validation(two_link):
    assert two_link.joint_index("joint2") == 1
    assert two_link.joint_index(0) == 0
    with pytest.raises(UnknownJointError, match="joint1, joint2"):
        two_link.joint_index("elbow")
    with pytest.raises(UnknownJointError):
        two_link.joint_index(2)
    with pytest.raises(ParameterError, match=r"shape \(2,\)"):
        two_link.configuration([0.1, 0.2, 0.3])


def test_scaled_rejects_bad_factor(two_link):
    for bad in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(ParameterError, match="inertia scale"):
            two_link.scaled(bad)


def test_second_urdf_as_nominal_must_share_joints(two_link, panda):
    other = pinftc.load_robot(DATA / "two_link_heavy.urdf")
    nominal = two_link.with_inertias_from(other)
    assert nominal.name == "two_link_heavy"
    assert [nominal.model.inertias[j].mass for j in (1, 2)] == [12.0, 1.5]
    assert nominal.gravity == two_link.gravity  # the plant's gravity and kinematics
    assert nominal.model.jointPlacements[2] == two_link.model.jointPlacements[2]
    with pytest.raises(ModelStructureError, match="joints"):
        two_link.with_inertias_from(panda)


def test_effort_limits_come_from_the_urdf(two_link):
    np.testing.assert_array_equal(two_link.effort_limit, [1500.0, 500.0])


def test_locked_joint_named_like_a_link_loads_with_geometry():
    """so100's gripper joint and link share the name 'gripper' (buildReducedModel clash)."""
    robot = pinftc.load_robot("so100")
    assert robot.nv == 5
    assert "gripper" not in robot.joint_names
    geom = robot.load_geometry("visual")
    assert geom.ngeoms > 0
    assert all(Path(obj.meshPath).is_file() for obj in geom.geometryObjects if obj.meshPath)


def test_parser_noise_is_captured_not_printed():
    """urdfdom prints its reason on C-level stderr: pinftc moves it into the exception."""
    import subprocess
    import sys

    code = (
        "import pinftc, sys\n"
        "try:\n"
        f"    pinftc.load_robot({str(DATA / 'no_limits.urdf')!r})\n"
        "except pinftc.errors.URDFParseError as exc:\n"
        "    print(exc.reason)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert "does not specify limits" in proc.stdout
    assert "does not specify limits" not in proc.stderr
