"""The proposed AFTSMC (S5–S13) against a direct, independent implementation.

The reference path (tests/_truths.py) uses the textbook forms: φ from
sign(e)|e|^{1−λ} tanh(k|e|^λ), φ' by its closed form (S6), M̂ from CRBA, Ĉq̇ + Ĝ from
nonLinearEffects, υ̂ = −M̂⁻¹(Ĉq̇ + Ĝ), and τ = M̂ (u_eq + u_sw) (S13) with u_eq of (S10).
The controller instead uses one RNEA.
"""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest
from _truths import Direct, random_aftsmc_gains

import pinftc
from pinftc.controllers import AFTSMC, AFTSMCGains, make_controller
from pinftc.errors import GainError, PinftcWarning, UnknownControllerError


def build(robot, gains):
    ctrl = AFTSMC(robot, AFTSMCGains(**gains))
    direct = Direct(
        robot,
        gains["alpha"],
        gains["beta"],
        gains["lam"],
        gains["k"],
        gains["c1"],
        gains["c2"],
        gains["eta"],
        gains["epsilon"],
        gains["iota_a"],
        gains.get("leakage", 0.0),
    )
    return ctrl, direct


def random_state(rng, robot):
    n = robot.nv
    q = robot.configuration(rng.uniform(-1.5, 1.5, n))
    v = rng.uniform(-2, 2, n)
    e1 = rng.uniform(-0.5, 0.5, n) * rng.choice([1.0, 1e-3, 0.0], n)  # includes e1 = 0
    e2 = rng.uniform(-2, 2, n)
    a_d = rng.uniform(-5, 5, n)
    u_sw = rng.uniform(-3, 3, n)
    rho = rng.uniform(0, 2)
    return q, v, e1, e2, a_d, u_sw, rho


@pytest.mark.parametrize("robot_name", ["two_link", "panda", "kinova"])
def test_torque_equals_mass_matrix_times_u_eq_plus_u_sw(robot_name, request, rng):
    """(S10) and (S13): τ = M̂ (u_eq + u_sw) with υ̂ = −M̂⁻¹(Ĉq̇ + Ĝ), nominal = 0.98 × plant."""
    fixture = {"two_link": "two_link", "panda": "panda", "kinova": "kinova"}[robot_name]
    nominal = request.getfixturevalue(fixture).scaled(0.98)
    for _ in range(20):
        ctrl, direct = build(nominal, random_aftsmc_gains(rng, nominal.nv))
        q, v, e1, e2, a_d, u_sw, rho = random_state(rng, nominal)
        z = np.concatenate((u_sw, [rho]))
        tau, _ = ctrl.torque(0.3, q, v, e1, e2, a_d, z)
        expected = direct.torque(q, v, e1, e2, a_d, u_sw)
        np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())


def test_paper_gains_torque(two_link, rng):
    """Paper gains (λ = 0.9 < 1) at paper-like states, two-link nominal model."""
    nominal = two_link.scaled(0.98)
    ctrl = AFTSMC(nominal)  # default: AFTSMCGains.paper()
    direct = Direct(nominal, 0.02, 200.0, 0.9, 10.0, 0.1, 0.01, 0.5, 1.0, 1.0)
    for _ in range(50):
        q, v, e1, e2, a_d, u_sw, rho = random_state(rng, nominal)
        tau, aux = ctrl.torque(1.0, q, v, e1, e2, a_d, np.concatenate((u_sw, [rho])))
        expected = direct.torque(q, v, e1, e2, a_d, u_sw)
        np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())


