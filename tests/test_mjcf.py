"""MJCF arms (pinftc.mjcf): loading, validation, dynamics against MuJoCo, plants, playback."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import pinftc
from pinftc.cli import main as cli_main
from pinftc.defaults import default_scenario, heuristic_gains
from pinftc.errors import InvalidInertiaError, ModelError, ModelStructureError
from pinftc.plants.mujoco import MuJoCoPlant
from pinftc.viewer.recording import record_html

SHIPPED = Path(pinftc.load_robot("three_link_mjcf").urdf_path)

# A unit tetrahedron as ASCII STL (written here: no third-party mesh).
TETRAHEDRON_STL = """solid tetra
facet normal 0 0 -1
 outer loop
  vertex 0 0 0
  vertex 0.1 0 0
  vertex 0 0.1 0
 endloop
endfacet
facet normal 0 -1 0
 outer loop
  vertex 0 0 0
  vertex 0 0 0.1
  vertex 0.1 0 0
 endloop
endfacet
facet normal -1 0 0
 outer loop
  vertex 0 0 0
  vertex 0 0.1 0
  vertex 0 0 0.1
 endloop
endfacet
facet normal 0.577 0.577 0.577
 outer loop
  vertex 0.1 0 0
  vertex 0 0 0.1
  vertex 0 0.1 0
 endloop
endfacet
endsolid tetra
"""


def one_body_mjcf(joint: str = '<joint name="j" type="hinge" axis="0 1 0"/>', mass: float = 1.0,
                  extra_asset: str = "", extra_geom: str = "") -> str:  # fmt: skip
    return f"""<mujoco model="one">
  <compiler angle="radian" meshdir="meshes"/>
  <asset>{extra_asset}</asset>
  <worldbody>
    <body name="b" pos="0 0 0.1">
      {joint}
      <inertial pos="0.2 0 0" mass="{mass}" diaginertia="0.01 0.02 0.02"/>
      <geom type="sphere" size="0.05" pos="0.2 0 0"/>
      {extra_geom}
    </body>
  </worldbody>
