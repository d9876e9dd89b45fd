"""Closed-loop simulation of plant (S1–S3) and controller, fixed-step.

Sections 3 and 7 of docs/method.md.

State layout: the configuration ``q`` (length nq, on the joint manifold) and one flat
vector ``y = [q̇ (nv), z (n_states)]``. Stage derivatives are stored as
``D = [q̇, q̈, ż]`` so one combination ``h Σ a_ij D_j`` updates both: its first nv entries
are the tangent increment of ``q`` (applied with ``pinocchio.integrate``), the rest the
increment of ``y``. Every operation acts on the last axis, so a leading batch axis can be
added without changing the layout.

Two implementations of continuous mode give the same numbers (to round-off):

* the *compiled path*, used whenever every part of the run has a compiled form (1-dof
  joints; AFTSMC or computed torque; sinusoidal, minimum-jerk or hold reference; loss of
  effectiveness and constant bias faults; no or sinusoidal disturbance; friction;
  saturation): the lockstep engine of :mod:`pinftc.engine`, given a batch of one (the
  same code :func:`pinftc.simulate_batch` runs many scenarios through). Per integrator stage
  it makes two Pinocchio calls (nominal RNEA, plant ABA) and three numba kernels
  (:mod:`pinftc._kernels`) that do everything else, including the log.
* the *generic path* for everything else (user callables, other controllers, frozen sensors
  on joints with nq != nv), which calls the controller through its interface, and the reference
  (:class:`pinftc.loop.Tracking`) and the plant inputs
  (:meth:`pinftc.plants.PlantInputs.torques`) by their kernels where they have one
  (:func:`pinftc._kernels.reference_values`, :func:`pinftc._kernels.plant_torques`).

Sampled mode has one loop, :func:`pinftc.plants.sampled.sampled_fields`, on any
:class:`pinftc.plants.Plant`: pinftc's own (:class:`pinftc.plants.PinocchioPlant`, whose
:meth:`~pinftc.plants.PinocchioPlant.dynamics` continuous mode evaluates too) by default,
MuJoCo for ``simulate(..., plant="mujoco")``, or a given instance; its controller update is
:meth:`pinftc.DigitalController.update`.

``simulate(..., compiled=False)`` makes a run use the Python objects instead of the kernels
(``PINFTC_DISABLE_NUMBA=1`` does so for every run).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import pinocchio as pin

from pinftc import _kernels
from pinftc.controllers import Controller, Gains, make_controller
from pinftc.controllers.registry import is_controller_name
from pinftc.disturbance import Disturbance
from pinftc.engine import CompiledRun, StageKernels, run_lockstep
from pinftc.engine import check_state as _check
from pinftc.errors import DivergenceError, ParameterError
from pinftc.faults import FaultModel
from pinftc.fdi import THRESHOLD_FLOOR, MomentumObserver, detect
from pinftc.feasibility import ReferenceTorques, feasibility
from pinftc.integrators import ButcherTableau, get_integrator, stage_sum
from pinftc.loop import Tracking
from pinftc.plants import PinocchioPlant, Plant, PlantChoice
from pinftc.plants.sampled import SampleLog as _Log
from pinftc.plants.sampled import sampled_fields
from pinftc.result import Result
from pinftc.scenario import SampledMode, Scenario

__all__ = ["ProgressCallback", "simulate"]

Array = np.ndarray
_StageKernels = StageKernels  # the compiled form of a run (tests lower loops with it)
_WORLD = pin.Convention.WORLD  # the engine's (abaInParallel's) convention, for equal numbers
ProgressCallback = Callable[[float], None]
"""Called with the completed fraction in [0, 1]."""


class _ClosedLoop:
    """The plant, its inputs and the controller, evaluated at one (t, q, q̇, z)."""

    def __init__(
        self, scenario: Scenario, controller: Controller, *, compiled: bool = True
    ) -> None:
        robot = scenario.robot
        self.scenario = scenario
        self.controller = controller
        self.model = robot.model
        self.nv = robot.nv
        self.euclidean = robot.is_euclidean
        self.robot = robot
        self.reference = scenario.reference
        # The plant (S1, S2), the one sampled mode steps: its inputs hold the run's faults.
        self.plant = PinocchioPlant(compiled=compiled)
        self.plant.bind(scenario)
        self.fault_model = self.plant.inputs.fault_model
        self.has_sensor_faults = self.fault_model.has_sensor_faults
        self.needs_commands = self.fault_model.needs_commands
        self.disturbance = cast(Disturbance, scenario.disturbance)  # None became NoDisturbance
        friction = scenario.friction
        self.friction = None if friction is None or friction.is_zero else friction
        self.limits = scenario.torque_limits()
        # (q_d, q̇_d, q̈_d, e1, e2) at (t, q, q̇) (S4), by the reference's kernel if it has one.
        self.errors = Tracking(self.reference, robot, compiled=compiled)

    def saturate(self, tau: Array) -> tuple[Array, Array | None]:
        if self.limits is None:
            return tau, None
        clipped = np.clip(tau, -self.limits, self.limits)
        return clipped, clipped != tau

    def forward_dynamics(self, t: float, q: Array, v: Array, tau: Array) -> tuple[Array, Array]:
        """(q̈, τ_a): q̈ = ABA(q, q̇, τ_a + τ_d − F(q̇)) with τ_a from the faults (S1, S2)."""
        return self.plant.dynamics(t, q, v, tau)

    def integrate(self, q: Array, dq: Array) -> Array:
        """Return q ⊕ dq."""
        if self.euclidean:
            return q + dq
        return pin.integrate(self.model, q, dq)

    def difference(self, q0: Array, q1: Array) -> Array:
        """Return q1 ⊖ q0."""
        if self.euclidean:
            return q1 - q0
        return pin.difference(self.model, q0, q1)

    def measure(self, t: float, q: Array, v: Array, sample: bool) -> tuple[Array, Array]:
        """(q_m, q̇_m), what the controller reads (S24); (q, q̇) without sensor faults."""
        if not self.has_sensor_faults:
            return q, v
        return self.fault_model.measure(t, q, v, self.integrate, self.difference, sample=sample)

    def command(self, t: float, tau: Array, logged: bool) -> tuple[Array, Array | None]:
        """Saturate the raw command; a logged one is remembered for τ(T_k⁻) (S23)."""
        tau_cmd, clipped = self.saturate(tau)
        if logged and self.needs_commands:
            self.fault_model.record_command(t, tau_cmd)
        return tau_cmd, clipped

    def state_derivative(
        self, aux: Any, de2: Array, z: Array, tau: Array, clipped: Array | None
    ) -> Array:
        """ż, with the controller's anti-windup where a joint was clipped (S27)."""
        zdot = self.controller.state_derivative(aux, de2, z)
        if clipped is not None and clipped.any():
            zdot = self.controller.saturation_feedback(zdot, aux, de2, z, tau, clipped)
        return zdot


