"""Issue 24, classes 3, 6 and 7: sizes refused up front, aliased campaign axes, faults and
detectors that can never act, and bad constructor options as typed errors (no traceback)."""

from __future__ import annotations

import dataclasses
import math
import time
import warnings

import numpy as np
import pytest

import pinftc
from pinftc._validation import MAX_NESTING, check_finite, cores
from pinftc.campaign import Campaign
from pinftc.campaign.executors import ProcessExecutor, make_executor
from pinftc.campaign.runs import RunSpec, resolve_runs, run_key
from pinftc.campaign.spec import MAX_RUNS, Axis, apply_point, load_campaign_spec, parse_campaign
from pinftc.defaults import heuristic_gains
from pinftc.errors import ParameterError, PinftcError, PinftcWarning, ScenarioError
from pinftc.faults import Bias, Drift, Intermittent, LossOfEffectiveness, fault_from_dict
from pinftc.fdi import MomentumObserver, ResidualObserver
from pinftc.scenario_file import load_scenario_file, parse_scenario

DEEP = 5000  # far past Python's recursion limit (1000)


def _campaign(axes: dict, **extra) -> dict:
    return {"name": "c", "base": {"robot": "two_link"}, "duration": 0.2, "axes": axes, **extra}


def _nested_fault(depth: int) -> dict:
    fault: dict = {"kind": "loss_of_effectiveness", "kappa": 0.3}
    for _ in range(depth):
        fault = {"kind": "intermittent", "fault": fault, "windows": [[0.1, 0.2]]}
    return fault


def _problems(exc: pytest.ExceptionInfo) -> str:
    return "\n".join(exc.value.problems)


# --------------------------------------------------------------------- 3. sizes
def test_a_campaign_over_max_runs_is_refused_before_any_point_is_listed() -> None:
    # 6 axes of 10 levels x 2 controllers: 2e6 runs; today's code listed and resolved them
    axes = {f"faults[{i}].onset": [0.01 * k for k in range(10)] for i in range(6)}
    base = {"robot": "two_link", "faults": [{"kind": "bias", "bias": 0.1}] * 6}
    data = {
        "name": "huge",
        "base": base,
        "duration": 0.2,
        "controllers": ["aftsmc", "ctc"],
        "axes": axes,
    }
    start = time.perf_counter()
    with pytest.raises(ScenarioError) as exc:
        parse_campaign(data)
    assert time.perf_counter() - start < 5  # counted: no point made, no level checked
    assert "axes gives 2,000,000 runs" in _problems(exc) and f"{MAX_RUNS:,}" in _problems(exc)


def test_sampled_campaigns_over_max_runs_are_refused_at_the_limit_exactly() -> None:
    for n in (10**9, 10**6, MAX_RUNS + 1):  # today: MemoryError, ~40 min, accepted
        data = _campaign(
            {"fault.kappa": {"low": 0.1, "high": 0.9}}, sampling={"method": "random", "n": n}
        )
        with pytest.raises(ScenarioError) as exc:
            parse_campaign(data)
        assert f"sampling.n gives {n:,} runs" in _problems(exc)
    ok = _campaign(
        {"fault.kappa": {"low": 0.1, "high": 0.9}}, sampling={"method": "sobol", "n": MAX_RUNS}
    )
    assert parse_campaign(ok).run_count() == MAX_RUNS  # 1e5 runs: allowed


def test_a_directly_built_spec_over_max_runs_refuses_to_list_its_points() -> None:
    spec = parse_campaign(_campaign({"fault.kappa": [0.1, 0.2]}))
    big = Axis("fault.onset", tuple(range(MAX_RUNS)))
    huge = type(spec)(spec.name, spec.base, None, spec.controllers, (spec.axes[0], big))
    assert huge.run_count() == 2 * MAX_RUNS
    with pytest.raises(ScenarioError, match="200,000 runs"):
        huge.points()
    with pytest.raises(ScenarioError, match="200,000 runs"):
        resolve_runs(huge)  # refused before any of its 100,002 levels is checked


