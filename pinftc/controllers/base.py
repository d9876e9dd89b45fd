"""The controller interface every pinftc controller implements.

A controller is a pure function of its inputs and of an explicit internal state ``z``
(the AFTSMC's u_sw and ρ̂, the super-twisting integral w). It never mutates Python
attributes while evaluating: the simulator integrates ``z`` with the plant (continuous
mode) or advances it by forward Euler at each control period (sampled mode).

One evaluation is two calls, because the sliding manifolds of S9 need the joint
acceleration, which only exists once the torque has been applied:

1. ``tau, aux = controller.torque(t, q, v, e1, e2, a_d, z)``: commanded torque, plus
   intermediate terms ``aux`` (opaque, computed fresh each call);
2. ``z_dot = controller.state_derivative(aux, de2, z)`` with ``de2 = q̈ − q̈_d``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass, fields
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin

from pinftc._validation import as_finite_array, as_joint_vector, check_range, is_real
from pinftc.errors import GainError, ParameterError
from pinftc.robot import RobotModel

__all__ = ["Controller", "Gains", "SearchRange", "gain_array", "sig"]

Array = np.ndarray
Vector = float | tuple[float, ...] | list[float] | Array
"""A gain given per joint, or one value for every joint."""


def gain_array(name: str, value: Any) -> Array:
    """A gain as an at-least-1-D float array, for range checks in ``__post_init__``.

    Raises:
        GainError: ``value`` is not a number or sequence of numbers (True/False are not
            gains), or not finite.
    """
    items = value if isinstance(value, (list, tuple)) else [value]
    if any(isinstance(v, (bool, np.bool_)) for v in items) or (
        isinstance(value, np.ndarray) and value.dtype == bool
    ):
        raise GainError(name, value, "a number or a sequence of numbers, not a bool")
    return as_finite_array(name, value, GainError)


def sig(x: Array, p: Array | float) -> Array:
    """sig^p(x) = sign(x)|x|^p (element-wise; sign(0) = 0), in NumPy.

    The compiled :func:`pinftc._kernels.sig` computes the same but through numba's ``pow``,
    which can differ from NumPy's by one ulp.
    """
    return np.sign(x) * np.abs(x) ** p


@dataclass(frozen=True)
class SearchRange:
    """The interval :func:`pinftc.tuning.tune` searches one scalar gain over.

    Attributes:
        low: Smallest value tried (> 0 when ``log``).
        high: Largest value tried (> ``low``).
        log: Sample log-uniformly (gains whose useful values span decades).
    """

    low: float
    high: float
    log: bool = True

    def __post_init__(self) -> None:
        ok = all(is_real(x) and np.isfinite(x) for x in (self.low, self.high))
        if not ok or not self.low < self.high or (self.log and self.low <= 0.0):
            expected = "0 < low < high" if self.log else "low < high, both finite"
            raise GainError("search range", (self.low, self.high), expected)


@dataclass(frozen=True)
class Gains:
    """Base of every controller's gain set: validated at construction, JSON-describable."""

    search_space: ClassVar[dict[str, SearchRange]] = {}
    """Gains :func:`pinftc.tuning.tune` searches (scalars, broadcast to every joint); the
    others keep the starting gain set's values."""

    def to_dict(self) -> dict[str, Any]:
        """Gains as plain lists/floats."""
        out: dict[str, Any] = {}
        for key, value in asdict(self).items():
            out[key] = np.asarray(value).tolist() if not isinstance(value, (str, bool)) else value
        return out

    def _check_interval(
        self,
        *names: str,
        low: float | None = None,
        high: float | None = None,
        low_open: bool = True,
        high_open: bool = True,
    ) -> list[Array]:
        """Check every element of each named gain lies in the interval (for ``__post_init__``).

        Returns:
            The gains as arrays (:func:`gain_array`), in the order named.

        Raises:
            GainError: a gain is not numeric, not finite, or outside the interval (stated).
        """
        arrays = []
        for name in names:
            arr = gain_array(name, getattr(self, name))
            check_range(
                name,
                arr,
                low=low,
                high=high,
                low_open=low_open,
                high_open=high_open,
                error=GainError,
            )
            arrays.append(arr)
        return arrays

    @classmethod
    def field_names(cls) -> list[str]:
        """Names of the gains."""
        return [f.name for f in fields(cls)]


