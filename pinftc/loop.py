"""A controller driven step by step, the way a real robot's control loop calls it.

On hardware nothing integrates the controller for you: every period T_c the loop reads
(q, q̇) from the encoders, asks for a torque, and sends it to the drives, which hold it
until the next period (zero-order hold). :class:`DigitalController` is that discrete-time
controller (docs/method.md §3, "Sampled mode"): it keeps the internal state z (the AFTSMC's
u_sw and ρ̂) and the previous measured velocity between calls, estimates q̈ by the
backward difference ``(q̇_k − q̇_{k−1}) / T_c`` (optionally low-pass filtered), and advances
z by forward Euler over T_c. Given the same measurements it computes exactly the torques
:func:`pinftc.simulate` uses in sampled mode.

Example::

    ctrl = DigitalController(AFTSMC(nominal, gains), reference, period=1e-3)
    ctrl.warmup()  # compile the law's kernels now, not in the first period (~0.5 s)
    tau = np.empty(nominal.nv)
    while running:
        t, q, v = robot.read()
        robot.send(ctrl.step(t, q, v, out=tau))  # out=: no allocation per period
    stats = ctrl.statistics()  # execution time, periodicity: min, mean, max, p99; overruns

Time must advance by one period between calls; a late or skipped period gives a
:class:`~pinftc.errors.PinftcWarning` unless the measured interval is passed as ``dt``,
and time standing still or going back is a :class:`~pinftc.errors.ParameterError`.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal, overload

import numpy as np
import pinocchio as pin

from pinftc import _kernels
from pinftc._validation import is_real
from pinftc.controllers.base import Controller
from pinftc.errors import ParameterError, PinftcWarning
from pinftc.reference import Reference

__all__ = [
    "OVERRUN_TOLERANCE",
    "PERIOD_TOLERANCE",
    "STATISTICS_WINDOW",
    "DigitalController",
    "DigitalUpdate",
    "LoopStatistics",
    "TimingStatistics",
    "Tracking",
]

Array = np.ndarray

PERIOD_TOLERANCE = 1e-6
"""Relative deviation of the time between calls from the expected interval that warns."""

OVERRUN_TOLERANCE = 0.1
"""Relative lateness of the wall-clock time between step calls that counts as an overrun:
a periodicity above (1 + OVERRUN_TOLERANCE) T_c (:meth:`DigitalController.statistics`)."""

STATISTICS_WINDOW = 100_000
"""Steps kept in the timing ring buffers: min, mean, max and p99 cover the last ones."""

_clock = time.perf_counter_ns  # the timing statistics' clock [ns] (a module name: tests fake it)


def _measurement(name: str, value: object, expected: str) -> Array:
    """A measured vector as floats, or a ParameterError saying what was expected."""
    if isinstance(value, (str, bytes)):
        raise ParameterError(name, value, expected)
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, value, expected) from None


class Tracking:
    """The reference and the tracking errors at (t, q, q̇) (S4), for any arm.

    With numba on and a reference that has a compiled form (sinusoidal, minimum-jerk,
    hold) one kernel evaluates it instead of the object's many small NumPy calls.

    Args:
        reference: The desired trajectory (joint angles).
        robot: The arm (its configuration space: ``model``, ``is_euclidean``,
            ``configuration``).
        compiled: Use the reference's kernel where it has one (False: the object).
    """

    def __init__(self, reference: Reference, robot: Any, *, compiled: bool = True) -> None:
        self.reference = reference
        self._robot = robot
        self._n = robot.nv
        self._compiled = None
        if compiled and _kernels.NUMBA_ENABLED:
            from pinftc.engine import lower_reference  # lazy: the engine is heavy

            self._compiled = lower_reference(reference, self._n)

    def __call__(self, t: float, q: Array, v: Array) -> tuple[Array, Array, Array, Array, Array]:
        """(q_d, q̇_d, q̈_d, e1, e2) at time t [s]: e1 = q ⊖ q_d, e2 = q̇ − q̇_d (S4)."""
        if self._compiled is not None:
            out = np.empty((3, self._n))
            _kernels.reference_values(t, *self._compiled, out)
            qd, vd, ad = out
        else:
            qd, vd, ad = self.reference(t)
        robot = self._robot
        if robot.is_euclidean:
            e1 = q - qd
        else:
            e1 = pin.difference(robot.model, robot.configuration(qd), q)
        return qd, vd, ad, e1, v - vd


@dataclass(frozen=True)
class DigitalUpdate:
    """One control period's outcome (:meth:`DigitalController.update`).

    Attributes:
        tau: The command sent, clipped at the torque limit [N m].
        tau_unclipped: The law's torque before clipping [N m].
        clipped: Per joint, whether the command was clipped (anti-windup was applied, S27).
        aux: The law's intermediate values (for its internals).
        de2: ė2 estimate: filtered backward-difference q̈ minus q̈_d [rad/s²].
        z: The internal state the torque was computed with (before the advance).
        e1: Position error q ⊖ q_d [rad] (S4).
        e2: Velocity error q̇ − q̇_d [rad/s] (S4).
    """

    tau: Array
    tau_unclipped: Array
    clipped: Array
    aux: Any
    de2: Array
    z: Array
    e1: Array
    e2: Array


@dataclass(frozen=True)
class TimingStatistics:
    """Summary of one timing series over the window, named as ros2_control's statistics.

    Attributes:
        min: Smallest value [s] (NaN with no sample).
        mean: Mean [s].
        max: Largest value [s].
        p99: 99th percentile [s], nearest rank: the smallest sample that at least 99 % of
            the samples do not exceed.
        count: Samples in the window (at most :data:`STATISTICS_WINDOW`).
    """

    min: float
    mean: float
    max: float
    p99: float
    count: int

    def __post_init__(self) -> None:
        if isinstance(self.count, bool) or not isinstance(self.count, int) or self.count < 0:
            raise ParameterError("count", self.count, "an integer >= 0")

    @classmethod
    def of(cls, samples_ns: Array) -> TimingStatistics:
        """The summary of integer nanosecond samples."""
        count = int(samples_ns.shape[0])
        if count == 0:
            return cls(math.nan, math.nan, math.nan, math.nan, 0)
        ordered = np.sort(samples_ns)
        rank = math.ceil(0.99 * count) - 1
        return cls(
            int(ordered[0]) / 1e9,
            int(ordered.sum()) / count / 1e9,
            int(ordered[-1]) / 1e9,
            int(ordered[rank]) / 1e9,
            count,
        )


@dataclass(frozen=True)
class LoopStatistics:
    """Timing of :meth:`DigitalController.step` calls (:meth:`DigitalController.statistics`).

    Attributes:
        execution_time: Wall-clock time spent inside each step call [s].
        periodicity: Wall-clock time between the starts of successive step calls [s].
        overruns: Steps since :meth:`DigitalController.reset` whose execution time
            exceeded the period T_c, or whose periodicity exceeded
            (1 + :data:`OVERRUN_TOLERANCE`) T_c (a step counts once).
    """

    execution_time: TimingStatistics
    periodicity: TimingStatistics
    overruns: int

    def __post_init__(self) -> None:
        if isinstance(self.overruns, bool) or not isinstance(self.overruns, int):
            raise ParameterError("overruns", self.overruns, "an integer >= 0")
        if self.overruns < 0:
            raise ParameterError("overruns", self.overruns, "an integer >= 0")


# The law's aux (Controller.torque's second value) from the compiled law's terms (a_cmd,
# term 1, term 2: rows of the work array), for Controller.internals in diagnostics.
_AUX = {
    _kernels.LAW_CTC: lambda terms: None,
    _kernels.LAW_AFTSMC: lambda terms: (terms[1].copy(), terms[2].copy()),  # (w, σ)
    _kernels.LAW_SMC: lambda terms: terms[2].copy(),  # s
    _kernels.LAW_REF25: lambda terms: terms[2].copy(),  # s
    _kernels.LAW_REF27: lambda terms: (terms[1].copy(), terms[2].copy()),  # (T, s)
}


class DigitalController:
    """A :class:`~pinftc.controllers.base.Controller` run at a fixed period, state carried.

    Args:
        controller: The control law (built on the nominal model).
        reference: The desired trajectory (joint angles).
        period: T_c [s] > 0.
        acceleration_filter: Time constant τ_f [s] of the first-order low-pass on the
            backward-difference acceleration (0: none); the filter update is
            ``a_f += T_c / (T_c + τ_f) (a_est − a_f)``.
        torque_limit: Per-joint |τ| limits [N m] applied to the output (None: none).
        compiled: Evaluate the reference with its numba kernel where it has one (same
            numbers to round-off; False: the reference object), and run :meth:`step` on
            the compiled law where it can (below).

    :meth:`step` runs the law compiled when numba is on, the controller and the reference
    lower themselves (the five built-in laws without anti-windup (S27); sinusoidal,
    minimum-jerk and hold references) and the joints are Euclidean: one kernel before the
    nominal RNEA, one after, on work arrays allocated here, with the same numbers bit for
    bit as the generic path (``generic_reason`` says why not otherwise). With
    ``out=`` it allocates nothing per call. Every call is timed (:meth:`statistics`).

    Attributes:
        z: The controller's internal state, advanced once per :meth:`step` (in place on
            the compiled path).
        tracking: The reference and tracking errors at (t, q, q̇) (:class:`Tracking`).
        steps: Number of calls since construction or :meth:`reset`.
        generic_reason: Why :meth:`step` runs on the generic path, None when compiled.

    Raises:
        ParameterError: bad period, filter or limits.
    """

    def __init__(
        self,
        controller: Controller,
        reference: Reference,
        period: float,
        *,
        acceleration_filter: float = 0.0,
        torque_limit: Sequence[float] | Array | None = None,
        compiled: bool = True,
    ) -> None:
        if not (is_real(period) and math.isfinite(period) and period > 0):
            raise ParameterError("period", period, "a finite number > 0 [s]")
        if not (
            is_real(acceleration_filter)
            and math.isfinite(acceleration_filter)
            and acceleration_filter >= 0
        ):
            raise ParameterError("acceleration_filter", acceleration_filter, "a number >= 0 [s]")
        n = controller.n
        if getattr(reference, "n", n) != n:
            raise ParameterError("reference", reference.n, f"a reference of {n} joints")
        limit = None
        if torque_limit is not None:
            expected = f"None or {n} limits > 0 [N m]"
            if isinstance(torque_limit, str):
                raise ParameterError("torque_limit", torque_limit, expected)
            try:
                limit = np.asarray(torque_limit, dtype=float).reshape(-1)
            except (TypeError, ValueError):
                raise ParameterError("torque_limit", torque_limit, expected) from None
            if limit.shape != (n,) or not np.all(limit > 0):
                raise ParameterError("torque_limit", limit.tolist(), expected)
        self.controller = controller
        self.reference = reference
        self.period = float(period)
        self.torque_limit = limit
        self.acceleration_filter = float(acceleration_filter)
        self.tracking = Tracking(reference, controller.nominal, compiled=compiled)
        self._model, self._data = controller.nominal.model, controller._data  # its RNEA's
        self.generic_reason: str | None = None
        self._law = -1  # the compiled law's code; -1: the generic path
        self._params = np.zeros((_kernels.DIGITAL_ROWS - _kernels.DIGITAL_PARAMS, n))
        lowered = self._lower(compiled)
        if isinstance(lowered, str):
            self.generic_reason = lowered
        else:
            self._law = lowered
            if limit is not None:
                self._params[-1] = limit
        self._exec_ns = np.zeros(STATISTICS_WINDOW, dtype=np.int64)
        self._period_ns = np.zeros(STATISTICS_WINDOW, dtype=np.int64)
        self.reset()

    def _lower(self, compiled: bool) -> int | str:
        """The law code for the compiled step (its rows put in ``_params``), or why not."""
        controller, nominal = self.controller, self.controller.nominal
        if not compiled:
            return "compiled=False"
        if not _kernels.NUMBA_ENABLED:
            return "numba is disabled (PINFTC_DISABLE_NUMBA) or missing"
        if not nominal.is_euclidean:
            return "the arm has non-Euclidean joints (q ⊖ q_d is pin.difference)"
        if controller.saturation_aware:
            return "the controller's anti-windup (S27) runs on the generic path"
        lowered = controller.lower()
        if isinstance(lowered, str):
            return lowered
        if self.tracking._compiled is None:
            return f"the reference ({type(self.reference).__name__}) has no compiled form"
        law, rows = lowered
        ref_kind, ref_rows = self.tracking._compiled
        self._ref_kind = int(ref_kind)
        self._params[: rows.shape[0]] = rows
        self._params[_kernels.LAW_ROWS : _kernels.LAW_ROWS + 4] = ref_rows
        return int(law)

    def reset(self) -> None:
        """Back to the initial state (z(0), no previous velocity)."""
        self.z: Array = self.controller.initial_state()
        self.steps = 0
        self._v_prev: Array | None = None
        self._t_prev: float | None = None
        self._a_filtered = np.zeros(self.controller.n)
        # The compiled step's work array (_kernels.DIGITAL_BLOCKS, then the parameters);
        # _v_prev and _a_filtered are views of its rows while only step runs (update
        # rebinds them: step copies them back in).
        work = np.zeros((_kernels.DIGITAL_ROWS, self.controller.n))
        work[_kernels.DIGITAL_PARAMS :] = self._params
        self._work = work
        self._buf_v, self._buf_af = work[0], work[1]  # v_prev, a_filtered
        self._terms = work[_kernels.DIGITAL_PARAMS - 3 : _kernels.DIGITAL_PARAMS]
        self._zdot = np.zeros(self.z.shape[0])
        # Timing ring buffers (statistics): counts since reset, the last start [ns].
        self._exec_count = 0
        self._period_count = 0
        self._overruns = 0
        self._last_start: int | None = None

    def warmup(self) -> float:
        """Evaluate the law once, off the record, so its compiled kernels are ready.

        The first call of a numba-compiled law compiles it (about 0.5 s for the AFTSMC),
        far longer than a control period: call this before the loop starts. The state
        (z, step count, previous velocity and time) is left untouched.

        Returns:
            The time it took [s].
        """
        start = time.perf_counter()
        qd, vd, ad = self.reference(0.0)
        q = self.controller.nominal.configuration(np.asarray(qd, dtype=float))
        e1, e2, ad = self.errors(0.0, q, np.asarray(vd, dtype=float))
        z = self.z.copy()
        tau, aux = self.controller.torque(0.0, q, np.asarray(vd, dtype=float), e1, e2, ad, z)
        self.controller.state_derivative(aux, np.zeros(self.controller.n), z)
        self.controller.internals(aux, np.zeros(self.controller.n), z)
        if self._law >= 0:  # the compiled step's kernels, on scratch copies
            work = self._work.copy()
            v = np.asarray(vd, dtype=float)
            _kernels.digital_command(
                0.0, self.period, 1.0, False, q, v, work, z, self._law, self._ref_kind
            )
            _kernels.digital_advance(
                self._law, self.period, False, v.copy(), work, z, self._zdot.copy(),
                np.empty(self.controller.n),
            )  # fmt: skip
        return time.perf_counter() - start

    def errors(self, t: float, q: Array, v: Array) -> tuple[Array, Array, Array]:
        """(e1, e2, q̈_d) at time t (S4): e1 = q ⊖ q_d, e2 = q̇ − q̇_d."""
        _, _, ad, e1, e2 = self.tracking(t, q, v)
        return e1, e2, ad

    @overload
    def step(
        self,
        t: float,
        q: Sequence[float] | Array,
        v: Sequence[float] | Array,
        *,
        dt: float | None = None,
        diagnostics: Literal[False] = False,
        out: Array | None = None,
    ) -> Array: ...

    @overload
    def step(
        self,
        t: float,
        q: Sequence[float] | Array,
        v: Sequence[float] | Array,
        *,
        dt: float | None = None,
        diagnostics: Literal[True],
        out: Array | None = None,
    ) -> tuple[Array, dict[str, Array]]: ...

    def step(
        self,
        t: float,
        q: Sequence[float] | Array,
        v: Sequence[float] | Array,
        *,
        dt: float | None = None,
        diagnostics: bool = False,
        out: Array | None = None,
    ) -> Array | tuple[Array, dict[str, Array]]:
        """One control period: measurements in, torque out, internal state advanced.

        Args:
            t: Time of the measurement [s]; must exceed the previous call's.
            q: Measured configuration (length nq), or joint angles (length nv, mapped
                with ``robot.configuration``; for continuous joints nq != nv).
            v: Measured joint velocities [rad/s] (length nv).
            dt: Measured time since the previous call [s] (default: the period T_c). It
                replaces T_c in the backward-difference acceleration, its filter and the
                forward-Euler advance of z.
            diagnostics: Also return the controller's internals (e.g. the AFTSMC's
                ``sigma``, ``s``), the blocks of z used for this torque (``u_sw``,
                ``rho_hat``), ``e1``, ``e2``, ``acceleration`` (the q̈ estimate) and
                ``tau_unclipped``. Nothing extra is computed when False.
            out: A writable C-contiguous float64 array of shape (nv,) that receives the
                torque and is returned (then the compiled step allocates nothing).

        Returns:
            The torque to hold until the next call [N m] (clipped at ``torque_limit``), or
            (torque, diagnostics) when ``diagnostics`` is True; the torque is ``out``
            when given, else a new array.

        Raises:
            ParameterError: q or v has the wrong length or is not finite; dt is not > 0
                (or a bool); t does not exceed the previous call's; ``out`` is not a
                writable float64 array of shape (nv,).

        Warns:
            PinftcWarning: t advanced by more or less than one period (or than ``dt``)
                since the previous call, by more than :data:`PERIOD_TOLERANCE` relative.
        """
        start = _clock()
        if out is not None:
            self._check_out(out)
        if isinstance(dt, bool):  # bools are not numbers
            raise ParameterError("dt", dt, "a finite number > 0 [s] (the measured interval)")
        if not is_real(t):
            raise ParameterError("t", t, "a finite time [s]")
        if self._law >= 0:  # Euclidean joints: nq = nv
            shape = self._work.shape[1:]
            q = _measurement("q", q, f"{shape[0]} finite numbers")
            if q.shape != shape:
                raise ParameterError("q", q.tolist(), f"{shape[0]} finite numbers")
            v = _measurement("v", v, f"{shape[0]} finite numbers [rad/s]")
            if v.shape != shape:
                raise ParameterError("v", v.tolist(), f"{shape[0]} finite numbers [rad/s]")
            interval = self._interval(float(t), dt)
            result = self._compiled_period(float(t), q, v, interval, diagnostics, out)
            self._record(start)
            return result
        nominal = self.controller.nominal
        nq, nv = nominal.nq, self.controller.n
        expected_q = f"{nq} finite numbers" + (f" (or {nv} joint angles)" if nq != nv else "")
        q = _measurement("q", q, expected_q)
        v = _measurement("v", v, f"{nv} finite numbers [rad/s]")
        if q.shape == (nv,) and nq != nv and np.all(np.isfinite(q)):
            q = nominal.configuration(q)
        if q.shape != (nq,) or not np.all(np.isfinite(q)):
            raise ParameterError("q", q.tolist(), expected_q)
        if v.shape != (nv,) or not np.all(np.isfinite(v)):
            raise ParameterError("v", v.tolist(), f"{nv} finite numbers [rad/s]")
        interval = self._interval(float(t), dt)
        up = self.update(float(t), q, v, interval)
        tau = up.tau
        if out is not None:
            out[...] = tau
            tau = out
        if not diagnostics:
            self._record(start)
            return tau
        info = dict(self.controller.internals(up.aux, up.de2, up.z))
        for name, block in self.controller.state_layout.items():
            info[name] = up.z[block].copy()
        info.update(
            e1=up.e1, e2=up.e2, acceleration=self._a_filtered.copy(), tau_unclipped=up.tau_unclipped
        )
        self._record(start)
        return tau, info

    def _check_out(self, out: object) -> None:
        """ParameterError unless ``out`` can receive the torque."""
        n = self.controller.n
        if not (
            isinstance(out, np.ndarray)
            and out.shape == (n,)
            and out.dtype == np.float64
            and out.flags.c_contiguous
            and out.flags.writeable
        ):
            got = (
                f"array of shape {out.shape}, dtype {out.dtype}"
                + ("" if out.flags.writeable else ", read-only")
                if isinstance(out, np.ndarray)
                else type(out).__name__
            )
            raise ParameterError(
                "out", got, f"a writable C-contiguous float64 array of shape ({n},)"
            )

    def _compiled_period(
        self, t: float, q: Array, v: Array, interval: float, diagnostics: bool, out: Array | None
    ) -> Array | tuple[Array, dict[str, Array]]:
        """The period of :meth:`update` by the compiled law (same numbers), on checked shapes."""
        work = self._work
        if self._v_prev is not None and self._v_prev is not self._buf_v:
            work[0] = self._v_prev  # update() ran since: take its state
        if self._a_filtered is not self._buf_af:
            work[1] = self._a_filtered
        z = self.z
        law, terms = self._law, self._terms
        blend = interval / (interval + self.acceleration_filter)
        if not _kernels.digital_command(
            t, interval, blend, self._v_prev is not None, q, v, work, z, law, self._ref_kind
        ):
            bad, value = ("q", q) if not np.all(np.isfinite(q)) else ("v", v)
            raise ParameterError(
                bad,
                value.tolist(),
                f"{value.shape[0]} finite numbers" + (" [rad/s]" if bad == "v" else ""),
            )
        self._v_prev, self._a_filtered, self._t_prev = self._buf_v, self._buf_af, t
        tau = pin.rnea(self._model, self._data, q, v, terms[0])
        z_before = z.copy() if diagnostics else z
        sent = tau if out is None else out  # rnea's array is new: the one returned
        _kernels.digital_advance(
            law, interval, self.torque_limit is not None, tau, work, z, self._zdot, sent
        )
        self.steps += 1
        if not diagnostics:
            return sent
        de2 = work[7].copy()
        info = dict(self.controller.internals(_AUX[law](terms), de2, z_before))
        for name, block in self.controller.state_layout.items():
            info[name] = z_before[block].copy()
        info.update(
            e1=work[5].copy(),
            e2=work[6].copy(),
            acceleration=work[1].copy(),
            tau_unclipped=work[8].copy(),
        )
        return sent, info

    def _record(self, start: int) -> None:
        """Record the step's execution time and periodicity from its start [ns]."""
        end = _clock()
        period_ns = self.period * 1e9
        overrun = False
        i = self._exec_count % STATISTICS_WINDOW
        self._exec_ns[i] = end - start
        self._exec_count += 1
        if end - start > period_ns:
            overrun = True
        if self._last_start is not None:
            gap = start - self._last_start
            self._period_ns[self._period_count % STATISTICS_WINDOW] = gap
            self._period_count += 1
            if gap > (1.0 + OVERRUN_TOLERANCE) * period_ns:
                overrun = True
        self._last_start = start
        if overrun:
            self._overruns += 1

    def statistics(self) -> LoopStatistics:
        """Timing of the step calls since :meth:`reset`, as ros2_control reports it.

        ``execution_time`` is the wall-clock time inside each :meth:`step` call (checks
        included; ``time.perf_counter_ns``), ``periodicity`` the time between the starts of
        successive calls; both summarised (min, mean, max, p99 [s], count) over the last
        :data:`STATISTICS_WINDOW` steps. ``overruns`` counts the steps since reset whose
        execution time exceeded T_c or whose periodicity exceeded
        (1 + :data:`OVERRUN_TOLERANCE`) T_c. Calls that raised are not counted.
        """
        exec_n = min(self._exec_count, STATISTICS_WINDOW)
        period_n = min(self._period_count, STATISTICS_WINDOW)
        return LoopStatistics(
            TimingStatistics.of(self._exec_ns[:exec_n]),
            TimingStatistics.of(self._period_ns[:period_n]),
            self._overruns,
        )

    def update(self, t: float, q: Array, v: Array, interval: float) -> DigitalUpdate:
        """The control period of :meth:`step` on checked measurements, without the checks.

        The backward-difference q̈ estimate and its low-pass filter, the law's torque,
        clipping, anti-windup where a joint was clipped (S27) and the forward-Euler advance
        of z over ``interval``. Sampled-mode simulation (:mod:`pinftc.plants.sampled`) runs
        its controller through this method.

        Args:
            t: Time of the measurement [s].
            q: Measured configuration (length nq).
            v: Measured joint velocities [rad/s] (length nv).
            interval: The time this period stands for [s] (> 0).

        Returns:
            The period's outcome; ``self.z`` is advanced and the velocity kept.
        """
        a_est = np.zeros(v.shape[0]) if self._v_prev is None else (v - self._v_prev) / interval
        blend = interval / (interval + self.acceleration_filter)
        self._a_filtered = self._a_filtered + blend * (a_est - self._a_filtered)
        self._v_prev = v.copy()
        self._t_prev = t
        _, _, ad, e1, e2 = self.tracking(t, q, v)
        z = self.z
        tau, aux = self.controller.torque(t, q, v, e1, e2, ad, z)
        de2 = self._a_filtered - ad
        zdot = self.controller.state_derivative(aux, de2, z)
        tau = np.asarray(tau, dtype=float)
        sent = (
            tau
            if self.torque_limit is None
            else np.clip(tau, -self.torque_limit, self.torque_limit)
        )
        over = sent != tau
        if over.any():  # anti-windup (S27)
            zdot = self.controller.saturation_feedback(zdot, aux, de2, z, tau, over)
        self.z = z + interval * zdot
        self.steps += 1
        return DigitalUpdate(sent, tau, over, aux, de2, z, e1, e2)

    def _interval(self, t: float, dt: float | None) -> float:
        """The interval this step stands for; checks that time advanced as expected."""
        if dt is not None and not (is_real(dt) and math.isfinite(dt) and dt > 0):  # a bool is not
            raise ParameterError("dt", dt, "a finite number > 0 [s] (the measured interval)")
        expected = self.period if dt is None else float(dt)
        if not math.isfinite(t):
            raise ParameterError("t", t, "a finite time [s]")
        if self._t_prev is None:
            return expected
        elapsed = t - self._t_prev
        if not elapsed > 0:
            raise ParameterError(
                "t",
                t,
                f"later than the previous call's t = {self._t_prev:.9g} s (time must advance; "
                "call reset() to start again)",
            )
        if abs(elapsed - expected) > PERIOD_TOLERANCE * expected:
            what = f"one period T_c = {self.period:g} s" if dt is None else f"dt = {expected:g} s"
            warnings.warn(
                f"time advanced by {elapsed:.6g} s since the previous step, not {what} (a late "
                "or skipped period?); the acceleration estimate and the state update use "
                f"{expected:g} s: pass the measured interval as dt=",
                PinftcWarning,
                stacklevel=3,
            )
        return expected
