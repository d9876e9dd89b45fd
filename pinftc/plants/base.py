"""The plant interface: :class:`Plant`, and :class:`PlantInputs`, the torques reaching it.

Below every plant (:class:`pinftc.plants.PinocchioPlant`,
:class:`pinftc.plants.mujoco.MuJoCoPlant`) and the sampled loop that drives them
(:mod:`pinftc.plants.sampled`); :mod:`pinftc.plants` re-exports both names and picks a
plant by name (:func:`pinftc.plants.make_plant`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar, cast

import numpy as np

if TYPE_CHECKING:
    from pinftc.disturbance import Disturbance
    from pinftc.scenario import Scenario

__all__ = ["Plant", "PlantInputs"]

Array = np.ndarray


class PlantInputs:
    """What reaches the joints from a held command τ: faults, disturbance, friction (S1, S2).

    The one statement of the plant's input for every plant and both modes: with numba on
    and every part compiled (loss of effectiveness and constant bias faults, sinusoidal or
    no disturbance, friction) one kernel (:func:`pinftc._kernels.plant_torques`) does it;
    otherwise the objects do, with the same arithmetic in the same order.

    Args:
        scenario: The run; its faults, disturbance and friction are used.
        compiled: Use the kernel where the inputs have a compiled form (False: the objects).

    Attributes:
        fault_model: The run's faults; a run's loop records the held commands into it
            (τ(T_k⁻) of lock-in-place and hard-over faults, S23) and reads its sensor
            faults (S24).
    """

    def __init__(self, scenario: Scenario, *, compiled: bool = True) -> None:
        from pinftc import _kernels  # lazy: the engine imports the controllers
        from pinftc.engine import lower_plant

        self.fault_model = scenario.fault_model()
        self.has_faults = bool(self.fault_model.faults)
        self.disturbance = cast("Disturbance", scenario.disturbance)
        friction = scenario.friction
        self.friction = None if friction is None or friction.is_zero else friction
        rows = None
        if compiled and _kernels.NUMBA_ENABLED:
            n = scenario.robot.nv
            lowered = lower_plant(
                self.fault_model, self.disturbance, self.friction, n, overriding=False
            )
            rows = None if isinstance(lowered, str) else lowered
        self._rows = rows
        self._kernel = _kernels.plant_torques

    def torques(self, t: float, q: Array, v: Array, tau: Array) -> tuple[Array, Array]:
        """(τ_a, τ_a + τ_d − F(q̇)) for command τ at time t [s] (S1, S2) [N m].

        τ_a is the faulty actuators' torque, the second the joint torque in total.
        """
        if self._rows is not None:
            out = np.empty((2, tau.shape[0]))
            self._kernel(t, tau, v, self._rows, out)
            return out[0], out[1]
        tau_a = self.fault_model.apply(t, q, v, tau) if self.has_faults else tau
        total = tau_a + self.disturbance(t, q, v)
        if self.friction is not None:
            total = total - self.friction(v)
        return tau_a, np.asarray(total, dtype=float)


class Plant(ABC):
    """A simulated arm stepped by a sampled-mode run.

    The run calls :meth:`start` once, then for every step k (t = k h): :meth:`accelerate`
    (the state's q̈ and τ_a under the held command, for the log) followed by
    :meth:`advance` with the same (t, τ), which moves the state to t + h. The final sample
    is one more :meth:`accelerate`.

    Attributes:
        name: Registry name (``"pinocchio"``, ``"mujoco"``).
    """

    name: ClassVar[str]

    @abstractmethod
    def start(
        self, scenario: Scenario, q: Array, v: Array, *, inputs: PlantInputs | None = None
    ) -> None:
        """Bind to a scenario (robot, step, integrator, inputs) and set the state.

        Args:
            scenario: The run.
            q: Initial configuration (length nq, Pinocchio's convention).
            v: Initial joint velocities [rad/s] (length nv).
            inputs: The run's plant inputs, shared with the loop that records the held
                commands into their fault model (None: made from the scenario).

        Raises:
            ParameterError: the plant cannot simulate this scenario (says why).
        """

    @property
    @abstractmethod
    def q(self) -> Array:
        """Configuration (length nq, Pinocchio's convention)."""

    @property
    @abstractmethod
    def v(self) -> Array:
        """Joint velocities [rad/s] (length nv)."""

    @abstractmethod
    def accelerate(self, t: float, tau: Array) -> tuple[Array, Array]:
        """(q̈ [rad/s²], τ_a [N m]) at the current state and time t under command τ."""

    @abstractmethod
    def advance(self, t: float, tau: Array) -> None:
        """Move the state from t to t + h with τ held (after :meth:`accelerate` at t)."""

    def describe(self) -> dict[str, Any]:
        """What the plant is and every way it differs from the scenario's model (reports)."""
        return {"name": self.name}

    def finish(self) -> None:  # noqa: B027 (optional hook)
        """Release what :meth:`start` acquired (called when the run ends, also on errors)."""
