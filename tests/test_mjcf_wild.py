"""MJCF arms as found in the wild (issues 23 and 24): hands, scenes, hostile files.

Fixtures are written here (tmp_path) with the structure of MuJoCo Menagerie's arms: an arm
file with a two-finger hand (slide joints, a tendon coupling them, a joint equality, a
``home`` keyframe holding the fingers' qpos, a sensor) and a ``scene.xml`` that
``<include>``s it. The truths are MuJoCo's own dynamics of the same file and pinftc's
Pinocchio plant on the same arm.
"""

from __future__ import annotations

import os
import re
import struct
import subprocess
import sys
import time
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import pinftc
from pinftc.errors import (
    InvalidInertiaError,
    ModelError,
    ModelStructureError,
    PinftcWarning,
    URDFParseError,
)
from pinftc.mjcf import MAX_XML_DEPTH
from pinftc.plants.mujoco import MuJoCoPlant

FINGERS = ["finger_joint1", "finger_joint2"]


def tetra_stl() -> bytes:
    """A 5 cm tetrahedron as binary STL (MuJoCo reads only binary STL)."""
    v = [(0, 0, 0), (0.05, 0, 0), (0, 0.05, 0), (0, 0, 0.05)]
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    out = b"\0" * 80 + struct.pack("<I", len(faces))
    for face in faces:
        out += struct.pack("<3f", 0, 0, 0)
        for i in face:
            out += struct.pack("<3f", *v[i])
        out += b"\0\0"
    return out


ARM_BODIES = """
    <body name="link0">
      <inertial pos="0 0 0.05" mass="3" diaginertia="0.01 0.01 0.01"/>
      <body name="link1" pos="0 0 0.1">
        <joint name="joint1" axis="0 0 1" range="-2.8 2.8" class="arm"/>
        <inertial pos="0.02 0 0.1" mass="2" diaginertia="0.02 0.02 0.005"/>
        <body name="link2" pos="0 0 0.2">
          <joint name="joint2" axis="0 1 0" range="-1.7 1.7" class="arm"/>
          <inertial pos="0.15 0 0" mass="1.5" diaginertia="0.004 0.012 0.012"/>
          <body name="link3" pos="0.3 0 0">
            <joint name="joint3" axis="0 1 0" range="-2 2" class="arm"/>
            <inertial pos="0.1 0 0" mass="1" diaginertia="0.002 0.006 0.006"/>
            {hand}
          </body>
        </body>
      </body>
    </body>"""

HAND = """<body name="hand" pos="0.2 0 0">
              <inertial pos="0.03 0 0" mass="0.6" diaginertia="0.001 0.001 0.001"/>
              {hand_geom}
              <body name="left_finger" pos="0.05 0 0.02">
                <joint name="finger_joint1" type="slide" axis="0 0 1" range="0 0.04"/>
                <inertial pos="0.01 0 0" mass="0.02" diaginertia="1e-5 1e-5 1e-5"/>
                <geom type="box" size="0.01 0.005 0.005"/>
              </body>
              <body name="right_finger" pos="0.05 0 -0.02">
                <joint name="finger_joint2" type="slide" axis="0 0 -1" range="0 0.04"/>
                <inertial pos="0.01 0 0" mass="0.02" diaginertia="1e-5 1e-5 1e-5"/>
                <geom type="box" size="0.01 0.005 0.005"/>
              </body>
            </body>"""
"""The hand: two fingers on slide joints (Menagerie's panda hand, simplified)."""

HAND_PARTS = {
    "tendon": """<tendon><fixed name="split">
    <joint joint="finger_joint1" coef="0.5"/><joint joint="finger_joint2" coef="0.5"/>
  </fixed></tendon>""",
    "equality": """<equality>
    <joint joint1="finger_joint1" joint2="finger_joint2" solimp="0.95 0.99 0.001"/>
  </equality>""",
    "sensor": '<sensor><jointpos name="f1" joint="finger_joint1"/></sensor>',
    "keyframe": """<keyframe>
    <key name="home" qpos="0 0.3 -0.5 0.04 0.04" ctrl="0 0 0 255"/>
  </keyframe>""",
}