def _resolve_controller(
    scenario: Scenario,
    controller: str | Controller,
    gains: Gains | dict[str, Any] | None,
    defaults: Callable[[str, Scenario], Gains] | None = None,
) -> Controller:
    """The controller of a run; ``defaults(name, scenario)`` gives a named one's gains."""
    if isinstance(controller, Controller):
        if gains is not None:
            raise ParameterError("gains", gains, "None when a Controller instance is given")
        if controller.nominal.joint_names != scenario.robot.joint_names:
            raise ParameterError(
                "controller",
                controller.nominal.name,
                f"a controller built on a model with joints {list(scenario.robot.joint_names)}",
            )
        return controller
    if not isinstance(controller, str):
        raise ParameterError(
            "controller", controller, "a registered name ('aftsmc', ...) or a Controller"
        )
    if gains is None and defaults is not None and is_controller_name(controller):
        gains = defaults(controller, scenario)
    # Same per-arm defaults as pinftc run and scenario files (defaults.controller_defaults).
    return make_controller(controller, scenario.nominal, gains, reference=scenario.reference)


def simulate(
    scenario: Scenario,
    controller: str | Controller = "aftsmc",
    *,
    gains: Gains | dict[str, Any] | None = None,
    progress: ProgressCallback | None = None,
    raise_on_divergence: bool = True,
    compiled: bool = True,
    plant: str | Plant | PlantChoice = "pinocchio",
) -> Result:
    """Simulate a scenario in closed loop.

    In continuous mode the controller is evaluated at every integrator stage and its
    internal state z is integrated with the plant; the plant's q̈ enters the controller's
    manifold (docs/method.md, section 3, "Where the joint acceleration comes from"). In
    sampled mode the controller runs every
    T_c with zero-order hold, q̈ is a backward difference of the measured velocity and z
    advances by forward Euler.

    Args:
        scenario: The experiment.
        controller: A registered name (``"aftsmc"``, ``"ctc"``, ...) or a controller
            built on ``scenario.nominal``.
        gains: Gains for a controller given by name; None for the per-arm defaults
            (:func:`pinftc.defaults.controller_defaults`: the paper's AFTSMC gains on the
            paper's arm, heuristic gains for the scenario's reference on any other, as
            ``pinftc run`` uses).
        progress: Optional callback, called with the completed fraction.
        raise_on_divergence: Raise :class:`DivergenceError` (carrying the partial result)
            when the state leaves its bounds; else return the partial result with
            ``status == "diverged"``.
        compiled: Use the compiled path where the run has one (continuous mode); False
            takes the generic path with the Python objects (same numbers to round-off;
            for user subclasses or debugging). ``PINFTC_DISABLE_NUMBA=1`` also does so.
        plant: The simulated arm: ``"pinocchio"`` (pinftc's own, the default),
            ``"mujoco"`` (:class:`pinftc.plants.mujoco.MuJoCoPlant` with its defaults; extra
            ``pinftc[mujoco]``), or a :class:`pinftc.plants.Plant` instance. Plants other
            than the default run sampled mode only (:mod:`pinftc.plants.sampled`). A
            :class:`pinftc.plants.PlantChoice` (a scenario file's ``[plant]``) gives its
            plant with its options.

    Returns:
        The result, one sample per integration step plus the initial one.
    """
    if not isinstance(scenario, Scenario):
        raise ParameterError("scenario", scenario, "a pinftc.Scenario")
    if not isinstance(compiled, bool):
        raise ParameterError("compiled", compiled, "True or False")
    ctrl = _resolve_controller(scenario, controller, gains)
    if isinstance(plant, PlantChoice) and plant.is_default:
        plant = "pinocchio"
    if not (isinstance(plant, str) and plant == "pinocchio"):
        from pinftc.plants import make_plant
        from pinftc.plants.sampled import run_sampled

        faults = scenario.fault_model()
        result = run_sampled(
            scenario,
            ctrl,
            make_plant(plant),
            progress=progress,
            raise_on_divergence=raise_on_divergence,
        )
        result.feasibility = feasibility(scenario).to_dict()
        if scenario.detector is not None:
            _run_detector(scenario, ctrl, faults, result, plant)
        return result
    run = _PreparedRun.build(scenario, ctrl, compiled=compiled)
    if isinstance(run.compiled, StageKernels):  # a batch of one through the compiled engine
        (outcome,) = run_lockstep(
            [run.compiled_run()],
            run.loop.model,
            run.controller.nominal.model,
            run.tableau,
            run.h,
            run.controller.internal_names,
            progress=progress,
        )
        count, failure, fields = outcome.count, outcome.failure, outcome.fields
    elif isinstance(scenario.mode, SampledMode):  # the one sampled loop, on pinftc's plant
        fields, failure = sampled_fields(
            scenario, run.controller, PinocchioPlant(compiled=compiled), progress=progress,
            compiled=compiled,
        )  # fmt: skip
    else:
        ctrl = run.controller
        nq, nv, nz = scenario.robot.nq, scenario.robot.nv, ctrl.n_states
        log = _Log.allocate(run.n_steps + 1, nq, nv, nz, ctrl.internal_names)
        count, failure = _run_continuous(
            run.loop, run.tableau, run.h, run.n_steps, run.q, run.y, log, progress
        )
        fields = log.truncated(count)
    result = run.result(fields, failure, raise_on_divergence)
    if scenario.detector is not None:
        _run_detector(scenario, run.controller, run.loop.fault_model, result)
    if progress is not None:
        progress(1.0)
    return result


