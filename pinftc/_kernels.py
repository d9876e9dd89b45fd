"""Element-wise kernels of the control law and the closed loop, compiled with numba.

Why compiled: a law of ~25 element-wise operations on 2..7-vectors costs ~0.3-0.6 µs per
NumPy call, so NumPy code is dominated by call overhead. Each kernel here is a plain loop
over joints (no temporaries), and one call does what would be tens of NumPy calls.

Two families, sharing the same scalar cores (e.g. the three steps of the AFTSMC law of one
joint, which the stage kernel runs in phases over the joints) so both give the same numbers:

* array kernels behind the :class:`~pinftc.controllers.base.Controller` interface
  (:func:`aftsmc_command`, :func:`aftsmc_state_derivative`), accepting any leading batch
  shape ``(..., n)``;
* closed-loop stage kernels used by the compiled engine (:mod:`pinftc.engine`)
  (:func:`stage_command`, :func:`plant_input`, :func:`stage_derivative`,
  :func:`step_update`), with Pinocchio's RNEA and ABA called between them. They work on a
  leading batch axis of runs: states ``(m, width)`` for the m runs still advancing, and
  one parameter matrix per run (gains, reference, limits, faults, disturbance, friction,
  bound; :data:`PARAM_ROWS`) stacked as ``(B, P, n)``. Pinocchio's inputs and outputs sit in ``io``
  ``(4, m, n)``, whose ``io[i].T`` are the ``(n, m)`` column-major arrays
  ``rneaInParallel``/``abaInParallel`` take, without copies.

The closed-loop state is ``x = [q (nq) | q̇ (n), z (nz)]``, n = nv (nq = n + one per
continuous joint, whose q is (cos θ, sin θ): the ``unbounded`` parameter row), and a stage
derivative is ``D = [q̇, q̈, ż]`` (2 n + nz), so an explicit Runge–Kutta stage is
``q ⊕ h Σ a_ij q̇_j`` (Pinocchio's integrate: ``q + dq``, or SO(2) on a continuous joint) and
``y + h Σ a_ij D_j`` for y = [q̇, z]. ``ws`` holds the stage: its first ``nx = nq + n + nz``
columns are the stage state, then the blocks of :data:`WS_BLOCKS`, ``n`` columns each.
``io[0]`` and ``io[4]`` carry q (nq); the other ``io`` rows use their first n columns. With
continuous joints the q_m block keeps the sensor offsets dq (S24) and q_m = q ⊕ dq goes
straight into ``io[0]`` (and into the log).

Set ``PINFTC_DISABLE_NUMBA=1`` to run everything as plain Python/NumPy (the simulator then
uses its generic path; the kernels stay correct, only slow).
"""

from __future__ import annotations

import math
import os
import types
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np

__all__ = [
    "LAWS",
    "LAW_AFTSMC",
    "LAW_CTC",
    "LAW_REF25",
    "LAW_REF27",
    "LAW_SMC",
    "CHI_ALWAYS",
    "CHI_PERIODIC",
    "CHI_WINDOWS",
    "DIGITAL_BLOCKS",
    "DIGITAL_PARAMS",
    "DIGITAL_ROWS",
    "FAULT_BIAS",
    "FAULT_DRIFT",
    "FAULT_FLOAT",
    "FAULT_FROZEN",
    "FAULT_HARD_OVER",
    "FAULT_LOCK",
    "FAULT_LOSS",
    "FAULT_NOISE",
    "FAULT_ROWS",
    "FAULT_SENSOR_BIAS",
    "MAX_WINDOWS",
    "LAW_ROWS",
    "LOG_BLOCKS",
    "PARAM_ROWS",
    "NUMBA_ENABLED",
    "REF_MINIMUM_JERK",
    "REF_SINUSOID",
    "WS_BLOCKS",
    "aftsmc_anti_windup",
    "aftsmc_command",
    "aftsmc_law_rows",
    "aftsmc_state_derivative",
    "digital_advance",
    "digital_command",
    "out_of_bounds",
    "plant_input",
    "plant_torques",
    "practical_sliding_function",
    "reference_values",
    "sig",
    "sign_gain",
    "stage_command",
    "stage_derivative",
    "static_law_command",
    "step_update",
]

F = TypeVar("F", bound=Callable[..., Any])

_TINY = 1e-8  # below this, tanhc(x) uses its series 1 − x²/3 (error < 1e-17)


def _numba_available() -> bool:
    if os.environ.get("PINFTC_DISABLE_NUMBA"):
        return False
    try:
        import numba  # noqa: F401
    except ImportError:  # numba is a dependency; degrade gracefully all the same
        return False
    return True


NUMBA_ENABLED: bool = _numba_available()
"""False when ``PINFTC_DISABLE_NUMBA`` is set or numba is missing."""


def _jit(func: F) -> F:
    if not NUMBA_ENABLED:
        return func
    import numba

    # cache=True: compiled once per machine (~seconds), then loaded from __pycache__.
    return numba.njit(cache=True, fastmath=False, nogil=True)(func)  # type: ignore[return-value]


def _threaded(kernel: F) -> F:
    """The same kernel compiled with ``parallel=True``.

    Its ``prange`` loop over the positions of the batch is split over numba's threads; the
    positions are independent, so each gets the same numbers as from ``kernel``.
    """
    if not NUMBA_ENABLED:
        return kernel
    import numba

    serial = kernel.py_func  # type: ignore[attr-defined]
    # A copy under its own name: numba's cache files are named by the function, and the
    # serial build's entry would otherwise be loaded for this one.
    func = types.FunctionType(
        serial.__code__, serial.__globals__, f"{serial.__name__}_threaded", serial.__defaults__
    )
    func.__qualname__ = f"{serial.__qualname__}_threaded"
    func.__doc__ = serial.__doc__
    return numba.njit(cache=True, fastmath=False, nogil=True, parallel=True)(func)  # type: ignore[return-value]


if NUMBA_ENABLED:
    from numba import prange
else:
    prange = range  # type: ignore[misc]  # plain Python: a prange loop is a range loop


# Law codes of the stage kernels.
LAW_CTC = 0
"""Computed torque (S21): law parameter rows K_p, K_d."""
LAW_AFTSMC = 1
"""AFTSMC (S5–S13): rows α, β, λ, k, c1, c2, η, ε, 1/ι_a, l (see :func:`aftsmc_law_rows`)."""
LAW_SMC = 2
"""Boundary-layer SMC (S22): rows Λ, K, 1/Φ."""
LAW_REF25 = 3
"""Ref. [25] reconstruction (S14–S16): rows k1, k2, α0, λ0, λ1, λ2, λ3, m1, m2, m0,
k5 + k6, 1/(k2 λ0), k1 α0, and 1 in the last law row (the torque-level term)."""
LAW_REF27 = 4
"""Ref. [27] reconstruction (S17–S20): rows k1, α0, k2^−γ0, 1/γ0, k_p, k_r, λ1, λ2, m1,
m2, T_min, 1 − 1/γ0, k1 α0, γ0 k2^γ0, k_i."""
LAWS = (LAW_CTC, LAW_AFTSMC, LAW_SMC, LAW_REF25, LAW_REF27)
"""Every law code."""

# Reference codes of the stage kernels.
REF_SINUSOID = 0
"""Rows amplitude, frequency, phase, offset."""
REF_MINIMUM_JERK = 1
"""Rows start, goal, duration, t_start (the two scalars broadcast)."""

WS_BLOCKS = (
    "qd", "vd", "ad", "e1", "e2", "a_cmd", "w", "sigma", "tau", "tau_a", "sat", "total",
    "q_m", "v_m", "e1_m", "e2_m",
)  # fmt: skip
"""Per-joint blocks of the stage workspace, after the stage state (n columns each); the
last four are what the controller reads (S24) and its errors."""
_QD, _VD, _AD, _E1, _E2, _ACMD, _W, _SIGMA, _TAU, _TAUA, _SAT, _TOTAL = range(12)
_QM, _VM, _E1M, _E2M = range(12, 16)
_WS = len(WS_BLOCKS)

