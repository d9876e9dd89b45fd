"""Closed-loop simulation of plant (S1–S3) and controller, fixed-step (SPEC sections 3, 7).

State layout: the configuration ``q`` (length nq, on the joint manifold) and one flat
vector ``y = [q̇ (nv), z (n_states)]``. Stage derivatives are stored as
``D = [q̇, q̈, ż]`` so one combination ``h Σ a_ij D_j`` updates both: its first nv entries
are the tangent increment of ``q`` (applied with ``pinocchio.integrate``), the rest the
increment of ``y``. Every operation acts on the last axis, so a leading batch axis can be
added without changing the layout.

Two implementations of continuous mode give the same numbers (to round-off):

* the *compiled path*, used whenever every part of the run has a compiled form (Euclidean
  joints; AFTSMC or computed torque; sinusoidal or minimum-jerk reference; loss of
  effectiveness and constant bias faults; no or sinusoidal disturbance; friction;
  saturation). Per integrator stage it makes two Pinocchio calls (nominal RNEA, plant ABA)
  and three numba kernels (:mod:`pinftc._kernels`) that do everything else, including the
  log, in preallocated arrays. Its state is ``x = [q | q̇, z]`` with a leading batch axis.
* the *generic path* for everything else (user callables, other controllers, joints with
  nq != nv, sampled mode), which calls the controller through its interface, and the
  reference and plant-input objects too unless they have a compiled form
  (:func:`pinftc._kernels.reference_values`, :func:`pinftc._kernels.plant_torques`).

``simulate(..., compiled=False)`` makes a run take the generic path with the Python objects
(``PINFTC_DISABLE_NUMBA=1`` does so for every run). ``simulate(..., plant="mujoco")`` or a
:class:`pinftc.plants.Plant` instance runs sampled mode on that plant instead
(:mod:`pinftc.plants.sampled`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
import pinocchio as pin

from pinftc import _kernels
from pinftc._validation import as_joint_vector
from pinftc.controllers import (
    AFTSMC,
    ComputedTorque,
    ComputedTorqueGains,
    Controller,
    Gains,
    make_controller,
)
from pinftc.disturbance import Disturbance, Friction, NoDisturbance, SinusoidalDisturbance
from pinftc.errors import DivergenceError, ParameterError
from pinftc.faults import Bias, FaultModel, LossOfEffectiveness
from pinftc.integrators import ButcherTableau, get_integrator
from pinftc.plants import Plant
from pinftc.reference import MinimumJerkReference, SinusoidalReference
from pinftc.result import ARRAY_FIELDS, Result
from pinftc.scenario import SampledMode, Scenario

__all__ = ["ProgressCallback", "simulate"]

Array = np.ndarray
ProgressCallback = Callable[[float], None]
"""Called with the completed fraction in [0, 1]."""


@dataclass
class _Log:
    """Preallocated sample buffers (one row per step), named as the Result's arrays."""

    arrays: dict[str, Array]
    internals: dict[str, Array]

    @classmethod
    def allocate(cls, n_samples: int, nq: int, nv: int, nz: int, names: tuple[str, ...]) -> _Log:
        widths = {"q": nq, "controller_state": nz}
        arrays: dict[str, Array] = {
            name: np.full((n_samples, widths.get(name, nv)), np.nan) for name in ARRAY_FIELDS
        }
        arrays["t"] = np.full(n_samples, np.nan)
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
        out: dict[str, Any] = {k: v[:count].copy() for k, v in self.arrays.items()}
        out["internals"] = {k: v[:count].copy() for k, v in self.internals.items()}
        return out


