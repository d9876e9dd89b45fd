"""Independent truths shared by several test modules (no code shared with pinftc).

* :func:`closed_form`: M, C q̇, G of the two-link arm (docs/method.md §7, paper eq. 30), and
  :func:`tip_position`, :func:`elbow_position`, its point masses' positions;
* :class:`Direct`, :func:`direct_command`, :func:`direct_zdot`: the AFTSMC (S5–S13) written
  out term by term, in matrix form (CRBA, nonLinearEffects, a solve) and acceleration form;
* :func:`analytic_error`: the computed-torque error ODE (S21) solved in closed form, with
  :func:`exact_scenario` and the parameters the CTC tests check it at;
* :func:`sig`: sig^p(x) = sign(x)|x|^p (S14, S17).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

import pinftc

# ------------------------------------------------------------------ two-link closed form

R1 = R2 = 1.0
G0 = 9.8


def closed_form(
    q: np.ndarray, v: np.ndarray, m1: float, m2: float, g: float = G0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M(q), C(q, q̇) q̇ and G(q) of docs/method.md §7 (signs restored)."""
    a22 = R2**2 * m2
    a12 = a22 + R1 * R2 * m2 * np.cos(q[1])
    a11 = R1**2 * (m1 + m2) + 2 * a12 - a22
    b = R1 * R2 * m2 * np.sin(q[1])
    mass = np.array([[a11, a12], [a12, a22]])
    coriolis = np.array([[-2 * b * v[1], -b * v[1]], [b * v[0], 0.0]])
    g2 = R2 * m2 * g * np.cos(q[0] + q[1])
    gravity = np.array([R1 * (m1 + m2) * g * np.cos(q[0]) + g2, g2])
    return mass, coriolis @ v, gravity


def tip_position(q: np.ndarray) -> np.ndarray:
    """Closed-form position [m] of the two-link arm's second point mass (link2 tip)."""
    q1, q2 = q[..., 0], q[..., 1]
    return np.stack(
        [np.cos(q1) + np.cos(q1 + q2), np.zeros_like(q1), np.sin(q1) + np.sin(q1 + q2)],
        axis=-1,
    )


def elbow_position(q: np.ndarray) -> np.ndarray:
    """Closed-form position [m] of the first point mass (joint 2)."""
    q1 = q[..., 0]
    return np.stack([np.cos(q1), np.zeros_like(q1), np.sin(q1)], axis=-1)


# ------------------------------------------------------------------ AFTSMC, written out


def sig(x: np.ndarray, p: float | np.ndarray) -> np.ndarray:
    """sig^p(x) = sign(x)|x|^p."""
    return np.sign(x) * np.abs(x) ** p


def practical_phi(e, lam, k):
    """φ(e) = sign(e)|e|^{1−λ} tanh(k|e|^λ) (S5, textbook singular form) and φ'(e) (S6)."""
    x = k * np.abs(e) ** lam
    with np.errstate(invalid="ignore", divide="ignore"):
        direct = np.sign(e) * np.abs(e) ** (1 - lam) * np.tanh(x)
        dphi = k * ((1 - lam) * np.tanh(x) / x + lam / np.cosh(x) ** 2)
    return np.where(e == 0, 0.0, direct), np.where(e == 0, k, dphi)


class Direct:
    """S5–S12 written out term by term, τ = M̂ (u_eq + u_sw) with M̂ from CRBA (S13)."""

    def __init__(self, nominal, alpha, beta, lam, k, c1, c2, eta, eps, iota_a, leakage=0.0):
        self.model = nominal.model
        self.data = self.model.createData()
        self.alpha, self.beta, self.lam, self.k = alpha, beta, lam, k
        self.c1, self.c2, self.eta, self.eps = c1, c2, eta, eps
        self.iota_a, self.leakage = iota_a, leakage

    def phi(self, e):
        return practical_phi(e, self.lam, self.k)

    def sigma(self, e1, e2):  # (S7)
        phi, _ = self.phi(e1)
        return e2 + self.alpha * e1 + self.beta * phi

    def terminal(self, sigma):  # c1 atan σ + c2 ν sig^η(atan σ), ν = 1 + σ² (S9, S10)
        at = np.arctan(sigma)
        return self.c1 * at + self.c2 * (1 + sigma**2) * np.sign(at) * np.abs(at) ** self.eta

    def torque(self, q, v, e1, e2, a_d, u_sw):
        _, dphi = self.phi(e1)
        sigma = self.sigma(e1, e2)
        mass = pin.crba(self.model, self.data, q).copy()
        mass = np.triu(mass) + np.triu(mass, 1).T
        nle = pin.nonLinearEffects(self.model, self.data, q, v).copy()
        upsilon = -np.linalg.solve(mass, nle)  # υ̂ = −M̂⁻¹(Ĉq̇ + Ĝ)
        u_eq = a_d - (self.alpha + self.beta * dphi) * e2 - self.terminal(sigma) - upsilon
        return mass @ (u_eq + u_sw)  # (S13)

    def manifold(self, e1, e2, de2):  # (S8), (S9)
        _, dphi = self.phi(e1)
        sigma_dot = de2 + (self.alpha + self.beta * dphi) * e2
        return sigma_dot + self.terminal(self.sigma(e1, e2))

    def state_derivative(self, e1, e2, de2, rho):  # (S11), (S12)
        s = self.manifold(e1, e2, de2)
        du = -(self.eps + rho) * np.sign(s)
        drho = np.linalg.norm(s) / self.iota_a - self.leakage * rho
        return du, drho