LAW_ROWS = 16
"""Rows reserved for the law's parameters (Ref. [27] uses 15, AFTSMC 10, computed torque 2);
the last is 1 where the law adds a torque-level term after the nominal RNEA (Ref. [25])."""
FAULT_ROWS = 20
"""Rows per fault in a parameter matrix (scalars broadcast over the joints): 0 kind
(:data:`FAULT_LOSS` ...), 1 T_k, 2 ι, 3 mask, 4 κ, b, the drift's slope r or hard-over's σ
(0: the sign of τ(T_k⁻)), 5 the drift's cap b_max or hard-over's τ̄, 6 τ(T_k⁻) and 7 whether
it is latched (written by :func:`plant_input` at logged samples), 8 χ (:data:`CHI_ALWAYS`,
:data:`CHI_PERIODIC`, :data:`CHI_WINDOWS`), 9 the period P or the number of windows,
10 the duty d, 12 + 2 i and 13 + 2 i window i's [t_a, t_b) (S23)."""
FAULT_LOSS, FAULT_BIAS, FAULT_DRIFT = 0, 1, 2
"""Additive kinds (S2, S23): ψ = −κ ∘ τ; ψ = b; ψ = clip(r (t − T_k), −b_max, b_max)."""
FAULT_LOCK, FAULT_FLOAT, FAULT_HARD_OVER = 3, 4, 5
"""Overriding kinds (S23): τ_a = τ(T_k⁻); τ_a = 0; τ_a = σ τ̄."""
FAULT_SENSOR_BIAS, FAULT_FROZEN, FAULT_NOISE = 6, 7, 8
"""Sensor kinds (S24): rows 4, 5 b_q, b_v; held q, q̇ in rows 6, 11 (7: latched); rows 4, 5
σ_q, σ_v (the draws come from the run's noise table)."""
CHI_ALWAYS, CHI_PERIODIC, CHI_WINDOWS = 0, 1, 2
"""χ(t) of an intermittent fault (S23): 1; (t − T_k) mod P < d P; t in a window."""
MAX_WINDOWS = 4
"""Windows an intermittent fault's compiled form holds."""
PARAM_ROWS = (
    *(f"law{i}" for i in range(LAW_ROWS)),
    "ref0", "ref1", "ref2", "ref3", "ref_kind", "bound", "saturated", "limit",
    "disturbed", "dist_amplitude", "dist_frequency", "dist_phase",
    "rubbing", "viscous", "coulomb", "smoothing", "sensed", "unbounded",
)  # fmt: skip
"""One run's parameter matrix of the stage kernels, (P, n): these rows (flags and scalars
broadcast over the joints), then :data:`FAULT_ROWS` rows per fault."""
_P_REFERENCE = LAW_ROWS
_P_REFERENCE_KIND = PARAM_ROWS.index("ref_kind")
_P_BOUND = PARAM_ROWS.index("bound")
_P_SATURATED = PARAM_ROWS.index("saturated")
_P_LIMITS = PARAM_ROWS.index("limit")
_P_DISTURBED = PARAM_ROWS.index("disturbed")
_P_DISTURBANCE = PARAM_ROWS.index("dist_amplitude")
_P_RUBBING = PARAM_ROWS.index("rubbing")
_P_FRICTION = PARAM_ROWS.index("viscous")
_P_SENSED = PARAM_ROWS.index("sensed")  # 1: the run has sensor faults (S24)
# 1 on a revolute unbounded joint: its q is the pair (cos θ, sin θ) (nq = 2, nv = 1); joint
# j's q starts at j + (unbounded joints before j), as Pinocchio orders idx_q and idx_v.
_P_UNBOUNDED = PARAM_ROWS.index("unbounded")
_P_OFFSET = LAW_ROWS - 1  # law row: 1 where the law adds a torque-level term (Ref. [25])
_P_FAULTS = len(PARAM_ROWS)

LOG_BLOCKS = (
    "q",
    "v",
    "a",
    "q_ref",
    "v_ref",
    "a_ref",
    "tau",
    "tau_applied",
    "saturated",
    "e1",
    "e2",
)
"""Per-joint blocks of a log row after the time column; then z (nz), then the internals."""


# --------------------------------------------------------------------------- scalar cores


@_jit
def _sign(x: float) -> float:
    """np.sign for a scalar: −1, 0, 1, NaN for NaN."""
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x  # 0.0 (or −0.0) and NaN pass through


@_jit
def _phi_argument(e1: float, lam: float, k: float) -> float:
    """The argument x = k|e1|^λ of tanh in φ (S5)."""
    return k * abs(e1) ** lam


@_jit
def _sliding_variable(
    e1: float, e2: float, x: float, alpha: float, beta: float, lam: float, k: float
) -> tuple[float, float]:
    """(σ, α + βφ'(e1)) from x = :func:`_phi_argument` (S5–S7)."""
    # φ and φ' in nonsingular form (S5, S6): tanhc(x) = tanh(x)/x, tanhc(0) = 1.
    th = math.tanh(x)
    tanhc = th / x if x > _TINY else 1.0 - x * x / 3.0
    phi = k * e1 * tanhc
    dphi = k * ((1.0 - lam) * tanhc + lam * (1.0 - th * th))
    return e2 + alpha * e1 + beta * phi, alpha + beta * dphi


@_jit
def _manifold_terms(
    e2: float, sigma: float, at: float, gain: float, c1: float, c2: float, eta: float
) -> float:
    """The manifold terms w = (α + βφ') e2 + c1 atan σ + c2 ν sig^η(atan σ), ν = 1 + σ² (S9).

    ``at`` = atan σ, ``gain`` = α + βφ' (:func:`_sliding_variable`).
    """
    # √ for the default η = 0.5: ~10x cheaper than pow, and correctly rounded (glibc's pow
    # is 1 ulp off on ~0.1 % of arguments).
    power = math.sqrt(abs(at)) if eta == 0.5 else abs(at) ** eta
    return gain * e2 + c1 * at + c2 * (1.0 + sigma * sigma) * (_sign(at) * power)


@_jit
def _aftsmc_joint(
    e1: float,
    e2: float,
    a_d: float,
    u_sw: float,
    alpha: float,
    beta: float,
    lam: float,
    k: float,
    c1: float,
    c2: float,
    eta: float,
) -> tuple[float, float, float]:
    """One joint of the AFTSMC command: (a_cmd, w, σ), see :func:`aftsmc_command`.

    The stage kernel runs the same three steps in phases over the joints instead.
    """
    x = _phi_argument(e1, lam, k)
    sigma, gain = _sliding_variable(e1, e2, x, alpha, beta, lam, k)
    w = _manifold_terms(e2, sigma, math.atan(sigma), gain, c1, c2, eta)
    return a_d - w + u_sw, w, sigma


@_jit
def _sig(x: float, p: float) -> float:
    """sig^p(x) = sign(x)|x|^p of one value (as :func:`pinftc.controllers.base.sig`)."""
    return _sign(x) * abs(x) ** p


@_jit
def _smc_joint(
    e1: float, e2: float, a_d: float, lam: float, k: float, inv_phi: float
) -> tuple[float, float]:
    """One joint of the boundary-layer SMC (S22): (a_cmd, s), s = e2 + Λ e1.

    a_cmd = q̈_d − Λ e2 − K sat(s/Φ); τ = RNEA_nominal(q, q̇, a_cmd).
    """
    s = e2 + lam * e1
    ratio = s * inv_phi
    if ratio > 1.0:
        ratio = 1.0
    elif ratio < -1.0:
        ratio = -1.0
    return a_d - lam * e2 - k * ratio, s


@_jit
def _ref25_joint(e1: float, e2: float, a_d: float, rows: np.ndarray, j: int) -> tuple[float, float]:
    """One joint of the Ref. [25] law (S14–S16): (a_cmd, s); rows as :data:`LAW_REF25`.

    s = e1 + k1 sig^α0(e1) + k2 sig^λ0(e2) (S14); r = Σ λ_i sig^{m_i}(s) with m3 = 1 where
    |s| >= 1, else m0 (S15); a_cmd = q̈_d − (1/(k2 λ0)) (1 + k1 α0 |e1|^{α0−1})
    sig^{2−λ0}(e2) − r, and τ = RNEA_nominal(q, q̇, a_cmd) − (k5 + k6) sign(s) (S16).
    """
    k1, k2, alpha0, lambda0 = rows[0, j], rows[1, j], rows[2, j], rows[3, j]
    s = e1 + k1 * _sig(e1, alpha0) + k2 * _sig(e2, lambda0)
    m3 = 1.0 if abs(s) >= 1.0 else rows[9, j]
    reaching = rows[4, j] * _sig(s, rows[7, j]) + rows[5, j] * _sig(s, rows[8, j])
    reaching = reaching + rows[6, j] * _sig(s, m3)
    gain = 1.0 + rows[12, j] * abs(e1) ** (alpha0 - 1.0)
    return a_d - rows[11, j] * gain * _sig(e2, 2.0 - lambda0) - reaching, s


