"""Fault kinds of (S23) and sensor faults of (S24) (docs/method.md), each checked against its
formula on the logged applied torque ``Result.tau_applied`` or measurement ``q_measured``.

Runs: the two-link arm, exact model, no disturbance, computed torque, 1 s at h = 1 ms,
saturation at the URDF limits (1500, 500 N m) unless a case needs clipping.
"""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest
import tomllib
from _truths import PAPER_REF, analytic_error, exact_model_scenario

import pinftc
from pinftc.errors import ParameterError, ScenarioError
from pinftc.faults import (
    FAULT_KINDS,
    Bias,
    Drift,
    Float,
    FrozenSensor,
    HardOver,
    Intermittent,
    LockInPlace,
    LossOfEffectiveness,
    SensorBias,
    SensorNoise,
    fault_from_dict,
)
from pinftc.scenario_file import parse_scenario

ONSET = 0.4005  # between samples: the last command before the onset is the sample at 0.400
CTC = {"kp": 100.0, "kd": 20.0}


def _run(two_link, faults, *, saturation="urdf", duration=1.0, controller="ctc", gains=CTC):
    scenario = exact_model_scenario(
        two_link,
        PAPER_REF,
        q0=np.array([0.5, 0.5]),
        v0=np.zeros(2),
        duration=duration,
        step=1e-3,
        faults=tuple(faults),
        saturation=saturation,
    )
    return scenario, pinftc.simulate(scenario, controller, gains=gains)


def _commanded(scenario, result):
    """The saturated command: what the actuators are asked for (S23's τ)."""
    limits = scenario.torque_limits()
    return result.tau if limits is None else np.clip(result.tau, -limits, limits)


def test_lock_in_place_holds_the_last_command_before_the_onset(two_link):
    scenario, result = _run(two_link, [LockInPlace(joints=["joint2"], onset=ONSET)])
    tau = _commanded(scenario, result)
    before = np.flatnonzero(result.t < ONSET)
    last = before[-1]
    assert result.t[last] == pytest.approx(0.400)
    after = result.t >= ONSET
    np.testing.assert_array_equal(result.tau_applied[after, 1], tau[last, 1])
    np.testing.assert_array_equal(result.tau_applied[after, 0], tau[after, 0])  # joint 1 free
    np.testing.assert_array_equal(result.tau_applied[before], tau[before])
    assert np.ptp(tau[after, 1]) > 1.0  # the controller keeps changing its command: it is held


def test_float_applies_zero_torque(two_link):
    scenario, result = _run(two_link, [Float(joints=[0], onset=ONSET)])
    after = result.t >= ONSET
    np.testing.assert_array_equal(result.tau_applied[after, 0], 0.0)
    tau = _commanded(scenario, result)
    np.testing.assert_array_equal(result.tau_applied[~after], tau[~after])


@pytest.mark.parametrize("sign", [None, -1, 1])
def test_hard_over_applies_the_effort_limit(two_link, sign):
    scenario, result = _run(
        two_link, [HardOver(joints=["joint2"], onset=ONSET, sign=sign)], duration=0.5
    )
    tau = _commanded(scenario, result)
    last = np.flatnonzero(result.t < ONSET)[-1]
    expected_sign = (1.0 if tau[last, 1] >= 0 else -1.0) if sign is None else sign
    after = result.t >= ONSET
    np.testing.assert_array_equal(result.tau_applied[after, 1], expected_sign * 500.0)


def test_hard_over_needs_an_effort_limit(two_link):
    """Without saturation τ̄ is the URDF effort; a joint with none is refused."""
    model = two_link.model.copy()
    model.effortLimit[:] = 0.0
    bare = pinftc.RobotModel(model, "bare", two_link.urdf_path)
    with pytest.raises(ScenarioError, match="hard_over on joint 'joint1'.*finite limit"):
        exact_model_scenario(
            bare, PAPER_REF, q0=np.zeros(2), v0=np.zeros(2), faults=(HardOver(onset=1.0),)
        )


