"""Scenario files (pinftc.scenario_file): the shipped files, the format, and every bad input."""

from __future__ import annotations

import math
import os
import re
import shutil
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc.errors import PinftcWarning, ScenarioError
from pinftc.scenario_file import (
    TOP_LEVEL_KEYS,
    load_scenario_file,
    parse_scenario,
    resolve_scenario_path,
    shipped_scenarios,
)

REPO = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"
MY_ARM = REPO / "examples" / "my_arm_description" / "urdf" / "my_arm.urdf"


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def problems_of(tmp_path: Path, text: str) -> list[str]:
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario_file(path, allow_python=True)  # Python refusals: tests/test_trust.py
    assert info.value.source == str(path)
    return info.value.problems


# --------------------------------------------------------------------------- shipped files
def test_paper_file_is_the_spec_scenario() -> None:
    """Built by hand from docs/method.md §7's numbers, independently of the file."""
    robot = pinftc.load_robot("two_link")
    expected = pinftc.Scenario(
        robot=robot,
        nominal=robot.scaled(0.98),
        reference=pinftc.references.SinusoidalReference(
            amplitude=[1.0, 1.0], frequency=[2.0, 3.0], phase=[0.0, math.pi / 2]
        ),
        q0=[0.5, 0.5],
        v0=[0.0, 0.0],
        duration=10.0,
        step=5e-4,
        integrator="bs3",
        faults=(pinftc.faults.LossOfEffectiveness(kappa=0.3, onset=5.0, rate=1.0),),
        disturbance=pinftc.disturbances.SinusoidalDisturbance(
            amplitude=[2.0, 4.0], frequency=math.pi
        ),
        name="paper-two-link",
    )
    sf = load_scenario_file("paper-two-link")
    assert sf.scenario.to_dict() == expected.to_dict()
    assert sf.scenario.robot.gravity == pytest.approx(9.8)
    (choice,) = sf.controllers
    assert choice.name == "aftsmc" and choice.preset == "paper"
    assert choice.gains.to_dict() == pinftc.AFTSMCGains.paper().to_dict()
    assert pinftc.paper_scenario().to_dict() == expected.to_dict()


def test_paper_scenario_keeps_its_arguments() -> None:
    s = pinftc.paper_scenario(fault_rate=10.0, duration=2.0, step=1e-3, nominal_scale=0.9)
    assert s.faults[0].rate == 10.0 and s.duration == 2.0 and s.step == 1e-3
    assert s.nominal.inertia_scale == pytest.approx(0.9)
    assert s.name == "paper-two-link (fault rate 10)"


@pytest.mark.parametrize("name", ["paper-two-link", "panda-fault", "ur5-sampled"])
def test_shipped_scenarios_load(name: str) -> None:
    assert name in shipped_scenarios()
    sf = load_scenario_file(name)
    assert sf.scenario.name == name and sf.description
    assert resolve_scenario_path(name) == shipped_scenarios()[name]


def test_panda_fault_file_contents() -> None:
    sf = load_scenario_file(REPO / "scenarios" / "panda-fault.toml")
    s = sf.scenario
    assert s.robot.nv == 7 and s.saturation == "urdf"
    assert s.faults[0].joints == ["panda_joint4"] and s.faults[0].onset == 3.0
    assert [c.name for c in sf.controllers] == ["aftsmc", "ctc"]
    assert sf.controller("ctc").gains.kp == 400.0
    # A controller the file does not list gets the defaults for the arm.
    assert sf.controller("smc").name == "smc"


def test_ur5_sampled_file_contents() -> None:
    s = load_scenario_file("ur5-sampled").scenario
    assert isinstance(s.mode, pinftc.SampledMode)
    assert s.mode.period == 1e-3 and s.mode.seed == 7 and s.mode.position_noise == 1e-5
    assert isinstance(s.reference, pinftc.references.MinimumJerkReference)
    assert s.faults[0].rate == math.inf


