"""The shipped two-link URDF against the closed form of docs/method.md §7 (paper eq. 30).

Independent truth: the closed-form M, C, G of the planar arm with point masses at the link
tips, written out from docs/method.md in tests/_truths.py, compared with Pinocchio's CRBA,
nonLinearEffects and computeGeneralizedGravity on the URDF (S1) at many random states.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from _truths import G0, closed_form

import pinftc


def pinocchio_terms(robot, q, v):
    model = robot.model
    data = model.createData()
    mass = pin.crba(model, data, q).copy()
    mass = np.triu(mass) + np.triu(mass, 1).T  # crba fills the upper triangle
    nle = pin.nonLinearEffects(model, data, q, v).copy()
    grav = pin.computeGeneralizedGravity(model, data, q).copy()
    return mass, nle - grav, grav


def assert_terms_match_closed_form(robot, q, v, m1, m2):
    """Pinocchio's M, C q̇, G on ``robot`` equal the closed form with masses m1, m2 [kg]."""
    m_ref, cv_ref, g_ref = closed_form(q, v, m1, m2)
    m_pin, cv_pin, g_pin = pinocchio_terms(robot, q, v)
    np.testing.assert_allclose(m_pin, m_ref, rtol=0, atol=1e-12)
    np.testing.assert_allclose(cv_pin, cv_ref, rtol=0, atol=1e-11)
    np.testing.assert_allclose(g_pin, g_ref, rtol=0, atol=1e-11)


def random_states(rng, count=200, speed=5.0):
    qs = rng.uniform(-np.pi, np.pi, size=(count, 2))
    vs = rng.uniform(-speed, speed, size=(count, 2))
    return zip(qs, vs, strict=True)


def test_two_link_shape_and_gravity(two_link):
    assert two_link.nq == two_link.nv == 2
    assert two_link.joint_names == ("joint1", "joint2")
    assert two_link.gravity == pytest.approx(9.8, abs=0)  # paper Table 1
    assert two_link.is_euclidean


def test_mass_coriolis_gravity_match_closed_form(two_link, rng):
    """M = crba, C q̇ = nle − G, G = computeGeneralizedGravity (S1; docs/method.md §7)."""
    for q, v in random_states(rng):
        assert_terms_match_closed_form(two_link, q, v, 10.0, 1.0)


def test_forward_dynamics_matches_closed_form(two_link, rng):
    """aba(q, q̇, τ) = M⁻¹(τ − C q̇ − G), with M, C, G from the closed form."""
    model = two_link.model
    data = model.createData()
    for q, v in random_states(rng, count=50):
        tau = rng.uniform(-100, 100, size=2)
        m_ref, cv_ref, g_ref = closed_form(q, v, 10.0, 1.0)
        expected = np.linalg.solve(m_ref, tau - cv_ref - g_ref)
        np.testing.assert_allclose(pin.aba(model, data, q, v, tau), expected, rtol=1e-10, atol=1e-9)


def test_gravity_is_measured_from_horizontal(two_link):
    """At q = 0 both links are horizontal: full gravity torque; at q1 = π/2 joint 1 has none."""
    _, _, g_pin = pinocchio_terms(two_link, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(g_pin, [(10 + 1) * G0 + G0, G0], atol=1e-12)
    _, _, g_up = pinocchio_terms(two_link, np.array([np.pi / 2, 0.0]), np.zeros(2))
    np.testing.assert_allclose(g_up, [0.0, 0.0], atol=1e-12)


def test_nominal_scaled_model_matches_closed_form(two_link, rng):
    """S1 'Model uncertainty': nominal = 0.98 × inertias, i.e. m1 = 9.8, m2 = 0.98."""
    nominal = two_link.scaled(0.98)
    assert nominal.inertia_scale == pytest.approx(0.98)
    masses = [nominal.model.inertias[j].mass for j in (1, 2)]
    np.testing.assert_allclose(masses, [9.8, 0.98], rtol=1e-15)
    for q, v in random_states(rng, count=100):
        assert_terms_match_closed_form(nominal, q, v, 9.8, 0.98)
    # scaling never touches the plant
    np.testing.assert_allclose([two_link.model.inertias[j].mass for j in (1, 2)], [10.0, 1.0])


def test_scaled_twice_composes(two_link):
    twice = two_link.scaled(0.5).scaled(0.5)
    assert twice.inertia_scale == pytest.approx(0.25)
    np.testing.assert_allclose(twice.model.inertias[1].mass, 2.5)


def test_panda_mass_matrix_symmetric_positive_definite(panda, rng):
    model = panda.model
    data = model.createData()
    lo, hi = panda.lower_position_limit, panda.upper_position_limit
    for _ in range(50):
        q = rng.uniform(lo, hi)
        upper = pin.crba(model, data, q).copy()
        full = np.triu(upper) + np.triu(upper, 1).T
        # Symmetry check on an independent build: M = J-weighted sum is symmetric, so
        # the columns of M equal RNEA(q, 0, e_i) − G.
        grav = pin.computeGeneralizedGravity(model, data, q).copy()
        cols = np.column_stack([pin.rnea(model, data, q, np.zeros(7), e) - grav for e in np.eye(7)])
        np.testing.assert_allclose(cols, cols.T, atol=1e-10)
        np.testing.assert_allclose(full, cols, atol=1e-10)
        assert np.linalg.eigvalsh(full)[0] > 0


def test_nominal_from_a_second_urdf_keeps_the_plants_kinematics(two_link, rng):
    """S1: a second URDF's inertias (12 kg, 1.5 kg) on the plant's kinematics (r1 = 1 m;
    the second file places joint 2 at 1.2 m, which must not leak into the nominal model)."""
    from pathlib import Path

    heavy = pinftc.load_robot(Path(__file__).parent / "data" / "two_link_heavy.urdf", gravity=9.8)
    nominal = two_link.with_inertias_from(heavy)
    assert nominal.joint_names == two_link.joint_names
    for q, v in random_states(rng, count=50):
        assert_terms_match_closed_form(nominal, q, v, 12.0, 1.5)
    np.testing.assert_allclose([two_link.model.inertias[j].mass for j in (1, 2)], [10.0, 1.0])
