"""Saturation-aware AFTSMC: conditional integration (S27), docs/method.md.

Expectations stated up front:

* without clipping the option changes nothing: bit-identical runs (both on the generic path);
* on the paper arm with the grid-search gains (the earlier ``AFTSMCGains.tuned()``,
  benchmarks/aftsmc_gain_search.py) and effort limits of 300/100 N m (the set asks
  for 1482 N m at t = 0) the paper's law winds up: u_sw and ρ̂ integrate while the command is
  clipped, the arm never leaves the limits and ends far off; with conditional integration
  the clip ends within 2 s and tracking recovers to < 1e-4 rad (the check says this
  scenario is feasible: 75 N m of margin);
* on xarm7 at its mid-limit posture with a fault on joint 1 (issue 10), anti-windup limits
  ρ̂ growth but does not cure the failure: it is an input mismatch in a nearly singular
  joint pair, which the default home posture avoids (tests/test_defaults.py).
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest

import pinftc
from pinftc.controllers.aftsmc import AFTSMC, AFTSMCGains
from pinftc.defaults import angle_limits, default_reference, default_scenario, heuristic_gains
from pinftc.errors import GainError, PinftcWarning


def _grid_gains() -> AFTSMCGains:
    """The grid search's winner (benchmarks/aftsmc_gain_search.py), the numbers below are its."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PinftcWarning)  # the paper's λ = 0.9
        return dataclasses.replace(
            AFTSMCGains.paper(), alpha=7.07107, beta=5.0, c1=100.0, c2=0.3, epsilon=42.4264
        )


def _gains(base: AFTSMCGains, mode: str) -> AFTSMCGains:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PinftcWarning)  # the paper's λ = 0.9
        return dataclasses.replace(base, anti_windup=mode)


