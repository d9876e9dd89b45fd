"""Reference trajectories q_d(t), q̇_d(t), q̈_d(t), given analytically or by samples (S4).

References are expressed in joint angles/positions (length nv). For joints whose
configuration is not an angle (continuous joints, nq = 2) the simulator maps q_d to a
configuration with ``RobotModel.configuration`` and errors use ``pinocchio.difference``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

import numpy as np
from numpy.typing import ArrayLike

from pinftc import _kernels
from pinftc._validation import as_float_array, as_joint_vector, check_finite, common_length, is_real
from pinftc.errors import ParameterError

__all__ = [
    "CallableReference",
    "HoldReference",
    "MinimumJerkReference",
    "Reference",
    "SharedPerReference",
    "SinusoidalReference",
    "TableReference",
    "parameter_key",
]

Array = np.ndarray


class Reference(ABC):
    """A desired joint trajectory, analytic in t."""

    n: int
    """Number of joints."""

    @abstractmethod
    def __call__(self, t: float) -> tuple[Array, Array, Array]:
        """Desired position [rad], velocity [rad/s] and acceleration [rad/s²] at ``t`` [s]."""

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable description."""

    def lower(self) -> tuple[int, Array] | str:
        """The reference's compiled form, or why it has none.

        Returns:
            (reference code, its 4 parameter rows of shape (4, n)) for the stage kernels
            (:data:`pinftc._kernels.REF_SINUSOID`, ...), or a message. A user function, or a
            subclass that replaces the call, has none.
        """
        return f"the reference ({type(self).__name__}) has no compiled form"

    def sample(self, times: ArrayLike) -> tuple[Array, Array, Array]:
        """q_d, q̇_d, q̈_d at every time of ``times`` [s], each of shape (len(times), n).

        The built-in references evaluate their formulas on the whole grid at once (the same
        formulas as calling the reference, equal to it to round-off); others, and
        subclasses that override the call, are called once per time.
        """
        return _sample_by_calls(self, times)


def _sample_by_calls(ref: Reference, times: ArrayLike) -> tuple[Array, Array, Array]:
    """``ref(t)`` at every time, stacked: (len(times), n) each."""
    grid = np.asarray(times, dtype=float).reshape(-1)
    values = [ref(float(t)) for t in grid]
    if not values:
        empty = np.zeros((0, ref.n))
        return empty, empty.copy(), empty.copy()
    q, v, a = (np.stack([np.asarray(row[i], dtype=float) for row in values]) for i in range(3))
    return q, v, a


def _overrides_call(ref: Reference, cls: type) -> bool:
    """Whether ``ref``'s class replaces ``cls.__call__`` (then its formula is not ``cls``'s)."""
    return type(ref).__call__ is not cls.__call__