def random_aftsmc_gains(rng, n, lam_low=1.05):
    """Random admissible AFTSMC gains (per joint, scalars for ι_a and l); λ from lam_low."""
    return {
        "alpha": rng.uniform(0.01, 3.0, n),
        "beta": rng.uniform(0.5, 200.0, n),
        "lam": rng.uniform(lam_low, 1.95, n),
        "k": rng.uniform(0.5, 10.0, n),
        "c1": rng.uniform(0.05, 20.0, n),
        "c2": rng.uniform(0.01, 5.0, n),
        "eta": rng.uniform(0.1, 0.9, n),
        "epsilon": rng.uniform(0.1, 5.0, n),
        "iota_a": float(rng.uniform(0.2, 3.0)),
        "leakage": float(rng.uniform(0.0, 0.5)),
    }


def direct_command(g, e1, e2, a_d, u_sw):
    """(a_cmd, w, σ) of S7, S9, S10, S13 (acceleration form), straight from the formulas."""
    phi, dphi = practical_phi(e1, g["lam"], g["k"])
    sigma = e2 + g["alpha"] * e1 + g["beta"] * phi
    at = np.arctan(sigma)
    w = (g["alpha"] + g["beta"] * dphi) * e2 + g["c1"] * at
    w = w + g["c2"] * (1 + sigma**2) * np.sign(at) * np.abs(at) ** g["eta"]
    return a_d - w + u_sw, w, sigma


def direct_zdot(g, de2, w, rho):
    """(S9), (S11), (S12): s = ė2 + w, u̇_sw = −(ε + ρ̂) sign s, ρ̂̇ = ‖s‖/ι_a − l ρ̂."""
    s = de2 + w
    du = -(g["epsilon"] + rho) * np.sign(s)
    drho = np.linalg.norm(s, axis=-1, keepdims=True) / g["iota_a"] - g["leakage"] * rho
    return np.concatenate((du, drho), axis=-1), s


# ------------------------------------------------------------------ computed torque (S21)

KP = np.array([100.0, 64.0])
KD = np.array([8.0, 20.0])  # joint 1 under-damped, joint 2 over-damped
E0 = np.array([0.3, -0.2])
DE0 = np.array([-1.0, 0.5])
PAPER_REF = pinftc.references.SinusoidalReference(
    amplitude=[1.0, 1.0], frequency=[2.0, 3.0], phase=[0.0, math.pi / 2]
)
"""The paper's two-link reference q_d = (sin 2t, cos 3t) (docs/method.md §7)."""


def analytic_error(t: np.ndarray, e0: np.ndarray, de0: np.ndarray, kp, kd) -> np.ndarray:
    """Solution of ë + K_d ė + K_p e = 0 per joint (distinct roots, complex arithmetic)."""
    disc = np.sqrt((kd**2 - 4 * kp).astype(complex))
    r1, r2 = (-kd + disc) / 2, (-kd - disc) / 2
    b = (de0 - r1 * e0) / (r2 - r1)
    a = e0 - b
    out = a * np.exp(np.outer(t, r1)) + b * np.exp(np.outer(t, r2))
    assert np.max(np.abs(out.imag)) < 1e-12
    return out.real


def exact_model_scenario(robot, reference, q0, v0, **settings):
    """Nominal = plant, no fault, no disturbance, no friction."""
    return pinftc.Scenario(
        robot=robot, nominal=robot, reference=reference, q0=q0, v0=v0, **settings
    )


def exact_scenario(robot, reference, e0, de0, *, duration=1.0, **settings):
    """:func:`exact_model_scenario` starting at errors (e0, ė0) from (q_d(0), q̇_d(0))."""
    qd0, vd0, _ = reference(0.0)
    return exact_model_scenario(
        robot, reference, qd0 + e0, vd0 + de0, duration=duration, **settings
    )
