"""Defaults for any arm (pinftc.defaults): home, reference, gain heuristic, default scenario.

The tracking tests are the acceptance test of issue 4, part 4: on panda, ur5 and kinova
(nq != nv) the default scenario with heuristic AFTSMC gains keeps tracking through a 30 %
loss of effectiveness (S2, S3) on every joint and on single joints, does not diverge,
and stays inside the URDF torque limits with saturation on.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from _truths import closed_form

import pinftc
from pinftc import _kernels
from pinftc.defaults import (
    GainHeuristic,
    acceleration_demand,
    angle_limits,
    available_acceleration,
    bandwidth,
    default_reference,
    default_scenario,
    heuristic_gains,
    home_posture,
    reference_limit_violations,
    warn_reference_limits,
)
from pinftc.errors import ParameterError, PinftcWarning
from pinftc.robot import EXAMPLE_ROBOTS

ARMS = sorted(EXAMPLE_ROBOTS)

# Acceptance tolerance on |e1| after the fault [rad] (0.06 degrees); the metric band is 0.01.
TRACKING_TOLERANCE = 1e-3


def _two_link_closed_form(q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """docs/method.md §7 (paper eq. 30): M(q) and C(q, q̇) q̇ + G(q) of the two-link arm."""
    mass, coriolis, gravity = closed_form(q, v, 10.0, 1.0)
    return mass, coriolis + gravity


# --------------------------------------------------------------------------- postures
def test_angle_limits_match_the_urdf_and_continuous_joints_are_unbounded(panda, kinova) -> None:
    lower, upper = angle_limits(panda)
    tree = ET.parse(panda.urdf_path)
    for i, name in enumerate(panda.joint_names):
        limit = tree.find(f".//joint[@name='{name}']/limit")
        assert limit is not None
        assert lower[i] == pytest.approx(float(limit.get("lower")))
        assert upper[i] == pytest.approx(float(limit.get("upper")))
    k_lower, k_upper = angle_limits(kinova)
    tree = ET.parse(kinova.urdf_path)
    for i, name in enumerate(kinova.joint_names):
        kind = tree.find(f".//joint[@name='{name}']").get("type")
        if kind == "continuous":
            assert k_lower[i] == -np.inf and k_upper[i] == np.inf
        else:
            assert np.isfinite(k_lower[i]) and np.isfinite(k_upper[i])
    assert np.sum(np.isinf(k_upper)) == kinova.nq - kinova.nv  # one per continuous joint


@pytest.mark.parametrize("name", ARMS)
def test_home_and_default_reference_stay_inside_limits(name: str) -> None:
    robot = pinftc.load_robot(name)
    home = home_posture(robot)
    lower, upper = angle_limits(robot)
    assert np.all(home > lower) and np.all(home < upper)
    ref = default_reference(robot)
    t = np.linspace(0.0, 30.0, 3001)
    qd = np.array([ref(float(x))[0] for x in t])
    vd = np.array([ref(float(x))[1] for x in t])
    assert np.all(qd >= lower + 0.05 - 1e-12) and np.all(qd <= upper - 0.05 + 1e-12)
    vmax = robot.velocity_limit
    limited = vmax > 0
    assert np.all(np.abs(vd[:, limited]) <= 0.5 * vmax[limited] + 1e-12)
    assert reference_limit_violations(robot, ref, 30.0) == []


def test_panda_home_is_the_ready_posture(panda) -> None:
    assert home_posture(panda) == pytest.approx([0, -0.785, 0, -2.356, 0, 1.571, 0.785])


def test_default_reference_rejects_a_home_outside_the_limits(panda) -> None:
    home = home_posture(panda)
    home[3] = 0.5  # panda_joint4 lives in [-3.07, -0.07]
    with pytest.raises(ParameterError, match=r"home\[3\] \(panda_joint4\)"):
        default_reference(panda, home=home)


def test_default_reference_takes_a_per_joint_amplitude(panda) -> None:
    """A_i = min(amplitude_i, room_i - 0.05, 0.5 v_max,i / ω_i), room from the URDF limits."""
    tree = ET.parse(panda.urdf_path)
    limit4 = tree.find(".//joint[@name='panda_joint4']/limit")
    assert limit4 is not None
    lower4, upper4 = float(limit4.get("lower")), float(limit4.get("upper"))
    home = home_posture(panda)
    room4 = min(home[3] - lower4, upper4 - home[3]) - 0.05  # 0.666 rad for the ready posture
    vmax4 = float(limit4.get("velocity"))
    assert room4 < 0.5 * vmax4 / 1.51  # ω_4 = 1 + 0.17 * 3: the room is what binds
    wanted = [0.1, 0.05, 0.02, 1.0, 0.1, 0.1, 0.1]
    ref = default_reference(panda, amplitude=wanted)
    assert ref.amplitude == pytest.approx([0.1, 0.05, 0.02, room4, 0.1, 0.1, 0.1])
    # One number is every joint's amplitude.
    assert default_reference(panda, amplitude=0.1).amplitude == pytest.approx(
        default_reference(panda, amplitude=[0.1] * 7).amplitude
    )
    with pytest.raises(ParameterError, match=r"amplitude must be a number or 7 numbers"):
        default_reference(panda, amplitude=[0.1, 0.1])
    with pytest.raises(ParameterError, match=r"amplitude must be finite numbers > 0"):
        default_reference(panda, amplitude=[0.1, 0.1, 0.1, -0.1, 0.1, 0.1, 0.1])


# --------------------------------------------------------------------------- heuristic
def test_available_acceleration_matches_the_two_link_closed_form(two_link) -> None:
    home = np.zeros(2)
    mass, bias = _two_link_closed_form(home, np.zeros(2))  # bias = G at rest
    a_avail, a_gravity, limit = available_acceleration(two_link, home)
    assert limit == pytest.approx([1500.0, 500.0])
    expected = (limit - np.abs(bias)) / np.abs(mass).sum(axis=1)
    assert a_avail == pytest.approx(expected, rel=1e-12)
    assert a_gravity == pytest.approx(np.abs(np.linalg.solve(mass, bias)), rel=1e-12)


def test_acceleration_demand_matches_the_two_link_closed_form(two_link) -> None:
    ref = pinftc.references.SinusoidalReference(
        amplitude=[0.3, 0.2], frequency=[1.0, 1.5], offset=[0.4, 0.8]
    )
    samples = 201
    peak, rate = acceleration_demand(two_link, ref, horizon=5.0, samples=samples)
    t = np.linspace(0.0, 5.0, samples)
    parts = []
    for x in t:
        qd, vd, ad = ref(float(x))
        mass, bias = _two_link_closed_form(qd, vd)
        tau = mass @ ad + bias
        parts.append(np.linalg.inv(mass) * tau[None, :])
    parts = np.array(parts)
    assert peak == pytest.approx(np.abs(parts).sum(axis=2).max(axis=0), rel=1e-9)
    expected_rate = np.abs(np.diff(parts, axis=0)).sum(axis=2).max(axis=0) / (t[1] - t[0])
    assert rate == pytest.approx(expected_rate, rel=1e-6)
    # D bounds the acceleration lost when any one joint loses all its torque.
    for j in range(2):
        assert np.all(np.abs(parts[:, :, j]) <= peak + 1e-12)


def test_heuristic_gains_give_the_designed_linear_rate(panda) -> None:
    h = GainHeuristic()
    gains = heuristic_gains(panda, heuristic=h)
    omega = bandwidth(panda, h)
    assert np.all((omega >= h.omega_min) & (omega <= h.omega_max))
    assert gains.c1 == pytest.approx(omega)
    # On sigma = 0 (S7) near e1 = 0: de1/dt = -(alpha + beta phi'(0)) e1; phi'(0) = k (S6).
    n = panda.nv
    lam, k = np.full(n, gains.lam), np.full(n, gains.k)
    e = np.full(n, 1e-7)
    phi, dphi = _kernels.practical_sliding_function(e, lam, k)
    assert dphi == pytest.approx(k, rel=1e-9)
    rate = (gains.alpha * e + gains.beta * phi) / e
    assert rate == pytest.approx(omega, rel=1e-6)
    assert 1 < gains.lam < 2 and 0 < gains.eta < 1  # the proof's ranges (Interpretations 1-2)


def test_bandwidth_follows_the_effort_headroom(panda) -> None:
    """ω = sqrt(f a_avail / e_design) where not clipped."""
    h = GainHeuristic(omega_min=0.1, omega_max=1e6)
    a_avail, _, _ = available_acceleration(panda)
    assert bandwidth(panda, h) == pytest.approx(np.sqrt(h.fraction * a_avail / h.design_error))
    # Halving every effort limit lowers every bandwidth.
    weak = panda.model.copy()
    weak.effortLimit = panda.model.effortLimit * 0.5
    weaker = pinftc.RobotModel(weak, panda.name, panda.urdf_path)
    assert np.all(bandwidth(weaker, h) < bandwidth(panda, h))


def test_gain_heuristic_rejects_bad_parameters() -> None:
    with pytest.raises(ParameterError, match="fraction"):
        GainHeuristic(fraction=1.5)
    with pytest.raises(ParameterError, match="omega_max"):
        GainHeuristic(omega_min=10, omega_max=5)
    with pytest.raises(ParameterError, match="design_error"):
        GainHeuristic(design_error=float("nan"))


# --------------------------------------------------------------------------- limits warning
def test_reference_leaving_a_limit_warns_with_the_time(panda) -> None:
    home = home_posture(panda)
    upper = angle_limits(panda)[1][3]  # panda_joint4: -0.0698 rad
    amp, omega = 2.4, 1.0
    ref = pinftc.references.SinusoidalReference(
        amplitude=np.where(np.arange(7) == 3, amp, 0.0), frequency=omega, offset=home
    )
    crossing = math.asin((upper - home[3]) / amp) / omega  # analytic first crossing
    with pytest.warns(PinftcWarning, match=r"panda_joint4.*at t = ") as record:
        warn_reference_limits(panda, ref, 5.0)
    assert len(record) == 1
    ((joint, t, value, _, hi),) = reference_limit_violations(panda, ref, 5.0)
    assert joint == "panda_joint4" and value > hi
    assert crossing <= t <= crossing + 0.01


# --------------------------------------------------------------------------- acceptance
def _track(name, joints, *, duration: float = 3.0, onset: float = 1.0):
    scenario = default_scenario(
        name, duration=duration, fault_onset=onset, fault_joints=joints, fault_rate=1.0
    )
    gains = heuristic_gains(scenario.nominal, scenario.reference)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PinftcWarning)  # the defaults must not need any excuse
        result = pinftc.simulate(scenario, pinftc.AFTSMC(scenario.nominal, gains))
    return scenario, result


def _check_tracking(scenario, result, joints) -> float:
    assert result.status == "completed"
    onset = scenario.faults[0].onset
    post = result.t >= onset
    post_error = float(np.abs(result.e1[post]).max())
    assert np.all(np.isfinite(result.q)) and np.all(np.isfinite(result.controller_state))
    assert post_error < TRACKING_TOLERANCE
    # Saturation on: nothing beyond the URDF limits, and the defaults never need to clip.
    limits = scenario.torque_limits()
    assert np.all(np.abs(result.tau_applied) <= limits + 1e-9)
    assert result.metrics()["saturation_duty"] == 0.0
    # The fault really acts: at the end the faulty joints receive (1 - 0.3 ω(t)) τ.
    idx = [scenario.robot.joint_index(j) for j in joints] if joints else range(scenario.robot.nv)
    omega = -math.expm1(-(result.t[-1] - onset))
    for i in idx:
        assert result.tau_applied[-1, i] == pytest.approx((1 - 0.3 * omega) * result.tau[-1, i])
    return post_error


@pytest.mark.parametrize(
    ("name", "joints"),
    [
        ("panda", None),
        ("ur5", None),
        ("ur5", ["shoulder_lift_joint"]),
        ("kinova", None),
        ("kinova", ["j2s6s200_joint_3"]),
    ],
)
def test_default_scenario_tracks_through_a_30_percent_fault(name, joints) -> None:
    """The whole default run (10 s, fault at 5 s), as ``pinftc run --robot NAME`` does it."""
    scenario, result = _track(name, joints, duration=10.0, onset=5.0)
    assert scenario.duration == default_scenario(name).duration
    assert scenario.robot.name == name
    _check_tracking(scenario, result, joints)


# Every listed arm x every single joint (and all joints), as ``pinftc robots`` lists them.
# Short runs: 2.5 s with the default fault (30 %, ι = 1 s⁻¹) from 0.5 s, so ω reaches 0.86 and
# the fault acts for 2 s, 10 time constants of the slowest loop (ω_min = 5 rad/s). The one
# failure found (xarm7, fault on joint1 at its old mid-limit home) left 1e-4 rad within
# 0.3 s of the onset and reached 0.04 rad by 1 s, so a loss of stability shows well inside
# this window. Measured here: worst 1.5e-4 rad (double_pendulum, joint1); the full 10-s
# default runs (fault at 5 s) measured 2.7e-4 rad, the same arm and joint.
LISTED = pinftc.robot_names()
SWEEP = [(arm, joint) for arm in LISTED for joint in (None, *pinftc.load_robot(arm).joint_names)]


@pytest.mark.parametrize(("name", "joint"), SWEEP, ids=[f"{a}-{j or 'all'}" for a, j in SWEEP])
def test_every_listed_arm_tracks_through_a_fault_on_any_single_joint(name, joint) -> None:
    joints = None if joint is None else [joint]
    scenario, result = _track(name, joints, duration=2.5, onset=0.5)
    assert pinftc.feasibility(scenario).feasible  # the defaults are feasible (S26)
    _check_tracking(scenario, result, joints)


def test_the_sweep_covers_every_listed_arm() -> None:
    from pinftc.robots_catalog import robot_catalog

    listed = {entry.name for entry in robot_catalog() if entry.ok}
    assert listed == set(LISTED) and len(SWEEP) == sum(1 + e.nv for e in robot_catalog())


def test_computed_torque_does_much_worse_on_the_same_fault() -> None:
    """The acceptance tolerance discriminates: a model-based PD law misses it."""
    scenario = default_scenario("panda", duration=3.0, fault_onset=1.0)
    ctc = pinftc.simulate(scenario, "ctc", gains={"kp": 400.0, "kd": 40.0})
    post = ctc.t >= 1.0
    assert np.abs(ctc.e1[post]).max() > 10 * TRACKING_TOLERANCE


def test_default_scenario_settings(kinova) -> None:
    scenario = default_scenario(kinova, duration=4.0)
    assert scenario.nominal.inertia_scale == pytest.approx(0.95)
    assert scenario.saturation == "urdf"
    (fault,) = scenario.faults
    assert isinstance(fault, pinftc.faults.LossOfEffectiveness)
    assert fault.onset == 2.0 and fault.joints is None and float(fault.kappa) == 0.3
    qd0, vd0, _ = scenario.reference(0.0)
    assert scenario.q0 == pytest.approx(qd0) and scenario.v0 == pytest.approx(vd0)
    assert default_scenario(kinova, fault_kappa=0.0).faults == ()


# --------------------------------------------------------------------------- feasibility (S26)
def _talos_left_arm() -> pinftc.RobotModel:
    from pinftc.robot import example_robot_data_share

    share = example_robot_data_share()
    assert share is not None  # example-robot-data is a dependency
    robots = share / "example-robot-data" / "robots"
    return pinftc.load_robot(
        robots / "talos_data/robots/talos_left_arm.urdf", package_dirs=[robots]
    )


def test_an_infeasible_home_is_moved_to_a_feasible_one() -> None:
    """talos_left_arm (issue 10): at mid-limits gravity takes 97 % of the shoulder's effort, so
    after a 30 % loss no controller can hold it; the default scenario moves home instead."""
    from pinftc.defaults import feasible_home, gravity_load

    arm = _talos_left_arm()
    assert gravity_load(arm, home_posture(arm), kappa=0.0) == pytest.approx(0.97, abs=0.01)
    plain = dataclasses.replace(
        default_scenario(arm, duration=4.0, fault_kappa=0.0),
        faults=(pinftc.faults.LossOfEffectiveness(onset=2.0, kappa=0.3),),
    )
    assert not pinftc.feasibility(plain).feasible
    moved = feasible_home(arm)
    assert gravity_load(arm, moved) < 1.0 < gravity_load(arm, home_posture(arm))
    scenario, result = _track(arm, None, duration=3.0, onset=1.0)
    assert pinftc.feasibility(scenario).feasible
    assert scenario.reference.offset == pytest.approx(moved)
    _check_tracking(scenario, result, None)


def test_no_feasible_home_is_said(two_link) -> None:
    """Joint limits that keep the two-link arm near horizontal and efforts under its gravity
    load (117.6 N m at q = 0): every posture is infeasible, and default_scenario says so."""
    model = two_link.model.copy()
    model.lowerPositionLimit[:] = -0.3
    model.upperPositionLimit[:] = 0.3
    model.effortLimit[:] = [100.0, 20.0]
    weak = pinftc.RobotModel(model, "weak_two_link", two_link.urdf_path)
    with pytest.warns(PinftcWarning, match=r"weak_two_link: no home posture.*INFEASIBLE on joint"):
        scenario = default_scenario(weak, duration=2.0)
    assert not pinftc.feasibility(scenario).feasible
