"""Sampled mode on any :class:`~pinftc.plants.Plant`: the digital controller drives the plant.

Every controller period T_c the controller reads the plant's (q, q̇) (plus the scenario's
measurement noise), estimates q̈ by the backward difference of the measured velocity
(optionally low-pass filtered), computes the torque, which is saturated and held
(zero-order hold) over the T_c / h plant steps, and advances its state z by forward Euler
over T_c, with anti-windup where the command was clipped (S27): the controller update is
:meth:`pinftc.DigitalController.update`, the code a real robot's loop runs. Sensor faults
(S24) act on what the controller reads; the held commands are recorded for lock-in-place
and hard-over faults (S23); the plant's inputs are :class:`~pinftc.plants.PlantInputs`.
This is the one sampled-mode loop: :func:`pinftc.simulate` runs its sampled mode here on a
:class:`~pinftc.plants.PinocchioPlant`; only the plant changes. One sample is stored per
plant step, as in every :class:`~pinftc.result.Result`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from pinftc.controllers.base import Controller
from pinftc.engine import check_state
from pinftc.errors import DivergenceError, ParameterError
from pinftc.loop import DigitalController
from pinftc.plants.base import Plant, PlantInputs
from pinftc.result import ARRAY_FIELDS, Result
from pinftc.scenario import SampledMode, Scenario

__all__ = ["SampleLog", "run_sampled", "sampled_fields"]

Array = np.ndarray
Failure = tuple[float, int, str]
"""How a run diverged: (time [s], joint index, reason)."""


@dataclass
class SampleLog:
    """Preallocated sample buffers (one row per step), named as the Result's arrays."""

    arrays: dict[str, Array]
    internals: dict[str, Array]

    @classmethod
    def allocate(
        cls, n_samples: int, nq: int, nv: int, nz: int, names: tuple[str, ...]
    ) -> SampleLog:
        """Buffers of ``n_samples`` rows (NaN; ``saturated`` False) for an arm and a law."""
        widths = {"q": nq, "controller_state": nz}
        arrays: dict[str, Array] = {
            name: np.full((n_samples, widths.get(name, nv)), np.nan) for name in ARRAY_FIELDS
        }
        arrays["t"] = np.full(n_samples, np.nan)
        arrays["q_measured"] = np.full((n_samples, nq), np.nan)
        arrays["v_measured"] = np.full((n_samples, nv), np.nan)
        arrays["saturated"] = np.zeros((n_samples, nv), dtype=bool)
        return cls(
            arrays=arrays, internals={name: np.full((n_samples, nv), np.nan) for name in names}
        )

    def record(self, row: int, internals: dict[str, Array], **values: Array | float | None) -> None:
        """Write one sample; a value of None (no saturation info) leaves its default."""
        for name, value in values.items():
            if value is not None:
                self.arrays[name][row] = value
        for name, value in internals.items():
            self.internals[name][row] = value

    def truncated(self, count: int) -> dict[str, Any]:
        """The first ``count`` rows as the Result's keyword arguments (copies)."""
        out: dict[str, Any] = {k: v[:count].copy() for k, v in self.arrays.items()}
        out["internals"] = {k: v[:count].copy() for k, v in self.internals.items()}
        return out


def _check_mode(scenario: Scenario, plant: Plant) -> SampledMode:
    mode = scenario.mode
    if not isinstance(mode, SampledMode):
        raise ParameterError(
            "scenario.mode",
            mode,
            f"a SampledMode for the {plant.name} plant (its controller runs every period T_c "
            "with the torque held), e.g. dataclasses.replace(scenario, "
            "mode=pinftc.SampledMode(period=1e-3))",
        )
    return mode


def sampled_fields(
    scenario: Scenario,
    controller: Controller,
    plant: Plant,
    *,
    progress: Callable[[float], None] | None = None,
    compiled: bool = True,
) -> tuple[dict[str, Any], Failure | None]:
    """Run the sampled loop; the logged arrays (Result keyword arguments) and the failure.

    The one sampled-mode loop: :func:`run_sampled` and :func:`pinftc.simulate` (whose
    sampled mode runs it on a :class:`~pinftc.plants.PinocchioPlant`) build their results
    from it.

    Args:
        scenario: The run; its mode must be a :class:`~pinftc.scenario.SampledMode`.
        controller: Built on ``scenario.nominal``.
        plant: The simulated arm; :meth:`~pinftc.plants.Plant.start` is called here.
        progress: Optional callback with the completed fraction (not called with 1.0).
        compiled: Use the numba kernels of the reference and the plant inputs where they
            exist (same numbers to round-off).

    Raises:
        ParameterError: the scenario is in continuous mode, or the plant refuses it.
    """
    mode = _check_mode(scenario, plant)
    robot = scenario.robot
    n_steps = max(1, int(round(scenario.duration / float(scenario.step))))
    log = SampleLog.allocate(
        n_steps + 1, robot.nq, robot.nv, controller.n_states, controller.internal_names
    )
    digital = DigitalController(
        controller,
        scenario.reference,
        mode.period,
        acceleration_filter=mode.acceleration_filter,
        torque_limit=scenario.torque_limits(),
        compiled=compiled,
    )
    inputs = PlantInputs(scenario, compiled=compiled)
    plant.start(scenario, robot.configuration(scenario.q0), scenario.v0.copy(), inputs=inputs)
    try:
        count, failure = _loop(scenario, mode, digital, plant, inputs, n_steps, log, progress)
    finally:
        plant.finish()
    return log.truncated(count), failure


