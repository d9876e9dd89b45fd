"""The proposed adaptive fault-tolerant sliding-mode controller (SPEC S5–S13; paper 10–18)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from pinftc import _kernels
from pinftc._validation import as_joint_vector
from pinftc.controllers.base import Array, Controller, Gains, Vector
from pinftc.errors import GainError, PinftcWarning

if TYPE_CHECKING:
    from pinftc.robot import RobotModel

__all__ = ["AFTSMC", "AFTSMCGains"]


@dataclass(frozen=True)
class AFTSMCGains(Gains):
    """Gains of the AFTSMC. Vectors are per joint; scalars broadcast.

    Attributes:
        alpha: α > 0, linear term of σ (S7).
        beta: β > 0, weight of the practical term φ (S7).
        lam: λ ∈ (0, 2), exponent in φ (S5); outside (1, 2) warns (SPEC 9, item 1).
        k: k > 0, tanh gain in φ (S5).
        c1: c1 > 0 (S9).
        c2: c2 > 0 (S9).
        eta: η ∈ (0, 1), fast-terminal exponent (S9; SPEC 9, item 2).
        epsilon: ε > 0, switching gain floor (S11) [rad/s³].
        iota_a: ι_a > 0, adaptation gain (S12).
        rho0: ρ̂(0) >= 0 (S12).
        leakage: l >= 0, optional ρ̂ leakage (SPEC 9, item 4).
    """

    alpha: Vector = 0.02
    beta: Vector = 200.0
    lam: Vector = 0.9
    k: Vector = 10.0
    c1: Vector = 0.1
    c2: Vector = 0.01
    eta: Vector = 0.5
    epsilon: Vector = 1.0
    iota_a: float = 1.0
    rho0: float = 0.0
    leakage: float = 0.0

    def __post_init__(self) -> None:
        self._check_interval("alpha", "beta", "k", "c1", "c2", "epsilon", low=0.0)
        (lam,) = self._check_interval("lam", low=0.0, high=2.0)
        if np.any((lam <= 1.0) | (lam >= 2.0)):
            warnings.warn(
                f"AFTSMC lam = {lam.tolist()} is outside (1, 2), the range of the paper's "
                "proof; the nonsingular form (S5-S6) is still well defined (SPEC 9, item 1)",
                PinftcWarning,
                stacklevel=3,
            )
        self._check_interval("eta", low=0.0, high=1.0)
        self._check_interval("iota_a", low=0.0)
        self._check_interval("rho0", "leakage", low=0.0, low_open=False)
        for name in ("iota_a", "rho0", "leakage"):
            if np.ndim(getattr(self, name)) != 0:
                raise GainError(name, getattr(self, name), "a scalar")

    @classmethod
    def paper(cls) -> AFTSMCGains:
        """Section 4 of the paper, with SPEC defaults η = 0.5, ι_a = 1, ρ̂_0 = 0."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PinftcWarning)  # λ = 0.9 is the paper's own value
            return cls()

    @classmethod
    def tuned(cls) -> AFTSMCGains:
        """Gains found by a small grid search to track the paper scenario better.

        Search (``benchmarks/aftsmc_gain_search.py``, run on ``paper_scenario(fault_rate=1)``):
        α ∈ {0.02, 1, 5}, β ∈ {5, 20, 200}, c1 ∈ {1, 5, 20}, c2 ∈ {0.01, 0.1, 1},
        ε ∈ {1, 10}, everything else as :meth:`paper` (λ = 0.9, k = 10, η = 0.5, ι_a = 1):
        162 runs. Admissible: completes, peak torque per joint no larger than with the
        paper's gains, chattering index at most twice theirs (84 were). Chosen: the lowest
        geometric mean of the ratios to the paper's gains of convergence_time_e1,
        convergence_time_e2, steady_state_error_e1 and post_fault_steady_state_error_e1.
        The paper's Table 2 played no part.

        Result: only β (200 → 20), c1 (0.1 → 20), c2 (0.01 → 0.1) and ε (1 → 10) change.
        On the paper scenario (ι = 1), paper gains → these: convergence time e1
        3.74 → 0.40 s, e2 0.615 → 0.484 s; pre-fault steady-state error e1
        0.0093 → 0.00025 rad, e2 0.0031 → 0.0016 rad/s; post-fault e1
        0.0045 → 0.00035 rad; peak torques 3856 → 1630 and 223 → 185 N m; chattering
        index 1001 → 498 N m/s; IAE 0.312 → 0.102 rad s. Worse: RMS of e1 over the run
        0.037 → 0.043 rad (a gentler first 0.1 s) and post-fault e2 0.0016 → 0.0040 rad/s.
        With ι = 10 the figures are nearly the same (post-fault e1 0.00028 rad).
        """
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PinftcWarning)  # λ = 0.9 as in the paper
            return cls(beta=20.0, c1=20.0, c2=0.1, epsilon=10.0)

    def matrix(self, n: int) -> Array:
        """Rows α, β, λ, k, c1, c2, η broadcast to shape (7, n) for the kernel."""
        return np.array(
            [
                as_joint_vector(name, getattr(self, name), n, GainError)
                for name in ("alpha", "beta", "lam", "k", "c1", "c2", "eta")
            ]
        )


