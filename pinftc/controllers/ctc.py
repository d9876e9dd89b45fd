"""Computed-torque control (SPEC S21), the classical baseline and the simulator's check."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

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

    def torque(
        self, t: float, q: Array, v: Array, e1: Array, e2: Array, a_d: Array, z: Array
    ) -> tuple[Array, Any]:
        """See :meth:`Controller.torque`."""
        return self._rnea(q, v, a_d - self._kd * e2 - self._kp * e1), None