class _ClosedLoop:
    """The plant, its inputs and the controller, evaluated at one (t, q, q̇, z)."""

    def __init__(self, scenario: Scenario, controller: Controller) -> None:
        robot = scenario.robot
        self.scenario = scenario
        self.controller = controller
        self.model = robot.model
        self.data = robot.model.createData()
        self.nv = robot.nv
        self.euclidean = robot.is_euclidean
        self.robot = robot
        self.reference = scenario.reference
        self.fault_model = scenario.fault_model()
        self.has_faults = bool(self.fault_model.faults)
        self.disturbance = cast(Disturbance, scenario.disturbance)  # None became NoDisturbance
        friction = scenario.friction
        self.friction = None if friction is None or friction.is_zero else friction
        self.limits = scenario.torque_limits()
        # Kernel parameters of the reference and of the plant's inputs, where they exist;
        # with numba on, the generic path calls one kernel instead of the objects' many
        # small NumPy calls (without numba the kernels would be slow Python loops).
        self.compiled_reference = _lower_reference(self.reference, self.nv)
        self.compiled_plant = _lower_plant(self)
        self.use_kernels = _kernels.NUMBA_ENABLED

    def errors(self, t: float, q: Array, v: Array) -> tuple[Array, Array, Array, Array, Array]:
        """(q_d, q̇_d, q̈_d, e1, e2) at time t (S4)."""
        if self.use_kernels and self.compiled_reference is not None:
            out = np.empty((3, self.nv))
            _kernels.reference_values(t, *self.compiled_reference, out)
            qd, vd, ad = out
        else:
            qd, vd, ad = self.reference(t)
        if self.euclidean:
            e1 = q - qd
        else:
            e1 = pin.difference(self.model, self.robot.configuration(qd), q)
        return qd, vd, ad, e1, v - vd

    def saturate(self, tau: Array) -> tuple[Array, Array | None]:
        if self.limits is None:
            return tau, None
        clipped = np.clip(tau, -self.limits, self.limits)
        return clipped, clipped != tau

    def forward_dynamics(self, t: float, q: Array, v: Array, tau: Array) -> tuple[Array, Array]:
        """(q̈, τ_a): q̈ = ABA(q, q̇, τ_a + τ_d − F(q̇)) with τ_a from the faults (S1, S2)."""
        if self.use_kernels and self.compiled_plant is not None:
            out = np.empty((2, self.nv))
            _kernels.plant_torques(t, tau, v, *self.compiled_plant, out)
            tau_a, total = out
            return pin.aba(self.model, self.data, q, v, total), tau_a
        tau_a = self.fault_model.apply(t, q, v, tau) if self.has_faults else tau
        total = tau_a + self.disturbance(t, q, v)
        if self.friction is not None:
            total = total - self.friction(v)
        return pin.aba(self.model, self.data, q, v, total), tau_a

    def integrate(self, q: Array, dq: Array) -> Array:
        """Return q ⊕ dq."""
        if self.euclidean:
            return q + dq
        return pin.integrate(self.model, q, dq)


def _resolve_controller(
    scenario: Scenario, controller: str | Controller, gains: Gains | dict[str, Any] | None
) -> Controller:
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
    return make_controller(controller, scenario.nominal, gains)