ACTUATORS = """<actuator>
    <general name="a1" joint="joint1" gainprm="100" biasprm="0 -100 -10" ctrlrange="-2.8 2.8"/>
    <motor name="a2" joint="joint2" ctrlrange="-50 50"/>
    <motor name="a3" joint="joint3" ctrlrange="-20 20"/>
    <general name="grip" {grip} ctrlrange="0 255" gainprm="0.01568 0 0" biasprm="0 -100 -10"/>
  </actuator>"""


def arm_xml(parts=tuple(HAND_PARTS), mesh: bool = False, hand: str | None = None) -> str:
    """The Menagerie-like arm: ``parts`` of the hand, a mesh on the hand, another hand."""
    grip = 'tendon="split"' if "tendon" in parts else 'joint="finger_joint1"'
    if hand is None:
        hand = HAND.format(hand_geom='<geom type="mesh" mesh="tetra"/>' if mesh else "")
    return f"""<mujoco model="arm">
  <compiler angle="radian" meshdir="assets" autolimits="true"/>
  <default><default class="arm"><joint armature="0.1"/></default></default>
  <asset>{'<mesh name="tetra" file="tetra.stl"/>' if mesh else ""}</asset>
  <worldbody>{ARM_BODIES.format(hand=hand)}
  </worldbody>
  {"".join(HAND_PARTS[p] for p in parts)}
  {ACTUATORS.format(grip=grip)}
</mujoco>
"""


SCENE = """<mujoco model="arm scene">
  <include file="{arm}"/>
  <statistic center="0.3 0 0.4" extent="1"/>
  <asset>
    <texture type="2d" name="ground" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
      width="300" height="300"/>
    <material name="ground" texture="ground" texrepeat="5 5"/>
  </asset>
  <worldbody>
    <light pos="0 0 1.5" dir="0 0 -1" directional="true"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="ground"/>
  </worldbody>
</mujoco>
"""


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def free_fall(robot, duration: float = 0.05) -> pinftc.Scenario:
    return pinftc.Scenario(
        robot=robot, nominal=robot, reference=None, q0=np.linspace(0.3, -0.4, robot.nv),
        v0=np.zeros(robot.nv), duration=duration, step=1e-3, integrator="rk4",
        mode=pinftc.SampledMode(period=1e-3),
    )  # fmt: skip


def assert_mujoco_dynamics(robot, path: Path, rng) -> None:
    """MuJoCo's qacc of ``path`` (contacts and limits off, no damping) = ABA of pinftc's."""
    model = mujoco.MjModel.from_xml_path(str(path))
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_LIMIT
    data = mujoco.MjData(model)
    pdata = robot.model.createData()
    for _ in range(3):
        q, v, tau = (
            rng.uniform(-1, 1, robot.nv),
            rng.uniform(-1, 1, robot.nv),
            rng.uniform(-3, 3, robot.nv),
        )
        data.qpos[:], data.qvel[:], data.qfrc_applied[:] = q, v, tau
        mujoco.mj_forward(model, data)
        expected = pin.aba(robot.model, pdata, q, v, tau)
        np.testing.assert_allclose(data.qacc, expected, rtol=1e-9, atol=1e-9)