</mujoco>
"""


def test_shipped_mjcf_arm_loads_with_urdf_defaults(tmp_path, monkeypatch) -> None:
    robot = pinftc.load_robot("three_link_mjcf")
    assert robot.source_format == "mjcf" and robot.nv == 3
    assert robot.joint_names == ("shoulder", "elbow", "wrist")
    assert robot.gravity == pytest.approx(9.81)
    np.testing.assert_array_equal(robot.damping, [0.4, 0.3, 0.2])
    np.testing.assert_array_equal(robot.model.armature, [0.01, 0.01, 0.005])
    shutil.copy(SHIPPED, tmp_path / "arm.xml")
    monkeypatch.chdir(tmp_path)
    copy = pinftc.load_robot("arm.xml", gravity=3.0)  # a bare file name is a path
    assert copy.name == "arm" and copy.gravity == 3.0 and copy.source_format == "mjcf"
    locked = pinftc.load_robot("arm.xml", locked_joints=["wrist"])
    assert locked.joint_names == ("shoulder", "elbow")


def test_pinocchio_dynamics_of_the_mjcf_equal_mujocos(rng) -> None:
    """An independent engine on the same file: MuJoCo's qacc = ABA(q, q̇, τ − D q̇).

    MuJoCo applies the file's joint damping D, Pinocchio's ABA does not; both add armature.
    Contacts off (the links' capsules touch the base cylinder in some postures).
    """
    robot = pinftc.load_robot("three_link_mjcf")
    model = mujoco.MjModel.from_xml_path(str(SHIPPED))
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    data = mujoco.MjData(model)
    pdata = robot.model.createData()
    damping = np.array([0.4, 0.3, 0.2])
    for _ in range(5):
        q, v, tau = rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3), rng.uniform(-5, 5, 3)
        data.qpos[:], data.qvel[:], data.qfrc_applied[:] = q, v, tau
        mujoco.mj_forward(model, data)
        expected = pin.aba(robot.model, pdata, q, v, tau - damping * v)
        np.testing.assert_allclose(data.qacc, expected, rtol=1e-10, atol=1e-10)


def test_mujoco_plant_on_the_mjcf_arm_agrees_with_pinocchio() -> None:
    robot = pinftc.load_robot("three_link_mjcf")
    scenario = dataclasses.replace(
        default_scenario(robot, duration=2.0, fault_onset=0.5),
        mode=pinftc.SampledMode(period=1e-3), integrator="rk4", step=5e-4,
    )  # fmt: skip
    gains = heuristic_gains(scenario.nominal, scenario.reference)
    reference = pinftc.simulate(scenario, pinftc.AFTSMC(scenario.nominal, gains))
    result = pinftc.simulate(scenario, pinftc.AFTSMC(scenario.nominal, gains), plant="mujoco")
    assert np.abs(result.q - reference.q).max() <= 1e-9
    notes = result.scenario["plant"]["notes"]
    assert sum("replaced by a motor" in n for n in notes) == 3
    assert any("MJCF damping 0.4 0.3 0.2" in n for n in notes)


def test_validation_is_the_urdfs(tmp_path) -> None:
    free = tmp_path / "free.xml"
    free.write_text(one_body_mjcf('<freejoint name="float"/>'), encoding="utf-8")
    with pytest.raises(ModelStructureError, match="floating base"):
        pinftc.load_robot(free)
    massless = tmp_path / "massless.xml"
    massless.write_text(one_body_mjcf(mass=0.0), encoding="utf-8")
    with pytest.raises(InvalidInertiaError, match="mass must be > 0"):
        pinftc.load_robot(massless)


def test_playback_from_mjcf_meshes(tmp_path) -> None:
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "tetra.stl").write_text(TETRAHEDRON_STL, encoding="utf-8")
    path = tmp_path / "meshy.xml"
    path.write_text(
        one_body_mjcf(extra_asset='<mesh name="tetra" file="tetra.stl"/>',
                      extra_geom='<geom type="mesh" mesh="tetra"/>'),
        encoding="utf-8",
    )  # fmt: skip
    robot = pinftc.load_robot(path)
    geometry = robot.load_geometry("visual")
    meshes = [o for o in geometry.geometryObjects if o.meshPath.endswith(".stl")]
    assert [Path(o.meshPath).name for o in meshes] == ["tetra.stl"]
    scenario = pinftc.Scenario(
        robot=robot, nominal=robot, reference=None, q0=[0.2], v0=[0.0], duration=0.2,
        step=1e-3, integrator="rk4",
    )  # fmt: skip
    result = pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(robot))
    out = record_html(result, tmp_path / "play.html")
    text = Path(out).read_text(encoding="utf-8")
    assert "<html" in text.lower() and len(text) > 10_000


def test_files_outside_the_model_folder_are_refused(tmp_path) -> None:
    (tmp_path / "secret.stl").write_text(TETRAHEDRON_STL, encoding="utf-8")
    inner = tmp_path / "model"
    (inner / "meshes").mkdir(parents=True)
    path = inner / "arm.xml"
    path.write_text(
        one_body_mjcf(extra_asset='<mesh name="s" file="../../secret.stl"/>',
                      extra_geom='<geom type="mesh" mesh="s"/>'),
        encoding="utf-8",
    )  # fmt: skip
    with pytest.raises(ModelError, match=r"outside the model's folder"):
        pinftc.load_robot(path)


def test_robots_command_shows_the_format(capsys) -> None:
    assert cli_main(["robots", "--json", "three_link_mjcf", "two_link"]) == 0
    entries = {e["name"]: e for e in json.loads(capsys.readouterr().out)}
    assert entries["three_link_mjcf"]["format"] == "mjcf"
    assert entries["two_link"]["format"] == "urdf"
    assert cli_main(["robots", "three_link_mjcf"]) == 0
    header, _, row = capsys.readouterr().out.splitlines()[:3]
    assert header.split()[:6] == ["name", "dof", "nq", "nv", "source", "format"]
    assert row.split()[5] == "mjcf"


def test_locked_joint_of_an_mjcf_arm_in_both_plants() -> None:
    """The elbow locked at 0: Pinocchio reduces the model, MuJoCo welds the body; free fall."""
    robot = pinftc.load_robot("three_link_mjcf", locked_joints=["elbow"])
    scenario = pinftc.Scenario(
        robot=robot, nominal=robot, reference=None, q0=[0.3, 0.2], v0=[0.0, 0.0],
        duration=1.0, step=1e-3, integrator="rk4", mode=pinftc.SampledMode(period=1e-3),
    )  # fmt: skip
    reference = pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(robot))
    result = pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(robot), plant="mujoco")
    assert np.ptp(reference.q[:, 0]) > 1.0  # it swings
    assert np.abs(result.q - reference.q).max() <= 1e-9
    assert (
        "locked joint elbow removed (its body welded at qpos0)" in result.scenario["plant"]["notes"]
    )


def mujoco_only_physics_arm(tmp_path: Path) -> Path:
    """The shipped arm plus physics Pinocchio's MJCF parser does not read."""
    text = SHIPPED.read_text(encoding="utf-8")
    text = text.replace(
        '<option gravity="0 0 -9.81"/>',
        '<option gravity="0 0 -9.81" density="1.2" viscosity="0.5" wind="1 0 0"/>',
    )
    text = text.replace('damping="0.4"', 'damping="0.4" stiffness="50" springref="0.3"')
    text = text.replace(
        '<body name="link2" pos="0.5 0 0">', '<body name="link2" pos="0.5 0 0" gravcomp="1">'
    )
    text = text.replace("  <actuator>", """  <tendon>
    <fixed name="coupling" stiffness="20">
      <joint joint="elbow" coef="1"/><joint joint="wrist" coef="-1"/>
    </fixed>
  </tendon>
  <equality><joint name="lock" joint1="shoulder" joint2="elbow"/></equality>
  <actuator>""")  # fmt: skip
    path = tmp_path / "extra_physics.xml"
    path.write_text(text, encoding="utf-8")
    return path


def test_mujoco_only_physics_is_removed_and_listed_unless_kept(tmp_path) -> None:
    """Stiffness, gravcomp, fluid forces, a tendon and an equality: the Pinocchio plant has
    none, so by default the MuJoCo plant drops each (and says so) and the two agree."""
    with pytest.warns(pinftc.PinftcWarning, match="tendon coupling .* not modelled by pinftc"):
        robot = pinftc.load_robot(mujoco_only_physics_arm(tmp_path))
    scenario = pinftc.Scenario(
        robot=robot, nominal=robot, reference=None, q0=np.array([0.3, -0.4, 0.2]),
        v0=np.zeros(3), duration=0.5, step=1e-3, integrator="rk4",
        mode=pinftc.SampledMode(period=1e-3),
    )  # fmt: skip
    reference = pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(robot))
    result = pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(robot), plant="mujoco")
    assert np.abs(result.q - reference.q).max() <= 1e-9
    removed = [n for n in result.scenario["plant"]["notes"] if "physics removed" in n]
    for item in ("joint shoulder: stiffness 50.0", "body link2: gravcomp 1.0",
                 "fluid density 1.2", "fluid viscosity 0.5", "wind 1.0 0.0 0.0",
                 "equality constraint lock", "tendon coupling"):  # fmt: skip
        assert sum(item in n for n in removed) == 1, item
    kept = pinftc.simulate(
        scenario, pinftc.controllers.ZeroTorque(robot), plant=MuJoCoPlant(keep_mujoco_physics=True)
    )
    assert np.abs(kept.q - reference.q).max() > 0.1
    notes = kept.scenario["plant"]["notes"]
    assert sum("physics kept" in n for n in notes) == 7


