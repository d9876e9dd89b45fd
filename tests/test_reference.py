"""Reference trajectories (S4): analytic q_d, q̇_d, q̈_d checked by finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

import pinftc
from pinftc.errors import ParameterError
from pinftc.reference import CallableReference, MinimumJerkReference, SinusoidalReference


def central_difference(ref, t, which, h=1e-5):
    return (ref(t + h)[which] - ref(t - h)[which]) / (2 * h)


def check_derivatives(ref, times):
    for t in times:
        _, vd, ad = ref(t)
        np.testing.assert_allclose(central_difference(ref, t, 0), vd, rtol=1e-7, atol=1e-8)
        np.testing.assert_allclose(central_difference(ref, t, 1), ad, rtol=1e-7, atol=1e-7)


def test_paper_reference_is_sin2t_cos3t():
    """docs/method.md §7: q_d = [sin 2t, cos 3t]."""
    ref = pinftc.paper_scenario(duration=1.0).reference
    for t in np.linspace(0, 10, 23):
        qd, vd, ad = ref(t)
        np.testing.assert_allclose(qd, [math.sin(2 * t), math.cos(3 * t)], atol=1e-14)
        np.testing.assert_allclose(vd, [2 * math.cos(2 * t), -3 * math.sin(3 * t)], atol=1e-13)
        np.testing.assert_allclose(ad, [-4 * math.sin(2 * t), -9 * math.cos(3 * t)], atol=1e-13)


def test_sinusoid_derivatives_by_finite_differences():
    ref = SinusoidalReference(
        amplitude=[0.5, 1.2, 0.1], frequency=[1.0, 3.0, 7.0], phase=[0.1, 0.0, 2.0], offset=1.0
    )
    assert ref.n == 3
    check_derivatives(ref, np.linspace(0.0, 3.0, 13))
    np.testing.assert_allclose(ref(0.0)[0], 1.0 + np.array([0.5, 1.2, 0.1]) * np.sin([0.1, 0, 2]))


def test_minimum_jerk_boundaries_and_derivatives():
    start, goal = np.array([0.0, 1.0]), np.array([1.0, -1.0])
    ref = MinimumJerkReference(start=start, goal=goal, duration=2.0, t_start=0.5)
    for t in (0.0, 0.5):
        qd, vd, ad = ref(t)
        np.testing.assert_allclose(qd, start)
        np.testing.assert_allclose(vd, 0.0)
        np.testing.assert_allclose(ad, 0.0)
    for t in (2.5, 4.0):
        qd, vd, ad = ref(t)
        np.testing.assert_allclose(qd, goal)
        np.testing.assert_allclose(vd, 0.0)
        np.testing.assert_allclose(ad, 0.0)
    # half way: p(1/2) = 1/2, peak speed 15/8 · Δ / duration, zero acceleration
    qd, vd, ad = ref(1.5)
    np.testing.assert_allclose(qd, (start + goal) / 2)
    np.testing.assert_allclose(vd, 15 / 8 * (goal - start) / 2.0)
    np.testing.assert_allclose(ad, 0.0, atol=1e-15)
    check_derivatives(ref, np.linspace(0.6, 2.4, 10))


def test_callable_reference():
    ref = CallableReference(lambda t: ([t, 2 * t], [1.0, 2.0], [0.0, 0.0]), n=2, label="ramp")
    qd, vd, ad = ref(3.0)
    np.testing.assert_allclose(qd, [3.0, 6.0])
    assert qd.dtype == float
    assert ref.to_dict() == {"kind": "callable", "function": "ramp", "n": 2}


@pytest.mark.parametrize("duration", [0.0, -1.0, float("nan"), float("inf")])
def test_minimum_jerk_rejects_bad_duration(duration):
    with pytest.raises(ParameterError, match="duration"):
        MinimumJerkReference(start=[0.0], goal=[1.0], duration=duration)


def test_reference_shapes_are_validated():
    with pytest.raises(ParameterError, match="frequency"):
        SinusoidalReference(amplitude=[1.0, 1.0], frequency=[1.0, 2.0, 3.0])
    with pytest.raises(ParameterError, match="goal"):
        MinimumJerkReference(start=[0.0, 0.0], goal=[1.0, 2.0, 3.0], duration=1.0)
    with pytest.raises(ParameterError, match="t_start"):
        MinimumJerkReference(start=[0.0], goal=[1.0], duration=1.0, t_start=float("nan"))


def test_reference_joint_count_must_match_the_robot(two_link):
    scenario = pinftc.paper_scenario(duration=1.0)
    with pytest.raises(pinftc.errors.ScenarioError, match="reference must have 2 joints"):
        pinftc.Scenario(
            robot=two_link,
            nominal=two_link,
            reference=SinusoidalReference(amplitude=[1.0] * 3, frequency=[1.0] * 3),
            q0=scenario.q0,
            v0=scenario.v0,
        )


@pytest.mark.parametrize(
    "ref",
    [
        SinusoidalReference(amplitude=[1.0, 0.5, 0.2], frequency=[2.0, 3.0, 0.7], phase=[0, 1, 2]),
        MinimumJerkReference(start=[0.0, 1.0], goal=[1.0, -1.0], duration=1.5, t_start=0.4),
        pinftc.references.HoldReference(position=[0.3, -0.2]),
        CallableReference(lambda t: (np.array([t * t]), np.array([2 * t]), np.array([2.0])), n=1),
    ],
    ids=["sinusoid", "min_jerk", "hold", "callable"],
)
def test_sample_is_the_reference_at_every_time(ref):
    """sample(times) stacks ref(t) for every t (before, inside and after a motion)."""
    times = np.linspace(0.0, 3.0, 61)
    got = ref.sample(times)
    for which in range(3):
        want = np.stack([ref(float(t))[which] for t in times])
        assert got[which].shape == (times.size, ref.n)
        np.testing.assert_allclose(got[which], want, rtol=1e-15, atol=1e-15)
    assert all(part.shape == (0, ref.n) for part in ref.sample(np.zeros(0)))


def test_sample_of_a_subclass_with_its_own_formula_calls_it():
    """A subclass overriding __call__ is sampled through it, not the parent's formula."""

    class Shifted(SinusoidalReference):
        def __call__(self, t):
            q, v, a = super().__call__(t)
            return q + 1.0, v, a

    ref = Shifted(amplitude=[1.0, 0.5], frequency=[2.0, 3.0])
    times = np.linspace(0.0, 1.0, 11)
    q, _, _ = ref.sample(times)
    np.testing.assert_array_equal(q, np.stack([ref(float(t))[0] for t in times]))