# --------------------------------------------------------------------------- format
def test_minimal_file_takes_the_defaults(tmp_path: Path) -> None:
    sf = load_scenario_file(write(tmp_path, '[robot]\nname = "ur5"\n'))
    s = sf.scenario
    default = pinftc.defaults.default_reference(s.robot)
    assert s.reference.to_dict() == default.to_dict()
    assert s.q0 == pytest.approx(default(0.0)[0]) and s.v0 == pytest.approx(default(0.0)[1])
    assert s.nominal.inertia_scale == pytest.approx(0.95)
    assert s.duration == 10.0 and s.step == 1e-3 and s.integrator == "bs3"
    assert s.faults == () and s.saturation is None and s.mode == "continuous"
    (choice,) = sf.controllers
    assert choice.name == "aftsmc" and choice.preset == "heuristic"
    assert (
        choice.gains.to_dict() == pinftc.defaults.heuristic_gains(s.nominal, s.reference).to_dict()
    )


def test_every_section(tmp_path: Path) -> None:
    (tmp_path / "user_fns.py").write_text(
        textwrap.dedent(
            """
            import numpy as np
            def psi(t, q, v, tau):
                return -0.1 * tau
            def push(t, q, v):
                return np.array([0.0, 0.0, 0.5 * np.sin(t)])
            """
        )
    )
    # Package dirs written in a file must lie inside its folder tree: a copy beside it.
    shutil.copytree(MY_ARM.parents[1], tmp_path / "desc" / MY_ARM.parents[1].name)
    arm = tmp_path / "desc" / MY_ARM.relative_to(MY_ARM.parents[2])
    urdf = os.path.relpath(arm, tmp_path)  # relative to the scenario file
    sf = load_scenario_file(
        write(
            tmp_path,
            f"""
            name = "all"
            duration = 2.0
            step = 5e-4
            integrator = "rk4"
            velocity_bound = 50.0
            saturation = [10.0, 20.0, 5.0]
            [robot]
            urdf = "{urdf}"
            package_dirs = ["desc"]
            gravity = 9.81
            [nominal]
            scale = 0.9
            [reference]
            kind = "min_jerk"
            start = [0.0, 0.5, 0.8]
            goal = [0.5, 0.7, 1.0]
            duration = 1.0
            t_start = 0.2
            [initial]
            q = [0.0, 0.5, 0.8]
            v = 0.0
            [disturbance]
            kind = "python"
            function = "user_fns.py:push"
            [friction]
            viscous = [0.1, 0.1, 0.05]
            coulomb = 0.2
            [[faults]]
            kind = "bias"
            joints = [2]
            onset = 0.5
            rate = "inf"
            bias = [0.0, 0.0, 1.5]
            [[faults]]
            kind = "python"
            joints = ["shoulder"]
            onset = 1.0
            function = "user_fns.py:psi"
            [mode]
            kind = "sampled"
            period = 1e-3
            acceleration_filter = 2e-3
            velocity_noise = 1e-4
            seed = 3
            [metrics]
            band_e1 = 0.02
            window = 0.5
            [controllers.aftsmc]
            preset = "heuristic"
            heuristic = {{ omega_max = 20.0 }}
            gains = {{ leakage = 0.5 }}
            [controllers.ctc]
            """,
        ),
        allow_python=True,
    )
    s = sf.scenario
    assert s.robot.urdf_path == arm.resolve() and s.robot.nq == 4 and s.robot.nv == 3
    assert s.nominal.inertia_scale == pytest.approx(0.9)
    assert s.integrator == "rk4" and s.velocity_bound == 50.0
    assert s.torque_limits() == pytest.approx([10.0, 20.0, 5.0])
    assert s.reference(0.2 + 1.0)[0] == pytest.approx([0.5, 0.7, 1.0])
    assert s.v0 == pytest.approx(np.zeros(3))
    assert s.disturbance(np.pi / 2, s.q0, s.v0) == pytest.approx([0, 0, 0.5])
    assert s.friction.coulomb == pytest.approx([0.2] * 3)
    bias, custom = s.faults
    assert isinstance(bias, pinftc.faults.Bias) and bias.rate == math.inf and bias.joints == [2]
    assert isinstance(custom, pinftc.faults.CustomFault) and custom.label == "user_fns.py:psi"
    assert s.mode.acceleration_filter == 2e-3 and s.mode.seed == 3
    assert s.metrics.band_e1 == 0.02 and s.metrics.window == 0.5 and s.metrics.band_e2 == 0.05
    aftsmc, ctc = sf.controllers
    assert np.max(aftsmc.gains.c1) <= 20.0 and aftsmc.gains.leakage == 0.5
    assert aftsmc.preset == "heuristic+overrides"
    assert ctc.gains.to_dict() == pinftc.controllers.ComputedTorqueGains().to_dict()
    result = pinftc.simulate(s, aftsmc.build(s.nominal))  # and the whole thing runs
    assert result.status == "completed"
    d = sf.to_dict()
    assert d["controllers"][0]["name"] == "aftsmc" and d["source"] == str(sf.source)


