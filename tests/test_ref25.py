"""Ref. [25] reconstruction (S14–S16): presets, validation, the law against its matrix form."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from _truths import sig

import pinftc
from pinftc.controllers import NFTSMFixedTime, NFTSMFixedTimeGains
from pinftc.errors import GainError
from pinftc.robot import RobotModel


def test_preset_is_spec_section_4() -> None:
    g = NFTSMFixedTimeGains.default()
    expected = dict(
        k1=1.0, k2=0.5, alpha0=2.0, lambda0=1.5, lambda1=20.0, lambda2=20.0, lambda3=20.0,
        m1=1.5, m2=0.5, m0=0.5, k5=15.0, k6=15.0,
    )  # fmt: skip
    assert g.to_dict() == expected
    assert NFTSMFixedTime.reconstruction is True
    assert NFTSMFixedTime.name == "ref25"
    assert pinftc.CONTROLLERS["ref25"] is NFTSMFixedTime


@pytest.mark.parametrize(
    ("field", "value", "expected"),
    [
        ("lambda0", 2.0, "in (1, 2)"),
        ("lambda0", 1.0, "in (1, 2)"),
        ("k1", 0.0, "in (0, inf)"),
        ("k2", -1.0, "in (0, inf)"),
        ("m1", 1.0, "in (1, inf)"),
        ("m2", 1.0, "in (0, 1)"),
        ("m0", 0.0, "in (0, 1)"),
        ("k5", -0.1, "in [0, inf)"),
        ("lambda3", math.nan, "finite"),
    ],
)
def test_out_of_range_gain_names_the_range(field: str, value: float, expected: str) -> None:
    with pytest.raises(GainError) as exc:
        NFTSMFixedTimeGains(**{field: value})
    assert exc.value.name == field
    assert expected in str(exc.value)


def test_alpha0_must_exceed_lambda0() -> None:
    with pytest.raises(GainError, match="alpha0"):
        NFTSMFixedTimeGains(alpha0=1.4, lambda0=1.5)
    with pytest.raises(GainError, match="alpha0"):
        NFTSMFixedTimeGains(alpha0=[2.0, 1.5], lambda0=[1.5, 1.6])


def test_gain_vector_length_must_match_joints(two_link: RobotModel) -> None:
    with pytest.raises(GainError, match="length 2"):
        NFTSMFixedTime(two_link, NFTSMFixedTimeGains(k1=[1.0, 1.0, 1.0]))
    with pytest.raises(GainError, match="NFTSMFixedTimeGains"):
        NFTSMFixedTime(two_link, pinftc.AFTSMCGains.paper())  # type: ignore[arg-type]


def matrix_form_s16(
    ctrl: NFTSMFixedTime, q: np.ndarray, v: np.ndarray, e1: np.ndarray, e2: np.ndarray,
    a_d: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """(S14)-(S16) written out with M̂ = CRBA and Ĉq̇ + Ĝ = nonLinearEffects (no RNEA)."""
    g = ctrl.gains
    model = ctrl.nominal.model
    data = model.createData()
    m_hat = pin.crba(model, data, q)
    m_hat = np.triu(m_hat) + np.triu(m_hat, 1).T
    nle = pin.nonLinearEffects(model, data, q, v)
    s = e1 + g.k1 * sig(e1, g.alpha0) + g.k2 * sig(e2, g.lambda0)
    m3 = np.array([1.0 if abs(x) >= 1.0 else g.m0 for x in s])
    r = g.lambda1 * sig(s, g.m1) + g.lambda2 * sig(s, g.m2) + g.lambda3 * sig(s, m3)
    bracket = (1.0 + g.k1 * g.alpha0 * np.abs(e1) ** (g.alpha0 - 1.0)) * sig(e2, 2.0 - g.lambda0)
    return (
        nle
        + m_hat @ a_d
        - (1.0 / (g.k2 * g.lambda0)) * (m_hat @ bracket)
        - m_hat @ r
        - (g.k5 + g.k6) * np.sign(s)
    )


def test_law_matches_its_matrix_form(two_link: RobotModel, rng: np.random.Generator) -> None:
    ctrl = NFTSMFixedTime(two_link.scaled(0.98))
    for scale in (0.05, 0.5, 2.0):  # |s| below and above 1: both branches of m3 (S15)
        for _ in range(20):
            q, v = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2)
            e1, e2, a_d = rng.normal(0, scale, 2), rng.normal(0, scale, 2), rng.normal(0, 3, 2)
            tau, s = ctrl.torque(0.0, q, v, e1, e2, a_d, np.zeros(0))
            np.testing.assert_allclose(
                tau, matrix_form_s16(ctrl, q, v, e1, e2, a_d), rtol=1e-12, atol=1e-9
            )
            np.testing.assert_allclose(s, e1 + sig(e1, 2.0) + 0.5 * sig(e2, 1.5), rtol=1e-14)


def test_one_rnea_per_evaluation(two_link: RobotModel, monkeypatch: pytest.MonkeyPatch) -> None:
    ctrl = NFTSMFixedTime(two_link)
    calls: list[int] = []
    original = ctrl._rnea

    def counting(q: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        calls.append(1)
        return original(q, v, a)

    monkeypatch.setattr(ctrl, "_rnea", counting)
    ctrl.torque(
        0.0, np.ones(2), np.ones(2), np.full(2, 0.1), np.full(2, -0.2), np.zeros(2), np.zeros(0)
    )
    assert len(calls) == 1


def test_zero_error_gives_nominal_inverse_dynamics(two_link: RobotModel) -> None:
    """e1 = e2 = 0: s = 0, sign(0) = 0, so τ = RNEA_nominal(q, q̇, q̈_d) exactly (S16)."""
    nominal = two_link.scaled(0.98)
    ctrl = NFTSMFixedTime(nominal)
    q, v, a_d = np.array([0.3, -0.7]), np.array([1.0, 2.0]), np.array([-4.0, 9.0])
    tau, _ = ctrl.torque(0.0, q, v, np.zeros(2), np.zeros(2), a_d, np.zeros(0))
    expected = pin.rnea(nominal.model, nominal.model.createData(), q, v, a_d)
    np.testing.assert_array_equal(tau, expected)


def test_vectorised_over_seven_joints(panda: RobotModel, rng: np.random.Generator) -> None:
    ctrl = NFTSMFixedTime(panda, NFTSMFixedTimeGains(k1=np.linspace(0.5, 2.0, 7)))
    q = panda.configuration(rng.uniform(-1, 1, 7))
    v, e1, e2, a_d = (rng.normal(size=7) for _ in range(4))
    tau, s = ctrl.torque(0.0, q, v, e1, e2, a_d, np.zeros(0))
    assert tau.shape == (7,) and s.shape == (7,)
    np.testing.assert_allclose(tau, matrix_form_s16(ctrl, q, v, e1, e2, a_d), rtol=1e-10, atol=1e-9)


def test_tracks_on_the_nominal_scenario(exact_two_link_scenario: pinftc.Scenario) -> None:
    result = pinftc.simulate(exact_two_link_scenario, "ref25")
    assert result.status == "completed"
    assert np.all(np.isfinite(result.tau))
    late = result.t >= 1.5
    # From |e1(0)| = 0.5 rad to under 1 mrad within 1.5 s.
    assert np.max(np.abs(result.e1[late])) < 1e-3
    assert np.max(np.abs(result.internals["s"][late])) < 1e-3