def test_conditional_integration_is_the_stated_formula(two_link, rng):
    """u̇_sw,i = 0 where clipped and sign(u̇_sw,i) sign(τ_i) > 0; ρ̂̇ = ‖s_unclipped‖/ι_a − l ρ̂."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PinftcWarning)  # the paper's λ = 0.9
        base = dataclasses.replace(AFTSMCGains.paper(), iota_a=2.0, leakage=0.3)
    gains = _gains(base, "conditional")
    ctrl = AFTSMC(two_link, gains)
    assert ctrl.saturation_aware and not AFTSMC(two_link).saturation_aware
    for _ in range(50):
        w, sigma, de2 = rng.normal(size=(3, 2))
        z = np.concatenate((rng.normal(size=2), [abs(rng.normal())]))
        tau = rng.normal(size=2) * 100
        clipped = rng.random(2) < 0.5
        zdot = ctrl.state_derivative((w, sigma), de2, z)
        out = ctrl.saturation_feedback(zdot, (w, sigma), de2, z, tau, clipped)
        s = de2 + w
        for i in range(2):
            pushes = clipped[i] and np.sign(zdot[i]) * np.sign(tau[i]) > 0
            assert out[i] == (0.0 if pushes else zdot[i])
        free = np.where(clipped, 0.0, s)
        assert out[2] == pytest.approx(np.linalg.norm(free) / 2.0 - 0.3 * z[2], rel=1e-14)
    with pytest.raises(GainError, match="anti_windup must be one of none, conditional"):
        AFTSMCGains(anti_windup="back")


@pytest.mark.parametrize("saturation", [None, "urdf"])
def test_without_clipping_the_option_changes_nothing(saturation):
    """The grid-search gains on the paper arm peak at 1482 N m < 1500: nothing is ever clipped."""
    scenario = dataclasses.replace(pinftc.paper_scenario(duration=1.0), saturation=saturation)
    runs = {}
    for mode in ("none", "conditional"):
        ctrl = AFTSMC(scenario.nominal, _gains(_grid_gains(), mode))
        runs[mode] = pinftc.simulate(scenario, ctrl, compiled=False)
    assert not runs["none"].saturated.any()
    for name in ("q", "v", "tau", "tau_applied", "controller_state", "e1", "e2"):
        np.testing.assert_array_equal(
            getattr(runs["none"], name), getattr(runs["conditional"], name)
        )


def test_conditional_integration_recovers_where_the_paper_law_winds_up():
    scenario = dataclasses.replace(pinftc.paper_scenario(duration=4.0), saturation=[300.0, 100.0])
    assert pinftc.feasibility(scenario).feasible
    out = {}
    for mode in ("none", "conditional"):
        ctrl = AFTSMC(scenario.nominal, _gains(_grid_gains(), mode))
        out[mode] = pinftc.simulate(scenario, ctrl, compiled=False)
    wound, aware = out["none"], out["conditional"]
    # The paper's law: still clipped at the end, metres of error, ρ̂ in the thousands.
    assert wound.saturated[-1].any()
    assert np.abs(wound.e1[-1]).max() > 1.0
    assert wound.rho_hat[-1] > 1000.0
    # Conditional integration: the clip ends before 2 s; after it the error stays below
    # 0.02 rad (peak overshoot, measured 0.0133) and ends below 1e-4 rad (measured 1.6e-6).
    clipped = aware.saturated.any(axis=1)
    last_clip = aware.t[np.flatnonzero(clipped)[-1]]
    assert last_clip < 2.0
    after = aware.t > last_clip
    assert np.abs(aware.e1[after]).max() < 0.02
    assert np.abs(aware.e1[-1]).max() < 1e-4
    assert aware.rho_hat[-1] < 0.25 * wound.rho_hat[-1]  # measured 198 vs 1195
    assert np.abs(aware.u_sw).max() < 0.2 * np.abs(wound.u_sw).max()  # 54 vs 499 rad/s²


def test_xarm7_joint1_fault_at_mid_limits_is_not_a_windup_problem():
    arm = pinftc.load_robot("xarm7")
    lower, upper = angle_limits(arm)
    bounded = np.isfinite(lower) & np.isfinite(upper) & (upper - lower <= 2 * math.pi)
    mid = np.where(bounded, 0.5 * (lower + upper), 0.0)  # joint 2 at 0.018 rad: axes 1, 3 aligned
    base = default_scenario(arm, fault_joints=["joint1"], duration=4.0, fault_onset=1.0)
    reference = default_reference(arm, home=mid)
    qd0, vd0, _ = reference(0.0)
    scenario = dataclasses.replace(base, reference=reference, q0=qd0, v0=vd0)
    assert pinftc.feasibility(scenario).feasible  # the torque is there: 50 % margin
    gains = heuristic_gains(scenario.nominal, scenario.reference)
    out = {}
    for mode in ("none", "conditional"):
        ctrl = AFTSMC(scenario.nominal, dataclasses.replace(gains, anti_windup=mode))
        out[mode] = pinftc.simulate(scenario, ctrl, compiled=False)
    post = out["none"].t >= 1.0
    for result in out.values():
        assert result.saturated.any()
        assert np.abs(result.e1[post]).max() > 0.1  # measured 0.97 and 1.03 rad
    assert out["conditional"].rho_hat[-1] < out["none"].rho_hat[-1]  # measured 313 vs 381


def test_the_sign_test_takes_the_mass_matrix_as_diagonal_on_a_coupled_arm(two_link):
    """(S27) as implemented compares sign(u̇_sw,i) with sign(τ_i) (M̂ diagonal, documented).

    The two-link arm (point masses m = (10, 1) kg at r = (1, 1) m) at q = 0 has the closed-form
    M = [[(m1 + m2) r1² + m2 r2² + 2 m2 r1 r2, m2 r2² + m2 r1 r2], [·, m2 r2²]]
    = [[14, 2], [2, 1]] kg m², strongly coupled. With u̇_sw = [1, −10] and τ = [200, −50],
    both clipped, the diagonal test freezes both joints; the torque-level rate
    M u̇_sw = [−6, −8] says only joint 2's integrator pushes its torque further into the
    limit (joint 1's torque is being driven back by joint 2's integrator).
    """
    import pinocchio as pin

    q = np.zeros(2)
    mass = pin.crba(two_link.model, two_link.model.createData(), q)
    mass = np.triu(mass) + np.triu(mass, 1).T
    np.testing.assert_allclose(mass, [[14.0, 2.0], [2.0, 1.0]], rtol=1e-12)
    ctrl = AFTSMC(two_link, _gains(AFTSMCGains.paper(), "conditional"))
    w = de2 = np.zeros(2)
    z = np.array([0.0, 0.0, 1.0])
    zdot = np.array([1.0, -10.0, 0.5])
    tau = np.array([200.0, -50.0])
    out = ctrl.saturation_feedback(zdot, (w, np.zeros(2)), de2, z, tau, np.array([True, True]))
    np.testing.assert_array_equal(out[:2], [0.0, 0.0])  # diagonal test: both frozen
    torque_rate = mass @ zdot[:2]
    np.testing.assert_allclose(torque_rate, [-6.0, -8.0], rtol=1e-12)
    assert list(np.sign(torque_rate) * np.sign(tau) > 0) == [False, True]  # torque level: joint 2
    # One joint clipped: only its own sign pair matters under the diagonal test.
    only_1 = ctrl.saturation_feedback(zdot, (w, np.zeros(2)), de2, z, tau, np.array([True, False]))
    np.testing.assert_array_equal(only_1[:2], [0.0, -10.0])
