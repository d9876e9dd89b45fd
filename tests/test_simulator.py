"""Closed-loop simulation (issue 2, part 6): the paper scenario, modes, saturation, divergence."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pinocchio as pin
import pytest
from _truths import DE0, E0, KD, KP, PAPER_REF, Direct, analytic_error, closed_form, exact_scenario

import pinftc
from pinftc.controllers import AFTSMC, AFTSMCGains, ComputedTorque, Controller, Gains
from pinftc.errors import DivergenceError, ParameterError, UnknownControllerError


@pytest.fixture(scope="module")
def paper_run():
    """The full 10 s paper scenario with the paper's gains (docs/method.md §7), BS3, h = 5e-4."""
    return pinftc.simulate(pinftc.paper_scenario(), "aftsmc")


def window(result, start, stop):
    return (result.t >= start) & (result.t < stop)


def test_paper_scenario_is_finite_and_complete(paper_run):
    r = paper_run
    assert r.status == "completed"
    assert len(r) == 20001  # one sample per step, plus t = 0
    np.testing.assert_allclose(r.t[-1], 10.0)
    for name, arr in r.arrays().items():
        if arr.dtype != bool:
            assert np.all(np.isfinite(arr)), name
    np.testing.assert_allclose(r.q[0], [0.5, 0.5])
    np.testing.assert_allclose(r.e1[0], [0.5 - 0.0, 0.5 - 1.0])  # q_d(0) = [sin 0, cos 0]
    assert r.scenario["name"] == "paper-two-link"
    assert r.fault_onset == 5.0


def test_paper_scenario_tracks_before_the_fault(paper_run):
    """Paper gains: |e1| < 0.01 rad over [4, 5) s (docs/method.md §8 steady-state window)."""
    r = paper_run
    pre = window(r, 4.0, 5.0)
    assert np.abs(r.e1[pre]).max() < 0.01
    assert np.abs(r.e2[pre]).max() < 0.05
    # no overshoot: no joint's |e1| exceeds its initial 0.5 rad (measured max 0.5, at t = 0)
    assert np.all(np.abs(r.e1).max(axis=0) <= np.abs(r.e1[0]))


def test_paper_scenario_keeps_tracking_after_the_fault(paper_run):
    r = paper_run
    post = r.t >= 5.0
    assert np.abs(r.e1[post]).max() < 0.02
    assert np.abs(r.e1[window(r, 9.0, 10.01)]).max() < 0.01
    m = r.metrics()
    assert m["post_fault_steady_state_error_e1"] < 0.01
    assert m["steady_state_error_e1"] < 0.01


def test_paper_scenario_applies_the_fault_and_adapts(paper_run):
    """τ_a = (1 − 0.3 ω(t)) τ (S2, S3); ρ̂ never decreases without leakage (S12)."""
    r = paper_run
    omega = np.where(r.t < 5.0, 0.0, 1.0 - np.exp(-(r.t - 5.0)))
    np.testing.assert_allclose(r.tau_applied, (1 - 0.3 * omega)[:, None] * r.tau, rtol=1e-12)
    assert np.all(np.diff(r.rho_hat) >= 0)
    assert r.rho_hat[0] == 0.0 and r.rho_hat[-1] > 0
    np.testing.assert_array_equal(r.u_sw[0], 0.0)


def test_logged_internals_are_consistent_with_the_errors(paper_run):
    """σ = e2 + α e1 + β φ(e1) (S7), checked with the direct form of φ at every sample."""
    r = paper_run
    e1 = r.e1
    phi = np.sign(e1) * np.abs(e1) ** 0.1 * np.tanh(10 * np.abs(e1) ** 0.9)
    # measured max difference 8.5e-14 with |σ| <= 187 (round-off only)
    np.testing.assert_allclose(r.internals["sigma"], r.e2 + 0.02 * e1 + 200 * phi, atol=1e-12)
    # reference logged analytically (S4)
    np.testing.assert_allclose(r.q_ref, np.column_stack((np.sin(2 * r.t), np.cos(3 * r.t))))
    np.testing.assert_allclose(r.e1, r.q - r.q_ref, atol=1e-15)
    np.testing.assert_allclose(r.e2, r.v - r.v_ref, atol=1e-15)


