"""Tracking and control metrics (docs/method.md §8), with their definitions kept beside them."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from pinftc._validation import is_real
from pinftc.errors import ParameterError

__all__ = [
    "METRIC_DEFINITIONS",
    "Metrics",
    "MetricsConfig",
    "compute_metrics",
    "convergence_time",
    "metric_from_json",
    "metric_to_json",
    "metrics_from_json",
]

Array = np.ndarray

METRIC_DEFINITIONS: dict[str, str] = {
    "convergence_time_e1": (
        "earliest t with max_i |e1_i(tau)| <= band_e1 for every sample tau in [t, T_end), "
        "T_end = first fault onset (end of run if none) [s]; NaN if never. Here and in every "
        "metric e1 = q - q_d uses the true q, never a faulty sensor's reading (S24)"
    ),
    "convergence_time_e2": "as convergence_time_e1 for e2 with band_e2 [s]",
    "steady_state_error_e1": "max_i max |e1_i| over [T_end - window, T_end) (pre-fault) [rad]",
    "steady_state_error_e2": "max_i max |e2_i| over [T_end - window, T_end) (pre-fault) [rad/s]",
    "post_fault_steady_state_error_e1": (
        "max_i max |e1_i| over the last window of the run, not before the first fault onset "
        "[rad]; NaN if no fault starts before the end"
    ),
    "post_fault_steady_state_error_e2": "as post_fault_steady_state_error_e1 for e2 [rad/s]",
    "post_fault_peak_e1": (
        "max_i max |e1_i| from the first fault onset to the end: the fault transient [rad]; "
        "NaN if no fault starts before the end"
    ),
    "peak_u{i}": "max over the run of |tau_i|, commanded torque of joint i (1-based) [N m]",
    "iae_e1": "sum over joints of the integral of |e1_i| dt (trapezoid) [rad s]",
    "rms_e1": (
        "max over joints of the sample RMS sqrt(mean_k e1_i[k]^2) of e1_i over the logged "
        "samples [rad]"
    ),
    "control_energy": "integral of ||tau||^2 dt (commanded torque, trapezoid) [N^2 m^2 s]",
    "chattering_index": (
        "max over joints of sum_k |tau_i[k+1] - tau_i[k]| / T, the commanded torque's total "
        "variation per second [N m/s]"
    ),
    "saturation_duty": "fraction of samples in which at least one joint's torque was clipped",
    "detection_delay": (
        "with a detector (S25): first detection at or after the first fault onset minus the "
        "onset [s]; NaN without a fault in the run, inf if never detected"
    ),
    "false_alarm": (
        "with a detector: 1 if it detected before the first fault onset or in a run without "
        "a fault, else 0"
    ),
    "isolation_correct": (
        "with a detector: 1 if the joints isolated at detection are exactly the faulty ones "
        "(without a fault: none isolated), else 0"
    ),
}
"""What each metric key means; printed in every report."""


@dataclass(frozen=True)
class MetricsConfig:
    """Parameters of the metrics (docs/method.md §8 defaults).

    Attributes:
        band_e1: Convergence band of e1 [rad].
        band_e2: Convergence band of e2 [rad/s].
        window: Length of the steady-state windows [s].
    """

    band_e1: float = 0.01
    band_e2: float = 0.05
    window: float = 1.0

    def __post_init__(self) -> None:
        for name in ("band_e1", "band_e2", "window"):
            value = getattr(self, name)
            if not (is_real(value) and math.isfinite(value) and value > 0):
                raise ParameterError(f"metrics.{name}", value, "a finite number > 0")


@dataclass(frozen=True)
class Metrics:
    """Metric values plus the definitions and parameters that produced them.

    Attributes:
        values: Scalar metrics by key (see :data:`METRIC_DEFINITIONS`).
        per_joint: Per-joint arrays (``iae_e1``, ``rms_e1``, ``chattering_index``, ``peak_u``).
        config: The parameters used.
        t_end: End of the pre-fault window (first fault onset, or end of run) [s].
    """

    values: dict[str, float]
    per_joint: dict[str, list[float]] = field(default_factory=dict)
    config: MetricsConfig = field(default_factory=MetricsConfig)
    t_end: float = math.nan

    def __getitem__(self, key: str) -> float:
        return self.values[key]

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form, values written by :func:`metric_to_json` (NaN: null)."""
        return {
            "values": {k: metric_to_json(v) for k, v in self.values.items()},
            "per_joint": {k: [metric_to_json(x) for x in v] for k, v in self.per_joint.items()},
            "parameters": {**asdict(self.config), "t_end": metric_to_json(self.t_end)},
            "definitions": dict(METRIC_DEFINITIONS),
        }


def metric_to_json(x: float) -> float | str | None:
    """A metric value as JSON can hold it: a number, ``"inf"`` / ``"-inf"``, or null.

    JSON has neither NaN nor infinity, and the two mean different things here: NaN is
    *undefined* (never converged, no fault in the run) and is written as null; inf is a
    value (``detection_delay`` of a fault never detected) and is written as the string
    ``"inf"``. :func:`metric_from_json` reads both back.
    """
    x = float(x)
    if math.isnan(x):
        return None
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def metric_from_json(value: Any) -> float:
    """The inverse of :func:`metric_to_json`: null is NaN, ``"inf"`` / ``"-inf"`` ±inf.

    Raises:
        ParameterError: ``value`` is none of a number, null, ``"inf"`` or ``"-inf"``.
    """
    if value is None:
        return math.nan
    if isinstance(value, str) and value in ("inf", "-inf"):
        return math.inf if value == "inf" else -math.inf
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    raise ParameterError("metric value", value, 'a number, null (NaN), "inf" or "-inf"')