@dataclass
class _PreparedRun:
    """A scenario and its controller, ready to run on either path.

    Attributes:
        controller: The controller.
        loop: The closed loop (the generic path's objects; the compiled path's source).
        tableau: The Runge–Kutta method.
        h: Step [s].
        n_steps: Integration steps.
        q: Initial configuration (length nq).
        y: Initial [q̇, z].
        compiled: Its compiled form, or why it has none.
    """

    controller: Controller
    loop: _ClosedLoop
    tableau: ButcherTableau
    h: float
    n_steps: int
    q: Array
    y: Array
    compiled: StageKernels | str

    @classmethod
    def build(cls, scenario: Scenario, ctrl: Controller, *, compiled: bool = True) -> _PreparedRun:
        """Prepare a run; ``compiled=False`` chooses the generic path (``simulate``'s flag)."""
        loop = _ClosedLoop(scenario, ctrl, compiled=compiled)
        h = float(scenario.step)
        if not compiled:
            compiled_form: StageKernels | str = "compiled=False chooses the generic path"
        elif not _kernels.NUMBA_ENABLED:
            compiled_form = "numba is off (PINFTC_DISABLE_NUMBA or not installed)"
        elif isinstance(scenario.mode, SampledMode):
            compiled_form = "sampled mode runs on the generic path"
        else:
            compiled_form = StageKernels.lower_or_reason(loop)
        return cls(
            controller=ctrl,
            loop=loop,
            tableau=get_integrator(scenario.integrator),
            h=h,
            n_steps=max(1, int(round(scenario.duration / h))),
            q=scenario.robot.configuration(scenario.q0),
            y=np.concatenate((scenario.v0, ctrl.initial_state())),
            compiled=compiled_form,
        )

    def compiled_run(self) -> CompiledRun:
        """The run for :func:`pinftc.engine.run_lockstep` (compiled form required)."""
        return CompiledRun(
            kernels=cast(StageKernels, self.compiled),
            x0=np.concatenate((self.q, self.y)),
            n_steps=self.n_steps,
        )

    def result(
        self,
        fields: dict[str, Any],
        failure: tuple[float, int, str] | None,
        raise_on_divergence: bool,
        reference_torques: ReferenceTorques | None = None,
    ) -> Result:
        """The Result of this run from its logged arrays and how it ended.

        ``reference_torques`` shares the feasibility check's inverse dynamics between runs.

        Raises:
            DivergenceError: it diverged and ``raise_on_divergence`` is set.
        """
        scenario, ctrl = self.loop.scenario, self.controller
        result = Result(
            **fields,
            state_layout={k: (s.start, s.stop) for k, s in ctrl.state_layout.items()},
            joint_names=scenario.robot.joint_names,
            controller=ctrl.describe(),
            scenario=scenario.to_dict(),
            fault_onset=self.loop.fault_model.first_onset,
            velocity_limit=scenario.robot.velocity_limit,
        )
        check = feasibility(scenario, reference_torques)
        result.feasibility = check.to_dict()
        if failure is not None:
            time, joint, reason = failure
            name = scenario.robot.joint_names[joint]
            result.status = "diverged"
            result.message = f"diverged at t = {time:.6g} s on joint {name!r}: {reason}"
            if check.feasible is False:  # not the controller's failure (S26)
                result.message += f"; the scenario is infeasible: {check.summary()}"
            if raise_on_divergence:
                raise DivergenceError(time, name, reason, result)
        return result


