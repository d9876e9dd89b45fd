"""Bad input to the batch, plant and digital-controller entry points: a ParameterError
naming the parameter, showing the value and saying what was expected (no traceback)."""

from __future__ import annotations

import pytest

import pinftc
from pinftc.defaults import heuristic_gains
from pinftc.errors import ParameterError
from pinftc.plants.mujoco import MuJoCoPlant

BASE = pinftc.paper_scenario(duration=0.01)
LAW = pinftc.AFTSMC(BASE.nominal, heuristic_gains(BASE.nominal, BASE.reference))


def _digital(**kwargs):
    return pinftc.DigitalController(LAW, BASE.reference, kwargs.pop("period", 1e-3), **kwargs)


# case: (call, parameter name, text of the value in the message, text of what is expected)
CASES = {
    "simulate_batch(None)": (lambda: pinftc.simulate_batch(None), "scenarios", "None",
                             "a sequence of Scenarios"),
    "batch_compatible(None)": (lambda: pinftc.batch_compatible(None), "scenario", "None",
                               "a Scenario"),
    "ZeroTorque(None)": (lambda: pinftc.controllers.ZeroTorque(None), "nominal", "None",
                         "a RobotModel"),
    "MuJoCoPlant damping text": (lambda: MuJoCoPlant(damping=["a"]), "damping", "['a']",
                                 "finite values >= 0"),
    "MuJoCoPlant directory a file": (lambda: MuJoCoPlant(directory="/etc/passwd"),
                                     "directory", "/etc/passwd", "a folder"),
    "acceleration_filter text": (lambda: _digital(acceleration_filter="x"),
                                 "acceleration_filter", "'x'", ">= 0 [s]"),
    "torque_limit text": (lambda: _digital(torque_limit="ab"), "torque_limit", "'ab'",
                          "2 limits > 0"),
    "period True": (lambda: _digital(period=True), "period", "True", "> 0 [s]"),
    "step t text": (lambda: _digital().step("a", [0.0, 0.0], [0.0, 0.0]), "t", "'a'",
                    "a finite time"),
    "step q text": (lambda: _digital().step(0.0, ["a", "b"], [0.0, 0.0]), "q", "['a', 'b']",
                    "2 finite numbers"),
    "step v text": (lambda: _digital().step(0.0, [0.0, 0.0], "vv"), "v", "'vv'",
                    "2 finite numbers"),
    "simulate compiled text": (lambda: pinftc.simulate(BASE, "aftsmc", compiled="no"),
                               "compiled", "'no'", "True or False"),
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_input_is_a_parameter_error_naming_value_and_expectation(case) -> None:
    call, name, value, expected = CASES[case]
    with pytest.raises(ParameterError) as info:
        call()
    assert info.value.name == name
    message = str(info.value)
    assert value in message and expected in message, message