class Controller(ABC):
    """Abstract base of joint-space tracking controllers on a nominal model.

    Subclasses set :attr:`name`, :attr:`label`, and implement :meth:`torque`; those with
    internal states override :attr:`n_states`, :meth:`initial_state`,
    :meth:`state_derivative` and :attr:`state_layout`.

    Attributes:
        nominal: The model the controller believes in (never the plant).
        gains: The controller's validated gains.
    """

    name: ClassVar[str]
    """Registry key (``"aftsmc"``)."""
    label: ClassVar[str]
    """Human-readable name for reports."""
    gains_type: ClassVar[type[Gains]] = Gains
    """The gains dataclass this controller takes."""
    internal_names: ClassVar[tuple[str, ...]] = ()
    """Names of the diagnostics :meth:`internals` returns (e.g. ``("sigma", "s")``)."""
    reconstruction: ClassVar[bool] = False
    """True for controllers reconstructed from an incomplete description (Interpretation 8)."""

    def __init__(self, nominal: RobotModel, gains: Gains) -> None:
        if not isinstance(nominal, RobotModel):
            raise ParameterError(
                "nominal", nominal, "a RobotModel, the controller's model (pinftc.load_robot)"
            )
        self.nominal = nominal
        self.gains = gains
        self._data = nominal.model.createData()  # Pinocchio workspace, not controller state

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.nominal.nv

    @property
    def n_states(self) -> int:
        """Dimension of the internal state z (0 for static laws)."""
        return 0

    @property
    def state_layout(self) -> dict[str, slice]:
        """Named blocks of z, e.g. ``{"u_sw": slice(0, n), "rho_hat": slice(n, n + 1)}``."""
        return {}

    def initial_state(self) -> Array:
        """z(0)."""
        return np.zeros(self.n_states)

    @abstractmethod
    def torque(
        self, t: float, q: Array, v: Array, e1: Array, e2: Array, a_d: Array, z: Array
    ) -> tuple[Array, Any]:
        """Commanded joint torque.

        Args:
            t: Time [s].
            q: Measured configuration (length nq).
            v: Measured velocity [rad/s] (length nv).
            e1: Position error q ⊖ q_d [rad] (S4).
            e2: Velocity error q̇ − q̇_d [rad/s] (S4).
            a_d: Desired acceleration q̈_d [rad/s²].
            z: Internal state (length :attr:`n_states`).

        Returns:
            (τ [N m], aux) where ``aux`` feeds :meth:`state_derivative` and :meth:`internals`.
        """

    def state_derivative(self, aux: Any, de2: Array, z: Array) -> Array:
        """ż given the acceleration error ``de2 = q̈ − q̈_d`` [rad/s²]."""
        return np.zeros(0)

    @property
    def saturation_aware(self) -> bool:
        """True when :meth:`saturation_feedback` can change ż (anti-windup, S27).

        Such runs take the simulator's generic path.
        """
        return False

    def saturation_feedback(
        self, zdot: Array, aux: Any, de2: Array, z: Array, tau: Array, clipped: Array
    ) -> Array:
        """ż corrected for the joints whose command was clipped (anti-windup); default ż.

        Called by the simulator only when some joint is clipped, so a controller without
        clipping runs exactly as without this hook.

        Args:
            zdot: ż from :meth:`state_derivative`.
            aux: As for :meth:`state_derivative`.
            de2: q̈ − q̈_d [rad/s²].
            z: Internal state.
            tau: The raw (unclipped) command [N m].
            clipped: Per joint, whether the command was clipped.
        """
        return zdot

    def internals(self, aux: Any, de2: Array, z: Array) -> dict[str, Array]:
        """Diagnostics named by :attr:`internal_names` (each length n)."""
        return {}

    def lower(self) -> tuple[int, Array] | str:
        """The law's compiled form, or why it has none.

        Returns:
            (law code, parameter rows of shape (r, n)) for the simulator's stage kernels
            (:data:`pinftc._kernels.LAWS`, :data:`pinftc._kernels.LAW_ROWS`), or a message
            saying why the run takes the generic path. The built-in laws give theirs;
            any other controller, a subclass of a built-in included (its overrides are
            not the kernels'), runs on the generic path.
        """
        return f"the controller ({type(self).__name__}) has no compiled form"

    def _not_exactly(self, owner: type) -> str | None:
        """Why a subclass of ``owner`` is not lowered as ``owner``, else None."""
        if type(self) is owner:
            return None
        return (
            f"the controller ({type(self).__name__}) subclasses {owner.__name__}: "
            "its overrides run on the generic path"
        )

    def describe(self) -> dict[str, Any]:
        """Name, label, gains and whether it is a reconstruction (for reports)."""
        return {
            "name": self.name,
            "label": self.label,
            "reconstruction": self.reconstruction,
            "gains": self.gains.to_dict(),
        }

    def _gain_vector(self, name: str) -> Array:
        """Gain ``name`` broadcast to one value per joint.

        Raises:
            GainError: it does not have one entry per joint (or a single one).
        """
        return as_joint_vector(name, getattr(self.gains, name), self.n, GainError)

    def _rnea(self, q: Array, v: Array, a_cmd: Array) -> Array:
        """Nominal inverse dynamics M̂ a + Ĉq̇ + Ĝ: one RNEA, no CRBA, no inverse."""
        return pin.rnea(self.nominal.model, self._data, q, v, a_cmd)
