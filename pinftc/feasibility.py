"""Can any controller hold this fault? The torque-feasibility check of (S26), docs/method.md.

Along the reference the plant needs ``τ_req(t) = RNEA_true(q_d, q̇_d, q̈_d) + F(q̇_d)``
(the torque that makes it follow q_d exactly). After the faults (S23) the actuator of joint
i can deliver ``(1 − Σκ_i ω(t)) τ + b_i(t)`` with ``|τ| ≤ τ̄_i`` for the additive kinds, 0
for float, the held torque for lock-in-place (taken as ``τ_req(T_k)``, the torque needed at
the onset, or at the start of each window of an intermittent one) and ``σ_i τ̄_i`` for
hard-over. The margin

    μ_i(t) = (1 − Σκ_i ω(t)) τ̄_i − |τ_req,i(t) − b_i(t)| − max|τ_d,i|      (additive kinds)
    μ_i(t) = −|τ_req,i(t) − τ_held,i| − max|τ_d,i|                         (overriding kinds)

is the torque left (N m) after the worst disturbance; the scenario is infeasible on joint
i if ``min_t μ_i < 0``. The check covers the whole run (before the onset the healthy range
applies, so an arm that cannot follow its reference even without a fault is reported too).
``τ̄`` is the scenario's saturation limit; without saturation it is infinite for the
additive kinds (only float, lock-in-place and hard-over can then be infeasible), and
hard-over uses the URDF effort. Sensor faults (S24) do not change what the actuators can
deliver and are ignored here.

A user-defined fault (:class:`~pinftc.faults.CustomFault`, or a :class:`~pinftc.faults.Bias`
given as a function) cannot be evaluated in advance. The check then says so instead of
guessing: ``Feasibility.unchecked`` lists those faults with the reason,
``Feasibility.checked`` is False and ``Feasibility.feasible`` is ``None`` ("not
checked") — unless a joint that no unevaluated fault touches is already infeasible, which
is then reported as ``False``. Where every fault was evaluated ``feasible`` is a plain bool.

Sampling: every ``max(step, duration / 4000)`` s plus each fault onset, and ``max|τ_d,i|``
is the sinusoid's amplitude (exact) or, for other disturbances, the largest value sampled
along the reference.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from pinftc.disturbance import Disturbance, Friction, NoDisturbance, SinusoidalDisturbance
from pinftc.errors import ParameterError
from pinftc.faults import (
    AdditiveFault,
    Bias,
    CustomFault,
    Drift,
    Fault,
    HardOver,
    Intermittent,
    LockInPlace,
    LossOfEffectiveness,
    OverridingFault,
)
from pinftc.reference import SharedPerReference

if TYPE_CHECKING:
    from pinftc.reference import Reference
    from pinftc.robot import RobotModel
    from pinftc.scenario import Scenario

__all__ = ["Feasibility", "ReferenceTorques", "feasibility"]

Array = np.ndarray

_MAX_SAMPLES = 4000


@dataclass(frozen=True)
class Feasibility:
    """The outcome of :func:`feasibility` (S26).

    Attributes:
        feasible: True when every joint's margin stays >= 0 over the run; False when some
            joint's margin goes negative (on a joint no unevaluated fault touches); None
            ("not checked") when a fault could not be evaluated (see ``unchecked``) and no
            joint is known to be infeasible. Always a bool when ``checked``.
        joint_names: Joints, in velocity order.
        margin: Per joint, min over the run of μ_i [N m] (inf: unlimited).
        margin_percent: ``margin`` as % of the effort limit τ̄_i (NaN where τ̄_i is inf).
        worst_time: Per joint, the time of the smallest margin [s].
        limits: τ̄ per joint [N m] (inf: no saturation).
        t: Sample times [s].
        margins: μ_i(t), shape (len(t), nv) [N m].
        required: τ_req(t), shape (len(t), nv) [N m].
        unchecked: The faults left out of the margins, each as "<fault>: <reason>"
            (empty: every fault was evaluated).
    """

    feasible: bool | None
    joint_names: tuple[str, ...]
    margin: Array
    margin_percent: Array
    worst_time: Array
    limits: Array
    t: Array
    margins: Array
    required: Array
    unchecked: tuple[str, ...] = ()

    @property
    def checked(self) -> bool:
        """True when every fault was evaluated (then ``feasible`` is a bool)."""
        return not self.unchecked

    @property
    def worst_joint(self) -> str:
        """The joint with the smallest margin (in % of its limit where limits are finite)."""
        return self.joint_names[self._worst]

    @property
    def worst_margin(self) -> float:
        """Its margin [N m]."""
        return float(self.margin[self._worst])

    @property
    def worst_margin_percent(self) -> float:
        """Its margin in % of its effort limit (NaN without a finite limit)."""
        return float(self.margin_percent[self._worst])

    @property
    def worst_at(self) -> float:
        """The time of its smallest margin [s]."""
        return float(self.worst_time[self._worst])

    @property
    def _worst(self) -> int:
        if np.any(np.isfinite(self.margin_percent)):
            key = np.where(np.isfinite(self.margin_percent), self.margin_percent, np.inf)
            negative = self.margin < 0
            if np.any(negative & ~np.isfinite(self.margin_percent)):  # unlimited joints failing
                return int(np.argmin(np.where(negative, self.margin, np.inf)))
            return int(np.argmin(key))
        return int(np.argmin(self.margin))

    def summary(self) -> str:
        """One line for ``pinftc run`` and reports."""
        pct = self.worst_margin_percent
        pct_text = "" if not math.isfinite(pct) else f" = {pct:+.1f} % of its limit"
        where = f"joint {self.worst_joint!r} at t = {self.worst_at:.3g} s"
        if self.feasible is None:
            return f"feasibility (S26): not checked: {'; '.join(self.unchecked)}"
        if self.feasible:
            if not math.isfinite(self.worst_margin):
                return "feasibility (S26): feasible (no effort limits, no overriding fault)"
            return (
                f"feasibility (S26): feasible, worst margin {self.worst_margin:.4g} N m"
                f"{pct_text} ({where})"
            )
        return (
            f"feasibility (S26): INFEASIBLE on {where}: the faulty actuator falls "
            f"{-self.worst_margin:.4g} N m short{pct_text}; no controller can track this "
            "reference, so a failure here is not the controller's"
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable summary (no per-sample arrays; inf and NaN become None)."""

        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {
            "feasible": self.feasible,
            "checked": self.checked,
            "unchecked": list(self.unchecked),
            "worst_joint": self.worst_joint,
            "worst_time": num(self.worst_at),
            "worst_margin": num(self.worst_margin),
            "worst_margin_percent": num(self.worst_margin_percent),
            "margin": {j: num(m) for j, m in zip(self.joint_names, self.margin, strict=True)},
            "margin_percent": {
                j: num(m) for j, m in zip(self.joint_names, self.margin_percent, strict=True)
            },
            "summary": self.summary(),
        }


