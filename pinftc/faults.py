"""Actuator faults (SPEC S2, S3).

The applied torque is ``τ_a = τ + Σ_k ω_k(t) ∘ ψ_k(t, q, q̇, τ)`` (S2), each fault ``k``
acting on its own joints with its own onset ``T_k`` and evolution rate ``ι_k`` (S3):
``ω(t) = 0`` before ``T_k`` and ``1 − exp(−ι (t − T_k))`` after. Faults compose by
summation, each seeing the commanded torque ``τ``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from pinftc._validation import as_float_array, as_joint_vector, check_finite, check_range, is_real
from pinftc.errors import ParameterError

if TYPE_CHECKING:
    from pinftc.robot import RobotModel

__all__ = [
    "Bias",
    "CustomFault",
    "Fault",
    "FaultModel",
    "LossOfEffectiveness",
    "fault_evolution",
]

Array = np.ndarray
JointSelection = Sequence[int | str] | None


def fault_evolution(t: float, onset: float, rate: float) -> float:
    """ω(t) of SPEC S3: 0 before ``onset``, ``1 − exp(−rate (t − onset))`` after.

    Args:
        t: Time [s].
        onset: Fault onset T_k [s].
        rate: Evolution rate ι [1/s]; ``math.inf`` gives an abrupt step.
    """
    if t < onset:
        return 0.0
    if math.isinf(rate):
        return 1.0
    return -math.expm1(-rate * (t - onset))


@dataclass(frozen=True)
class Fault(ABC):
    """One actuator fault: a signature ψ on some joints with a time profile ω (S2, S3).

    Attributes:
        joints: Joint names or velocity indices it affects; None means all joints.
        onset: T_k [s], >= 0.
        rate: ι [1/s], > 0 (``inf`` for an abrupt fault).
    """

    joints: JointSelection = None
    onset: float = 0.0
    rate: float = 1.0

    def __post_init__(self) -> None:
        if self.joints is not None and (
            isinstance(self.joints, (str, int)) or len(self.joints) == 0
        ):
            raise ParameterError(
                "joints", self.joints, "None (all joints) or a non-empty list of names/indices"
            )
        onset = check_finite("onset", self.onset)
        if onset < 0:
            raise ParameterError("onset", self.onset, ">= 0 [s]")
        if not (is_real(self.rate) and self.rate > 0):  # NaN fails the comparison
            raise ParameterError("rate", self.rate, "> 0 [1/s] (inf for an abrupt fault)")

    def mask(self, robot: RobotModel) -> Array:
        """1.0 on the affected joints, 0.0 elsewhere (length nv).

        Raises:
            UnknownJointError: a joint is not in ``robot`` (lists the joints).
        """
        m = np.zeros(robot.nv)
        if self.joints is None:
            m[:] = 1.0
        else:
            for joint in self.joints:
                m[robot.joint_index(joint)] = 1.0
        return m

    def omega(self, t: float) -> float:
        """ω(t), SPEC S3."""
        return fault_evolution(t, self.onset, self.rate)

    @abstractmethod
    def signature(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """ψ(t, q, q̇, τ) [N m], length nv (the mask is applied by :class:`FaultModel`)."""

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable description."""

    def _base_dict(self) -> dict[str, Any]:
        return {
            "joints": None if self.joints is None else list(self.joints),
            "onset": self.onset,
            # JSON has no infinity: an abrupt fault is written "inf", as scenario files accept
            "rate": "inf" if math.isinf(self.rate) else self.rate,
        }


