"""Computed torque (S21) with the exact model: the whole simulator against an analytic ODE.

With nominal = plant, no fault, no disturbance and no friction, the closed-loop error obeys
ë1 + K_d ė1 + K_p e1 = 0 exactly (S21), per joint. Its solution from e1(0), ė1(0) is
written out in tests/_truths.py; the simulated e1(t) must match it to the integrator's
accuracy, and the global error must shrink with the step at the integrator's order
(docs/method.md §7).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _truths import DE0, E0, KD, KP, PAPER_REF, analytic_error, closed_form, exact_scenario

import pinftc
from pinftc.controllers import ComputedTorque, ComputedTorqueGains
from pinftc.errors import GainError


def max_error(
    robot, integrator, step, duration=1.0, reference=PAPER_REF, e0=E0, de0=DE0, kp=KP, kd=KD
):
    scenario = exact_scenario(
        robot, reference, e0, de0, step=step, integrator=integrator, duration=duration
    )
    result = pinftc.simulate(scenario, ComputedTorque(robot, ComputedTorqueGains(kp=kp, kd=kd)))
    assert result.status == "completed"
    assert result.t.size == round(duration / step) + 1
    np.testing.assert_allclose(result.t, np.arange(result.t.size) * step, atol=1e-12)
    expected = analytic_error(result.t, e0, de0, kp, kd)
    return float(np.max(np.abs(result.e1 - expected)))


def test_rk4_follows_the_analytic_error(two_link):
    assert max_error(two_link, "rk4", 1e-3) < 1e-10  # measured 2e-11


def test_bs3_follows_the_analytic_error(two_link):
    # BS3 global error ~ C h³: measured 1.0e-8 at h = 1e-3
    assert max_error(two_link, "bs3", 1e-3) < 3e-8


def test_euler_follows_the_analytic_error(two_link):
    assert max_error(two_link, "euler", 1e-4) < 3e-4  # measured 1.25e-4


@pytest.mark.parametrize(
    ("integrator", "order", "step"), [("euler", 1, 2e-3), ("bs3", 3, 2e-2), ("rk4", 4, 4e-2)]
)
def test_global_error_converges_at_the_integrators_order(two_link, integrator, order, step):
    coarse = max_error(two_link, integrator, step)
    fine = max_error(two_link, integrator, step / 2)
    observed = math.log2(coarse / fine)
    assert observed == pytest.approx(order, abs=0.25), (coarse, fine)


def test_panda_follows_the_analytic_error(panda):
    n = panda.nv
    mid = 0.5 * (panda.lower_position_limit + panda.upper_position_limit)
    ref = pinftc.references.SinusoidalReference(
        amplitude=np.full(n, 0.3), frequency=np.linspace(1.0, 2.5, n), offset=mid
    )
    kp, kd = np.full(n, 50.0), np.full(n, 15.0)
    e0 = np.linspace(-0.1, 0.1, n)
    de0 = np.linspace(0.2, -0.2, n)
    assert max_error(panda, "rk4", 2e-3, 0.5, ref, e0, de0, kp, kd) < 1e-8


def test_kinova_continuous_joints_follow_the_analytic_error(kinova):
    """nq = 9 != nv = 6: e1 = difference(q_d, q), q moved with pinocchio.integrate (S4)."""
    n = kinova.nv
    ref = pinftc.references.SinusoidalReference(
        amplitude=np.full(n, 0.4), frequency=np.linspace(1.0, 2.0, n), offset=np.full(n, 3.0)
    )  # crosses ±π on the continuous joints: the angle wraps, the error must not
    kp, kd = np.full(n, 60.0), np.full(n, 18.0)
    e0 = np.linspace(-0.1, 0.15, n)
    de0 = np.full(n, 0.1)
    assert max_error(kinova, "rk4", 2e-3, 0.5, ref, e0, de0, kp, kd) < 1e-8


def test_ctc_torque_is_rnea_of_the_pd_acceleration(two_link):
    """(S21) τ = M̂(q̈_d − K_d e2 − K_p e1) + Ĉq̇ + Ĝ, checked with the closed form of method §7."""
    nominal = two_link.scaled(0.98)
    ctrl = ComputedTorque(nominal, ComputedTorqueGains(kp=KP, kd=KD))
    q, v = np.array([0.2, 1.1]), np.array([-0.7, 0.4])
    e1, e2, a_d = np.array([0.1, -0.3]), np.array([0.5, 0.2]), np.array([1.0, -2.0])
    tau, _ = ctrl.torque(0.0, q, v, e1, e2, a_d, np.zeros(0))
    m, cv, g = closed_form(q, v, 9.8, 0.98)
    np.testing.assert_allclose(tau, m @ (a_d - KD * e2 - KP * e1) + cv + g, rtol=1e-12)
    assert ctrl.n_states == 0


@pytest.mark.parametrize("gains", [{"kp": 0.0}, {"kd": -1.0}, {"kp": [1.0, float("nan")]}])
def test_ctc_gains_are_validated(gains):
    with pytest.raises(GainError):
        ComputedTorqueGains(**gains)


def test_ctc_gain_length(two_link):
    with pytest.raises(GainError, match="length 2"):
        ComputedTorque(two_link, ComputedTorqueGains(kp=[1.0, 2.0, 3.0]))
