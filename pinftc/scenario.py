"""A scenario: everything about a run except the controller (docs/method.md §§1, 7, 8).

Plant and nominal models, reference, initial state, faults, disturbance, friction,
duration, integrator and step, continuous or sampled mode, saturation and metric
parameters. :func:`paper_scenario` builds the paper's experiment.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, cast

import numpy as np

from pinftc._scenario_decode import build_scenario
from pinftc._validation import is_real
from pinftc.disturbance import Disturbance, Friction, NoDisturbance
from pinftc.errors import PinftcError, PinftcWarning, ScenarioError
from pinftc.faults import Fault, FaultModel
from pinftc.fdi import MomentumObserver
from pinftc.integrators import INTEGRATORS
from pinftc.limits import warn_initial_limits, warn_reference_limits
from pinftc.metrics import MetricsConfig
from pinftc.outcome import Criteria
from pinftc.reference import HoldReference, Reference
from pinftc.robot import RobotModel
from pinftc.sampled_mode import SampledMode

__all__ = ["MAX_LOG_BYTES", "SampledMode", "Scenario"]

Array = np.ndarray

MAX_LOG_BYTES = 4 * 2**30
"""Largest sample log a scenario may ask for [bytes] (4 GiB).

A run stores every integration step (:class:`pinftc.Result`), so ``duration / step``
samples of about ``8 (13 nv + nq + 2)`` bytes each (time, state, reference, torques,
errors, the controller state and its internals); a scenario whose log would be larger is
refused before anything is allocated (a 1e6 s run at h = 1e-6 s would need petabytes).
"""


def warn_never_active(
    faults: Sequence[Fault], detector: MomentumObserver | None, duration: float
) -> None:
    """A :class:`PinftcWarning` per fault or detector that cannot act within ``[0, T)``.

    A run integrates over ``[0, T)`` (T = ``duration`` [s]): a fault whose onset T_k is at
    or after T, or whose intermittent windows ``[t_a, t_b)`` (S23) all lie outside
    ``[T_k, T)``, never changes a torque or a reading; a window starting at or after T is
    never used; a detector armed at or after T ((S25), ``calibration_start``) never detects.
    Such a scenario is valid (a campaign axis may reach past the end), so this warns only,
    where a user chose the parts: ``pinftc run FILE`` (``--duration`` may cut a fault off)
    and campaign resolution (once per level), not each time a scenario is built, loaded
    or rebuilt from a result.
    """
    for i, fault in enumerate(faults):
        where = f"faults[{i}] ({fault.kind})"
        if fault.onset >= duration:
            _never(
                f"{where} starts at onset = {fault.onset:g} s, at or after the end "
                f"(duration = {duration:g} s): it never acts"
            )
            continue
        windows = getattr(fault, "windows", None)
        if not windows:
            continue
        used = [(a, b) for a, b in windows if max(a, fault.onset) < min(b, duration)]
        late = [[a, b] for a, b in windows if a >= duration]
        if not used:
            _never(
                f"{where}: none of its windows {[list(w) for w in windows]} [s] overlaps "
                f"[onset, duration) = [{fault.onset:g}, {duration:g}) s: it never acts"
            )
        elif late:
            _never(
                f"{where}: windows {late} [s] start at or after the end "
                f"(duration = {duration:g} s) and are never used"
            )
    start = None if detector is None else detector.calibration_start
    if start is not None and start >= duration:
        _never(
            f"detector arms at calibration_start = {start:g} s, at or after the end "
            f"(duration = {duration:g} s): it never detects"
        )


def _never(message: str) -> None:
    warnings.warn(message, PinftcWarning, stacklevel=3)


@dataclass(frozen=True)
class Scenario:
    """One closed-loop experiment, controller aside.

    Attributes:
        robot: The plant (true model).
        nominal: The controller's model.
        reference: Desired trajectory (joint angles). None (no tracking reference) becomes a
            :class:`~pinftc.reference.HoldReference` at q0, for
            :class:`~pinftc.controllers.open_loop.ZeroTorque` or ``OpenLoop`` runs.
        q0: Initial joint angles [rad] (length nv; mapped to a configuration).
        v0: Initial joint velocities [rad/s].
        duration: T [s].
        step: Integration step h [s].
        integrator: ``euler``, ``bs3`` or ``rk4``.
        faults: Actuator faults (S2, S3).
        disturbance: τ_d (S1).
        friction: F(q̇) (S1); None for none.
        mode: ``"continuous"`` or a :class:`SampledMode`.
        saturation: None, ``"urdf"`` (effort limits) or a per-joint limit [N m].
        velocity_bound: Divergence bound on max |q̇_i| [rad/s].
        metrics: Metric parameters (docs/method.md §8).
        name: Label for reports.
        detector: Fault detection and isolation beside the controller (S25), e.g.
            :class:`pinftc.fdi.MomentumObserver`; None (default) for none.
        criteria: What counts as recovered (:mod:`pinftc.outcome`).
    """

    robot: RobotModel
    nominal: RobotModel
    reference: Reference
    q0: Array
    v0: Array
    duration: float = 10.0
    step: float = 5e-4
    integrator: str = "bs3"
    faults: tuple[Fault, ...] = ()
    disturbance: Disturbance | None = field(default_factory=NoDisturbance)
    friction: Friction | None = None
    mode: Literal["continuous"] | SampledMode = "continuous"
    saturation: None | Literal["urdf"] | Sequence[float] | Array = None
    velocity_bound: float = 1e4
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    name: str = "custom"
    detector: MomentumObserver | None = None
    criteria: Criteria = field(default_factory=Criteria)

    def __post_init__(self) -> None:
        faults = self.faults
        if isinstance(faults, Fault):  # one fault given without a list
            faults = (faults,)
        elif not isinstance(faults, (list, tuple)):
            raise ScenarioError([f"faults must be a list of Fault, got {faults!r}"])
        object.__setattr__(self, "faults", tuple(faults))
        if self.disturbance is None:  # like friction=None: none
            object.__setattr__(self, "disturbance", NoDisturbance())
        for name in ("q0", "v0"):
            arr = _float_vector(getattr(self, name))
            if arr is not None:  # else problems() reports it
                object.__setattr__(self, name, arr)
        if self.reference is None and isinstance(self.q0, np.ndarray):
            object.__setattr__(self, "reference", HoldReference(self.q0))
        problems = self.problems()
        if problems:
            raise ScenarioError(problems)
        warn_reference_limits(self.robot, self.reference, self.duration)
        warn_initial_limits(self.robot, self.q0)

    def problems(self) -> list[str]:
        """Every invalid field, as ``field: message`` strings (empty when valid)."""
        out: list[str] = []
        nv = self.robot.nv
        if self.nominal.joint_names != self.robot.joint_names:
            out.append(
                f"nominal: joints {list(self.nominal.joint_names)} differ from the plant's "
                f"{list(self.robot.joint_names)}"
            )
        for name in ("q0", "v0"):
            arr = _float_vector(getattr(self, name))
            if arr is None:
                out.append(f"{name} must be {nv} numbers, got {getattr(self, name)!r}")
            elif arr.shape != (nv,):
                out.append(f"{name} must have {nv} entries (one per joint), got {arr.size}")
            elif not np.all(np.isfinite(arr)):
                out.append(f"{name} must be finite, got {arr.tolist()}")
        if getattr(self.reference, "n", nv) != nv:
            out.append(f"reference must have {nv} joints, got {self.reference.n}")
        else:
            out += _reference_problems(self.reference, nv)
        times_ok = True
        for name in ("duration", "step", "velocity_bound"):
            value = getattr(self, name)
            if not (is_real(value) and math.isfinite(value) and value > 0):
                out.append(f"{name} must be a finite number > 0, got {value!r}")
                times_ok = times_ok and name == "velocity_bound"
        if times_ok:
            out += _time_grid_problems(float(self.duration), float(self.step), self.robot)
        if not isinstance(self.name, str):
            out.append(f"name must be a string, got {self.name!r}")
        if not isinstance(self.metrics, MetricsConfig):
            out.append(f"metrics must be a MetricsConfig, got {self.metrics!r}")
        if self.integrator not in INTEGRATORS:
            valid = ", ".join(sorted(INTEGRATORS))
            out.append(f"integrator must be one of {valid}, got {self.integrator!r}")
        if isinstance(self.mode, SampledMode):
            mode_problems = self.mode.problems(self.step)
            out += mode_problems
            if not mode_problems and times_ok and self.mode.period >= self.duration:
                # The controller would update once, at t = 0, and hold that torque to the end.
                out.append(
                    f"mode.period must be < duration ({self.duration:g} s): the controller "
                    f"would update only once, at t = 0; got {self.mode.period:g}"
                )
        elif self.mode != "continuous":
            out.append(f"mode must be 'continuous' or a SampledMode, got {self.mode!r}")
        for i, fault in enumerate(self.faults):
            if not isinstance(fault, Fault):
                out.append(f"faults[{i}] must be a Fault, got {type(fault).__name__}")
                continue
            try:
                FaultModel.build(self.robot, [fault], self._fault_limits())
            except PinftcError as exc:
                out.append(f"faults[{i}]: {exc}")
        if not out and len(self.faults) > 1:
            try:  # together: the κ on one joint must not sum past 1 (S23)
                self.fault_model()
            except PinftcError as exc:
                out.append(f"faults: {exc}")
        if self.detector is not None:
            out += _part_problems("detector", self.detector, MomentumObserver, nv)
        out += _part_problems("disturbance", self.disturbance, Disturbance, nv)
        if self.friction is not None and np.asarray(self.friction.viscous).shape != (nv,):
            out.append(f"friction must have {nv} entries")
        if self.saturation is not None and not (
            isinstance(self.saturation, str) and self.saturation == "urdf"
        ):
            if isinstance(self.saturation, str):
                out.append(
                    f"saturation must be None, 'urdf' or {nv} limits, got {self.saturation!r}"
                )
            else:
                limits = _float_vector(self.saturation)
                if limits is None:
                    out.append(f"saturation must be {nv} limits > 0 [N m], got {self.saturation!r}")
                elif limits.shape != (nv,) or not np.all(limits > 0):
                    out.append(f"saturation must be {nv} limits > 0 [N m], got {limits.tolist()}")
        if not isinstance(self.criteria, Criteria):
            out.append(f"criteria must be a Criteria, got {self.criteria!r}")
        return out

    def torque_limits(self) -> Array | None:
        """Saturation limits [N m] per joint, or None (URDF limits of 0 mean none)."""
        if self.saturation is None:
            return None
        if isinstance(self.saturation, str):
            limits = self.robot.effort_limit.copy()
            limits[~(limits > 0)] = np.inf
            return limits
        return np.asarray(self.saturation, dtype=float).reshape(-1)

    def fault_model(self) -> FaultModel:
        """The faults resolved against the plant (a new one per run: it keeps τ(T_k⁻))."""
        return FaultModel.build(self.robot, self.faults, self._fault_limits())

    def _fault_limits(self) -> Array | None:
        """τ̄ of (S23): the saturation limits when given, else the URDF efforts (None)."""
        try:
            return self.torque_limits()
        except (TypeError, ValueError):  # an invalid saturation is reported by problems()
            return None

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario, JSON-serialisable (written beside every result)."""
        mode: Any = (
            {"kind": "continuous"}
            if self.mode == "continuous"
            else {"kind": "sampled", **self.mode.__dict__}
        )
        limits = self.torque_limits()
        return {
            "name": self.name,
            "robot": {
                "name": self.robot.name,
                "urdf": str(self.robot.urdf_path),
                "joints": list(self.robot.joint_names),
                "nq": self.robot.nq,
                "nv": self.robot.nv,
                "gravity": self.robot.gravity,
                "locked_joints": list(self.robot.locked_joints),
                "package_dirs": list(self.robot.user_package_dirs),
                "inertia_scale": self.robot.inertia_scale,
            },
            "nominal": {
                "name": self.nominal.name,
                "urdf": str(self.nominal.urdf_path),
                "inertia_scale": self.nominal.inertia_scale,
            },
            "reference": self.reference.to_dict(),
            "q0": self.q0.tolist(),
            "v0": self.v0.tolist(),
            "duration": self.duration,
            "step": self.step,
            "integrator": self.integrator,
            "faults": [f.to_dict() for f in self.faults],
            "disturbance": cast(Disturbance, self.disturbance).to_dict(),
            "friction": None if self.friction is None else self.friction.to_dict(),
            "mode": mode,
            "saturation": None
            if limits is None
            else [None if math.isinf(x) else x for x in limits],
            "velocity_bound": self.velocity_bound,
            "metrics": self.metrics.__dict__,
            "detector": None if self.detector is None else self.detector.to_dict(),
            "criteria": self.criteria.to_dict(),
        }

    @classmethod
    def from_dict(
        cls,
        data: Mapping[str, Any],
        *,
        package_dirs: Sequence[str | os.PathLike[str]] = (),
        result_dir: str | os.PathLike[str] | None = None,
    ) -> Scenario:
        """Rebuild a scenario from :meth:`to_dict` output (e.g. ``Result.scenario``).

        ``Scenario.from_dict(s.to_dict()).to_dict() == s.to_dict()`` and both simulate to
        bit-identical results. The robot is reloaded by its shipped name, else from its URDF
        path; nothing else is read and no code is run. The recorded package dirs and URDF
        folder are data, not grants: they serve meshes only inside ``result_dir`` or a
        folder of ``package_dirs`` (see :func:`pinftc.scenario_dict.scenario_from_dict`).

        Raises:
            ScenarioError: a part is missing or malformed, or is a user callable (which a
                dict cannot carry), each named with its path.
        """
        return build_scenario(cls, data, package_dirs=package_dirs, result_dir=result_dir)