# ------------------------------------------------------------- 1. the hand on the MuJoCo plant
@pytest.mark.parametrize("keep", [False, True], ids=["removed", "kept"])
@pytest.mark.parametrize("part", list(HAND_PARTS))
def test_arm_with_a_locked_hand_runs_on_the_mujoco_plant(tmp_path, part, keep) -> None:
    """Each hand element naming a finger (keyframe, tendon, equality, sensor) alone: MuJoCo
    refused the plant's model; now it is trimmed or removed, noted, and the run equals
    pinftc's own plant (the fingers are welded, so nothing of the hand acts on the arm)."""
    path = write(tmp_path, "arm.xml", arm_xml(parts=(part,)))
    robot = pinftc.load_robot(path, locked_joints=FINGERS)
    assert robot.joint_names == ("joint1", "joint2", "joint3")
    scenario = free_fall(robot)
    reference = pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(robot))
    plant = MuJoCoPlant(keep_mujoco_physics=keep)
    result = pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(robot), plant=plant)
    assert np.abs(result.q - reference.q).max() <= 1e-9
    assert np.ptp(reference.q[:, 1]) > 1e-3  # it moves
    notes = result.scenario["plant"]["notes"]
    expected = {
        "keyframe": "keyframe home: the locked joints' qpos/qvel dropped, ctrl/act dropped",
        "tendon": "tendon split removed (it passes through a locked joint)",
        "equality": "equality constraint (unnamed) removed (on finger_joint1, finger_joint2",
        "sensor": "sensor f1 removed (it reads finger_joint1, removed)",
    }[part]
    assert sum(n.startswith(expected) for n in notes) == 1, notes
    assert not any("physics kept" in n for n in notes)  # what named a finger is gone
    if part == "keyframe":  # the arm's part of the home posture stays in the model
        assert plant.model.nkey == 1
        np.testing.assert_array_equal(plant.model.key_qpos[0], [0.0, 0.3, -0.5])
        np.testing.assert_array_equal(plant.model.key_ctrl[0], [0.0, 0.0, 0.0])


# --------------------------------------------------------------- 4. scene.xml with <include>
def test_a_menagerie_scene_including_the_arm_loads_and_simulates(tmp_path, rng) -> None:
    """scene.xml includes the arm (meshes in assets/): the arm loads, its dynamics are
    MuJoCo's of the scene file, its mesh is found, both plants agree."""
    (tmp_path / "assets").mkdir()
    (tmp_path / "assets" / "tetra.stl").write_bytes(tetra_stl())
    arm = write(tmp_path, "arm.xml", arm_xml(parts=(), mesh=True))
    scene = write(tmp_path, "scene.xml", SCENE.format(arm="arm.xml"))
    robot = pinftc.load_robot(scene, validate=False)  # the hand branches
    assert robot.joint_names == (*(f"joint{i}" for i in (1, 2, 3)), *FINGERS)
    assert_mujoco_dynamics(robot, scene, rng)
    locked = pinftc.load_robot(scene, locked_joints=FINGERS)
    assert locked.nv == 3
    assert locked.model.inertias[3].mass == pytest.approx(1.0 + 0.6 + 2 * 0.02)  # hand merged
    assert arm.is_file()
    # the scene's own <asset> (the floor's material) after the arm's: one section for Pinocchio
    collision = [o.name for o in locked.load_geometry("collision").geometryObjects]
    assert len(collision) == 4 and "floor" in collision  # the floor, the mesh, 2 fingers
    meshes = [o.meshPath for o in locked.load_geometry("visual").geometryObjects]
    assert [Path(m) for m in meshes if m.endswith(".stl")] == [
        (tmp_path / "assets/tetra.stl").resolve()
    ]
    scenario = free_fall(locked)
    reference = pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(locked))
    result = pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(locked), plant="mujoco")
    assert np.abs(result.q - reference.q).max() <= 1e-9


def test_an_include_inside_a_body_and_from_a_subfolder(tmp_path, rng) -> None:
    """The hand in its own file, included inside the arm's last body (a relative name read
    from the model's folder, as MuJoCo does)."""
    write(tmp_path, "parts/hand.xml", f"<mujoco>{HAND.format(hand_geom='')}</mujoco>")
    arm = write(tmp_path, "arm.xml", arm_xml(parts=(), hand='<include file="parts/hand.xml"/>'))
    robot = pinftc.load_robot(arm, validate=False)
    assert robot.joint_names[3:] == tuple(FINGERS)
    assert_mujoco_dynamics(robot, arm, rng)


