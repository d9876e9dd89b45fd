"""Comparison controller "Ref. [25]": nonsingular fast terminal SMC with a fixed-time reaching law.

A **reconstruction** (Interpretation 8): the paper gives this controller's manifold
and law (S14–S16) but neither its parameters nor its bibliography. The defaults
below are pinftc's: they satisfy the stated conditions and are stable on the paper
scenario; they are not the original work's values.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from pinftc import _kernels
from pinftc.controllers.base import Array, Controller, Gains, SearchRange, Vector, gain_array, sig
from pinftc.errors import GainError

if TYPE_CHECKING:
    from pinftc.robot import RobotModel

__all__ = ["NFTSMFixedTime", "NFTSMFixedTimeGains"]


@dataclass(frozen=True)
class NFTSMFixedTimeGains(Gains):
    """Gains of the Ref. [25] reconstruction (S14–S16); vectors per joint, scalars broadcast.

    Attributes:
        k1: k1 > 0, weight of sig^α0(e1) in s (S14).
        k2: k2 > 0, weight of sig^λ0(e2) in s (S14).
        alpha0: α0 > λ0, position exponent (S14).
        lambda0: λ0 ∈ (1, 2), velocity exponent (S14).
        lambda1: λ1 > 0, weight of sig^m1(s) in the reaching law (S15).
        lambda2: λ2 > 0, weight of sig^m2(s) (S15).
        lambda3: λ3 > 0, weight of sig^m3(s) (S15).
        m1: m1 > 1 (S15).
        m2: m2 ∈ (0, 1) (S15).
        m0: m0 ∈ (0, 1), the exponent m3 takes inside |s| < 1 (S15).
        k5: k5 >= 0, torque-level switching gain (S16) [N m].
        k6: k6 >= 0, torque-level switching gain (S16) [N m].
    """

    k1: Vector = 1.0
    k2: Vector = 0.5
    alpha0: Vector = 2.0
    lambda0: Vector = 1.5
    lambda1: Vector = 20.0
    lambda2: Vector = 20.0
    lambda3: Vector = 20.0
    m1: Vector = 1.5
    m2: Vector = 0.5
    m0: Vector = 0.5
    k5: Vector = 15.0
    k6: Vector = 15.0

    search_space: ClassVar[dict[str, SearchRange]] = {
        "k1": SearchRange(0.1, 10.0),
        "k2": SearchRange(0.05, 5.0),
        "lambda1": SearchRange(1.0, 1e3),
        "lambda2": SearchRange(1.0, 1e3),
        "lambda3": SearchRange(1.0, 1e3),
        "k5": SearchRange(1e-3, 100.0),
        "k6": SearchRange(1e-3, 100.0),
    }
    """Searched by :func:`pinftc.tuning.tune` (the exponents stay: their admissible
    intervals are the conditions of (S14)–(S15)). k5 and k6 enter (S16) only as
    k5 + k6 sign(s), the torque-level switching that dominates chattering, hence down to
    1e-3 N m."""

    def __post_init__(self) -> None:
        self._check_interval("k1", "k2", "lambda1", "lambda2", "lambda3", low=0.0)
        (lambda0,) = self._check_interval("lambda0", low=1.0, high=2.0)
        alpha0 = gain_array("alpha0", self.alpha0)
        try:
            bad = alpha0 <= lambda0
        except ValueError:
            raise GainError(
                "alpha0", self.alpha0, f"a scalar or as many values as lambda0 ({lambda0.size})"
            ) from None
        if np.any(bad):
            raise GainError(
                "alpha0", self.alpha0, f"> lambda0 = {lambda0.tolist()} element-wise (S14)"
            )
        self._check_interval("m1", low=1.0)
        self._check_interval("m2", "m0", low=0.0, high=1.0)
        self._check_interval("k5", "k6", low=0.0, low_open=False)

    @classmethod
    def default(cls) -> NFTSMFixedTimeGains:
        """The docs/method.md §4 preset (not the original work's values, which are unknown)."""
        return cls()

    @classmethod
    def fair(cls) -> NFTSMFixedTimeGains:
        """The fair-comparison gains: every controller tuned by one search under one budget.

        Gains tuned by the fair-comparison search (:data:`pinftc.tuning.FAIR`).
        Regenerate with ``pinftc tune paper-two-link --controller ref25 --trials 100
        --seed 0 --budget chattering=2000 --out DIR`` (then ``DIR/best.toml``; any
        ``--workers``, same result): Optuna TPE, seed 0, best of 100 trials (trial 78;
        44 of them within the budget) on the paper scenario (ι = 1 1/s), unsearched
        gains at the class defaults. Within the fair budget: peak |τ_i| ≤ the URDF
        effort limits (1500, 500 N m), chattering index ≤ 2000 N m/s, |e1| ≤ 0.01 rad
        over the last second and converged before the fault; within it at ι = 10 too.

        Measured on the paper scenario, ι = 1 (ι = 10 in brackets): convergence time e1
        0.2345 s (0.2345), convergence time e2 0.2935 s (0.2935), steady state error e1
        0.0006253 rad (0.0006253), post fault peak e1 0.003129 rad (0.004716), post
        fault steady state error e1 0.0005857 rad (0.0005876), peak u1 1443 N m (1443),
        peak u2 79.57 N m (79.57), chattering index 425 N m/s (429); score 7.338 s
        (11.06 s).
        """
        return cls(
            k1=2.4659875243415117,
            k2=0.056804534557289864,
            lambda1=1.1568750367520515,
            lambda2=199.39604616869755,
            lambda3=4.246740582568876,
            k5=0.021607852176387075,
            k6=0.0016288786582867643,
        )


class NFTSMFixedTime(Controller):
    """Ref. [25] reconstruction: NFTSM manifold (S14), fixed-time reaching law (S15), law (S16).

    No internal state. The law is written as one nominal RNEA plus a torque-level term::

        a_cmd = q̈_d − (1/(k2 λ0)) (1 + k1 α0 |e1|^{α0−1}) ∘ sig^{2−λ0}(e2) − r
        τ = RNEA_nominal(q, q̇, a_cmd) − (k5 + k6) sign(s)

    which equals (S16): ``Ĉq̇ + Ĝ + M̂ q̈_d − (1/(k2 λ0)) M̂ [...] − M̂ r − (k5+k6) sign(s)``.

    Args:
        nominal: The controller's model (M̂, Ĉ, Ĝ).
        gains: Gains; default pinftc preset (:meth:`NFTSMFixedTimeGains.default`).

    Raises:
        GainError: a gain vector does not have one entry per joint.
    """

    name: ClassVar[str] = "ref25"
    label: ClassVar[str] = "Ref. [25] NFTSM fixed-time (reconstruction)"
    gains_type: ClassVar[type[Gains]] = NFTSMFixedTimeGains
    internal_names: ClassVar[tuple[str, ...]] = ("s",)
    reconstruction: ClassVar[bool] = True

    def __init__(self, nominal: RobotModel, gains: NFTSMFixedTimeGains | None = None) -> None:
        gains = gains if gains is not None else NFTSMFixedTimeGains.default()
        if not isinstance(gains, NFTSMFixedTimeGains):
            raise GainError("gains", gains, "an NFTSMFixedTimeGains")
        super().__init__(nominal, gains)
        vec = self._gain_vector
        self._k1, self._k2 = vec("k1"), vec("k2")
        self._alpha0, self._lambda0 = vec("alpha0"), vec("lambda0")
        self._lambdas = (vec("lambda1"), vec("lambda2"), vec("lambda3"))
        self._m1, self._m2, self._m0 = vec("m1"), vec("m2"), vec("m0")
        self._k56 = vec("k5") + vec("k6")
        self._inv_k2_lambda0 = 1.0 / (self._k2 * self._lambda0)
        self._k1_alpha0 = self._k1 * self._alpha0
        # The law's rows (S14–S16, pinftc._kernels.LAW_REF25); the last: the torque-level term.
        self._rows = np.zeros((_kernels.LAW_ROWS, self.n))
        self._rows[:13] = [
            self._k1, self._k2, self._alpha0, self._lambda0, *self._lambdas,
            self._m1, self._m2, self._m0, self._k56, self._inv_k2_lambda0, self._k1_alpha0,
        ]  # fmt: skip
        self._rows[-1] = 1.0

    def sliding_variable(self, e1: Array, e2: Array) -> Array:
        """Sliding variable s = e1 + k1 sig^α0(e1) + k2 sig^λ0(e2) (S14)."""
        return e1 + self._k1 * sig(e1, self._alpha0) + self._k2 * sig(e2, self._lambda0)

    def reaching_law(self, s: Array) -> Array:
        """Reaching law r = Σ λ_j sig^{m_j}(s), with m3 = 1 if |s| >= 1 else m0 (S15)."""
        l1, l2, l3 = self._lambdas
        m3 = np.where(np.abs(s) >= 1.0, 1.0, self._m0)
        return l1 * sig(s, self._m1) + l2 * sig(s, self._m2) + l3 * sig(s, m3)

    def torque(
        self, t: float, q: Array, v: Array, e1: Array, e2: Array, a_d: Array, z: Array
    ) -> tuple[Array, Any]:
        """τ (S16) from one nominal RNEA; aux = s (S14)."""
        out = np.empty((3, *np.shape(e1)))
        _kernels.static_law_command(_kernels.LAW_REF25, e1, e2, a_d, z, self._rows, out)
        s = out[2]
        term = np.empty(s.shape)
        _kernels.sign_gain(self._k56, s, term)
        return self._rnea(q, v, out[0]) - term, s

    def lower(self) -> tuple[int, Array] | str:
        """(:data:`pinftc._kernels.LAW_REF25`, its rows); see :meth:`Controller.lower`."""
        return self._not_exactly(NFTSMFixedTime) or (_kernels.LAW_REF25, self._rows.copy())

    def internals(self, aux: Any, de2: Array, z: Array) -> dict[str, Array]:
        """The sliding variable s (S14)."""
        return {"s": aux}