@_jit
def _ref27_joint(
    e1: float, e2: float, a_d: float, w: float, rows: np.ndarray, j: int
) -> tuple[float, float, float]:
    """One joint of the Ref. [27] law (S17–S20): (a_cmd, T, s); rows as :data:`LAW_REF27`.

    T = e2 + k1 sig^α0(e1), s = e1 + k2^−γ0 sig^{1/γ0}(T) (S17); u_stw = k_p sig^½(s) + w
    (S18); a_cmd = q̈_d − k1 α0 |e1|^{α0−1} e2 − γ0 k2^γ0 max(|T|, T_min)^{1−1/γ0} e2 − u_stw
    − k_r sign(s) − λ1 sig^{m1}(s) − λ2 sig^{m2}(s) (S19, S20).
    """
    big_t = e2 + rows[0, j] * _sig(e1, rows[1, j])
    s = e1 + rows[2, j] * _sig(big_t, rows[3, j])
    u_stw = rows[4, j] * (_sign(s) * math.sqrt(abs(s))) + w  # NumPy's x ** 0.5 is √x
    magnitude = abs(big_t)
    regularised = (rows[10, j] if magnitude < rows[10, j] else magnitude) ** rows[11, j]
    a_cmd = a_d - rows[12, j] * abs(e1) ** (rows[1, j] - 1.0) * e2
    a_cmd = a_cmd - rows[13, j] * regularised * e2
    a_cmd = a_cmd - u_stw - rows[5, j] * _sign(s)
    a_cmd = a_cmd - rows[6, j] * _sig(s, rows[8, j]) - rows[7, j] * _sig(s, rows[9, j])
    return a_cmd, big_t, s


@_jit
def _static_law_joint(
    law: int, rows: np.ndarray, j: int, e1: float, e2: float, a_d: float, w: float
) -> tuple[float, float, float]:
    """(a_cmd, T, s) of joint j for the laws whose command needs no ż.

    Computed torque (S21), SMC (S22), Ref. [25] (S16) and Ref. [27] (S19; w its integral
    state). T is Ref. [27]'s (else 0) and s the law's sliding variable (0 for computed torque).
    """
    if law == LAW_CTC:
        return a_d - rows[1, j] * e2 - rows[0, j] * e1, 0.0, 0.0
    if law == LAW_SMC:
        a_cmd, s = _smc_joint(e1, e2, a_d, rows[0, j], rows[1, j], rows[2, j])
        return a_cmd, 0.0, s
    if law == LAW_REF25:
        a_cmd, s = _ref25_joint(e1, e2, a_d, rows, j)
        return a_cmd, 0.0, s
    return _ref27_joint(e1, e2, a_d, w, rows, j)


@_jit
def _windup_joint(u_sw_dot: float, tau: float, clipped: bool) -> float:
    """u̇_sw of a joint under conditional integration (S27).

    0 where the joint is clipped and sign(u̇_sw) sign(τ) > 0 (the integrator would push
    further into the limit).
    """
    if clipped and _sign(u_sw_dot) * _sign(tau) > 0.0:
        return 0.0
    return u_sw_dot


@_jit
def aftsmc_anti_windup(
    zdot: np.ndarray, s: np.ndarray, tau: np.ndarray, clipped: np.ndarray, z: np.ndarray,
    inv_iota_a: float, leakage: float,
) -> None:  # fmt: skip
    """ż of the AFTSMC corrected by conditional integration (S27), in place, for one sample.

    u̇_sw as :func:`_windup_joint`; ρ̂̇ = ‖s over the unclipped joints‖/ι_a − l ρ̂.

    Args:
        zdot: ż = [u̇_sw (n), ρ̂̇], written.
        s: s = ė2 + w (S9), (n,).
        tau: The raw (unclipped) command [N m], (n,).
        clipped: Per joint, whether the command was clipped, (n,) booleans.
        z: [u_sw, ρ̂].
        inv_iota_a: 1/ι_a.
        leakage: l.
    """
    n = s.shape[0]
    norm2 = 0.0
    for j in range(n):
        zdot[j] = _windup_joint(zdot[j], tau[j], clipped[j])
        if not clipped[j]:
            norm2 += s[j] * s[j]
    zdot[n] = math.sqrt(norm2) * inv_iota_a - leakage * z[n]


@_jit
def _fault_evolution(t: float, onset: float, rate: float) -> float:
    """ω(t) of S3 (same as :func:`pinftc.faults.fault_evolution`)."""
    if t < onset:
        return 0.0
    if math.isinf(rate):
        return 1.0
    return -math.expm1(-rate * (t - onset))


@_jit
def _fault_active(t: float, rows: np.ndarray, r: int) -> bool:
    """Whether the fault at row r acts at t: t >= T_k and χ(t) = 1 (S23)."""
    onset = rows[r + 1, 0]
    if not t >= onset:
        return False
    chi = rows[r + 8, 0]
    if chi == CHI_ALWAYS:
        return True
    if chi == CHI_PERIODIC:
        period = rows[r + 9, 0]
        return np.fmod(t - onset, period) < rows[r + 10, 0] * period  # fmod is exact
    for i in range(int(rows[r + 9, 0])):
        if rows[r + 12 + 2 * i, 0] <= t < rows[r + 13 + 2 * i, 0]:
            return True
    return False


@_jit
def _fault_signature(t: float, rows: np.ndarray, r: int, j: int, tau: float) -> float:
    """ψ of joint j of an additive fault for the (saturated) command τ (S2, S23)."""
    kind = rows[r, j]
    value = rows[r + 4, j]
    if kind == FAULT_LOSS:
        return -value * tau
    if kind == FAULT_BIAS:
        return value
    drift = value * (t - rows[r + 1, j])  # FAULT_DRIFT
    cap = rows[r + 5, j]
    if drift < -cap:
        drift = -cap
    if drift > cap:
        drift = cap
    return drift


@_jit
def _fault_override(rows: np.ndarray, r: int, j: int) -> float:
    """τ_a of joint j under an overriding fault (S23), from its latched τ(T_k⁻)."""
    kind = rows[r, j]
    if kind == FAULT_LOCK:
        return rows[r + 6, j]
    if kind == FAULT_FLOAT:
        return 0.0
    sign = rows[r + 4, j]  # FAULT_HARD_OVER
    if sign == 0.0:
        sign = -1.0 if rows[r + 6, j] < 0 else 1.0
    return sign * rows[r + 5, j]


@_jit
def _reference_joint(kind: int, rows: np.ndarray, j: int, t: float) -> tuple[float, float, float]:
    """(q_d, q̇_d, q̈_d) of joint j at t (the S4 reference).

    The same arithmetic as :class:`~pinftc.reference.SinusoidalReference` and
    :class:`~pinftc.reference.MinimumJerkReference`.
    """
    if kind == REF_SINUSOID:
        amp, freq = rows[0, j], rows[1, j]
        arg = freq * t + rows[2, j]
        s = math.sin(arg)
        return rows[3, j] + amp * s, amp * freq * math.cos(arg), -amp * freq * freq * s
    start, duration = rows[0, j], rows[2, j]
    tau = min(max((t - rows[3, j]) / duration, 0.0), 1.0)
    inside = 0.0 < tau < 1.0
    p = tau**3 * (10 - 15 * tau + 6 * tau**2)
    dp = 30 * tau**2 * (1 - tau) ** 2 / duration if inside else 0.0
    ddp = 60 * tau * (1 - tau) * (1 - 2 * tau) / duration**2 if inside else 0.0
    delta = rows[1, j] - start
    return start + delta * p, delta * dp, delta * ddp