@dataclass(frozen=True)
class LossOfEffectiveness(Fault):
    """Partial loss of actuator effectiveness: ψ = −κ ∘ τ (paper: κ = 0.3, T_k = 5 s).

    Attributes:
        kappa: Fraction of torque lost when fully developed, in [0, 1] (scalar or per joint).
    """

    kappa: float | Sequence[float] = 0.3

    def __post_init__(self) -> None:
        super().__post_init__()
        kappa = np.atleast_1d(as_float_array("kappa", self.kappa))
        check_range("kappa", kappa, low=0.0, high=1.0, low_open=False, high_open=False)

    def signature(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """ψ = −κ ∘ τ."""
        return -np.asarray(self.kappa, dtype=float) * tau

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Fault.to_dict`."""
        kappa = np.asarray(self.kappa, dtype=float)
        return {"kind": "loss_of_effectiveness", "kappa": kappa.tolist(), **self._base_dict()}


@dataclass(frozen=True)
class Bias(Fault):
    """Additive actuator bias: ψ = b, a constant [N m] or a function of t.

    Attributes:
        bias: Scalar, per-joint vector, or ``f(t) -> array``.
    """

    bias: float | Sequence[float] | Callable[[float], Array] = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not callable(self.bias):
            arr = np.atleast_1d(as_float_array("bias", self.bias))
            if not np.all(np.isfinite(arr)):
                raise ParameterError("bias", self.bias, "finite [N m]")

    def signature(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """ψ = b(t)."""
        b = as_float_array("bias", self.bias(t) if callable(self.bias) else self.bias)
        if b.ndim != 0 and b.shape != tau.shape:
            raise ParameterError("bias", b, f"a scalar or an array of shape {tau.shape} [N m]")
        return np.broadcast_to(b, tau.shape)

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Fault.to_dict`."""
        b: Any = (
            getattr(self.bias, "__qualname__", "callable")
            if callable(self.bias)
            else np.asarray(self.bias, dtype=float).tolist()
        )
        return {"kind": "bias", "bias": b, **self._base_dict()}


@dataclass(frozen=True)
class CustomFault(Fault):
    """Any user signature ψ(t, q, q̇, τ) -> array of length nv [N m].

    Attributes:
        function: The signature.
        label: Name shown in reports.
    """

    function: Callable[[float, Array, Array, Array], Array] | None = None
    label: str = "custom"

    def __post_init__(self) -> None:
        super().__post_init__()
        if not callable(self.function):
            raise ParameterError("function", self.function, "a callable psi(t, q, v, tau)")

    def signature(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """ψ = function(t, q, q̇, τ)."""
        function = cast(Callable[[float, Array, Array, Array], Array], self.function)
        psi = as_float_array(f"custom fault {self.label!r} output", function(t, q, v, tau))
        if psi.shape != tau.shape and psi.ndim != 0:
            raise ParameterError(
                f"custom fault {self.label!r} output", psi, f"an array of shape {tau.shape}"
            )
        return psi

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Fault.to_dict`."""
        return {"kind": "custom", "function": self.label, **self._base_dict()}


@dataclass(frozen=True)
class FaultModel:
    """Faults resolved against a robot: computes τ_a (S2) from the commanded τ.

    Attributes:
        faults: The faults, composed by summation.
        masks: One joint mask per fault (length nv each).
    """

    faults: tuple[Fault, ...]
    masks: tuple[Array, ...] = field(repr=False)

    @classmethod
    def build(cls, robot: RobotModel, faults: Sequence[Fault]) -> FaultModel:
        """Resolve joint names of ``faults`` against ``robot``."""
        faults = tuple(faults)
        masks = tuple(f.mask(robot) for f in faults)
        for f in faults:  # lengths can only be checked once nv is known
            if isinstance(f, LossOfEffectiveness):
                as_joint_vector("kappa", f.kappa, robot.nv)
            if isinstance(f, Bias) and not callable(f.bias):
                as_joint_vector("bias", f.bias, robot.nv)
        return cls(faults, masks)

    @property
    def first_onset(self) -> float:
        """Earliest onset [s] (inf when there is no fault)."""
        return min((f.onset for f in self.faults), default=math.inf)

    def omega(self, t: float) -> Array:
        """Per-joint ω(t) summed over faults (for plots), length nv."""
        out = np.zeros(self.masks[0].shape) if self.masks else np.zeros(0)
        for f, m in zip(self.faults, self.masks, strict=True):
            out = out + f.omega(t) * m
        return out

    def apply(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """τ_a = τ + Σ_k ω_k(t) mask_k ∘ ψ_k(t, q, q̇, τ)  (S2)."""
        tau_a = tau
        for f, m in zip(self.faults, self.masks, strict=True):
            w = f.omega(t)
            if w != 0.0:
                tau_a = tau_a + (w * m) * f.signature(t, q, v, tau)
        return tau_a

    def to_list(self) -> list[dict[str, Any]]:
        """JSON-serialisable descriptions of every fault."""
        return [f.to_dict() for f in self.faults]