def _sent(tau: Array, limits: Array | None) -> Array:
    """The command the actuators were sent: τ after clipping."""
    return tau if limits is None else np.clip(tau, -limits, limits)


def _run_detector(
    scenario: Scenario,
    ctrl: Controller,
    fault_model: FaultModel,
    result: Result,
    plant: Any = "pinocchio",
) -> None:
    """Fault detection and isolation over the logged run (S25; :mod:`pinftc.fdi`).

    The observer does not feed back into control, so it runs over the logged measured
    state and the clipped command after the run; "auto" thresholds come from a fault-free
    run of the same scenario with the same controller.
    """
    det = cast(MomentumObserver, scenario.detector)
    limits = scenario.torque_limits()
    observer = det.observer(scenario.nominal)
    command = _sent(result.tau, limits)
    residual = observer.run(
        result.t, cast(Array, result.q_measured), cast(Array, result.v_measured), command
    )
    nv = scenario.robot.nv
    calibration: dict[str, Any] = {}
    if isinstance(det.threshold, str):  # "auto"
        clean = dataclasses.replace(scenario, faults=(), detector=None)
        reference_run = simulate(clean, ctrl, raise_on_divergence=False, plant=plant)
        conv = reference_run.metrics()["convergence_time_e1"]
        start = det.calibration_start
        if start is None:
            start = float(conv) if math.isfinite(conv) else 1.0
        clean_r = observer.run(
            reference_run.t,
            cast(Array, reference_run.q_measured),
            cast(Array, reference_run.v_measured),
            _sent(reference_run.tau, limits),
        )
        window = reference_run.t >= start
        if not window.any():
            window = reference_run.t >= reference_run.t[-1]
        level = np.abs(clean_r[window]).max(axis=0)
        threshold = np.maximum(det.multiple * level, THRESHOLD_FLOOR)
        calibration = {"fault_free_max": level.tolist(), "from": start}
    else:
        threshold = np.broadcast_to(np.asarray(det.threshold, dtype=float), (nv,)).copy()
        start = 0.0 if det.calibration_start is None else float(det.calibration_start)
    peak = np.abs(command).max(axis=0)
    effort = np.where(np.isfinite(fault_model.limits), fault_model.limits, peak)
    onset = fault_model.first_onset
    found = detect(
        result.t,
        residual,
        command,
        threshold,
        start,
        det.dwell,
        observer.gain,
        det.torque_floor * effort,
        scenario.robot.joint_names,
        onset,
    )
    names = scenario.robot.joint_names
    result.residual = found.residual
    result.kappa_hat = found.kappa_hat
    result.detection = {
        **det.to_dict(),
        "threshold_used": found.threshold.tolist(),
        "armed_from": found.armed_from,
        "calibration": calibration,
        "detected_at": None if math.isnan(found.detected_at) else found.detected_at,
        "first_after_onset": None
        if math.isnan(found.first_after_onset)
        else found.first_after_onset,
        "isolated_joints": list(found.isolated_joints),
        "onset": None if math.isinf(onset) else onset,
        "t_end": float(result.t[-1]),
        "faulty_joints": [  # faults with their onset inside the run only
            names[i] for i in np.flatnonzero(fault_model.faulty_joints(float(result.t[-1])))
        ],
    }