def test_logged_acceleration_is_the_plants(paper_run):
    """Continuous mode: q̈ = aba(q, q̇, τ_a + τ_d) of the true model (S1) at logged samples."""
    r = paper_run
    robot = pinftc.load_robot("two_link")
    data = robot.model.createData()
    for k in (0, 1234, 10000, 15000, 20000):
        tau_d = np.array([2.0, 4.0]) * math.sin(math.pi * r.t[k])
        expected = pin.aba(robot.model, data, r.q[k], r.v[k], r.tau_applied[k] + tau_d)
        np.testing.assert_allclose(r.a[k], expected, rtol=1e-12)


def test_faster_fault_with_tuned_gains_keeps_tracking():
    """The paper's second experiment (ι = 10) with the tuned preset: tight tracking throughout."""
    scenario = pinftc.paper_scenario(fault_rate=10.0, duration=7.0)
    r = pinftc.simulate(scenario, "aftsmc", gains=AFTSMCGains.tuned())
    assert r.status == "completed"
    # measured max |e1|: 1.45e-6 rad on [1, 5) s, 1.33e-4 rad for t >= 5 s (7x / 3.8x margins)
    assert np.abs(r.e1[window(r, 1.0, 5.0)]).max() < 1e-5
    assert np.abs(r.e1[r.t >= 5.0]).max() < 5e-4


def short_paper(duration=2.0, **changes):
    return dataclasses.replace(pinftc.paper_scenario(duration=duration), **changes)


def test_sampled_mode_tracks():
    """Sampled mode (docs/method.md §3): T_c = 1e-3 s with ZOH and a backward-difference q̈."""
    scenario = short_paper(duration=2.0, mode=pinftc.SampledMode(period=1e-3))
    r = pinftc.simulate(scenario, "aftsmc", gains=AFTSMCGains.tuned())
    assert r.status == "completed" and len(r) == 4001
    assert np.abs(r.e1[r.t >= 1.0]).max() < 1e-3
    # zero-order hold: the commanded torque changes only at control instants (every 2 steps)
    changes = np.flatnonzero(np.any(np.diff(r.tau, axis=0) != 0, axis=1)) + 1
    assert changes.size > 100
    assert np.all(changes % 2 == 0)


def test_sampled_noise_is_seeded():
    def run(seed, noise=1e-3):
        mode = pinftc.SampledMode(
            period=1e-3, position_noise=noise, velocity_noise=noise, seed=seed
        )
        return pinftc.simulate(short_paper(duration=0.3, mode=mode), "aftsmc")

    a, b, c = run(7), run(7), run(8)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)
    assert np.abs(a.q - c.q).max() > 1e-9
    clean = run(7, noise=0.0)
    assert np.abs(a.tau - clean.tau).max() > 0


def test_saturation_clips_to_user_limits_and_is_logged():
    limits = np.array([300.0, 100.0])
    r = pinftc.simulate(short_paper(duration=0.5, saturation=limits), "aftsmc")
    assert np.all(np.abs(r.tau_applied) <= limits + 1e-12)  # no fault before 5 s
    expected = np.abs(r.tau) > limits
    np.testing.assert_array_equal(r.saturated, expected)
    assert expected.any(axis=0).all()  # both joints saturate in this run
    clipped = np.clip(r.tau, -limits, limits)
    np.testing.assert_array_equal(r.tau_applied, clipped)
    assert r.metrics()["saturation_duty"] == pytest.approx(np.mean(expected.any(axis=1)))
    # the plant receives the clipped torque (S1)
    robot = pinftc.load_robot("two_link")
    data = robot.model.createData()
    for k in np.flatnonzero(expected.any(axis=1))[::50]:
        tau_d = np.array([2.0, 4.0]) * math.sin(math.pi * r.t[k])
        acc = pin.aba(robot.model, data, r.q[k], r.v[k], clipped[k] + tau_d)
        np.testing.assert_allclose(r.a[k], acc, rtol=1e-12)


def test_saturation_from_urdf_effort_limits():
    r = pinftc.simulate(short_paper(duration=0.5, saturation="urdf"), "aftsmc")
    limits = np.array([1500.0, 500.0])  # urdf/two_link.urdf
    assert np.all(np.abs(r.tau_applied) <= limits)
    np.testing.assert_array_equal(r.saturated, np.abs(r.tau) > limits)
    assert r.saturated.any()


