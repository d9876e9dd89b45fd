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

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pinocchio as pin

from pinftc.errors import ParameterError
from pinftc.integrators import get_integrator, stage_sum
from pinftc.plants.base import Plant, PlantInputs

if TYPE_CHECKING:
    from pinftc.scenario import Scenario

__all__ = [
    "PLANT_NAMES",
    "PLANT_OPTIONS",
    "PinocchioPlant",
    "Plant",
    "PlantChoice",
    "PlantInputs",
    "make_plant",
]

Array = np.ndarray

PLANT_NAMES: tuple[str, ...] = ("mujoco", "pinocchio")
"""Names :func:`make_plant` (and ``simulate(..., plant=...)``) accept."""

PLANT_OPTIONS: tuple[str, ...] = (
    "armature",
    "damping",
    "frictionloss",
    "joint_limits",
    "keep_mujoco_physics",
)
"""The :class:`~pinftc.plants.mujoco.MuJoCoOptions` a scenario file's ``[plant]`` (and a
campaign's ``plant.<option>`` axis) may set: data only. ``contacts`` (meshes read from the
arm's package dirs) and ``directory`` (a folder written) are for code to choose."""


@dataclass(frozen=True)
class PlantChoice:
    """Which plant simulates the arm, as data: a scenario file's ``[plant]`` table.

    Attributes:
        kind: ``"pinocchio"`` (pinftc's own plant, the default) or ``"mujoco"``.
        options: :class:`~pinftc.plants.mujoco.MuJoCoOptions` keywords of
            :data:`PLANT_OPTIONS` (MuJoCo only): ``damping`` [N m s/rad], ``armature``
            [kg m²], ``frictionloss`` [N m] (each ``"model"``, one value or one per joint),
            ``joint_limits`` and ``keep_mujoco_physics`` (booleans).

    Raises:
        ParameterError: an unknown kind or option, options for the Pinocchio plant, or
            an option value :class:`~pinftc.plants.mujoco.MuJoCoOptions` refuses.
    """

    kind: str = "pinocchio"
    options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or self.kind not in PLANT_NAMES:
            raise ParameterError("plant.kind", self.kind, f"one of {', '.join(PLANT_NAMES)}")
        if not isinstance(self.options, Mapping):
            raise ParameterError("plant options", self.options, "a table of MuJoCo options")
        options = dict(self.options)
        for key in options:
            if key not in PLANT_OPTIONS:
                raise ParameterError(
                    f"plant.{key}", options[key], f"one of the options {', '.join(PLANT_OPTIONS)}"
                )
        if options and self.kind != "mujoco":
            raise ParameterError(
                "plant options", options, f"empty for the {self.kind} plant (MuJoCo options)"
            )
        if options:
            from pinftc.plants.mujoco import MuJoCoOptions  # no mujoco import: checks only

            MuJoCoOptions(**options)
        object.__setattr__(self, "options", options)

    @property
    def is_default(self) -> bool:
        """True for pinftc's own plant."""
        return self.kind == "pinocchio"

    def check(self, scenario: Scenario) -> None:
        """Raise ParameterError when this plant cannot run ``scenario``.

        The MuJoCo plant runs sampled mode only, with MuJoCo's ``euler`` or ``rk4``.
        """
        if self.is_default:
            return
        from pinftc.scenario import SampledMode

        if not isinstance(scenario.mode, SampledMode):
            raise ParameterError(
                "plant",
                self.kind,
                "pinocchio for a scenario in continuous mode (MuJoCo runs sampled mode only: "
                '[mode] kind = "sampled")',
            )
        if scenario.integrator not in ("euler", "rk4"):
            raise ParameterError(
                "plant",
                self.kind,
                f"pinocchio for a scenario with integrator {scenario.integrator!r} (MuJoCo has "
                '"euler" and "rk4" only)',
            )

    def make(self) -> Plant:
        """A new plant of this choice (:func:`make_plant`)."""
        return make_plant(self.kind, **self.options)

    def to_dict(self) -> dict[str, Any]:
        """``{"kind": ..., <option>: value, ...}``, as the ``[plant]`` table writes it."""
        return {"kind": self.kind, **{k: _plain(v) for k, v in sorted(self.options.items())}}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None) -> PlantChoice:
        """Inverse of :meth:`to_dict`; None is the default plant.

        Raises:
            ParameterError: not a table, or what the constructor refuses.
        """
        if data is None:
            return cls()
        if not isinstance(data, Mapping):
            raise ParameterError("plant", data, "a table with kind and MuJoCo options")
        return cls(data.get("kind", "pinocchio"), {k: v for k, v in data.items() if k != "kind"})


def _plain(value: Any) -> Any:
    """JSON form of an option value (arrays as lists)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return list(value)
    return value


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


def make_plant(plant: str | Plant | PlantChoice, **options: Any) -> Plant:
    """A plant by name (options go to its constructor), by choice, or ``plant`` itself.

    Raises:
        ParameterError: unknown name, or options given with an instance or a choice.
        ModelError: ``"mujoco"`` without the ``mujoco`` package (with the install hint).
    """
    if isinstance(plant, PlantChoice):
        if options:
            raise ParameterError("plant_options", options, "empty when a PlantChoice is given")
        return plant.make()
    if isinstance(plant, Plant):
        if options:
            raise ParameterError("plant_options", options, "empty when a Plant instance is given")
        return plant
    if not isinstance(plant, str):  # (an array == "pinocchio" would not be a bool)
        raise ParameterError("plant", plant, f"one of {', '.join(PLANT_NAMES)} or a Plant instance")
    if plant == "pinocchio":
        if options:
            raise ParameterError("plant_options", options, "empty for the Pinocchio plant")
        return PinocchioPlant()
    if plant == "mujoco":
        from pinftc.plants.mujoco import MuJoCoPlant  # lazy: optional extra

        return MuJoCoPlant(**options)
    raise ParameterError("plant", plant, f"one of {', '.join(PLANT_NAMES)} or a Plant instance")
