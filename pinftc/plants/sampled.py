"""Sampled mode on any :class:`~pinftc.plants.Plant`: the digital controller drives the plant.

Every controller period T_c the controller reads the plant's (q, q̇) (plus the scenario's
measurement noise), estimates q̈ by the backward difference of the measured velocity
(optionally low-pass filtered), computes the torque, which is saturated and held
(zero-order hold) over the T_c / h plant steps, and advances its state z by forward Euler
over T_c. These are the rules of :func:`pinftc.simulate`'s sampled mode and of
:class:`pinftc.DigitalController`; only the plant changes. One sample is stored per plant
step, as in every :class:`~pinftc.result.Result`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin

from pinftc.controllers.base import Controller
from pinftc.engine import check_state
from pinftc.errors import DivergenceError, ParameterError
from pinftc.plants import Plant
from pinftc.result import ARRAY_FIELDS, Result
from pinftc.scenario import SampledMode, Scenario

__all__ = ["run_sampled"]

Array = np.ndarray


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
    mode = scenario.mode
    if not isinstance(mode, SampledMode):
        raise ParameterError(
            "scenario.mode",
            mode,
            f"a SampledMode for the {plant.name} plant (its controller runs every period T_c "
            "with the torque held), e.g. dataclasses.replace(scenario, "
            "mode=pinftc.SampledMode(period=1e-3))",
        )
    robot = scenario.robot
    nq, nv, nz = robot.nq, robot.nv, controller.n_states
    h = float(scenario.step)
    n_steps = max(1, int(round(scenario.duration / h)))
    widths = {"q": nq, "controller_state": nz}
    log: dict[str, Array] = {
        name: np.full((n_steps + 1, widths.get(name, nv)), np.nan) for name in ARRAY_FIELDS
    }
    log["t"] = np.full(n_steps + 1, np.nan)
    log["saturated"] = np.zeros((n_steps + 1, nv), dtype=bool)
    internals = {name: np.full((n_steps + 1, nv), np.nan) for name in controller.internal_names}
    plant.start(scenario, robot.configuration(scenario.q0), scenario.v0.copy())
    try:
        count, failure = _loop(scenario, mode, controller, plant, n_steps, log, internals, progress)
    finally:
        plant.finish()
    fault_onset = scenario.fault_model().first_onset
    result = Result(
        **{name: values[:count].copy() for name, values in log.items()},
        internals={name: values[:count].copy() for name, values in internals.items()},
        state_layout={k: (s.start, s.stop) for k, s in controller.state_layout.items()},
        joint_names=robot.joint_names,
        controller=controller.describe(),
        scenario={**scenario.to_dict(), "plant": plant.describe()},
        fault_onset=fault_onset,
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
    ctrl: Controller,
    plant: Plant,
    n_steps: int,
    log: dict[str, Array],
    internals_log: dict[str, Array],
    progress: Callable[[float], None] | None,
) -> tuple[int, tuple[float, int, str] | None]:
    robot = scenario.robot
    model = robot.model
    nv = robot.nv
    h = float(scenario.step)
    period = mode.period
    ratio = max(1, int(round(period / h)))
    rng = np.random.default_rng(mode.seed)
    bound = scenario.velocity_bound
    limits = scenario.torque_limits()
    blend = period / (period + mode.acceleration_filter)
    report_every = max(1, n_steps // 100)

    def errors(t: float, q: Array, v: Array) -> tuple[Array, Array, Array, Array, Array]:
        qd, vd, ad = scenario.reference(t)
        e1 = q - qd if robot.is_euclidean else pin.difference(model, robot.configuration(qd), q)
        return qd, vd, ad, e1, v - vd

    def integrate(q: Array, dq: Array) -> Array:
        return q + dq if robot.is_euclidean else np.array(pin.integrate(model, q, dq))

    z = ctrl.initial_state()
    v_meas_prev: Array | None = None
    a_filtered = np.zeros(nv)
    tau_hold = np.zeros(nv)
    tau_raw = np.zeros(nv)
    clipped: Array | None = None
    internals: dict[str, Array] = {}
    for k in range(n_steps + 1):
        t = k * h
        q, v = plant.q, plant.v
        if k % ratio == 0 and k < n_steps:
            q_meas = (
                q
                if mode.position_noise == 0
                else integrate(q, rng.normal(0.0, mode.position_noise, nv))
            )
            v_meas = v if mode.velocity_noise == 0 else v + rng.normal(0.0, mode.velocity_noise, nv)
            a_est = np.zeros(nv) if v_meas_prev is None else (v_meas - v_meas_prev) / period
            a_filtered = a_filtered + blend * (a_est - a_filtered)
            v_meas_prev = v_meas
            _, _, ad_m, e1_m, e2_m = errors(t, q_meas, v_meas)
            tau_raw, aux = ctrl.torque(t, q_meas, v_meas, e1_m, e2_m, ad_m, z)
            if limits is None:
                tau_hold, clipped = tau_raw, None
            else:
                tau_hold = np.clip(tau_raw, -limits, limits)
                clipped = tau_hold != tau_raw
            de2 = a_filtered - ad_m
            internals = ctrl.internals(aux, de2, z)
            z_next = z + period * ctrl.state_derivative(aux, de2, z)
        else:
            z_next = z
        qd, vd, ad, e1, e2 = errors(t, q, v)
        acc, tau_a = plant.accelerate(t, tau_hold)
        row = {
            "t": t, "q": q, "v": v, "a": acc, "q_ref": qd, "v_ref": vd, "a_ref": ad,
            "tau": tau_raw, "tau_applied": tau_a, "saturated": clipped, "e1": e1, "e2": e2,
            "controller_state": z,
        }  # fmt: skip
        for name, value in row.items():
            if value is not None:
                log[name][k] = value
        for name, value in internals.items():
            internals_log[name][k] = value
        if k == n_steps:
            break
        plant.advance(t, tau_hold)
        z = z_next
        v_new = plant.v
        bad = check_state(v_new, np.concatenate((v_new, z)), bound)
        if bad is not None:
            return k + 1, ((k + 1) * h, bad[0], bad[1])
        if progress is not None and k % report_every == 0:
            progress(k / n_steps)
    return n_steps + 1, None
