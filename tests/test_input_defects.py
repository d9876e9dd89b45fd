"""Input that used to give a wrong model, a wrong run, a traceback or a misleading message.

Each test feeds one kind of bad (or surprising) input and checks the typed error, the
value it names and, where there is one, the way out it offers.
"""

from __future__ import annotations

import dataclasses
import json
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc.errors import (
    GainError,
    InvalidInertiaError,
    ModelStructureError,
    ParameterError,
    PinftcWarning,
    ResultFileError,
    ScenarioError,
    UnknownControllerError,
    URDFParseError,
    UserFunctionError,
)

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests" / "data"

# A 2-dof planar arm with physically consistent links; variants below break one thing.
ARM = """<?xml version="1.0"?>
<robot name="arm">
  <link name="base"/>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.5 0 0"/>
      <mass value="{m1}"/>
      <inertia ixx="{ixx1}" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <link name="forearm">
    <inertial>
      <origin xyz="0.5 0 0"/>
      <mass value="1"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="{iyy2}" iyz="0" izz="{izz2}"/>
    </inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/>
    <child link="upper_arm"/>
    <origin xyz="1 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="100" velocity="10"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="1 0 0"/>
    <axis xyz="{axis2}"/>
    <limit lower="{lower2}" upper="{upper2}" effort="100" velocity="10"/>
    {mimic2}
  </joint>
  {extra}
</robot>
"""
GOOD = {
    "m1": "1",
    "ixx1": "0.01",
    "iyy2": "0.01",
    "izz2": "0.01",
    "axis2": "0 0 1",
    "lower2": "-3",
    "upper2": "3",
    "mimic2": "",
    "extra": "",
}


def arm_urdf(tmp_path: Path, name: str = "arm", **changes: str) -> Path:
    path = tmp_path / f"{name}.urdf"
    path.write_text(ARM.format(**{**GOOD, **changes}))
    return path


