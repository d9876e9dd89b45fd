"""DigitalController (pinftc.loop): the sampled-mode controller of method §3, step by step."""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin
import pytest

import pinftc
from pinftc.controllers.base import Controller, Gains
from pinftc.defaults import default_scenario, heuristic_gains
from pinftc.errors import ParameterError
from pinftc.loop import DigitalController


class AccelerationIntegrator(Controller):
    """Test double: τ = 0, ż = ė2 (so z integrates the loop's acceleration estimate)."""

    name: ClassVar[str] = "acc_integrator"
    label: ClassVar[str] = "test double"

    def __init__(self, nominal: pinftc.RobotModel) -> None:
        super().__init__(nominal, Gains())

    @property
    def n_states(self) -> int:
        return self.n

    def torque(self, t, q, v, e1, e2, a_d, z) -> tuple[np.ndarray, Any]:
        return np.zeros(self.n), None

    def state_derivative(self, aux, de2, z) -> np.ndarray:
        return de2


def constant_reference(n: int) -> pinftc.references.SinusoidalReference:
    return pinftc.references.SinusoidalReference(amplitude=np.zeros(n), frequency=np.ones(n))


@pytest.mark.parametrize("tau_f", [0.0, 4e-3])
def test_backward_difference_and_filter_closed_form(two_link, tau_f: float) -> None:
    """v_k = a k T: a_est = 0 at the first call, a after; the filter is a geometric lag."""
    period, a, steps = 1e-3, np.array([2.0, -3.0]), 50
    loop = DigitalController(
        AccelerationIntegrator(two_link), constant_reference(2), period, acceleration_filter=tau_f
    )
    for k in range(steps):
        loop.step(k * period, np.zeros(2), a * k * period)
    b = period / (period + tau_f)
    # a_f,0 = 0 and a_f,k = a (1 - (1 - b)^k); z = T Σ_{k<steps} a_f,k.
    k = np.arange(steps)
    expected = period * np.sum(1.0 - (1.0 - b) ** k) * a
    assert loop.z == pytest.approx(expected, rel=1e-12)
    assert loop.steps == steps


def test_state_is_carried_between_calls_and_reset(panda) -> None:
    scenario = default_scenario(panda, duration=1.0)
    gains = heuristic_gains(scenario.nominal, scenario.reference)
    loop = DigitalController(pinftc.AFTSMC(scenario.nominal, gains), scenario.reference, 1e-3)
    q = panda.configuration(scenario.q0 + 0.01)
    v = np.zeros(panda.nv)
    first = loop.step(0.0, q, v)
    z1 = loop.z.copy()
    second = loop.step(1e-3, q, v)
    fresh = DigitalController(loop.controller, scenario.reference, 1e-3).step(1e-3, q, v)
    assert not np.allclose(z1, loop.controller.initial_state())
    assert not np.allclose(fresh, second)  # same measurements and time, different state
    loop.reset()
    assert loop.steps == 0 and np.array_equal(loop.z, loop.controller.initial_state())
    assert np.array_equal(loop.step(0.0, q, v), first)


def test_matches_the_simulator_sampled_mode(kinova) -> None:
    """A hand-written ZOH + Euler plant driven by DigitalController gives simulate()'s torques.

    Two separate implementations of docs/method.md §3's sampled mode, on an arm with nq != nv
    and a fault acting (onset 0.1 s).
    """
    scenario = default_scenario(kinova, duration=0.3, fault_onset=0.1)
    scenario = dataclasses.replace(
        scenario, mode=pinftc.SampledMode(period=1e-3), integrator="euler", step=1e-3
    )
    gains = heuristic_gains(scenario.nominal, scenario.reference)
    reference_run = pinftc.simulate(scenario, pinftc.AFTSMC(scenario.nominal, gains))
    loop = DigitalController(
        pinftc.AFTSMC(scenario.nominal, gains), scenario.reference, 1e-3,
        torque_limit=scenario.torque_limits(),
    )  # fmt: skip
    faults = scenario.fault_model()
    model, data = kinova.model, kinova.model.createData()
    q, v, h = kinova.configuration(scenario.q0), scenario.v0.copy(), 1e-3
    taus = []
    for k in range(300):
        t = k * h
        tau = loop.step(t, q, v)
        taus.append(tau)
        acc = pin.aba(model, data, q, v, faults.apply(t, q, v, tau))
        q, v = pin.integrate(model, q, v * h), v + h * acc
    assert np.array(taus) == pytest.approx(reference_run.tau[:300], rel=1e-12, abs=1e-12)


