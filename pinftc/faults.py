"""Actuator and sensor faults ((S2), (S3), (S23), (S24), docs/method.md).

Actuator faults act on the torque the joints receive. The *additive* kinds
(:class:`LossOfEffectiveness`, :class:`Bias`, :class:`Drift`, :class:`CustomFault`) sum,
each seeing the commanded torque τ (S2): ``τ_a = τ + Σ_k ω_k(t) mask_k ∘ ψ_k``. An
*overriding* kind (:class:`LockInPlace`, :class:`Float`, :class:`HardOver`) replaces that
sum on its joints while it is active; of two overriding kinds active on one joint, the later
in the list wins (S23). :class:`Intermittent` makes any kind active only inside windows or
on a period and duty cycle.

Sensor faults (:class:`SensorBias`, :class:`FrozenSensor`, :class:`SensorNoise`) change what
the controller (and a fault detector) measures, never the plant (S24).

"The last command before the onset", τ(T_k⁻), which lock-in-place holds and whose sign
hard-over takes by default, is the saturated command at the last *logged sample*
``t_k < T_k`` (the start of an integration step in continuous mode, the last control
update before ``T_k`` in sampled mode); the simulator hands every logged command to
:meth:`FaultModel.record_command`. With ``T_k`` at or before the first sample the first
command is held. An :class:`Intermittent` overriding fault latches anew at each activation
(a brake that engages now and then): each window holds the last logged command before
*that* window's start, and an intermittent :class:`FrozenSensor` holds the reading of the
first logged sample inside each window.

Every kind is a frozen dataclass validated in its constructor; ``to_dict()`` carries
``kind`` and the constructor's keyword arguments, so :func:`fault_from_dict` (through
:data:`FAULT_KINDS`) rebuilds it.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, cast

import numpy as np

from pinftc import _kernels
from pinftc._validation import (
    MAX_NESTING,
    as_float_array,
    as_joint_vector,
    check_finite,
    check_range,
    is_real,
    nesting_depth,
)
from pinftc.errors import ParameterError

if TYPE_CHECKING:
    from pinftc.robot import RobotModel

__all__ = [
    "FAULT_KINDS",
    "AdditiveFault",
    "Bias",
    "CustomFault",
    "Drift",
    "Fault",
    "FaultModel",
    "Float",
    "FrozenSensor",
    "HardOver",
    "Intermittent",
    "LockInPlace",
    "LossOfEffectiveness",
    "OverridingFault",
    "SensorBias",
    "SensorFault",
    "SensorNoise",
    "fault_evolution",
    "fault_from_dict",
]

Array = np.ndarray
JointSelection = Sequence[int | str] | None


def fault_evolution(t: float, onset: float, rate: float) -> float:
    """ω(t) of (S3): 0 before ``onset``, ``1 − exp(−rate (t − onset))`` after.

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


def _rate_from_json(value: Any) -> Any:
    return math.inf if isinstance(value, str) and value.lower() in ("inf", "infinity") else value