def test_python_reference_entry_point(tmp_path: Path) -> None:
    (tmp_path / "refs.py").write_text(
        "import numpy as np\n"
        "def wave(t):\n"
        "    q = np.array([0.1 * np.sin(t), 0.5, 0.8])\n"
        "    return q, np.array([0.1 * np.cos(t), 0, 0]), np.array([-0.1 * np.sin(t), 0, 0])\n"
        "def wrong(t):\n"
        "    return np.zeros(2), np.zeros(2), np.zeros(2)\n"
    )
    text = f"""
        [robot]
        urdf = "{MY_ARM}"
        [reference]
        kind = "python"
        function = "refs.py:FUNC"
        """
    s = load_scenario_file(
        write(tmp_path, text.replace("FUNC", "wave")), allow_python=True
    ).scenario
    assert isinstance(s.reference, pinftc.references.CallableReference)
    assert s.reference(1.0)[0] == pytest.approx([0.1 * np.sin(1.0), 0.5, 0.8])
    problems = problems_of(tmp_path, text.replace("FUNC", "wrong"))
    assert problems == [
        "reference.function must return (q_d, q̇_d, q̈_d), each 3 finite numbers; "
        "q_d(0) is [0.0, 0.0]"
    ]
    problems = problems_of(tmp_path, text.replace("refs.py:FUNC", "no_such_module_xyz:f"))
    assert problems[0].startswith("reference.function cannot import 'no_such_module_xyz'")
    problems = problems_of(tmp_path, text.replace("FUNC", "missing"))
    assert problems == ["reference.function 'refs.py' has no callable 'missing'"]


def test_overrides_robot_and_duration(tmp_path: Path) -> None:
    path = write(tmp_path, '[robot]\nname = "panda"\n[[faults]]\nkind = "bias"\nbias = 1.0\n')
    sf = load_scenario_file(path, robot="kinova", duration=2.0)
    assert sf.scenario.robot.name == "kinova" and sf.scenario.duration == 2.0
    # panda-fault names panda_joint4, which xarm7 does not have: reported, with its joints
    # and the reason (the robot was replaced).
    with pytest.raises(ScenarioError) as info:
        load_scenario_file("panda-fault", robot="xarm7")
    assert info.value.problems == [
        "faults[0].joints[0]: unknown joint 'panda_joint4'; valid choices: "
        + ", ".join(f"joint{i}" for i in range(1, 8))
        + " (the file's [robot] was replaced by 'xarm7': name joints of that arm, or give "
        "0-based indices)"
    ]
    # A file whose joints exist on the other arm runs on it (same UR joint names).
    sf = load_scenario_file("ur5-sampled", robot="ur10")
    assert sf.scenario.robot.name == "ur10" and sf.scenario.faults[0].joints == ["elbow_joint"]