@pytest.mark.parametrize("robot_fixture", ["two_link", "panda"])
def test_state_derivative_and_internals(robot_fixture, request, rng):
    """(S8), (S9): s; (S11): u̇_sw = −(ε + ρ̂) sign(s); (S12): ρ̂̇ = ‖s‖/ι_a − l ρ̂; σ (S7)."""
    nominal = request.getfixturevalue(robot_fixture).scaled(0.98)
    for _ in range(20):
        gains = random_aftsmc_gains(rng, nominal.nv)
        ctrl, direct = build(nominal, gains)
        q, v, e1, e2, a_d, u_sw, rho = random_state(rng, nominal)
        z = np.concatenate((u_sw, [rho]))
        de2 = rng.uniform(-10, 10, nominal.nv)
        _, aux = ctrl.torque(0.0, q, v, e1, e2, a_d, z)
        zdot = ctrl.state_derivative(aux, de2, z)
        du, drho = direct.state_derivative(e1, e2, de2, rho)
        assert zdot.shape == (nominal.nv + 1,)
        np.testing.assert_array_equal(zdot[:-1], du)  # signs exactly
        assert zdot[-1] == pytest.approx(drho, rel=1e-10)
        internals = ctrl.internals(aux, de2, z)
        np.testing.assert_allclose(internals["sigma"], direct.sigma(e1, e2), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(
            internals["s"], direct.manifold(e1, e2, de2), rtol=1e-10, atol=1e-10
        )


def test_adaptation_signs_and_leakage(two_link):
    """u̇_sw opposes s; ρ̂ only grows without leakage; leakage pulls it down (Interpretation 4)."""
    nominal = two_link.scaled(0.98)
    zeros = np.zeros(2)
    for leakage in (0.0, 2.0):
        gains = AFTSMCGains(lam=1.5, epsilon=[1.0, 3.0], iota_a=0.5, leakage=leakage)
        ctrl = AFTSMC(nominal, gains)
        z = np.array([0.0, 0.0, 4.0])  # ρ̂ = 4
        _, aux = ctrl.torque(0.0, two_link.configuration(zeros), zeros, zeros, zeros, zeros, z)
        de2 = np.array([3.0, -4.0])  # errors are zero, so s = ė2
        zdot = ctrl.state_derivative(aux, de2, z)
        np.testing.assert_allclose(zdot[:2], [-(1.0 + 4.0), +(3.0 + 4.0)])
        assert zdot[2] == pytest.approx(5.0 / 0.5 - leakage * 4.0)
    # s = 0 exactly: no switching, no adaptation
    ctrl = AFTSMC(nominal, AFTSMCGains(lam=1.5))
    _, aux = ctrl.torque(
        0.0, two_link.configuration(zeros), zeros, zeros, zeros, zeros, np.zeros(3)
    )
    np.testing.assert_array_equal(ctrl.state_derivative(aux, zeros, np.zeros(3)), np.zeros(3))


def test_zero_error_command_is_finite_and_exact(two_link):
    """With e1 = e2 = 0 and u_sw = 0 the law is pure feed-forward: τ = RNEA(q, q̇, q̈_d) (S13)."""
    nominal = two_link.scaled(0.98)
    ctrl = AFTSMC(nominal)
    q, v, a_d = np.array([0.5, 0.5]), np.array([1.0, -2.0]), np.array([3.0, 0.5])
    tau, aux = ctrl.torque(0.0, q, v, np.zeros(2), np.zeros(2), a_d, np.zeros(3))
    data = nominal.model.createData()
    np.testing.assert_allclose(tau, pin.rnea(nominal.model, data, q, v, a_d), rtol=1e-14)
    np.testing.assert_array_equal(ctrl.internals(aux, np.zeros(2), np.zeros(3))["sigma"], 0.0)


def test_no_crba_and_no_inverse_in_the_law(two_link, monkeypatch, rng):
    """S13: the law costs one nominal RNEA: CRBA, ABA and matrix inverses must not be used."""
    nominal = two_link.scaled(0.98)
    ctrl = AFTSMC(nominal)

    def forbidden(*args, **kwargs):
        raise AssertionError("the AFTSMC law must not call this")

    for name in ("crba", "aba", "computeMinverse", "nonLinearEffects"):
        monkeypatch.setattr(pin, name, forbidden)
    monkeypatch.setattr(np.linalg, "inv", forbidden)
    monkeypatch.setattr(np.linalg, "solve", forbidden)
    rnea_calls: list[int] = []
    original_rnea = pin.rnea

    def counting_rnea(*args, **kwargs):
        rnea_calls.append(1)
        return original_rnea(*args, **kwargs)

    monkeypatch.setattr(pin, "rnea", counting_rnea)
    for evaluation in range(1, 4):
        q, v, e1, e2, a_d, u_sw, rho = random_state(rng, nominal)
        z = np.concatenate((u_sw, [rho]))
        tau, aux = ctrl.torque(0.0, q, v, e1, e2, a_d, z)
        assert len(rnea_calls) == evaluation  # exactly one nominal RNEA per torque()
        ctrl.state_derivative(aux, np.ones(2), z)
        ctrl.internals(aux, np.ones(2), z)
        assert len(rnea_calls) == evaluation  # the state derivative and internals need none
        assert np.all(np.isfinite(tau))


def test_state_layout_and_initial_state(two_link):
    ctrl = AFTSMC(two_link, AFTSMCGains(lam=1.5, rho0=0.7))
    assert ctrl.n_states == 3
    assert ctrl.state_layout == {"u_sw": slice(0, 2), "rho_hat": slice(2, 3)}
    np.testing.assert_array_equal(ctrl.initial_state(), [0.0, 0.0, 0.7])
    assert ctrl.internal_names == ("sigma", "s")


def test_paper_preset_and_spec_defaults():
    """docs/method.md §3: α = 0.02, β = 200, λ = 0.9, k = 10, c1 = 0.1, c2 = 0.01, ε = 1;
    our defaults η = 0.5, ι_a = 1, ρ̂_0 = 0. The preset must not warn about λ = 0.9."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", PinftcWarning)
        gains = AFTSMCGains.paper()
    expected = {
        "alpha": 0.02,
        "beta": 200.0,
        "lam": 0.9,
        "k": 10.0,
        "c1": 0.1,
        "c2": 0.01,
        "epsilon": 1.0,
        "eta": 0.5,
        "iota_a": 1.0,
        "rho0": 0.0,
        "leakage": 0.0,
        "anti_windup": "none",  # the paper's law (S27 is an option)
    }
    assert gains.to_dict() == expected
    AFTSMCGains.tuned()  # must construct without error


@pytest.mark.parametrize(
    ("name", "value", "allowed"),
    [
        ("alpha", 0.0, "(0, inf)"),
        ("beta", -1.0, "(0, inf)"),
        ("k", [1.0, -2.0], "(0, inf)"),
        ("c1", 0.0, "(0, inf)"),
        ("c2", -0.1, "(0, inf)"),
        ("epsilon", 0.0, "(0, inf)"),
        ("lam", 0.0, "(0, 2)"),
        ("lam", 2.0, "(0, 2)"),
        ("eta", 0.0, "(0, 1)"),
        ("eta", 1.0, "(0, 1)"),
        ("eta", 2.0, "(0, 1)"),
        ("iota_a", 0.0, "(0, inf)"),
        ("rho0", -0.5, "[0, inf)"),
        ("leakage", -1.0, "[0, inf)"),
    ],
)
def test_out_of_range_gains_raise_with_the_allowed_range(name, value, allowed):
    kwargs = {"lam": 1.5, name: value}
    with pytest.raises(GainError) as info:
        AFTSMCGains(**kwargs)
    assert info.value.name == name
    assert allowed in str(info.value)


@pytest.mark.parametrize("name", ["alpha", "beta", "lam", "k", "epsilon"])
def test_non_finite_gains_raise(name):
    with pytest.raises(GainError, match=name):
        AFTSMCGains(**{"lam": 1.5, name: float("nan")})


def test_scalar_only_gains():
    with pytest.raises(GainError, match="scalar"):
        AFTSMCGains(lam=1.5, iota_a=[1.0, 2.0])


def test_lambda_outside_one_two_warns_but_works(two_link):
    """Interpretation 1: accept λ ∈ (0, 2), warn outside (1, 2)."""
    with pytest.warns(PinftcWarning, match="outside"):
        AFTSMCGains(lam=0.9)
    with pytest.warns(PinftcWarning):
        AFTSMCGains(lam=[1.5, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error", PinftcWarning)
        AFTSMCGains(lam=[1.5, 1.99])


def test_gain_lengths_are_checked_against_the_robot(two_link, panda):
    with pytest.raises(GainError, match="length 2"):
        AFTSMC(two_link, AFTSMCGains(lam=1.5, alpha=[1.0, 2.0, 3.0]))
    with pytest.raises(GainError, match="length 7"):
        AFTSMC(panda, AFTSMCGains(lam=1.5, epsilon=[1.0, 2.0]))
    ctrl = AFTSMC(panda, AFTSMCGains(lam=1.5, alpha=[1.0]))  # length 1 broadcasts
    assert ctrl.n == 7
    with pytest.raises(GainError, match="AFTSMCGains"):
        AFTSMC(two_link, pinftc.controllers.ComputedTorqueGains())


def test_make_controller_by_name(two_link):
    ctrl = make_controller("aftsmc", two_link, {"lam": 1.5, "alpha": 2.0})
    assert isinstance(ctrl, AFTSMC)
    assert ctrl.gains.alpha == 2.0
    with pytest.raises(GainError, match="gamma"):
        make_controller("aftsmc", two_link, {"gamma": 1.0})
    with pytest.raises(UnknownControllerError) as info:
        make_controller("pid", two_link)
    assert "aftsmc" in info.value.choices and "ctc" in info.value.choices
    description = ctrl.describe()
    assert description["name"] == "aftsmc"
    assert description["gains"]["alpha"] == 2.0


def _rk4(f, y0, t_end, n_steps):
    y = np.array(y0, dtype=float)
    h = t_end / n_steps
    out = [y.copy()]
    for _ in range(n_steps):
        k1 = f(y)
        k2 = f(y + h / 2 * k1)
        k3 = f(y + h / 2 * k2)
        k4 = f(y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(y.copy())
    return np.array(out)


def test_exact_model_closed_loop_reduces_to_the_sliding_odes(two_link):
    """Nominal = plant, no fault/disturbance: q̈ = q̈_d − w + u_sw, so s = u_sw (S9, S13).

    With a negligible ε the switching state stays ~0, and σ then obeys the scalar ODE
    σ̇ = −c1 atan σ − c2 (1 + σ²) sig^η(atan σ) per joint (S9 with s = 0), while e1 follows
    ė1 = σ − α e1 − β φ(e1) (S7). Both are integrated here independently.
    """
    gains = AFTSMCGains(alpha=1.0, beta=2.0, lam=1.5, k=3.0, c1=4.0, c2=1.0, eta=0.5, epsilon=1e-9)
    ref = pinftc.references.SinusoidalReference(
        amplitude=[1.0, 1.0], frequency=[2.0, 3.0], phase=[0, np.pi / 2]
    )
    qd0, vd0, _ = ref(0.0)
    e1_0, e2_0 = np.array([0.3, -0.2]), np.array([0.5, 0.4])
    scenario = pinftc.Scenario(
        robot=two_link,
        nominal=two_link,
        reference=ref,
        q0=qd0 + e1_0,
        v0=vd0 + e2_0,
        duration=1.0,
        step=1e-3,
        integrator="rk4",
    )
    r = pinftc.simulate(scenario, AFTSMC(two_link, gains))
    np.testing.assert_allclose(r.internals["s"], r.u_sw, atol=1e-8)
    assert np.abs(r.u_sw).max() < 1e-9
    direct = Direct(two_link, 1.0, 2.0, 1.5, 3.0, 4.0, 1.0, 0.5, 1e-9, 1.0)

    def rhs(y):
        sigma, e1 = y[:2], y[2:]
        phi, _ = direct.phi(e1)
        return np.concatenate((-direct.terminal(sigma), sigma - 1.0 * e1 - 2.0 * phi))

    y = _rk4(rhs, np.concatenate((direct.sigma(e1_0, e2_0), e1_0)), 1.0, 4000)[::4]
    sigma_ref = y[:, :2]
    # where σ is away from 0 the ODE is smooth and both RK4 solutions agree (measured 5e-11)
    smooth = np.abs(sigma_ref) > 1e-2
    np.testing.assert_allclose(r.internals["sigma"][smooth], sigma_ref[smooth], atol=1e-9)
    # σ reaches 0 in finite time (t ≈ 0.8 s on joint 2): sig^η is not Lipschitz there, RK4
    # drops to ~2nd order (measured 2.1e-6 at h = 1e-3, 5.2e-7 at h = 5e-4)
    np.testing.assert_allclose(r.internals["sigma"], sigma_ref, atol=1e-5)
    np.testing.assert_allclose(r.e1, y[:, 2:], atol=2e-7)  # measured 4.7e-8