def toml(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_the_good_arm_loads(tmp_path):
    """The base of every variant below is valid (so each failure is the variant's)."""
    robot = pinftc.load_robot(arm_urdf(tmp_path))
    assert robot.joint_names == ("j1", "j2")
    assert [float(i.mass) for i in robot.model.inertias[1:]] == [1.0, 1.0]


# ------------------------------------------------------------------ 5. <inertial> garbage
@pytest.mark.parametrize("value", ["nan", "inf", "-inf", "abc"])
@pytest.mark.parametrize(
    ("field", "link", "attribute"),
    [("m1", "upper_arm", "mass"), ("ixx1", "upper_arm", "ixx"), ("iyy2", "forearm", "iyy")],
)
def test_unparsable_inertial_numbers_are_refused_naming_the_link(
    tmp_path, field, link, attribute, value
):
    """urdfdom drops such an <inertial> (zero mass and inertia) and says so only on stderr."""
    path = arm_urdf(tmp_path, **{field: value})
    with pytest.raises(InvalidInertiaError) as info:
        pinftc.load_robot(path, validate=False)  # not a physics check: refused either way
    assert info.value.link == link
    message = str(info.value)
    assert "<inertial>" in message and attribute in message
    assert "must be > 0 kg, got 0.0" not in message  # the old, misleading reason


# ------------------------------------------------------------------ 6. duration vs step
def test_duration_not_a_multiple_of_the_step_is_refused(tmp_path):
    """1.0 s with h = 0.3 s used to end silently at 0.9 s; refused, offering 0.9 and 1.2 s."""
    base = pinftc.paper_scenario(duration=0.1)
    with pytest.raises(ScenarioError, match=r"whole multiple of the step 0\.3 s") as info:
        dataclasses.replace(base, duration=1.0, step=0.3)
    assert "0.9" in str(info.value) and "1.2" in str(info.value)
    path = toml(tmp_path, 'duration = 1.0\nstep = 0.3\n[robot]\nname = "two_link"\n')
    with pytest.raises(ScenarioError, match="whole multiple"):
        pinftc.load_scenario_file(path)
    # a whole multiple up to round-off is fine, and ends exactly at the duration
    ok = dataclasses.replace(base, duration=0.3, step=0.1)
    assert pinftc.simulate(ok, "ctc").t[-1] == pytest.approx(0.3, abs=1e-12)


# ------------------------------------------------------------------ 7. faults and the arm
def test_losses_of_effectiveness_summing_past_one_on_a_joint_are_refused(two_link):
    """S23: sum of the kappas active on one joint <= 1 (else the actuator reverses)."""
    base = pinftc.paper_scenario(duration=0.1)
    loe = pinftc.faults.LossOfEffectiveness
    two = (loe(kappa=0.6, joints=["joint1"]), loe(kappa=[0.6, 0.1], onset=0.05))
    with pytest.raises(ScenarioError, match=r"joint 'joint1'.*<= 1.*got 1\.2"):
        dataclasses.replace(base, faults=two)
    with pytest.raises(ParameterError, match="joint1"):
        pinftc.faults.FaultModel.build(two_link, two)
    # exactly 1 is allowed (a dead actuator), and other joints do not add up
    fine = (
        loe(kappa=0.5, joints=["joint1"]),
        loe(kappa=0.5, joints=[0]),
        loe(kappa=0.9, joints=[1]),
    )
    assert len(dataclasses.replace(base, faults=fine).faults) == 3


def test_mimic_joints_are_refused_unless_locked(tmp_path):
    path = arm_urdf(tmp_path, mimic2='<mimic joint="j1" multiplier="1" offset="0"/>')
    with pytest.raises(ModelStructureError, match=r"'j2' mimics 'j1'.*locked_joints=\['j2'\]"):
        pinftc.load_robot(path)
    with pytest.raises(ModelStructureError, match="mimics"):
        pinftc.load_robot(path, validate=False)
    locked = pinftc.load_robot(path, locked_joints=["j2"])
    assert locked.joint_names == ("j1",)


def test_position_limits_lower_above_upper_are_refused(tmp_path):
    path = arm_urdf(tmp_path, lower2="2", upper2="-2")
    with pytest.raises(ModelStructureError, match=r"joint 'j2'.*lower = 2 > upper = -2"):
        pinftc.load_robot(path, validate=False)


def test_initial_posture_outside_the_limits_warns_naming_the_joint(two_link):
    base = pinftc.paper_scenario(duration=0.1)
    lower, upper = pinftc.defaults.angle_limits(two_link)
    assert np.isfinite(upper[1])
    with pytest.warns(PinftcWarning, match=r"q0 of joint 'joint2' = .* outside its limits"):
        dataclasses.replace(base, q0=np.array([0.5, upper[1] + 0.5]))
    with warnings.catch_warnings():
        warnings.simplefilter("error", PinftcWarning)
        dataclasses.replace(base, q0=np.array([0.5, 0.5]))  # inside: no warning


@pytest.mark.parametrize("value", ["0", "0.0", "[0.0, 10.0]", "-1"])
def test_zero_saturation_in_a_file_is_refused_not_none(tmp_path, value):
    path = toml(tmp_path, f'duration = 0.1\nsaturation = {value}\n[robot]\nname = "two_link"\n')
    with pytest.raises(ScenarioError, match=r"saturation.* must be > 0"):
        pinftc.load_scenario_file(path)
    for word, expected in (('"none"', None), ("false", None), ('"urdf"', "urdf"), ("true", "urdf")):
        path = toml(tmp_path, f'duration = 0.1\nsaturation = {word}\n[robot]\nname = "two_link"\n')
        assert pinftc.load_scenario_file(path).scenario.saturation == expected


# ------------------------------------------------------------------ 10. typed errors, table
def _scenario(**changes):
    return dataclasses.replace(pinftc.paper_scenario(duration=0.1), **changes)


def _write(path: Path, payload: bytes) -> Path:
    path.write_bytes(payload)
    return path


def _result_with(tmp_path: Path, **arrays) -> Path:
    res = pinftc.simulate(pinftc.paper_scenario(duration=0.01), "ctc")
    stem = tmp_path / "bad"
    res.save(stem)
    data = dict(np.load(f"{stem}.npz"))
    data.update(arrays)
    np.savez(f"{stem}.npz", **data)
    return Path(f"{stem}.npz")


def _heuristic_key(tmp_path: Path) -> None:
    pinftc.load_scenario_file(
        toml(
            tmp_path,
            'duration = 0.1\n[robot]\nname = "panda"\n[controllers.aftsmc]\n'
            'preset = "heuristic"\n[controllers.aftsmc.heuristic]\nbogus = 1\n',
        )
    )


def _exit_in_user_function(tmp_path: Path) -> None:
    (tmp_path / "leave.py").write_text(
        "import sys\nimport numpy as np\n\ndef ref(t):\n    sys.exit(3)\n"
    )
    pinftc.load_scenario_file(
        toml(
            tmp_path,
            'duration = 0.1\n[robot]\nname = "two_link"\n'
            '[reference]\nkind = "python"\nfunction = "leave.py:ref"\n',
        ),
        allow_python=True,
    )


TYPED_ERRORS = {
    # name: (call(tmp_path), error type, substring naming the bad value)
    "huge duration": (lambda p: _scenario(duration=1e6, step=1e-6), ScenarioError, "GiB"),
    "tiny step": (lambda p: _scenario(duration=10.0, step=1e-9), ScenarioError, "1e+10 steps"),
    "unknown heuristic key": (_heuristic_key, ScenarioError, "heuristic.bogus"),
    "empty result": (
        lambda p: pinftc.Result.load(_write(p / "e.npz", b"")),
        ResultFileError,
        "empty",
    ),
    "corrupt result": (
        lambda p: pinftc.Result.load(_write(p / "c.npz", b"PK\x03\x04 not a zip")),
        ResultFileError,
        "c.npz",
    ),
    "result holding one array": (
        lambda p: pinftc.Result.load(_write(p / "a.npz", b"\x93NUMPY" + b"\x00" * 120)),
        ResultFileError,
        "a.npz",
    ),
    "wrong-shaped result": (
        lambda p: pinftc.Result.load(_result_with(p, q=np.zeros((3, 2)))),
        ResultFileError,
        "'q' has shape (3, 2)",
    ),
    "result with too few joints": (
        lambda p: pinftc.Result.load(_result_with(p, tau=np.zeros((21, 1)))),
        ResultFileError,
        "'tau' has 1 columns",
    ),
    "result json not an object": (
        lambda p: (
            _result_with(p),
            (p / "bad.json").write_text("[1, 2]"),
            pinftc.Result.load(p / "bad.npz"),
        ),
        ResultFileError,
        "bad.json",
    ),
    "AFTSMC(None)": (lambda p: pinftc.AFTSMC(None), ParameterError, "None"),
    "simulate(None)": (lambda p: pinftc.simulate(None), ParameterError, "None"),
    "simulate(controller=5)": (
        lambda p: pinftc.simulate(pinftc.paper_scenario(duration=0.01), 5),
        ParameterError,
        "5",
    ),
    "make_controller(None name)": (
        lambda p: pinftc.make_controller(None, pinftc.load_robot("two_link")),
        UnknownControllerError,
        "None",
    ),
    "package_dirs=5": (
        lambda p: pinftc.load_robot("two_link", package_dirs=5),
        ParameterError,
        "5",
    ),
    "metrics=None": (lambda p: _scenario(metrics=None), ScenarioError, "metrics"),
    "name=5": (lambda p: _scenario(name=5), ScenarioError, "name must be a string, got 5"),
    "joints=[True]": (
        lambda p: pinftc.faults.LossOfEffectiveness(joints=[True]),
        ParameterError,
        "True",
    ),
    "AFTSMCGains(alpha=True)": (lambda p: pinftc.AFTSMCGains(alpha=True), GainError, "True"),
    "AFTSMCGains(beta=[1, False])": (
        lambda p: pinftc.AFTSMCGains(beta=[1.0, False]),
        GainError,
        "False",
    ),
    "sys.exit in a user function": (_exit_in_user_function, ScenarioError, "sys.exit(3)"),
}


@pytest.mark.parametrize("case", sorted(TYPED_ERRORS))
def test_bad_input_is_a_typed_error_naming_the_value(tmp_path, case):
    call, error, needle = TYPED_ERRORS[case]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PinftcWarning)
        with pytest.raises(error) as info:
            call(tmp_path)
    assert needle in str(info.value), str(info.value)