# --------------------------------------------------------------------------- bad input
def test_all_problems_are_reported_at_once_with_their_paths(tmp_path: Path) -> None:
    problems = problems_of(
        tmp_path,
        """
        duraton = 5
        step = -1
        integrator = "rk5"
        [robot]
        name = "panda"
        [reference]
        kind = "sinusoid"
        amplitude = [0.1, 0.1]
        frequency = 1.0
        [[faults]]
        kind = "loss_of_effectiveness"
        onset = 1.0
        [[faults]]
        kind = "loss_of_effectiveness"
        joints = ["panda_joint9"]
        onset = -2
        kappa = 1.5
        rate = 0
        [[faults]]
        kind = "stuck"
        [controllers.ctc]
        gains = { kp = -1 }
        """,
    )
    expected = [
        "duraton is not a known key (allowed here: " + ", ".join(TOP_LEVEL_KEYS) + ")",
        "step must be > 0 [s], got -1",
        "integrator must be one of bs3, euler, rk4, got 'rk5'",
        "reference.amplitude must have 7 entries (one per joint), got 2",
        "faults[1].joints[0]: unknown joint 'panda_joint9'; valid choices: "
        + ", ".join(f"panda_joint{i}" for i in range(1, 8)),
        "faults[1].onset must be >= 0 [s], got -2",
        "faults[1].rate must be > 0 [1/s], got 0",
        "faults[1].kappa must be <= 1, got 1.5",
        "faults[2].kind must be one of loss_of_effectiveness, bias, python, drift, "
        "lock_in_place, float, hard_over, intermittent, sensor_bias, frozen, sensor_noise, "
        "got 'stuck'",
        "controllers.ctc.gains: kp must be in (0, inf), got -1.0",
    ]
    assert problems == expected


def test_the_issue_example_message(tmp_path: Path) -> None:
    problems = problems_of(
        tmp_path,
        """
        [robot]
        name = "two_link"
        [[faults]]
        kind = "bias"
        bias = 1.0
        [[faults]]
        kind = "loss_of_effectiveness"
        onset = -2
        """,
    )
    assert problems == ["faults[1].onset must be >= 0 [s], got -2"]


@pytest.mark.parametrize(
    ("snippet", "expected"),
    [
        ('[robot]\nname = "two_link"\nnmae = "x"', "robot.nmae is not a known key"),
        ('[robot]\nname = "two_link"\n[mode]\nkind = "sampled"\nperiode = 1e-3', "mode.periode"),
        ('[robot]\nname = "two_link"\n[controllers.aftsmc.gains]\nalpah = 1.0', "alpah"),
        ('[robot]\nname = "two_link"\n[[faults]]\nkind = "bias"\nbias = 1\nonsett = 1', "onsett"),
    ],
)
def test_unknown_keys_are_errors(tmp_path: Path, snippet: str, expected: str) -> None:
    problems = problems_of(tmp_path, snippet)
    assert any(expected in p for p in problems), problems


def test_nan_anywhere_is_an_error(tmp_path: Path) -> None:
    problems = problems_of(
        tmp_path,
        """
        duration = nan
        [robot]
        name = "two_link"
        [reference]
        kind = "sinusoid"
        amplitude = [1.0, nan]
        frequency = 1.0
        [controllers.aftsmc.gains]
        epsilon = nan
        """,
    )
    assert problems == [
        "duration is NaN; give a number",
        "reference.amplitude[1] is NaN; give a number",
        "controllers.aftsmc.gains.epsilon is NaN; give a number",
    ]


def test_infinity_is_only_allowed_as_a_fault_rate(tmp_path: Path) -> None:
    problems = problems_of(tmp_path, 'duration = inf\n[robot]\nname = "two_link"\n')
    assert problems == ["duration must be finite [s], got inf"]


def test_unknown_robot_lists_the_valid_names(tmp_path: Path) -> None:
    (problem,) = problems_of(tmp_path, '[robot]\nname = "pandaa"\n')
    assert problem.startswith("robot.name: unknown robot 'pandaa'; valid choices: ")
    assert all(n in problem for n in ("panda", "ur5", "kinova", "two_link"))


def test_missing_urdf_and_package_dir(tmp_path: Path) -> None:
    problems = problems_of(
        tmp_path, '[robot]\nurdf = "nowhere/arm.urdf"\npackage_dirs = ["nodir"]\n'
    )
    assert problems == [
        f"robot.urdf file {str(tmp_path / 'nowhere/arm.urdf')!r} does not exist",
        f"robot.package_dirs[0] folder {str(tmp_path / 'nodir')!r} does not exist",
    ]


