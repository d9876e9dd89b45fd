"""The simulated arm (the plant) behind one small interface, for sampled-mode runs.

A :class:`Plant` holds the arm's state (q, q̇) and advances it over one integration step h
while the controller's command is held (zero-order hold, sampled mode). The scenario's
actuator faults (S2, S3), disturbance τ_d and friction F(q̇) (S1) act on that held command
at every integrator stage time: they are computed by :class:`PlantInputs`, the same
objects :func:`pinftc.simulate` uses for its own plant.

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

    Args:
        scenario: The run; its faults, disturbance and friction are used.
    """

    def __init__(self, scenario: Scenario) -> None:
        self.fault_model = scenario.fault_model()
        self.has_faults = bool(self.fault_model.faults)
        self.disturbance = cast("Disturbance", scenario.disturbance)
        friction = scenario.friction
        self.friction = None if friction is None or friction.is_zero else friction

    def actuator(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """τ_a: the faulty actuators' torque for command τ at time t [s] (S2) [N m]."""
        return self.fault_model.apply(t, q, v, tau) if self.has_faults else tau

    def external(self, t: float, q: Array, v: Array) -> Array:
        """τ_d − F(q̇): the joint torque that does not come from the actuators (S1) [N m]."""
        out = self.disturbance(t, q, v)
        if self.friction is not None:
            out = out - self.friction(v)
        return np.asarray(out, dtype=float)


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
    def start(self, scenario: Scenario, q: Array, v: Array) -> None:
        """Bind to a scenario (robot, step, integrator, inputs) and set the state.

        Args:
            scenario: The run.
            q: Initial configuration (length nq, Pinocchio's convention).
            v: Initial joint velocities [rad/s] (length nv).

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

    It is the plant :func:`pinftc.simulate` uses by default (there on its own faster
    code); through this interface it gives the same samples to round-off.
    """

    name: ClassVar[str] = "pinocchio"

    def start(self, scenario: Scenario, q: Array, v: Array) -> None:
        """Bind to the scenario's robot, step and Butcher tableau."""
        robot = scenario.robot
        self._model = robot.model
        self._data = robot.model.createData()
        self._euclidean = robot.is_euclidean
        self._tableau = get_integrator(scenario.integrator)
        self._h = float(scenario.step)
        self._inputs = PlantInputs(scenario)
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

    def _acceleration(self, t: float, q: Array, v: Array, tau: Array) -> tuple[Array, Array]:
        tau_a = self._inputs.actuator(t, q, v, tau)
        total = tau_a + self._inputs.external(t, q, v)
        # WORLD: the convention of simulate()'s own plant (and of abaInParallel).
        acc = pin.aba(self._model, self._data, q, v, total, pin.Convention.WORLD)
        return np.array(acc), tau_a

    def _integrate(self, q: Array, dq: Array) -> Array:
        return q + dq if self._euclidean else np.array(pin.integrate(self._model, q, dq))

    def accelerate(self, t: float, tau: Array) -> tuple[Array, Array]:
        """(q̈, τ_a) at the current state; kept as the first stage of :meth:`advance`."""
        acc, tau_a = self._acceleration(t, self._q, self._v, tau)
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
            acc, _ = self._acceleration(t + tab.c[i] * h, qs, vs, tau)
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