def test_a_missing_include_is_named(tmp_path) -> None:
    arm = write(tmp_path, "arm.xml", arm_xml(parts=()))
    scene = write(tmp_path, "scene.xml", SCENE.format(arm="robot/arm.xml"))
    with pytest.raises(
        URDFParseError, match=r"<include file='robot/arm.xml'> in scene.xml names no file"
    ):
        pinftc.load_robot(scene)
    assert arm.is_file()


# ------------------------------------------------------------------------ 5. hostile MJCF
def chain(n: int) -> str:
    """``n`` bodies nested, each on a hinge."""
    inner = ""
    for i in reversed(range(n)):
        inner = (
            f'<body name="b{i}" pos="0.01 0 0"><joint name="j{i}" axis="0 1 0"/>'
            f'<inertial pos="0.005 0 0" mass="0.1" diaginertia="1e-4 1e-4 1e-4"/>{inner}</body>'
        )
    return f'<mujoco model="deep"><worldbody>{inner}</worldbody></mujoco>'


def nested_defaults(n: int) -> str:
    classes = "".join(f'<default class="c{i}">' for i in range(n)) + "</default>" * n
    return f"""<mujoco model="classes"><default>{classes}</default><worldbody>
<body name="b"><joint name="j" axis="0 1 0"/>
<inertial pos="0.1 0 0" mass="1" diaginertia="0.01 0.01 0.01"/></body></worldbody></mujoco>"""