def _disturbance_bound(dist: Disturbance, times: Array, configurations: Array, v: Array) -> Array:
    """max_t |τ_d,i| along the reference: the amplitude of a sinusoid, else the sampled max."""
    if type(dist) is NoDisturbance:
        return np.zeros(v.shape[1])
    if type(dist) is SinusoidalDisturbance:
        return np.abs(np.asarray(dist.amplitude, dtype=float))
    values = [
        np.abs(dist(float(t), q, w)) for t, q, w in zip(times, configurations, v, strict=True)
    ]
    return np.max(values, axis=0)


def _active(fault: Fault, times: Array) -> Array:
    """fault.active(t) at every time, (T,) booleans (vectorised for the plain onset rule)."""
    if type(fault).active is Fault.active:
        return times >= fault.onset
    return np.array([fault.active(float(t)) for t in times], dtype=bool)


def _omega(fault: Fault, times: Array) -> Array:
    """fault.omega(t) at every time, (T,) (vectorised for the plain ω of S3)."""
    if type(fault).omega is Fault.omega:
        after = times >= fault.onset
        if math.isinf(fault.rate):
            return after.astype(float)
        out = np.zeros(times.size)
        # math.expm1, as the simulation's ω (S3); only after the onset (no overflow before)
        out[after] = [-math.expm1(-fault.rate * (t - fault.onset)) for t in times[after]]
        return out
    return np.array([fault.omega(float(t)) for t in times])


