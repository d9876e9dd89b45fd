"""Actuator faults (S2, S3): τ_a = τ + Σ_k ω_k(t) ∘ ψ_k, ω = 1 − exp(−ι (t − T_k))."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import pinftc
from pinftc.errors import ParameterError, ScenarioError, UnknownJointError
from pinftc.faults import Bias, CustomFault, FaultModel, LossOfEffectiveness, fault_evolution

Q = np.array([0.1, -0.2])
V = np.array([0.3, 0.4])


@pytest.mark.parametrize("rate", [0.5, 1.0, 10.0])
@pytest.mark.parametrize("onset", [0.0, 5.0])
def test_fault_evolution_closed_form(onset, rate):
    """(S3): 0 before T_k, 1 − exp(−ι(t − T_k)) from T_k on."""
    for t in np.linspace(0.0, 12.0, 97):
        expected = 0.0 if t < onset else 1.0 - math.exp(-rate * (t - onset))
        assert fault_evolution(t, onset, rate) == pytest.approx(expected, rel=1e-14, abs=1e-300)
    assert fault_evolution(onset, onset, rate) == 0.0
    assert fault_evolution(onset - 1e-12, onset, rate) == 0.0
    # accurate even for tiny elapsed times (expm1, not 1 − exp)
    assert fault_evolution(onset + 1e-12, onset, rate) == pytest.approx(rate * 1e-12, rel=1e-9)


def test_abrupt_fault_with_infinite_rate():
    assert fault_evolution(4.999, 5.0, math.inf) == 0.0
    assert fault_evolution(5.0, 5.0, math.inf) == 1.0
    assert fault_evolution(7.0, 5.0, math.inf) == 1.0


def test_loss_of_effectiveness_on_selected_joints_only(two_link):
    """ψ = −κ ∘ τ (S2) masked to the chosen joints: τ_a = (1 − κ ω) τ there, τ elsewhere."""
    fault = LossOfEffectiveness(kappa=0.3, joints=["joint2"], onset=5.0, rate=2.0)
    model = FaultModel.build(two_link, [fault])
    tau = np.array([12.0, -7.0])
    np.testing.assert_array_equal(model.apply(4.0, Q, V, tau), tau)
    for t in (5.0, 5.3, 6.0, 9.0):
        w = 1.0 - math.exp(-2.0 * (t - 5.0))
        np.testing.assert_allclose(
            model.apply(t, Q, V, tau), [12.0, (1.0 - 0.3 * w) * -7.0], rtol=1e-14
        )
    np.testing.assert_allclose(model.omega(6.0), [0.0, 1.0 - math.exp(-2.0)])


def test_loss_of_effectiveness_per_joint_kappa_by_index(two_link):
    fault = LossOfEffectiveness(kappa=[0.2, 0.5], joints=None, onset=0.0, rate=math.inf)
    model = FaultModel.build(two_link, [fault])
    tau = np.array([10.0, 4.0])
    np.testing.assert_allclose(model.apply(1.0, Q, V, tau), [8.0, 2.0])
    by_index = FaultModel.build(
        two_link, [LossOfEffectiveness(kappa=1.0, joints=[0], rate=math.inf)]
    )
    np.testing.assert_allclose(by_index.apply(0.0, Q, V, tau), [0.0, 4.0])


def test_paper_fault(two_link):
    """docs/method.md §7: κ = 0.3 on both joints from T_k = 5 s, ι = 1 s⁻¹."""
    (fault,) = pinftc.paper_scenario(duration=1.0).faults
    model = FaultModel.build(two_link, [fault])
    tau = np.array([100.0, -50.0])
    t = 7.5
    np.testing.assert_allclose(
        model.apply(t, Q, V, tau), (1 - 0.3 * (1 - math.exp(-2.5))) * tau, rtol=1e-14
    )
    assert model.first_onset == 5.0
    assert pinftc.paper_scenario(fault_rate=10.0, duration=1.0).faults[0].rate == 10.0


def test_constant_and_timed_bias(two_link):
    tau = np.array([1.0, 2.0])
    const = FaultModel.build(two_link, [Bias(bias=[3.0, -1.0], onset=1.0, rate=math.inf)])
    np.testing.assert_array_equal(const.apply(0.5, Q, V, tau), tau)
    np.testing.assert_allclose(const.apply(1.5, Q, V, tau), [4.0, 1.0])
    timed = FaultModel.build(
        two_link, [Bias(bias=lambda t: [t, 2 * t], joints=["joint1"], rate=3.0)]
    )
    t = 0.7
    w = 1 - math.exp(-3 * t)
    np.testing.assert_allclose(timed.apply(t, Q, V, tau), [1.0 + w * t, 2.0])


def test_custom_fault_sees_time_state_and_torque(two_link):
    seen = []

    def psi(t, q, v, tau):
        seen.append((t, q.copy(), v.copy(), tau.copy()))
        return q * v + tau**2

    model = FaultModel.build(two_link, [CustomFault(function=psi, onset=0.0, rate=math.inf)])
    tau = np.array([2.0, -3.0])
    np.testing.assert_allclose(model.apply(0.25, Q, V, tau), tau + Q * V + tau**2)
    t, q, v, tau_seen = seen[0]
    assert t == 0.25
    np.testing.assert_array_equal(q, Q)
    np.testing.assert_array_equal(v, V)
    np.testing.assert_array_equal(tau_seen, tau)


def test_faults_compose_by_summation_each_seeing_the_commanded_torque(two_link):
    """S2 with several k: τ_a = τ + Σ ω_k mask_k ψ_k(τ), not a chain of faults."""
    loe = LossOfEffectiveness(kappa=0.5, onset=1.0, rate=1.0)
    bias = Bias(bias=2.0, joints=["joint2"], onset=2.0, rate=4.0)
    custom = CustomFault(
        function=lambda t, q, v, tau: -0.25 * tau, joints=["joint1"], rate=math.inf
    )
    model = FaultModel.build(two_link, [loe, bias, custom])
    tau = np.array([8.0, -6.0])
    t = 3.0
    w1 = 1 - math.exp(-1.0 * (t - 1.0))
    w2 = 1 - math.exp(-4.0 * (t - 2.0))
    expected = tau + w1 * (-0.5 * tau) + w2 * np.array([0.0, 2.0]) + np.array([-0.25 * 8.0, 0.0])
    np.testing.assert_allclose(model.apply(t, Q, V, tau), expected, rtol=1e-14)
    assert model.first_onset == 0.0
    np.testing.assert_allclose(model.omega(t), [w1 + 1.0, w1 + w2])


def test_no_fault(two_link):
    model = FaultModel.build(two_link, [])
    assert model.first_onset == math.inf
    tau = np.array([1.0, 2.0])
    np.testing.assert_array_equal(model.apply(3.0, Q, V, tau), tau)


def test_unknown_joint_names_list_the_joints(two_link):
    with pytest.raises(UnknownJointError) as info:
        FaultModel.build(two_link, [LossOfEffectiveness(joints=["elbow"])])
    assert info.value.choices == ["joint1", "joint2"]
    assert "elbow" in str(info.value)
    scenario = pinftc.paper_scenario(duration=1.0)
    with pytest.raises(ScenarioError, match=r"faults\[0\].*elbow"):
        dataclasses.replace(scenario, faults=[LossOfEffectiveness(joints=["elbow"])])


@pytest.mark.parametrize("kappa", [-0.1, 1.5, float("nan"), [0.3, 2.0]])
def test_bad_kappa(kappa):
    with pytest.raises(ParameterError, match=r"kappa must be in \[0, 1\]"):
        LossOfEffectiveness(kappa=kappa)


def test_kappa_length_is_checked_against_the_robot(two_link):
    with pytest.raises(ParameterError, match="length 2"):
        FaultModel.build(two_link, [LossOfEffectiveness(kappa=[0.1, 0.2, 0.3])])
    with pytest.raises(ParameterError, match="length 2"):
        FaultModel.build(two_link, [Bias(bias=[1.0, 2.0, 3.0])])


@pytest.mark.parametrize("onset", [-1.0, float("nan"), float("inf")])
def test_bad_onset(onset):
    with pytest.raises(ParameterError, match="onset"):
        LossOfEffectiveness(onset=onset)


@pytest.mark.parametrize("rate", [0.0, -2.0, float("nan")])
def test_bad_rate(rate):
    with pytest.raises(ParameterError, match=r"rate must be > 0"):
        Bias(bias=1.0, rate=rate)


@pytest.mark.parametrize("joints", ["joint1", 0, []])
def test_bad_joint_selection(joints):
    with pytest.raises(ParameterError, match="joints"):
        LossOfEffectiveness(joints=joints)


def test_bad_bias_and_custom():
    with pytest.raises(ParameterError, match="bias"):
        Bias(bias=[1.0, float("inf")])
    with pytest.raises(ParameterError, match="callable"):
        CustomFault(function=None)


def test_fault_descriptions_are_json_ready():
    import json

    faults = [
        LossOfEffectiveness(kappa=[0.1, 0.2], joints=["joint1"], onset=1.0, rate=2.0),
        Bias(bias=lambda t: t),
        CustomFault(function=lambda t, q, v, tau: tau, label="stuck"),
    ]
    dicts = [f.to_dict() for f in faults]
    json.dumps(dicts, allow_nan=False)
    assert dicts[0] == {
        "kind": "loss_of_effectiveness",
        "kappa": [0.1, 0.2],
        "joints": ["joint1"],
        "onset": 1.0,
        "rate": 2.0,
    }
    assert dicts[2]["function"] == "stuck"


def test_scenario_accepts_one_fault_or_a_list():
    base = pinftc.paper_scenario(duration=0.1)
    (fault,) = base.faults
    import dataclasses

    assert dataclasses.replace(base, faults=fault).faults == (fault,)
    assert dataclasses.replace(base, faults=[fault, fault]).faults == (fault, fault)
    with pytest.raises(ScenarioError, match="faults must be a list of Fault"):
        dataclasses.replace(base, faults=3)