def test_tracks_at_1khz_through_a_fault(two_link) -> None:
    """The paper arm with its tuned gains, a 1 kHz loop and a 30 % fault at 1 s."""
    ref = pinftc.references.SinusoidalReference(
        amplitude=[0.5, 0.5], frequency=[2.0, 3.0], offset=[0, 0]
    )
    loop = DigitalController(
        pinftc.AFTSMC(two_link.scaled(0.98), pinftc.AFTSMCGains.tuned()), ref, 1e-3
    )
    faults = pinftc.faults.FaultModel.build(
        two_link, [pinftc.faults.LossOfEffectiveness(onset=1.0, rate=10)]
    )
    data = two_link.model.createData()
    q, v = ref(0.0)[0].copy(), ref(0.0)[1].copy()
    worst = 0.0
    for k in range(3000):
        t = k * 1e-3
        tau = loop.step(t, q, v)
        for j in range(4):  # the plant at 4 kHz, torque held
            s = t + j * 2.5e-4
            acc = pin.aba(two_link.model, data, q, v, faults.apply(s, q, v, tau))
            q, v = q + 2.5e-4 * v, v + 2.5e-4 * acc
        if t > 2.0:
            worst = max(worst, float(np.abs(q - ref(t + 1e-3)[0]).max()))
    assert worst < 1e-4  # measured 1.5e-5 with the current tuned gains


def test_bad_input(two_link) -> None:
    ctrl = pinftc.AFTSMC(two_link)
    ref = constant_reference(2)
    with pytest.raises(ParameterError, match="period must be a finite number > 0"):
        DigitalController(ctrl, ref, 0.0)
    with pytest.raises(ParameterError, match="acceleration_filter"):
        DigitalController(ctrl, ref, 1e-3, acceleration_filter=-1.0)
    with pytest.raises(ParameterError, match="reference"):
        DigitalController(ctrl, constant_reference(3), 1e-3)
    with pytest.raises(ParameterError, match="torque_limit"):
        DigitalController(ctrl, ref, 1e-3, torque_limit=[1.0])
    loop = DigitalController(ctrl, ref, 1e-3)
    with pytest.raises(ParameterError, match="q must be 2 finite numbers"):
        loop.step(0.0, [0.0, np.nan], [0.0, 0.0])
    with pytest.raises(ParameterError, match="v must be 2 finite numbers"):
        loop.step(0.0, [0.0, 0.0], [0.0])


def test_torque_limit_clips(two_link) -> None:
    loop = DigitalController(
        pinftc.AFTSMC(two_link, pinftc.AFTSMCGains.tuned()),
        constant_reference(2),
        1e-3,
        torque_limit=[5.0, 1.0],
    )
    tau = loop.step(0.0, np.array([0.5, 0.5]), np.zeros(2))  # far off: large command
    assert np.abs(tau) == pytest.approx([5.0, 1.0])


class CountingAFTSMC(pinftc.AFTSMC):
    """The AFTSMC, counting calls of internals() (the diagnostics' only extra work)."""

    calls = 0

    def internals(self, aux, de2, z):
        CountingAFTSMC.calls += 1
        return super().internals(aux, de2, z)