def _signatures(
    fault: AdditiveFault, times: Array, configurations: Array, v: Array, tau: Array
) -> Array:
    """ψ at the given samples, (R, nv): vectorised for Bias and Drift, else one call each."""
    rows = tau.shape
    if type(fault) is Bias and not callable(fault.bias):
        return np.broadcast_to(np.asarray(fault.bias, dtype=float), rows)
    if type(fault) is Drift:
        cap = np.asarray(fault.cap, dtype=float)
        slope = np.asarray(fault.slope, dtype=float)
        return np.broadcast_to(np.clip(slope * (times[:, None] - fault.onset), -cap, cap), rows)
    return np.array(
        [
            fault.signature(float(t), q, w, u)
            for t, q, w, u in zip(times, configurations, v, tau, strict=True)
        ]
    ).reshape(rows)


def _unevaluable(fault: Fault) -> str | None:
    """Why the actuator torque of ``fault`` cannot be known in advance (None: it can)."""
    if isinstance(fault, CustomFault):
        return "a user-defined Python function, its torque is not known in advance"
    if isinstance(fault, Bias) and callable(fault.bias):
        return "a bias given as a function, its torque is not known in advance"
    return None


def _fault_name(fault: Fault) -> str:
    label = getattr(fault, "label", None)
    return f"{fault.kind} {label!r}" if isinstance(fault, CustomFault) else fault.kind


def _inner(fault: Fault) -> Fault:
    return fault.inner if isinstance(fault, Intermittent) else fault


class ReferenceTorques:
    """The reference and its inverse dynamics on a time grid, computed once per arm.

    :func:`feasibility` of many runs on one arm and one reference (a batch, whose runs
    differ in faults or gains) shares them (:class:`~pinftc.reference.SharedPerReference`:
    the plant model, the reference and the grid). References without a
    :func:`~pinftc.reference.parameter_key` are sampled every time.
    """

    def __init__(self) -> None:
        self._shared = SharedPerReference()

    def __call__(
        self, robot: RobotModel, reference: Reference, times: Array
    ) -> tuple[Array, Array, Array, Array]:
        """(q_d, q̇_d, q̈_d, RNEA(q_d, q̇_d, q̈_d)) at ``times``, each (len(times), nv)."""

        def compute() -> tuple[Array, Array, Array, Array]:
            values = _reference_torques(robot, reference, times)
            for array in values:
                array.setflags(write=False)  # shared by every run that gets it
            return values

        grid = np.asarray(times, dtype=float)
        values = self._shared.get(reference, robot.model, grid.tobytes(), compute)
        return cast(tuple[Array, Array, Array, Array], values)


def _reference_torques(
    robot: RobotModel, reference: Reference, times: Array
) -> tuple[Array, Array, Array, Array]:
    qd, vd, ad = reference.sample(times)
    return qd, vd, ad, robot.inverse_dynamics(qd, vd, ad)


