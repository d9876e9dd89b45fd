"""Element-wise control-law kernels, fused and compiled with numba.

Each kernel is written once as plain NumPy array code over the last (joint) axis, so it
accepts a leading batch axis ``(..., n)`` unchanged. numba compiles it (array expressions
are fused into one loop, no temporaries per operation), which matters because a law of ~25
small-vector NumPy calls is otherwise dominated by per-call overhead (~0.5 µs each).
Set ``PINFTC_DISABLE_NUMBA=1`` to run the same code as plain NumPy.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

F = TypeVar("F", bound=Callable[..., Any])

_TINY = 1e-8  # below this, tanhc(x) uses its series 1 − x²/3 (error < 1e-17)


def _jit(func: F) -> F:
    if os.environ.get("PINFTC_DISABLE_NUMBA"):
        return func
    try:
        import numba
    except ImportError:  # numba is a dependency; degrade gracefully all the same
        return func
    return numba.njit(cache=True, fastmath=False, nogil=True)(func)  # type: ignore[no-any-return]


@_jit
def sig(x: np.ndarray, p: np.ndarray | float) -> np.ndarray:
    """sig^p(x) = sign(x)|x|^p, with sign(0) = 0."""
    return np.sign(x) * np.abs(x) ** p


@_jit
def practical_sliding_function(e: np.ndarray, lam: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """φ(e) and φ'(e) in nonsingular form (SPEC S5, S6).

    φ(e) = k e tanhc(k|e|^λ), φ'(e) = k[(1−λ) tanhc(k|e|^λ) + λ sech²(k|e|^λ)],
    with tanhc(x) = tanh(x)/x and tanhc(0) = 1, so φ(0) = 0 and φ'(0) = k exactly.
    """
    x = k * np.abs(e) ** lam
    th = np.tanh(x)
    x_safe = np.where(x > _TINY, x, 1.0)
    tanhc = np.where(x > _TINY, th / x_safe, 1.0 - x * x / 3.0)
    phi = k * e * tanhc
    dphi = k * ((1.0 - lam) * tanhc + lam * (1.0 - th * th))
    return phi, dphi


@_jit
def aftsmc_command(
    e1: np.ndarray,
    e2: np.ndarray,
    a_d: np.ndarray,
    u_sw: np.ndarray,
    gains: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Acceleration command of the AFTSMC law and the terms its manifold reuses.

    With w = (α + βφ'(e1)) ∘ e2 + c1 atan σ + c2 ν sig^η(atan σ):
    σ = e2 + α e1 + β φ(e1) (S7); u_eq = q̈_d − w − υ̂ (S10); and since
    τ = M̂(u_eq + u_sw) = RNEA(q, q̇, q̈_d − w + u_sw) (S13), the υ̂ terms cancel.
    The manifold (S9) is s = ė2 + w.

    Args:
        e1, e2: Tracking errors (S4), shape ``(..., n)``.
        a_d: q̈_d, shape ``(..., n)``.
        u_sw: Switching control state (S11), shape ``(..., n)``.
        gains: Rows α, β, λ, k, c1, c2, η, shape ``(7, n)`` (one argument keeps the
            compiled call's dispatch cheap).

    Returns:
        (a_cmd, w, σ), each shaped like ``e1``.
    """
    alpha, beta, lam, k, c1, c2, eta = gains[0], gains[1], gains[2], gains[3], gains[4], gains[5], gains[6]
    phi, dphi = practical_sliding_function(e1, lam, k)
    sigma = e2 + alpha * e1 + beta * phi
    at = np.arctan(sigma)
    w = (alpha + beta * dphi) * e2 + c1 * at + c2 * (1.0 + sigma * sigma) * (np.sign(at) * np.abs(at) ** eta)
    return a_d - w + u_sw, w, sigma


@_jit
def aftsmc_state_derivative(
    de2: np.ndarray,
    w: np.ndarray,
    rho_hat: np.ndarray,
    epsilon: np.ndarray,
    inv_iota_a: float,
    leakage: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(S9), (S11), (S12): s = ė2 + w; u̇_sw = −(ε + ρ̂) sign(s); ρ̂̇ = ‖s‖/ι_a − l ρ̂.

    Args:
        de2: ė2 = q̈ − q̈_d, shape ``(..., n)``.
        w: The manifold terms from :func:`aftsmc_command`.
        rho_hat: ρ̂, shape ``(..., 1)``.
        epsilon: ε, shape ``(n,)``.
        inv_iota_a: 1/ι_a.
        leakage: l >= 0 (SPEC section 9, item 4).

    Returns:
        (s, u̇_sw, ρ̂̇).
    """
    s = de2 + w
    du_sw = -(epsilon + rho_hat) * np.sign(s)
    rows = s.reshape((-1, s.shape[-1]))
    norm_s = np.empty(rows.shape[0])
    for b in range(rows.shape[0]):  # one norm per batch row
        norm_s[b] = np.sqrt(np.sum(rows[b] * rows[b]))
    drho = norm_s.reshape(rho_hat.shape) * inv_iota_a - leakage * rho_hat
    return s, du_sw, drho