def test_ten_thousand_nested_elements_are_refused_not_a_crash(tmp_path) -> None:
    """Pinocchio's recursive parser crashed the process (SIGSEGV) on 10,000 nested bodies:
    run in a child process, which must print the typed refusal and exit normally."""
    write(tmp_path, "bodies.xml", chain(10_000))
    write(tmp_path, "classes.xml", nested_defaults(10_000))
    code = (
        "import sys, pinftc\n"
        "for name in ('bodies.xml', 'classes.xml'):\n"
        "    try:\n"
        "        pinftc.load_robot(name)\n"
        "    except pinftc.errors.ModelError as exc:\n"
        "        print(type(exc).__name__, exc)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    assert len(lines) == 2
    for line in lines:
        assert line.startswith("ModelStructureError") and "nested more than 256 levels" in line


def test_nesting_depth_is_bounded_at_max_xml_depth(tmp_path) -> None:
    """2,000 nested bodies gave a MemoryError; the limit's edge: 253 bodies are 256 levels
    (mujoco, worldbody, the bodies, the innermost body's elements)."""
    for n in (2000, MAX_XML_DEPTH - 2):
        with pytest.raises(ModelStructureError, match=f"nested more than {MAX_XML_DEPTH} levels"):
            pinftc.load_robot(write(tmp_path, f"deep{n}.xml", chain(n)))
    assert pinftc.load_robot(write(tmp_path, "ok.xml", chain(MAX_XML_DEPTH - 3))).nv == 253


def test_an_include_hidden_in_nested_bodies_counts_towards_the_depth(tmp_path) -> None:
    inner = (
        chain(200)
        .replace('<mujoco model="deep"><worldbody>', "<mujoco>")
        .replace("</worldbody></mujoco>", "</mujoco>")
    )
    write(tmp_path, "inner.xml", inner)
    outer = chain(100).replace("</body>", '<include file="inner.xml"/></body>', 1)
    with pytest.raises(ModelStructureError, match="with the included files"):
        pinftc.load_robot(write(tmp_path, "outer.xml", outer))


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this system")
def test_an_include_of_a_fifo_is_refused_not_waited_on(tmp_path) -> None:
    """Opening a FIFO blocks until a writer comes: a child process, with a timeout."""
    os.mkfifo(tmp_path / "parts.xml")
    write(
        tmp_path,
        "arm.xml",
        arm_xml(parts=()).replace("<worldbody>", '<include file="parts.xml"/><worldbody>'),
    )
    code = (
        "import pinftc\n"
        "try:\n"
        "    pinftc.load_robot('arm.xml')\n"
        "except pinftc.errors.ModelError as exc:\n"
        "    print(type(exc).__name__, exc)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "<include file='parts.xml'> in arm.xml is" in done.stdout
    assert "not a regular file" in done.stdout


def test_a_mesh_or_include_that_is_no_regular_file_is_refused(tmp_path) -> None:
    (tmp_path / "assets").mkdir()
    os.mkfifo(tmp_path / "assets" / "tetra.stl")
    path = write(tmp_path, "arm.xml", arm_xml(parts=(), mesh=True))
    with pytest.raises(
        ModelError, match=r"<mesh file='tetra.stl'> may resolve to .*tetra.stl, not a regular file"
    ):
        pinftc.load_robot(path)
    (tmp_path / "parts").mkdir()
    text = arm_xml(parts=()).replace("<worldbody>", '<include file="parts"/><worldbody>')
    with pytest.raises(
        ModelError, match=r"<include file='parts'> in arm2.xml is .*, not a regular file"
    ):
        pinftc.load_robot(write(tmp_path, "arm2.xml", text))


BODY = """<body name="{name}" pos="{x} 0 0">{joint}
  <inertial pos="0.1 0 0" mass="1" diaginertia="0.01 0.01 0.01"/>
  <geom type="box" size="0.1 0.02 0.02" pos="0.1 0 0" mass="0"/>
  <body name="{name}_2" pos="0.2 0 0"><joint name="{name}_j2" axis="0 1 0"/>
    <inertial pos="0.1 0 0" mass="0.5" diaginertia="0.004 0.004 0.004"/></body>
</body>"""


def bodies_mjcf(*bodies: str, sections: int = 1) -> str:
    """Top-level bodies, in one ``<worldbody>`` or one section each."""
    if sections == 1:
        world = f"<worldbody>{''.join(bodies)}</worldbody>"
    else:
        world = "".join(f"<worldbody>{b}</worldbody>" for b in bodies)
    return f'<mujoco model="m"><compiler angle="radian"/>{world}</mujoco>'


def arm_body(name: str = "arm", x: float = 0.0, joint: str | None = None) -> str:
    joint = f'<joint name="{name}_j1" axis="0 1 0"/>' if joint is None else joint
    return BODY.format(name=name, x=x, joint=joint)


TABLE = '<body name="table" pos="1 0 -0.5"><geom type="box" size="0.5 0.5 0.1"/></body>'


@pytest.mark.parametrize(
    "bodies",
    [
        (arm_body("left"), arm_body("right", 1.0)),
        (
            arm_body(),
            '<body name="cube" pos="1 0 0"><freejoint/><geom type="box" size="0.1 0.1 0.1"/>'
            "</body>",
        ),
    ],
    ids=["two-arms", "arm-and-free-cube"],
)
def test_two_moving_bodies_under_the_world_are_refused(tmp_path, bodies) -> None:
    """Pinocchio read the first silently (and the MuJoCo plant simulated both)."""
    path = write(tmp_path, "two.xml", bodies_mjcf(*bodies))
    names = [b.split('"')[1] for b in bodies]
    with pytest.raises(
        ModelStructureError,
        match=rf"2 bodies under <worldbody> have joints \('{names[0]}', '{names[1]}'\)",
    ):
        pinftc.load_robot(path)


@pytest.mark.parametrize("sections", [1, 2], ids=["one-worldbody", "two-worldbodies"])
def test_a_welded_body_before_the_arm(tmp_path, sections, rng) -> None:
    """A table (no joint) first under the world: "no actuated joint" before; now the arm
    loads with MuJoCo's dynamics, and both plants agree (the table never moves)."""
    path = write(tmp_path, "table.xml", bodies_mjcf(TABLE, arm_body(x=0.3), sections=sections))
    robot = pinftc.load_robot(path)
    assert robot.joint_names == ("arm_j1", "arm_j2")
    assert_mujoco_dynamics(robot, path, rng)
    scenario = free_fall(robot)
    reference = pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(robot))
    result = pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(robot), plant="mujoco")
    assert np.abs(result.q - reference.q).max() <= 1e-9