def test_drift_grows_at_its_rate_and_stops_at_its_cap(two_link):
    fault = Drift(joints=["joint1"], onset=ONSET, slope=-40.0, cap=10.0)
    scenario, result = _run(two_link, [fault])
    tau = _commanded(scenario, result)
    after = result.t >= ONSET
    expected = tau[:, 0] + np.where(after, np.clip(-40.0 * (result.t - ONSET), -10.0, 10.0), 0.0)
    np.testing.assert_allclose(result.tau_applied[:, 0], expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(result.tau_applied[:, 1], tau[:, 1])
    assert result.tau_applied[-1, 0] - tau[-1, 0] == pytest.approx(-10.0)  # capped


@pytest.mark.parametrize(
    "chi", [{"period": 0.2, "duty": 0.25}, {"windows": [[0.45, 0.5], [0.7, 0.9]]}]
)
def test_intermittent_loss_of_effectiveness_acts_only_while_chi_is_one(two_link, chi):
    inner = LossOfEffectiveness(joints=["joint2"], onset=ONSET, rate=math.inf, kappa=0.6)
    scenario, result = _run(two_link, [Intermittent(fault=inner, **chi)])
    t = result.t
    if "period" in chi:
        on = (t >= ONSET) & (np.fmod(t - ONSET, 0.2) < 0.05)
    else:
        on = ((t >= 0.45) & (t < 0.5)) | ((t >= 0.7) & (t < 0.9))
    tau = _commanded(scenario, result)
    np.testing.assert_allclose(
        result.tau_applied[:, 1], np.where(on, 0.4, 1.0) * tau[:, 1], rtol=1e-15, atol=0
    )
    assert on.sum() > 100 and (~on & (t >= ONSET)).sum() > 100


def test_composition_additive_sum_and_overriding_later_wins(two_link):
    """(S23): loss + bias + drift sum on τ; lock replaces the sum; of two overriding, the later."""
    faults = [
        LossOfEffectiveness(joints=None, onset=0.2, rate=5.0, kappa=0.3),
        Bias(joints=None, onset=0.3, rate=math.inf, bias=[2.0, -3.0]),
        Drift(joints=["joint1"], onset=0.1, slope=7.0),
        Float(joints=["joint2"], onset=0.6),
        LockInPlace(joints=["joint2"], onset=0.8),
    ]
    scenario, result = _run(two_link, faults)
    t = result.t
    tau = _commanded(scenario, result)
    omega = np.where(t >= 0.2, -np.expm1(-5.0 * (t - 0.2)), 0.0)
    bias = np.where(t >= 0.3, 1.0, 0.0)[:, None] * np.array([2.0, -3.0])
    drift = np.where(t >= 0.1, 7.0 * (t - 0.1), 0.0)
    expected = (1 - 0.3 * omega)[:, None] * tau + bias
    expected[:, 0] += drift
    floating = (t >= 0.6) & (t < 0.8)
    expected[floating, 1] = 0.0
    last = np.flatnonzero(t < 0.8)[-1]
    expected[t >= 0.8, 1] = tau[last, 1]  # the command, not the floating joint's zero torque
    np.testing.assert_allclose(result.tau_applied, expected, rtol=1e-14, atol=1e-12)


def test_loss_of_effectiveness_summing_past_one_is_refused(two_link):
    faults = (
        LossOfEffectiveness(joints=["joint2"], kappa=0.6),
        LossOfEffectiveness(joints=None, kappa=0.5),
    )
    with pytest.raises(ScenarioError, match=r"kappa on joint 'joint2'.*<= 1.*got 1\.1"):
        exact_model_scenario(two_link, PAPER_REF, q0=np.zeros(2), v0=np.zeros(2), faults=faults)
    ok = (LossOfEffectiveness(joints=["joint1"], kappa=0.6), LossOfEffectiveness(kappa=0.4))
    exact_model_scenario(two_link, PAPER_REF, q0=np.zeros(2), v0=np.zeros(2), faults=ok)


@pytest.mark.parametrize(
    ("cls", "kwargs", "match"),
    [
        (LockInPlace, {"rate": 2.0}, "abrupt"),
        (Drift, {"slope": float("nan")}, "slope"),
        (Drift, {"cap": -1.0}, "cap"),
        (HardOver, {"sign": 2}, "sign"),
        (HardOver, {"sign": True}, "sign"),
        (SensorNoise, {"std": -0.1}, "std"),
        (SensorNoise, {"seed": 1.5}, "seed"),
        (Intermittent, {"fault": Float(), "period": 1.0, "duty": 1.5}, "duty"),
        (Intermittent, {"fault": Float(), "windows": [[2.0, 1.0]]}, "windows"),
        (Intermittent, {"fault": Float()}, "either windows or period"),
        (Intermittent, {"fault": Float(), "onset": 1.0, "period": 1.0, "duty": 0.5}, "inner"),
    ],
)
def test_bad_fault_parameters_are_typed_errors(cls, kwargs, match):
    with pytest.raises(ParameterError, match=match):
        cls(**kwargs)


EVERY_KIND = [
    LossOfEffectiveness(joints=["joint1"], onset=1.0, rate=2.0, kappa=[0.2, 0.4]),
    Bias(joints=None, onset=0.5, rate=math.inf, bias=[1.0, -2.0]),
    Drift(joints=[1], onset=1.0, slope=3.0, cap=4.0),
    Drift(onset=1.0, slope=-3.0),
    LockInPlace(joints=["joint2"], onset=2.0),
    Float(onset=2.0),
    HardOver(joints=["joint1"], onset=2.0, sign=-1),
    SensorBias(joints=["joint1"], onset=1.0, bias=0.01, velocity_bias=0.0),
    FrozenSensor(joints=["joint2"], onset=1.0),
    SensorNoise(onset=0.0, std=1e-3, velocity_std=1e-2, seed=3),
    Intermittent(fault=Float(joints=["joint1"], onset=1.0), period=0.5, duty=0.2),
    Intermittent(fault=SensorBias(onset=1.0, bias=0.1), windows=[[1.0, 2.0]]),
]


@pytest.mark.parametrize("fault", EVERY_KIND, ids=lambda f: f.kind)
def test_to_dict_carries_kind_and_rebuilds_the_same_fault(fault):
    data = fault.to_dict()
    assert data["kind"] == fault.kind and FAULT_KINDS[data["kind"]] is type(fault)
    import json

    again = fault_from_dict(json.loads(json.dumps(data)))  # through JSON, as results store it
    assert again.to_dict() == data


def test_every_kind_parses_from_a_scenario_file():
    text = """
    [robot]
    name = "two_link"
    [[faults]]
    kind = "drift"
    joints = ["joint1"]
    onset = 1.0
    slope = 3.0
    cap = 4.0
    [[faults]]
    kind = "lock_in_place"
    joints = ["joint2"]
    onset = 2.0
    [[faults]]
    kind = "float"
    joints = ["joint1"]
    onset = 3.0
    [[faults]]
    kind = "hard_over"
    joints = ["joint1"]
    onset = 4.0
    sign = -1
    [[faults]]
    kind = "sensor_bias"
    onset = 1.0
    bias = [0.01, 0.0]
    [[faults]]
    kind = "frozen"
    joints = ["joint2"]
    onset = 1.0
    [[faults]]
    kind = "sensor_noise"
    std = 1e-3
    seed = 7
    [[faults]]
    kind = "intermittent"
    period = 0.5
    duty = 0.2
    fault = { kind = "loss_of_effectiveness", joints = ["joint2"], onset = 1.0, kappa = 0.5 }
    """
    scenario = parse_scenario(tomllib.loads(textwrap.dedent(text))).scenario
    kinds = [f.kind for f in scenario.faults]
    assert kinds == [
        "drift", "lock_in_place", "float", "hard_over", "sensor_bias", "frozen",
        "sensor_noise", "intermittent",
    ]  # fmt: skip
    assert scenario.faults[0] == Drift(
        joints=["joint1"], onset=1.0, slope=[3.0, 3.0], cap=[4.0, 4.0]
    )
    assert scenario.faults[-1].inner.kappa == 0.5


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ('kind = "lock_in_place"\nrate = 2.0', "faults[0].rate is not a known key"),
        ('kind = "hard_over"\nsign = 0', "faults[0].sign must be 1 or -1"),
        ('kind = "drift"\nslope = [1.0]', "faults[0].slope must have 2 entries"),
        ('kind = "intermittent"\nperiod = 1.0\nduty = 0.5', "faults[0].fault is required"),
        ('kind = "sensor_noise"\nstd = -1.0', "faults[0].std must be >= 0"),
        ('kind = "nosuch"', "faults[0].kind must be one of"),
    ],
)
def test_scenario_file_fault_errors_name_the_field(table, message):
    text = f'[robot]\nname = "two_link"\n[[faults]]\n{table}\n'
    with pytest.raises(ScenarioError) as info:
        parse_scenario(tomllib.loads(text))
    assert message in str(info.value)