def test_locked_joints_that_do_not_exist_list_the_joints(tmp_path: Path) -> None:
    (problem,) = problems_of(tmp_path, '[robot]\nname = "panda"\nlocked_joints = ["finger"]\n')
    assert problem.startswith("robot.locked_joints: unknown joint 'finger'; valid choices: ")
    assert "panda_finger_joint1" in problem and "panda_joint7" in problem


def test_floating_base_and_branched_models_say_which(tmp_path: Path) -> None:
    (problem,) = problems_of(tmp_path, f'[robot]\nurdf = "{DATA / "floating_base.urdf"}"\n')
    assert "floating base" in problem and "'float'" in problem
    (problem,) = problems_of(tmp_path, f'[robot]\nurdf = "{DATA / "branched.urdf"}"\n')
    assert problem.startswith("robot.urdf: ") and "branched" in problem


def test_gains_with_the_wrong_length(tmp_path: Path) -> None:
    (problem,) = problems_of(
        tmp_path,
        '[robot]\nname = "panda"\n[controllers.aftsmc]\npreset = "tuned"\n'
        "gains = { alpha = [1.0, 2.0] }\n",
    )
    assert problem == (
        "controllers.aftsmc.gains: alpha must be a scalar or a sequence of length 7, got [1.0, 2.0]"
    )


def test_controller_sections(tmp_path: Path) -> None:
    problems = problems_of(
        tmp_path,
        """
        [robot]
        name = "two_link"
        [controllers.pid]
        [controllers.ctc]
        preset = "paper"
        [controllers.aftsmc]
        preset = "paper"
        heuristic = { omega_max = 3.0 }
        """,
    )
    assert problems[0].startswith("controllers.pid is not a known controller (valid: aftsmc")
    assert problems[1] == "controllers.ctc.preset must be one of default, fair, got 'paper'"
    assert problems[2] == "controllers.aftsmc.heuristic is only used with preset = 'heuristic'"


def test_sampled_period_must_be_a_multiple_of_the_step(tmp_path: Path) -> None:
    problems = problems_of(
        tmp_path,
        'step = 1e-3\n[robot]\nname = "two_link"\n[mode]\nkind = "sampled"\nperiod = 1.5e-3\n',
    )
    assert problems == ["mode.period must be a whole multiple of the step 0.001 s, got 0.0015"]


def test_reference_leaving_the_limits_warns_and_says_when(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        """
        duration = 3.0
        [robot]
        name = "panda"
        [reference]
        kind = "min_jerk"
        goal = [0.0, -0.785, 0.0, 0.5, 0.0, 1.571, 0.785]
        duration = 2.0
        """,
    )
    with pytest.warns(PinftcWarning, match=r"joint 'panda_joint4' at t = 1\.\d+ s"):
        load_scenario_file(path)


def test_invalid_toml_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario_file(write(tmp_path, "[robot\nname = 1\n"))
    with pytest.raises(
        ScenarioError,
        match=r"not a shipped scenario name \(panda-fault.*taken as a path.*does not exist",
    ):
        load_scenario_file(tmp_path / "none.toml")


def test_type_errors(tmp_path: Path) -> None:
    problems = problems_of(
        tmp_path,
        """
        name = 3
        saturation = "max"
        [robot]
        name = "two_link"
        [initial]
        q = "up"
        [disturbance]
        kind = "sinusoid"
        amplitude = "big"
        [[faults]]
        kind = "loss_of_effectiveness"
        joints = "elbow"
        """,
    )
    assert problems == [
        "name must be a string, got 3",
        "initial.q must be 'reference', 'home' or a list of angles [rad], got 'up'",
        "disturbance.amplitude must be a list of numbers [N m], got 'big'",
        "faults[0].joints must be 'all' or a non-empty list of joint names, got 'elbow'",
        "saturation must be 'urdf', 'none' or per-joint limits, got 'max'",
    ]


def test_parse_scenario_from_a_dict() -> None:
    sf = parse_scenario({"robot": {"name": "two_link"}, "duration": 1.0})
    assert sf.source is None and sf.scenario.duration == 1.0
    with pytest.raises(ScenarioError) as info:
        parse_scenario({})
    assert info.value.problems == [
        "robot is required (a table with name = 'panda' or urdf = 'arm.urdf')"
    ]