@dataclass(frozen=True)
class Fault(ABC):
    """One fault on some joints from an onset on (S2, S3, S23, S24).

    Attributes:
        joints: Joint names or velocity indices it affects; None means all joints.
        onset: T_k [s], >= 0.
        rate: ι [1/s], > 0 (``inf`` for an abrupt fault). Kinds without an ω ramp
            (:attr:`abrupt`) accept only ``inf``.
    """

    joints: JointSelection = None
    onset: float = 0.0
    rate: float = 1.0

    kind: ClassVar[str] = ""
    """Registry key, written as ``kind`` by :meth:`to_dict` and in scenario files."""
    abrupt: ClassVar[bool] = False
    """True for kinds with no ω ramp (S23: lock-in-place, float, hard-over; drift; sensors)."""
    acts_on: ClassVar[str] = "actuator"
    """``"actuator"`` (the torque, S23) or ``"sensor"`` (the measurement, S24)."""

    def __post_init__(self) -> None:
        if self.joints is not None and (
            isinstance(self.joints, (str, int)) or len(self.joints) == 0
        ):
            raise ParameterError(
                "joints", self.joints, "None (all joints) or a non-empty list of names/indices"
            )
        if self.joints is not None:
            for joint in self.joints:
                if isinstance(joint, bool) or not isinstance(joint, (str, int, np.integer)):
                    raise ParameterError(
                        "joints",
                        self.joints,
                        f"joint names (str) or indices (int), not {type(joint).__name__} {joint!r}",
                    )
        onset = check_finite("onset", self.onset)
        if onset < 0:
            raise ParameterError("onset", self.onset, ">= 0 [s]")
        object.__setattr__(self, "rate", _rate_from_json(self.rate))
        if not (is_real(self.rate) and self.rate > 0):  # NaN fails the comparison
            raise ParameterError("rate", self.rate, "> 0 [1/s] (inf for an abrupt fault)")
        if self.abrupt and not math.isinf(self.rate):
            raise ParameterError(
                f"{self.kind}.rate", self.rate, f"inf: {self.kind} is abrupt (no ω ramp, S23)"
            )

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
        """ω(t), (S3); 1 from the onset on for abrupt kinds."""
        return fault_evolution(t, self.onset, self.rate)

    def active(self, t: float) -> bool:
        """Whether the fault acts at t: ``t >= T_k`` and χ(t) = 1 (S23)."""
        return t >= self.onset

    def check_joints(self, nv: int) -> None:  # noqa: B027 (optional hook, default no-op)
        """Check per-joint parameter lengths once nv is known (ParameterError)."""

    def lower(self, mask: Array, limits: Array) -> Array | str:
        """The fault's compiled form, or why it has none.

        Args:
            mask: Its joint mask (length nv, :meth:`mask`).
            limits: τ̄ per joint [N m] (``FaultModel.limits``).

        Returns:
            Its rows of the stage kernels' parameter matrix, shape
            (:data:`pinftc._kernels.FAULT_ROWS`, nv), or a message. A subclass of a built-in
            kind (whose overrides are not the kernels') has none.
        """
        return f"{type(self).__name__} has no compiled form"

    def _rows(
        self, owner: type, code: int, mask: Array, value: Any = 0.0, second: Any = 0.0
    ) -> Array | str:
        """Rows of kind ``code`` with ψ's value and second parameter (see ``FAULT_ROWS``)."""
        if type(self) is not owner:
            return f"{type(self).__name__} subclasses {owner.__name__}: it runs on the generic path"
        n = mask.shape[0]
        rows = np.zeros((_kernels.FAULT_ROWS, n))
        rows[0], rows[1], rows[2], rows[3] = code, self.onset, self.rate, mask
        rows[4] = np.broadcast_to(np.asarray(value, dtype=float), (n,))
        rows[5] = np.broadcast_to(np.asarray(second, dtype=float), (n,))
        return rows

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """``kind`` plus every constructor argument, JSON-serialisable."""

    def _base_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "joints": None if self.joints is None else list(self.joints),
            "onset": self.onset,
            # JSON has no infinity: an abrupt fault is written "inf", as scenario files accept
            "rate": "inf" if math.isinf(self.rate) else self.rate,
        }


def _vector_dict(value: Any) -> Any:
    return np.asarray(value, dtype=float).tolist()