def test_sys_exit_in_a_user_function_during_a_run_is_a_user_function_error(tmp_path):
    """Inside pinftc run: one line, exit 2 (not the user's code 3)."""
    (tmp_path / "late.py").write_text(
        "import sys\nimport numpy as np\n\n"
        "def push(t, q, v):\n"
        "    if t > 0.05:\n        sys.exit(3)\n"
        "    return np.zeros(2)\n"
    )
    from pinftc.scenario_file import UserFunction

    def leave(t):
        sys.exit(3)

    with pytest.raises(UserFunctionError, match=r"at t = 0\.25 s: called sys\.exit\(3\)"):
        UserFunction(leave, "late.py:ref", "reference")(0.25)
    path = toml(
        tmp_path,
        'duration = 0.1\n[robot]\nname = "two_link"\n'
        '[disturbance]\nkind = "python"\nfunction = "late.py:push"\n',
    )
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pinftc.cli",
            "run",
            str(path),
            "--allow-python",
            "--no-html",
            "-q",
            "--out",
            str(tmp_path / "out"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 2, proc.stderr
    errors = [ln for ln in proc.stderr.splitlines() if "error" in ln]
    assert len(errors) == 1 and "sys.exit(3)" in errors[0] and "Traceback" not in proc.stderr


# ------------------------------------------------------------------ 11. messages
def test_zero_axis_is_blamed_on_its_own_joint(tmp_path):
    path = arm_urdf(tmp_path, axis2="0 0 0")
    with pytest.raises(ModelStructureError, match="joint 'j2' has a zero axis") as info:
        pinftc.load_robot(path)
    assert "j1" not in str(info.value)


def test_a_link_with_two_parents_is_not_called_branched(tmp_path):
    extra = (
        '<joint name="j3" type="revolute"><parent link="base"/><child link="forearm"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
    )
    with pytest.raises(ModelStructureError, match="'forearm' is the child of two joints") as info:
        pinftc.load_robot(arm_urdf(tmp_path, extra=extra))
    assert "branched" not in str(info.value)


def test_a_folder_as_robot_says_it_is_a_folder(tmp_path):
    folder = tmp_path / "my_arm.urdf"
    folder.mkdir()
    for source in (folder, str(tmp_path) + "/"):
        with pytest.raises(URDFParseError, match="is a folder, not a URDF"):
            pinftc.load_robot(source)
    proc = subprocess.run(
        [sys.executable, "-m", "pinftc.cli", "run", "--robot", str(folder), "--no-html"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert proc.returncode == 2 and "is a folder" in proc.stderr


def test_default_scenario_negative_duration_names_the_duration():
    with pytest.raises(ParameterError, match=r"^duration must be a finite number > 0.*-1"):
        pinftc.default_scenario("two_link", duration=-1)


def test_huge_nominal_scale_is_reported_as_the_scale(tmp_path):
    path = toml(tmp_path, 'duration = 0.1\n[robot]\nname = "panda"\n[nominal]\nscale = 1e300\n')
    with pytest.raises(ScenarioError) as info:
        pinftc.load_scenario_file(path)
    assert info.value.problems == [
        "nominal.scale: inertia scale must be a number in [1e-06, 1e+06], got 1e+300"
    ]


# ------------------------------------------------------------------ 15. triangle inequality
def test_triangle_inequality_refusal_says_how_to_proceed_and_each_way_works(tmp_path):
    path = arm_urdf(tmp_path, iyy2="0.01", izz2="0.5")  # 0.01 + 0.01 < 0.5
    with pytest.raises(InvalidInertiaError, match="triangle inequality") as info:
        pinftc.load_robot(path)
    for way in ("validate=False", "--no-validate", "validate = false"):
        assert way in str(info.value)
    robot = pinftc.load_robot(path, validate=False)
    assert not robot.validated
    text = f'duration = 0.2\n[robot]\nurdf = "{path}"\n'
    with pytest.raises(ScenarioError, match="triangle inequality"):
        pinftc.load_scenario_file(toml(tmp_path, text))
    sf = pinftc.load_scenario_file(toml(tmp_path, text + "validate = false\n"))
    assert pinftc.simulate(sf.scenario, "aftsmc").status == "completed"
    assert pinftc.load_scenario_file(toml(tmp_path, text), validate=False).scenario.robot.nv == 2
    run = [sys.executable, "-m", "pinftc.cli", "run", "--robot", str(path), "--duration", "0.2"]
    run += ["--no-html", "-q", "--out"]
    refused = subprocess.run(
        run + [str(tmp_path / "a")], capture_output=True, text=True, timeout=120
    )
    assert refused.returncode == 2 and "--no-validate" in refused.stderr
    done = subprocess.run(
        run + [str(tmp_path / "b"), "--no-validate"], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr


# ------------------------------------------------------------------ 16. one set of defaults
def test_a_controller_by_name_gets_the_same_gains_in_simulate_and_pinftc_run(tmp_path):
    scenario = pinftc.default_scenario("panda", duration=0.2, fault_onset=0.1)
    by_name = pinftc.simulate(scenario, "aftsmc")
    heuristic = pinftc.heuristic_gains(scenario.nominal, scenario.reference)
    assert by_name.controller["gains"] == heuristic.to_dict()
    assert by_name.controller["gains"] != pinftc.AFTSMCGains.paper().to_dict()
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pinftc.cli",
            "run",
            "--robot",
            "panda",
            "--duration",
            "0.2",
            "--no-html",
            "-q",
            "--out",
            str(tmp_path / "run"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    from_run = pinftc.Result.load(tmp_path / "run" / "runs" / "aftsmc")
    assert from_run.controller["gains"] == by_name.controller["gains"]
    np.testing.assert_array_equal(from_run.tau, by_name.tau)
    np.testing.assert_array_equal(from_run.q, by_name.q)
    # the paper's arm keeps the paper's gains, by name and in a file without [controllers]
    paper = pinftc.simulate(pinftc.paper_scenario(duration=0.01), "aftsmc")
    assert paper.controller["gains"] == pinftc.AFTSMCGains.paper().to_dict()
    choice = pinftc.load_scenario_file(
        toml(tmp_path, 'duration = 0.1\n[robot]\nname = "two_link"\n')
    ).controllers[0]
    assert choice.preset == "paper" and choice.gains == pinftc.AFTSMCGains.paper()


# ------------------------------------------------------------------ 17. usability
def test_home_posture_goes_by_catalog_entry_not_file_name(tmp_path):
    """Another 7-dof arm's URDF saved as panda.urdf is not a Franka arm: mid-limits."""
    xarm = pinftc.load_robot("xarm7")
    impostor = tmp_path / "panda.urdf"
    shutil.copy(xarm.urdf_path, impostor)
    robot = pinftc.load_robot(impostor)
    assert robot.name == "panda" and robot.catalog_name is None
    lower, upper = pinftc.defaults.angle_limits(robot)
    mid = np.where(upper - lower <= 2 * np.pi, 0.5 * (lower + upper), 0.0)
    np.testing.assert_array_equal(pinftc.defaults.home_posture(robot), mid)
    pinftc.default_scenario(robot, duration=0.1)  # Franka's posture would leave the limits
    franka = pinftc.load_robot("panda")
    np.testing.assert_array_equal(
        pinftc.defaults.home_posture(franka), pinftc.defaults.HOME_POSTURES["panda"]
    )


def test_zero_stl_normals_are_recomputed_from_the_facets():
    """UR collision meshes store (0, 0, 0) normals: three.js draws them black."""
    from pinftc.viewer.scene import _STL_FACET, _stl_with_normals

    path = xarm_or_ur_collision_stl()
    raw = path.read_bytes()
    facets = np.frombuffer(raw, dtype=_STL_FACET, offset=84)
    assert not np.any(facets["normal"])  # the defect is in the shipped data
    fixed = np.frombuffer(_stl_with_normals(raw), dtype=_STL_FACET, offset=84)
    np.testing.assert_array_equal(fixed["vertices"], facets["vertices"])
    v = fixed["vertices"].astype(float)
    cross = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    good = np.linalg.norm(cross, axis=1) > 1e-12
    n = fixed["normal"].astype(float)
    np.testing.assert_allclose(np.linalg.norm(n[good], axis=1), 1.0, atol=1e-6)
    # right-hand rule: the normal points along (v1 - v0) x (v2 - v0)
    assert np.all(np.einsum("ij,ij->i", n[good], cross[good]) > 0)
    assert _stl_with_normals(b"solid ascii\nendsolid\n") == b"solid ascii\nendsolid\n"


def xarm_or_ur_collision_stl() -> Path:
    robot = pinftc.load_robot("ur5")
    for _, uri in robot.mesh_references("collision"):
        found = pinftc.robot.resolve_mesh(uri, robot.package_dirs, robot.urdf_path.parent)
        if found is not None and found.suffix.lower() == ".stl":
            return found
    raise AssertionError("ur5 has no STL collision mesh")


def test_view_without_a_browser_within_the_timeout_fails(tmp_path):
    res = pinftc.simulate(pinftc.paper_scenario(duration=0.01), "ctc")
    res.save(tmp_path / "runs" / "ctc")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "pinftc.cli",
            "view",
            str(tmp_path),
            "--wait-timeout",
            "0.5",
            "--port",
            "7431",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 1, proc.stderr
    assert "no browser connected" in proc.stderr and "replayed 0" not in proc.stderr


def test_view_on_a_corrupt_result_is_one_line(tmp_path):
    (tmp_path / "x.npz").write_bytes(b"")
    proc = subprocess.run(
        [sys.executable, "-m", "pinftc.cli", "view", str(tmp_path / "x.npz"), "--no-wait"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2 and "x.npz" in proc.stderr and "empty" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_robots_unknown_name_exit_code_matches_the_help():
    help_text = subprocess.run(
        [sys.executable, "-m", "pinftc.cli", "robots", "--help"],
        capture_output=True,
        text=True,
        timeout=60,
    ).stdout
    proc = subprocess.run(
        [sys.executable, "-m", "pinftc.cli", "robots", "nosuch"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    match = re.search(r"(\d) a requested name is not registered", " ".join(help_text.split()))
    assert match is not None, help_text
    assert proc.returncode == int(match.group(1)) == 2


def test_replacing_the_robot_replaces_the_name_and_description():
    original = pinftc.load_scenario_file("ur5-sampled")
    swapped = pinftc.load_scenario_file("ur5-sampled", robot="ur10")
    assert swapped.scenario.name == "ur5-sampled-ur10" != original.scenario.name
    assert "ur10" in swapped.description and swapped.description != original.description


def test_reprs_are_short():
    robot = pinftc.load_robot("panda")
    sf = pinftc.load_scenario_file("panda-fault")
    for text in (repr(robot), repr(sf)):
        assert len(text) < 400 and "universe" not in text and "Nb joints" not in text
    assert "panda" in repr(robot) and "panda-fault" in repr(sf)
    json.dumps(sf.to_dict())  # the data itself is untouched