def test_no_saturation_by_default(paper_run):
    assert not paper_run.saturated.any()
    np.testing.assert_array_equal(
        paper_run.tau_applied[paper_run.t < 5.0], paper_run.tau[paper_run.t < 5.0]
    )


def test_velocity_bound_divergence_names_time_joint_and_keeps_the_partial_result():
    """Start on the reference; q̇_d2 = −3 sin 3t crosses 2.5 rad/s at t = asin(5/6)/3."""
    base = pinftc.paper_scenario(duration=1.0)
    qd0, vd0, _ = base.reference(0.0)
    scenario = dataclasses.replace(base, q0=qd0, v0=vd0, velocity_bound=2.5)
    with pytest.raises(DivergenceError) as info:
        pinftc.simulate(scenario, "aftsmc", gains=AFTSMCGains.tuned())
    err = info.value
    assert err.joint == "joint2"
    # the bound is checked once per step: the first step end at or after the crossing
    # (measured err.time − t_cross = 1.3e-4 s, step 5e-4 s)
    t_cross = math.asin(2.5 / 3) / 3
    assert t_cross <= err.time <= t_cross + scenario.step
    assert "exceeds the bound 2.5" in err.reason
    assert f"{err.time:.6g}" in str(err) and "joint2" in str(err)
    partial = err.result
    assert partial.status == "diverged"
    assert 0 < len(partial) < 2001
    np.testing.assert_allclose(partial.t[-1], err.time - scenario.step)
    assert np.abs(partial.v).max() <= 2.5
    for name, arr in partial.arrays().items():
        if arr.dtype != bool:
            assert np.all(np.isfinite(arr)), name
    # without raising, the same partial result comes back
    same = pinftc.simulate(scenario, "aftsmc", gains=AFTSMCGains.tuned(), raise_on_divergence=False)
    assert same.status == "diverged"
    assert "joint2" in same.message
    np.testing.assert_array_equal(same.t, partial.t)


class _Gains(Gains):
    pass


class NaNAfter(Controller):
    """A user controller that commands NaN on its second joint from t = 0.1 s."""

    name = "nan_after"
    label = "test"

    def torque(self, t, q, v, e1, e2, a_d, z):
        tau = self._rnea(q, v, a_d - 20 * e2 - 100 * e1)
        if t >= 0.1:
            tau = tau.copy()
            tau[1] = np.nan
        return tau, None


def test_non_finite_state_is_divergence(two_link):
    scenario = short_paper(duration=0.5)
    ctrl = NaNAfter(scenario.nominal, _Gains())
    with pytest.raises(DivergenceError) as info:
        pinftc.simulate(scenario, ctrl)
    err = info.value
    assert "non-finite" in err.reason
    assert 0.1 <= err.time <= 0.1 + 2 * scenario.step
    assert err.joint in ("joint1", "joint2")  # NaN torque spreads through M⁻¹
    assert np.all(np.isfinite(err.result.v))


def test_absurd_gains_diverge_with_an_error():
    """CTC with K_p = 1e8 and explicit Euler at h = 5e-4 is unstable (|1 + h λ| > 1)."""
    scenario = short_paper(duration=0.5, integrator="euler")
    with pytest.raises(DivergenceError) as info:
        pinftc.simulate(scenario, "ctc", gains={"kp": 1e8, "kd": 1.0})
    assert info.value.time < 0.5
    assert info.value.joint in ("joint1", "joint2")


