"""Reference trajectories q_d(t), q̇_d(t), q̈_d(t), given analytically (S4).

References are expressed in joint angles/positions (length nv). For joints whose
configuration is not an angle (continuous joints, nq = 2) the simulator maps q_d to a
configuration with ``RobotModel.configuration`` and errors use ``pinocchio.difference``.
"""

from __future__ import annotations

import json
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from pinftc import _kernels
from pinftc._validation import as_float_array, as_joint_vector, check_finite, common_length, is_real
from pinftc.errors import ParameterError

__all__ = [
    "CallableReference",
    "HoldReference",
    "MinimumJerkReference",
    "Reference",
    "SharedPerReference",
    "SinusoidalReference",
    "parameter_key",
]

Array = np.ndarray


class Reference(ABC):
    """A desired joint trajectory, analytic in t."""

    n: int
    """Number of joints."""

    @abstractmethod
    def __call__(self, t: float) -> tuple[Array, Array, Array]:
        """Desired position [rad], velocity [rad/s] and acceleration [rad/s²] at ``t`` [s]."""

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable description."""

    def lower(self) -> tuple[int, Array] | str:
        """The reference's compiled form, or why it has none.

        Returns:
            (reference code, its 4 parameter rows of shape (4, n)) for the stage kernels
            (:data:`pinftc._kernels.REF_SINUSOID`, ...), or a message. A user function, or a
            subclass that replaces the call, has none.
        """
        return f"the reference ({type(self).__name__}) has no compiled form"

    def sample(self, times: ArrayLike) -> tuple[Array, Array, Array]:
        """q_d, q̇_d, q̈_d at every time of ``times`` [s], each of shape (len(times), n).

        The built-in references evaluate their formulas on the whole grid at once (the same
        formulas as calling the reference, equal to it to round-off); others, and
        subclasses that override the call, are called once per time.
        """
        return _sample_by_calls(self, times)


def _sample_by_calls(ref: Reference, times: ArrayLike) -> tuple[Array, Array, Array]:
    """``ref(t)`` at every time, stacked: (len(times), n) each."""
    grid = np.asarray(times, dtype=float).reshape(-1)
    values = [ref(float(t)) for t in grid]
    if not values:
        empty = np.zeros((0, ref.n))
        return empty, empty.copy(), empty.copy()
    q, v, a = (np.stack([np.asarray(row[i], dtype=float) for row in values]) for i in range(3))
    return q, v, a


def _overrides_call(ref: Reference, cls: type) -> bool:
    """Whether ``ref``'s class replaces ``cls.__call__`` (then its formula is not ``cls``'s)."""
    return type(ref).__call__ is not cls.__call__


@dataclass(frozen=True)
class SinusoidalReference(Reference):
    """q_d,i(t) = offset_i + amplitude_i sin(frequency_i t + phase_i).

    The paper's reference ``q_d = [sin 2t, cos 3t]`` is
    ``SinusoidalReference(amplitude=[1, 1], frequency=[2, 3], phase=[0, π/2])``.

    Attributes:
        amplitude: [rad], per joint.
        frequency: Angular frequency [rad/s], per joint.
        phase: [rad], per joint.
        offset: Centre posture [rad], per joint.
    """

    amplitude: ArrayLike
    frequency: ArrayLike
    phase: ArrayLike = 0.0
    offset: ArrayLike = 0.0

    def __post_init__(self) -> None:
        # The joint count is the longest of the arguments; scalars broadcast.
        fields = ("amplitude", "frequency", "phase", "offset")
        n = common_length(**{f: getattr(self, f) for f in fields})
        for name in fields:
            object.__setattr__(self, name, as_joint_vector(name, getattr(self, name), n))
        object.__setattr__(self, "n", n)

    def __call__(self, t: float) -> tuple[Array, Array, Array]:
        """See :meth:`Reference.__call__`."""
        amp = cast(Array, self.amplitude)
        w = cast(Array, self.frequency)
        arg = w * t + cast(Array, self.phase)
        s = np.sin(arg)
        c = np.cos(arg)
        return cast(Array, self.offset) + amp * s, amp * w * c, -amp * w * w * s

    def sample(self, times: ArrayLike) -> tuple[Array, Array, Array]:
        """See :meth:`Reference.sample`."""
        if _overrides_call(self, SinusoidalReference):
            return _sample_by_calls(self, times)
        return self(np.asarray(times, dtype=float).reshape(-1, 1))  # type: ignore[arg-type]

    def lower(self) -> tuple[int, Array] | str:
        """(:data:`pinftc._kernels.REF_SINUSOID`, rows amplitude, frequency, phase, offset)."""
        if _overrides_call(self, SinusoidalReference):
            return f"the reference ({type(self).__name__}) replaces the sinusoid's formula"
        rows = [self.amplitude, self.frequency, self.phase, self.offset]
        return _kernels.REF_SINUSOID, np.array(rows, dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Reference.to_dict`."""
        return {
            "kind": "sinusoid",
            "amplitude": np.asarray(self.amplitude).tolist(),
            "frequency": np.asarray(self.frequency).tolist(),
            "phase": np.asarray(self.phase).tolist(),
            "offset": np.asarray(self.offset).tolist(),
        }


