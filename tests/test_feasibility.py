"""The torque-feasibility check of (S26), docs/method.md, against hand-computed answers.

The two-link arm held still (q_d ≡ 0, both links horizontal) needs exactly its gravity
torque, which has the closed form (paper eq. 30) G = [r1 (m1 + m2) g + r2 m2 g, r2 m2 g]
= [117.6, 9.8] N m with r = 1 m, m = (10, 1) kg, g = 9.8 m/s².
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest
from _truths import exact_model_scenario

import pinftc
from pinftc.faults import Bias, Float, HardOver, LockInPlace, LossOfEffectiveness

G = np.array([11 * 9.8 + 9.8, 9.8])  # [N m]
LIMITS = np.array([150.0, 20.0])  # [N m]
HOLD = pinftc.references.SinusoidalReference(
    amplitude=[0.0, 0.0], frequency=[1.0, 1.0], offset=[0.0, 0.0]
)


def _scenario(two_link, faults, *, saturation=LIMITS, disturbance=None, duration=2.0):
    return exact_model_scenario(
        two_link,
        HOLD,
        q0=np.zeros(2),
        v0=np.zeros(2),
        duration=duration,
        step=1e-3,
        faults=tuple(faults),
        saturation=saturation,
        disturbance=disturbance,
    )


def test_healthy_margin_is_the_limit_minus_gravity(two_link):
    check = pinftc.feasibility(_scenario(two_link, []))
    assert check.feasible
    np.testing.assert_allclose(check.required, np.broadcast_to(G, check.required.shape), atol=1e-9)
    np.testing.assert_allclose(check.margin, LIMITS - G, rtol=1e-12)
    np.testing.assert_allclose(check.margin_percent, 100 * (LIMITS - G) / LIMITS, rtol=1e-12)


@pytest.mark.parametrize(
    ("faults", "disturbance", "joint", "expected"),
    [
        # (1 − κ) τ̄ − |G| on joint 1
        ([LossOfEffectiveness(joints=[0], onset=1.0, rate=math.inf, kappa=0.3)], None, 0,
         0.7 * 150 - G[0]),
        ([LossOfEffectiveness(joints=[0], onset=1.0, rate=math.inf, kappa=0.2)], None, 0,
         0.8 * 150 - G[0]),
        # ... − max|τ_d|
        ([LossOfEffectiveness(joints=[0], onset=1.0, rate=math.inf, kappa=0.2)],
         pinftc.disturbances.SinusoidalDisturbance(amplitude=[2.0, 4.0], frequency=math.pi), 0,
         0.8 * 150 - G[0] - 2.0),
        # bias: (1 − κ) τ̄ − |G − b|
        ([LossOfEffectiveness(joints=[0], onset=1.0, rate=math.inf, kappa=0.3),
          Bias(joints=[0], onset=1.0, rate=math.inf, bias=10.0)], None, 0,
         0.7 * 150 - abs(G[0] - 10.0)),
        ([Float(joints=[1], onset=1.0)], None, 1, -G[1]),  # nothing holds the link up
        ([LockInPlace(joints=[1], onset=1.0)], None, 1, 0.0),  # holds exactly G (static)
        ([HardOver(joints=[1], onset=1.0)], None, 1, -abs(20.0 - G[1])),  # +τ̄: sign of G
        ([HardOver(joints=[1], onset=1.0, sign=-1)], None, 1, -abs(-20.0 - G[1])),
    ],
)  # fmt: skip
def test_faulty_margins_match_the_closed_form(two_link, faults, disturbance, joint, expected):
    check = pinftc.feasibility(_scenario(two_link, faults, disturbance=disturbance))
    assert check.margin[joint] == pytest.approx(expected, abs=1e-9)
    assert check.feasible is bool(check.margin.min() >= 0)
    assert check.feasible is bool(expected >= 0)
    if expected < 0:
        assert check.worst_joint == two_link.joint_names[joint]
        assert check.worst_at >= 1.0  # only after the onset
        assert check.worst_margin_percent == pytest.approx(100 * expected / LIMITS[joint])
        assert "INFEASIBLE" in check.summary()


def test_ramp_uses_the_fault_evolution(two_link):
    """With ι = 1 the loss builds as ω(t): the margin is (1 − 0.3 ω(t)) τ̄ − G at every t."""
    fault = LossOfEffectiveness(joints=[0], onset=1.0, rate=1.0, kappa=0.3)
    check = pinftc.feasibility(_scenario(two_link, [fault], duration=3.0))
    omega = np.where(check.t >= 1.0, -np.expm1(-(check.t - 1.0)), 0.0)
    np.testing.assert_allclose(check.margins[:, 0], (1 - 0.3 * omega) * 150 - G[0], atol=1e-9)
    # infeasible once (1 - 0.3 ω) 150 < 117.6, i.e. ω > 0.72: t > 1 + ln(1/0.28) = 2.27 s
    assert not check.feasible and check.worst_at == pytest.approx(3.0)
    first_negative = check.t[np.flatnonzero(check.margins[:, 0] < 0)[0]]
    assert first_negative == pytest.approx(1.0 + math.log(1 / (1 - (150 - G[0]) / 45)), abs=2e-3)


def test_without_saturation_only_overriding_faults_can_be_infeasible(two_link):
    loe = LossOfEffectiveness(joints=None, onset=1.0, rate=math.inf, kappa=0.9)
    assert pinftc.feasibility(_scenario(two_link, [loe], saturation=None)).feasible
    float_fault = Float(joints=[1], onset=1.0)
    check = pinftc.feasibility(_scenario(two_link, [float_fault], saturation=None))
    assert not check.feasible and check.margin[1] == pytest.approx(-G[1])


def test_an_infeasible_run_says_so(two_link, tmp_path):
    """A run that fails where the check said infeasible: the result and its file carry it."""
    fault = LossOfEffectiveness(joints=[0], onset=0.5, rate=math.inf, kappa=0.3)
    scenario = _scenario(two_link, [fault], duration=1.5)
    result = pinftc.simulate(scenario, "ctc", gains={"kp": 100.0, "kd": 20.0})
    assert result.feasibility["feasible"] is False
    assert result.feasibility["worst_joint"] == "joint1"
    assert result.feasibility["worst_margin"] == pytest.approx(0.7 * 150 - G[0])
    assert np.abs(result.e1[-1, 0]) > 0.1  # the arm falls: no controller can hold it
    result.save(tmp_path / "r")
    assert pinftc.Result.load(tmp_path / "r").feasibility == result.feasibility


def test_pinftc_run_prints_the_check_and_saves_it(tmp_path, capsys):
    """The feasibility line of ``pinftc run`` and the saved result metadata (S26)."""
    import json

    from pinftc.cli import main

    text = """
    duration = 0.5
    saturation = [150.0, 20.0]
    [robot]
    name = "two_link"
    [reference]
    kind = "sinusoid"
    amplitude = [0.0, 0.0]
    frequency = [1.0, 1.0]
    offset = [0.0, 0.0]
    [[faults]]
    kind = "loss_of_effectiveness"
    joints = ["joint1"]
    onset = 0.2
    rate = "inf"
    kappa = 0.3
    [controllers.ctc]
    gains = { kp = 100.0, kd = 20.0 }
    """
    path = tmp_path / "hold.toml"
    path.write_text("\n".join(line.strip() for line in text.splitlines()) + "\n")
    out = tmp_path / "run"
    # the run ends degraded (exit 3, issue 9): this test is about the printed check
    assert main(["run", str(path), "--out", str(out), "--no-html", "-q", "--no-fail"]) == 0
    printed = capsys.readouterr().out
    assert "feasibility (S26): INFEASIBLE on joint 'joint1'" in printed
    assert "12.6 N m short" in printed  # 0.7 x 150 - 117.6 N m
    meta = json.loads((out / "runs" / "ctc.json").read_text())
    assert meta["feasibility"]["feasible"] is False
    assert meta["feasibility"]["worst_margin"] == pytest.approx(0.7 * 150 - G[0])


def test_a_fault_it_cannot_evaluate_is_reported_not_checked(two_link):
    """A Python-function fault or a bias given as a function: feasible is None, with why."""
    from pinftc.faults import CustomFault

    # Both would make joint 1 infeasible: |G_1 − (−100)| = 217.6 > 150 N m.
    custom = CustomFault(
        joints=[0],
        onset=1.0,
        rate=math.inf,
        function=lambda t, q, v, tau: -100.0 + 0 * tau,
        label="brake",
    )
    function_bias = Bias(joints=[0], onset=1.0, rate=math.inf, bias=lambda t: -100.0)
    for fault in (custom, function_bias):
        check = pinftc.feasibility(_scenario(two_link, [fault]))
        assert check.feasible is None and not check.checked
        assert len(check.unchecked) == 1 and "not known in advance" in check.unchecked[0]
        assert check.summary().startswith("feasibility (S26): not checked: ")
        data = check.to_dict()
        assert data["feasible"] is None and data["checked"] is False
        assert data["unchecked"] == list(check.unchecked)
    assert "'brake'" in pinftc.feasibility(_scenario(two_link, [custom])).unchecked[0]
    # Fully evaluated: a plain bool and checked.
    plain = pinftc.feasibility(
        _scenario(two_link, [Bias(joints=[0], onset=1.0, rate=math.inf, bias=-100.0)])
    )
    assert plain.feasible is False and plain.checked and plain.unchecked == ()
    # A joint the unknown fault does not touch that is infeasible anyway stays False:
    # joint 2 locked at 0 N m (float) needs G_2 = 9.8 N m.
    mixed = pinftc.feasibility(_scenario(two_link, [custom, Float(joints=[1], onset=1.0)]))
    assert mixed.feasible is False and not mixed.checked
    assert mixed.margin[1] == pytest.approx(-G[1])
    # A custom fault whose onset lies after the run is not part of it: checked.
    late = pinftc.feasibility(_scenario(two_link, [dataclasses.replace(custom, onset=5.0)]))
    assert late.checked and late.feasible is True


def test_not_checked_reaches_the_result_and_the_run_line(two_link, tmp_path):
    from pinftc.faults import CustomFault

    fault = CustomFault(joints=[0], onset=0.1, rate=math.inf, function=lambda t, q, v, tau: 0 * tau)
    result = pinftc.simulate(
        _scenario(two_link, [fault], duration=0.2), "ctc", gains={"kp": 100.0, "kd": 20.0}
    )
    assert result.feasibility["feasible"] is None
    assert result.feasibility["summary"].startswith("feasibility (S26): not checked: custom")
    result.save(tmp_path / "r")
    assert pinftc.Result.load(tmp_path / "r").feasibility["checked"] is False


def test_intermittent_lock_holds_the_torque_needed_at_each_window_start(two_link):
    """μ_2(t) = −|τ_req,2(t) − τ_req,2(t_a)| with t_a the start of t's own window (S23, S26)."""
    from pinftc.faults import Intermittent

    swing = pinftc.references.SinusoidalReference(
        amplitude=[0.0, 0.5], frequency=[1.0, 1.0], offset=[0.0, 0.0]
    )
    windows = [(0.3, 0.6), (1.2, 1.5)]
    lock = Intermittent(fault=LockInPlace(joints=[1], onset=0.1), windows=windows)
    scenario = exact_model_scenario(
        two_link, swing, q0=np.zeros(2), v0=np.zeros(2), duration=2.0, step=1e-3,
        faults=(lock,), saturation=LIMITS,
    )  # fmt: skip
    check = pinftc.feasibility(scenario)
    t, req = check.t, check.required
    held = []
    for a, b in windows:
        k0 = int(np.flatnonzero(t == a)[0])  # the window start is a sample of the check
        inside = (t >= a) & (t < b)
        np.testing.assert_allclose(
            check.margins[inside, 1], -np.abs(req[inside, 1] - req[k0, 1]), rtol=0, atol=1e-12
        )
        held.append(req[k0, 1])
    assert abs(held[1] - held[0]) > 1.0  # the two windows need different torques
    outside = ~np.any([(t >= a) & (t < b) for a, b in windows], axis=0)
    np.testing.assert_allclose(
        check.margins[outside, 1], LIMITS[1] - np.abs(req[outside, 1]), rtol=1e-12
    )