@pytest.mark.filterwarnings(
    "ignore:reference leaves the limits"
)  # dynamics test, posture arbitrary
@pytest.mark.parametrize("controller", ["ctc", "aftsmc"])
def test_kinova_with_continuous_joints_simulates(kinova, controller):
    """nq = 9 != nv = 6: configurations move with pinocchio.integrate (S1, S4)."""
    n = kinova.nv
    ref = pinftc.references.SinusoidalReference(
        amplitude=np.full(n, 0.3), frequency=np.linspace(1.0, 2.0, n), offset=np.full(n, 0.5)
    )
    qd0, vd0, _ = ref(0.0)
    scenario = pinftc.Scenario(
        robot=kinova,
        nominal=kinova.scaled(0.98),
        reference=ref,
        q0=qd0 + 0.05,
        v0=vd0,
        duration=1.0,
        step=5e-4,
        faults=[pinftc.faults.LossOfEffectiveness(kappa=0.3, onset=0.5, rate=10.0)],
    )
    gains = AFTSMCGains.tuned() if controller == "aftsmc" else None
    r = pinftc.simulate(scenario, controller, gains=gains)
    assert r.status == "completed"
    assert r.q.shape == (2001, 9) and r.v.shape == (2001, 6)
    assert np.all(np.isfinite(r.q))
    # configurations stay on the manifold: each continuous joint's (cos, sin) has norm 1
    model = kinova.model
    for j in range(1, model.njoints):
        if model.nqs[j] == 2:
            i = model.idx_qs[j]
            np.testing.assert_allclose(np.linalg.norm(r.q[:, i : i + 2], axis=1), 1.0, atol=1e-9)
    assert np.abs(r.e1[-1]).max() < 0.15
    np.testing.assert_allclose(kinova.angles(r.q[-1]) - r.q_ref[-1], r.e1[-1], atol=1e-9)


def test_unknown_controller_name_lists_valid_ones():
    with pytest.raises(UnknownControllerError) as info:
        pinftc.simulate(short_paper(duration=0.1), "pid")
    assert "pid" in str(info.value)
    assert {"aftsmc", "ctc"} <= set(info.value.choices)
    assert info.value.choices == sorted(pinftc.CONTROLLERS)


def test_controller_instance_checks(panda):
    scenario = short_paper(duration=0.1)
    ctrl = AFTSMC(scenario.nominal)
    with pytest.raises(ParameterError, match="gains"):
        pinftc.simulate(scenario, ctrl, gains=AFTSMCGains.tuned())
    with pytest.raises(ParameterError, match="controller"):
        pinftc.simulate(scenario, ComputedTorque(panda))


def test_controller_instance_is_not_mutated_by_a_run():
    """Internal states live in z, integrated by the simulator: two runs are identical."""
    scenario = short_paper(duration=1.0)
    ctrl = AFTSMC(scenario.nominal, AFTSMCGains(lam=1.5, rho0=0.2))
    before = {k: v for k, v in vars(ctrl).items() if k != "_data"}
    first = pinftc.simulate(scenario, ctrl)
    second = pinftc.simulate(scenario, ctrl)
    for name, arr in first.arrays().items():
        np.testing.assert_array_equal(arr, second.arrays()[name], err_msg=name)
    after = {k: v for k, v in vars(ctrl).items() if k != "_data"}
    assert before.keys() == after.keys()
    for key, value in before.items():
        np.testing.assert_array_equal(
            np.asarray(value, dtype=object), np.asarray(after[key], dtype=object)
        )
    assert first.rho_hat[0] == 0.2
    # and the same as a fresh instance
    fresh = pinftc.simulate(scenario, AFTSMC(scenario.nominal, AFTSMCGains(lam=1.5, rho0=0.2)))
    np.testing.assert_array_equal(first.q, fresh.q)


def test_progress_is_reported_monotonically_up_to_one():
    seen = []
    pinftc.simulate(short_paper(duration=0.2), "ctc", progress=seen.append)
    assert seen[-1] == 1.0
    assert seen == sorted(seen)
    assert all(0.0 <= x <= 1.0 for x in seen)
    assert len(seen) > 10


