"""Boundary-layer sliding-mode control (S22), a classical baseline."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from pinftc import _kernels
from pinftc.controllers.base import Array, Controller, Gains, SearchRange, Vector
from pinftc.errors import GainError

if TYPE_CHECKING:
    from pinftc.robot import RobotModel

__all__ = ["BoundaryLayerSMC", "BoundaryLayerSMCGains"]


@dataclass(frozen=True)
class BoundaryLayerSMCGains(Gains):
    """Gains of boundary-layer SMC (S22); vectors per joint, scalars broadcast.

    docs/method.md gives no values; the defaults put the sliding-surface pole at 10 rad/s and a
    switching gain large enough to dominate the paper scenario's disturbance seen through
    the nominal model (|M̂⁻¹ τ_d| of a few rad/s²), with a thin boundary layer.

    Attributes:
        lam: Λ > 0, surface slope s = e2 + Λ e1 [1/s].
        k: K > 0, switching gain [rad/s²].
        phi: Φ > 0, boundary-layer width [rad/s].
    """

    lam: Vector = 10.0
    k: Vector = 50.0
    phi: Vector = 0.05

    search_space: ClassVar[dict[str, SearchRange]] = {
        "lam": SearchRange(1.0, 100.0),
        "k": SearchRange(1.0, 1e3),
        "phi": SearchRange(1e-3, 1.0),
    }
    """Searched by :func:`pinftc.tuning.tune`."""

    def __post_init__(self) -> None:
        self._check_interval("lam", "k", "phi", low=0.0)

    @classmethod
    def fair(cls) -> BoundaryLayerSMCGains:
        """The fair-comparison gains: every controller tuned by one search under one budget.

        Gains tuned by the fair-comparison search (:data:`pinftc.tuning.FAIR`).
        Regenerate with ``pinftc tune paper-two-link --controller smc --trials 100
        --seed 0 --budget chattering=2000 --out DIR`` (then ``DIR/best.toml``; any
        ``--workers``, same result): Optuna TPE, seed 0, best of 100 trials (trial 82;
        46 of them within the budget) on the paper scenario (ι = 1 1/s), unsearched
        gains at the class defaults. Within the fair budget: peak |τ_i| ≤ the URDF
        effort limits (1500, 500 N m), chattering index ≤ 2000 N m/s, |e1| ≤ 0.01 rad
        over the last second and converged before the fault; within it at ι = 10 too.

        Measured on the paper scenario, ι = 1 (ι = 10 in brackets): convergence time e1
        0.273 s (0.273), convergence time e2 0.322 s (0.322), steady state error e1
        4.154e-05 rad (4.154e-05), post fault peak e1 9.277e-05 rad (0.0001139), post
        fault steady state error e1 4.032e-05 rad (4.038e-05), peak u1 1259 N m (1259),
        peak u2 147.2 N m (147.2), chattering index 356.5 N m/s (361.9); score 0.273 s
        (0.311 s).
        """
        return cls(lam=44.98936690052551, k=92.3643745844615, phi=0.032505068351175406)


class BoundaryLayerSMC(Controller):
    """τ = RNEA_nominal(q, q̇, q̈_d − Λ e2 − K sat(s/Φ)), s = e2 + Λ e1 (S22).

    Outside the boundary layer ``|s| > Φ`` this is classical SMC; inside it the switch is
    replaced by the linear ramp s/Φ, which removes chattering at the cost of a residual
    error of order Φ.
    """

    name: ClassVar[str] = "smc"
    label: ClassVar[str] = "Boundary-layer SMC (S22)"
    gains_type: ClassVar[type[Gains]] = BoundaryLayerSMCGains
    internal_names: ClassVar[tuple[str, ...]] = ("s",)

    def __init__(self, nominal: RobotModel, gains: BoundaryLayerSMCGains | None = None) -> None:
        gains = gains if gains is not None else BoundaryLayerSMCGains()
        if not isinstance(gains, BoundaryLayerSMCGains):
            raise GainError("gains", gains, "a BoundaryLayerSMCGains")
        super().__init__(nominal, gains)
        self._lam = self._gain_vector("lam")
        self._k = self._gain_vector("k")
        self._inv_phi = 1.0 / self._gain_vector("phi")
        self._rows = np.array([self._lam, self._k, self._inv_phi])  # the law's rows (S22)

    def torque(
        self, t: float, q: Array, v: Array, e1: Array, e2: Array, a_d: Array, z: Array
    ) -> tuple[Array, Any]:
        """See :meth:`Controller.torque`; aux = s."""
        out = np.empty((3, *np.shape(e1)))
        _kernels.static_law_command(_kernels.LAW_SMC, e1, e2, a_d, z, self._rows, out)
        return self._rnea(q, v, out[0]), out[2]

    def lower(self) -> tuple[int, Array] | str:
        """(:data:`pinftc._kernels.LAW_SMC`, rows Λ, K, 1/Φ); see :meth:`Controller.lower`."""
        return self._not_exactly(BoundaryLayerSMC) or (_kernels.LAW_SMC, self._rows.copy())

    def internals(self, aux: Any, de2: Array, z: Array) -> dict[str, Array]:
        """The sliding variable s (S22)."""
        return {"s": aux}