# --------------------------------------------------------------------------- sensor faults
def test_sensor_bias_moves_the_true_position_by_minus_the_bias():
    """(S24): the controller tracks q_m = q + b. Without gravity the two-link M, C depend on
    q2 only, so with b on joint 1 exact-model computed torque gives the true error
    ë + K_d ė + K_p (e + b) = 0 from the onset: e → −b; the plant is untouched."""
    flat = pinftc.load_robot("two_link", gravity=0.0)
    fault = SensorBias(joints=["joint1"], onset=0.3, bias=0.02)
    gains = {"kp": 100.0, "kd": 25.0}  # distinct roots -5, -20
    scenario, result = _run(flat, [fault], duration=2.5, gains=gains)
    after = result.t >= 0.3
    np.testing.assert_array_equal(result.q_measured[~after], result.q[~after])
    np.testing.assert_allclose(
        result.q_measured[after, 0] - result.q[after, 0], 0.02, rtol=0, atol=1e-15
    )
    np.testing.assert_array_equal(result.q_measured[:, 1], result.q[:, 1])
    # The metrics see the true q: with E = e + b, E'' + K_d E' + K_p E = 0 from the onset.
    k = int(np.flatnonzero(after)[0])
    tail = result.t[k:] - result.t[k]
    expected = (
        analytic_error(
            tail,
            np.array([result.e1[k, 0] + 0.02]),
            np.array([result.e2[k, 0]]),
            np.array([100.0]),
            np.array([25.0]),
        )[:, 0]
        - 0.02
    )
    np.testing.assert_allclose(result.e1[k:, 0], expected, rtol=0, atol=1e-7)
    assert result.metrics()["post_fault_steady_state_error_e1"] == pytest.approx(0.02, rel=1e-3)