@dataclass(frozen=True)
class MinimumJerkReference(Reference):
    """Minimum-jerk point-to-point motion from ``start`` to ``goal``.

    q_d = start + (goal − start) p(τ), τ = (t − t_start)/duration clipped to [0, 1],
    p(τ) = 10τ³ − 15τ⁴ + 6τ⁵: zero velocity and acceleration at both ends.

    Attributes:
        start: Initial posture [rad].
        goal: Final posture [rad].
        duration: Motion time [s] (> 0).
        t_start: Start time [s].
    """

    start: ArrayLike
    goal: ArrayLike
    duration: float
    t_start: float = 0.0

    def __post_init__(self) -> None:
        start = np.atleast_1d(as_float_array("start", self.start))
        n = start.size
        object.__setattr__(self, "start", as_joint_vector("start", start, n))
        object.__setattr__(self, "goal", as_joint_vector("goal", self.goal, n))
        if not (is_real(self.duration) and np.isfinite(self.duration) and self.duration > 0):
            raise ParameterError("duration", self.duration, "a finite number > 0 [s]")
        check_finite("t_start", self.t_start)
        # Plain floats (a NumPy scalar has the same value): to_dict() stays JSON.
        object.__setattr__(self, "duration", float(self.duration))
        object.__setattr__(self, "t_start", float(self.t_start))
        object.__setattr__(self, "n", n)

    def __call__(self, t: float) -> tuple[Array, Array, Array]:
        """See :meth:`Reference.__call__`."""
        tau = min(max((t - self.t_start) / self.duration, 0.0), 1.0)
        p = tau**3 * (10 - 15 * tau + 6 * tau**2)
        inside = 0.0 < tau < 1.0
        dp = 30 * tau**2 * (1 - tau) ** 2 / self.duration if inside else 0.0
        ddp = 60 * tau * (1 - tau) * (1 - 2 * tau) / self.duration**2 if inside else 0.0
        start = cast(Array, self.start)
        delta = cast(Array, self.goal) - start
        return start + delta * p, delta * dp, delta * ddp

    def sample(self, times: ArrayLike) -> tuple[Array, Array, Array]:
        """See :meth:`Reference.sample`."""
        if _overrides_call(self, MinimumJerkReference):
            return _sample_by_calls(self, times)
        grid = np.asarray(times, dtype=float).reshape(-1, 1)
        tau = np.clip((grid - self.t_start) / self.duration, 0.0, 1.0)
        p = tau**3 * (10 - 15 * tau + 6 * tau**2)
        inside = (tau > 0.0) & (tau < 1.0)
        dp = np.where(inside, 30 * tau**2 * (1 - tau) ** 2 / self.duration, 0.0)
        ddp = np.where(inside, 60 * tau * (1 - tau) * (1 - 2 * tau) / self.duration**2, 0.0)
        start = cast(Array, self.start)
        delta = cast(Array, self.goal) - start
        return start + delta * p, delta * dp, delta * ddp

    def lower(self) -> tuple[int, Array] | str:
        """(:data:`pinftc._kernels.REF_MINIMUM_JERK`, rows start, goal, duration, t_start)."""
        if _overrides_call(self, MinimumJerkReference):
            return f"the reference ({type(self).__name__}) replaces the minimum-jerk formula"
        n = self.n
        rows = [self.start, self.goal, np.full(n, self.duration), np.full(n, self.t_start)]
        return _kernels.REF_MINIMUM_JERK, np.array(rows, dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Reference.to_dict`."""
        return {
            "kind": "min_jerk",
            "start": np.asarray(self.start).tolist(),
            "goal": np.asarray(self.goal).tolist(),
            "duration": self.duration,
            "t_start": self.t_start,
        }


@dataclass(frozen=True)
class HoldReference(Reference):
    """No trajectory to track: q_d ≡ ``position``, q̇_d = q̈_d = 0.

    ``Scenario(reference=None)`` holds the initial angles q0, so the errors e1, e2 of a run
    with :class:`~pinftc.controllers.open_loop.ZeroTorque` or
    :class:`~pinftc.controllers.open_loop.OpenLoop` are the displacement and velocity from
    the start.

    Attributes:
        position: The held joint angles [rad], per joint.
    """

    position: ArrayLike

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", np.asarray(self.position, dtype=float).reshape(-1))

    @property
    def n(self) -> int:  # type: ignore[override]  # derived, not a field
        """Number of joints."""
        return int(np.asarray(self.position).size)

    def __call__(self, t: float) -> tuple[Array, Array, Array]:
        """See :meth:`Reference.__call__`."""
        zero = np.zeros(self.n)
        return np.array(self.position, dtype=float), zero, zero.copy()

    def sample(self, times: ArrayLike) -> tuple[Array, Array, Array]:
        """See :meth:`Reference.sample`."""
        if _overrides_call(self, HoldReference):
            return _sample_by_calls(self, times)
        count = np.asarray(times, dtype=float).size
        zero = np.zeros((count, self.n))
        return np.tile(np.asarray(self.position, dtype=float), (count, 1)), zero, zero.copy()

    def lower(self) -> tuple[int, Array] | str:
        """A zero-amplitude sinusoid about the held angles (:data:`pinftc._kernels.REF_SINUSOID`).

        q_d = offset + 0 sin(...) = offset and q̇_d = q̈_d = 0 exactly (to the sign of zero),
        as the call gives.
        """
        if _overrides_call(self, HoldReference):
            return f"the reference ({type(self).__name__}) replaces the hold's formula"
        zero = np.zeros(self.n)
        rows = [zero, zero, zero, np.broadcast_to(self.position, (self.n,))]
        return _kernels.REF_SINUSOID, np.array(rows, dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Reference.to_dict`."""
        return {"kind": "hold", "position": np.asarray(self.position).tolist()}


@dataclass(frozen=True)
class CallableReference(Reference):
    """A user function ``f(t) -> (q_d, q̇_d, q̈_d)``.

    Attributes:
        function: The user function.
        n: Number of joints.
        label: Name shown in reports (e.g. its import path).
    """

    function: Callable[[float], tuple[Array, Array, Array]]
    n: int
    label: str = "callable"

    def __call__(self, t: float) -> tuple[Array, Array, Array]:
        """See :meth:`Reference.__call__`."""
        qd, vd, ad = self.function(t)
        return (
            np.asarray(qd, dtype=float),
            np.asarray(vd, dtype=float),
            np.asarray(ad, dtype=float),
        )

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Reference.to_dict`."""
        return {"kind": "callable", "function": self.label, "n": self.n}


def parameter_key(ref: Reference) -> str | None:
    """A string equal for two references exactly when they are the same trajectory.

    Defined for the built-in analytic references (their type and every parameter, floats
    exact); None for the others, such as a callable, whose description names only its label.
    Used to compute what depends only on the reference once for many runs.
    """
    if type(ref) not in (SinusoidalReference, MinimumJerkReference, HoldReference):
        return None
    try:
        return json.dumps([type(ref).__name__, ref.to_dict()], sort_keys=True, allow_nan=True)
    except (TypeError, ValueError):  # a value JSON cannot write: not shared, still correct
        return None


class SharedPerReference:
    """Values that depend only on a reference and an arm, computed once for many runs.

    An entry is found by the reference's :func:`parameter_key`, a further key of the
    caller's, and the model's equality (``pinocchio.Model.__eq__``); for a reference
    without a key the value is computed every time. Keep one for a batch of runs, not for
    longer: entries hold their values for the instance's life.
    """

    def __init__(self) -> None:
        self._entries: list[tuple[str, Any, Any, Any]] = []

    def get(self, reference: Any, model: Any, key: Any, compute: Callable[[], Any]) -> Any:
        """The value for (``reference``, ``model``, ``key``), from ``compute()`` the first time."""
        ref_key = parameter_key(reference)
        if ref_key is None:
            return compute()
        for entry_ref, entry_key, entry_model, value in self._entries:
            if entry_ref == ref_key and entry_key == key and entry_model == model:
                return value
        value = compute()
        self._entries.append((ref_key, key, model, value))
        return value