LIMITS_MJCF = """<mujoco model="limits">
  <compiler angle="radian"/>
  <default>
    <default class="strong"><motor gear="4" ctrlrange="-3 3" forcerange="-2.5 2.5"/></default>
  </default>
  <worldbody>
    <body name="l1"><joint name="j1" axis="0 1 0"/>
      <inertial pos="0.1 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
      <body name="l2" pos="0.2 0 0"><joint name="j2" axis="0 1 0"/>
        <inertial pos="0.1 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
        <body name="l3" pos="0.2 0 0"><joint name="j3" axis="0 1 0" actuatorfrcrange="-7 7"/>
          <inertial pos="0.1 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
          <body name="l4" pos="0.2 0 0"><joint name="j4" axis="0 1 0"/>
            <inertial pos="0.1 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
            <body name="l5" pos="0.2 0 0"><joint name="j5" axis="0 1 0"/>
              <inertial pos="0.1 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="j1" gear="5" ctrlrange="-2 2"/>
    <motor joint="j2" class="strong"/>
    <motor joint="j3" gear="2" ctrlrange="-5 5"/>
    <motor joint="j4"/>
    <motor joint="j5" ctrlrange="-1 1" ctrllimited="false"/>
  </actuator>
</mujoco>
"""


def test_mjcf_actuator_limits_become_effort_limits_as_mujoco_applies_them(tmp_path) -> None:
    """The truth is MuJoCo itself: a huge control, and the joint torque it lets through."""
    path = tmp_path / "limits.xml"
    path.write_text(LIMITS_MJCF, encoding="utf-8")
    robot = pinftc.load_robot(path)
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    data.ctrl[:] = 1e9
    mujoco.mj_forward(model, data)
    delivered = np.where(np.abs(data.qfrc_actuator) > 1e8, np.inf, data.qfrc_actuator)
    np.testing.assert_array_equal(delivered, [10.0, 10.0, 7.0, np.inf, np.inf])
    np.testing.assert_array_equal(robot.effort_limit, delivered)
    shipped = pinftc.load_robot("three_link_mjcf")
    np.testing.assert_array_equal(shipped.effort_limit, [60.0, 30.0, 10.0])