def test_drift_margin_is_the_limit_minus_gravity_less_the_clipped_ramp(two_link):
    """Drift b(t) = clip(r (t − T), −cap, cap) on joint 1: μ = τ̄ − |G − b(t)| (S23, S26)."""
    from pinftc.faults import Drift

    fault = Drift(joints=[0], onset=0.5, slope=-20.0, cap=25.0)
    check = pinftc.feasibility(_scenario(two_link, [fault], duration=2.0))
    b = np.where(check.t >= 0.5, np.clip(-20.0 * (check.t - 0.5), -25.0, 25.0), 0.0)
    np.testing.assert_allclose(check.margins[:, 0], LIMITS[0] - np.abs(G[0] - b), atol=1e-9)
    assert check.margin[0] == pytest.approx(150 - (G[0] + 25.0), abs=1e-9)  # 7.4 N m left
    assert check.feasible


def test_a_user_disturbance_is_bounded_by_its_sampled_maximum(two_link):
    """Other disturbances: max |τ_d| over the samples, called with each sample's (t, q, q̇)."""
    seen = []

    def push(t, q, v):
        seen.append((t, np.array(q), np.array(v)))
        return np.array([5.0 * math.sin(2.0 * t), 0.0])

    dist = pinftc.disturbances.CallableDisturbance(push, label="push")
    check = pinftc.feasibility(_scenario(two_link, [], disturbance=dist))
    assert len(seen) == check.t.size and all(np.all(q == 0) and np.all(v == 0) for _, q, v in seen)
    bound = np.max(np.abs(5.0 * np.sin(2.0 * check.t)))
    np.testing.assert_allclose(check.margin, LIMITS - G - [bound, 0.0], atol=1e-9)


