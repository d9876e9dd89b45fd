"""Arms with continuous joints (nq != nv) on the compiled engine (issue 19).

The compiled runs are checked against the generic path's results stored before the engine
learnt continuous joints (tests/data/generic_continuous_results.npz, made by
tests/data/make_generic_path_results.py ``continuous``), against a free arm's conserved
energy, and a batch against its runs alone.
"""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import pinftc
from pinftc.engine import lower_joints
from pinftc.faults import Float, FrozenSensor, SensorBias, SensorNoise

DATA = Path(__file__).parent / "data"
FIELDS = ("t", "q", "v", "tau", "tau_applied", "controller_state")


def _stored_cases():
    spec = importlib.util.spec_from_file_location("make", DATA / "make_generic_path_results.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.continuous_cases(), module.EVERY


CASES, EVERY = _stored_cases()


@pytest.fixture(scope="module")
def stored():
    return np.load(DATA / "generic_continuous_results.npz")


def _kept(result, fields=FIELDS) -> dict[str, np.ndarray]:
    keep = np.unique(np.r_[np.arange(0, result.t.size, EVERY), result.t.size - 1])
    return {field: np.asarray(getattr(result, field))[keep] for field in fields}


@pytest.mark.parametrize("key", list(CASES))
def test_compiled_kinova_equals_the_stored_generic_path_bit_for_bit(stored, key) -> None:
    """The kernels reproduce pin.integrate/pin.difference's SO(2) arithmetic: equal bits."""
    scenario, controller = CASES[key]
    assert scenario.robot.nq == 9 and scenario.robot.nv == 6
    compatibility = pinftc.batch_compatible(scenario, controller)
    assert compatibility.compatible, compatibility.reason
    result = pinftc.simulate(scenario, controller)
    assert result.q.shape == result.q_measured.shape == (result.t.size, 9)
    for field, values in _kept(result, (*FIELDS, "q_measured", "v_measured")).items():
        np.testing.assert_array_equal(values, stored[f"{key}/{field}"], err_msg=field)


def test_a_batch_of_kinova_runs_equals_its_runs_alone(stored) -> None:
    """Lockstep batch (rneaInParallel/abaInParallel on (nq, B) q) = single runs, bit for bit."""
    scenario = CASES["kinova-loe-aftsmc"][0]
    lock = CASES["kinova-lock-aftsmc"][0]
    shorter = dataclasses.replace(scenario, duration=0.3)  # leaves the batch early
    scenarios = [scenario, lock, shorter]
    assert all(pinftc.batch_compatible(s, "aftsmc").compatible for s in scenarios)
    batch = pinftc.simulate_batch(scenarios, "aftsmc")
    threaded = pinftc.simulate_batch(scenarios, "aftsmc", threads=2)  # the prange kernels
    for run, other, alone in zip(batch, threaded, scenarios, strict=True):
        single = pinftc.simulate(alone, "aftsmc")
        assert run.t.size == single.t.size == other.t.size
        for field in (*FIELDS, "a", "e1", "e2", "q_ref", "saturated"):
            np.testing.assert_array_equal(getattr(run, field), getattr(single, field), field)
            np.testing.assert_array_equal(getattr(other, field), getattr(single, field), field)
    for key, run in (("kinova-loe-aftsmc", batch[0]), ("kinova-lock-aftsmc", batch[1])):
        for field, values in _kept(run).items():
            np.testing.assert_array_equal(values, stored[f"{key}/{field}"], err_msg=field)


def _energy_drift(kinova, h: float) -> tuple[float, float]:
    """(max |E(t) − E(0)|, T(0)) [J] of a free kinova run: τ_a = 0 (Float on every joint)."""
    scenario = dataclasses.replace(
        pinftc.default_scenario(kinova, duration=0.3, step=h),
        faults=(Float(onset=0.0),),
        v0=np.linspace(-1.5, 2.0, kinova.nv),
    )
    assert pinftc.batch_compatible(scenario, "ctc").compatible
    result = pinftc.simulate(scenario, "ctc")
    np.testing.assert_array_equal(result.tau_applied, 0.0)
    pairs = result.q[:, [0, 1, 4, 5, 7, 8]].reshape(-1, 3, 2)  # the (cos θ, sin θ) pairs
    np.testing.assert_allclose(np.hypot(pairs[..., 0], pairs[..., 1]), 1.0, atol=1e-12)
    model = kinova.model
    data = model.createData()
    energy = [
        pin.computeKineticEnergy(model, data, q, v) + pin.computePotentialEnergy(model, data, q)
        for q, v in zip(result.q, result.v, strict=True)
    ]
    kinetic0 = pin.computeKineticEnergy(model, data, result.q[0], result.v[0])
    return float(np.abs(np.array(energy) - energy[0]).max()), kinetic0


def test_a_free_kinova_conserves_its_energy_to_the_integrators_order(kinova) -> None:
    """No torque, friction or disturbance: E = T + V is constant (S1), up to BS3's O(h³).

    Halving h divides the drift by about 2³ = 8 (a wrong ⊕ on the circle would leave an
    error of lower order); the (cos θ, sin θ) pairs stay on the unit circle.
    """
    coarse, kinetic0 = _energy_drift(kinova, 1e-3)
    fine, _ = _energy_drift(kinova, 5e-4)
    assert kinetic0 > 0.1  # the arm moves
    assert coarse < 1e-6 * kinetic0
    assert 6.0 < coarse / fine < 10.0


def test_lower_joints_names_the_kernels_layout_and_refuses_other_kinds(kinova, panda) -> None:
    np.testing.assert_array_equal(lower_joints(kinova.model), [1, 0, 0, 1, 0, 1])
    np.testing.assert_array_equal(lower_joints(panda.model), np.zeros(panda.nv))
    model = pin.Model()
    first = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "hinge")
    model.addJoint(first, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    reason = lower_joints(model)
    assert reason == "joint kind Spherical (joint 'ball') has no compiled form"
    free = pin.Model()
    free.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    assert lower_joints(free) == "joint kind FreeFlyer (joint 'base') has no compiled form"


def test_sensor_bias_and_noise_on_continuous_joints_equal_the_generic_path(kinova) -> None:
    """A bias on a continuous joint rotates its (cos θ, sin θ) (q_m = q ⊕ dq, S24).

    Checked against ``compiled=False`` run now (Pinocchio's integrate and difference):
    bias and seeded noise together, in a batch with a run without sensor faults.
    """
    base = pinftc.default_scenario(kinova, duration=0.2, fault_onset=0.1, step=5e-4)
    faults = (
        SensorBias(bias=[0.5, -0.01, 0.03, 3.0, 0.01, -0.02], velocity_bias=0.05, onset=0.05),
        SensorNoise(std=1e-3, velocity_std=1e-2, seed=4, onset=0.0, joints=[0, 3, 4]),
    )
    noisy = dataclasses.replace(base, faults=faults)
    assert pinftc.batch_compatible(noisy, "ctc").compatible
    batch = pinftc.simulate_batch([noisy, base], "ctc")
    for run, scenario in zip(batch, (noisy, base), strict=True):
        generic = pinftc.simulate(scenario, "ctc", compiled=False)
        for field in (*FIELDS, "q_measured", "v_measured", "e1", "e2"):
            np.testing.assert_array_equal(getattr(run, field), getattr(generic, field), field)
    assert not np.array_equal(batch[0].q_measured, batch[0].q)


def test_frozen_sensors_on_continuous_joints_keep_the_generic_path(kinova) -> None:
    """Not lowered yet (the held q would need nq entries): the reason is named."""
    scenario = dataclasses.replace(
        pinftc.default_scenario(kinova, duration=0.2), faults=(FrozenSensor(onset=0.1),)
    )
    compatibility = pinftc.batch_compatible(scenario, "aftsmc")
    assert not compatibility.compatible
    assert compatibility.reason == (
        "a frozen sensor on an arm with continuous joints (nq != nv) has no compiled form"
    )
