"""A controller driven step by step, the way a real robot's control loop calls it.

On hardware nothing integrates the controller for you: every period T_c the loop reads
(q, q̇) from the encoders, asks for a torque, and sends it to the drives, which hold it
until the next period (zero-order hold). :class:`DigitalController` is that discrete-time
controller (SPEC section 3, "Sampled mode"): it keeps the internal state z (the AFTSMC's
u_sw and ρ̂) and the previous measured velocity between calls, estimates q̈ by the
backward difference ``(q̇_k − q̇_{k−1}) / T_c`` (optionally low-pass filtered), and advances
z by forward Euler over T_c. Given the same measurements it computes exactly the torques
:func:`pinftc.simulate` uses in sampled mode.

Example::

    ctrl = DigitalController(AFTSMC(nominal, gains), reference, period=1e-3)
    while running:
        q, v = robot.read()
        robot.send(ctrl.step(t, q, v))
        t += 1e-3
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from pinftc.controllers.base import Controller
from pinftc.errors import ParameterError
from pinftc.reference import Reference

__all__ = ["DigitalController"]

Array = np.ndarray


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

    Attributes:
        z: The controller's internal state, advanced once per :meth:`step`.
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
    ) -> None:
        if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
            raise ParameterError("period", period, "a finite number > 0 [s]")
        if not (math.isfinite(acceleration_filter) and acceleration_filter >= 0):
            raise ParameterError("acceleration_filter", acceleration_filter, ">= 0 [s]")
        n = controller.n
        if getattr(reference, "n", n) != n:
            raise ParameterError("reference", reference.n, f"a reference of {n} joints")
        limit = None
        if torque_limit is not None:
            limit = np.asarray(torque_limit, dtype=float).reshape(-1)
            if limit.shape != (n,) or not np.all(limit > 0):
                raise ParameterError("torque_limit", limit.tolist(), f"{n} limits > 0 [N m]")
        self.controller = controller
        self.reference = reference
        self.period = float(period)
        self.torque_limit = limit
        self._blend = self.period / (self.period + acceleration_filter)
        self._model = controller.nominal.model
        self._euclidean = controller.nominal.is_euclidean
        self.reset()

    def reset(self) -> None:
        """Back to the initial state (z(0), no previous velocity)."""
        self.z: Array = self.controller.initial_state()
        self.steps = 0
        self._v_prev: Array | None = None
        self._a_filtered = np.zeros(self.controller.n)

    def errors(self, t: float, q: Array, v: Array) -> tuple[Array, Array, Array]:
        """(e1, e2, q̈_d) at time t (S4): e1 = q ⊖ q_d, e2 = q̇ − q̇_d."""
        qd, vd, ad = self.reference(t)
        if self._euclidean:
            e1 = q - qd
        else:
            e1 = pin.difference(self._model, self.controller.nominal.configuration(qd), q)
        return e1, v - vd, ad

    def step(self, t: float, q: Sequence[float] | Array, v: Sequence[float] | Array) -> Array:
        """One control period: measurements in, torque out, internal state advanced.

        Args:
            t: Time of the measurement [s].
            q: Measured configuration (length nq).
            v: Measured joint velocities [rad/s] (length nv).

        Returns:
            The torque to hold until the next call [N m] (clipped at ``torque_limit``).

        Raises:
            ParameterError: q or v has the wrong length or is not finite.
        """
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        nq, nv = self.controller.nominal.nq, self.controller.n
        if q.shape != (nq,) or not np.all(np.isfinite(q)):
            raise ParameterError("q", q.tolist(), f"{nq} finite numbers")
        if v.shape != (nv,) or not np.all(np.isfinite(v)):
            raise ParameterError("v", v.tolist(), f"{nv} finite numbers [rad/s]")
        a_est = np.zeros(nv) if self._v_prev is None else (v - self._v_prev) / self.period
        self._a_filtered = self._a_filtered + self._blend * (a_est - self._a_filtered)
        self._v_prev = v.copy()
        e1, e2, ad = self.errors(t, q, v)
        tau, aux = self.controller.torque(t, q, v, e1, e2, ad, self.z)
        de2 = self._a_filtered - ad
        self.z = self.z + self.period * self.controller.state_derivative(aux, de2, self.z)
        self.steps += 1
        if self.torque_limit is not None:
            tau = np.clip(tau, -self.torque_limit, self.torque_limit)
        return np.asarray(tau, dtype=float)