def _run_continuous(
    loop: _ClosedLoop,
    tableau: Any,
    h: float,
    n_steps: int,
    q: Array,
    y: Array,
    log: _Log,
    progress: ProgressCallback | None,
) -> tuple[int, tuple[float, int, str] | None]:
    nv = loop.nv
    ctrl = loop.controller
    a_tab, b_tab, c_tab = tableau.a, tableau.b, tableau.c
    stages = tableau.stages
    bound = loop.scenario.velocity_bound
    report_every = max(1, n_steps // 100)

    def evaluate(t: float, qs: Array, ys: Array, row: int) -> Array:
        v = ys[:nv]
        z = ys[nv:]
        qd, vd, ad, e1, e2 = loop.errors(t, qs, v)
        q_m, v_m = loop.measure(t, qs, v, row >= 0)
        e1_m, e2_m = (e1, e2) if q_m is qs and v_m is v else loop.errors(t, q_m, v_m)[3:]
        tau, aux = ctrl.torque(t, q_m, v_m, e1_m, e2_m, ad, z)
        tau_cmd, clipped = loop.command(t, tau, row >= 0)
        acc, tau_a = loop.forward_dynamics(t, qs, v, tau_cmd)
        de2 = acc - ad
        zdot = loop.state_derivative(aux, de2, z, tau, clipped)
        if row >= 0:
            log.record(
                row,
                ctrl.internals(aux, de2, z),
                t=t,
                q=qs,
                v=v,
                q_measured=q_m,
                v_measured=v_m,
                a=acc,
                q_ref=qd,
                v_ref=vd,
                a_ref=ad,
                tau=tau,
                tau_applied=tau_a,
                saturated=clipped,
                e1=e1,
                e2=e2,
                controller_state=z,
            )
        return np.concatenate((v, acc, zdot))

    t = 0.0
    derivs: list[Array] = [np.empty(0)] * stages
    for k in range(n_steps):
        t = k * h
        for i in range(stages):
            if i == 0:
                derivs[0] = evaluate(t, q, y, k)
                continue
            inc = stage_sum(a_tab[i], derivs, i)
            qs = loop.integrate(q, h * inc[:nv])
            derivs[i] = evaluate(t + c_tab[i] * h, qs, y + h * inc[nv:], -1)
        inc = stage_sum(b_tab, derivs, stages)
        q = loop.integrate(q, h * inc[:nv])
        y = y + h * inc[nv:]
        bad = _check(y[:nv], y, bound)
        if bad is not None:
            return k + 1, ((k + 1) * h, bad[0], bad[1])
        if progress is not None and k % report_every == 0:
            progress(k / n_steps)
    evaluate(n_steps * h, q, y, n_steps)
    return n_steps + 1, None