def run_sampled(
    scenario: Scenario,
    controller: Controller,
    plant: Plant,
    *,
    progress: Callable[[float], None] | None = None,
    raise_on_divergence: bool = True,
) -> Result:
    """Simulate ``scenario`` in sampled mode with ``plant`` as the arm.

    Args:
        scenario: The run; its mode must be a :class:`~pinftc.scenario.SampledMode`.
        controller: Built on ``scenario.nominal``.
        plant: The simulated arm; :meth:`~pinftc.plants.Plant.start` is called here.
        progress: Optional callback with the completed fraction.
        raise_on_divergence: As in :func:`pinftc.simulate`.

    Returns:
        The result; ``result.scenario["plant"]`` is ``plant.describe()``.

    Raises:
        ParameterError: the scenario is in continuous mode, or the plant refuses it.
        DivergenceError: the state left its bounds (carries the partial result).
    """
    _check_mode(scenario, plant)
    robot = scenario.robot
    fields, failure = sampled_fields(scenario, controller, plant, progress=progress)
    result = Result(
        **fields,
        state_layout={k: (s.start, s.stop) for k, s in controller.state_layout.items()},
        joint_names=robot.joint_names,
        controller=controller.describe(),
        scenario={**scenario.to_dict(), "plant": plant.describe()},
        fault_onset=scenario.fault_model().first_onset,
        velocity_limit=robot.velocity_limit,
    )
    if failure is not None:
        time, joint, reason = failure
        result.status = "diverged"
        result.message = (
            f"diverged at t = {time:.6g} s on joint {robot.joint_names[joint]!r}: {reason}"
        )
        if raise_on_divergence:
            raise DivergenceError(time, robot.joint_names[joint], reason, result)
    if progress is not None:
        progress(1.0)
    return result


def _loop(
    scenario: Scenario,
    mode: SampledMode,
    digital: DigitalController,
    plant: Plant,
    inputs: PlantInputs,
    n_steps: int,
    log: SampleLog,
    progress: Callable[[float], None] | None,
) -> tuple[int, Failure | None]:
    robot = scenario.robot
    model = robot.model
    nv = robot.nv
    ctrl = digital.controller
    h = float(scenario.step)
    period = mode.period
    ratio = max(1, int(round(period / h)))
    rng = np.random.default_rng(mode.seed)
    bound = scenario.velocity_bound
    faults = inputs.fault_model
    sensing, recording = faults.has_sensor_faults, faults.needs_commands
    report_every = max(1, n_steps // 100)

    def integrate(q: Array, dq: Array) -> Array:
        return q + dq if robot.is_euclidean else np.array(pin.integrate(model, q, dq))

    def difference(q0: Array, q1: Array) -> Array:
        return q1 - q0 if robot.is_euclidean else np.array(pin.difference(model, q0, q1))

    tau_hold = np.zeros(nv)
    tau_raw = np.zeros(nv)
    clipped: Array | None = None
    internals: dict[str, Array] = {}
    for k in range(n_steps + 1):
        t = k * h
        q, v = plant.q, plant.v
        # What the sensors report (S24), logged every step; noise only where sampled.
        q_fault, v_fault = (
            faults.measure(t, q, v, integrate, difference, sample=True) if sensing else (q, v)
        )
        z = digital.z
        if k % ratio == 0 and k < n_steps:
            q_meas = (
                q_fault
                if mode.position_noise == 0
                else integrate(q_fault, rng.normal(0.0, mode.position_noise, nv))
            )
            v_meas = (
                v_fault
                if mode.velocity_noise == 0
                else v_fault + rng.normal(0.0, mode.velocity_noise, nv)
            )
            update = digital.update(t, q_meas, v_meas, period)
            tau_raw, tau_hold, clipped = update.tau_unclipped, update.tau, update.clipped
            if recording:  # τ(T_k⁻) of lock-in-place and hard-over faults (S23)
                faults.record_command(t, tau_hold)
            internals = ctrl.internals(update.aux, update.de2, update.z)
        qd, vd, ad, e1, e2 = digital.tracking(t, q, v)
        acc, tau_a = plant.accelerate(t, tau_hold)
        log.record(
            k,
            internals,
            t=t,
            q=q,
            v=v,
            q_measured=q_fault,
            v_measured=v_fault,
            a=acc,
            q_ref=qd,
            v_ref=vd,
            a_ref=ad,
            tau=tau_raw,
            tau_applied=tau_a,
            saturated=clipped,
            e1=e1,
            e2=e2,
            controller_state=z,
        )
        if k == n_steps:
            break
        plant.advance(t, tau_hold)
        v_new = plant.v
        bad = check_state(v_new, np.concatenate((v_new, digital.z)), bound)
        if bad is not None:
            return k + 1, ((k + 1) * h, bad[0], bad[1])
        if progress is not None and k % report_every == 0:
            progress(k / n_steps)
    return n_steps + 1, None