def metrics_from_json(data: Any) -> Any:
    """A parsed ``metrics.json`` (any nesting of objects) with every value a float.

    ``{experiment: {controller: {metric: value}}}`` (``pinftc reproduce``) and
    ``{controller: {metric: value}}`` (``pinftc run``) both round-trip:
    ``metrics_from_json(json.loads(text))`` gives the floats that were written, NaN and
    inf included.

    Raises:
        ParameterError: a leaf is not a value :func:`metric_to_json` writes.
    """
    if isinstance(data, dict):
        return {k: metrics_from_json(v) for k, v in data.items()}
    if isinstance(data, list):
        return [metrics_from_json(v) for v in data]
    return metric_from_json(data)


def convergence_time(t: Array, err: Array, band: float, t_end: float) -> float:
    """Earliest sample time after which ``max_i |err_i| <= band`` until ``t_end`` (method §8).

    Args:
        t: Sample times, shape (N,).
        err: Errors, shape (N, n).
        band: Tolerance band.
        t_end: Exclusive end of the window [s].

    Returns:
        The convergence time [s], or NaN if the error is outside the band at the last
        sample before ``t_end``.
    """
    inside = t < t_end
    if not np.any(inside):
        return math.nan
    e = np.max(np.abs(err[inside]), axis=1)
    outside = np.flatnonzero(e > band)
    if outside.size == 0:
        return float(t[0])
    last = int(outside[-1])
    if last + 1 >= e.size:
        return math.nan
    return float(t[inside][last + 1])


def _window_max(t: Array, err: Array, start: float, stop: float, *, inclusive: bool) -> float:
    mask = (t >= start) & ((t <= stop) if inclusive else (t < stop))
    if not np.any(mask):
        return math.nan
    return float(np.max(np.abs(err[mask])))


def compute_metrics(
    t: Array,
    e1: Array,
    e2: Array,
    tau: Array,
    *,
    fault_onset: float = math.inf,
    saturated: Array | None = None,
    config: MetricsConfig | None = None,
) -> Metrics:
    """All metrics of docs/method.md §8 from sampled arrays.

    Args:
        t: Sample times [s], shape (N,).
        e1: Position errors, shape (N, n).
        e2: Velocity errors, shape (N, n).
        tau: Commanded torques, shape (N, n).
        fault_onset: First fault onset [s] (inf if no fault).
        saturated: Per-sample, per-joint clipping flags, shape (N, n), or None.
        config: Bands and windows.
    """
    config = config or MetricsConfig()
    t_final = float(t[-1])
    t_end = min(float(fault_onset), t_final) if math.isfinite(fault_onset) else t_final
    # Without a fault the pre-fault window includes the last sample.
    pre_inclusive = not math.isfinite(fault_onset) or fault_onset > t_final
    conv_end = t_end if not pre_inclusive else math.inf
    values: dict[str, float] = {
        "convergence_time_e1": convergence_time(t, e1, config.band_e1, conv_end),
        "convergence_time_e2": convergence_time(t, e2, config.band_e2, conv_end),
        "steady_state_error_e1": _window_max(
            t, e1, t_end - config.window, t_end, inclusive=pre_inclusive
        ),
        "steady_state_error_e2": _window_max(
            t, e2, t_end - config.window, t_end, inclusive=pre_inclusive
        ),
    }
    # Post-fault metrics only exist when a fault starts before the last sample; their
    # window never reaches back before the onset.
    faulted = math.isfinite(fault_onset) and fault_onset < t_final
    post_start = max(t_final - config.window, float(fault_onset)) if faulted else math.nan
    for name, err in (("e1", e1), ("e2", e2)):
        values[f"post_fault_steady_state_error_{name}"] = (
            _window_max(t, err, post_start, t_final, inclusive=True) if faulted else math.nan
        )
    values["post_fault_peak_e1"] = (
        _window_max(t, e1, float(fault_onset), t_final, inclusive=True) if faulted else math.nan
    )
    peak = np.max(np.abs(tau), axis=0)
    for i, p in enumerate(peak, start=1):
        values[f"peak_u{i}"] = float(p)
    duration = max(t_final - float(t[0]), np.finfo(float).tiny)
    iae = np.trapezoid(np.abs(e1), t, axis=0)
    rms = np.sqrt(np.mean(e1 * e1, axis=0))
    chattering = np.sum(np.abs(np.diff(tau, axis=0)), axis=0) / duration
    values["iae_e1"] = float(np.sum(iae))
    values["rms_e1"] = float(np.max(rms))
    values["control_energy"] = float(np.trapezoid(np.sum(tau * tau, axis=1), t))
    values["chattering_index"] = float(np.max(chattering))
    values["saturation_duty"] = (
        float(np.mean(np.any(saturated, axis=1)))
        if saturated is not None and saturated.size
        else 0.0
    )
    per_joint = {
        "peak_u": peak.tolist(),
        "iae_e1": iae.tolist(),
        "rms_e1": rms.tolist(),
        "chattering_index": chattering.tolist(),
    }
    return Metrics(values=values, per_joint=per_joint, config=config, t_end=t_end)
