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
        """Gains found by a grid search and refinement to track the paper scenario better.

        Search (``benchmarks/aftsmc_gain_search.py``, every run ``paper_scenario(fault_rate=1)``,
        everything not searched as :meth:`paper`: λ = 0.9, k = 10, η = 0.5, ι_a = 1): the
        coarse grid α ∈ {0.02, 1, 5}, β ∈ {5, 20, 200}, c1 ∈ {1, 5, 20}, c2 ∈ {0.01, 0.1, 1},
        ε ∈ {1, 10} (162 runs), then rounds around the best point with every gain at
        {g/r, g, g·r}, r = 2 until the best point is the centre of its neighbourhood
        (6 rounds), then r = √2 the same way (2 rounds): 1756 runs, 814 admissible.
        Admissible: completes, peak torque per joint no larger than with the paper's
        gains, chattering index at most twice theirs. Chosen: the lowest geometric mean of
        the ratios to the paper's gains of convergence_time_e1, convergence_time_e2,
        steady_state_error_e1 and post_fault_steady_state_error_e1 (score 0.0016; the
        coarse grid's best, β = 20, c1 = 20, c2 = 0.1, ε = 10, the previous preset, scored
        0.115 and sat on the grid's edge in c1 and ε). The paper's Table 2 played no part.

        The optimum is interior now: on the final √2 lattice every gain was tried one step
        below and above the winner with the others fixed. Lower score there: none. A step
        of ε either way (40, 80) scores 9 % and 12 % worse, c1 down (113) 31 % worse, c2
        down (0.0016) 2 % and up (0.0031) 0.6 % worse, β up (226) 14 % worse; β down (113),
        c1 up (226) and c2 up two steps (0.0044) are inadmissible, all by the same rule:
        peak u2 above the paper gains' 223 N m (272, 295, 234 N m). So the winner sits
        against that peak-torque limit. The score is flat in α (α + βk is dominated by
        βk = 1600: α from 0.01 to 0.028 changes it by under 0.03 %), and it is driven by
        the steady-state errors, which fall to ~1e-8 rad.

        Result: β 200 → 160, c1 0.1 → 160, c2 0.01 → 0.00221, ε 1 → 56.6, α 0.02 → 0.0141.
        On the paper scenario (ι = 1), paper gains → these: convergence time e1
        3.74 → 0.49 s, e2 0.615 → 0.567 s; pre-fault steady-state error e1
        0.0093 → 3.0e-8 rad, e2 0.0031 → 2.4e-5 rad/s; post-fault (last second) e1
        0.0045 → 8.0e-8 rad, e2 0.0016 → 1.6e-5 rad/s; largest |e1| after the fault
        0.0073 → 9.4e-8 rad; peak torques 3856 → 2718 and 223 → 181 N m; IAE
        0.312 → 0.098 rad s; RMS e1 0.0372 → 0.0346 rad; control energy 3.91e5 → 3.32e5
        N² m² s. Worse: the chattering index, 1001 → 1216 N m/s (the switching gain ε is
        57 times the paper's). Against the previous preset (β = 20, c1 = 20, c2 = 0.1,
        ε = 10) these are slower to converge (e1 0.40 → 0.49 s, e2 0.48 → 0.57 s), have
        higher peaks (u1 1630 → 2718 N m) and chattering (498 → 1216 N m/s), and far
        smaller steady-state errors (2.5e-4 → 3.0e-8 rad). The peak u1 exceeds the
        shipped two_link URDF's effort limit (1500 N m), as the paper's gains' does; with
        ``saturation="urdf"`` the run still tracks (e1 7.6e-8 rad in the last second) but the
        commanded peak rises to 4356 N m (no anti-windup). With ι = 10 the figures are
        nearly the same (post-fault e1 8.5e-8 rad, largest |e1| after the fault 1.0e-7 rad).
        """
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PinftcWarning)  # λ = 0.9 as in the paper
            return cls(alpha=0.0141421, beta=160.0, c1=160.0, c2=0.00220971, epsilon=56.5685)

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