def test_diagnostics_equal_the_simulators_and_cost_nothing_when_not_asked(two_link) -> None:
    scenario = dataclasses.replace(
        default_scenario(two_link, duration=0.05, fault_onset=0.02),
        mode=pinftc.SampledMode(period=1e-3), integrator="euler", step=1e-3,
    )  # fmt: skip
    gains = heuristic_gains(scenario.nominal, scenario.reference)
    run = pinftc.simulate(scenario, pinftc.AFTSMC(scenario.nominal, gains))
    quiet = DigitalController(
        CountingAFTSMC(scenario.nominal, gains), scenario.reference, 1e-3,
        torque_limit=scenario.torque_limits(),
    )  # fmt: skip
    loud = DigitalController(
        pinftc.AFTSMC(scenario.nominal, gains), scenario.reference, 1e-3,
        torque_limit=scenario.torque_limits(),
    )  # fmt: skip
    for k in range(50):
        t, q, v = run.t[k], run.q[k], run.v[k]
        tau = quiet.step(t, q, v)
        tau_loud, info = loud.step(t, q, v, diagnostics=True)
        np.testing.assert_array_equal(tau, tau_loud)
        np.testing.assert_allclose(tau, run.tau[k], rtol=1e-12, atol=1e-12)
        for name in ("s", "sigma"):
            np.testing.assert_allclose(info[name], run.internals[name][k], rtol=1e-10, atol=1e-12)
        assert info["rho_hat"] == pytest.approx(run.rho_hat[k], rel=1e-12)
        np.testing.assert_allclose(info["u_sw"], run.u_sw[k], rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(info["e1"], run.e1[k], rtol=0, atol=1e-15)
    assert CountingAFTSMC.calls == 0


def test_warmup_leaves_the_state_alone(two_link) -> None:
    ref = constant_reference(2)
    warm = DigitalController(pinftc.AFTSMC(two_link, pinftc.AFTSMCGains.tuned()), ref, 1e-3)
    cold = DigitalController(pinftc.AFTSMC(two_link, pinftc.AFTSMCGains.tuned()), ref, 1e-3)
    warm.step(0.0, [0.1, 0.2], [0.0, 0.0])
    z, steps = warm.z.copy(), warm.steps
    assert warm.warmup() >= 0.0
    assert warm.steps == steps and np.array_equal(warm.z, z)
    cold.step(0.0, [0.1, 0.2], [0.0, 0.0])
    np.testing.assert_array_equal(warm.step(1e-3, [0.1, 0.2], [0.3, 0.1]),
                                  cold.step(1e-3, [0.1, 0.2], [0.3, 0.1]))  # fmt: skip


def test_measured_dt_closed_form(two_link) -> None:
    """v = a t at irregular times, dt given: a_est = a exactly and z = a (t_last − t_first)."""
    loop = DigitalController(AccelerationIntegrator(two_link), constant_reference(2), 1e-3)
    a = np.array([1.5, -2.0])
    times = np.cumsum(np.r_[0.0, np.random.default_rng(3).uniform(0.5e-3, 2e-3, 40)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a matching dt never warns
        loop.step(times[0], np.zeros(2), a * times[0])
        for k in range(1, times.size):
            loop.step(times[k], np.zeros(2), a * times[k], dt=times[k] - times[k - 1])
    # a_f,0 = 0 (no previous velocity); every later step adds dt_k a.
    np.testing.assert_allclose(loop.z, a * (times[-1] - times[0]), rtol=1e-12)


def test_time_that_does_not_advance_by_one_period(two_link) -> None:
    loop = DigitalController(AccelerationIntegrator(two_link), constant_reference(2), 1e-3)
    loop.step(0.0, np.zeros(2), np.zeros(2))
    with pytest.warns(pinftc.PinftcWarning, match="advanced by 0.002 s .* not one period"):
        loop.step(2e-3, np.zeros(2), np.zeros(2))  # one period skipped
    with pytest.raises(ParameterError, match="t must be later than the previous"):
        loop.step(2e-3, np.zeros(2), np.zeros(2))
    with pytest.raises(ParameterError, match="t must be later than the previous"):
        loop.step(1e-3, np.zeros(2), np.zeros(2))
    with pytest.raises(ParameterError, match="dt must be a finite number > 0"):
        loop.step(3e-3, np.zeros(2), np.zeros(2), dt=0.0)
    with pytest.warns(pinftc.PinftcWarning, match="not dt = 0.0005 s"):
        loop.step(3e-3, np.zeros(2), np.zeros(2), dt=5e-4)
    loop.reset()
    loop.step(0.0, np.zeros(2), np.zeros(2))  # after reset time may start again


def test_joint_angles_for_continuous_joints(kinova) -> None:
    """nv joint angles are mapped with robot.configuration: the same torque as nq coordinates."""
    scenario = default_scenario(kinova, duration=1.0)
    gains = heuristic_gains(scenario.nominal, scenario.reference)
    angles = scenario.q0 + 0.05
    by_angles = DigitalController(pinftc.AFTSMC(scenario.nominal, gains), scenario.reference, 1e-3)
    by_config = DigitalController(pinftc.AFTSMC(scenario.nominal, gains), scenario.reference, 1e-3)
    assert kinova.nq != kinova.nv == angles.size
    np.testing.assert_array_equal(
        by_angles.step(0.0, angles, np.zeros(6)),
        by_config.step(0.0, kinova.configuration(angles), np.zeros(6)),
    )
    with pytest.raises(ParameterError, match=r"q must be 9 finite numbers \(or 6 joint angles\)"):
        by_angles.step(1e-3, np.zeros(5), np.zeros(6))


def _sampled_aftsmc_by_hand(scenario: pinftc.Scenario, gains: Any) -> dict[str, np.ndarray]:
    """A hand-written ZOH + forward-Euler plant (step = T_c, with τ_d, no friction) driven by
    DigitalController."""
    assert scenario.friction is None
    loop = DigitalController(
        pinftc.AFTSMC(scenario.nominal, gains), scenario.reference, scenario.step,
        torque_limit=scenario.torque_limits(),
    )  # fmt: skip
    faults = scenario.fault_model()
    robot = scenario.robot
    model, data = robot.model, robot.model.createData()
    q, v, h = robot.configuration(scenario.q0), scenario.v0.copy(), scenario.step
    limit = scenario.torque_limits()
    rows: dict[str, list[np.ndarray]] = {"tau": [], "sent": [], "u_sw": [], "rho_hat": []}
    for k in range(int(round(scenario.duration / h))):
        t = k * h
        tau, info = loop.step(t, q, v, diagnostics=True)
        np.testing.assert_array_equal(tau, np.clip(info["tau_unclipped"], -limit, limit))
        for name, value in (("tau", info["tau_unclipped"]), ("sent", tau),
                            ("u_sw", info["u_sw"]), ("rho_hat", info["rho_hat"])):  # fmt: skip
            rows[name].append(np.array(value, dtype=float))
        total = faults.apply(t, q, v, tau) + scenario.disturbance(t, q, v)
        acc = pin.aba(model, data, q, v, total)
        q, v = q + h * v, v + h * acc
    return {name: np.array(values) for name, values in rows.items()}


def test_anti_windup_matches_the_simulator_sampled_mode_while_saturating(two_link) -> None:
    """DigitalController's anti-windup (S27) against simulate()'s sampled mode, saturating.

    The paper arm at limits [300, 60] N m (clipped in about half the samples: the initial
    transient and the abrupt 30 % fault at 0.5 s), heuristic AFTSMC gains, 1 kHz. The
    hand-written ZOH + Euler plant driven by the DigitalController and simulate()'s sampled
    mode (Euler, step = T_c) are two implementations of the same discrete system, so the
    commanded torques, u_sw and ρ̂ agree to round-off, clipped samples included, with and
    without anti-windup. And the comparison is not vacuous: conditional integration leaves
    every sample before the first clip unchanged and then holds u_sw (and ρ̂) where the
    paper's law winds them up.
    """
    scenario = dataclasses.replace(
        pinftc.paper_scenario(),
        duration=1.0,
        faults=(pinftc.faults.LossOfEffectiveness(onset=0.5, rate=math.inf, kappa=0.3),),
        saturation=[300.0, 60.0],
        mode=pinftc.SampledMode(period=1e-3),
        integrator="euler",
        step=1e-3,
    )
    n = 1000
    by_hand = {}
    for mode in ("none", "conditional"):
        gains = dataclasses.replace(
            heuristic_gains(scenario.nominal, scenario.reference), anti_windup=mode
        )
        run = pinftc.simulate(scenario, "aftsmc", gains=gains)
        duty = float(np.mean(run.saturated.any(axis=1)))
        assert 0.2 < duty < 0.8, duty  # clips, and not always
        hand = by_hand[mode] = _sampled_aftsmc_by_hand(scenario, gains)
        scale = np.abs(run.tau[:n]).max(axis=0)
        assert np.all(np.abs(hand["tau"] - run.tau[:n]) <= 1e-10 * scale)
        np.testing.assert_allclose(hand["u_sw"], run.u_sw[:n], rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(hand["rho_hat"][:, 0], run.rho_hat[:n], rtol=1e-10, atol=1e-12)
        np.testing.assert_array_equal(run.saturated[:n], hand["sent"] != hand["tau"])
    clipped = np.flatnonzero(np.any(by_hand["none"]["sent"] != by_hand["none"]["tau"], axis=1))
    first = int(clipped[0])
    for name in ("tau", "u_sw", "rho_hat"):  # the state at k is from before step k's clip
        np.testing.assert_array_equal(
            by_hand["none"][name][: first + 1], by_hand["conditional"][name][: first + 1]
        )
    assert np.abs(by_hand["conditional"]["u_sw"]).max() < np.abs(by_hand["none"]["u_sw"]).max()
    assert by_hand["conditional"]["rho_hat"].max() < by_hand["none"]["rho_hat"].max()