class AFTSMC(Controller):
    """Adaptive fault-tolerant sliding-mode control of Wang & Wang (SPEC S5–S13).

    Internal state z = [u_sw (n), ρ̂ (1)]. Per evaluation: one fused element-wise kernel
    (S5–S10), one nominal RNEA (S13), and in :meth:`state_derivative` one kernel for
    (S9), (S11), (S12). No CRBA and no matrix inverse.

    Args:
        nominal: The controller's model (M̂, Ĉ, Ĝ).
        gains: Gains; default the paper's (:meth:`AFTSMCGains.paper`).

    Raises:
        GainError: a gain vector does not have one entry per joint.
    """

    name: ClassVar[str] = "aftsmc"
    label: ClassVar[str] = "AFTSMC (proposed)"
    gains_type: ClassVar[type[Gains]] = AFTSMCGains
    internal_names: ClassVar[tuple[str, ...]] = ("sigma", "s")

    def __init__(self, nominal: RobotModel, gains: AFTSMCGains | None = None) -> None:
        gains = gains if gains is not None else AFTSMCGains.paper()
        if not isinstance(gains, AFTSMCGains):
            raise GainError("gains", gains, "an AFTSMCGains")
        super().__init__(nominal, gains)
        n = nominal.nv
        self._gain_matrix = gains.matrix(n)
        self._epsilon = self._gain_vector("epsilon")
        self._inv_iota_a = 1.0 / float(gains.iota_a)
        self._leakage = float(gains.leakage)
        self._rho0 = float(gains.rho0)

    @property
    def n_states(self) -> int:
        """Dimension of z: n (u_sw) + 1 (ρ̂)."""
        return self.n + 1

    @property
    def state_layout(self) -> dict[str, slice]:
        """``u_sw`` then ``rho_hat``."""
        return {"u_sw": slice(0, self.n), "rho_hat": slice(self.n, self.n + 1)}

    def initial_state(self) -> Array:
        """u_sw(0) = 0, ρ̂(0) = ρ̂_0 (S11, S12)."""
        z = np.zeros(self.n + 1)
        z[-1] = self._rho0
        return z

    def torque(
        self, t: float, q: Array, v: Array, e1: Array, e2: Array, a_d: Array, z: Array
    ) -> tuple[Array, Any]:
        """τ = RNEA_nominal(q, q̇, q̈_d − w + u_sw) (S13); aux = (w, σ)."""
        out = np.empty((3,) + e1.shape)
        _kernels.aftsmc_command(e1, e2, a_d, z, self._gain_matrix, out)
        a_cmd, w, sigma = out
        return self._rnea(q, v, a_cmd), (w, sigma)

    def state_derivative(self, aux: Any, de2: Array, z: Array) -> Array:
        """ż = [−(ε + ρ̂) sign(s), ‖s‖/ι_a − l ρ̂] with s = ė2 + w (S9, S11, S12)."""
        zdot = np.empty(z.shape)
        _kernels.aftsmc_state_derivative(
            de2, aux[0], z, self._epsilon, self._inv_iota_a, self._leakage, zdot
        )
        return zdot

    def internals(self, aux: Any, de2: Array, z: Array) -> dict[str, Array]:
        """σ (S7) and s (S9)."""
        w, sigma = aux
        return {"sigma": sigma, "s": de2 + w}

    def law_rows(self) -> Array:
        """The gains as the parameter rows of the simulator's compiled stage kernels.

        Rows α, β, λ, k, c1, c2, η, ε, 1/ι_a, l, shape (10, n)
        (:data:`pinftc._kernels.LAW_AFTSMC`).
        """
        return _kernels.aftsmc_law_rows(
            self._gain_matrix, self._epsilon, self._inv_iota_a, self._leakage
        )