def _time_grid_problems(duration: float, step: float, robot: RobotModel) -> list[str]:
    """The run must be a whole number of steps and its log must fit :data:`MAX_LOG_BYTES`.

    A duration that is not a whole multiple of the step is refused rather than rounded:
    the simulator takes ``round(duration / step)`` steps, so 1.0 s with h = 0.3 s would
    silently end at 0.9 s (and rounding up would run past the duration asked for).
    """
    if step > duration:
        return [f"step must be <= duration ({duration:g} s), got {step:g}"]
    steps = duration / step
    out = []
    if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
        lower, upper = math.floor(steps) * step, math.ceil(steps) * step
        out.append(
            f"duration must be a whole multiple of the step {step:g} s, got {duration:g} s "
            f"({steps:.6g} steps; the run would end at {lower:g} s): use duration = "
            f"{lower:g} or {upper:g} s, or a step that divides {duration:g} s"
        )
    samples = steps + 1.0
    row = 8 * (13 * robot.nv + robot.nq + 2)  # log row: arrays, z (nv + 1), internals
    need = samples * row
    if need > MAX_LOG_BYTES:
        out.append(
            f"duration / step = {steps:.4g} steps would need a {need / 2**30:.4g} GiB sample "
            f"log ({row} bytes per step for {robot.nv} joints), over the "
            f"{MAX_LOG_BYTES / 2**30:g} GiB cap: shorten the duration or enlarge the step"
        )
    return out


def _float_vector(value: Any) -> Array | None:
    """``value`` as a flat float array, or None if it is not numeric."""
    if isinstance(value, str):
        return None
    try:
        return np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        return None


def _reference_problems(reference: Reference, nv: int) -> list[str]:
    """Evaluate the reference once at t = 0: three finite vectors of length nv (S4)."""
    try:
        values = reference(0.0)
    except Exception as exc:  # a user callable: report whatever it raised
        return [f"reference: evaluating it at t = 0 failed: {exc!r}"]
    out = []
    for label, value in zip(("q_d", "q̇_d", "q̈_d"), values, strict=False):
        arr = _float_vector(value)
        if arr is None or arr.shape != (nv,) or not np.all(np.isfinite(arr)):
            out.append(f"reference: {label}(0) must be {nv} finite numbers, got {value!r}")
    return out


def _part_problems(name: str, part: Any, kind: type[Any], nv: int) -> list[str]:
    """Problems of a part that checks itself against the arm's size (``part.check(nv)``)."""
    if not isinstance(part, kind):
        return [f"{name} must be a {kind.__name__} or None, got {part!r}"]
    try:
        part.check(nv)
    except PinftcError as exc:
        return [f"{name}: {exc}"]
    return []