@dataclass(frozen=True)
class SinusoidalReference(Reference):
    """q_d,i(t) = offset_i + amplitude_i sin(frequency_i t + phase_i).

    The paper's reference ``q_d = [sin 2t, cos 3t]`` is
    ``SinusoidalReference(amplitude=[1, 1], frequency=[2, 3], phase=[0, π/2])``.

    Attributes:
        amplitude: [rad], per joint.
        frequency: Angular frequency [rad/s], per joint.
        phase: [rad], per joint.
        offset: Centre posture [rad], per joint.
    """

    amplitude: ArrayLike
    frequency: ArrayLike
    phase: ArrayLike = 0.0
    offset: ArrayLike = 0.0

    def __post_init__(self) -> None:
        # The joint count is the longest of the arguments; scalars broadcast.
        fields = ("amplitude", "frequency", "phase", "offset")
        n = common_length(**{f: getattr(self, f) for f in fields})
        for name in fields:
            object.__setattr__(self, name, as_joint_vector(name, getattr(self, name), n))
        object.__setattr__(self, "n", n)

    def __call__(self, t: float) -> tuple[Array, Array, Array]:
        """See :meth:`Reference.__call__`."""
        amp = cast(Array, self.amplitude)
        w = cast(Array, self.frequency)
        arg = w * t + cast(Array, self.phase)
        s = np.sin(arg)
        c = np.cos(arg)
        return cast(Array, self.offset) + amp * s, amp * w * c, -amp * w * w * s

    def sample(self, times: ArrayLike) -> tuple[Array, Array, Array]:
        """See :meth:`Reference.sample`."""
        if _overrides_call(self, SinusoidalReference):
            return _sample_by_calls(self, times)
        return self(np.asarray(times, dtype=float).reshape(-1, 1))  # type: ignore[arg-type]

    def lower(self) -> tuple[int, Array] | str:
        """(:data:`pinftc._kernels.REF_SINUSOID`, rows amplitude, frequency, phase, offset)."""
        if _overrides_call(self, SinusoidalReference):
            return f"the reference ({type(self).__name__}) replaces the sinusoid's formula"
        rows = [self.amplitude, self.frequency, self.phase, self.offset]
        return _kernels.REF_SINUSOID, np.array(rows, dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Reference.to_dict`."""
        return {
            "kind": "sinusoid",
            "amplitude": np.asarray(self.amplitude).tolist(),
            "frequency": np.asarray(self.frequency).tolist(),
            "phase": np.asarray(self.phase).tolist(),
            "offset": np.asarray(self.offset).tolist(),
        }


@dataclass(frozen=True)
class MinimumJerkReference(Reference):
    """Minimum-jerk point-to-point motion from ``start`` to ``goal``.

    q_d = start + (goal − start) p(τ), τ = (t − t_start)/duration clipped to [0, 1],
    p(τ) = 10τ³ − 15τ⁴ + 6τ⁵: zero velocity and acceleration at both ends.

    Attributes:
        start: Initial posture [rad].
        goal: Final posture [rad].
        duration: Motion time [s] (> 0).
        t_start: Start time [s].
    """

    start: ArrayLike
    goal: ArrayLike
    duration: float
    t_start: float = 0.0

    def __post_init__(self) -> None:
        start = np.atleast_1d(as_float_array("start", self.start))
        n = start.size
        object.__setattr__(self, "start", as_joint_vector("start", start, n))
        object.__setattr__(self, "goal", as_joint_vector("goal", self.goal, n))
        if not (is_real(self.duration) and np.isfinite(self.duration) and self.duration > 0):
            raise ParameterError("duration", self.duration, "a finite number > 0 [s]")
        check_finite("t_start", self.t_start)
        # Plain floats (a NumPy scalar has the same value): to_dict() stays JSON.
        object.__setattr__(self, "duration", float(self.duration))
        object.__setattr__(self, "t_start", float(self.t_start))
        object.__setattr__(self, "n", n)

    def __call__(self, t: float) -> tuple[Array, Array, Array]:
        """See :meth:`Reference.__call__`."""
        tau = min(max((t - self.t_start) / self.duration, 0.0), 1.0)
        p = tau**3 * (10 - 15 * tau + 6 * tau**2)
        inside = 0.0 < tau < 1.0
        dp = 30 * tau**2 * (1 - tau) ** 2 / self.duration if inside else 0.0
        ddp = 60 * tau * (1 - tau) * (1 - 2 * tau) / self.duration**2 if inside else 0.0
        start = cast(Array, self.start)
        delta = cast(Array, self.goal) - start
        return start + delta * p, delta * dp, delta * ddp

    def sample(self, times: ArrayLike) -> tuple[Array, Array, Array]:
        """See :meth:`Reference.sample`."""
        if _overrides_call(self, MinimumJerkReference):
            return _sample_by_calls(self, times)
        grid = np.asarray(times, dtype=float).reshape(-1, 1)
        tau = np.clip((grid - self.t_start) / self.duration, 0.0, 1.0)
        p = tau**3 * (10 - 15 * tau + 6 * tau**2)
        inside = (tau > 0.0) & (tau < 1.0)
        dp = np.where(inside, 30 * tau**2 * (1 - tau) ** 2 / self.duration, 0.0)
        ddp = np.where(inside, 60 * tau * (1 - tau) * (1 - 2 * tau) / self.duration**2, 0.0)
        start = cast(Array, self.start)
        delta = cast(Array, self.goal) - start
        return start + delta * p, delta * dp, delta * ddp

    def lower(self) -> tuple[int, Array] | str:
        """(:data:`pinftc._kernels.REF_MINIMUM_JERK`, rows start, goal, duration, t_start)."""
        if _overrides_call(self, MinimumJerkReference):
            return f"the reference ({type(self).__name__}) replaces the minimum-jerk formula"
        n = self.n
        rows = [self.start, self.goal, np.full(n, self.duration), np.full(n, self.t_start)]
        return _kernels.REF_MINIMUM_JERK, np.array(rows, dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Reference.to_dict`."""
        return {
            "kind": "min_jerk",
            "start": np.asarray(self.start).tolist(),
            "goal": np.asarray(self.goal).tolist(),
            "duration": self.duration,
            "t_start": self.t_start,
        }


@dataclass(frozen=True)
class HoldReference(Reference):
    """No trajectory to track: q_d ≡ ``position``, q̇_d = q̈_d = 0.

    ``Scenario(reference=None)`` holds the initial angles q0, so the errors e1, e2 of a run
    with :class:`~pinftc.controllers.open_loop.ZeroTorque` or
    :class:`~pinftc.controllers.open_loop.OpenLoop` are the displacement and velocity from
    the start.

    Attributes:
        position: The held joint angles [rad], per joint.
    """

    position: ArrayLike

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", np.asarray(self.position, dtype=float).reshape(-1))

    @property
    def n(self) -> int:  # type: ignore[override]  # derived, not a field
        """Number of joints."""
        return int(np.asarray(self.position).size)

    def __call__(self, t: float) -> tuple[Array, Array, Array]:
        """See :meth:`Reference.__call__`."""
        zero = np.zeros(self.n)
        return np.array(self.position, dtype=float), zero, zero.copy()

    def sample(self, times: ArrayLike) -> tuple[Array, Array, Array]:
        """See :meth:`Reference.sample`."""
        if _overrides_call(self, HoldReference):
            return _sample_by_calls(self, times)
        count = np.asarray(times, dtype=float).size
        zero = np.zeros((count, self.n))
        return np.tile(np.asarray(self.position, dtype=float), (count, 1)), zero, zero.copy()

    def lower(self) -> tuple[int, Array] | str:
        """A zero-amplitude sinusoid about the held angles (:data:`pinftc._kernels.REF_SINUSOID`).

        q_d = offset + 0 sin(...) = offset and q̇_d = q̈_d = 0 exactly (to the sign of zero),
        as the call gives.
        """
        if _overrides_call(self, HoldReference):
            return f"the reference ({type(self).__name__}) replaces the hold's formula"
        zero = np.zeros(self.n)
        rows = [zero, zero, zero, np.broadcast_to(self.position, (self.n,))]
        return _kernels.REF_SINUSOID, np.array(rows, dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Reference.to_dict`."""
        return {"kind": "hold", "position": np.asarray(self.position).tolist()}


@dataclass(frozen=True)
class CallableReference(Reference):
    """A user function ``f(t) -> (q_d, q̇_d, q̈_d)``.

    Attributes:
        function: The user function.
        n: Number of joints.
        label: Name shown in reports (e.g. its import path).
    """

    function: Callable[[float], tuple[Array, Array, Array]]
    n: int
    label: str = "callable"

    def __call__(self, t: float) -> tuple[Array, Array, Array]:
        """See :meth:`Reference.__call__`."""
        qd, vd, ad = self.function(t)
        return (
            np.asarray(qd, dtype=float),
            np.asarray(vd, dtype=float),
            np.asarray(ad, dtype=float),
        )

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Reference.to_dict`."""
        return {"kind": "callable", "function": self.label, "n": self.n}


@dataclass(frozen=True)
class TableReference(Reference):
    """q_d(t) through sampled positions: a C² cubic spline per joint (S4).

    Between the knots t_0 < t_1 < ... < t_K the reference is the cubic spline through
    (t_k, positions[k]): q_d, q̇_d and q̈_d are continuous (q̈_d piecewise linear). The end
    conditions fix the spline: a *clamped* end has the given velocity (default 0: the
    motion starts and ends at rest), a *natural* end (``None``) has q̈_d = 0. A clamped
    spline reproduces any cubic polynomial exactly when given its end velocities.

    Before t_0 and after t_K the reference holds the first / last positions at rest
    (q̇_d = q̈_d = 0): q̇_d stays continuous there only for a clamped end with velocity 0,
    and q̈_d jumps to 0 unless the spline ends with none.

    Attributes:
        times: Knot times t_k [s], strictly increasing, at least two.
        positions: q_d at the knots [rad or m], shape (len(times), n) (or (len(times),)
            for one joint).
        start_velocity: q̇_d(t_0) [rad/s], scalar or per joint; None for a natural start.
        end_velocity: q̇_d(t_K) [rad/s], scalar or per joint; None for a natural end.
        label: Where the samples came from (a file name), shown in reports.
    """

    times: ArrayLike
    positions: ArrayLike
    start_velocity: ArrayLike | None = 0.0
    end_velocity: ArrayLike | None = 0.0
    label: str = "table"

    def __post_init__(self) -> None:
        t = as_float_array("times", self.times)
        if t.ndim != 1 or t.size < 2:
            raise ParameterError("times", self.times, "a list of at least two times [s]")
        if not np.all(np.isfinite(t)):
            raise ParameterError("times", t.tolist(), "finite times [s]")
        gaps = np.diff(t)
        if np.any(gaps <= 0):
            k = int(np.flatnonzero(gaps <= 0)[0])
            raise ParameterError(
                f"times[{k + 1}]", float(t[k + 1]), f"> times[{k}] = {t[k]:g} (strictly increasing)"
            )
        q = as_float_array("positions", self.positions)
        if q.ndim == 1:
            q = q.reshape(-1, 1)
        if q.ndim != 2 or q.shape[0] != t.size or q.shape[1] < 1:
            raise ParameterError(
                "positions",
                f"an array of shape {q.shape}",
                f"shape ({t.size}, n): one row per time",
            )
        if not np.all(np.isfinite(q)):
            row, col = (int(i) for i in np.argwhere(~np.isfinite(q))[0])
            raise ParameterError(f"positions[{row}][{col}]", float(q[row, col]), "finite [rad]")
        if not isinstance(self.label, str):
            raise ParameterError("label", self.label, "a string")
        n = q.shape[1]
        ends = []
        for name in ("start_velocity", "end_velocity"):
            value = getattr(self, name)
            ends.append(None if value is None else as_joint_vector(name, value, n))
            object.__setattr__(self, name, ends[-1])
        for arr in (t, q):
            arr.flags.writeable = False
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "positions", q)
        object.__setattr__(self, "n", n)
        object.__setattr__(self, "_second", _spline_second_derivatives(t, q, ends[0], ends[1]))

    @classmethod
    def from_file(
        cls,
        path: str | os.PathLike[str],
        *,
        joint_names: Sequence[str] | None = None,
        start_velocity: ArrayLike | None = 0.0,
        end_velocity: ArrayLike | None = 0.0,
    ) -> TableReference:
        """Read the samples from a CSV or NPZ file.

        * ``.csv``: one row per time, the time [s] first, then one column per joint [rad];
          blank lines and lines starting with ``#`` are skipped. An optional header row
          names the columns: the first is the time (any name), the others joint names,
          in any order (with ``joint_names`` given, they must be exactly those joints,
          and are put in that order).
        * ``.npz``: arrays ``t`` (K,) and ``q`` (K, n), read with ``allow_pickle=False``
          (a file never runs code).

        Args:
            path: The file.
            joint_names: The arm's joints, to check the column count and order by.
            start_velocity: See the class; None for a natural start.
            end_velocity: See the class; None for a natural end.

        Raises:
            ParameterError: the file cannot be read, or its content is not such a table
                (the message names the file, row and column).
        """
        file = Path(path)
        what = f"reference table {str(file)!r}"
        suffix = file.suffix.lower()
        if suffix not in (".csv", ".npz"):
            raise ParameterError(what, file.suffix, "a .csv or .npz file")
        if not file.is_file():
            raise ParameterError(what, str(file), "an existing file")
        names = None if joint_names is None else [str(j) for j in joint_names]
        if suffix == ".npz":
            times, positions = _read_npz_table(file, what)
        else:
            times, positions = _read_csv_table(file, what, names)
        if names is not None and positions.shape[1] != len(names):
            raise ParameterError(
                what,
                f"{positions.shape[1]} joint column(s)",
                f"{len(names)} joint columns after the time, one per joint ({', '.join(names)})",
            )
        try:
            return cls(times, positions, start_velocity, end_velocity, label=file.name)
        except ParameterError as exc:
            raise ParameterError(what, exc.value, f"a valid table: {exc}") from None

    def __call__(self, t: float) -> tuple[Array, Array, Array]:
        """See :meth:`Reference.__call__`."""
        q, v, a = self._evaluate(np.array([float(t)]))
        return q[0], v[0], a[0]

    def sample(self, times: ArrayLike) -> tuple[Array, Array, Array]:
        """See :meth:`Reference.sample`."""
        if _overrides_call(self, TableReference):
            return _sample_by_calls(self, times)
        return self._evaluate(np.asarray(times, dtype=float).reshape(-1))

    def _evaluate(self, grid: Array) -> tuple[Array, Array, Array]:
        t, y = cast(Array, self.times), cast(Array, self.positions)
        i = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, t.size - 2)
        q, v, acc = self._piece(i, (grid - t[i])[:, None])
        # Outside [t_0, t_K]: the end positions, at rest; the last knot exactly y_K.
        before, after = grid < t[0], grid > t[-1]
        q = np.where(before[:, None], y[0], np.where((grid >= t[-1])[:, None], y[-1], q))
        outside = (before | after)[:, None]
        return q, np.where(outside, 0.0, v), np.where(outside, 0.0, acc)

    def _piece(self, i: Array, b: Array) -> tuple[Array, Array, Array]:
        """q_d, q̇_d, q̈_d on interval ``i`` at ``b`` = t − t_i [s] (Taylor form about t_i).

        q = y_i + s b + M_i b²/2 + (M_{i+1} − M_i) b³/(6 h), s = d_i − h (2 M_i + M_{i+1})/6:
        exactly y_i at b = 0, and q̈ = M_i + (M_{i+1} − M_i) b/h linear in b.
        """
        t, y, m = cast(Array, self.times), cast(Array, self.positions), self._spline
        h = (t[i + 1] - t[i]).reshape(-1, 1)
        m0, m1, y0 = m[i], m[i + 1], y[i]
        slope = (y[i + 1] - y0) / h - h * (2 * m0 + m1) / 6
        jerk = (m1 - m0) / h
        q = y0 + b * (slope + b * (m0 / 2 + b * jerk / 6))
        v = slope + b * (m0 + b * jerk / 2)
        return q, v, m0 + b * jerk

    @property
    def _spline(self) -> Array:
        return cast(Array, self.__dict__["_second"])

    def extremes(self) -> dict[str, Array]:
        """Exact per-joint extremes of the spline over [t_0, t_K].

        Returns:
            ``q_min``, ``q_max`` [rad] with the times ``t_q_min``, ``t_q_max`` [s] where
            they are reached, and ``v_max`` = max |q̇_d| [rad/s] with ``t_v_max``; each of
            shape (n,). Found from the knots and, within each interval, the roots of the
            quadratic q̇_d (for q) and the zero of the linear q̈_d (for q̇_d).
        """
        t, y, m = cast(Array, self.times), cast(Array, self.positions), self._spline
        h = np.diff(t)[:, None]
        m0, m1 = m[:-1], m[1:]
        # q̇_d on an interval as A b² + B b + C, b = t − t_i in [0, h] (see _piece).
        qa = (m1 - m0) / (2 * h)
        qb = m0
        qc = (y[1:] - y[:-1]) / h - h * (2 * m0 + m1) / 6
        with np.errstate(divide="ignore", invalid="ignore"):
            disc = np.sqrt(np.where(qb**2 - 4 * qa * qc >= 0, qb**2 - 4 * qa * qc, np.nan))
            # the b² term negligible over the interval: one root of B b + C
            linear = np.abs(qa) * h**2 <= 1e-12 * (np.abs(qb) * h + np.abs(qc) + 1e-300)
            roots = [
                np.where(linear, -qc / qb, (-qb + disc) / (2 * qa)),
                np.where(linear, np.nan, (-qb - disc) / (2 * qa)),
                np.where(m0 != m1, m0 * h / (m0 - m1), np.nan),  # q̈_d = 0: extreme of q̇_d
            ]
        intervals = np.arange(t.size - 1)
        _, v_knots, _ = self._evaluate(t)  # the spline's own q̇_d at every knot, the last too
        ts: list[Array] = [np.broadcast_to(t[:, None], y.shape)]
        qs: list[Array] = [y]
        vs: list[Array] = [np.abs(v_knots)]
        for k, root in enumerate(roots):
            inside = (root > 0) & (root < h)
            b = np.where(inside, root, 0.0)
            q, v, _ = self._piece(intervals, b)  # each joint at its own critical points
            ts.append(np.where(inside, t[:-1, None] + b, np.nan))
            qs.append(np.where(inside & (k < 2), q, np.nan))
            vs.append(np.where(inside & (k == 2), np.abs(v), np.nan))
        times = np.concatenate(ts)
        qall, vall = np.concatenate(qs), np.concatenate(vs)
        cols = np.arange(self.n)
        lo, hi = np.nanargmin(qall, axis=0), np.nanargmax(qall, axis=0)
        top = np.nanargmax(vall, axis=0)
        return {
            "q_min": qall[lo, cols],
            "t_q_min": times[lo, cols],
            "q_max": qall[hi, cols],
            "t_q_max": times[hi, cols],
            "v_max": vall[top, cols],
            "t_v_max": times[top, cols],
        }

    def limit_problems(
        self, joint_names: Sequence[str], lower: Array, upper: Array, velocity: Array
    ) -> list[str]:
        """Where the spline leaves the position limits or exceeds the velocity limits.

        Args:
            joint_names: Names for the messages, one per joint.
            lower: Lower position limits [rad] (-inf: none).
            upper: Upper position limits [rad] (inf: none).
            velocity: Velocity limits [rad/s] (0 or inf: none).

        Returns:
            One message per offending joint and limit (empty when inside every limit).
        """
        ext = self.extremes()
        out = []
        for i, name in enumerate(joint_names):
            lo, hi, vmax = float(lower[i]), float(upper[i]), float(velocity[i])
            for key in ("q_min", "q_max"):
                x = float(ext[key][i])
                if x < lo or x > hi:
                    out.append(
                        f"q_d of joint {name!r} reaches {x:.6g} at t = {ext['t_' + key][i]:.6g} s, "
                        f"outside its limits [{lo:.6g}, {hi:.6g}]"
                    )
            v = float(ext["v_max"][i])
            if math.isfinite(vmax) and vmax > 0 and v > vmax:
                out.append(
                    f"|q̇_d| of joint {name!r} reaches {v:.6g} at t = {ext['t_v_max'][i]:.6g} s, "
                    f"over its velocity limit {vmax:.6g}"
                )
        return out

    def to_dict(self) -> dict[str, Any]:
        """See :meth:`Reference.to_dict` (the samples themselves: rebuilt without the file)."""
        ends = [
            None if v is None else np.asarray(v).tolist()
            for v in (self.start_velocity, self.end_velocity)
        ]
        return {
            "kind": "table",
            "times": np.asarray(self.times).tolist(),
            "positions": np.asarray(self.positions).tolist(),
            "start_velocity": ends[0],
            "end_velocity": ends[1],
            "label": self.label,
        }


def _spline_second_derivatives(t: Array, y: Array, start: Array | None, end: Array | None) -> Array:
    """q̈ at the knots of the cubic spline through (t, y), shape like y (Thomas algorithm).

    Continuity of q̇ at the interior knots gives
    h_{k−1} M_{k−1} + 2 (h_{k−1} + h_k) M_k + h_k M_{k+1} = 6 (d_k − d_{k−1}),
    d_k = (y_{k+1} − y_k)/h_k; a clamped end (velocity v) adds 2 h_0 M_0 + h_0 M_1 =
    6 (d_0 − v) (likewise at the end), a natural one M = 0. The matrix is diagonally
    dominant, so elimination without pivoting is stable.
    """
    count = t.size
    h = np.diff(t)
    d = np.diff(y, axis=0) / h[:, None]
    sub, diag, sup = np.zeros(count), np.ones(count), np.zeros(count)
    rhs = np.zeros_like(y)
    sub[1:-1], diag[1:-1], sup[1:-1] = h[:-1], 2 * (h[:-1] + h[1:]), h[1:]
    rhs[1:-1] = 6 * (d[1:] - d[:-1])
    if start is not None:
        diag[0], sup[0], rhs[0] = 2 * h[0], h[0], 6 * (d[0] - start)
    if end is not None:
        sub[-1], diag[-1], rhs[-1] = h[-1], 2 * h[-1], 6 * (end - d[-1])
    c, r = np.zeros(count), np.zeros_like(y)
    c[0], r[0] = sup[0] / diag[0], rhs[0] / diag[0]
    for k in range(1, count):
        denom = diag[k] - sub[k] * c[k - 1]
        c[k] = sup[k] / denom
        r[k] = (rhs[k] - sub[k] * r[k - 1]) / denom
    m = np.zeros_like(y)
    m[-1] = r[-1]
    for k in range(count - 2, -1, -1):
        m[k] = r[k] - c[k] * m[k + 1]
    return m


def _read_npz_table(file: Path, what: str) -> tuple[Array, Array]:
    try:
        # allow_pickle=False: an object array in the file is refused, never unpickled.
        with np.load(file, allow_pickle=False) as data:
            missing = [k for k in ("t", "q") if k not in data.files]
            if missing:
                raise ParameterError(
                    what,
                    f"arrays {sorted(data.files)}",
                    "an .npz with arrays 't' (K,) and 'q' (K, n)",
                )
            times, positions = np.array(data["t"]), np.array(data["q"])
    except ParameterError:
        raise
    except Exception as exc:  # noqa: BLE001 - zipfile, zlib, NumPy format, pickled objects
        raise ParameterError(what, f"{type(exc).__name__}: {exc}", "a readable .npz") from None
    if times.dtype.kind not in "iuf" or positions.dtype.kind not in "iuf":
        raise ParameterError(what, f"t {times.dtype}, q {positions.dtype}", "numeric arrays")
    return times.astype(float), positions.astype(float)


def _read_csv_table(file: Path, what: str, names: list[str] | None) -> tuple[Array, Array]:
    try:
        text = file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ParameterError(what, str(exc), "a readable UTF-8 text file") from None
    rows = [
        (number, [cell.strip() for cell in row])
        for number, row in enumerate(csv.reader(io.StringIO(text)), start=1)
        if row and any(c.strip() for c in row) and not row[0].lstrip().startswith("#")
    ]
    if not rows:
        raise ParameterError(what, "an empty file", "a header (optional) and rows of numbers")
    order = None
    if not all(_is_float(c) for c in rows[0][1]):  # a header naming the columns
        header = rows.pop(0)[1][1:]
        if names is not None:
            if sorted(header) != sorted(names) or len(set(header)) != len(header):
                raise ParameterError(
                    f"{what} header", header, f"the time, then the joints {', '.join(names)}"
                )
            order = [header.index(j) for j in names]
    width = len(rows[0][1]) if rows else 0
    values = np.zeros((len(rows), width))
    for r, (number, cells) in enumerate(rows):
        if len(cells) != width:
            raise ParameterError(f"{what} line {number}", len(cells), f"{width} columns")
        for c, cell in enumerate(cells):
            if not _is_float(cell):
                raise ParameterError(f"{what} line {number}, column {c + 1}", cell, "a number")
            values[r, c] = float(cell)
    if width < 2 or not rows:
        raise ParameterError(what, f"{width} column(s)", "a time column and one per joint")
    positions = values[:, 1:]
    return values[:, 0], positions if order is None else positions[:, order]


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def parameter_key(ref: Reference) -> str | None:
    """A string equal for two references exactly when they are the same trajectory.

    Defined for the built-in analytic references (their type and every parameter, floats
    exact); None for the others, such as a callable, whose description names only its label.
    Used to compute what depends only on the reference once for many runs.
    """
    if type(ref) not in (SinusoidalReference, MinimumJerkReference, HoldReference, TableReference):
        return None
    try:
        return json.dumps([type(ref).__name__, ref.to_dict()], sort_keys=True, allow_nan=True)
    except (TypeError, ValueError):  # a value JSON cannot write: not shared, still correct
        return None


class SharedPerReference:
    """Values that depend only on a reference and an arm, computed once for many runs.

    An entry is found by the reference's :func:`parameter_key`, a further key of the
    caller's, and the model's equality (``pinocchio.Model.__eq__``); for a reference
    without a key the value is computed every time. Keep one for a batch of runs, not for
    longer: entries hold their values for the instance's life.
    """

    def __init__(self) -> None:
        self._entries: list[tuple[str, Any, Any, Any]] = []

    def get(self, reference: Any, model: Any, key: Any, compute: Callable[[], Any]) -> Any:
        """The value for (``reference``, ``model``, ``key``), from ``compute()`` the first time."""
        ref_key = parameter_key(reference)
        if ref_key is None:
            return compute()
        for entry_ref, entry_key, entry_model, value in self._entries:
            if entry_ref == ref_key and entry_key == key and entry_model == model:
                return value
        value = compute()
        self._entries.append((ref_key, key, model, value))
        return value