def test_frozen_sensor_holds_the_reading_at_the_onset(two_link):
    fault = FrozenSensor(joints=["joint1"], onset=0.5)
    scenario, result = _run(two_link, [fault], duration=0.8)
    k = int(np.flatnonzero(result.t >= 0.5)[0])
    np.testing.assert_array_equal(result.q_measured[k:, 0], result.q[k, 0])
    np.testing.assert_array_equal(result.v_measured[k:, 0], result.v[k, 0])
    np.testing.assert_array_equal(result.q_measured[:, 1], result.q[:, 1])
    assert np.abs(result.q[-1, 0] - result.q[k, 0]) > 0.05  # the true joint kept moving


def test_sensor_noise_has_the_stated_spread_and_is_reproducible(two_link):
    fault = SensorNoise(onset=0.0, std=1e-3, velocity_std=0.0, seed=5)
    _, a = _run(two_link, [fault], duration=1.0)
    _, b = _run(two_link, [fault], duration=1.0)
    np.testing.assert_array_equal(a.q, b.q)
    noise = a.q_measured - a.q
    # 2 x 1001 draws of N(0, 1e-6): the sample std is within 10 % of 1e-3 (about 4.5 sigma).
    assert np.std(noise) == pytest.approx(1e-3, rel=0.1)
    assert abs(np.mean(noise)) < 5 * 1e-3 / math.sqrt(noise.size)
    np.testing.assert_array_equal(a.v_measured, a.v)


def test_measured_arrays_round_trip_and_default_to_the_true_state(two_link, tmp_path):
    _, plain = _run(two_link, [], duration=0.2)
    np.testing.assert_array_equal(plain.q_measured, plain.q)
    _, biased = _run(two_link, [SensorBias(onset=0.1, bias=0.01)], duration=0.2)
    biased.save(tmp_path / "r")
    loaded = pinftc.Result.load(tmp_path / "r")
    np.testing.assert_array_equal(loaded.q_measured, biased.q_measured)
    assert not np.any(np.isnan(loaded.v_measured))


