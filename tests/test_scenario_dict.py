"""Scenario.from_dict: to_dict round-trips exactly and re-simulates bit for bit; user
callables and malformed dicts are refused with the part named; nothing else is read."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

import pinftc
from pinftc.scenario_file import shipped_scenarios

FIELDS = ("t", "q", "v", "a", "tau", "tau_applied", "e1", "e2", "controller_state")


def _round_trip(scenario: pinftc.Scenario) -> pinftc.Scenario:
    d = scenario.to_dict()
    again = pinftc.Scenario.from_dict(json.loads(json.dumps(d, allow_nan=False)))
    assert again.to_dict() == d
    return again


def _same_runs(a: pinftc.Scenario, b: pinftc.Scenario, controller: str, gains) -> None:
    ra = pinftc.simulate(a, controller, gains=gains, raise_on_divergence=False)
    rb = pinftc.simulate(b, controller, gains=gains, raise_on_divergence=False)
    for name in FIELDS:
        assert np.array_equal(getattr(ra, name), getattr(rb, name)), name


@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_every_shipped_scenario_round_trips(name: str) -> None:
    sf = pinftc.load_scenario_file(name, duration=0.3)
    again = _round_trip(sf.scenario)
    for choice in sf.controllers:
        _same_runs(sf.scenario, again, choice.name, choice.gains)


@pytest.mark.parametrize("arm", ["panda", "ur5", "kinova", "two_link", "three_link_mjcf"])
def test_default_scenarios_round_trip(arm: str) -> None:
    s = pinftc.default_scenario(arm, duration=0.2, fault_onset=0.1)
    _same_runs(s, _round_trip(s), "aftsmc", pinftc.heuristic_gains(s.nominal, s.reference))


def test_every_part_round_trips() -> None:
    base = pinftc.paper_scenario(duration=0.2)
    robot = base.robot
    s = dataclasses.replace(
        base,
        faults=(
            pinftc.faults.LossOfEffectiveness(
                joints=["joint1"], onset=0.05, rate=math.inf, kappa=0.4
            ),
            pinftc.faults.Bias(joints=[1], onset=0.1, rate=3.0, bias=[0.5, -0.25]),
        ),
        friction=pinftc.disturbances.Friction(np.array([0.1, 0.2]), np.array([0.3, 0.0]), 0.05),
        mode=pinftc.SampledMode(period=1e-3, position_noise=1e-5, velocity_noise=1e-4, seed=3),
        saturation=np.array([50.0, np.inf]),
        reference=pinftc.references.MinimumJerkReference(
            start=[0.5, 0.5], goal=[0.2, 0.9], duration=0.1
        ),
        criteria=pinftc.Criteria(band=0.02, hold=0.05),
        metrics=pinftc.analysis.MetricsConfig(band_e1=0.02, window=0.05),
        nominal=robot.scaled(0.9),
        step=1e-3,
    )
    _same_runs(s, _round_trip(s), "ctc", None)


def test_user_callables_are_refused_naming_the_part() -> None:
    base = pinftc.paper_scenario(duration=0.2)
    cases = {
        "faults[0]": dataclasses.replace(
            base, faults=(pinftc.faults.CustomFault(function=lambda t, q, v, tau: 0 * tau),)
        ),
        "faults[0].bias": dataclasses.replace(
            base, faults=(pinftc.faults.Bias(bias=lambda t: 1.0),)
        ),
        "disturbance": dataclasses.replace(
            base,
            disturbance=pinftc.disturbances.CallableDisturbance(
                lambda t, q, v: 0 * v, label="mine"
            ),
        ),
        "reference": dataclasses.replace(
            base,
            reference=pinftc.references.CallableReference(
                lambda t: base.reference(t), n=2, label="m:f"
            ),
        ),
    }
    for part, scenario in cases.items():
        with pytest.raises(pinftc.errors.ScenarioError, match="user function") as exc:
            pinftc.Scenario.from_dict(scenario.to_dict())
        assert any(p.startswith(part + ":") for p in exc.value.problems), exc.value.problems


def test_malformed_dicts_report_every_problem() -> None:
    d = pinftc.paper_scenario(duration=0.2).to_dict()
    d["q0"] = "home"
    d["faults"][0]["kind"] = "meltdown"
    d["metrics"]["bogus"] = 1
    d["mode"] = {"kind": "sampled", "period": -1.0}
    with pytest.raises(pinftc.errors.ScenarioError) as exc:
        pinftc.Scenario.from_dict(d)
    text = "\n".join(exc.value.problems)
    for part in ("q0:", "faults[0].kind:", "metrics:", "mode.period"):
        assert part in text, text
    with pytest.raises(pinftc.errors.ScenarioError, match="mapping"):
        pinftc.Scenario.from_dict([1, 2])  # type: ignore[arg-type]


def test_changed_urdf_is_detected(tmp_path) -> None:
    s = pinftc.default_scenario("two_link", duration=0.2)
    d = s.to_dict()
    d["robot"]["name"] = "other"  # not a registry name: loaded from the recorded path
    d["robot"]["joints"] = ["a", "b"]
    with pytest.raises(pinftc.errors.ScenarioError, match="the file changed"):
        pinftc.Scenario.from_dict(d)
    d["robot"]["urdf"] = str(tmp_path / "missing.urdf")
    with pytest.raises(pinftc.errors.ScenarioError, match="does not exist"):
        pinftc.Scenario.from_dict(d)


def test_loading_reads_only_the_named_urdf(tmp_path, monkeypatch) -> None:
    """A dict naming a robot by registry name never resolves it through the cwd."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "two_link").write_text("not a urdf")
    (tmp_path / "two_link.urdf").write_text("not a urdf")
    s = pinftc.default_scenario("two_link", duration=0.2)
    again = pinftc.Scenario.from_dict(s.to_dict())
    assert again.robot.urdf_path == s.robot.urdf_path


