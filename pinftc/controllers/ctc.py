"""Computed-torque control (S21), the classical baseline and the simulator's check."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from pinftc import _kernels
from pinftc.controllers.base import Array, Controller, Gains, SearchRange, Vector
from pinftc.errors import GainError

if TYPE_CHECKING:
    from pinftc.robot import RobotModel

__all__ = ["ComputedTorque", "ComputedTorqueGains"]


@dataclass(frozen=True)
class ComputedTorqueGains(Gains):
    """PD gains of computed torque; scalars broadcast to every joint.

    Attributes:
        kp: K_p > 0 [1/s²].
        kd: K_d > 0 [1/s]. The default pair is critically damped at ω_n = 10 rad/s.
    """

    kp: Vector = 100.0
    kd: Vector = 20.0

    search_space: ClassVar[dict[str, SearchRange]] = {
        "kp": SearchRange(1.0, 1e4),
        "kd": SearchRange(1.0, 1e3),
    }
    """Searched by :func:`pinftc.tuning.tune`: natural frequencies 1 to 100 rad/s."""

    def __post_init__(self) -> None:
        self._check_interval("kp", "kd", low=0.0)

    @classmethod
    def fair(cls) -> ComputedTorqueGains:
        """The fair-comparison gains: every controller tuned by one search under one budget.

        Gains tuned by the fair-comparison search (:data:`pinftc.tuning.FAIR`).
        Regenerate with ``pinftc tune paper-two-link --controller ctc --trials 100
        --seed 0 --budget chattering=2000 --out DIR`` (then ``DIR/best.toml``; any
        ``--workers``, same result): Optuna TPE, seed 0, best of 100 trials (trial 99;
        13 of them within the budget) on the paper scenario (ι = 1 1/s), unsearched
        gains at the class defaults. Within the fair budget: peak |τ_i| ≤ the URDF
        effort limits (1500, 500 N m), chattering index ≤ 2000 N m/s, |e1| ≤ 0.01 rad
        over the last second and converged before the fault; within it at ι = 10 too.

        Measured on the paper scenario, ι = 1 (ι = 10 in brackets): convergence time e1
        0.706 s (0.706), convergence time e2 0.7285 s (0.7285), steady state error e1
        0.003252 rad (0.003252), post fault peak e1 0.007301 rad (0.009016), post fault
        steady state error e1 0.004102 rad (0.004183), peak u1 1088 N m (1088), peak u2
        361.5 N m (361.5), chattering index 250.2 N m/s (255.6); score 51.54 s (63.65
        s).
        """
        return cls(kp=1439.92995027914, kd=267.4779557443048)


class ComputedTorque(Controller):
    """τ = RNEA_nominal(q, q̇, q̈_d − K_d e2 − K_p e1) (S21).

    With the exact model and no fault or disturbance the error obeys
    ë1 + K_d ė1 + K_p e1 = 0 exactly.
    """

    name: ClassVar[str] = "ctc"
    label: ClassVar[str] = "Computed torque (S21)"
    gains_type: ClassVar[type[Gains]] = ComputedTorqueGains

    def __init__(self, nominal: RobotModel, gains: ComputedTorqueGains | None = None) -> None:
        gains = gains if gains is not None else ComputedTorqueGains()
        if not isinstance(gains, ComputedTorqueGains):
            raise GainError("gains", gains, "a ComputedTorqueGains")
        super().__init__(nominal, gains)
        self._kp = self._gain_vector("kp")
        self._kd = self._gain_vector("kd")
        self._rows = np.array([self._kp, self._kd])  # the law's rows (S21)

    def torque(
        self, t: float, q: Array, v: Array, e1: Array, e2: Array, a_d: Array, z: Array
    ) -> tuple[Array, Any]:
        """See :meth:`Controller.torque`."""
        out = np.empty((3, *np.shape(e1)))
        _kernels.static_law_command(_kernels.LAW_CTC, e1, e2, a_d, z, self._rows, out)
        return self._rnea(q, v, out[0]), None

    def lower(self) -> tuple[int, Array] | str:
        """(:data:`pinftc._kernels.LAW_CTC`, rows K_p, K_d); see :meth:`Controller.lower`."""
        return self._not_exactly(ComputedTorque) or (_kernels.LAW_CTC, self._rows.copy())