# --------------------------------------------------------------------------- paths
@pytest.mark.parametrize("controller", ["ctc", "aftsmc"])
def test_an_old_kind_gives_the_same_numbers_on_both_paths(two_link, controller):
    faults = [
        LossOfEffectiveness(joints=["joint1"], onset=0.3, rate=3.0, kappa=0.4),
        Bias(onset=0.5, rate=math.inf, bias=[5.0, -2.0]),
    ]
    gains = CTC if controller == "ctc" else None
    scenario, compiled = _run(two_link, faults, controller=controller, gains=gains)
    generic = pinftc.simulate(scenario, controller, gains=gains, compiled=False)
    for name in ("q", "v", "tau", "tau_applied", "controller_state"):
        np.testing.assert_allclose(
            getattr(generic, name), getattr(compiled, name), rtol=1e-10, atol=1e-9
        )


def test_sensor_bias_in_sampled_mode_reaches_the_digital_controller():
    """The same closed form as in continuous mode, with a 1 kHz zero-order-hold controller."""
    flat = pinftc.load_robot("two_link", gravity=0.0)
    scenario = exact_model_scenario(
        flat,
        PAPER_REF,
        q0=np.array([0.5, 0.5]),
        v0=np.zeros(2),
        duration=2.0,
        step=1e-3,
        faults=(SensorBias(joints=["joint1"], onset=0.3, bias=0.02),),
        mode=pinftc.SampledMode(period=1e-3),
    )
    result = pinftc.simulate(scenario, "ctc", gains={"kp": 100.0, "kd": 25.0})
    after = result.t >= 0.3
    np.testing.assert_allclose(result.q_measured[after, 0] - result.q[after, 0], 0.02, atol=1e-15)
    assert result.e1[-1, 0] == pytest.approx(-0.02, abs=1e-3)  # e -> -b, up to the ZOH lag


WINDOWS = [(0.2005, 0.35), (0.6005, 0.75)]  # onsets between samples, as ONSET


def test_intermittent_lock_latches_anew_in_each_window(two_link):
    """Each activation holds τ(t_a⁻), the last logged command before *that* window (S23)."""
    inner = LockInPlace(joints=["joint2"], onset=0.1)
    scenario, result = _run(two_link, [Intermittent(fault=inner, windows=WINDOWS)])
    tau = _commanded(scenario, result)
    held = []
    for a, b in WINDOWS:
        last = np.flatnonzero(result.t < a)[-1]  # the sample at a − 0.5 ms
        inside = (result.t >= a) & (result.t < b)
        np.testing.assert_array_equal(result.tau_applied[inside, 1], tau[last, 1])
        np.testing.assert_array_equal(result.tau_applied[inside, 0], tau[inside, 0])
        held.append(tau[last, 1])
    outside = ~np.any([(result.t >= a) & (result.t < b) for a, b in WINDOWS], axis=0)
    np.testing.assert_array_equal(result.tau_applied[outside], tau[outside])
    assert abs(held[1] - held[0]) > 1.0  # the two windows really hold different torques


def test_intermittent_frozen_sensor_freezes_anew_in_each_window(two_link):
    inner = FrozenSensor(joints=["joint1"], onset=0.1)
    scenario, result = _run(two_link, [Intermittent(fault=inner, windows=WINDOWS)])
    readings = []
    for a, b in WINDOWS:
        inside = (result.t >= a) & (result.t < b)
        k = int(np.flatnonzero(inside)[0])  # the first logged sample inside the window
        np.testing.assert_array_equal(result.q_measured[inside, 0], result.q[k, 0])
        np.testing.assert_array_equal(result.v_measured[inside, 0], result.v[k, 0])
        readings.append(result.q[k, 0])
    outside = ~np.any([(result.t >= a) & (result.t < b) for a, b in WINDOWS], axis=0)
    np.testing.assert_array_equal(result.q_measured[outside], result.q[outside])
    assert abs(readings[1] - readings[0]) > 0.01
