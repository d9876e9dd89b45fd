"""External disturbance torques τ_d(t) and joint friction F(q̇) (S1)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from pinftc._validation import as_float_array, as_joint_vector, common_length, is_real
from pinftc.errors import ParameterError

if TYPE_CHECKING:
    from pinftc.robot import RobotModel

__all__ = [
    "CallableDisturbance",
    "Disturbance",
    "Friction",
    "NoDisturbance",
    "SinusoidalDisturbance",
]

Array = np.ndarray


class Disturbance(ABC):
    """An external torque τ_d(t, q, q̇) [N m] added at the joints (S1)."""

    @abstractmethod
    def __call__(self, t: float, q: Array, v: Array) -> Array:
        """τ_d at time ``t`` [s] and state (q, q̇); length nv."""

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable description."""

    def check(self, nv: int) -> None:  # noqa: B027 (optional hook)
        """Raise :class:`ParameterError` if this disturbance does not fit ``nv`` joints."""

    def lower(self, n: int) -> Array | None | str:
        """The disturbance's compiled form, or why it has none.

        Returns:
            Rows amplitude, frequency, phase (3, n) of the stage kernels' sinusoid, None for
            no disturbance, or a message (a user function, or a subclass that replaces the
            call, has none).
        """
        return f"the disturbance ({type(self).__name__}) has no compiled form"


@dataclass(frozen=True)
class NoDisturbance(Disturbance):
    """τ_d = 0."""

    def __call__(self, t: float, q: Array, v: Array) -> Array:
        """Zero torque."""
        return np.zeros_like(v)

    def lower(self, n: int) -> Array | None | str:
        """None: no rows (see :meth:`Disturbance.lower`)."""
        if type(self).__call__ is not NoDisturbance.__call__:
            return f"the disturbance ({type(self).__name__}) replaces τ_d = 0"
        return None

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Disturbance.to_dict`."""
        return {"kind": "none"}


@dataclass(frozen=True)
class SinusoidalDisturbance(Disturbance):
    """τ_d,i = amplitude_i sin(frequency_i t + phase_i).

    The paper's ``[2 sin(πt), 4 sin(πt)]`` is
    ``SinusoidalDisturbance(amplitude=(2, 4), frequency=π)``.

    Attributes:
        amplitude: [N m], per joint.
        frequency: Angular frequency [rad/s], scalar or per joint.
        phase: [rad], scalar or per joint.
    """

    amplitude: Sequence[float] | Array
    frequency: float | Sequence[float] | Array = np.pi
    phase: float | Sequence[float] | Array = 0.0

    def __post_init__(self) -> None:
        # The joint count is the longest of the arguments; scalars broadcast.
        fields = ("amplitude", "frequency", "phase")
        n = common_length(**{f: getattr(self, f) for f in fields})
        for name in fields:
            object.__setattr__(self, name, as_joint_vector(name, getattr(self, name), n))

    def __call__(self, t: float, q: Array, v: Array) -> Array:
        """See :meth:`Disturbance.__call__`."""
        amp, w, phase = (
            cast(Array, self.amplitude),
            cast(Array, self.frequency),
            cast(Array, self.phase),
        )
        return amp * np.sin(w * t + phase)

    def check(self, nv: int) -> None:
        """See :meth:`Disturbance.check`."""
        if np.asarray(self.amplitude).size != nv:
            raise ParameterError("disturbance amplitude", self.amplitude, f"length {nv}")

    def lower(self, n: int) -> Array | None | str:
        """Rows amplitude, frequency, phase (see :meth:`Disturbance.lower`)."""
        if type(self).__call__ is not SinusoidalDisturbance.__call__:
            return f"the disturbance ({type(self).__name__}) replaces the sinusoid's formula"
        rows = (self.amplitude, self.frequency, self.phase)
        return np.array([np.broadcast_to(np.asarray(r, dtype=float), (n,)) for r in rows])

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Disturbance.to_dict`."""
        return {
            "kind": "sinusoid",
            "amplitude": np.asarray(self.amplitude).tolist(),
            "frequency": np.asarray(self.frequency).tolist(),
            "phase": np.asarray(self.phase).tolist(),
        }


@dataclass(frozen=True)
class CallableDisturbance(Disturbance):
    """A user function ``f(t, q, q̇) -> τ_d``.

    Attributes:
        function: The user function.
        label: Name shown in reports.
    """

    function: Callable[[float, Array, Array], Array]
    label: str = "callable"

    def __call__(self, t: float, q: Array, v: Array) -> Array:
        """See :meth:`Disturbance.__call__`."""
        return np.asarray(self.function(t, q, v), dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Disturbance.to_dict`."""
        return {"kind": "callable", "function": self.label}


@dataclass(frozen=True)
class Friction:
    """Joint friction F(q̇) = F_v ∘ q̇ + F_c ∘ tanh(q̇ / v_s) (S1).

    Attributes:
        viscous: F_v [N m s/rad], per joint.
        coulomb: F_c [N m], per joint.
        smoothing_velocity: v_s [rad/s] of the tanh Coulomb model (> 0).
    """

    viscous: Array
    coulomb: Array
    smoothing_velocity: float = 0.01

    def __post_init__(self) -> None:
        visc = np.atleast_1d(as_float_array("viscous", self.viscous))
        object.__setattr__(self, "viscous", as_joint_vector("viscous", visc, visc.size))
        object.__setattr__(self, "coulomb", as_joint_vector("coulomb", self.coulomb, visc.size))
        if np.any(self.viscous < 0) or np.any(self.coulomb < 0):
            raise ParameterError("friction coefficients", (self.viscous, self.coulomb), ">= 0")
        v_s = self.smoothing_velocity
        if not (is_real(v_s) and np.isfinite(v_s) and v_s > 0):
            raise ParameterError("smoothing_velocity", self.smoothing_velocity, "> 0 [rad/s]")

    @classmethod
    def none(cls, nv: int) -> Friction:
        """No friction (the paper scenario)."""
        return cls(np.zeros(nv), np.zeros(nv))

    @classmethod
    def from_urdf(cls, robot: RobotModel, smoothing_velocity: float = 0.01) -> Friction:
        """The URDF's ``<dynamics damping friction>`` values."""
        return cls(robot.damping, robot.coulomb_friction, smoothing_velocity)

    @property
    def is_zero(self) -> bool:
        """True when F ≡ 0 (lets the simulator skip it)."""
        return not (np.any(self.viscous) or np.any(self.coulomb))

    def __call__(self, v: Array) -> Array:
        """F(q̇) [N m]."""
        return self.viscous * v + self.coulomb * np.tanh(v / self.smoothing_velocity)

    def lower(self) -> Array | str:
        """Rows F_v, F_c, v_s (3, n) of the stage kernels, or why not (a subclass's call)."""
        if type(self).__call__ is not Friction.__call__:
            return f"the friction ({type(self).__name__}) replaces (S1)'s formula"
        n = self.viscous.shape[0]
        return np.array([self.viscous, self.coulomb, np.full(n, self.smoothing_velocity)])

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable description."""
        return {
            "viscous": self.viscous.tolist(),
            "coulomb": self.coulomb.tolist(),
            "smoothing_velocity": self.smoothing_velocity,
        }
