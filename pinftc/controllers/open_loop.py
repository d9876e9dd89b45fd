"""Controllers that ignore the measurements: zero torque and a given torque τ(t).

They test plants rather than control laws: with :class:`ZeroTorque` the arm falls freely
under gravity (and the scenario's faults and disturbance), with :class:`OpenLoop` it is
driven by a known torque, so a plant can be compared with a closed form or with another
plant. Pair them with a scenario without a tracking reference (``Scenario(reference=None)``,
a :class:`~pinftc.reference.HoldReference` at q0): the logged errors are then the
displacement and velocity from the start.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from pinftc.controllers.base import Controller, Gains
from pinftc.errors import ParameterError, UserFunctionError

if TYPE_CHECKING:
    from pinftc.robot import RobotModel

__all__ = ["OpenLoop", "ZeroTorque"]

Array = np.ndarray
TorqueProfile = Callable[[float], Any] | Sequence[float] | Array
"""τ(t) [N m] as a function of time, or one constant torque per joint."""


class ZeroTorque(Controller):
    """τ = 0 at all times (no state, no gains)."""

    name: ClassVar[str] = "zero_torque"
    label: ClassVar[str] = "zero torque"

    def __init__(self, nominal: RobotModel, gains: Gains | None = None) -> None:
        super().__init__(nominal, gains if gains is not None else Gains())

    def torque(
        self, t: float, q: Array, v: Array, e1: Array, e2: Array, a_d: Array, z: Array
    ) -> tuple[Array, Any]:
        """Zero torque [N m]."""
        return np.zeros(self.n), None


class OpenLoop(Controller):
    """τ = τ(t): a torque profile played regardless of the measurements.

    Args:
        nominal: The arm (only its joint count is used).
        torque: A function of time t [s] returning nv torques [N m], or nv constant ones.
        label: Name shown in reports for a function (default: its ``__name__``).

    Raises:
        ParameterError: a constant torque of the wrong length or not finite.
    """

    name: ClassVar[str] = "open_loop"
    label: ClassVar[str] = "open-loop torque"

    def __init__(
        self, nominal: RobotModel, torque: TorqueProfile, *, label: str | None = None
    ) -> None:
        super().__init__(nominal, Gains())
        if callable(torque):
            self._function: Callable[[float], Any] | None = torque
            self._constant: Array | None = None
            self.profile: str = label or str(getattr(torque, "__name__", "callable"))
        else:
            constant = np.asarray(torque, dtype=float).reshape(-1)
            if constant.shape != (self.n,) or not np.all(np.isfinite(constant)):
                raise ParameterError("torque", torque, f"{self.n} finite numbers [N m] or τ(t)")
            self._function, self._constant = None, constant
            self.profile = label or f"constant {constant.tolist()}"

    def torque(
        self, t: float, q: Array, v: Array, e1: Array, e2: Array, a_d: Array, z: Array
    ) -> tuple[Array, Any]:
        """τ(t) [N m].

        Raises:
            UserFunctionError: the function failed or returned other than nv finite numbers.
        """
        if self._constant is not None:
            return self._constant.copy(), None
        try:
            out = np.asarray(self._function(t) if self._function else None, dtype=float)
        except Exception as exc:  # a user function: report whatever it raised
            raise UserFunctionError("torque", self.profile, t, repr(exc)) from exc
        out = out.reshape(-1)
        if out.shape != (self.n,) or not np.all(np.isfinite(out)):
            raise UserFunctionError(
                "torque", self.profile, t, f"returned {out.tolist()}, expected {self.n} finite"
            )
        return out, None

    def describe(self) -> dict[str, Any]:
        """Name, label and the torque profile."""
        return {**super().describe(), "profile": self.profile}