def test_saturation_urdf_on_the_mjcf_arm_uses_its_motor_limits(tmp_path, capsys) -> None:
    """The motors' ctrlrange and the wrist's actuatorfrcrange saturate the command; the
    faulty torque sat(τ) + ψ then exceeds them on both plants (MuJoCo does not clip again)."""
    arm = tmp_path / "arm.xml"
    arm.write_text(
        SHIPPED.read_text(encoding="utf-8").replace(
            'damping="0.2"', 'damping="0.2" actuatorfrcrange="-1 1"'
        ),
        encoding="utf-8",
    )
    robot = pinftc.load_robot(arm)
    scenario = dataclasses.replace(
        default_scenario(robot, duration=0.05), saturation="urdf", step=5e-4,
        mode=pinftc.SampledMode(period=1e-3), integrator="rk4",
        faults=(pinftc.faults.Bias(bias=[5.0, 5.0, 3.0], onset=0.0, rate=float("inf")),),
    )  # fmt: skip
    np.testing.assert_array_equal(scenario.torque_limits(), [60.0, 30.0, 1.0])
    gains = heuristic_gains(scenario.nominal, scenario.reference)
    reference = pinftc.simulate(scenario, pinftc.AFTSMC(scenario.nominal, gains))
    result = pinftc.simulate(scenario, pinftc.AFTSMC(scenario.nominal, gains), plant="mujoco")
    assert reference.saturated[:, 2].any()
    assert np.abs(reference.tau_applied[:, 2]).max() > 2.0  # measured 2.53 N m
    np.testing.assert_allclose(result.tau_applied, reference.tau_applied, rtol=0, atol=1e-9)
    assert np.abs(result.q - reference.q).max() <= 1e-9
    notes = result.scenario["plant"]["notes"]
    assert any("clips the command at 60.0 30.0 1.0 N m" in n for n in notes)
    assert any("joint wrist: actuatorfrcrange -1.0 1.0 N m not applied" in n for n in notes)
    assert cli_main(["robots", "three_link_mjcf"]) == 0
    assert "60 30 10" in capsys.readouterr().out