def feasibility(
    scenario: Scenario, reference_torques: ReferenceTorques | None = None
) -> Feasibility:
    """The torque-feasibility check of (S26) for ``scenario`` (see the module docstring).

    Args:
        scenario: The run to check (plant, reference, faults, disturbance, friction,
            saturation).
        reference_torques: Shares the reference's inverse dynamics between calls
            (:func:`pinftc.simulate_batch` passes one per batch); default: computed here.

    Returns:
        A :class:`Feasibility`.

    Raises:
        ParameterError: ``scenario`` is not a Scenario, or ``reference_torques`` is neither
            None nor a :class:`ReferenceTorques`.
    """
    from pinftc.scenario import Scenario  # lazy: the scenario module imports this one's users

    if not isinstance(scenario, Scenario):
        raise ParameterError("scenario", scenario, "a pinftc.Scenario")
    if reference_torques is not None and not isinstance(reference_torques, ReferenceTorques):
        raise ParameterError("reference_torques", reference_torques, "None or a ReferenceTorques")
    robot = scenario.robot
    nv = robot.nv
    duration = float(scenario.duration)
    dt = max(float(scenario.step), duration / _MAX_SAMPLES)
    grid = np.arange(0.0, duration + 0.5 * dt, dt)
    fault_model = scenario.fault_model()
    onsets = [f.onset for f in fault_model.faults if f.onset <= duration]
    onsets += [  # intermittent windows' starts: each activation is sampled at its start
        a
        for f in fault_model.faults
        if isinstance(f, Intermittent) and f.windows is not None
        for a, _ in cast(tuple[tuple[float, float], ...], f.windows)
        if f.onset <= a <= duration
    ]
    # The grid, shared between runs, and the onsets off it, this run's own; in time order.
    extra = np.setdiff1d(np.asarray(onsets, dtype=float), grid)
    qd, vd, ad, required = (reference_torques or _reference_torques)(
        robot, scenario.reference, grid
    )
    times = grid
    if extra.size:
        more = _reference_torques(robot, scenario.reference, extra)
        order = np.argsort(np.concatenate((grid, extra)), kind="stable")
        times = np.concatenate((grid, extra))[order]
        qd, vd, ad, required = (
            np.concatenate((a, b))[order] for a, b in zip((qd, vd, ad, required), more, strict=True)
        )
    friction = scenario.friction
    if friction is not None and not friction.is_zero:
        if type(friction) is Friction:  # its formula is element-wise: the whole grid at once
            required = required + friction(vd)
        else:  # a subclass may expect one sample (nv,) at a time
            required = required + np.array([friction(row) for row in vd]).reshape(vd.shape)
    # Configurations (nq per sample) for the user functions that take q.
    configurations = robot.configurations(qd)
    d_max = _disturbance_bound(cast(Disturbance, scenario.disturbance), times, configurations, vd)
    sat = scenario.torque_limits()
    limits = np.full(nv, np.inf) if sat is None else np.asarray(sat, dtype=float)
    effort = fault_model.limits  # hard-over: the saturation limit, else the URDF effort
    kappa = np.zeros((times.size, nv))
    bias = np.zeros((times.size, nv))
    override = np.full((times.size, nv), np.nan)  # the held/forced torque, NaN: none
    unchecked: list[str] = []
    unknown = np.zeros(nv, dtype=bool)  # joints an unevaluated fault touches
    for fault, mask in zip(fault_model.faults, fault_model.masks, strict=True):
        inner = _inner(fault)
        if inner.acts_on == "sensor":
            continue
        reason = _unevaluable(inner)
        if reason is not None:
            if fault.onset <= duration:
                unchecked.append(f"{_fault_name(inner)}: {reason}")
                unknown |= mask > 0
            continue
        on = _active(fault, times)
        if isinstance(inner, OverridingFault):
            cols = mask > 0
            # Each activation (one for a plain fault, one per window for an intermittent
            # one) holds the torque needed at its start (S23).
            starts = np.flatnonzero(on & ~np.concatenate([[False], on[:-1]]))
            if not starts.size:  # never active within the run
                continue
            ends = np.append(starts[1:], times.size)
            for k0, k1 in zip(starts.tolist(), ends.tolist(), strict=True):
                held = required[k0]
                if isinstance(inner, LockInPlace):
                    value = held
                elif isinstance(inner, HardOver):
                    value = inner.override(held, effort)
                else:  # float
                    value = np.zeros(nv)
                rows = k0 + np.flatnonzero(on[k0:k1])
                override[np.ix_(rows, cols)] = value[cols]  # later in the list wins (S23)
            continue
        omega = _omega(fault, times) * on
        if isinstance(inner, LossOfEffectiveness):
            kappa += omega[:, None] * mask * np.asarray(inner.kappa, dtype=float)
        elif isinstance(inner, (Bias, Drift)):
            rows = np.flatnonzero(on)
            psi = _signatures(
                cast(AdditiveFault, inner),
                times[rows],
                configurations[rows],
                vd[rows],
                required[rows],
            )
            bias[rows] += omega[rows, None] * mask * psi
    with np.errstate(invalid="ignore"):
        additive = (1.0 - kappa) * limits - np.abs(required - bias) - d_max
        overridden = -np.abs(required - override) - d_max
    margins = np.where(np.isnan(override), additive, overridden)
    worst_rows = np.argmin(margins, axis=0)
    margin = margins[worst_rows, np.arange(nv)]
    percent_base = np.where(np.isfinite(limits), limits, effort)
    with np.errstate(invalid="ignore", divide="ignore"):
        percent = np.where(np.isfinite(percent_base), 100.0 * margin / percent_base, np.nan)
    percent = np.where(np.isfinite(margin), percent, np.nan)
    known_bad = bool(np.any((margin < 0) & ~unknown))
    verdict: bool | None = bool(np.all(margin >= 0))
    if unchecked and not known_bad:
        verdict = None
    return Feasibility(
        feasible=verdict,
        joint_names=robot.joint_names,
        margin=margin,
        margin_percent=percent,
        worst_time=times[worst_rows],
        limits=limits,
        t=times,
        margins=margins,
        required=required,
        unchecked=tuple(unchecked),
    )