def test_step_not_dividing_duration():
    """A duration that is not a whole number of steps is refused (it would end early);
    one that is gives the stored times exactly k h, ending at the duration."""
    with pytest.raises(pinftc.errors.ScenarioError, match="whole multiple of the step"):
        short_paper(duration=0.0107, step=1e-3)
    r = pinftc.simulate(short_paper(duration=0.011, step=1e-3), "ctc")
    assert len(r) == 12
    np.testing.assert_allclose(r.t, np.arange(12) * 1e-3, rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    ("changes", "problem"),
    [
        ({"q0": np.zeros(3)}, "q0 must have 2 entries"),
        ({"v0": [np.nan, 0.0]}, "v0 must be finite"),
        ({"duration": -1.0}, "duration must be a finite number > 0"),
        ({"step": 0.0}, "step must be a finite number > 0"),
        ({"step": 0.5, "duration": 0.1}, "step must be <= duration"),
        ({"velocity_bound": math.inf}, "velocity_bound"),
        ({"mode": "discrete"}, "mode must be 'continuous' or a SampledMode"),
        ({"mode": pinftc.SampledMode(period=7.5e-4)}, "whole multiple of the step"),
        ({"mode": pinftc.SampledMode(period=1e-3, velocity_noise=-1.0)}, "velocity_noise"),
        ({"saturation": [10.0, -1.0]}, "saturation must be 2 limits > 0"),
        ({"saturation": "effort"}, "saturation must be None, 'urdf'"),
        (
            {"disturbance": pinftc.disturbances.SinusoidalDisturbance(amplitude=[1.0, 2.0, 3.0])},
            "disturbance",
        ),
    ],
)
def test_scenario_validation_lists_the_problem(changes, problem):
    base = pinftc.paper_scenario(duration=0.1)
    with pytest.raises(pinftc.errors.ScenarioError) as info:
        dataclasses.replace(base, **changes)
    assert any(problem in p for p in info.value.problems), info.value.problems


def test_scenario_lists_every_problem_at_once():
    base = pinftc.paper_scenario(duration=0.1)
    with pytest.raises(pinftc.errors.ScenarioError) as info:
        dataclasses.replace(base, q0=[0.0], duration=-1.0, integrator="ode45")
    assert len(info.value.problems) == 3
    assert "3 problem(s)" in str(info.value)


def test_nominal_must_have_the_plants_joints(panda):
    base = pinftc.paper_scenario(duration=0.1)
    with pytest.raises(pinftc.errors.ScenarioError, match="nominal"):
        dataclasses.replace(base, nominal=panda)


def test_continuous_mode_feeds_the_plants_acceleration_into_s(paper_run):
    """s (S9) at each logged sample equals the manifold evaluated with ė2 = q̈_plant − q̈_d."""
    r = paper_run
    direct = Direct(r_nominal(), 0.02, 200.0, 0.9, 10.0, 0.1, 0.01, 0.5, 1.0, 1.0)
    rows = np.arange(0, len(r), 997)
    expected = direct.manifold(r.e1[rows], r.e2[rows], r.a[rows] - r.a_ref[rows])
    # measured max difference 4.5e-13 with |s| <= 8.3 (round-off only)
    np.testing.assert_allclose(r.internals["s"][rows], expected, rtol=1e-12, atol=1e-11)


def r_nominal():
    return pinftc.load_robot("two_link").scaled(0.98)


def test_sampled_mode_states_advance_by_forward_euler_with_backward_difference_acceleration():
    """Sampled mode (method §3): q̈ ≈ (q̇_k − q̇_{k−1}) / T_c enters s; z += T_c ż (S11, S12)."""
    period, step = 1e-3, 5e-4
    scenario = short_paper(duration=0.3, mode=pinftc.SampledMode(period=period))
    gains = AFTSMCGains.tuned()
    r = pinftc.simulate(scenario, "aftsmc", gains=gains)
    g = gains
    direct = Direct(
        r_nominal(), g.alpha, g.beta, g.lam, g.k, g.c1, g.c2, g.eta, g.epsilon, g.iota_a
    )
    ratio = round(period / step)
    for k in range(2 * ratio, len(r) - ratio, 37 * ratio):
        de2 = (r.v[k] - r.v[k - ratio]) / period - r.a_ref[k]
        s = direct.manifold(r.e1[k], r.e2[k], de2)
        # backward difference amplifies round-off by 1/T_c: measured max difference 4.8e-14
        np.testing.assert_allclose(r.internals["s"][k], s, rtol=1e-12, atol=1e-11)
        rho = r.rho_hat[k]
        du, drho = direct.state_derivative(r.e1[k], r.e2[k], de2, rho)
        np.testing.assert_allclose(r.u_sw[k + ratio] - r.u_sw[k], period * du, rtol=1e-12)
        np.testing.assert_allclose(r.rho_hat[k + ratio] - rho, period * drho, rtol=1e-9)
        # z only changes at control instants (logged from the step after the update)
        np.testing.assert_array_equal(r.controller_state[k + 1], r.controller_state[k + ratio])


