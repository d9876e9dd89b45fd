"""Boundary-layer SMC (S22): validation, and the sliding variable's closed-form reaching."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from _truths import PAPER_REF, exact_scenario

import pinftc
from pinftc.controllers import BoundaryLayerSMC, BoundaryLayerSMCGains
from pinftc.errors import GainError
from pinftc.robot import RobotModel


@pytest.mark.parametrize("field", ["lam", "k", "phi"])
def test_gains_must_be_positive(field: str) -> None:
    with pytest.raises(GainError, match=r"in \(0, inf\)"):
        BoundaryLayerSMCGains(**{field: 0.0})
    with pytest.raises(GainError, match="finite"):
        BoundaryLayerSMCGains(**{field: math.nan})


def test_law_is_s22(two_link: RobotModel, rng: np.random.Generator) -> None:
    ctrl = BoundaryLayerSMC(two_link, BoundaryLayerSMCGains(lam=[3.0, 4.0], k=7.0, phi=0.2))
    data = two_link.model.createData()
    for _ in range(20):
        q, v, e1, e2, a_d = (rng.normal(size=2) for _ in range(5))
        tau, s = ctrl.torque(0.0, q, v, e1, e2, a_d, np.zeros(0))
        lam = np.array([3.0, 4.0])
        s_ref = e2 + lam * e1
        sat = np.clip(s_ref / 0.2, -1.0, 1.0)
        m = pin.crba(two_link.model, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        expected = m @ (a_d - lam * e2 - 7.0 * sat) + pin.nonLinearEffects(
            two_link.model, data, q, v
        )
        np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(s, s_ref)


def test_sliding_variable_follows_the_closed_form(two_link: RobotModel) -> None:
    """Exact model, no fault/disturbance: ṡ = −K sat(s/Φ) (S22), so s falls linearly at rate
    K until |s| = Φ at t1 = (s0 − Φ)/K, then decays as Φ exp(−K (t − t1)/Φ).

    BS3 is third order: halving h divides the error by about 8 (measured 4.64e-9 at
    h = 5e-4, 5.79e-10 at h = 2.5e-4, ratio 8.01)."""
    lam, k, phi = 10.0, 5.0, 0.5
    e1_0 = np.array([0.3, 0.1])
    s0 = lam * e1_0  # e2(0) = 0
    t1 = (s0 - phi) / k
    errors = []
    for step in (5e-4, 2.5e-4):
        scenario = exact_scenario(two_link, PAPER_REF, e1_0, np.zeros(2), duration=1.0, step=step)
        gains = BoundaryLayerSMCGains(lam=lam, k=k, phi=phi)
        result = pinftc.simulate(scenario, "smc", gains=gains)
        t = result.t[:, None]
        expected = np.where(t < t1, s0 - k * t, phi * np.exp(-k * (t - t1) / phi))
        errors.append(np.abs(result.internals["s"] - expected).max())
    assert errors[0] < 2e-8, errors
    assert math.log2(errors[0] / errors[1]) == pytest.approx(3.0, abs=0.2), errors