def test_the_cli_refuses_oversized_and_too_deep_files_with_exit_2(tmp_path, capsys) -> None:
    from pinftc.cli import main

    deep = tmp_path / "deep.toml"
    deep.write_text('robot = "two_link"\nmetrics = ' + "[" * DEEP + "]" * DEEP + "\n")
    assert main(["run", str(deep), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and f"limit {MAX_NESTING}" in err
    huge = tmp_path / "huge.toml"
    levels = ", ".join(str(0.01 * k) for k in range(10))
    axes = "\n".join(f'"faults[{i}].onset" = [{levels}]' for i in range(6))
    faults = "\n".join('[[base.faults]]\nkind = "bias"\nbias = 0.1' for _ in range(6))
    huge.write_text(f'name = "h"\n[base]\nrobot = "two_link"\n{faults}\n[axes]\n{axes}\n')
    assert main(["campaign", str(huge), "--out", str(tmp_path / "o")]) == 2
    assert "axes gives 1,000,000 runs" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_toml_nested_thousands_deep_is_a_scenario_error(tmp_path) -> None:
    deep = "[" * DEEP + "]" * DEEP
    scenario = tmp_path / "deep.toml"
    scenario.write_text(f'robot = "two_link"\nmetrics = {deep}\n')
    campaign = tmp_path / "deep-campaign.toml"
    campaign.write_text(f'name = "c"\nbase = "deep.toml"\n[axes]\n"q0_offset" = {deep}\n')
    for load in (load_scenario_file, load_campaign_spec):  # today: RecursionError
        with pytest.raises(ScenarioError, match=f"limit.*{MAX_NESTING}"):
            load(campaign if load is load_campaign_spec else scenario)
    # A base file nested too deep, named by a campaign that is not
    campaign.write_text('name = "c"\nbase = "deep.toml"\n')
    with pytest.raises(ScenarioError, match="base cannot read"):
        load_campaign_spec(campaign)


def test_documents_nested_past_the_limit_are_refused_without_recursing() -> None:
    fault = _nested_fault(DEEP)
    with pytest.raises(ParameterError, match=f"at most {MAX_NESTING} deep"):
        fault_from_dict(fault)  # today: RecursionError
    with pytest.raises(ParameterError, match="not itself intermittent"):
        Intermittent(fault=_nested_fault(DEEP - 1), windows=[[0.1, 0.2]])
    with pytest.raises(ScenarioError, match=f"more than {MAX_NESTING} deep"):
        parse_scenario({"robot": "two_link", "faults": [fault]})
    with pytest.raises(ScenarioError, match=f"more than {MAX_NESTING} deep"):
        parse_campaign(_campaign({"fault.kappa": [0.1]}, faults=[fault]))
    # a stored scenario dict and a stored run spec (a campaign store's rows)
    scenario = pinftc.paper_scenario(duration=0.1).to_dict()
    scenario["faults"] = [_nested_fault(300)]  # JSON reads it; rebuilding it recursed
    with pytest.raises(ScenarioError, match=f"more than {MAX_NESTING} deep"):
        pinftc.Scenario.from_dict(scenario)
    key = run_key(scenario, "aftsmc", {})
    stored = {"key": key, "scenario": scenario, "controller": "aftsmc", "gains": {}}
    with pytest.raises(ScenarioError, match=f"more than {MAX_NESTING} deep"):
        RunSpec.from_dict(stored)


def test_a_saved_result_nested_past_the_limit_is_a_result_file_error(tmp_path) -> None:
    import json

    result = pinftc.simulate(pinftc.paper_scenario(duration=0.01))
    result.save(tmp_path / "run")
    meta = json.loads((tmp_path / "run.json").read_text())
    deep: list = []
    for _ in range(300):  # json reads it; a rebuild of the scenario would recurse
        deep = [deep]
    texts = (
        '{"a": ' + "[" * DEEP + "]" * DEEP + "}",  # json.loads itself recursed (RecursionError)
        json.dumps({**meta, "feasibility": {"x": deep}}),
    )
    for text in texts:
        (tmp_path / "run.json").write_text(text)
        with pytest.raises(pinftc.errors.ResultFileError, match="run.json"):
            pinftc.Result.load(tmp_path / "run")


def test_thousands_of_workers_are_clamped_to_the_cores_with_a_warning() -> None:
    with pytest.warns(PinftcWarning, match=f"workers = 10000 is more than the {cores()} cores"):
        executor = ProcessExecutor(10_000)  # today: 10000 processes at the first task
    assert executor.workers == cores()
    executor.close()
    with pytest.warns(PinftcWarning, match="workers = 5000"):
        other = make_executor(5000, None)
    assert other.workers == cores()
    other.close()


def test_thousands_of_batch_threads_are_clamped_to_the_cores_with_a_warning(two_link) -> None:
    base = pinftc.paper_scenario(duration=0.01)
    scenarios = [
        dataclasses.replace(base, faults=(LossOfEffectiveness(kappa=k),)) for k in (0.1, 0.2)
    ]
    with pytest.warns(PinftcWarning, match=f"threads = 10000 is more than the {cores()} cores"):
        results = pinftc.simulate_batch(scenarios, threads=10_000)  # today: libgomp aborts
    alone = pinftc.simulate_batch(scenarios)
    for a, b in zip(results, alone, strict=True):
        np.testing.assert_array_equal(a.q, b.q)  # the numbers never depend on threads


# --------------------------------------------------------------------- 6. aliased axes
@pytest.mark.parametrize(
    ("first", "second", "field"),
    [
        ("fault.kappa", "faults[0].kappa", "faults[0].kappa"),  # the example
        ("faults[0].kappa", "faults[00].kappa", "faults[0].kappa"),
        ("seed", "mode.seed", "mode.seed"),
        ("robot", "robot.name", "robot.name"),
        ("fault.onset", "faults[0]", "faults[0]"),  # the whole fault and one of its fields
        ("faults", "fault.kappa", "faults"),
        ("mode", "seed", "mode"),
        ("nominal.urdf", "nominal.scale", "nominal.scale"),  # one drops the other
    ],
)
def test_axes_naming_one_field_twice_are_refused(first, second, field) -> None:
    # the levels do not matter (tables are no levels: the whole-table axes get names)
    axes = {first: ["two_link", "x"], second: ["panda", "y"]}
    with pytest.raises(ScenarioError) as exc:
        parse_campaign(_campaign(axes))
    assert f"axes.{second} and axes.{first} both set {field}" in _problems(exc)


def test_axes_on_distinct_fields_still_combine(tmp_path) -> None:
    # The refusal must not reach axes that fill in what another one replaces
    spec = parse_campaign(
        _campaign(
            {
                "fault.kind": ["bias"],
                "fault.bias": [0.1, 0.2],
                "faults[0].onset": [0.1],
                "robot": ["two_link"],
                "robot.package_dirs": [["."]],
            }
        )
    )
    assert spec.run_count() == 2
    # nominal.urdf and nominal.package_dirs: today the second axis erased the first's urdf
    doc, _ = apply_point(
        {"nominal": {"scale": 0.9}},
        {"nominal.urdf": "arm.urdf", "nominal.package_dirs": ["meshes"]},
        tmp_path,
    )
    assert doc["nominal"] == {"urdf": "arm.urdf", "package_dirs": ["meshes"]}


# --------------------------------------------------------------------- 7. never acting
def _caught(build) -> list[str]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        build()
    return [str(w.message) for w in caught if issubclass(w.category, PinftcWarning)]


def test_faults_and_detectors_that_can_never_act_warn(tmp_path, capsys) -> None:
    def resolve(*faults, **extra):
        data = _campaign({"fault.onset": [0.1, 0.2, 0.3]}, faults=list(faults), **extra)
        return _caught(lambda: Campaign.from_dict(data))

    # a campaign: once per level past the end (duration 0.2 s)
    assert [m for m in resolve() if "never" in m] == [
        f"faults[0] (loss_of_effectiveness) starts at onset = {t} s, at or after the end "
        "(duration = 0.2 s): it never acts"
        for t in (0.2, 0.3)
    ]
    bias = {"kind": "bias", "bias": 1.0}
    late_bias = {**bias, "onset": 0.05}  # (distinct dicts: a TOML file never shares one)
    windows = {"kind": "intermittent", "fault": late_bias, "windows": [[0.01, 0.02], [0.3, 0.4]]}
    caught = resolve(dict(bias), windows)  # faults[1]: a window before its onset, one after
    assert any("faults[1] (intermittent): none of its windows" in m for m in caught)
    some = {**windows, "fault": {**bias, "onset": 0.0}}
    found = resolve(dict(bias), some)
    assert any("faults[1] (intermittent): windows [[0.3, 0.4]]" in m for m in found)
    detector = {"threshold": 1.0, "calibration_start": 0.2}
    assert any("calibration_start = 0.2 s" in m for m in resolve(detector=detector))
    # pinftc run FILE --duration: one warning line, no path
    from pinftc.cli import main

    path = tmp_path / "late.toml"
    path.write_text('robot = "two_link"\n[[faults]]\nkind = "bias"\nbias = 0.1\nonset = 0.2\n')
    assert main(["run", str(path), "--duration", "0.05", "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err
    assert (
        "pinftc run: warning: faults[0] (bias) starts at onset = 0.2 s, at or after the end "
        "(duration = 0.05 s): it never acts" in err
    )
    # a scenario rebuilt from a result (or built in Python) does not warn
    rebuilt = pinftc.paper_scenario(duration=1.0).to_dict()
    assert not [m for m in _caught(lambda: pinftc.Scenario.from_dict(rebuilt)) if "never" in m]


def test_drift_with_an_infinite_cap_per_joint_is_refused_in_the_constructor() -> None:
    for cap in ([math.inf, 1.0], [1.0, math.inf], [math.inf]):  # today: after the whole run
        with pytest.raises(ParameterError, match="one number inf for no cap"):
            Drift(slope=1.0, cap=cap)
    assert Drift(slope=1.0, cap=math.inf).to_dict()["cap"] == "inf"


def test_detector_gains_and_thresholds_must_be_flat(two_link) -> None:
    for kwargs in ({"gain": [[20], [20]]}, {"threshold": [[1.0], [1.0]]}, {"gain": [True, True]}):
        with pytest.raises(ParameterError, match="detector"):
            MomentumObserver(**kwargs)  # today: accepted, a raw ValueError at check()
    for gain in ([[20], [20]], [[20, 20]], True):
        with pytest.raises(ParameterError, match="gain must be k_O > 0"):
            ResidualObserver(two_link, gain)


def test_mujoco_plant_and_make_plant_options_are_typed_errors() -> None:
    from pinftc.plants import make_plant
    from pinftc.plants.mujoco import MuJoCoPlant

    cases = {
        "unknown keyword": (lambda: MuJoCoPlant(dampin=1.0), "dampin", "one of damping"),
        "make_plant keyword": (lambda: make_plant("mujoco", armatur=1), "armatur", "armature"),
        "options not options": (lambda: MuJoCoPlant("x"), "'x'", "a MuJoCoOptions"),
        "options a dict": (lambda: MuJoCoPlant({"damping": 1}), "{'damping': 1}", "MuJoCoOptions"),
        "damping True": (lambda: MuJoCoPlant(damping=True), "True", "values >= 0"),
        "armature [True]": (lambda: MuJoCoPlant(armature=[True, 1.0]), "True", "values >= 0"),
        "frictionloss ragged": (
            lambda: MuJoCoPlant(frictionloss=[[1], [1, 2]]),
            "[[1], [1, 2]]",
            "values >= 0",
        ),
        "directory NUL": (lambda: MuJoCoPlant(directory="a\0b"), "'a\\x00b'", "a folder path"),
        "directory too long": (lambda: MuJoCoPlant(directory="x" * 5000), "xxx", "usable folder"),
        "make_plant array": (lambda: make_plant(np.array(["a", "b"])), "array", "one of mujoco"),
    }
    for name, (call, shown, expected) in cases.items():
        with pytest.raises(ParameterError) as exc:
            call()
        assert shown in str(exc.value) and expected in str(exc.value), name


def test_feasibility_arguments_are_checked() -> None:
    from pinftc.feasibility import feasibility

    for bad in ("paper-two-link", None, 3):  # today: AttributeError
        with pytest.raises(ParameterError, match="scenario must be a pinftc.Scenario"):
            feasibility(bad)
    scenario = pinftc.paper_scenario(duration=0.1)
    with pytest.raises(ParameterError, match="reference_torques must be None or a Ref"):
        feasibility(scenario, reference_torques=lambda *a: None)


def test_bools_are_not_numbers_anywhere_a_number_is_expected(two_link) -> None:
    scenario = pinftc.paper_scenario(duration=0.01)
    law = pinftc.AFTSMC(scenario.nominal, heuristic_gains(scenario.nominal, scenario.reference))
    loop = pinftc.DigitalController(law, scenario.reference, 1e-3)
    with pytest.raises(ParameterError, match="dt must be"):
        loop.step(0.0, [0.0, 0.0], [0.0, 0.0], dt=True)  # today: run as 1 s
    calls = {
        "check_finite": lambda: check_finite("x", True),
        "onset": lambda: LossOfEffectiveness(onset=True),
        "kappa": lambda: LossOfEffectiveness(kappa=[True, 0.1]),
        "bias array": lambda: Bias(bias=np.array([True, False])),
        "metrics window": lambda: pinftc.analysis.MetricsConfig(window=True),
        "joint index": lambda: two_link.joint_index(True),
        "sampled seed": lambda: dataclasses.replace(scenario, mode=pinftc.SampledMode(seed=True)),
    }
    for name, call in calls.items():
        with pytest.raises(PinftcError, match="True|bool"):
            call()
        assert name