def test_friction_adds_its_torque_along_the_reference(two_link):
    """τ_req gains F(q̇_d) = F_v q̇_d + F_c tanh(q̇_d / v_s) at every sample (S1, S26);
    a Friction subclass is called one sample at a time."""
    moving = pinftc.references.SinusoidalReference(amplitude=[0.5, 0.3], frequency=[2.0, 3.0])
    base = exact_model_scenario(
        two_link, moving, q0=np.zeros(2), v0=np.zeros(2), duration=1.0, step=1e-3,
        saturation=LIMITS,
    )  # fmt: skip
    friction = pinftc.disturbances.Friction(
        viscous=[2.0, 1.0], coulomb=[3.0, 0.5], smoothing_velocity=0.05
    )

    class PerSample(pinftc.disturbances.Friction):
        def __call__(self, v):
            if np.shape(v) != (2,):
                raise AssertionError("called with the whole grid")
            return super().__call__(v)

    plain = pinftc.feasibility(base)
    _, vd, _ = moving.sample(plain.t)
    expected = np.array([2.0, 1.0]) * vd + np.array([3.0, 0.5]) * np.tanh(vd / 0.05)
    for model in (friction, PerSample([2.0, 1.0], [3.0, 0.5], 0.05)):
        check = pinftc.feasibility(dataclasses.replace(base, friction=model))
        np.testing.assert_allclose(check.required - plain.required, expected, atol=1e-9)


