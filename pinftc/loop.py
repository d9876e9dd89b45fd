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
    while running:
        t, q, v = robot.read()
        robot.send(ctrl.step(t, q, v))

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

__all__ = ["PERIOD_TOLERANCE", "DigitalController", "DigitalUpdate", "Tracking"]

Array = np.ndarray

PERIOD_TOLERANCE = 1e-6
"""Relative deviation of the time between calls from the expected interval that warns."""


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
            numbers to round-off; False: the reference object).

    Attributes:
        z: The controller's internal state, advanced once per :meth:`step`.
        tracking: The reference and tracking errors at (t, q, q̇) (:class:`Tracking`).
        steps: Number of calls since construction or :meth:`reset`.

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
        self.reset()

    def reset(self) -> None:
        """Back to the initial state (z(0), no previous velocity)."""
        self.z: Array = self.controller.initial_state()
        self.steps = 0
        self._v_prev: Array | None = None
        self._t_prev: float | None = None
        self._a_filtered = np.zeros(self.controller.n)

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
    ) -> tuple[Array, dict[str, Array]]: ...

    def step(
        self,
        t: float,
        q: Sequence[float] | Array,
        v: Sequence[float] | Array,
        *,
        dt: float | None = None,
        diagnostics: bool = False,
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

        Returns:
            The torque to hold until the next call [N m] (clipped at ``torque_limit``), or
            (torque, diagnostics) when ``diagnostics`` is True.

        Raises:
            ParameterError: q or v has the wrong length or is not finite; dt is not > 0;
                t does not exceed the previous call's.

        Warns:
            PinftcWarning: t advanced by more or less than one period (or than ``dt``)
                since the previous call, by more than :data:`PERIOD_TOLERANCE` relative.
        """
        nominal = self.controller.nominal
        nq, nv = nominal.nq, self.controller.n
        if not is_real(t):
            raise ParameterError("t", t, "a finite time [s]")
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
        if not diagnostics:
            return up.tau
        info = dict(self.controller.internals(up.aux, up.de2, up.z))
        for name, block in self.controller.state_layout.items():
            info[name] = up.z[block].copy()
        info.update(
            e1=up.e1, e2=up.e2, acceleration=self._a_filtered.copy(), tau_unclipped=up.tau_unclipped
        )
        return up.tau, info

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
