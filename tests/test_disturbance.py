"""Disturbance torques τ_d and friction F(q̇) (S1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _truths import closed_form

import pinftc
from pinftc.disturbance import CallableDisturbance, Friction, NoDisturbance, SinusoidalDisturbance
from pinftc.errors import ParameterError

Q = np.array([0.1, 0.2])
V = np.array([-0.5, 2.0])


def test_paper_disturbance():
    """docs/method.md §7: τ_d = [2 sin(πt), 4 sin(πt)]."""
    dist = pinftc.paper_scenario(duration=1.0).disturbance
    for t in np.linspace(0, 10, 41):
        np.testing.assert_allclose(
            dist(t, Q, V), [2 * math.sin(math.pi * t), 4 * math.sin(math.pi * t)], atol=1e-14
        )


def test_sinusoid_per_joint_frequency_and_phase():
    dist = SinusoidalDisturbance(amplitude=[1.0, 3.0], frequency=[2.0, 5.0], phase=[0.5, -1.0])
    t = 0.37
    np.testing.assert_allclose(
        dist(t, Q, V), [math.sin(2 * t + 0.5), 3 * math.sin(5 * t - 1.0)], rtol=1e-14
    )
    dist.check(2)
    with pytest.raises(ParameterError, match="length 3"):
        dist.check(3)
    with pytest.raises(ParameterError, match="frequency"):
        SinusoidalDisturbance(amplitude=[1.0, 2.0], frequency=[1.0, 2.0, 3.0])
    with pytest.raises(ParameterError, match="amplitude"):
        SinusoidalDisturbance(amplitude=[1.0, float("nan")])


def test_no_and_callable_disturbance():
    np.testing.assert_array_equal(NoDisturbance()(1.0, Q, V), np.zeros(2))
    dist = CallableDisturbance(lambda t, q, v: t * q - v, label="state dependent")
    np.testing.assert_allclose(dist(2.0, Q, V), 2.0 * Q - V)
    assert dist.to_dict() == {"kind": "callable", "function": "state dependent"}


def test_friction_formula():
    """F(q̇) = F_v ∘ q̇ + F_c ∘ tanh(q̇ / v_s) (S1)."""
    friction = Friction(viscous=[0.5, 1.0], coulomb=[2.0, 0.3], smoothing_velocity=0.1)
    expected = np.array([0.5 * -0.5 + 2.0 * math.tanh(-5.0), 1.0 * 2.0 + 0.3 * math.tanh(20.0)])
    np.testing.assert_allclose(friction(V), expected, rtol=1e-14)
    assert not friction.is_zero
    assert Friction.none(3).is_zero
    np.testing.assert_array_equal(Friction.none(2)(V), np.zeros(2))


def test_friction_from_urdf_dynamics(panda):
    friction = Friction.from_urdf(panda)
    np.testing.assert_array_equal(friction.viscous, panda.model.damping)
    np.testing.assert_array_equal(friction.coulomb, panda.model.friction)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"viscous": [-1.0], "coulomb": [0.0]}, "friction coefficients"),
        ({"viscous": [1.0], "coulomb": [-0.5]}, "friction coefficients"),
        ({"viscous": [1.0], "coulomb": [0.5], "smoothing_velocity": 0.0}, "smoothing_velocity"),
        ({"viscous": [1.0, 2.0], "coulomb": [0.5, 1.0, 2.0]}, "coulomb"),
    ],
)
def test_bad_friction(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        Friction(**kwargs)


def test_friction_and_disturbance_enter_the_plant(two_link):
    """The plant obeys M q̈ + C q̇ + G + F(q̇) = τ_a + τ_d (S1) with the closed form of method §7."""
    q0, v0 = np.array([0.4, -0.3]), np.array([1.5, -2.0])
    friction = Friction(viscous=[0.7, 0.2], coulomb=[1.0, 0.5], smoothing_velocity=0.05)
    disturbance = CallableDisturbance(lambda t, q, v: np.array([3.0 + t, -2.0]) * (1 + q @ v))
    scenario = pinftc.Scenario(
        robot=two_link,
        nominal=two_link.scaled(0.9),
        reference=pinftc.references.SinusoidalReference(amplitude=[0.2, 0.1], frequency=[1.0, 2.0]),
        q0=q0,
        v0=v0,
        duration=0.01,
        step=1e-3,
        integrator="rk4",
        friction=friction,
        disturbance=disturbance,
    )
    result = pinftc.simulate(scenario, "ctc")
    for k in (0, 5, 10):
        q, v, tau = result.q[k], result.v[k], result.tau[k]
        m, cv, g = closed_form(q, v, 10.0, 1.0)
        rhs = tau + disturbance(result.t[k], q, v) - friction(v) - cv - g
        np.testing.assert_allclose(result.a[k], np.linalg.solve(m, rhs), rtol=1e-10, atol=1e-9)
        np.testing.assert_array_equal(result.tau_applied[k], tau)  # no fault