def test_hold_reference_and_a_plant_entry_round_trip() -> None:
    base = pinftc.paper_scenario(duration=0.2)
    s = dataclasses.replace(base, reference=pinftc.references.HoldReference(base.q0))
    again = _round_trip(s)
    _same_runs(s, again, "ctc", None)
    d = s.to_dict()
    d["plant"] = {"name": "mujoco"}  # written beside the scenario by simulate(plant=...)
    assert pinftc.Scenario.from_dict(d).to_dict() == s.to_dict()


def test_own_urdf_with_package_dirs_round_trips() -> None:
    root = Path(__file__).resolve().parent.parent / "examples"
    arm = pinftc.load_robot(root / "my_arm_description/urdf/my_arm.urdf", package_dirs=[root])
    s = pinftc.default_scenario(arm, duration=0.2)
    again = _round_trip(s)
    # The recorded dir is data, not a grant: withheld (still recorded) until re-granted.
    assert str(root) not in again.robot.package_dirs
    assert again.robot.withheld_package_dirs == (str(root),)
    assert not again.robot.urdf_dir_granted
    _same_runs(s, again, "aftsmc", pinftc.heuristic_gains(s.nominal, s.reference))
    granted = pinftc.Scenario.from_dict(s.to_dict(), package_dirs=[root])
    assert granted.robot.package_dirs == s.robot.package_dirs
    assert granted.robot.urdf_dir_granted and not granted.robot.withheld_package_dirs
    assert granted.to_dict() == s.to_dict()


@pytest.mark.parametrize(
    "fault",
    [
        pinftc.faults.LockInPlace(joints=["joint1"], onset=0.1, rate=math.inf),
        pinftc.faults.Float(joints=["joint2"], onset=0.1, rate=math.inf),
        pinftc.faults.HardOver(joints=["joint1"], onset=0.1, rate=math.inf),
        pinftc.faults.Drift(joints=["joint1"], onset=0.1),
        pinftc.faults.SensorBias(joints=["joint1"], onset=0.1, rate=math.inf),
        pinftc.faults.FrozenSensor(joints=["joint1"], onset=0.1, rate=math.inf),
        pinftc.faults.SensorNoise(joints=["joint1"], onset=0.1, rate=math.inf),
    ],
    ids=lambda f: f.kind,
)
def test_every_fault_kind_and_the_detector_round_trip(fault) -> None:
    import pinftc.fdi

    base = pinftc.paper_scenario(duration=0.3)
    s = dataclasses.replace(base, faults=(fault,), detector=pinftc.fdi.MomentumObserver())
    _same_runs(s, _round_trip(s), "ctc", None)
