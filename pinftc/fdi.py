"""Fault detection and isolation: the generalized-momentum observer of (S25), docs/method.md.

With the controller's *nominal* model ``M̂, Ĉ, Ĝ`` and the generalized momentum
``p = M̂(q) q̇`` (De Luca & Mattone 2003), the residual

    r(t) = K_O [ p(t) − p(0) − ∫₀ᵗ (τ + Ĉ(q, q̇)ᵀ q̇ − Ĝ(q) + r) ds ]

obeys ``ṙ = K_O (ψ + τ_d − F + Δ − r)``: each ``r_i`` is a first-order low-pass (time
constant ``1/k_O,i``) of the torque joint i did not get from its actuator, plus disturbance,
friction and model error. After an abrupt fault of size ψ_i it crosses a threshold θ_i at
``t_d = T_k − ln(1 − θ_i/|ψ_i|)/k_O,i``.

* :class:`ResidualObserver` runs the observer sample by sample, ``update(t, q, v, tau) ->
  r``: in a user's control loop (give it the measured q, q̇ and the command sent) or, in
  :func:`pinftc.simulate`, over the logged measured state and saturated command after the
  run (the observer does not feed back into control, so the numbers are the same). The
  integral is the trapezoid rule over the samples, implicit in r (unconditionally stable
  for any k_O h).
* :class:`MomentumObserver` is the detector's configuration a :class:`~pinftc.Scenario`
  carries (``detector=MomentumObserver(gain=20, threshold="auto")``, scenario-file table
  ``[detector]``), with the detection rules of (S25):

  - threshold ``"auto"``: ``θ_i = multiple · max |r_i|`` over a *fault-free* run of the same
    scenario (faults removed, same controller), from the calibration start on: the
    fault-free run's convergence time of e1 (metric ``convergence_time_e1``) or 1 s when
    it has none. Costs one more simulation of the whole scenario and two observer passes.
    θ_i is at least 1e-6 N m, so a residual at round-off level cannot trip it;
  - or θ given in N m (one number or one per joint), armed from ``calibration_start``
    (default 0 s);
  - detection: the first sample after arming at which ``|r_i| > θ_i`` has held on some joint
    for ``dwell`` consecutive samples; ``detected_at`` is that sample's time (the decision
    time, causal); isolation: the joints with ``|r_i|/θ_i > 1`` at that sample;
  - loss-of-effectiveness estimate ``κ̂_i = −r_i / τ̃_i`` with ``τ̃`` the command passed
    through the same first-order filter as r (so for ψ = −κ τ both sides lag alike), NaN
    while ``|τ̃_i|`` is below ``torque_floor`` × τ̄_i (τ̄: the effort limit, else the run's
    peak |τ_i|).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pinocchio as pin

from pinftc._validation import as_float_array, is_real
from pinftc.errors import ParameterError

if TYPE_CHECKING:
    from pinftc.robot import RobotModel

__all__ = [
    "DETECTION_METRICS",
    "Detection",
    "MomentumObserver",
    "ResidualObserver",
    "detection_metrics",
]

Array = np.ndarray

THRESHOLD_FLOOR = 1e-6
"""Smallest automatic threshold [N m]."""

DETECTION_METRICS: tuple[str, ...] = ("detection_delay", "false_alarm", "isolation_correct")
"""The metrics a run with a detector adds (see :data:`pinftc.metrics.METRIC_DEFINITIONS`)."""


class ResidualObserver:
    """The generalized-momentum observer (S25) on a nominal model, one sample at a time.

    Args:
        nominal: The model the observer believes in (the controller's).
        gain: k_O [1/s] > 0, one number or one per joint.

    Example:
        ``obs = ResidualObserver(nominal, 20.0)`` then, every control period,
        ``r = obs.update(t, q_measured, v_measured, tau_sent)``.
    """

    def __init__(self, nominal: RobotModel, gain: float | Sequence[float] | Array = 20.0) -> None:
        self.model = nominal.model
        self.data = nominal.model.createData()
        self.nv = nominal.nv
        self.gain = _gain_vector(gain, self.nv)
        self._lower = np.tril_indices(self.nv, -1)
        self._t: float | None = None
        self._p0 = np.zeros(self.nv)
        self._integral = np.zeros(self.nv)
        self._f_prev = np.zeros(self.nv)
        self.residual = np.zeros(self.nv)

    def reset(self) -> None:
        """Forget every sample (the next update restarts at r = 0)."""
        self._t = None
        self._integral[:] = 0.0
        self.residual = np.zeros(self.nv)

    def _terms(self, q: Array, v: Array, tau: Array) -> tuple[Array, Array]:
        """(p = M̂ q̇, τ + Ĉᵀ q̇ − Ĝ)."""
        model, data = self.model, self.data
        mass = pin.crba(model, data, q)  # upper triangle only: mirror it (np.triu is slow)
        mass[self._lower] = mass.T[self._lower]
        coriolis = pin.computeCoriolisMatrix(model, data, q, v)
        gravity = pin.computeGeneralizedGravity(model, data, q)
        return mass @ v, np.asarray(tau, dtype=float) + coriolis.T @ v - gravity

    def update(self, t: float, q: Array, v: Array, tau: Array) -> Array:
        """Advance to the sample at ``t`` and return r(t) [N m] (a copy).

        Args:
            t: Time [s], increasing from call to call.
            q: Measured configuration (length nq).
            v: Measured velocity [rad/s] (length nv).
            tau: The command sent to the actuators [N m] (after any clipping).

        Raises:
            ParameterError: ``t`` does not increase.
        """
        p, g = self._terms(np.asarray(q, dtype=float), np.asarray(v, dtype=float), tau)
        if self._t is None:
            self._p0 = p
            self._integral = np.zeros(self.nv)
            self.residual = np.zeros(self.nv)
        else:
            dt = t - self._t
            if not dt > 0:
                raise ParameterError("t", t, f"> the previous sample's time {self._t:g} s")
            half = 0.5 * dt
            k = self.gain
            r = k * (p - self._p0 - self._integral - half * (self._f_prev + g)) / (1 + k * half)
            self._integral = self._integral + half * (self._f_prev + g + r)
            self.residual = r
        self._f_prev = g + self.residual
        self._t = float(t)
        return self.residual.copy()

    def run(self, t: Array, q: Array, v: Array, tau: Array) -> Array:
        """R at every sample of logged arrays (rows), from a fresh start."""
        self.reset()
        return np.array([self.update(float(t[k]), q[k], v[k], tau[k]) for k in range(len(t))])


def _gain_vector(gain: Any, nv: int) -> Array:
    arr = np.array(np.nan) if not _numeric(gain) else np.asarray(gain, dtype=float)
    arr = np.broadcast_to(arr, (nv,)) if arr.ndim <= 1 and arr.size in (1, nv) else arr
    if arr.shape != (nv,) or not np.all(np.isfinite(arr) & (arr > 0)):
        raise ParameterError("gain", gain, f"k_O > 0 [1/s], one number or {nv}")
    return np.array(arr, dtype=float)


def low_pass(t: Array, x: Array, gain: Array) -> Array:
    """ẏ = k (x − y), y(0) = x(0), by the trapezoid rule (the observer's discretization)."""
    y = np.empty_like(x)
    y[0] = x[0]
    for k in range(1, len(t)):
        half = 0.5 * (t[k] - t[k - 1])
        y[k] = (y[k - 1] + half * gain * (x[k - 1] + x[k] - y[k - 1])) / (1 + half * gain)
    return y


@dataclass(frozen=True)
class MomentumObserver:
    """Detector settings of a scenario: the momentum observer with the (S25) rules.

    Attributes:
        gain: k_O [1/s] > 0 (one number or one per joint).
        threshold: ``"auto"`` or θ [N m] (one number or one per joint).
        multiple: m of the automatic threshold (> 0).
        calibration_start: Start of the calibration window and of arming [s]; None for
            the rule in the module docstring.
        dwell: Consecutive samples over the threshold that make a detection (>= 1).
        torque_floor: Fraction of τ̄ below which κ̂ is undefined, in (0, 1).
    """

    gain: float | Sequence[float] = 20.0
    threshold: str | float | Sequence[float] = "auto"
    multiple: float = 3.0
    calibration_start: float | None = None
    dwell: int = 2
    torque_floor: float = 0.05
    kind: ClassVar[str] = "momentum_observer"

    def __post_init__(self) -> None:
        gains = np.atleast_1d(np.asarray(self.gain, dtype=float)) if _numeric(self.gain) else None
        if gains is None or gains.ndim != 1 or not np.all(np.isfinite(gains) & (gains > 0)):
            raise ParameterError(
                "detector.gain", self.gain, "k_O > 0 [1/s], one number or a flat list"
            )
        if isinstance(self.threshold, str):
            if self.threshold != "auto":
                raise ParameterError("detector.threshold", self.threshold, "'auto' or N m > 0")
        else:
            th = (
                np.atleast_1d(np.asarray(self.threshold, dtype=float))
                if _numeric(self.threshold)
                else None
            )
            if th is None or th.ndim != 1 or not np.all(np.isfinite(th) & (th > 0)):
                raise ParameterError("detector.threshold", self.threshold, "'auto' or N m > 0")
        if not (is_real(self.multiple) and math.isfinite(self.multiple) and self.multiple > 0):
            raise ParameterError("detector.multiple", self.multiple, "a finite number > 0")
        start = self.calibration_start
        if start is not None and not (is_real(start) and math.isfinite(start) and start >= 0):
            raise ParameterError("detector.calibration_start", start, "None or >= 0 [s]")
        if isinstance(self.dwell, bool) or not isinstance(self.dwell, int) or self.dwell < 1:
            raise ParameterError("detector.dwell", self.dwell, "an integer >= 1 (samples)")
        if not (is_real(self.torque_floor) and 0 < self.torque_floor < 1):
            raise ParameterError("detector.torque_floor", self.torque_floor, "in (0, 1)")

    def check(self, nv: int) -> None:
        """Per-joint lengths against nv (ParameterError)."""
        _gain_vector(self.gain, nv)
        if not isinstance(self.threshold, str):
            arr = np.atleast_1d(np.asarray(self.threshold, dtype=float))
            if arr.size not in (1, nv):
                raise ParameterError("detector.threshold", self.threshold, f"1 or {nv} numbers")

    def observer(self, nominal: RobotModel) -> ResidualObserver:
        """A fresh :class:`ResidualObserver` with this gain."""
        return ResidualObserver(nominal, self.gain)

    def to_dict(self) -> dict[str, Any]:
        """``kind`` plus every constructor argument."""

        def plain(x: Any) -> Any:
            return x if isinstance(x, str) or x is None else np.asarray(x, dtype=float).tolist()

        return {
            "kind": self.kind,
            "gain": plain(self.gain),
            "threshold": plain(self.threshold),
            "multiple": self.multiple,
            "calibration_start": self.calibration_start,
            "dwell": self.dwell,
            "torque_floor": self.torque_floor,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> MomentumObserver:
        """The inverse of :meth:`to_dict`."""
        kwargs = {k: v for k, v in data.items() if k != "kind"}
        if data.get("kind", cls.kind) != cls.kind:
            raise ParameterError("detector.kind", data.get("kind"), f"{cls.kind!r}")
        try:
            return cls(**kwargs)
        except TypeError as exc:
            raise ParameterError("detector", dict(data), f"its documented fields ({exc})") from None


def _numeric(value: Any) -> bool:
    """Numbers or a list of them; bools (alone, in a list or as an array) are not numbers."""
    try:
        as_float_array("value", value)
    except ParameterError:
        return False
    return True


@dataclass(frozen=True)
class Detection:
    """What the detector concluded over one run.

    Attributes:
        residual: r, (N, nv) [N m].
        kappa_hat: κ̂, (N, nv) (NaN where undefined).
        threshold: θ per joint [N m].
        armed_from: Arming time [s].
        detected_at: First detection time [s] (NaN: none).
        isolated_joints: Joints isolated at the first detection at or after the fault
            onset (else at the first detection).
        first_after_onset: First detection at or after the onset [s] (NaN: none).
    """

    residual: Array
    kappa_hat: Array
    threshold: Array
    armed_from: float
    detected_at: float
    isolated_joints: tuple[str, ...]
    first_after_onset: float


def detect(
    t: Array,
    residual: Array,
    command: Array,
    threshold: Array,
    armed_from: float,
    dwell: int,
    gain: Array,
    floor: Array,
    joint_names: Sequence[str],
    onset: float,
) -> Detection:
    """Apply the (S25) rules to a residual history (see the module docstring)."""
    over = (np.abs(residual) > threshold) & (t >= armed_from)[:, None]
    run = np.zeros_like(over, dtype=int)
    for k in range(len(t)):
        run[k] = np.where(over[k], (run[k - 1] if k else 0) + 1, 0)
    hits = np.flatnonzero(np.any(run >= dwell, axis=1))
    detected_at = float(t[hits[0]]) if hits.size else math.nan
    later = hits[t[hits] >= onset] if hits.size else hits
    chosen = later[0] if later.size else (hits[0] if hits.size else None)
    isolated: tuple[str, ...] = ()
    if chosen is not None:
        ratio = np.abs(residual[chosen]) / threshold
        isolated = tuple(joint_names[i] for i in np.flatnonzero(ratio > 1).tolist())
    filtered = low_pass(t, command, gain)
    with np.errstate(invalid="ignore", divide="ignore"):
        kappa_hat = np.where(np.abs(filtered) >= floor, -residual / filtered, np.nan)
    return Detection(
        residual=residual,
        kappa_hat=kappa_hat,
        threshold=threshold,
        armed_from=armed_from,
        detected_at=detected_at,
        isolated_joints=isolated,
        first_after_onset=float(t[later[0]]) if later.size else math.nan,
    )


def detection_metrics(detection: Mapping[str, Any]) -> dict[str, float]:
    """detection_delay [s], false_alarm, isolation_correct from a result's ``detection`` dict.

    ``detection_delay``: first detection at or after the first fault onset minus the onset;
    NaN without a fault in the run, inf if never detected. ``false_alarm``: a detection
    before the onset, or any detection without a fault (1.0 / 0.0). ``isolation_correct``:
    the isolated joints are exactly the faulty ones (1.0 / 0.0; without a fault: nothing
    isolated). Only faults with their onset inside the run (``onset < t_end``) count, both
    here and in the stored ``faulty_joints``. Booleans are 1.0/0.0 so they average over
    campaigns.
    """
    onset = detection.get("onset")
    onset = math.inf if onset is None else float(onset)
    t_end = float(detection.get("t_end", math.inf))
    detected = _num(detection.get("detected_at"))
    after = _num(detection.get("first_after_onset"))
    faulted = math.isfinite(onset) and onset < t_end
    if not faulted:
        return {
            "detection_delay": math.nan,
            "false_alarm": float(math.isfinite(detected)),
            "isolation_correct": float(not detection.get("isolated_joints")),
        }
    return {
        "detection_delay": after - onset if math.isfinite(after) else math.inf,
        "false_alarm": float(math.isfinite(detected) and detected < onset),
        "isolation_correct": float(
            math.isfinite(after)
            and set(detection.get("isolated_joints", ())) == set(detection.get("faulty_joints", ()))
        ),
    }


def _num(x: Any) -> float:
    return math.nan if x is None else float(x)
