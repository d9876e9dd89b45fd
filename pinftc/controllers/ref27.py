"""Comparison controller "Ref. [27]": fixed-time sliding manifold with super-twisting.

A **reconstruction** (Interpretation 8): the paper gives this controller's manifold
and law (S17–S20) but neither its parameters nor its bibliography. The defaults
below are pinftc's, not the original work's values.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from pinftc import _kernels
from pinftc.controllers.base import Array, Controller, Gains, SearchRange, Vector, sig
from pinftc.errors import GainError

if TYPE_CHECKING:
    from pinftc.robot import RobotModel

__all__ = ["FixedTimeSuperTwisting", "FixedTimeSuperTwistingGains"]


@dataclass(frozen=True)
class FixedTimeSuperTwistingGains(Gains):
    """Gains of the Ref. [27] reconstruction (S17–S20); vectors per joint, scalars broadcast.

    Attributes:
        k1: k1 > 0, weight of sig^α0(e1) in T (S17).
        k2: k2 > 0, manifold gain (S17).
        alpha0: α0 > 1 (S17).
        gamma0: γ0 ∈ (1/2, 1) (S17).
        k_p: k_p > 0, proportional super-twisting gain (S18) [rad^{1/2}/s^2].
        k_i: k_i > 0, integral super-twisting gain (S18) [rad/s^3].
        k_r: k_r >= 0, switching gain (S19) [rad/s^2].
        lambda1: λ1 > 0 (S19).
        lambda2: λ2 > 0 (S19).
        m1: m1 > 1 (S19).
        m2: m2 ∈ (0, 1) (S19).
        t_min: T_min > 0, floor on |T| in the singular term |T|^{1−1/γ0} (S19) [rad/s].
    """

    k1: Vector = 1.0
    k2: Vector = 5.0
    alpha0: Vector = 1.5
    gamma0: Vector = 0.75
    k_p: Vector = 10.0
    k_i: Vector = 100.0
    k_r: Vector = 10.0
    lambda1: Vector = 20.0
    lambda2: Vector = 20.0
    m1: Vector = 1.5
    m2: Vector = 0.5
    t_min: Vector = 1e-3

    search_space: ClassVar[dict[str, SearchRange]] = {
        "k1": SearchRange(0.1, 10.0),
        "k2": SearchRange(0.5, 50.0),
        "k_p": SearchRange(0.1, 1e3),
        "k_i": SearchRange(1.0, 1e4),
        "k_r": SearchRange(1e-3, 100.0),
        "lambda1": SearchRange(1.0, 1e3),
        "lambda2": SearchRange(1.0, 1e3),
    }
    """Searched by :func:`pinftc.tuning.tune` (exponents and T_min stay); k_r, the
    switching gain of (S19), down to 1e-3 rad/s²."""

    def __post_init__(self) -> None:
        self._check_interval("k1", "k2", "k_p", "k_i", "lambda1", "lambda2", "t_min", low=0.0)
        self._check_interval("alpha0", low=1.0)
        self._check_interval("gamma0", low=0.5, high=1.0)
        self._check_interval("k_r", low=0.0, low_open=False)
        self._check_interval("m1", low=1.0)
        self._check_interval("m2", low=0.0, high=1.0)

    @classmethod
    def default(cls) -> FixedTimeSuperTwistingGains:
        """The docs/method.md §5 preset (not the original work's values, which are unknown)."""
        return cls()

    @classmethod
    def fair(cls) -> FixedTimeSuperTwistingGains:
        """The fair-comparison gains: every controller tuned by one search under one budget.

        Gains tuned by the fair-comparison search (:data:`pinftc.tuning.FAIR`).
        Regenerate with ``pinftc tune paper-two-link --controller ref27 --trials 100
        --seed 0 --budget chattering=2000 --out DIR`` (then ``DIR/best.toml``; any
        ``--workers``, same result): Optuna TPE, seed 0, best of 100 trials (trial 72;
        51 of them within the budget) on the paper scenario (ι = 1 1/s), unsearched
        gains at the class defaults. Within the fair budget: peak |τ_i| ≤ the URDF
        effort limits (1500, 500 N m), chattering index ≤ 2000 N m/s, |e1| ≤ 0.01 rad
        over the last second and converged before the fault; within it at ι = 10 too.

        Measured on the paper scenario, ι = 1 (ι = 10 in brackets): convergence time e1
        0.251 s (0.251), convergence time e2 0.313 s (0.313), steady state error e1
        2.323e-07 rad (2.323e-07), post fault peak e1 2.297e-07 rad (2.223e-07), post
        fault steady state error e1 2.172e-07 rad (2.223e-07), peak u1 1449 N m (1449),
        peak u2 68.49 N m (68.49), chattering index 1849 N m/s (1830); score 0.251 s
        (0.251 s).
        """
        return cls(
            k1=1.1414138462079457,
            k2=48.3544726520969,
            k_p=1.2903837952806432,
            k_i=113.51330789907196,
            k_r=0.036532833531699976,
            lambda1=186.084569885234,
            lambda2=190.3456307113633,
        )


class FixedTimeSuperTwisting(Controller):
    """Ref. [27] reconstruction: manifold (S17), super-twisting (S18), law (S19–S20).

    Internal state z = w (n), the super-twisting integral ẇ = k_i sign(s), w(0) = 0,
    integrated by the simulator. The factor |T|^{1−1/γ0} of (S19) is singular at T = 0
    (negative exponent); it is evaluated as max(|T|, T_min)^{1−1/γ0}, which is bounded by
    T_min^{1−1/γ0}.

    Args:
        nominal: The controller's model (M̂, Ĉ, Ĝ).
        gains: Gains; default pinftc preset (:meth:`FixedTimeSuperTwistingGains.default`).

    Raises:
        GainError: a gain vector does not have one entry per joint.
    """

    name: ClassVar[str] = "ref27"
    label: ClassVar[str] = "Ref. [27] fixed-time super-twisting (reconstruction)"
    gains_type: ClassVar[type[Gains]] = FixedTimeSuperTwistingGains
    internal_names: ClassVar[tuple[str, ...]] = ("T", "s")
    reconstruction: ClassVar[bool] = True

    def __init__(
        self, nominal: RobotModel, gains: FixedTimeSuperTwistingGains | None = None
    ) -> None:
        gains = gains if gains is not None else FixedTimeSuperTwistingGains.default()
        if not isinstance(gains, FixedTimeSuperTwistingGains):
            raise GainError("gains", gains, "a FixedTimeSuperTwistingGains")
        super().__init__(nominal, gains)
        vec = self._gain_vector
        self._k1, self._k2 = vec("k1"), vec("k2")
        self._alpha0, self._gamma0 = vec("alpha0"), vec("gamma0")
        self._k_p, self._k_i, self._k_r = vec("k_p"), vec("k_i"), vec("k_r")
        self._lambda1, self._lambda2 = vec("lambda1"), vec("lambda2")
        self._m1, self._m2 = vec("m1"), vec("m2")
        self._t_min = vec("t_min")
        self._k1_alpha0 = self._k1 * self._alpha0
        self._k2_neg_gamma0 = self._k2**-self._gamma0
        self._gamma0_k2_gamma0 = self._gamma0 * self._k2**self._gamma0
        self._inv_gamma0 = 1.0 / self._gamma0
        self._t_exponent = 1.0 - self._inv_gamma0
        self._rows = np.array(  # the law's rows (S17–S20, pinftc._kernels.LAW_REF27)
            [
                self._k1, self._alpha0, self._k2_neg_gamma0, self._inv_gamma0, self._k_p,
                self._k_r, self._lambda1, self._lambda2, self._m1, self._m2, self._t_min,
                self._t_exponent, self._k1_alpha0, self._gamma0_k2_gamma0, self._k_i,
            ]
        )  # fmt: skip

    @property
    def n_states(self) -> int:
        """Dimension n (the super-twisting integral w)."""
        return self.n

    @property
    def state_layout(self) -> dict[str, slice]:
        """``w``."""
        return {"w": slice(0, self.n)}

    def manifold(self, e1: Array, e2: Array) -> tuple[Array, Array]:
        """(T, s): T = e2 + k1 sig^α0(e1), s = e1 + k2^{−γ0} sig^{1/γ0}(T) (S17)."""
        big_t = e2 + self._k1 * sig(e1, self._alpha0)
        s = e1 + self._k2_neg_gamma0 * sig(big_t, self._inv_gamma0)
        return big_t, s

    def torque(
        self, t: float, q: Array, v: Array, e1: Array, e2: Array, a_d: Array, z: Array
    ) -> tuple[Array, Any]:
        """τ = RNEA_nominal(q, q̇, a_cmd) (S19, S20); aux = (T, s)."""
        out = np.empty((3, *np.shape(e1)))
        _kernels.static_law_command(_kernels.LAW_REF27, e1, e2, a_d, z, self._rows, out)
        return self._rnea(q, v, out[0]), (out[1], out[2])

    def state_derivative(self, aux: Any, de2: Array, z: Array) -> Array:
        """ẇ = k_i sign(s) (S18)."""
        out = np.empty(np.shape(aux[1]))
        _kernels.sign_gain(self._k_i, aux[1], out)
        return out

    def lower(self) -> tuple[int, Array] | str:
        """(:data:`pinftc._kernels.LAW_REF27`, its rows); see :meth:`Controller.lower`."""
        return self._not_exactly(FixedTimeSuperTwisting) or (
            _kernels.LAW_REF27,
            self._rows.copy(),
        )

    def internals(self, aux: Any, de2: Array, z: Array) -> dict[str, Array]:
        """T and s (S17)."""
        return {"T": aux[0], "s": aux[1]}