@_jit
def _plant_joint(t: float, j: int, tau: float, v: float, rows: np.ndarray) -> tuple[float, float]:
    """(τ_a, τ_a + τ_d − F) of joint j: faults (S2, S3) on τ, disturbance and friction (S1).

    ``rows`` is one run's parameter matrix (see :data:`PARAM_ROWS`).
    """
    applied = tau
    for f in range((rows.shape[0] - _P_FAULTS) // FAULT_ROWS):
        r = _P_FAULTS + FAULT_ROWS * f
        if not _fault_active(t, rows, r):
            continue
        omega = _fault_evolution(t, rows[r + 1, j], rows[r + 2, j])
        if omega != 0.0:
            applied = applied + (omega * rows[r + 3, j]) * _fault_signature(t, rows, r, j, tau)
    total = applied
    if rows[_P_DISTURBED, j] != 0.0:
        total = total + _disturbance_joint(t, j, rows)
    if rows[_P_RUBBING, j] != 0.0:
        total = total - _friction_joint(j, v, rows)
    return applied, total


@_jit
def _disturbance_joint(t: float, j: int, rows: np.ndarray) -> float:
    """τ_d of joint j at t (S1): the sinusoid, 0.0 without a disturbance."""
    if rows[_P_DISTURBED, j] == 0.0:
        return 0.0
    r = _P_DISTURBANCE
    return rows[r, j] * math.sin(rows[r + 1, j] * t + rows[r + 2, j])


@_jit
def _friction_joint(j: int, v: float, rows: np.ndarray) -> float:
    """F of joint j at q̇_j = v (S1)."""
    r = _P_FRICTION
    return rows[r, j] * v + rows[r + 1, j] * math.tanh(v / rows[r + 2, j])


# ------------------------------------------------------- array kernels (Controller API)


@_jit
def _integrate_unbounded(c: float, s: float, omega: float) -> tuple[float, float]:
    """(cos, sin) of a revolute unbounded joint moved by ω [rad]: Pinocchio's SO(2) integrate.

    The same arithmetic as ``SpecialOrthogonalOperationTpl<2>::integrate_impl`` (a rotation,
    then the first-order renormalisation ×(3 − ‖out‖²)/2), so the bits agree.
    """
    sin_o, cos_o = math.sin(omega), math.cos(omega)
    a = cos_o * c - sin_o * s
    b = sin_o * c + cos_o * s
    scale = (3.0 - (a * a + b * b)) / 2.0
    return a * scale, b * scale


@_jit
def _difference_unbounded(c0: float, s0: float, c1: float, s1: float) -> float:
    """Angle [rad] from (c0, s0) to (c1, s1): Pinocchio's SO(2) ``difference_impl`` (its log)."""
    r00 = c0 * c1 + s0 * s1
    r10 = c0 * s1 - s0 * c1
    tr = r00 + r00
    if tr > 2.0:
        return 0.0
    if tr < -2.0:
        return math.pi if r10 >= 0.0 else -math.pi
    if tr > 2.0 - 1e-2:  # near 0 asin keeps the precision acos loses
        return math.asin((r10 - (-r10)) / 2.0)
    return math.acos(tr / 2.0) if r10 >= 0.0 else -math.acos(tr / 2.0)


@_jit
def _error_joint(q: np.ndarray, qi: int, unbounded: bool, qd: float) -> float:
    """e1 = q ⊖ q_d of joint j, whose q starts at column ``qi`` of the row ``q`` (S4).

    q − q_d; on a continuous joint Pinocchio's difference from q_d's configuration
    ``integrate((1, 0), q_d)`` (as :meth:`pinftc.robot.RobotModel.configuration`) to q.
    """
    if not unbounded:
        return q[qi] - qd
    c0, s0 = _integrate_unbounded(1.0, 0.0, qd)
    return _difference_unbounded(c0, s0, q[qi], q[qi + 1])


@_jit
def _measured_configuration(
    ws: np.ndarray, p: int, n: int, nx: int, rows: np.ndarray, out: np.ndarray
) -> None:
    """q_m = q ⊕ dq (nq) into ``out`` on an arm with continuous joints (S24).

    There the q_m block of ``ws`` holds the sensor offsets dq (n); as the generic path,
    q_m is q itself when every dq is 0, else Pinocchio's integrate on every joint.
    """
    moved = False
    for j in range(n):
        moved = moved or ws[p, nx + _QM * n + j] != 0.0
    qi = 0
    for j in range(n):
        dq = ws[p, nx + _QM * n + j]
        if rows[_P_UNBOUNDED, j] != 0.0:
            if moved:
                out[qi], out[qi + 1] = _integrate_unbounded(ws[p, qi], ws[p, qi + 1], dq)
            else:
                out[qi], out[qi + 1] = ws[p, qi], ws[p, qi + 1]
            qi += 2
        else:
            out[qi] = ws[p, qi] + dq if moved else ws[p, qi]
            qi += 1


@_jit
def sig(x: np.ndarray, p: np.ndarray | float) -> np.ndarray:
    """sig^p(x) = sign(x)|x|^p, with sign(0) = 0."""
    return np.sign(x) * np.abs(x) ** p


@_jit
def practical_sliding_function(
    e: np.ndarray, lam: np.ndarray, k: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """φ(e) and φ'(e) in nonsingular form (S5, S6).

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
    z: np.ndarray,
    gains: np.ndarray,
    out: np.ndarray,
) -> None:
    """Acceleration command of the AFTSMC law and the terms its manifold reuses.

    With w = (α + βφ'(e1)) ∘ e2 + c1 atan σ + c2 ν sig^η(atan σ), ν = 1 + σ²:
    σ = e2 + α e1 + β φ(e1) (S7); u_eq = q̈_d − w − υ̂ (S10); and since
    τ = M̂(u_eq + u_sw) = RNEA(q, q̇, q̈_d − w + u_sw) (S13), the υ̂ terms cancel.
    The manifold (S9) is s = ė2 + w.

    Args:
        e1: Position error (S4), shape ``(..., n)``.
        e2: Velocity error (S4), shape ``(..., n)``.
        a_d: q̈_d, shape ``(..., n)``.
        z: Controller state ``[u_sw (n), ρ̂]``, shape ``(..., n + 1)``.
        gains: Rows α, β, λ, k, c1, c2, η (at least 7 rows), shape ``(rows, n)``.
        out: Written: a_cmd, w, σ stacked, C-contiguous of shape ``(3, *e1.shape)``
            (an output argument: returning new arrays from numba costs ~0.5 µs each).
    """
    n = gains.shape[1]
    f_e1 = np.ascontiguousarray(e1).reshape(-1)
    f_e2 = np.ascontiguousarray(e2).reshape(-1)
    f_ad = np.ascontiguousarray(a_d).reshape(-1)
    f_z = np.ascontiguousarray(z).reshape(-1)
    f_out = out.reshape((3, f_e1.size))
    for i in range(f_e1.size):
        j = i % n
        u_sw = f_z[(i // n) * (n + 1) + j]
        f_out[0, i], f_out[1, i], f_out[2, i] = _aftsmc_joint(
            f_e1[i], f_e2[i], f_ad[i], u_sw,
            gains[0, j], gains[1, j], gains[2, j], gains[3, j], gains[4, j], gains[5, j],
            gains[6, j],
        )  # fmt: skip


@_jit
def aftsmc_state_derivative(
    de2: np.ndarray,
    w: np.ndarray,
    z: np.ndarray,
    epsilon: np.ndarray,
    inv_iota_a: float,
    leakage: float,
    out: np.ndarray,
) -> None:
    """ż from (S9), (S11), (S12): s = ė2 + w; u̇_sw = −(ε + ρ̂) sign(s); ρ̂̇ = ‖s‖/ι_a − l ρ̂.

    Args:
        de2: ė2 = q̈ − q̈_d, shape ``(..., n)``.
        w: The manifold terms from :func:`aftsmc_command`, shape ``(..., n)``.
        z: Controller state ``[u_sw (n), ρ̂]``, shape ``(..., n + 1)``.
        epsilon: ε, shape ``(n,)``.
        inv_iota_a: 1/ι_a.
        leakage: l >= 0 (Interpretation 4).
        out: Written: ż = [u̇_sw, ρ̂̇], C-contiguous of shape ``z.shape``.
    """
    n = epsilon.shape[0]
    f_de2 = np.ascontiguousarray(de2).reshape(-1)
    f_w = np.ascontiguousarray(w).reshape(-1)
    f_z = np.ascontiguousarray(z).reshape(-1)
    f_zdot = out.reshape(-1)
    for row in range(f_de2.size // n):
        rho = f_z[row * (n + 1) + n]
        norm2 = 0.0
        for j in range(n):
            s = f_de2[row * n + j] + f_w[row * n + j]
            norm2 += s * s
            f_zdot[row * (n + 1) + j] = -(epsilon[j] + rho) * _sign(s)
        f_zdot[row * (n + 1) + n] = math.sqrt(norm2) * inv_iota_a - leakage * rho


@_jit
def static_law_command(
    law: int,
    e1: np.ndarray,
    e2: np.ndarray,
    a_d: np.ndarray,
    z: np.ndarray,
    rows: np.ndarray,
    out: np.ndarray,
) -> None:
    """Acceleration command of computed torque, SMC, Ref. [25] or Ref. [27], and their terms.

    The same scalar cores as the stage kernels (:func:`stage_command`), behind the
    :class:`~pinftc.controllers.base.Controller` interface.

    Args:
        law: :data:`LAW_CTC`, :data:`LAW_SMC`, :data:`LAW_REF25` or :data:`LAW_REF27`.
        e1: Position error (S4), shape ``(..., n)``.
        e2: Velocity error (S4), shape ``(..., n)``.
        a_d: q̈_d, shape ``(..., n)``.
        z: Controller state, shape ``(..., n)`` for Ref. [27] (w), else unused.
        rows: The law's parameter rows, shape ``(rows, n)``.
        out: Written: a_cmd, T, s stacked, C-contiguous of shape ``(3, *e1.shape)``.
    """
    n = rows.shape[1]
    f_e1 = np.ascontiguousarray(e1).reshape(-1)
    f_e2 = np.ascontiguousarray(e2).reshape(-1)
    f_ad = np.ascontiguousarray(a_d).reshape(-1)
    f_z = np.ascontiguousarray(z).reshape(-1)
    f_out = out.reshape((3, f_e1.size))
    for i in range(f_e1.size):
        j = i % n
        w = f_z[i] if law == LAW_REF27 else 0.0
        f_out[0, i], f_out[1, i], f_out[2, i] = _static_law_joint(
            law, rows, j, f_e1[i], f_e2[i], f_ad[i], w
        )


@_jit
def sign_gain(gain: np.ndarray, s: np.ndarray, out: np.ndarray) -> None:
    """Write gain ∘ sign(s) over the last axis (Ref. [25]'s torque term, Ref. [27]'s ẇ)."""
    n = gain.shape[0]
    f_s = np.ascontiguousarray(s).reshape(-1)
    f_out = out.reshape(-1)
    for i in range(f_s.size):
        f_out[i] = gain[i % n] * _sign(f_s[i])


def aftsmc_law_rows(
    gain_rows: np.ndarray, epsilon: np.ndarray, inv_iota_a: float, leakage: float
) -> np.ndarray:
    """Parameter matrix of :data:`LAW_AFTSMC`: rows α..η, ε, 1/ι_a, l, shape (10, n)."""
    n = epsilon.shape[0]
    return np.vstack((gain_rows[:7], epsilon, np.full(n, inv_iota_a), np.full(n, leakage)))


# ------------------------------------------- array kernels for the simulator's generic path


@_jit
def reference_values(t: float, kind: int, rows: np.ndarray, out: np.ndarray) -> None:
    """Write q_d, q̇_d, q̈_d at ``t`` of a lowered reference to ``out`` (3, n).

    ``kind``: :data:`REF_SINUSOID` or :data:`REF_MINIMUM_JERK`; ``rows``: its 4 parameter
    rows (n columns), as in a parameter matrix (:data:`PARAM_ROWS`).
    """
    for j in range(rows.shape[1]):
        out[0, j], out[1, j], out[2, j] = _reference_joint(kind, rows, j, t)


@_jit
def plant_torques(
    t: float, tau: np.ndarray, v: np.ndarray, rows: np.ndarray, out: np.ndarray
) -> None:
    """Write τ_a and τ_a + τ_d − F(q̇) for a (saturated) command τ to ``out`` (2, n).

    The same arithmetic as :func:`plant_input` without saturation, for one run whose
    parameter matrix is ``rows`` (:data:`PARAM_ROWS`; the law and reference rows unused).
    """
    for j in range(tau.shape[0]):
        out[0, j], out[1, j] = _plant_joint(t, j, tau[j], v[j], rows)


# ------------------------------------------------- the digital controller's period (loop)
#
# One period of :class:`pinftc.loop.DigitalController` in two calls around the nominal RNEA
# (which numba cannot call), on one preallocated array ``work`` (DIGITAL_ROWS, n): the rows
# of :data:`DIGITAL_BLOCKS`, then the law's a_cmd and two terms (as
# :func:`aftsmc_command` and :func:`static_law_command` write them), then the parameters:
# the law's rows (LAW_ROWS), the reference's 4 and the torque limits. One array because
# numba unboxes each array argument on every call.

DIGITAL_BLOCKS = (
    "v_prev", "a_filtered", "qd", "vd", "ad", "e1", "e2", "de2", "tau_unclipped",
    "a_cmd", "term1", "term2",
)  # fmt: skip
"""The first rows of a digital controller's ``work`` array (n columns each); the law's
parameter rows start at row :data:`DIGITAL_PARAMS`."""
_DV, _DAF, _DQD, _DVD, _DAD, _DE1, _DE2, _DDE2, _DTAU, _DCMD = range(10)
DIGITAL_PARAMS = len(DIGITAL_BLOCKS)
DIGITAL_ROWS = DIGITAL_PARAMS + LAW_ROWS + 5
"""Rows of a digital controller's ``work``: the blocks, the law's rows, the reference's 4,
the torque limits."""


@_jit
def digital_command(
    t: float,
    interval: float,
    blend: float,
    have_prev: bool,
    q: np.ndarray,
    v: np.ndarray,
    work: np.ndarray,
    z: np.ndarray,
    law: int,
    ref_kind: int,
) -> bool:
    """The period's work before the nominal RNEA; False (nothing written) if q or q̇ is not finite.

    The backward-difference q̈ estimate (v − v_prev)/T (0 at the first call) and its
    low-pass filter a_f += blend (a_est − a_f), blend = T/(T + τ_f); the reference (S4) at
    ``t``, e1 = q − q_d, e2 = q̇ − q̇_d (Euclidean joints), ė2 ≈ a_f − q̈_d; the law's
    acceleration command and terms by the same kernels as the controller classes.

    Args:
        t: Time of the measurement [s].
        interval: T, the time this period stands for [s].
        blend: T / (T + τ_f).
        have_prev: Whether ``work``'s v_prev row holds the previous call's q̇.
        q: Measured joint angles (n,).
        v: Measured joint velocities (n,) [rad/s].
        work: (:data:`DIGITAL_ROWS`, n), updated (see :data:`DIGITAL_BLOCKS`).
        z: The controller's state (read).
        law: Law code (:data:`LAWS`).
        ref_kind: :data:`REF_SINUSOID` or :data:`REF_MINIMUM_JERK`.
    """
    n = v.shape[0]
    for j in range(n):
        if not (math.isfinite(q[j]) and math.isfinite(v[j])):
            return False
    rows = work[DIGITAL_PARAMS : DIGITAL_PARAMS + LAW_ROWS]
    ref = work[DIGITAL_PARAMS + LAW_ROWS : DIGITAL_PARAMS + LAW_ROWS + 4]
    for j in range(n):
        a_est = (v[j] - work[_DV, j]) / interval if have_prev else 0.0
        work[_DAF, j] = work[_DAF, j] + blend * (a_est - work[_DAF, j])
        work[_DV, j] = v[j]
        work[_DQD, j], work[_DVD, j], work[_DAD, j] = _reference_joint(ref_kind, ref, j, t)
        work[_DE1, j] = q[j] - work[_DQD, j]
        work[_DE2, j] = v[j] - work[_DVD, j]
        work[_DDE2, j] = work[_DAF, j] - work[_DAD, j]  # ė2 estimate, for ż (S9)
    terms = work[_DCMD : _DCMD + 3]
    if law == LAW_AFTSMC:
        aftsmc_command(work[_DE1], work[_DE2], work[_DAD], z, rows, terms)
    else:
        static_law_command(law, work[_DE1], work[_DE2], work[_DAD], z, rows, terms)
    return True


@_jit
def digital_advance(
    law: int,
    interval: float,
    limited: bool,
    tau: np.ndarray,
    work: np.ndarray,
    z: np.ndarray,
    zdot: np.ndarray,
    out: np.ndarray,
) -> None:
    """The period's work after the nominal RNEA: torque, clipping, z advanced in place.

    τ = RNEA(q, q̇, a_cmd), minus (k5 + k6) sign(s) for Ref. [25] (S16), into ``work``'s
    tau_unclipped row; the command clipped at ±limit into ``out`` (``out`` may be ``tau``);
    ż by the controller classes' kernels (AFTSMC S9, S11, S12; Ref. [27] S18) and
    z ← z + T ż (forward Euler, no anti-windup).

    Args:
        law: Law code.
        interval: T [s].
        limited: Whether ``work``'s last row holds torque limits.
        tau: The nominal RNEA's torque (n,) [N m].
        work: See :func:`digital_command`; tau_unclipped written.
        z: The controller's state, advanced in place.
        zdot: (z.size,) scratch for ż.
        out: (n,), written: the command sent [N m].
    """
    n = tau.shape[0]
    rows = work[DIGITAL_PARAMS : DIGITAL_PARAMS + LAW_ROWS]
    raw = work[_DTAU]
    if law == LAW_REF25:  # τ = RNEA(...) − (k5 + k6) sign(s) (S16)
        sign_gain(rows[10], work[_DCMD + 2], raw)
        for j in range(n):
            raw[j] = tau[j] - raw[j]
    else:
        for j in range(n):
            raw[j] = tau[j]
    limits = work[DIGITAL_ROWS - 1]
    for j in range(n):
        sent = raw[j]
        if limited:
            if sent > limits[j]:
                sent = limits[j]
            elif sent < -limits[j]:
                sent = -limits[j]
        out[j] = sent
    if law == LAW_AFTSMC:
        aftsmc_state_derivative(
            work[_DDE2], work[_DCMD + 1], z, rows[7], rows[8, 0], rows[9, 0], zdot
        )
    elif law == LAW_REF27:
        sign_gain(rows[14], work[_DCMD + 2], zdot)
    else:
        return
    for c in range(z.shape[0]):
        z[c] = z[c] + interval * zdot[c]


# ---------------------------------------------------------- closed-loop stage kernels
#
# Indexing: ``p`` is a position in the batch of runs still advancing (rows of x, ws, derivs,
# io and the log chunk); ``members[p]`` is that run's index in ``params``, which keeps one
# parameter matrix per run of the batch for its whole life (runs that stop are dropped from
# the positions, not from the parameters). Few arguments on purpose: numba unboxes every
# array argument on each call (~0.1-0.2 µs each), and these run three times per stage.


@_jit
def _measure(
    t: float, at_sample: bool, p: int, b: int, n: int, nx: int, rows: np.ndarray,
    ws: np.ndarray, noise: np.ndarray, sample: int, extra: int,
) -> None:  # fmt: skip
    """q_m, q̇_m and their errors into ws (S24), as :meth:`pinftc.faults.FaultModel.measure`.

    Biases and noise draws add, in fault order, to dq and q̇ (q_m = q + dq when some dq is
    not 0); then each active frozen sensor holds its joints at the values it latched at its
    first logged sample (``at_sample``), q_m through q_m + (q_held − q_m) as the plant's
    difference and integrate do; an inactive one forgets them. With continuous joints
    (``extra`` = nq − nv > 0; no frozen sensors there) the q_m block keeps dq and e1_m is
    left to the caller (:func:`_measured_configuration`).
    """
    qm, vm = nx + _QM * n, nx + _VM * n
    dq = ws[p, nx + _E1M * n : nx + _E1M * n + n]  # scratch until the errors are written
    for j in range(n):
        dq[j] = 0.0
    n_faults = (rows.shape[0] - _P_FAULTS) // FAULT_ROWS
    for f in range(n_faults):
        r = _P_FAULTS + FAULT_ROWS * f
        kind = rows[r, 0]
        if (kind != FAULT_SENSOR_BIAS and kind != FAULT_NOISE) or not _fault_active(t, rows, r):
            continue
        for j in range(n):
            mask = rows[r + 3, j]
            if kind == FAULT_SENSOR_BIAS:
                dq[j] = dq[j] + mask * rows[r + 4, j]
                ws[p, vm + j] = ws[p, vm + j] + mask * rows[r + 5, j]
            else:
                dq[j] = dq[j] + mask * noise[b, sample, 0, j]
                ws[p, vm + j] = ws[p, vm + j] + mask * noise[b, sample, 1, j]
    moved = False
    for j in range(n):
        moved = moved or dq[j] != 0.0
    if extra > 0:  # q_m = q ⊕ dq has nq entries: the caller integrates, e1_m with it
        for j in range(n):
            ws[p, qm + j] = dq[j]
            ws[p, nx + _E2M * n + j] = ws[p, vm + j] - ws[p, nx + _VD * n + j]
        return
    if moved:
        for j in range(n):
            ws[p, qm + j] = ws[p, j] + dq[j]
    for f in range(n_faults):
        r = _P_FAULTS + FAULT_ROWS * f
        if rows[r, 0] != FAULT_FROZEN:
            continue
        if not _fault_active(t, rows, r):
            rows[r + 7, 0] = 0.0  # between windows: the next one latches anew
            continue
        if rows[r + 7, 0] == 0.0 and at_sample:
            rows[r + 7, 0] = 1.0
            for j in range(n):
                rows[r + 6, j] = ws[p, qm + j]
                rows[r + 11, j] = ws[p, vm + j]
        if rows[r + 7, 0] != 0.0:
            for j in range(n):
                on = rows[r + 3, j] > 0.0
                if on:
                    ws[p, vm + j] = rows[r + 11, j]
                step = rows[r + 6, j] - ws[p, qm + j] if on else 0.0
                ws[p, qm + j] = ws[p, qm + j] + step
    for j in range(n):
        ws[p, nx + _E1M * n + j] = ws[p, qm + j] - ws[p, nx + _QD * n + j]
        ws[p, nx + _E2M * n + j] = ws[p, vm + j] - ws[p, nx + _VD * n + j]


@_jit
def stage_command(
    stage: int,
    t: float,
    h: float,
    x: np.ndarray,
    derivs: np.ndarray,
    a_row: np.ndarray,
    ws: np.ndarray,
    io: np.ndarray,
    members: np.ndarray,
    law: int,
    params: np.ndarray,
    groups: np.ndarray,
    table: np.ndarray,
    noise: np.ndarray,
    sample: int,
) -> None:
    """Stage state, reference, errors, what the controller reads and the law's command.

    Writes into ``ws``: the stage state ``x + h Σ_{j<stage} a_j D_j`` (first nx columns),
    q_d, q̇_d, q̈_d at ``t`` (S4 reference), e1 = q − q_d, e2 = q̇ − q̇_d (S4), and the
    acceleration command whose nominal RNEA is the torque: q̈_d − K_d e2 − K_p e1 (S21) or
    q̈_d − w + u_sw (S13) with w and σ (S7, S9) kept for :func:`stage_derivative`. Writes the
    measured q, q̇ (S24: the true ones without sensor faults) and the command into ``io[0]``,
    ``io[1]``, ``io[2]`` for the nominal RNEA, the true stage q, q̇ into ``io[4]``, ``io[5]``
    for the plant's ABA.

    Args:
        stage: Stage index i of the Runge–Kutta method.
        t: Stage time [s].
        h: Step [s].
        x: States at the start of the step, (m, nx).
        derivs: Stage derivatives, (stages, m, nx); rows < ``stage`` are used.
        a_row: Row i of the Butcher matrix.
        ws: Stage workspace, (m, nx + len(WS_BLOCKS) n), written.
        io: Pinocchio's inputs and outputs, (6, m, n): measured q, q̇, command/total torque,
            τ/q̈, true q, q̇.
        members: Run (index in ``params``) of each position, (m,) integers.
        law: :data:`LAW_CTC` or :data:`LAW_AFTSMC` (one law per batch).
        params: Every run's parameter matrix, (B, P, n) (:data:`PARAM_ROWS`).
        groups: (2, B) integers: row 0, the first run with the same reference as run b
            (row 1: the same disturbance); time functions are evaluated once per group.
        table: (B, 4, n) scratch: rows 0-2 get q_d, q̇_d, q̈_d of each reference group.
        noise: (B, S, 2, n): run b's sensor-noise draws n_q, n_v at sample k (S24; S = 1 of
            zeros when no run has noise).
        sample: The step index k whose noise draws the stage uses (held over its stages).
    """
    batch, nx = x.shape
    n = params.shape[2]
    extra = nx - derivs.shape[2]  # nq − nv: one more q entry per continuous joint
    nq = n + extra
    for b in range(groups.shape[1]):
        if groups[0, b] == b:
            rows = params[b]
            ref = rows[_P_REFERENCE : _P_REFERENCE + 4]
            ref_kind = int(rows[_P_REFERENCE_KIND, 0])
            for j in range(n):
                table[b, 0, j], table[b, 1, j], table[b, 2, j] = _reference_joint(
                    ref_kind, ref, j, t
                )
    for p in prange(batch):
        rows = params[members[p]]
        values = table[groups[0, members[p]]]
        qi = 0  # q column of tangent column c < n
        for c in range(nx - extra):
            inc = 0.0
            for j in range(stage):
                if a_row[j] != 0.0:
                    inc += a_row[j] * derivs[j, p, c]
            if c >= n:
                ws[p, c + extra] = x[p, c + extra] + h * inc if stage > 0 else x[p, c + extra]
            elif rows[_P_UNBOUNDED, c] != 0.0:  # q ⊕ h Σ a_j q̇_j on the circle (stage 0: q)
                if stage > 0:
                    ws[p, qi], ws[p, qi + 1] = _integrate_unbounded(x[p, qi], x[p, qi + 1], h * inc)
                else:
                    ws[p, qi], ws[p, qi + 1] = x[p, qi], x[p, qi + 1]
                qi += 2
            else:
                ws[p, qi] = x[p, qi] + h * inc if stage > 0 else x[p, qi]
                qi += 1
        e1, e2, ad = nx + _E1 * n, nx + _E2 * n, nx + _AD * n  # ws columns of the blocks
        a_cmd, w, sigma = nx + _ACMD * n, nx + _W * n, nx + _SIGMA * n
        qi = 0
        for j in range(n):
            unbounded = rows[_P_UNBOUNDED, j] != 0.0
            ws[p, nx + _QD * n + j] = values[0, j]
            ws[p, nx + _VD * n + j] = values[1, j]
            ws[p, ad + j] = values[2, j]
            ws[p, e1 + j] = _error_joint(ws[p], qi, unbounded, values[0, j])
            ws[p, e2 + j] = ws[p, nq + j] - values[1, j]
            io[5, p, j] = ws[p, nq + j]
            ws[p, nx + _QM * n + j] = 0.0 if extra > 0 else ws[p, qi]  # dq = 0, or q_m = q
            ws[p, nx + _VM * n + j] = ws[p, nq + j]
            qi += 2 if unbounded else 1
        for c in range(nq):
            io[4, p, c] = ws[p, c]
            io[0, p, c] = ws[p, c]
        if rows[_P_SENSED, 0] != 0.0:  # the controller reads q_m, q̇_m (S24)
            _measure(t, stage == 0, p, members[p], n, nx, rows, ws, noise, sample, extra)
            e1, e2 = nx + _E1M * n, nx + _E2M * n
            if extra > 0:  # q_m = q ⊕ dq (nq) straight into the RNEA's input
                _measured_configuration(ws, p, n, nx, rows, io[0, p])
                qi = 0
                for j in range(n):
                    unbounded = rows[_P_UNBOUNDED, j] != 0.0
                    ws[p, e1 + j] = _error_joint(io[0, p], qi, unbounded, values[0, j])
                    qi += 2 if unbounded else 1
            else:
                for j in range(n):
                    io[0, p, j] = ws[p, nx + _QM * n + j]
        for j in range(n):
            io[1, p, j] = ws[p, nx + _VM * n + j]
            if law != LAW_AFTSMC:  # a law whose command needs no ż; w keeps T, sigma s
                ws[p, a_cmd + j], ws[p, w + j], ws[p, sigma + j] = _static_law_joint(
                    law, rows, j, ws[p, e1 + j], ws[p, e2 + j], values[2, j],
                    ws[p, nq + n + j] if law == LAW_REF27 else 0.0,
                )  # fmt: skip
                io[2, p, j] = ws[p, a_cmd + j]
        if law == LAW_AFTSMC:
            # The steps of _aftsmc_joint in phases over the joints: the libm calls of one
            # phase are independent, so they overlap in the CPU (measured: 0.71 -> 0.41 µs
            # per panda run and stage). w holds x, then atan σ, then w; a_cmd holds α + βφ'.
            for j in range(n):
                ws[p, w + j] = _phi_argument(ws[p, e1 + j], rows[2, j], rows[3, j])
            for j in range(n):
                ws[p, sigma + j], ws[p, a_cmd + j] = _sliding_variable(
                    ws[p, e1 + j], ws[p, e2 + j], ws[p, w + j],
                    rows[0, j], rows[1, j], rows[2, j], rows[3, j],
                )  # fmt: skip
            for j in range(n):
                ws[p, w + j] = math.atan(ws[p, sigma + j])
            for j in range(n):
                ws[p, w + j] = _manifold_terms(
                    ws[p, e2 + j], ws[p, sigma + j], ws[p, w + j], ws[p, a_cmd + j],
                    rows[4, j], rows[5, j], rows[6, j],
                )  # fmt: skip
                ws[p, a_cmd + j] = ws[p, ad + j] - ws[p, w + j] + ws[p, nq + n + j]  # u_sw = z_j
                io[2, p, j] = ws[p, a_cmd + j]


@_jit
def plant_input(
    t: float, tau: np.ndarray, ws: np.ndarray, io: np.ndarray, members: np.ndarray,
    params: np.ndarray, groups: np.ndarray, table: np.ndarray, sample: bool,
) -> None:  # fmt: skip
    """Saturation, actuator faults (S2, S3), disturbance and friction (S1).

    Writes into ``ws``: the command τ, the applied torque τ_a = sat(τ) + Σ_k ω_k(t) m_k ∘ ψ_k
    over the active additive faults (:data:`FAULT_LOSS`, ...), then replaced on the joints
    of each active overriding fault in list order (S23), the saturation flags, and the
    total joint torque τ_a + τ_d(t) − F(q̇) that enters forward dynamics, also into
    ``io[2]`` for Pinocchio's ABA. At a logged sample an overriding fault that is not
    active (or not yet latched) latches sat(τ) as its τ(T_k⁻) in its parameter rows.

    Args:
        t: Stage time [s].
        tau: Commanded torque from the nominal RNEA, (n,) for one position or (m, n).
        ws: Stage workspace (see :func:`stage_command`).
        io: Pinocchio's inputs and outputs (see :func:`stage_command`).
        members: Run of each position, (m,).
        params: Every run's parameter matrix, (B, P, n) (:data:`PARAM_ROWS`).
        groups: See :func:`stage_command` (row 1: disturbance groups).
        table: See :func:`stage_command`; row 3 gets each disturbance group's τ_d(t).
        sample: Whether ``t`` is a logged sample (the start of a step, stage 0).
    """
    batch = ws.shape[0]
    n = params.shape[2]
    tau2 = tau.reshape((batch, tau.size // batch))  # (m, nq) io[3] or one run's (n,)
    nx = ws.shape[1] - _WS * n
    for b in range(groups.shape[1]):
        if groups[1, b] == b:
            rows = params[b]
            for j in range(n):
                table[b, 3, j] = _disturbance_joint(t, j, rows)
    for p in prange(batch):
        rows = params[members[p]]
        disturbance = table[groups[1, members[p]], 3]
        nq = n  # q̇ of the stage state starts at nq: one more column per continuous joint
        for j in range(n):
            nq += int(rows[_P_UNBOUNDED, j])
        for j in range(n):
            command = tau2[p, j]
            if rows[_P_OFFSET, j] != 0.0:  # Ref. [25]: τ = RNEA(...) − (k5 + k6) sign(s)
                command = command - rows[10, j] * _sign(ws[p, nx + _SIGMA * n + j])
            clipped = command
            if rows[_P_SATURATED, j] != 0.0:
                lim = rows[_P_LIMITS, j]
                if clipped > lim:
                    clipped = lim
                elif clipped < -lim:
                    clipped = -lim
                ws[p, nx + _SAT * n + j] = 1.0 if clipped != command else 0.0
            else:
                ws[p, nx + _SAT * n + j] = 0.0
            ws[p, nx + _TAU * n + j] = command
            ws[p, nx + _TAUA * n + j] = clipped
            ws[p, nx + _TOTAL * n + j] = clipped  # kept for ψ = −κ sat(τ) below
        # Additive faults in order, each ω once (T_k and ι are the same on every joint).
        n_faults = (rows.shape[0] - _P_FAULTS) // FAULT_ROWS
        overriding = False
        for f in range(n_faults):
            r = _P_FAULTS + FAULT_ROWS * f
            if rows[r, 0] >= FAULT_SENSOR_BIAS:  # acts on the measurement (S24)
                continue
            if rows[r, 0] >= FAULT_LOCK:
                overriding = True
                continue
            if not _fault_active(t, rows, r):
                continue
            omega = _fault_evolution(t, rows[r + 1, 0], rows[r + 2, 0])
            if omega != 0.0:
                for j in range(n):
                    psi = _fault_signature(t, rows, r, j, ws[p, nx + _TOTAL * n + j])
                    ws[p, nx + _TAUA * n + j] += (omega * rows[r + 3, j]) * psi
        if overriding:  # then the overriding ones, the later winning (S23)
            for f in range(n_faults):
                r = _P_FAULTS + FAULT_ROWS * f
                if rows[r, 0] < FAULT_LOCK or rows[r, 0] >= FAULT_SENSOR_BIAS:
                    continue
                active = _fault_active(t, rows, r)
                if sample and (not active or rows[r + 7, 0] == 0.0):
                    for j in range(n):  # τ(T_k⁻): the saturated command of this sample
                        rows[r + 6, j] = ws[p, nx + _TOTAL * n + j]
                        rows[r + 7, j] = 1.0
                if active:
                    for j in range(n):
                        if rows[r + 3, j] > 0.0:
                            ws[p, nx + _TAUA * n + j] = _fault_override(rows, r, j)
        for j in range(n):
            total = ws[p, nx + _TAUA * n + j]
            if rows[_P_DISTURBED, j] != 0.0:
                total = total + disturbance[j]
            if rows[_P_RUBBING, j] != 0.0:
                total = total - _friction_joint(j, ws[p, nq + j], rows)
            ws[p, nx + _TOTAL * n + j] = total
            io[2, p, j] = total


@_jit
def stage_derivative(
    stage: int,
    acc: np.ndarray,
    ws: np.ndarray,
    derivs: np.ndarray,
    members: np.ndarray,
    law: int,
    params: np.ndarray,
    log: np.ndarray,
    row: int,
    t: float,
) -> None:
    """Stage derivative D_i = [q̇, q̈, ż] from the plant's q̈, and the optional log row.

    For the AFTSMC, ż = [−(ε + ρ̂) sign(s), ‖s‖/ι_a − l ρ̂] with s = (q̈ − q̈_d) + w
    (S9, S11, S12); static laws have no ż.

    Args:
        stage: Stage index i.
        acc: q̈ from forward dynamics, (n,) for one position or (m, n).
        ws: Stage workspace (see :func:`stage_command`).
        derivs: Stage derivatives, (stages, m, nx); row ``stage`` is written.
        members: Run of each position, (m,).
        law: Law code.
        params: Every run's parameter matrix, (B, P, n) (:data:`PARAM_ROWS`).
        log: Sample log, (samples, m, 1 + 11 n + nz + n_internals n [+ 2 n for q_m, q̇_m]),
            by position.
        row: Log row to write, or −1.
        t: Time of the sample [s].
    """
    _, batch, nd = derivs.shape
    n = params.shape[2]
    nz = nd - 2 * n
    nx = ws.shape[1] - _WS * n  # the stage state is [q (nq) | q̇, z]
    nq = nx - n - nz
    extra = nq - n
    acc2 = acc.reshape((batch, acc.size // batch))  # (m, nq) io[3] or one run's (n,)
    internals = 2 if law in (LAW_AFTSMC, LAW_REF27) else (0 if law == LAW_CTC else 1)
    logged = 1 + 11 * n + extra + nz  # column of the first internal (q takes nq columns)
    measured = logged + internals * n  # column of q_m in a log row that has it
    for p in prange(batch):
        rows = params[members[p]]
        norm2 = 0.0
        for j in range(n):
            a = acc2[p, j]
            derivs[stage, p, j] = ws[p, nq + j]
            derivs[stage, p, n + j] = a
            if law == LAW_AFTSMC:
                s = (a - ws[p, nx + _AD * n + j]) + ws[p, nx + _W * n + j]
                norm2 += s * s
                rho = ws[p, nq + 2 * n]
                derivs[stage, p, 2 * n + j] = -(rows[7, j] + rho) * _sign(s)
                if row >= 0:
                    log[row, p, logged + j] = ws[p, nx + _SIGMA * n + j]
                    log[row, p, logged + n + j] = s
            elif law == LAW_REF27:  # ẇ = k_i sign(s) (S18); internals T, s
                s = ws[p, nx + _SIGMA * n + j]
                derivs[stage, p, 2 * n + j] = rows[14, j] * _sign(s)
                if row >= 0:
                    log[row, p, logged + j] = ws[p, nx + _W * n + j]
                    log[row, p, logged + n + j] = s
            elif law != LAW_CTC and row >= 0:  # SMC, Ref. [25]: internal s
                log[row, p, logged + j] = ws[p, nx + _SIGMA * n + j]
        if law == LAW_AFTSMC:
            rho = ws[p, nq + 2 * n]
            if rows[10, 0] != 0.0:  # conditional anti-windup (S27), where some joint clips
                clipping = False
                for j in range(n):
                    clipping = clipping or ws[p, nx + _SAT * n + j] != 0.0
                if clipping:
                    norm2 = 0.0
                    for j in range(n):
                        s = derivs[stage, p, 2 * n + j]  # u̇_sw,j
                        tau = ws[p, nx + _TAU * n + j]
                        clipped = ws[p, nx + _SAT * n + j] != 0.0
                        derivs[stage, p, 2 * n + j] = _windup_joint(s, tau, clipped)
                        if not clipped:
                            s = (acc2[p, j] - ws[p, nx + _AD * n + j]) + ws[p, nx + _W * n + j]
                            norm2 += s * s
            derivs[stage, p, 3 * n] = math.sqrt(norm2) * rows[8, 0] - rows[9, 0] * rho
        if row >= 0:
            out = log[row, p]
            out[0] = t
            for c in range(nq):
                out[1 + c] = ws[p, c]
            blocks = out[1 + extra :]  # the n-wide blocks after q (nq columns)
            for j in range(n):
                blocks[n + j] = ws[p, nq + j]
                blocks[2 * n + j] = acc2[p, j]
                blocks[3 * n + j] = ws[p, nx + _QD * n + j]
                blocks[4 * n + j] = ws[p, nx + _VD * n + j]
                blocks[5 * n + j] = ws[p, nx + _AD * n + j]
                blocks[6 * n + j] = ws[p, nx + _TAU * n + j]
                blocks[7 * n + j] = ws[p, nx + _TAUA * n + j]
                blocks[8 * n + j] = ws[p, nx + _SAT * n + j]
                blocks[9 * n + j] = ws[p, nx + _E1 * n + j]
                blocks[10 * n + j] = ws[p, nx + _E2 * n + j]
            for c in range(nz):
                blocks[11 * n + c] = ws[p, nq + n + c]
            if out.shape[0] > measured:  # a batch with sensor faults logs q_m, q̇_m (S24)
                if extra > 0:
                    _measured_configuration(ws, p, n, nx, rows, out[measured : measured + nq])
                else:
                    for j in range(n):
                        out[measured + j] = ws[p, nx + _QM * n + j]
                for j in range(n):
                    out[measured + nq + j] = ws[p, nx + _VM * n + j]


@_jit
def step_update(
    h: float, x: np.ndarray, derivs: np.ndarray, b_row: np.ndarray, members: np.ndarray,
    params: np.ndarray,
) -> int:  # fmt: skip
    """Advance x ← x + h Σ_j b_j D_j; return how many positions left their bounds.

    A position is bad when some |q̇_i| > its run's bound or q̇ or z is not finite (as the
    generic path's check; q itself is not checked). :func:`out_of_bounds` says which.

    Args:
        h: Step [s].
        x: States, (m, nx), updated in place.
        derivs: Stage derivatives, (stages, m, nx).
        b_row: Butcher weights b.
        members: Run of each position, (m,).
        params: Every run's parameter matrix, (B, P, n) (:data:`PARAM_ROWS`).
    """
    batch, nx = x.shape
    n = params.shape[2]
    extra = nx - derivs.shape[2]  # nq − nv
    count = 0
    for p in prange(batch):
        rows = params[members[p]]
        bound = rows[_P_BOUND, 0]
        ok = True
        qi = 0
        for c in range(nx - extra):
            inc = 0.0
            for j in range(b_row.shape[0]):
                if b_row[j] != 0.0:
                    inc += b_row[j] * derivs[j, p, c]
            if c < n:  # q ⊕ h Σ b_j q̇_j, as pin.integrate (q itself is not checked)
                if rows[_P_UNBOUNDED, c] != 0.0:
                    x[p, qi], x[p, qi + 1] = _integrate_unbounded(x[p, qi], x[p, qi + 1], h * inc)
                    qi += 2
                else:
                    x[p, qi] = x[p, qi] + h * inc
                    qi += 1
                continue
            value = x[p, c + extra] + h * inc
            x[p, c + extra] = value
            if not (math.isfinite(value) and (c >= 2 * n or abs(value) <= bound)):
                ok = False
        if not ok:
            count += 1
    return count


def out_of_bounds(x: np.ndarray, n: int, bounds: np.ndarray) -> np.ndarray:
    """Which positions :func:`step_update` counted as bad, (m,) booleans (the same test).

    Args:
        x: States, (m, nx).
        n: Number of joints.
        bounds: Each position's bound on |q̇_i|, (m,) [rad/s].
    """
    finite = np.isfinite(x[:, n:]).all(axis=1)
    inside = (np.abs(x[:, n : 2 * n]) <= bounds[:, None]).all(axis=1)
    return ~(finite & inside)


stage_command_threaded = _threaded(stage_command)
""":func:`stage_command` over numba's threads (``numba.set_num_threads``)."""
plant_input_threaded = _threaded(plant_input)
""":func:`plant_input` over numba's threads."""
stage_derivative_threaded = _threaded(stage_derivative)
""":func:`stage_derivative` over numba's threads."""
step_update_threaded = _threaded(step_update)
""":func:`step_update` over numba's threads."""