def test_a_fast_ramp_long_before_its_onset_raises_no_overflow(two_link):
    """ω(t) is only evaluated after the onset: e^(ι (T − t)) would overflow before it."""
    fault = LossOfEffectiveness(joints=[0], onset=5.0, rate=200.0, kappa=0.2)
    check = pinftc.feasibility(_scenario(two_link, [fault], duration=6.0))  # warnings: errors
    omega = np.where(check.t >= 5.0, -np.expm1(-200.0 * np.maximum(check.t - 5.0, 0.0)), 0.0)
    np.testing.assert_allclose(check.margins[:, 0], (1 - 0.2 * omega) * 150 - G[0], atol=1e-9)


def _swing(amplitude=0.5):
    return pinftc.references.SinusoidalReference(
        amplitude=[0.3, amplitude], frequency=[1.0, 2.0], offset=[0.1, -0.2]
    )


def _swing_scenario(two_link, reference, onset):
    fault = LossOfEffectiveness(joints=[1], onset=onset, rate=5.0, kappa=0.4)
    return exact_model_scenario(
        two_link, reference, q0=np.zeros(2), v0=np.zeros(2), duration=2.0, step=1e-3,
        faults=(fault,), saturation=LIMITS,
    )  # fmt: skip


def _counting_inverse_dynamics(monkeypatch):
    calls = []
    original = pinftc.RobotModel.inverse_dynamics

    def counted(self, qd, vd, ad):
        calls.append(len(qd))
        return original(self, qd, vd, ad)

    monkeypatch.setattr(pinftc.RobotModel, "inverse_dynamics", counted)
    return calls


