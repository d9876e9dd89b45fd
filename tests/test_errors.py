"""The error tree: every bad input gets a typed PinftcError that names the value and the fix."""

from __future__ import annotations

import dataclasses
import math

import pytest

import pinftc
from pinftc.errors import (
    DivergenceError,
    GainError,
    OutputError,
    ParameterError,
    PinftcError,
    ScenarioError,
    UnknownControllerError,
    UnknownJointError,
    UnknownNameError,
    UnknownRobotError,
    URDFParseError,
)


def test_parameter_error_message_and_attributes():
    err = ParameterError("step", -1.0, "a finite number > 0 [s]")
    assert str(err) == "step must be a finite number > 0 [s], got -1.0"
    assert (err.name, err.value, err.expected) == ("step", -1.0, "a finite number > 0 [s]")
    assert isinstance(err, ValueError)
    assert issubclass(GainError, ParameterError)
    long = ParameterError("x", list(range(1000)), "short")
    assert len(str(long)) < 140 and str(long).endswith("...")


def test_unknown_name_errors_list_sorted_choices():
    err = UnknownNameError("integrator", "rk45", ["rk4", "bs3", "euler"])
    assert str(err) == "unknown integrator 'rk45'; valid choices: bs3, euler, rk4"
    assert isinstance(err, KeyError)
    assert "(none)" in str(UnknownNameError("thing", "x", []))
    for cls, kind in (
        (UnknownRobotError, "robot"),
        (UnknownJointError, "joint"),
        (UnknownControllerError, "controller"),
    ):
        e = cls("x", ["b", "a"])
        assert e.kind == kind and e.choices == ["a", "b"]
        assert str(e) == f"unknown {kind} 'x'; valid choices: a, b"


def test_scenario_error_lists_problems_and_source():
    err = ScenarioError(["duration: must be > 0", "q0: 3 entries"], source="x.toml")
    assert err.problems == ["duration: must be > 0", "q0: 3 entries"]
    assert str(err) == "2 problem(s) in x.toml:\n  - duration: must be > 0\n  - q0: 3 entries"


def test_urdf_error_without_reason_says_so():
    assert "the parser gave no reason" in str(URDFParseError("a.urdf", "  "))


def test_divergence_and_output_errors():
    err = DivergenceError(1.25, "joint2", "non-finite velocity", result=None)
    assert str(err) == "simulation diverged at t = 1.25 s on joint 'joint2': non-finite velocity"
    assert isinstance(OutputError("x"), OSError)


BASE = pinftc.paper_scenario(duration=0.1)


def _scenario(**changes):
    return dataclasses.replace(BASE, **changes)


BAD_INPUTS = {
    "disturbance amplitude text": lambda: pinftc.disturbances.SinusoidalDisturbance(
        amplitude=["a", 1]
    ),
    "reference amplitude text": lambda: pinftc.references.SinusoidalReference(
        amplitude=["x"], frequency=[1]
    ),
    "kappa text": lambda: pinftc.faults.LossOfEffectiveness(kappa="big"),
    "onset text": lambda: pinftc.faults.LossOfEffectiveness(onset="soon"),
    "rate text": lambda: pinftc.faults.LossOfEffectiveness(rate="fast"),
    "rate None": lambda: pinftc.faults.LossOfEffectiveness(rate=None),
    "bias text": lambda: pinftc.faults.Bias(bias="x"),
    "aftsmc gain text": lambda: pinftc.AFTSMCGains(alpha="x"),
    "ctc gain text": lambda: pinftc.controllers.ComputedTorqueGains(kp="x"),
    "friction text": lambda: pinftc.disturbances.Friction(viscous=["x"], coulomb=[0]),
    "friction smoothing text": lambda: pinftc.disturbances.Friction(
        viscous=[1], coulomb=[0], smoothing_velocity="x"
    ),
    "min-jerk duration text": lambda: pinftc.references.MinimumJerkReference(
        start=[0], goal=[1], duration="x"
    ),
    "metrics window text": lambda: pinftc.analysis.MetricsConfig(window="1"),
    "q0 text": lambda: _scenario(q0=["a", "b"]),
    "duration text": lambda: _scenario(duration="10"),
    "saturation text list": lambda: _scenario(saturation=["a", 1]),
    "fault not a Fault": lambda: _scenario(faults=("x",)),
    "friction wrong length": lambda: _scenario(
        friction=pinftc.disturbances.Friction(viscous=[1, 1, 1], coulomb=[0, 0, 0])
    ),
    "sampled period text": lambda: _scenario(mode=pinftc.SampledMode(period="x")),
    "sampled negative seed": lambda: _scenario(mode=pinftc.SampledMode(seed=-1)),
    "callable reference wrong size": lambda: _scenario(
        reference=pinftc.references.CallableReference(lambda t: ([0] * 3, [0] * 3, [0] * 3), n=2)
    ),
    "callable reference raising": lambda: _scenario(
        reference=pinftc.references.CallableReference(lambda t: 1 / 0, n=2)
    ),
    "robot None": lambda: pinftc.load_robot(None),
    "robot folder": lambda: pinftc.load_robot("/"),
    "locked joints as one string": lambda: pinftc.load_robot(
        "panda", locked_joints="panda_finger_joint1"
    ),
    "gravity text": lambda: pinftc.load_robot("two_link", gravity="x"),
    "scale text": lambda: BASE.robot.scaled("x"),
    "controller not a name": lambda: pinftc.simulate(BASE, 3),
    "gains of another controller": lambda: pinftc.simulate(
        BASE, "aftsmc", gains=pinftc.controllers.ComputedTorqueGains()
    ),
    "gains as a list": lambda: pinftc.make_controller("ctc", BASE.nominal, [1, 2]),
    "timed bias of the wrong size": lambda: pinftc.simulate(
        _scenario(faults=(pinftc.faults.Bias(bias=lambda t: [t, t, t], rate=math.inf),)), "ctc"
    ),
    "custom fault of the wrong size": lambda: pinftc.simulate(
        _scenario(
            faults=(
                pinftc.faults.CustomFault(function=lambda t, q, v, tau: [1, 2, 3], label="bad"),
            )
        ),
        "ctc",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_raises_a_typed_error(case):
    with pytest.raises(PinftcError):
        BAD_INPUTS[case]()