def test_the_documented_example_loads() -> None:
    """The last TOML block of docs/scenario-format.md, placed beside examples/my_arm_description."""
    import re
    import sys

    if sys.version_info >= (3, 11):
        import tomllib
    else:
        import tomli as tomllib
    doc = (REPO / "docs" / "scenario-format.md").read_text()
    block = re.findall(r"```toml\n(.*?)```", doc, re.DOTALL)[-1]
    sf = parse_scenario(tomllib.loads(block), source=REPO / "examples" / "doc-example.toml")
    assert sf.scenario.robot.urdf_path == MY_ARM.resolve()
    assert [c.name for c in sf.controllers] == ["aftsmc", "ctc"]
    assert sf.scenario.reference(0.0)[0] == pytest.approx([0.0, 0.6, 0.9])


def test_installed_wheel_ships_the_scenarios(installed_wheel, tmp_path: Path) -> None:
    """After a plain ``pip install``, paper_scenario() reads the packaged paper file."""
    site = installed_wheel.site
    code = (
        "import json, pinftc; from pinftc.scenario_file import shipped_scenarios; "
        "s = pinftc.paper_scenario(); "
        "print(json.dumps([pinftc.__file__, {k: str(v) for k, v in shipped_scenarios().items()},"
        " s.name, s.duration]))"
    )
    module_file, shipped, name, duration = installed_wheel.run(code, cwd=tmp_path)
    assert Path(module_file).is_relative_to(site)
    assert set(shipped) == {p.stem for p in (REPO / "scenarios").glob("*.toml")}
    assert all(Path(p).is_relative_to(site / "pinftc" / "_scenarios") for p in shipped.values())
    assert (name, duration) == ("paper-two-link", 10.0)


# --------------------------------------------------------------------------- found in review
@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (  # a bad gravity: the arm still loads, so lengths are still checked against nv = 7
            """
            saturation = [10.0, 10.0, 10.0]
            [robot]
            name = "panda"
            gravity = -9.8
            [initial]
            v = [0.0, 0.0, 0.0]
            """,
            [
                "robot.gravity must be >= 0 [m/s²], got -9.8",
                "initial.v must have 7 entries (one per joint), got 3",
                "saturation must have 7 entries (one per joint), got 3",
            ],
        ),
        (  # a bad fault joint: the gains are still checked against the arm
            """
            [robot]
            name = "panda"
            [[faults]]
            kind = "bias"
            bias = 1.0
            joints = ["elbow"]
            [controllers.aftsmc]
            gains = { alpha = [1.0, 2.0, 3.0] }
            """,
            [
                "faults[0].joints[0]: unknown joint 'elbow'; valid choices: "
                + ", ".join(f"panda_joint{i}" for i in range(1, 8)),
                "controllers.aftsmc.gains: alpha must be a scalar or a sequence of length 7, "
                "got [1.0, 2.0, 3.0]",
            ],
        ),
        (  # an unknown robot: ranges that do not need the arm are still checked
            """
            [robot]
            name = "pandaa"
            [controllers.aftsmc.gains]
            alpha = -1
            """,
            ["robot.name: unknown robot 'pandaa'", "controllers.aftsmc.gains: alpha must be in"],
        ),
    ],
)
def test_robot_problems_do_not_hide_the_other_checks(
    tmp_path: Path, text: str, expected: list[str]
) -> None:
    problems = problems_of(tmp_path, text)
    assert len(problems) == len(expected), problems
    for problem, start in zip(problems, expected, strict=True):
        assert problem.startswith(start), (problem, start)


def test_initial_and_posture_words_are_listed(tmp_path: Path) -> None:
    problems = problems_of(
        tmp_path,
        """
        [robot]
        name = "two_link"
        [reference]
        kind = "min_jerk"
        goal = "away"
        duration = 1.0
        [initial]
        q = "nowhere"
        v = "still"
        """,
    )
    assert problems == [
        "reference.goal must be 'home' or a list of angles [rad], got 'away'",
        "initial.q must be 'reference', 'home' or a list of angles [rad], got 'nowhere'",
        "initial.v must be 'reference' or a number or a list [rad/s], got 'still'",
    ]