def simulate(
    scenario: Scenario,
    controller: str | Controller = "aftsmc",
    *,
    gains: Gains | dict[str, Any] | None = None,
    progress: ProgressCallback | None = None,
    raise_on_divergence: bool = True,
    compiled: bool = True,
    plant: str | Plant = "pinocchio",
) -> Result:
    """Simulate a scenario in closed loop.

    In continuous mode the controller is evaluated at every integrator stage and its
    internal state z is integrated with the plant; the plant's q̈ enters the controller's
    manifold (SPEC 3, "Where q̈ comes from"). In sampled mode the controller runs every
    T_c with zero-order hold, q̈ is a backward difference of the measured velocity and z
    advances by forward Euler.

    Args:
        scenario: The experiment.
        controller: A registered name (``"aftsmc"``, ``"ctc"``, ...) or a controller
            built on ``scenario.nominal``.
        gains: Gains for a controller given by name.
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
            than the default run sampled mode only (:mod:`pinftc.plants.sampled`).

    Returns:
        The result, one sample per integration step plus the initial one.
    """
    ctrl = _resolve_controller(scenario, controller, gains)
    if not (isinstance(plant, str) and plant == "pinocchio"):
        from pinftc.plants import make_plant
        from pinftc.plants.sampled import run_sampled

        return run_sampled(
            scenario,
            ctrl,
            make_plant(plant),
            progress=progress,
            raise_on_divergence=raise_on_divergence,
        )
    loop = _ClosedLoop(scenario, ctrl)
    loop.use_kernels = loop.use_kernels and compiled
    tableau = get_integrator(scenario.integrator)
    h = float(scenario.step)
    n_steps = max(1, int(round(scenario.duration / h)))
    nq, nv, nz = scenario.robot.nq, scenario.robot.nv, ctrl.n_states
    q = scenario.robot.configuration(scenario.q0)
    y = np.concatenate((scenario.v0, ctrl.initial_state()))
    kernels = (
        _StageKernels.lower(loop)
        if compiled and _kernels.NUMBA_ENABLED and not isinstance(scenario.mode, SampledMode)
        else None
    )
    if kernels is not None:
        count, failure, fields = _run_compiled(kernels, loop, tableau, h, n_steps, q, y, progress)
    else:
        log = _Log.allocate(n_steps + 1, nq, nv, nz, ctrl.internal_names)
        if isinstance(scenario.mode, SampledMode):
            count, failure = _run_sampled(
                loop, scenario.mode, tableau, h, n_steps, q, y, log, progress
            )
        else:
            count, failure = _run_continuous(loop, tableau, h, n_steps, q, y, log, progress)
        fields = log.truncated(count)
    result = Result(
        **fields,
        state_layout={k: (s.start, s.stop) for k, s in ctrl.state_layout.items()},
        joint_names=scenario.robot.joint_names,
        controller=ctrl.describe(),
        scenario=scenario.to_dict(),
        fault_onset=loop.fault_model.first_onset,
    )
    if failure is not None:
        time, joint, reason = failure
        result.status = "diverged"
        result.message = (
            f"diverged at t = {time:.6g} s on joint {scenario.robot.joint_names[joint]!r}: {reason}"
        )
        if raise_on_divergence:
            raise DivergenceError(time, scenario.robot.joint_names[joint], reason, result)
    if progress is not None:
        progress(1.0)
    return result