@pytest.mark.parametrize("integrator", ["rk4"])
def test_sampled_ctc_converges_to_the_analytic_error_at_first_order(two_link, integrator):
    """Zero-order hold over T_c perturbs S21 by O(T_c): halving T_c halves the error."""
    errors = []
    for period in (2e-3, 1e-3):
        scenario = dataclasses.replace(
            exact_scenario(two_link, PAPER_REF, E0, DE0, step=5e-4, integrator=integrator),
            mode=pinftc.SampledMode(period=period),
        )
        r = pinftc.simulate(
            scenario, ComputedTorque(two_link, pinftc.controllers.ComputedTorqueGains(kp=KP, kd=KD))
        )
        errors.append(np.abs(r.e1 - analytic_error(r.t, E0, DE0, KP, KD)).max())
    assert errors[0] < 5e-3
    assert math.log2(errors[0] / errors[1]) == pytest.approx(1.0, abs=0.15), errors


def test_adaptive_gain_is_the_integral_of_the_manifold_norm(paper_run):
    """(S12) ρ̂(t) = ρ̂_0 + ∫ ‖s‖ / ι_a dt, checked by the trapezoid rule on the logged s."""
    r = paper_run
    norm_s = np.linalg.norm(r.internals["s"], axis=1)
    integral = np.concatenate(([0.0], np.cumsum(0.5 * (norm_s[1:] + norm_s[:-1]) * np.diff(r.t))))
    # s chatters (sign(s1) flips at ~half the steps once sliding), so the sample trapezoid
    # and the BS3 stage quadrature differ by O(h · jump): measured 1.6e-4 relative.
    np.testing.assert_allclose(r.rho_hat, integral, rtol=1e-3, atol=1e-6)


@pytest.mark.parametrize("time_constant", [0.0, 5e-3])
def test_sampled_acceleration_filter(time_constant):
    """q̈ estimate = first-order low-pass (blend T_c/(T_c + T_f)) of the backward difference."""
    period, step = 1e-3, 5e-4
    mode = pinftc.SampledMode(period=period, acceleration_filter=time_constant)
    g = AFTSMCGains.tuned()
    r = pinftc.simulate(short_paper(duration=0.2, mode=mode), "aftsmc", gains=g)
    direct = Direct(
        r_nominal(), g.alpha, g.beta, g.lam, g.k, g.c1, g.c2, g.eta, g.epsilon, g.iota_a
    )
    ratio = round(period / step)
    blend = period / (period + time_constant)
    a_filtered = np.zeros(2)
    for k in range(0, len(r) - 1, ratio):
        a_est = np.zeros(2) if k == 0 else (r.v[k] - r.v[k - ratio]) / period
        a_filtered = a_filtered + blend * (a_est - a_filtered)
        s = direct.manifold(r.e1[k], r.e2[k], a_filtered - r.a_ref[k])
        # round-off amplified by 1/T_c: measured 1.8e-13 (T_f = 0), 1.4e-13 (T_f = 5 ms)
        np.testing.assert_allclose(r.internals["s"][k], s, rtol=1e-12, atol=1e-11, err_msg=str(k))


def test_paper_scenario_matches_spec_section_7():
    s = pinftc.paper_scenario()
    assert s.robot.name == "two_link" and s.robot.gravity == 9.8
    assert s.nominal.inertia_scale == pytest.approx(0.98)
    np.testing.assert_array_equal(s.q0, [0.5, 0.5])
    np.testing.assert_array_equal(s.v0, [0.0, 0.0])
    assert (s.duration, s.step, s.integrator) == (10.0, 5e-4, "bs3")
    assert s.mode == "continuous" and s.saturation is None and s.friction is None
    (fault,) = s.faults
    assert isinstance(fault, pinftc.faults.LossOfEffectiveness)
    assert (fault.kappa, fault.onset, fault.rate, fault.joints) == (0.3, 5.0, 1.0, None)
    t = 0.7
    np.testing.assert_allclose(s.reference(t)[0], [math.sin(2 * t), math.cos(3 * t)])
    np.testing.assert_allclose(
        s.disturbance(t, s.q0, s.v0), [2 * math.sin(math.pi * t), 4 * math.sin(math.pi * t)]
    )
    fast = pinftc.paper_scenario(fault_rate=10.0)
    assert fast.faults[0].rate == 10.0 and fast.name != s.name