@dataclass(frozen=True)
class AdditiveFault(Fault):
    """A kind whose signature ψ adds to the command (S2): τ_a = τ + ω ψ."""

    @abstractmethod
    def signature(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """ψ(t, q, q̇, τ) [N m], length nv (the mask is applied by :class:`FaultModel`)."""


@dataclass(frozen=True)
class LossOfEffectiveness(AdditiveFault):
    """Partial loss of actuator effectiveness: ψ = −κ ∘ τ, τ_a = (1 − κ ω) τ (S2, S23).

    Attributes:
        kappa: Fraction of torque lost when fully developed, in [0, 1] (scalar or per joint).
    """

    kappa: float | Sequence[float] = 0.3
    kind: ClassVar[str] = "loss_of_effectiveness"

    def __post_init__(self) -> None:
        super().__post_init__()
        kappa = np.atleast_1d(as_float_array("kappa", self.kappa))
        check_range("kappa", kappa, low=0.0, high=1.0, low_open=False, high_open=False)

    def check_joints(self, nv: int) -> None:
        """κ has one entry or nv."""
        as_joint_vector("kappa", self.kappa, nv)

    def signature(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """ψ = −κ ∘ τ."""
        return -np.asarray(self.kappa, dtype=float) * tau

    def lower(self, mask: Array, limits: Array) -> Array | str:
        """ψ = −κ ∘ τ (:data:`pinftc._kernels.FAULT_LOSS`); see :meth:`Fault.lower`."""
        return self._rows(LossOfEffectiveness, _kernels.FAULT_LOSS, mask, self.kappa)

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Fault.to_dict`."""
        return {**self._base_dict(), "kappa": _vector_dict(self.kappa)}


@dataclass(frozen=True)
class Bias(AdditiveFault):
    """Additive actuator bias: ψ = b, τ_a = τ + ω b (S23); b constant [N m] or a function of t.

    Attributes:
        bias: Scalar, per-joint vector, or ``f(t) -> array``.
    """

    bias: float | Sequence[float] | Callable[[float], Array] = 0.0
    kind: ClassVar[str] = "bias"

    def __post_init__(self) -> None:
        super().__post_init__()
        if not callable(self.bias):
            arr = np.atleast_1d(as_float_array("bias", self.bias))
            if not np.all(np.isfinite(arr)):
                raise ParameterError("bias", self.bias, "finite [N m]")

    def check_joints(self, nv: int) -> None:
        """A constant b has one entry or nv."""
        if not callable(self.bias):
            as_joint_vector("bias", self.bias, nv)

    def signature(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """ψ = b(t)."""
        b = as_float_array("bias", self.bias(t) if callable(self.bias) else self.bias)
        if b.ndim != 0 and b.shape != tau.shape:
            raise ParameterError("bias", b, f"a scalar or an array of shape {tau.shape} [N m]")
        return np.broadcast_to(b, tau.shape)

    def lower(self, mask: Array, limits: Array) -> Array | str:
        """ψ = b (:data:`pinftc._kernels.FAULT_BIAS`); none for b(t) (a user function)."""
        if callable(self.bias):
            return "a callable bias has no compiled form"
        return self._rows(Bias, _kernels.FAULT_BIAS, mask, self.bias)

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Fault.to_dict` (a callable bias is written by name only)."""
        b: Any = (
            getattr(self.bias, "__qualname__", "callable")
            if callable(self.bias)
            else _vector_dict(self.bias)
        )
        return {**self._base_dict(), "bias": b}


@dataclass(frozen=True)
class Drift(AdditiveFault):
    """A bias growing at a constant rate: τ_a = τ + clip(r (t − T_k), −b_max, b_max) (S23).

    Attributes:
        slope: r [N m/s] (scalar or per joint; its sign is the drift's direction).
        cap: b_max [N m] >= 0 (scalar or per joint); ``inf`` (default) for no cap.
    """

    rate: float = math.inf
    slope: float | Sequence[float] = 1.0
    cap: float | Sequence[float] = math.inf
    kind: ClassVar[str] = "drift"
    abrupt: ClassVar[bool] = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "cap", _rate_from_json(self.cap))
        super().__post_init__()
        slope = np.atleast_1d(as_float_array("slope", self.slope))
        if not np.all(np.isfinite(slope)):
            raise ParameterError("slope", self.slope, "finite [N m/s]")
        cap = np.atleast_1d(as_float_array("cap", self.cap))
        if np.any(np.isnan(cap)) or np.any(cap < 0):
            raise ParameterError("cap", self.cap, ">= 0 [N m] (inf for no cap)")
        if np.ndim(self.cap) > 0 and np.any(np.isinf(cap)):
            # to_dict (every result's record) cannot write it: refuse it now, not after a run
            raise ParameterError(
                "cap", self.cap, "finite per joint [N m], or one number inf for no cap at all"
            )

    def check_joints(self, nv: int) -> None:
        """Slope and cap have one entry or nv."""
        as_joint_vector("slope", self.slope, nv)
        cap = np.atleast_1d(np.asarray(self.cap, dtype=float))
        if cap.size not in (1, nv):
            raise ParameterError("cap", self.cap, f"one number or {nv} (one per joint) [N m]")

    def signature(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """ψ = clip(r (t − T_k), −b_max, b_max)."""
        cap = np.asarray(self.cap, dtype=float)
        value = np.clip(np.asarray(self.slope, dtype=float) * (t - self.onset), -cap, cap)
        return np.broadcast_to(value, tau.shape)

    def lower(self, mask: Array, limits: Array) -> Array | str:
        """ψ = clip(r (t − T_k), ±b_max) (:data:`pinftc._kernels.FAULT_DRIFT`)."""
        return self._rows(Drift, _kernels.FAULT_DRIFT, mask, self.slope, self.cap)

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Fault.to_dict` (an infinite cap is written "inf")."""
        cap = np.asarray(self.cap, dtype=float)
        cap_out: Any = "inf" if cap.ndim == 0 and math.isinf(cap) else cap.tolist()
        if isinstance(cap_out, list) and any(math.isinf(c) for c in cap_out):
            raise ParameterError("cap", self.cap, "one number when some entries are inf")
        return {**self._base_dict(), "slope": _vector_dict(self.slope), "cap": cap_out}


@dataclass(frozen=True)
class CustomFault(AdditiveFault):
    """Any user signature ψ(t, q, q̇, τ) -> array of length nv [N m].

    Attributes:
        function: The signature.
        label: Name shown in reports.
    """

    function: Callable[[float, Array, Array, Array], Array] | None = None
    label: str = "custom"
    kind: ClassVar[str] = "custom"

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
        """See :meth:`Fault.to_dict` (the function is written by its label only)."""
        return {**self._base_dict(), "function": self.label}


@dataclass(frozen=True)
class OverridingFault(Fault):
    """A kind that replaces the applied torque on its joints while active (S23); abrupt."""

    rate: float = math.inf
    abrupt: ClassVar[bool] = True

    @abstractmethod
    def override(self, held: Array, limits: Array) -> Array:
        """τ_a on the masked joints [N m], length nv.

        Args:
            held: τ(T_k⁻), the saturated command at the last logged sample before the onset.
            limits: τ̄, the effort limits (the scenario's saturation, else the URDF's).
        """


@dataclass(frozen=True)
class LockInPlace(OverridingFault):
    """The actuator keeps applying the torque it had before the onset: τ_a = τ(T_k⁻) (S23)."""

    kind: ClassVar[str] = "lock_in_place"

    def override(self, held: Array, limits: Array) -> Array:
        """τ_a = τ(T_k⁻)."""
        return held

    def lower(self, mask: Array, limits: Array) -> Array | str:
        """τ_a = τ(T_k⁻) (:data:`pinftc._kernels.FAULT_LOCK`); see :meth:`Fault.lower`."""
        return self._rows(LockInPlace, _kernels.FAULT_LOCK, mask)

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Fault.to_dict`."""
        return self._base_dict()


@dataclass(frozen=True)
class Float(OverridingFault):
    """A free-swinging joint: τ_a = 0 (S23)."""

    kind: ClassVar[str] = "float"

    def override(self, held: Array, limits: Array) -> Array:
        """τ_a = 0."""
        return np.zeros_like(held)

    def lower(self, mask: Array, limits: Array) -> Array | str:
        """τ_a = 0 (:data:`pinftc._kernels.FAULT_FLOAT`); see :meth:`Fault.lower`."""
        return self._rows(Float, _kernels.FAULT_FLOAT, mask)

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Fault.to_dict`."""
        return self._base_dict()


@dataclass(frozen=True)
class HardOver(OverridingFault):
    """The actuator runs to its effort limit: τ_a = σ τ̄ (S23).

    Attributes:
        sign: σ = +1 or −1, or None (default) for the sign of τ(T_k⁻) (+1 where it is 0).
    """

    sign: int | None = None
    kind: ClassVar[str] = "hard_over"
    needs_limits: ClassVar[bool] = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.sign is not None and (isinstance(self.sign, bool) or self.sign not in (-1, 1)):
            raise ParameterError("sign", self.sign, "+1, -1 or None (the sign of τ(T_k⁻))")

    def override(self, held: Array, limits: Array) -> Array:
        """τ_a = σ τ̄."""
        sign = np.where(held < 0, -1.0, 1.0) if self.sign is None else float(self.sign)
        return sign * limits

    def lower(self, mask: Array, limits: Array) -> Array | str:
        """τ_a = σ τ̄ (:data:`pinftc._kernels.FAULT_HARD_OVER`; σ = 0: the sign of τ(T_k⁻))."""
        sign = 0.0 if self.sign is None else float(self.sign)
        return self._rows(HardOver, _kernels.FAULT_HARD_OVER, mask, sign, limits)

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Fault.to_dict`."""
        return {**self._base_dict(), "sign": self.sign}


@dataclass(frozen=True)
class SensorFault(Fault):
    """A fault on what the controller measures (S24); the plant is untouched. Abrupt."""

    rate: float = math.inf
    abrupt: ClassVar[bool] = True
    acts_on: ClassVar[str] = "sensor"


@dataclass(frozen=True)
class SensorBias(SensorFault):
    """Encoder offset: q_m = q + b_q, q̇_m = q̇ + b_v while active (S24).

    Attributes:
        bias: b_q [rad] (scalar or per joint).
        velocity_bias: b_v [rad/s] (scalar or per joint), default 0.
    """

    bias: float | Sequence[float] = 0.0
    velocity_bias: float | Sequence[float] = 0.0
    kind: ClassVar[str] = "sensor_bias"

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("bias", "velocity_bias"):
            arr = np.atleast_1d(as_float_array(name, getattr(self, name)))
            if not np.all(np.isfinite(arr)):
                raise ParameterError(name, getattr(self, name), "finite")

    def check_joints(self, nv: int) -> None:
        """Bias and velocity_bias have one entry or nv."""
        as_joint_vector("bias", self.bias, nv)
        as_joint_vector("velocity_bias", self.velocity_bias, nv)

    def lower(self, mask: Array, limits: Array) -> Array | str:
        """q_m = q + b_q, q̇_m = q̇ + b_v (:data:`pinftc._kernels.FAULT_SENSOR_BIAS`)."""
        return self._rows(
            SensorBias, _kernels.FAULT_SENSOR_BIAS, mask, self.bias, self.velocity_bias
        )

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Fault.to_dict`."""
        return {
            **self._base_dict(),
            "bias": _vector_dict(self.bias),
            "velocity_bias": _vector_dict(self.velocity_bias),
        }


@dataclass(frozen=True)
class FrozenSensor(SensorFault):
    """A frozen reading: q_m, q̇_m hold their values at the onset (S24).

    The held values are those of the first logged sample at or after T_k (q(T_k) exactly
    when T_k lies on the step grid); integrator stages before that sample see live values.
    Made :class:`Intermittent`, each activity window freezes anew at its first logged sample.
    """

    kind: ClassVar[str] = "frozen"

    def lower(self, mask: Array, limits: Array) -> Array | str:
        """Readings held from the first logged sample (:data:`pinftc._kernels.FAULT_FROZEN`)."""
        return self._rows(FrozenSensor, _kernels.FAULT_FROZEN, mask)

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Fault.to_dict`."""
        return self._base_dict()


@dataclass(frozen=True)
class SensorNoise(SensorFault):
    """Added measurement noise: q_m = q + n, n ~ N(0, σ²), likewise q̇_m (S24).

    One draw per logged sample (seeded, reproducible), held over that step's stages.

    Attributes:
        std: σ_q [rad] >= 0.
        velocity_std: σ_v [rad/s] >= 0.
        seed: Seed of the generator.
    """

    std: float = 0.0
    velocity_std: float = 0.0
    seed: int = 0
    kind: ClassVar[str] = "sensor_noise"

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("std", "velocity_std"):
            value = getattr(self, name)
            if not (is_real(value) and math.isfinite(value) and value >= 0):
                raise ParameterError(name, value, "a finite number >= 0")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError("seed", self.seed, "an integer >= 0")

    def lower(self, mask: Array, limits: Array) -> Array | str:
        """σ_q, σ_v (:data:`pinftc._kernels.FAULT_NOISE`); the engine draws the noise table."""
        return self._rows(SensorNoise, _kernels.FAULT_NOISE, mask, self.std, self.velocity_std)

    def draws(self, samples: int, n: int) -> Array:
        """The draws n_q, n_v of every logged sample, (samples, 2, n) (S24).

        As the generic path makes them: one generator per fault, q then q̇ at each sample.
        """
        table = np.random.default_rng(self.seed).normal(0.0, 1.0, (samples, 2, n))
        table[:, 0] *= self.std
        table[:, 1] *= self.velocity_std
        return table

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Fault.to_dict`."""
        return {
            **self._base_dict(),
            "std": self.std,
            "velocity_std": self.velocity_std,
            "seed": self.seed,
        }


@dataclass(frozen=True)
class Intermittent(Fault):
    """Any fault kind, active only while χ(t) = 1 (S23).

    χ is given either as ``windows`` ``[(t_a, t_b), ...]`` (absolute times [s], each
    ``[t_a, t_b)``), or as a ``period`` P [s] and ``duty`` d in (0, 1]:
    χ = 1 for ``(t − T_k) mod P < d P``. ``joints``, ``onset`` and ``rate`` are the inner
    fault's (leave them unset here).

    Attributes:
        fault: The inner fault (a :class:`Fault`, or its ``to_dict()`` form).
        windows: Activity windows, or None.
        period: P [s] > 0, or None.
        duty: d in (0, 1], with ``period``.
    """

    fault: Fault | Mapping[str, Any] | None = None
    windows: Sequence[Sequence[float]] | None = None
    period: float | None = None
    duty: float | None = None
    kind: ClassVar[str] = "intermittent"

    def __post_init__(self) -> None:
        if self.joints is not None or self.onset != 0.0 or self.rate != 1.0:
            raise ParameterError(
                "intermittent", "joints/onset/rate", "unset: they belong to the inner fault"
            )
        inner = self.fault
        if isinstance(inner, Mapping):
            if inner.get("kind") == self.kind:  # refused before rebuilding it: no recursion
                raise ParameterError(
                    "fault", "an intermittent fault", "a fault (not itself intermittent)"
                )
            inner = fault_from_dict(inner)
        if not isinstance(inner, Fault) or isinstance(inner, Intermittent):
            raise ParameterError("fault", self.fault, "a fault (not itself intermittent)")
        object.__setattr__(self, "fault", inner)
        object.__setattr__(self, "joints", inner.joints)
        object.__setattr__(self, "onset", inner.onset)
        object.__setattr__(self, "rate", inner.rate)
        if (self.windows is None) == (self.period is None):
            raise ParameterError(
                "intermittent", {"windows": self.windows, "period": self.period},
                "either windows or period (with duty), not both",
            )  # fmt: skip
        if self.windows is not None:
            try:
                wins = [(float(a), float(b)) for a, b in self.windows]
            except (TypeError, ValueError):
                raise ParameterError("windows", self.windows, "pairs [t_a, t_b] [s]") from None
            if not wins or any(not (0 <= a < b < math.inf) for a, b in wins):
                raise ParameterError("windows", self.windows, "pairs 0 <= t_a < t_b < inf [s]")
            if self.duty is not None:
                raise ParameterError("duty", self.duty, "unset with windows")
            object.__setattr__(self, "windows", tuple(wins))
        else:
            period = self.period
            if not (
                is_real(period) and math.isfinite(cast(float, period)) and cast(float, period) > 0
            ):
                raise ParameterError("period", period, "a finite number > 0 [s]")
            duty = self.duty
            if not (is_real(duty) and 0 < cast(float, duty) <= 1):
                raise ParameterError("duty", duty, "in (0, 1]")

    @property
    def inner(self) -> Fault:
        """The wrapped fault."""
        return cast(Fault, self.fault)

    @property
    def acts_on_sensor(self) -> bool:
        """Whether the inner fault is a sensor fault."""
        return self.inner.acts_on == "sensor"

    def chi(self, t: float) -> bool:
        """χ(t) (S23)."""
        if self.windows is not None:
            return any(a <= t < b for a, b in cast(tuple[tuple[float, float], ...], self.windows))
        period, duty = cast(float, self.period), cast(float, self.duty)
        return math.fmod(t - self.onset, period) < duty * period

    def active(self, t: float) -> bool:
        """``t >= T_k`` and χ(t)."""
        return t >= self.onset and self.chi(t)

    def omega(self, t: float) -> float:
        """The inner fault's ω(t)."""
        return self.inner.omega(t)

    def check_joints(self, nv: int) -> None:
        """The inner fault's check."""
        self.inner.check_joints(nv)

    def lower(self, mask: Array, limits: Array) -> Array | str:
        """The inner fault's rows with χ's (S23); see :meth:`Fault.lower`.

        Up to :data:`pinftc._kernels.MAX_WINDOWS` windows have a compiled form.
        """
        if type(self) is not Intermittent:
            return f"{type(self).__name__} subclasses Intermittent: it runs on the generic path"
        rows = self.inner.lower(mask, limits)
        if isinstance(rows, str):
            return rows
        if self.windows is None:
            rows[8], rows[9], rows[10] = _kernels.CHI_PERIODIC, self.period, self.duty
            return rows
        windows = cast(tuple[tuple[float, float], ...], self.windows)
        if len(windows) > _kernels.MAX_WINDOWS:
            return f"more than {_kernels.MAX_WINDOWS} intermittent windows have no compiled form"
        rows[8], rows[9] = _kernels.CHI_WINDOWS, len(windows)
        for i, (start, end) in enumerate(windows):
            rows[12 + 2 * i], rows[13 + 2 * i] = start, end
        return rows

    def to_dict(self) -> dict[str, Any]:
        """``kind``, the inner fault's dict and χ's parameters."""
        return {
            "kind": self.kind,
            "fault": self.inner.to_dict(),
            "windows": None if self.windows is None else [list(w) for w in self.windows],
            "period": self.period,
            "duty": self.duty,
        }


FAULT_KINDS: dict[str, type[Fault]] = {
    cls.kind: cls
    for cls in (
        LossOfEffectiveness,
        Bias,
        Drift,
        CustomFault,
        LockInPlace,
        Float,
        HardOver,
        SensorBias,
        FrozenSensor,
        SensorNoise,
        Intermittent,
    )
}
"""Every fault kind by its ``kind`` key (scenario files, ``to_dict``, campaigns)."""


def fault_from_dict(data: Mapping[str, Any]) -> Fault:
    """Rebuild a fault from its ``to_dict()`` form (the inverse of :meth:`Fault.to_dict`).

    Raises:
        ParameterError: ``kind`` is missing or unknown, or a field is invalid. A
            ``custom`` fault (or a bias given as a function) cannot be rebuilt from its
            label alone.
    """
    if not isinstance(data, Mapping) or "kind" not in data:
        raise ParameterError("fault", data, "a mapping with a 'kind' key")
    if nesting_depth(data) > MAX_NESTING:  # counted iteratively, before anything recurses
        raise ParameterError(
            "fault",
            f"a dict nested over {MAX_NESTING} deep",
            f"tables/lists nested at most {MAX_NESTING} deep (a fault needs 4)",
        )
    kind = data["kind"]
    cls = FAULT_KINDS.get(kind) if isinstance(kind, str) else None
    if cls is None:
        raise ParameterError("fault kind", kind, f"one of {', '.join(sorted(FAULT_KINDS))}")
    if cls is CustomFault or (cls is Bias and isinstance(data.get("bias"), str)):
        raise ParameterError(
            "fault", dict(data), "a fault with numeric parameters (a function cannot be rebuilt)"
        )
    kwargs = {k: v for k, v in data.items() if k != "kind"}
    if cls is Intermittent:
        kwargs = {k: v for k, v in kwargs.items() if v is not None}
    try:
        return cls(**kwargs)
    except TypeError as exc:  # unknown or missing keyword
        raise ParameterError(
            f"{kind} fault", dict(data), f"its documented fields ({exc})"
        ) from None


def _kappa_vector(fault: Fault, nv: int) -> Array | None:
    inner = fault.inner if isinstance(fault, Intermittent) else fault
    if isinstance(inner, LossOfEffectiveness):
        return as_joint_vector("kappa", inner.kappa, nv)
    return None


@dataclass(frozen=True)
class FaultModel:
    """Faults resolved against a robot: applies (S23) to commands and (S24) to readings.

    One FaultModel serves one run: it remembers τ(T_k⁻) for lock-in-place and hard-over
    (:meth:`record_command`) and the held readings of frozen sensors (:meth:`measure`).

    Attributes:
        faults: The faults, in list order (later overriding faults win).
        masks: One joint mask per fault (length nv each).
        limits: τ̄ per joint [N m] for hard-over (inf where unknown).
    """

    faults: tuple[Fault, ...]
    masks: tuple[Array, ...] = field(repr=False)
    limits: Array = field(repr=False, default_factory=lambda: np.zeros(0))
    _memory: dict[str, Any] = field(repr=False, default_factory=dict, compare=False)

    @classmethod
    def build(
        cls, robot: RobotModel, faults: Sequence[Fault], limits: Array | None = None
    ) -> FaultModel:
        """Resolve joint names of ``faults`` against ``robot`` and check them.

        Args:
            robot: The plant.
            faults: The faults.
            limits: τ̄ [N m] (the scenario's saturation limits); default the URDF efforts.

        Raises:
            ParameterError: a per-joint parameter has the wrong length, the κ of the
                loss-of-effectiveness faults on one joint sum past 1 (that would reverse the
                actuator, S23), or a hard-over joint has no finite effort limit.
        """
        faults = tuple(faults)
        masks = tuple(f.mask(robot) for f in faults)
        nv = robot.nv
        kappa_sum = np.zeros(nv)
        for f, m in zip(faults, masks, strict=True):  # lengths can only be checked now
            f.check_joints(nv)
            kappa = _kappa_vector(f, nv)
            if kappa is not None:
                kappa_sum = kappa_sum + m * kappa
        if np.any(kappa_sum > 1.0 + 1e-12):
            j = int(np.argmax(kappa_sum))
            raise ParameterError(
                f"kappa on joint {robot.joint_names[j]!r}",
                float(kappa_sum[j]),
                "a sum over its loss-of-effectiveness faults <= 1 (more reverses the "
                "actuator, (S23), docs/method.md)",
            )
        if limits is None:
            limits = robot.effort_limit.copy()
            limits[~(limits > 0)] = np.inf
        limits = np.asarray(limits, dtype=float)
        for f, m in zip(faults, masks, strict=True):
            inner = f.inner if isinstance(f, Intermittent) else f
            if isinstance(inner, HardOver) and not np.all(np.isfinite(limits[m > 0])):
                j = int(np.flatnonzero((m > 0) & ~np.isfinite(limits))[0])
                raise ParameterError(
                    f"hard_over on joint {robot.joint_names[j]!r}",
                    "no effort limit",
                    "a finite limit τ̄ (a URDF effort or the scenario's saturation)",
                )
        return cls(faults, masks, limits)

    @property
    def first_onset(self) -> float:
        """Earliest onset [s] (inf when there is no fault)."""
        return min((f.onset for f in self.faults), default=math.inf)

    @property
    def actuator_faults(self) -> list[tuple[Fault, Array]]:
        """(fault, mask) of the actuator faults."""
        return [(f, m) for f, m in zip(self.faults, self.masks, strict=True) if not _is_sensor(f)]

    @property
    def sensor_faults(self) -> list[tuple[Fault, Array]]:
        """(fault, mask) of the sensor faults."""
        return [(f, m) for f, m in zip(self.faults, self.masks, strict=True) if _is_sensor(f)]

    @property
    def has_sensor_faults(self) -> bool:
        """Whether any fault acts on the measurement."""
        return bool(self.sensor_faults)

    @property
    def needs_commands(self) -> bool:
        """Whether some fault needs τ(T_k⁻) (lock-in-place, hard-over)."""
        return any(isinstance(_inner(f), OverridingFault) for f in self.faults)

    def faulty_joints(self, t_end: float = math.inf) -> Array:
        """Mask of the joints with a fault starting before ``t_end``."""
        out = np.zeros(self.masks[0].shape if self.masks else 0, dtype=bool)
        for f, m in zip(self.faults, self.masks, strict=True):
            if f.onset < t_end:
                out |= m > 0
        return out

    def omega(self, t: float) -> Array:
        """Per-joint ω(t) summed over faults (for plots), length nv."""
        out = np.zeros(self.masks[0].shape) if self.masks else np.zeros(0)
        for f, m in zip(self.faults, self.masks, strict=True):
            out = out + f.omega(t) * m
        return out

    def record_command(self, t: float, tau: Array) -> None:
        """Note the saturated command of a logged sample (for τ(T_k⁻), see module doc)."""
        held = self._memory.setdefault("held", {})
        for i, f in enumerate(self.faults):
            # Outside the fault's activity (before T_k, or between intermittent windows) the
            # command is noted, so each activation holds the last command before it (S23).
            if isinstance(_inner(f), OverridingFault) and (not f.active(t) or i not in held):
                held[i] = np.array(tau, dtype=float)

    def apply(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """τ_a from the (saturated) command τ: additive kinds sum, overriding ones replace (S23)."""
        tau_a = tau
        overriding: list[tuple[int, OverridingFault, Array]] = []
        for i, (f, m) in enumerate(zip(self.faults, self.masks, strict=True)):
            if _is_sensor(f) or not f.active(t):
                continue
            inner = _inner(f)
            if isinstance(inner, OverridingFault):
                overriding.append((i, inner, m))
                continue
            w = f.omega(t)
            if w != 0.0:
                tau_a = tau_a + (w * m) * cast(AdditiveFault, inner).signature(t, q, v, tau)
        if overriding:
            tau_a = np.array(tau_a, dtype=float)
            held_all = self._memory.get("held", {})
            for i, inner, m in overriding:
                held = held_all.get(i, np.asarray(tau, dtype=float))
                on = m > 0
                tau_a[on] = inner.override(held, self.limits)[on]
        return tau_a

    def measure(
        self,
        t: float,
        q: Array,
        v: Array,
        integrate: Callable[[Array, Array], Array],
        difference: Callable[[Array, Array], Array],
        *,
        sample: bool = False,
    ) -> tuple[Array, Array]:
        """(q_m, q̇_m) from the true state (S24).

        Args:
            t: Time [s].
            q: True configuration (length nq).
            v: True velocity (length nv).
            integrate: ``q ⊕ dq`` of the plant (a bias on a continuous joint is a rotation).
            difference: ``q1 ⊖ q0`` of the plant (tangent vector from q0 to q1).
            sample: True at a logged sample: frozen readings are captured and noise is
                drawn there (held over the step's stages).
        """
        if not self.has_sensor_faults:
            return q, v
        memory = self._memory
        dq = np.zeros(v.shape)
        q_m, v_m = q, v
        for i, (f, m) in enumerate(zip(self.faults, self.masks, strict=True)):
            if not _is_sensor(f):
                continue
            inner = _inner(f)
            if isinstance(inner, SensorNoise) and sample:
                rng = memory.setdefault(f"rng{i}", np.random.default_rng(inner.seed))
                memory[f"noise{i}"] = (
                    rng.normal(0.0, 1.0, v.shape) * inner.std,
                    rng.normal(0.0, 1.0, v.shape) * inner.velocity_std,
                )
            if not f.active(t):
                continue
            if isinstance(inner, SensorBias):
                dq = dq + m * np.asarray(inner.bias, dtype=float)
                v_m = v_m + m * np.asarray(inner.velocity_bias, dtype=float)
            elif isinstance(inner, SensorNoise):
                nq_, nv_ = memory.get(f"noise{i}", (np.zeros(v.shape), np.zeros(v.shape)))
                dq = dq + m * nq_
                v_m = v_m + m * nv_
        if np.any(dq != 0.0):
            q_m = integrate(q, dq)
        for i, (f, m) in enumerate(zip(self.faults, self.masks, strict=True)):
            if not isinstance(_inner(f), FrozenSensor):
                continue
            key = f"frozen{i}"
            if not f.active(t):  # between intermittent windows: the next one latches anew
                memory.pop(key, None)
                continue
            if key not in memory and sample:
                memory[key] = (np.array(q_m, dtype=float), np.array(v_m, dtype=float))
            if key in memory:
                q_held, v_held = memory[key]
                on = m > 0
                v_m = np.where(on, v_held, v_m)
                q_m = integrate(q_m, np.where(on, difference(q_m, q_held), 0.0))
        return q_m, v_m

    def to_list(self) -> list[dict[str, Any]]:
        """JSON-serialisable descriptions of every fault."""
        return [f.to_dict() for f in self.faults]


def _inner(fault: Fault) -> Fault:
    return fault.inner if isinstance(fault, Intermittent) else fault


def _is_sensor(fault: Fault) -> bool:
    return _inner(fault).acts_on == "sensor"
