"""The proposed adaptive fault-tolerant sliding-mode controller.

(S5)–(S13), docs/method.md; the paper's equations 10–18.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from pinftc import _kernels
from pinftc._validation import as_joint_vector
from pinftc.controllers.base import Array, Controller, Gains, SearchRange, Vector
from pinftc.errors import GainError, PinftcWarning

if TYPE_CHECKING:
    from pinftc.robot import RobotModel

__all__ = [
    "AFTSMC",
    "ANTI_WINDUP",
    "AFTSMCGains",
]

ANTI_WINDUP: tuple[str, ...] = ("none", "conditional")
"""Anti-windup modes of :class:`AFTSMCGains` (S27)."""


@dataclass(frozen=True)
class AFTSMCGains(Gains):
    """Gains of the AFTSMC. Vectors are per joint; scalars broadcast.

    Attributes:
        alpha: α > 0, linear term of σ (S7).
        beta: β > 0, weight of the practical term φ (S7).
        lam: λ ∈ (0, 2), exponent in φ (S5); outside (1, 2) warns (interpretation 1,
            docs/method.md).
        k: k > 0, tanh gain in φ (S5).
        c1: c1 > 0 (S9).
        c2: c2 > 0 (S9).
        eta: η ∈ (0, 1), fast-terminal exponent (S9; interpretation 2, docs/method.md).
        epsilon: ε > 0, switching gain floor (S11) [rad/s³].
        iota_a: ι_a > 0, adaptation gain (S12).
        rho0: ρ̂(0) >= 0 (S12).
        leakage: l >= 0, optional ρ̂ leakage (interpretation 4, docs/method.md).
        anti_windup: ``"none"`` (the paper's law, default) or ``"conditional"``:
            conditional integration while a joint's command is clipped (S27),
            docs/method.md. Chosen over back-calculation because it needs no extra gain
            and no map from the torque excess to an acceleration (back-calculation would
            need M̂⁻¹ or a diagonal approximation of it): u̇_sw,i = 0 while joint i is
            clipped and u̇_sw,i pushes τ_i further into the limit, and ρ̂ integrates ‖s‖
            over the unclipped joints only. Without clipping it changes nothing.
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
    anti_windup: str = "none"

    search_space: ClassVar[dict[str, SearchRange]] = {
        "alpha": SearchRange(1e-2, 1e2),
        "beta": SearchRange(1.0, 1e3),
        "c1": SearchRange(1e-2, 1e3),
        "c2": SearchRange(1e-3, 10.0),
        "epsilon": SearchRange(0.1, 1e3),
    }
    """Searched by :func:`pinftc.tuning.tune` (λ, k, η, ι_a, ρ̂_0 stay): decades around
    the paper's values and the earlier grid search's winner."""

    def __post_init__(self) -> None:
        if not isinstance(self.anti_windup, str) or self.anti_windup not in ANTI_WINDUP:
            raise GainError("anti_windup", self.anti_windup, f"one of {', '.join(ANTI_WINDUP)}")
        self._check_interval("alpha", "beta", "k", "c1", "c2", "epsilon", low=0.0)
        (lam,) = self._check_interval("lam", low=0.0, high=2.0)
        if np.any((lam <= 1.0) | (lam >= 2.0)):
            warnings.warn(
                f"AFTSMC lam = {lam.tolist()} is outside (1, 2), the range of the paper's "
                "proof; the nonsingular form (S5-S6) is still well defined (interpretation 1, "
                "docs/method.md)",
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
        """Section 4 of the paper, with the method's defaults η = 0.5, ι_a = 1, ρ̂_0 = 0."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PinftcWarning)  # λ = 0.9 is the paper's own value
            return cls()

    @classmethod
    def tuned(cls) -> AFTSMCGains:
        """The fair-comparison search applied to AFTSMC alone: the same gains as :meth:`fair`.

        ``pinftc reproduce --gains tuned`` runs them beside the paper's gains. They come from
        ``pinftc tune paper-two-link --controller aftsmc --trials 100 --seed 0 --budget
        chattering=2000 --out DIR`` (:meth:`fair` gives the search, the budget and the
        measured metrics): every peak |τ_i| within the URDF effort limits (1500, 500 N m),
        chattering index ≤ 2000 N m/s (2 × the paper gains' 1001 N m/s on this scenario,
        rounded: the default budget of ``pinftc tune`` for AFTSMC), recovered after the
        fault; the score, convergence time e1 × max(post-fault peak |e1|, 1e-4 rad) /
        1e-4 rad, minimised. The paper's Table 2 plays no part.

        Against the paper's gains on the paper scenario (ι = 1): convergence time e1
        3.74 → 0.16 s, pre-fault steady-state e1 9.3e-3 → 1.8e-6 rad, post-fault peak e1
        7.3e-3 → 2.6e-6 rad, peak u1 3856 → 1337 N m (89 % of joint 1's limit; the paper's
        gains exceed it), peak u2 223 → 117 N m, chattering index 1001 → 923 N m/s. The
        cost: ε = 119 instead of 1 (S11) and the peak u1, at t = 0 from the 0.5 rad initial
        error, close to the limit.

        The previous preset (α = 7.07, β = 5, c1 = 100, c2 = 0.3, ε = 42.4) came from the
        grid search kept as a cross-check in ``benchmarks/aftsmc_gain_search.py``; it also
        meets this budget and scores 0.139 s against these gains' 0.1595 s: 1465 grid
        simulations found a slightly faster set than the 100 TPE trials every controller
        gets here.
        """
        return cls.fair()

    @classmethod
    def fair(cls) -> AFTSMCGains:
        """The fair-comparison gains: every controller tuned by one search under one budget.

        Gains tuned by the fair-comparison search (:data:`pinftc.tuning.FAIR`).
        Regenerate with ``pinftc tune paper-two-link --controller aftsmc --trials 100
        --seed 0 --budget chattering=2000 --out DIR`` (then ``DIR/best.toml``; any
        ``--workers``, same result): Optuna TPE, seed 0, best of 100 trials (trial 94;
        51 of them within the budget) on the paper scenario (ι = 1 1/s), unsearched
        gains at the class defaults. Within the fair budget: peak |τ_i| ≤ the URDF
        effort limits (1500, 500 N m), chattering index ≤ 2000 N m/s, |e1| ≤ 0.01 rad
        over the last second and converged before the fault; within it at ι = 10 too.

        Measured on the paper scenario, ι = 1 (ι = 10 in brackets): convergence time e1
        0.1595 s (0.1595), convergence time e2 0.202 s (0.202), steady state error e1
        1.809e-06 rad (1.809e-06), post fault peak e1 2.571e-06 rad (2.416e-06), post
        fault steady state error e1 2.04e-06 rad (1.948e-06), peak u1 1337 N m (1337),
        peak u2 117.2 N m (117.2), chattering index 923.2 N m/s (920.6); score 0.1595 s
        (0.1595 s).
        """
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PinftcWarning)  # λ = 0.9 as in the paper
            return cls(
                alpha=0.03672273649886072,
                beta=5.882933994710823,
                c1=55.6780992485728,
                c2=0.6854143144664283,
                epsilon=118.68155085247326,
            )

    def matrix(self, n: int) -> Array:
        """Rows α, β, λ, k, c1, c2, η broadcast to shape (7, n) for the kernel."""
        return np.array(
            [
                as_joint_vector(name, getattr(self, name), n, GainError)
                for name in ("alpha", "beta", "lam", "k", "c1", "c2", "eta")
            ]
        )


class AFTSMC(Controller):
    """Adaptive fault-tolerant sliding-mode control of Wang & Wang ((S5)–(S13), docs/method.md).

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

    @property
    def saturation_aware(self) -> bool:
        """True with ``anti_windup = "conditional"`` (S27)."""
        return bool(self.gains.anti_windup != "none")  # type: ignore[attr-defined]

    def saturation_feedback(
        self, zdot: Array, aux: Any, de2: Array, z: Array, tau: Array, clipped: Array
    ) -> Array:
        """Conditional integration (S27) on the clipped joints; ż unchanged without it.

        u̇_sw,i = 0 where joint i is clipped and sign(u̇_sw,i) sign(τ_i) > 0 (the
        integrator would push further into the limit; the sign of the acceleration-level
        u̇_sw is compared with the torque's, i.e. M̂ is taken as diagonal for this test, a
        documented approximation: on a strongly coupled arm sign((M̂ u̇_sw)_i) can differ,
        see (S27), docs/method.md);
        ρ̂̇ = ‖s over the unclipped joints‖ / ι_a − l ρ̂.
        """
        if not self.saturation_aware:
            return zdot
        out = np.array(zdot, dtype=float)
        s = np.asarray(de2 + aux[0], dtype=float)
        flags = np.asarray(clipped, dtype=bool)
        tau = np.asarray(tau, dtype=float)
        _kernels.aftsmc_anti_windup(out, s, tau, flags, z, self._inv_iota_a, self._leakage)
        return out

    def internals(self, aux: Any, de2: Array, z: Array) -> dict[str, Array]:
        """σ (S7) and s (S9)."""
        w, sigma = aux
        return {"sigma": sigma, "s": de2 + w}

    def lower(self) -> tuple[int, Array] | str:
        """(:data:`pinftc._kernels.LAW_AFTSMC`, :meth:`law_rows` and the anti-windup flag).

        See :meth:`Controller.lower`; row 10 is 1 with conditional anti-windup (S27).
        """
        reason = self._not_exactly(AFTSMC)
        if reason is not None:
            return reason
        rows = np.zeros((11, self.n))
        rows[:10] = self.law_rows()
        rows[10] = 1.0 if self.saturation_aware else 0.0  # conditional anti-windup (S27)
        return _kernels.LAW_AFTSMC, rows

    def law_rows(self) -> Array:
        """The gains as the parameter rows of the simulator's compiled stage kernels.

        Rows α, β, λ, k, c1, c2, η, ε, 1/ι_a, l, shape (10, n)
        (:data:`pinftc._kernels.LAW_AFTSMC`).
        """
        return _kernels.aftsmc_law_rows(
            self._gain_matrix, self._epsilon, self._inv_iota_a, self._leakage
        )