def test_sampled_mode_fault_acts_on_the_held_torque():
    """ZOH: τ is held between control instants while ω(t) keeps evolving (S2, S3)."""
    fault = pinftc.faults.LossOfEffectiveness(kappa=0.4, onset=0.1, rate=20.0)
    scenario = short_paper(duration=0.3, faults=(fault,), mode=pinftc.SampledMode(period=2e-3))
    r = pinftc.simulate(scenario, "aftsmc", gains=AFTSMCGains.tuned())
    omega = np.where(r.t < 0.1, 0.0, 1.0 - np.exp(-20.0 * (r.t - 0.1)))
    np.testing.assert_allclose(r.tau_applied, (1 - 0.4 * omega)[:, None] * r.tau, rtol=1e-12)
    held = np.arange(len(r) - 1) % 4 != 3  # 4 steps per period: τ changes only at instants
    np.testing.assert_array_equal(r.tau[1:][held], r.tau[:-1][held])


class ZeroTorque(Controller):
    """τ = 0: the plant alone."""

    name = "zero"
    label = "zero torque"

    def torque(self, t, q, v, e1, e2, a_d, z):
        return np.zeros(self.n), None


def _energy(robot, q, v):
    model = robot.model
    data = model.createData()
    kinetic = pin.computeKineticEnergy(model, data, q, v)
    return kinetic + pin.computePotentialEnergy(model, data, q)


def test_free_two_link_conserves_the_closed_form_energy(two_link):
    """τ = 0, no friction: E = ½ q̇ᵀM q̇ + g(m1 r1 sin q1 + m2 (r1 sin q1 + r2 sin(q1+q2)))."""
    scenario = dataclasses.replace(
        pinftc.paper_scenario(duration=2.0),
        faults=(),
        disturbance=pinftc.disturbances.NoDisturbance(),
    )
    scenario = dataclasses.replace(scenario, integrator="rk4", step=1e-3, v0=np.array([1.0, -2.0]))
    r = pinftc.simulate(scenario, ZeroTorque(scenario.nominal, _Gains()))
    energy = []
    for q, v in zip(r.q, r.v, strict=True):
        mass, _, _ = closed_form(q, v, 10.0, 1.0)
        height = 10.0 * np.sin(q[0]) + 1.0 * (np.sin(q[0]) + np.sin(q[0] + q[1]))
        energy.append(0.5 * v @ mass @ v + 9.8 * height)
    energy = np.array(energy)
    assert np.ptp(r.q[:, 1]) > 1.0  # it really swings
    assert np.abs(energy - energy[0]).max() < 1e-8 * np.abs(energy).max()  # measured 6e-10


@pytest.mark.filterwarnings(
    "ignore:reference leaves the limits"
)  # dynamics test, posture arbitrary
def test_free_kinova_conserves_energy_and_friction_dissipates_it(kinova):
    """nq != nv: the plant integration on the manifold (pinocchio.integrate) conserves E."""
    n = kinova.nv
    ref = pinftc.references.SinusoidalReference(amplitude=np.zeros(n), frequency=np.ones(n))
    base = pinftc.Scenario(
        robot=kinova,
        nominal=kinova,
        reference=ref,
        q0=np.array([0.3, 2.5, 1.5, -2.8, 1.0, 0.4]),
        v0=np.array([1.0, -0.5, 0.8, 2.0, -1.0, 3.0]),
        duration=0.5,
        step=5e-4,
        integrator="rk4",
    )
    free = pinftc.simulate(base, ZeroTorque(kinova, _Gains()))
    energy = np.array([_energy(kinova, q, v) for q, v in zip(free.q, free.v, strict=True)])
    assert np.abs(energy - energy[0]).max() < 1e-7 * (1 + abs(energy[0]))  # measured 6e-7
    damped = dataclasses.replace(
        base, friction=pinftc.disturbances.Friction(viscous=np.full(n, 0.05), coulomb=np.zeros(n))
    )
    r = pinftc.simulate(damped, ZeroTorque(kinova, _Gains()))
    energy = np.array([_energy(kinova, q, v) for q, v in zip(r.q, r.v, strict=True)])
    assert np.all(np.diff(energy) < 1e-9)
    assert energy[-1] < energy[0] - 1e-3