def motor_arm(actuator: str, default: str = "") -> str:
    return f"""<mujoco model="m"><default>{default}</default><worldbody>{arm_body()}</worldbody>
<actuator>{actuator}<motor joint="arm_j2" ctrlrange="-1 1"/></actuator></mujoco>"""


@pytest.mark.parametrize(
    ("actuator", "default", "bad"),
    [
        ('<motor joint="arm_j1" ctrlrange="nan nan"/>', "", "ctrlrange='nan nan'"),
        ('<motor joint="arm_j1" ctrlrange="-1 nan"/>', "", "ctrlrange='-1 nan'"),
        ('<motor joint="arm_j1" forcerange="-2 2 3"/>', "", "forcerange='-2 2 3'"),
        ('<motor joint="arm_j1" ctrlrange="-1 1" gear="nan"/>', "", "gear='nan'"),
        ('<motor joint="arm_j1" ctrlrange="low high"/>', "", "ctrlrange='low high'"),
        (
            '<motor joint="arm_j1" class="c"/>',
            '<default class="c"><motor ctrlrange="nan nan"/></default>',
            "ctrlrange='nan nan'",
        ),
    ],
    ids=["nan", "half-nan", "three-numbers", "gear-nan", "words", "default-class"],
)
def test_actuator_numbers_that_are_no_limits_are_refused(tmp_path, actuator, default, bad) -> None:
    """``ctrlrange="nan nan"`` became no torque limit at all (infinite); now refused."""
    path = write(tmp_path, "motors.xml", motor_arm(actuator, default))
    with pytest.raises(URDFParseError, match=rf"{bad}, expected .* \(not NaN\)"):
        pinftc.load_robot(path)
    fine = write(tmp_path, "fine.xml", motor_arm('<motor joint="arm_j1" ctrlrange="-3 3"/>'))
    np.testing.assert_array_equal(pinftc.load_robot(fine).effort_limit, [3.0, 1.0])


@pytest.mark.parametrize(
    ("attribute", "value", "expected"),
    [
        ("mass", "-1", "a finite number >= 0 [kg]"),
        ("mass", "nan", "a finite number >= 0 [kg]"),
        ("diaginertia", "-0.01 0.01 0.01", "3 finite numbers >= 0 [kg m²]"),
    ],
)
@pytest.mark.parametrize("validate", [True, False])
def test_negative_or_nan_inertia_numbers_are_named(
    tmp_path, attribute, value, expected, validate
) -> None:
    """Pinocchio read ``mass="-1"`` as 0 kg ("got 0.0") and a negative moment as 0: the
    file's value is named, with or without the physical checks."""
    text = bodies_mjcf(arm_body()).replace(
        '<inertial pos="0.1 0 0" mass="0.5" diaginertia="0.004 0.004 0.004"/>',
        '<inertial pos="0.1 0 0" mass="0.5" diaginertia="0.004 0.004 0.004"/>'.replace(
            {"mass": 'mass="0.5"', "diaginertia": 'diaginertia="0.004 0.004 0.004"'}[attribute],
            f'{attribute}="{value}"',
        ),
    )
    path = write(tmp_path, "mass.xml", text)
    message = f"link 'arm_2': <inertial {attribute}='{value}'> in mass.xml: expected {expected}"
    with pytest.raises(InvalidInertiaError, match=re.escape(message)):
        pinftc.load_robot(path, validate=validate)


