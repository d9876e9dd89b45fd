"""ZeroTorque, OpenLoop, runs without a tracking reference, and simulate(compiled=False)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import pinftc
from pinftc import simulator
from pinftc.errors import ParameterError, UserFunctionError

URDF = """<?xml version="1.0"?>
<robot name="spinner">
  <link name="base"/>
  <joint name="spin" type="continuous">
    <parent link="base"/><child link="disc"/><axis xyz="0 0 1"/>
  </joint>
  <link name="disc">
    <inertial><mass value="3"/><inertia ixx="0.2" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.4"/>
    </inertial>
  </link>
</robot>
"""


@pytest.fixture
def spinner(tmp_path: Path) -> pinftc.RobotModel:
    """A disc on a continuous joint about the vertical: q̈ = τ / 0.4, no gravity torque."""
    path = tmp_path / "spinner.urdf"
    path.write_text(URDF, encoding="utf-8")
    return pinftc.load_robot(path)


def free_scenario(robot, **kw) -> pinftc.Scenario:
    kw.setdefault("duration", 2.0)
    kw.setdefault("step", 1e-3)
    kw.setdefault("integrator", "rk4")
    return pinftc.Scenario(
        robot=robot, nominal=robot, reference=None,
        q0=kw.pop("q0", np.zeros(robot.nv)), v0=np.zeros(robot.nv), **kw,
    )  # fmt: skip


def test_open_loop_torque_profile_closed_form(spinner) -> None:
    """τ(t) = sin t on a continuous joint (nq = 2, nv = 1): θ(t) = (t − sin t) / I."""
    scenario = free_scenario(spinner, q0=np.array([0.3]))
    assert isinstance(scenario.reference, pinftc.references.HoldReference)
    result = pinftc.simulate(scenario, pinftc.controllers.OpenLoop(spinner, lambda t: [np.sin(t)]))
    theta = 0.3 + (result.t - np.sin(result.t)) / 0.4
    angles = np.array([spinner.angles(q)[0] for q in result.q])
    np.testing.assert_allclose(angles, theta, rtol=0, atol=1e-10)
    np.testing.assert_allclose(result.e1[:, 0], theta - 0.3, rtol=0, atol=1e-10)  # from q0
    np.testing.assert_array_equal(result.q_ref[:, 0], 0.3)
    assert result.controller["profile"] == "<lambda>"
    assert result.scenario["reference"] == {"kind": "hold", "position": [0.3]}


def test_zero_torque_conserves_energy(two_link) -> None:
    """The paper arm released from rest: kinetic + potential energy stays constant."""
    scenario = free_scenario(two_link, q0=np.array([0.5, -0.3]), step=2e-4, duration=1.0)
    result = pinftc.simulate(scenario, pinftc.controllers.ZeroTorque(two_link))
    model, data = two_link.model, two_link.model.createData()
    energy = [
        pin.computeKineticEnergy(model, data, q, v) + pin.computePotentialEnergy(model, data, q)
        for q, v in zip(result.q, result.v, strict=True)
    ]
    assert np.ptp(result.q[:, 0]) > 0.5  # it falls
    assert np.ptp(energy) < 1e-9 * max(abs(e) for e in energy)
    np.testing.assert_array_equal(result.tau, 0.0)


def test_open_loop_bad_torque(spinner) -> None:
    with pytest.raises(ParameterError, match="torque must be 1 finite numbers"):
        pinftc.controllers.OpenLoop(spinner, [1.0, 2.0])
    scenario = free_scenario(spinner, duration=0.01)
    with pytest.raises(UserFunctionError, match="expected 1 finite"):
        pinftc.simulate(scenario, pinftc.controllers.OpenLoop(spinner, lambda t: [np.nan]))


def test_compiled_false_takes_the_generic_path(monkeypatch, two_link) -> None:
    scenario = pinftc.paper_scenario(duration=0.5)
    compiled = pinftc.simulate(scenario, "aftsmc")

    def refuse(*args, **kwargs):
        raise AssertionError("compiled path used")

    monkeypatch.setattr(simulator, "run_lockstep", refuse)
    generic = pinftc.simulate(scenario, "aftsmc", compiled=False)
    np.testing.assert_allclose(generic.q, compiled.q, rtol=0, atol=1e-12)
    with pytest.raises(AssertionError, match="compiled path used"):
        pinftc.simulate(scenario, "aftsmc")
    assert dataclasses.replace(scenario).integrator == "bs3"
