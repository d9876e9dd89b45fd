"""The practical sliding function φ and its derivative (S5, S6), nonsingular forms.

Independent truth: the singular textbook form φ(e) = sign(e)|e|^{1−λ} tanh(k|e|^λ) for
e ≠ 0, evaluated directly here, and central finite differences of it for φ'.
"""

from __future__ import annotations

import numpy as np
import pytest

from pinftc import _kernels

LAMBDAS = [0.3, 0.9, 1.0, 1.5, 1.95]
KS = [0.5, 10.0]


def phi_direct(e: np.ndarray, lam: float, k: float) -> np.ndarray:
    """(S5) as printed: sign(e)|e|^{1−λ} tanh(k|e|^λ) (singular form, e ≠ 0)."""
    return np.sign(e) * np.abs(e) ** (1 - lam) * np.tanh(k * np.abs(e) ** lam)


def evaluate(e, lam, k):
    e = np.asarray(e, dtype=float)
    phi, dphi = _kernels.practical_sliding_function(e, np.full(e.shape, lam), np.full(e.shape, k))
    return np.asarray(phi), np.asarray(dphi)


@pytest.mark.parametrize("k", KS)
@pytest.mark.parametrize("lam", LAMBDAS)
def test_phi_matches_the_direct_form(lam, k):
    mags = np.logspace(-12, 1, 131)
    e = np.concatenate((mags, -mags))
    phi, _ = evaluate(e, lam, k)
    np.testing.assert_allclose(phi, phi_direct(e, lam, k), rtol=1e-13, atol=0)
    assert np.all(np.sign(phi) == np.sign(e))  # odd, sign-preserving


@pytest.mark.parametrize("k", KS)
@pytest.mark.parametrize("lam", LAMBDAS)
def test_dphi_matches_finite_differences(lam, k):
    e = np.concatenate((np.logspace(-3, 0.7, 40), -np.logspace(-3, 0.7, 40)))
    _, dphi = evaluate(e, lam, k)
    h = 1e-6 * np.abs(e)
    fd = (phi_direct(e + h, lam, k) - phi_direct(e - h, lam, k)) / (2 * h)
    np.testing.assert_allclose(dphi, fd, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("k", KS)
@pytest.mark.parametrize("lam", LAMBDAS)
def test_values_at_zero_are_exact_and_finite(lam, k):
    """φ(0) = 0 and φ'(0) = k exactly (S5, S6), and no inf/NaN arbitrarily close to 0."""
    phi, dphi = evaluate([0.0, -0.0], lam, k)
    assert np.all(phi == 0.0)
    assert np.all(dphi == k)
    tiny = np.array([5e-324, 1e-300, 1e-200, 1e-30, -1e-300])
    phi, dphi = evaluate(tiny, lam, k)
    assert np.all(np.isfinite(phi))
    assert np.all(np.isfinite(dphi))
    # near 0, φ(e) ≈ k e and φ'(e) → k
    np.testing.assert_allclose(phi[1:], k * tiny[1:], rtol=1e-12)
    np.testing.assert_allclose(dphi, k, rtol=1e-12)


def test_dphi_is_continuous_through_the_series_switch():
    """tanhc switches to its series at k|e|^λ = 1e-8: φ' must not jump there."""
    lam, k = 0.9, 10.0
    e_switch = (1e-8 / k) ** (1 / lam)
    e = e_switch * np.array([0.98, 0.99, 0.999, 1.001, 1.01, 1.02])
    phi, dphi = evaluate(e, lam, k)
    np.testing.assert_allclose(phi, phi_direct(e, lam, k), rtol=1e-14)
    x = k * e**lam
    expected = k * ((1 - lam) * np.tanh(x) / x + lam / np.cosh(x) ** 2)
    np.testing.assert_allclose(dphi, expected, rtol=1e-14)


def test_per_joint_parameters_and_batch_axis():
    e = np.array([[0.1, -0.2, 0.0], [1.0, 0.5, -3.0]])
    lam = np.array([0.9, 1.5, 1.2])
    k = np.array([10.0, 2.0, 5.0])
    phi, dphi = _kernels.practical_sliding_function(e, lam, k)
    for row in range(2):
        for j in range(3):
            p1, d1 = evaluate([e[row, j]], lam[j], k[j])
            assert phi[row, j] == pytest.approx(p1[0], rel=1e-15)
            assert dphi[row, j] == pytest.approx(d1[0], rel=1e-15)


def test_sig():
    """sig^p(x) = sign(x)|x|^p with sign(0) = 0 (docs/method.md notation)."""
    x = np.array([-8.0, -0.25, 0.0, 0.25, 8.0])
    np.testing.assert_allclose(
        _kernels.sig(x, 1 / 3), [-2.0, -(0.25 ** (1 / 3)), 0, 0.25 ** (1 / 3), 2.0]
    )
    assert _kernels.sig(np.array([0.0]), 0.5)[0] == 0.0