def tendon_arm(extra: str) -> str:
    return arm_xml(parts=()).replace("<actuator>", extra + "\n  <actuator>")


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (
            '<tendon><fixed name="couple"><joint joint="joint2" coef="1"/>'
            '<joint joint="joint3" coef="-1"/></fixed></tendon>',
            "tendon couple (joint2, joint3)",
        ),
        (
            '<equality><joint name="eq" joint1="joint2" joint2="joint3"/></equality>',
            "equality constraint eq (joints joint2, joint3)",
        ),
        (
            '<equality><connect name="loop" body1="link1" body2="link3" anchor="0 0 0"/>'
            "</equality>",
            "equality constraint loop (connect link1 and link3)",
        ),
    ],
    ids=["tendon", "joint-equality", "connect"],
)
def test_equalities_and_tendons_acting_on_the_arm_are_warned_about(tmp_path, extra, named) -> None:
    """pinftc's plant has neither: a warning names them (silently ignored before)."""
    path = write(tmp_path, "arm.xml", tendon_arm(extra))
    with pytest.warns(PinftcWarning, match=re.escape(f"arm.xml: {named}: not modelled by pinftc")):
        pinftc.load_robot(path, locked_joints=FINGERS)


def test_constraints_inside_the_locked_hand_are_not_warned_about(tmp_path) -> None:
    """The finger tendon, finger equality and a weld inside the rigid hand do nothing once
    the fingers are locked; unlocked, the fingers' tendon and equality are named."""
    weld = '<equality><weld name="hold" body1="left_finger" body2="hand"/></equality>'
    text = arm_xml(parts=("tendon", "equality")).replace("<actuator>", weld + "<actuator>")
    path = write(tmp_path, "arm.xml", text)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PinftcWarning)
        pinftc.load_robot(path, locked_joints=FINGERS)
    with pytest.warns(PinftcWarning) as caught:
        pinftc.load_robot(path, validate=False)
    message = str(caught[0].message)
    for item in (
        "tendon split (finger_joint1, finger_joint2)",
        "equality constraint hold (weld left_finger and hand)",
        "equality constraint (unnamed) (joints finger_joint1, finger_joint2)",
    ):
        assert item in message


@pytest.mark.parametrize(
    "filler",
    [
        lambda n: "<!-- " + "x" * n + " -->",
        lambda n: '<asset><mesh name="m" vertex="' + "0.1 0.2 0.3 " * (n // 12) + '"/></asset>',
    ],
    ids=["long-comment", "long-inline-mesh"],
)
def test_a_large_file_is_parsed_once_and_quickly(tmp_path, filler) -> None:
    """A file with one 12 MB token: fed in chunks, expat rescans it per chunk, and the
    file was parsed three times (over 30 s, 45 s at 50 MB); now once, whole."""
    text = bodies_mjcf(arm_body()).replace("</mujoco>", filler(12_000_000) + "</mujoco>")
    path = write(tmp_path, "big.xml", text)
    start = time.perf_counter()
    robot = pinftc.load_robot(path)
    assert robot.geometry_count() == 1
    assert time.perf_counter() - start < 15.0  # measured 1.5-3 s; before: 36 s


def test_includes_adding_up_to_too_many_bytes_are_refused(tmp_path, monkeypatch) -> None:
    """One big file included many times would be copied each time (an include bomb)."""
    monkeypatch.setattr(pinftc.mjcf, "MAX_MERGED_BYTES", 1_000_000)
    write(tmp_path, "big.xml", "<mujoco><!-- " + "x" * 100_000 + " --></mujoco>")
    includes = '<include file="big.xml"/>' * 11
    path = write(
        tmp_path,
        "arm.xml",
        bodies_mjcf(arm_body()).replace("<worldbody>", includes + "<worldbody>"),
    )
    with pytest.raises(ModelError, match="its <include>s add up to more than 1,000,000 bytes"):
        pinftc.load_robot(path)
    nine = write(
        tmp_path,
        "ten.xml",
        bodies_mjcf(arm_body()).replace("<worldbody>", includes[: 9 * 25] + "<worldbody>"),
    )
    assert pinftc.load_robot(nine).nv == 2
