"""Ref. [27] reconstruction (S17–S20): presets, validation, law, T = 0, state w."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from _truths import sig

import pinftc
from pinftc.controllers import FixedTimeSuperTwisting, FixedTimeSuperTwistingGains
from pinftc.errors import GainError
from pinftc.robot import RobotModel


def test_preset_is_spec_section_5() -> None:
    expected = dict(
        k1=1.0, k2=5.0, alpha0=1.5, gamma0=0.75, k_p=10.0, k_i=100.0, k_r=10.0,
        lambda1=20.0, lambda2=20.0, m1=1.5, m2=0.5, t_min=1e-3,
    )  # fmt: skip
    assert FixedTimeSuperTwistingGains.default().to_dict() == expected
    assert FixedTimeSuperTwisting.reconstruction is True
    assert pinftc.CONTROLLERS["ref27"] is FixedTimeSuperTwisting


@pytest.mark.parametrize(
    ("field", "value", "expected"),
    [
        ("gamma0", 0.5, "in (0.5, 1)"),
        ("gamma0", 1.0, "in (0.5, 1)"),
        ("alpha0", 1.0, "in (1, inf)"),
        ("k2", 0.0, "in (0, inf)"),
        ("k_i", -1.0, "in (0, inf)"),
        ("t_min", 0.0, "in (0, inf)"),
        ("k_r", -1.0, "in [0, inf)"),
        ("m2", 1.0, "in (0, 1)"),
        ("m1", 0.9, "in (1, inf)"),
        ("k_p", math.inf, "finite"),
    ],
)
def test_out_of_range_gain_names_the_range(field: str, value: float, expected: str) -> None:
    with pytest.raises(GainError) as exc:
        FixedTimeSuperTwistingGains(**{field: value})
    assert exc.value.name == field
    assert expected in str(exc.value)


def matrix_form(
    ctrl: FixedTimeSuperTwisting, q: np.ndarray, v: np.ndarray, e1: np.ndarray,
    e2: np.ndarray, a_d: np.ndarray, w: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """(S17)-(S20) with M̂ = CRBA and Ĉq̇ + Ĝ = nonLinearEffects (no RNEA)."""
    g = ctrl.gains
    model = ctrl.nominal.model
    data = model.createData()
    m_hat = pin.crba(model, data, q)
    m_hat = np.triu(m_hat) + np.triu(m_hat, 1).T
    big_t = e2 + g.k1 * sig(e1, g.alpha0)
    s = e1 + g.k2 ** (-g.gamma0) * sig(big_t, 1.0 / g.gamma0)
    u_stw = g.k_p * sig(s, 0.5) + w
    factor = np.maximum(np.abs(big_t), g.t_min) ** (1.0 - 1.0 / g.gamma0)
    a_cmd = (
        a_d
        - g.k1 * g.alpha0 * np.abs(e1) ** (g.alpha0 - 1.0) * e2
        - g.gamma0 * g.k2**g.gamma0 * factor * e2
        - u_stw
        - g.k_r * np.sign(s)
        - g.lambda1 * sig(s, g.m1)
        - g.lambda2 * sig(s, g.m2)
    )
    return m_hat @ a_cmd + pin.nonLinearEffects(model, data, q, v)


def test_law_matches_its_matrix_form(two_link: RobotModel, rng: np.random.Generator) -> None:
    ctrl = FixedTimeSuperTwisting(two_link.scaled(0.98))
    for _ in range(40):
        q, v = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2)
        e1, e2, a_d, w = (rng.normal(0, 0.5, 2) for _ in range(4))
        tau, (big_t, s) = ctrl.torque(0.0, q, v, e1, e2, a_d, w)
        np.testing.assert_allclose(
            tau, matrix_form(ctrl, q, v, e1, e2, a_d, w), rtol=1e-12, atol=1e-9
        )
        np.testing.assert_allclose(big_t, e2 + sig(e1, 1.5), rtol=1e-14)
        np.testing.assert_allclose(s, e1 + 5.0**-0.75 * sig(big_t, 4.0 / 3.0), rtol=1e-14)
        # (S18): ẇ = k_i sign(s), whatever the acceleration
        np.testing.assert_array_equal(
            ctrl.state_derivative((big_t, s), rng.normal(size=2), w), 100.0 * np.sign(s)
        )


def test_regularisation_at_t_zero_is_finite_and_bounded(two_link: RobotModel) -> None:
    """T = 0 exactly (e2 = −k1 sig^α0(e1)): |T|^{1−1/γ0} would be inf; T_min caps it (S19)."""
    nominal = two_link.scaled(0.98)
    gains = FixedTimeSuperTwistingGains()
    ctrl = FixedTimeSuperTwisting(nominal, gains)
    q, v, a_d = np.array([0.4, -0.3]), np.array([0.5, -1.0]), np.array([1.0, 2.0])
    e1 = np.array([0.2, -0.1])
    e2 = -gains.k1 * sig(e1, gains.alpha0)
    w = np.zeros(2)
    tau, (big_t, s) = ctrl.torque(0.0, q, v, e1, e2, a_d, w)
    np.testing.assert_array_equal(big_t, 0.0)
    assert np.all(np.isfinite(tau))
    np.testing.assert_array_equal(s, e1)  # sig^{1/γ0}(0) = 0
    # The singular factor is replaced by T_min^{1−1/γ0} = (1e-3)^{-1/3} = 10 exactly.
    factor = 10.0
    a_cmd = (
        a_d
        - gains.k1 * gains.alpha0 * np.abs(e1) ** 0.5 * e2
        - gains.gamma0 * gains.k2**gains.gamma0 * factor * e2
        - gains.k_p * sig(s, 0.5)
        - gains.k_r * np.sign(s)
        - gains.lambda1 * sig(s, 1.5)
        - gains.lambda2 * sig(s, 0.5)
    )
    expected = pin.rnea(nominal.model, nominal.model.createData(), q, v, a_cmd)
    np.testing.assert_allclose(tau, expected, rtol=1e-12)
    # Zero error: T = s = 0, every term vanishes but w: τ = RNEA(q, q̇, q̈_d − w).
    w = np.array([0.3, -0.2])
    tau0, _ = ctrl.torque(0.0, q, v, np.zeros(2), np.zeros(2), a_d, w)
    np.testing.assert_allclose(
        tau0, pin.rnea(nominal.model, nominal.model.createData(), q, v, a_d - w), rtol=1e-12
    )


def test_regularised_factor_is_continuous_at_t_min(two_link: RobotModel) -> None:
    ctrl = FixedTimeSuperTwisting(two_link)
    q, v, a_d, w = np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2)
    e1 = np.zeros(2)
    below, _ = ctrl.torque(0.0, q, v, e1, np.full(2, 1e-3 * (1 - 1e-9)), a_d, w)
    above, _ = ctrl.torque(0.0, q, v, e1, np.full(2, 1e-3 * (1 + 1e-9)), a_d, w)
    np.testing.assert_allclose(below, above, rtol=1e-6)


def test_gain_vector_length_and_type(two_link: RobotModel) -> None:
    with pytest.raises(GainError, match="length 2"):
        FixedTimeSuperTwisting(two_link, FixedTimeSuperTwistingGains(k_i=[1.0, 2.0, 3.0]))
    with pytest.raises(GainError, match="FixedTimeSuperTwistingGains"):
        FixedTimeSuperTwisting(two_link, pinftc.controllers.NFTSMFixedTimeGains())  # type: ignore[arg-type]


def test_state_layout_and_initial_state(two_link: RobotModel) -> None:
    ctrl = FixedTimeSuperTwisting(two_link)
    assert ctrl.n_states == 2
    assert ctrl.state_layout == {"w": slice(0, 2)}
    np.testing.assert_array_equal(ctrl.initial_state(), np.zeros(2))  # w(0) = 0 (S18)


def test_tracks_on_the_nominal_scenario_with_w_integrated(
    exact_two_link_scenario: pinftc.Scenario,
) -> None:
    result = pinftc.simulate(exact_two_link_scenario, "ref27")
    assert result.status == "completed"
    assert np.all(np.isfinite(result.tau))
    late = result.t >= 1.5
    assert np.max(np.abs(result.e1[late])) < 1e-3
    w = result.state("w")
    assert np.any(w != 0.0)  # the simulator integrates ẇ = k_i sign(s)
    # |ẇ| <= k_i, so |w(t)| <= k_i t
    assert np.all(np.abs(w) <= 100.0 * result.t[:, None] + 1e-12)