def _check(v: Array, y: Array, bound: float) -> tuple[int, str] | None:
    """None if the state is fine, else (joint index, reason)."""
    if np.abs(v).max() <= bound and math.isfinite(y.sum()):
        return None
    bad_v = ~np.isfinite(v)
    if bad_v.any():
        return int(np.flatnonzero(bad_v)[0]), "non-finite velocity"
    over = np.abs(v) > bound
    if over.any():
        j = int(np.flatnonzero(over)[0])
        return j, f"|q̇| = {abs(v[j]):.4g} rad/s exceeds the bound {bound:g}"
    return 0, "non-finite controller state"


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
        tau, aux = ctrl.torque(t, qs, v, e1, e2, ad, z)
        tau_cmd, clipped = loop.saturate(tau)
        acc, tau_a = loop.forward_dynamics(t, qs, v, tau_cmd)
        de2 = acc - ad
        zdot = ctrl.state_derivative(aux, de2, z)
        if row >= 0:
            log.record(
                row,
                ctrl.internals(aux, de2, z),
                t=t,
                q=qs,
                v=v,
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
            inc = _combine(a_tab[i], derivs, i)
            qs = loop.integrate(q, h * inc[:nv])
            derivs[i] = evaluate(t + c_tab[i] * h, qs, y + h * inc[nv:], -1)
        inc = _combine(b_tab, derivs, stages)
        q = loop.integrate(q, h * inc[:nv])
        y = y + h * inc[nv:]
        bad = _check(y[:nv], y, bound)
        if bad is not None:
            return k + 1, ((k + 1) * h, bad[0], bad[1])
        if progress is not None and k % report_every == 0:
            progress(k / n_steps)
    evaluate(n_steps * h, q, y, n_steps)
    return n_steps + 1, None


def _combine(weights: Array, derivs: list[Array], count: int) -> Array:
    """Σ_j weights[j] D_j over the first ``count`` stages, skipping zero weights."""
    out: Array | None = None
    for j in range(count):
        w = weights[j]
        if w == 0.0:
            continue
        term = w * derivs[j]
        out = term if out is None else out + term
    return out if out is not None else np.zeros_like(derivs[0])


def _run_sampled(
    loop: _ClosedLoop,
    mode: SampledMode,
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
    v = y[:nv].copy()
    z = y[nv:].copy()
    period = mode.period
    ratio = max(1, int(round(period / h)))
    rng = np.random.default_rng(mode.seed)
    bound = loop.scenario.velocity_bound
    a_tab, b_tab, c_tab = tableau.a, tableau.b, tableau.c
    stages = tableau.stages
    report_every = max(1, n_steps // 100)
    v_meas_prev: Array | None = None
    a_filtered = np.zeros(nv)
    blend = period / (period + mode.acceleration_filter)
    tau_hold = np.zeros(nv)
    tau_raw = np.zeros(nv)
    clipped: Array | None = None
    internals: dict[str, Array] = {}

    def plant(t: float, qs: Array, vs: Array) -> tuple[Array, Array]:
        acc, tau_a = loop.forward_dynamics(t, qs, vs, tau_hold)
        return np.concatenate((vs, acc)), tau_a

    for k in range(n_steps + 1):
        t = k * h
        if k % ratio == 0 and k < n_steps:
            q_meas = (
                q
                if mode.position_noise == 0
                else loop.integrate(q, rng.normal(0.0, mode.position_noise, nv))
            )
            v_meas = v if mode.velocity_noise == 0 else v + rng.normal(0.0, mode.velocity_noise, nv)
            a_est = np.zeros(nv) if v_meas_prev is None else (v_meas - v_meas_prev) / period
            a_filtered = a_filtered + blend * (a_est - a_filtered)
            v_meas_prev = v_meas
            _, _, ad_m, e1_m, e2_m = loop.errors(t, q_meas, v_meas)
            tau_raw, aux = ctrl.torque(t, q_meas, v_meas, e1_m, e2_m, ad_m, z)
            tau_hold, clipped = loop.saturate(tau_raw)
            de2 = a_filtered - ad_m
            internals = ctrl.internals(aux, de2, z)
            z_next = z + period * ctrl.state_derivative(aux, de2, z)
        else:
            z_next = z
        qd, vd, ad, e1, e2 = loop.errors(t, q, v)
        d0, tau_a = plant(t, q, v)
        log.record(
            k,
            internals,
            t=t,
            q=q,
            v=v,
            a=d0[nv:],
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
        derivs: list[Array] = [d0] + [np.empty(0)] * (stages - 1)
        for i in range(1, stages):
            inc = _combine(a_tab[i], derivs, i)
            derivs[i] = plant(t + c_tab[i] * h, loop.integrate(q, h * inc[:nv]), v + h * inc[nv:])[
                0
            ]
        inc = _combine(b_tab, derivs, stages)
        q = loop.integrate(q, h * inc[:nv])
        v = v + h * inc[nv:]
        z = z_next
        bad = _check(v, np.concatenate((v, z)), bound)
        if bad is not None:
            return k + 1, ((k + 1) * h, bad[0], bad[1])
        if progress is not None and k % report_every == 0:
            progress(k / n_steps)
    return n_steps + 1, None


@dataclass(frozen=True)
class _StageKernels:
    """A run lowered to the parameter arrays of the compiled stage kernels (_kernels)."""

    law: int
    law_rows: Array
    ref_kind: int
    ref_rows: Array
    limits: Array
    fault_times: Array
    fault_rows: Array
    disturbance_rows: Array
    friction_rows: Array

    @classmethod
    def lower(cls, loop: _ClosedLoop) -> _StageKernels | None:
        """The compiled form of ``loop``, or None when some part has none.

        Only exact types are lowered (here and in the ``_lower_*`` helpers): a subclass may
        override the behaviour the kernels reimplement, so it goes through the generic path.
        """
        if not loop.euclidean or loop.compiled_reference is None or loop.compiled_plant is None:
            return None
        law = _lower_law(loop.controller, loop.nv)
        if law is None:
            return None
        limits = np.zeros(0) if loop.limits is None else np.asarray(loop.limits, dtype=float)
        return cls(*law, *loop.compiled_reference, limits, *loop.compiled_plant)


def _lower_law(ctrl: Controller, n: int) -> tuple[int, Array] | None:
    """(law code, parameter rows) of the built-in laws, else None."""
    if type(ctrl) is AFTSMC:
        return _kernels.LAW_AFTSMC, np.ascontiguousarray(ctrl.law_rows(), dtype=float)
    if type(ctrl) is ComputedTorque:
        gains = cast(ComputedTorqueGains, ctrl.gains)
        rows = np.array([as_joint_vector("kp", gains.kp, n), as_joint_vector("kd", gains.kd, n)])
        return _kernels.LAW_CTC, rows
    return None


def _lower_reference(ref: Any, n: int) -> tuple[int, Array] | None:
    """(reference code, parameter rows) for :func:`_kernels.reference_values`, else None."""
    if type(ref) is SinusoidalReference:
        rows = [ref.amplitude, ref.frequency, ref.phase, ref.offset]
        return _kernels.REF_SINUSOID, np.array(rows, dtype=float)
    if type(ref) is MinimumJerkReference:
        rows = [ref.start, ref.goal, np.full(n, ref.duration), np.full(n, ref.t_start)]
        return _kernels.REF_MINIMUM_JERK, np.array(rows, dtype=float)
    return None


def _lower_plant(loop: _ClosedLoop) -> tuple[Array, Array, Array, Array] | None:
    """(fault times, fault rows, disturbance rows, friction rows) for the plant kernels."""
    n = loop.nv
    faults = _lower_faults(loop.fault_model, n)
    if faults is None:
        return None
    dist = loop.disturbance
    if type(dist) is NoDisturbance:
        disturbance_rows = np.zeros((0, n))
    elif type(dist) is SinusoidalDisturbance:
        disturbance_rows = np.array([dist.amplitude, dist.frequency, dist.phase], dtype=float)
    else:
        return None
    friction = loop.friction
    if friction is None:
        friction_rows = np.zeros((0, n))
    elif type(friction) is Friction:
        rows = [friction.viscous, friction.coulomb, np.full(n, friction.smoothing_velocity)]
        friction_rows = np.array(rows, dtype=float)
    else:
        return None
    return faults[0], faults[1], disturbance_rows, friction_rows


def _lower_faults(fault_model: FaultModel, n: int) -> tuple[Array, Array] | None:
    """([kind, T_k, ι] per fault, [mask, κ or b] per fault), or None if not lowerable."""
    times = np.zeros((len(fault_model.faults), 3))
    rows = np.zeros((len(fault_model.faults), 2, n))
    for i, (fault, mask) in enumerate(zip(fault_model.faults, fault_model.masks, strict=True)):
        if type(fault) is LossOfEffectiveness:
            kind, value = 0.0, np.broadcast_to(np.asarray(fault.kappa, dtype=float), (n,))
        elif type(fault) is Bias and not callable(fault.bias):
            kind, value = 1.0, np.broadcast_to(np.asarray(fault.bias, dtype=float), (n,))
        else:
            return None
        times[i] = (kind, fault.onset, fault.rate)
        rows[i, 0] = mask
        rows[i, 1] = value
    return times, rows


def _run_compiled(
    kernels: _StageKernels,
    loop: _ClosedLoop,
    tableau: ButcherTableau,
    h: float,
    n_steps: int,
    q: Array,
    y: Array,
    progress: ProgressCallback | None,
) -> tuple[int, tuple[float, int, str] | None, dict[str, Any]]:
    """Continuous mode on the compiled stage kernels (see the module docstring).

    Returns:
        (samples written, failure or None, the Result's array fields).
    """
    n = loop.nv
    ctrl = loop.controller
    nz = ctrl.n_states
    nx = 2 * n + nz
    stages = tableau.stages
    x = np.empty((1, nx))
    x[0, :n] = q
    x[0, n:] = y
    derivs = np.zeros((stages, 1, nx))
    ws = np.zeros((1, nx + len(_kernels.WS_BLOCKS) * n))
    n_internal = len(ctrl.internal_names)
    log = np.full((n_steps + 1, 1, 1 + len(_kernels.LOG_BLOCKS) * n + nz + n_internal * n), np.nan)

    def block(name: str) -> Array:
        start = nx + _kernels.WS_BLOCKS.index(name) * n
        return ws[0, start : start + n]

    # Views Pinocchio reads; the kernels write into them in place.
    q_stage, v_stage, a_cmd, total = ws[0, :n], ws[0, n : 2 * n], block("a_cmd"), block("total")
    # Bind everything the hot loop touches to locals.
    stage_command, plant_input = _kernels.stage_command, _kernels.plant_input
    stage_derivative, step_update = _kernels.stage_derivative, _kernels.step_update
    rnea, aba = pin.rnea, pin.aba
    nominal = ctrl.nominal.model
    nominal_data = nominal.createData()
    plant, plant_data = loop.model, loop.data
    law, law_rows, ref_kind, ref_rows = (
        kernels.law,
        kernels.law_rows,
        kernels.ref_kind,
        kernels.ref_rows,
    )
    limits, fault_times, fault_rows = kernels.limits, kernels.fault_times, kernels.fault_rows
    disturbance_rows, friction_rows = kernels.disturbance_rows, kernels.friction_rows
    a_tab = [np.ascontiguousarray(row, dtype=float) for row in tableau.a]
    b_tab = np.ascontiguousarray(tableau.b, dtype=float)
    c_tab = [float(c) for c in tableau.c]
    bound = float(loop.scenario.velocity_bound)
    report_every = max(1, n_steps // 100)

    def evaluate(stage: int, t: float, row: int) -> None:
        stage_command(stage, t, h, x, derivs, a_tab[stage], ws, law, law_rows, ref_kind, ref_rows)
        tau = rnea(nominal, nominal_data, q_stage, v_stage, a_cmd)
        plant_input(t, tau, ws, limits, fault_times, fault_rows, disturbance_rows, friction_rows)
        acc = aba(plant, plant_data, q_stage, v_stage, total)
        stage_derivative(stage, acc, ws, derivs, law, law_rows, log, row, t)

    count, failure = n_steps + 1, None
    for k in range(n_steps):
        t = k * h
        evaluate(0, t, k)
        for i in range(1, stages):
            evaluate(i, t + c_tab[i] * h, -1)
        if step_update(h, x, derivs, b_tab, n, bound):
            bad = _check(x[0, n : 2 * n], x[0, n:], bound)
            joint, reason = bad if bad is not None else (0, "non-finite state")
            count, failure = k + 1, ((k + 1) * h, joint, reason)
            break
        if progress is not None and k % report_every == 0:
            progress(k / n_steps)
    else:
        evaluate(0, n_steps * h, n_steps)
    return count, failure, _log_fields(log[:count, 0], n, nz, ctrl.internal_names)


def _log_fields(log: Array, n: int, nz: int, internal_names: tuple[str, ...]) -> dict[str, Any]:
    """Split the compiled path's log matrix into the Result's arrays (copies)."""
    names = (*ARRAY_FIELDS, *internal_names)
    widths = (1, *(n,) * len(_kernels.LOG_BLOCKS), nz, *(n,) * len(internal_names))
    fields: dict[str, Any] = {}
    start = 0
    for name, width in zip(names, widths, strict=True):
        fields[name] = log[:, start : start + width].copy()
        start += width
    fields["t"] = fields["t"][:, 0]
    fields["saturated"] = fields["saturated"] != 0.0
    fields["internals"] = {name: fields.pop(name) for name in internal_names}
    return fields
