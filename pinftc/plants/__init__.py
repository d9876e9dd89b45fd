"""The simulated arm (the plant) behind one small interface, for sampled-mode runs.

A :class:`Plant` holds the arm's state (q, q̇) and advances it over one integration step h
while the controller's command is held (zero-order hold, sampled mode). The scenario's
actuator faults (S2, S3), disturbance τ_d and friction F(q̇) (S1) act on that held command
at every integrator stage time: they are computed by :meth:`PlantInputs.torques`, for every
plant and for :func:`pinftc.simulate`'s continuous mode too.

Two plants ship:

* :class:`PinocchioPlant` (``"pinocchio"``, the default): ``pinocchio.aba`` on the
  scenario's robot, integrated with the scenario's Butcher tableau;
* :class:`pinftc.plants.mujoco.MuJoCoPlant` (``"mujoco"``, extra ``pinftc[mujoco]``):
  MuJoCo's own integrator on a MuJoCo model of the same arm, with optional joint
  damping, armature, dry friction and contacts the controller's model does not have.

:func:`pinftc.simulate` takes ``plant="mujoco"`` or a :class:`Plant` instance;
:func:`pinftc.plants.sampled.run_sampled` drives any plant.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, ClassVar, cast

import numpy as np
import pinocchio as pin

from pinftc.errors import ParameterError
from pinftc.integrators import get_integrator, stage_sum

if TYPE_CHECKING:
    from pinftc.disturbance import Disturbance
    from pinftc.scenario import Scenario

__all__ = ["PLANT_NAMES", "PinocchioPlant", "Plant", "PlantInputs", "make_plant"]

Array = np.ndarray

PLANT_NAMES: tuple[str, ...] = ("mujoco", "pinocchio")
"""Names :func:`make_plant` (and ``simulate(..., plant=...)``) accept."""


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
            lowered = lower_plant(self.fault_model, self.disturbance, self.friction, n)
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


class PinocchioPlant(Plant):
    """pinftc's own plant: q̈ = ABA(q, q̇, τ_a + τ_d − F(q̇)) with the scenario's integrator.

    :func:`pinftc.simulate` runs sampled mode on it, and its continuous mode evaluates the
    same :meth:`dynamics`.

    Args:
        compiled: Compute the plant inputs with their kernel where they have one
            (:class:`PlantInputs`); False uses the Python objects (``simulate``'s flag).
    """

    name: ClassVar[str] = "pinocchio"

    def __init__(self, *, compiled: bool = True) -> None:
        self.compiled = compiled

    def bind(self, scenario: Scenario, inputs: PlantInputs | None = None) -> None:
        """Bind to the scenario's robot, step, Butcher tableau and inputs (no state)."""
        robot = scenario.robot
        self._model = robot.model
        self._data = robot.model.createData()
        self._euclidean = robot.is_euclidean
        self._tableau = get_integrator(scenario.integrator)
        self._h = float(scenario.step)
        self.inputs = PlantInputs(scenario, compiled=self.compiled) if inputs is None else inputs

    def start(
        self, scenario: Scenario, q: Array, v: Array, *, inputs: PlantInputs | None = None
    ) -> None:
        """Bind to the scenario (:meth:`bind`) and set the state."""
        self.bind(scenario, inputs)
        self._q = np.array(q, dtype=float)
        self._v = np.array(v, dtype=float)
        self._first: Array | None = None

    @property
    def q(self) -> Array:
        """Configuration (length nq)."""
        return self._q

    @property
    def v(self) -> Array:
        """Joint velocities [rad/s]."""
        return self._v

    def dynamics(self, t: float, q: Array, v: Array, tau: Array) -> tuple[Array, Array]:
        """(q̈ [rad/s²], τ_a [N m]) at any state (q, q̇) and time t under command τ (S1, S2)."""
        tau_a, total = self.inputs.torques(t, q, v, tau)
        # WORLD: the convention of the compiled engine (abaInParallel), for equal numbers.
        acc = pin.aba(self._model, self._data, q, v, total, pin.Convention.WORLD)
        return np.array(acc), tau_a  # a copy: the next call overwrites the data's

    def _integrate(self, q: Array, dq: Array) -> Array:
        return q + dq if self._euclidean else np.array(pin.integrate(self._model, q, dq))

    def accelerate(self, t: float, tau: Array) -> tuple[Array, Array]:
        """(q̈, τ_a) at the current state; kept as the first stage of :meth:`advance`."""
        acc, tau_a = self.dynamics(t, self._q, self._v, tau)
        self._first = acc
        return acc, tau_a

    def advance(self, t: float, tau: Array) -> None:
        """One explicit Runge-Kutta step of the scenario's tableau, inputs at stage times."""
        if self._first is None:
            raise ParameterError("plant call order", "advance", "accelerate() first at time t")
        tab, h, nv = self._tableau, self._h, self._v.size
        derivs = [np.concatenate((self._v, self._first))]
        for i in range(1, tab.stages):
            inc = stage_sum(tab.a[i], derivs, i)
            qs = self._integrate(self._q, h * inc[:nv])
            vs = self._v + h * inc[nv:]
            acc, _ = self.dynamics(t + tab.c[i] * h, qs, vs, tau)
            derivs.append(np.concatenate((vs, acc)))
        inc = stage_sum(tab.b, derivs, tab.stages)
        self._q = self._integrate(self._q, h * inc[:nv])
        self._v = self._v + h * inc[nv:]
        self._first = None


def make_plant(plant: str | Plant, **options: Any) -> Plant:
    """A plant by name (options go to its constructor), or ``plant`` itself.

    Raises:
        ParameterError: unknown name, or options given with an instance.
        ModelError: ``"mujoco"`` without the ``mujoco`` package (with the install hint).
    """
    if isinstance(plant, Plant):
        if options:
            raise ParameterError("plant_options", options, "empty when a Plant instance is given")
        return plant
    if plant == "pinocchio":
        if options:
            raise ParameterError("plant_options", options, "empty for the Pinocchio plant")
        return PinocchioPlant()
    if plant == "mujoco":
        from pinftc.plants.mujoco import MuJoCoPlant  # lazy: optional extra

        return MuJoCoPlant(**options)
    raise ParameterError("plant", plant, f"one of {', '.join(PLANT_NAMES)} or a Plant instance")
