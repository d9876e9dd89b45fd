"""Butcher tableaus (docs/method.md §7) against the Runge–Kutta order conditions."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import pinftc
from pinftc.errors import ScenarioError, UnknownNameError
from pinftc.integrators import INTEGRATORS, get_integrator


def test_registry():
    assert set(INTEGRATORS) == {"euler", "bs3", "rk4"}
    assert pinftc.integrators.INTEGRATORS is INTEGRATORS
    assert {name: tab.order for name, tab in INTEGRATORS.items()} == {
        "euler": 1,
        "bs3": 3,
        "rk4": 4,
    }


def test_bs3_coefficients_are_the_specs():
    """docs/method.md §7: c = [0, 1/2, 3/4], b = [2/9, 1/3, 4/9], a21 = 1/2, a32 = 3/4."""
    tab = get_integrator("bs3")
    np.testing.assert_array_equal(tab.c, [0.0, 0.5, 0.75])
    np.testing.assert_allclose(tab.b, [2 / 9, 1 / 3, 4 / 9], rtol=1e-16)
    expected_a = np.zeros((3, 3))
    expected_a[1, 0], expected_a[2, 1] = 0.5, 0.75
    np.testing.assert_array_equal(tab.a, expected_a)


@pytest.mark.parametrize("name", sorted(INTEGRATORS))
def test_order_conditions(name):
    """Explicit, consistent (row sums = c), and satisfying every condition up to its order."""
    tab = get_integrator(name)
    a, b, c = tab.a, tab.b, tab.c
    assert tab.stages == b.size == c.size == a.shape[0] == a.shape[1]
    np.testing.assert_array_equal(np.triu(a), 0.0)  # explicit
    np.testing.assert_allclose(a.sum(axis=1), c, atol=1e-15)
    conditions = {
        1: [b.sum() - 1],
        2: [b @ c - 1 / 2],
        3: [b @ c**2 - 1 / 3, b @ a @ c - 1 / 6],
        4: [
            b @ c**3 - 1 / 4,
            b @ (c * (a @ c)) - 1 / 8,
            b @ a @ c**2 - 1 / 12,
            b @ a @ a @ c - 1 / 24,
        ],
    }
    for order in range(1, tab.order + 1):
        np.testing.assert_allclose(conditions[order], 0.0, atol=1e-15)
    if tab.order < 4:  # and it is not of a higher order by accident
        assert np.max(np.abs(conditions[tab.order + 1])) > 1e-3


def test_integration_of_a_linear_ode_matches_the_stability_polynomial():
    """One step of y' = y gives R(h) = Σ_{j<=p} h^j / j! for an s = p stage method."""
    import math

    for name, tab in INTEGRATORS.items():
        h = 0.1
        k = np.zeros(tab.stages)
        for i in range(tab.stages):
            k[i] = 1.0 + h * (tab.a[i, :i] @ k[:i])
        growth = 1.0 + h * tab.b @ k
        expected = sum(h**j / math.factorial(j) for j in range(tab.order + 1))
        assert growth == pytest.approx(expected, rel=1e-15), name


def test_unknown_integrator_lists_the_valid_ones():
    with pytest.raises(UnknownNameError) as info:
        get_integrator("rk45")
    assert info.value.choices == ["bs3", "euler", "rk4"]
    scenario = pinftc.paper_scenario(duration=0.1)
    with pytest.raises(ScenarioError, match="integrator must be one of bs3, euler, rk4"):
        dataclasses.replace(scenario, integrator="ode45")