def test_shared_reference_torques_give_the_same_check(two_link, monkeypatch):
    """A batch's shared grid torques change no number, also with onsets off the grid."""
    from pinftc.feasibility import ReferenceTorques

    onsets = [0.5, 0.12345, 1.0 + 1e-9, 1.7]  # on the 1 ms grid, off it, just off it, on it
    alone = [pinftc.feasibility(_swing_scenario(two_link, _swing(), T)) for T in onsets]
    calls = _counting_inverse_dynamics(monkeypatch)
    shared = ReferenceTorques()
    # Equal references built anew each time, as a campaign's scenarios have them.
    batch = [pinftc.feasibility(_swing_scenario(two_link, _swing(), T), shared) for T in onsets]
    assert calls[0] == 2001  # the grid once; then only the onsets off it, one sample each
    assert calls[1:] == [1, 1]
    for one, other, onset in zip(alone, batch, onsets, strict=True):
        for name in ("t", "required", "margins"):
            np.testing.assert_array_equal(getattr(one, name), getattr(other, name))
        assert one.to_dict() == other.to_dict()
        assert onset in other.t and np.all(np.diff(other.t) > 0)
    # Independent truth at an onset off the grid: Pinocchio's RNEA at that one time.
    k = int(np.flatnonzero(batch[1].t == 0.12345)[0])
    qd, vd, ad = _swing()(0.12345)
    expected = pin.rnea(two_link.model, two_link.model.createData(), qd, vd, ad)
    np.testing.assert_allclose(batch[1].required[k], expected, rtol=1e-14, atol=1e-12)


def test_reference_torques_are_not_shared_between_different_references(two_link, monkeypatch):
    from pinftc.feasibility import ReferenceTorques

    calls = _counting_inverse_dynamics(monkeypatch)
    shared = ReferenceTorques()
    first = pinftc.feasibility(_swing_scenario(two_link, _swing(0.5), 0.5), shared)
    other = pinftc.feasibility(_swing_scenario(two_link, _swing(0.6), 0.5), shared)
    assert calls == [2001, 2001]
    assert not np.array_equal(first.required, other.required)
    # A callable's description names only its label: two callables are never shared.
    callables = [
        pinftc.references.CallableReference(function=lambda t, a=a: _swing(a)(t), n=2)
        for a in (0.5, 0.6)
    ]
    checks = [pinftc.feasibility(_swing_scenario(two_link, r, 0.5), shared) for r in callables]
    assert calls == [2001] * 4
    np.testing.assert_array_equal(checks[0].required, first.required)
    np.testing.assert_array_equal(checks[1].required, other.required)


@pytest.mark.parametrize("which", ["onset after the end", "every window before the onset"])
def test_an_overriding_fault_never_active_in_the_run_leaves_the_healthy_margins(two_link, which):
    from pinftc.faults import Intermittent

    if which == "onset after the end":
        fault = LockInPlace(joints=[0], onset=5.0)
    else:
        fault = Intermittent(fault=HardOver(joints=[0], onset=1.5), windows=[(0.2, 0.4)])
    check = pinftc.feasibility(_scenario(two_link, [fault]))
    healthy = pinftc.feasibility(_scenario(two_link, []))
    np.testing.assert_array_equal(check.margins, healthy.margins)
    assert check.feasible is True