def test_default_reference_takes_a_per_joint_amplitude(tmp_path: Path) -> None:
    amplitude = [0.1, 0.05, 0.0, 0.2, 0.1, 0.1, 0.1]
    text = f'[robot]\nname = "panda"\n[reference]\nkind = "default"\namplitude = {amplitude}\n'
    problems = problems_of(tmp_path, text)  # 0 is not > 0: the entry is named
    assert problems == ["reference.amplitude[2] must be > 0 [rad], got 0"]
    amplitude[2] = 0.02
    s = load_scenario_file(write(tmp_path, text.replace("0.0,", "0.02,"))).scenario
    # Far inside panda's limits and under half its velocity limits: taken as given.
    assert s.reference.amplitude == pytest.approx(amplitude)
    problems = problems_of(tmp_path, text.replace("0.0, ", ""))
    assert problems == ["reference.amplitude must have 7 entries (one per joint), got 6"]


USER_FNS = """
import numpy as np

def ref_fails(t):
    if t > 0.1:
        raise ValueError("no data after 0.1 s")
    return np.zeros(2), np.zeros(2), np.zeros(2)

def ref_nan(t):
    q = np.array([0.0, np.nan]) if t > 0.1 else np.zeros(2)
    return q, np.zeros(2), np.zeros(2)

def push_nan(t, q, v):
    return np.array([0.0, np.nan if t > 0.2 else 0.0])
"""


def test_user_functions_that_fail_name_themselves_and_the_time(tmp_path: Path) -> None:
    from pinftc.errors import UserFunctionError

    (tmp_path / "fns.py").write_text(USER_FNS)
    base = '[robot]\nname = "two_link"\n[reference]\nkind = "python"\nfunction = "fns.py:F"\n'
    # The reference is sampled at load time (joint-limit check, gain heuristic): caught there.
    (problem,) = problems_of(tmp_path, base.replace("F", "ref_fails"))
    assert re.fullmatch(
        r"reference function 'fns\.py:ref_fails' at t = 0\.1\d* s: "
        r"raised ValueError: no data after 0\.1 s",
        problem,
    ), problem
    (problem,) = problems_of(tmp_path, base.replace("F", "ref_nan"))
    assert re.fullmatch(
        r"reference function 'fns\.py:ref_nan' at t = 0\.1\d* s: "
        r"returned a non-finite value: q_d = \[0\.0, nan\]",
        problem,
    ), problem
    # A disturbance is only called during the run: the wrapper names it there.
    text = (
        '[robot]\nname = "two_link"\n[disturbance]\nkind = "python"\nfunction = "fns.py:push_nan"\n'
    )
    s = load_scenario_file(write(tmp_path, text), allow_python=True).scenario
    assert s.disturbance(0.1, s.q0, s.v0) == pytest.approx([0.0, 0.0])
    with pytest.raises(UserFunctionError) as info:
        s.disturbance(0.25, s.q0, s.v0)
    assert info.value.label == "fns.py:push_nan" and info.value.time == 0.25
    assert str(info.value) == (
        "disturbance function 'fns.py:push_nan' at t = 0.25 s: "
        "returned a non-finite value: τ_d = [0.0, nan]"
    )


def test_the_limit_warning_is_given_once(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        'duration = 1.0\n[robot]\nname = "panda"\n[reference]\nkind = "sinusoid"\n'
        "amplitude = [0, 0, 0, 3.0, 0, 0, 0]\nfrequency = 10.0\n",
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_scenario_file(path)
    limit = [str(w.message) for w in caught if "leaves the limits" in str(w.message)]
    assert len(limit) == 1 and "'panda_joint4'" in limit[0], limit


def test_package_dirs_are_added_to_the_files_robot(tmp_path: Path) -> None:
    urdf = MY_ARM
    path = write(tmp_path, f'duration = 0.5\n[robot]\nurdf = "{urdf}"\n')
    sf = load_scenario_file(path, package_dirs=[MY_ARM.parents[2]])
    assert MY_ARM.parents[2].resolve() in [
        Path(p).resolve() for p in sf.scenario.robot.package_dirs
    ]
