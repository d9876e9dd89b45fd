"""Run outcomes: did the controller ride through the fault? Judged from stated criteria.

A run ends in one of five outcomes (:data:`OUTCOMES`, best first; the rule is (S28),
docs/method.md):

``recovered``
    The position error is inside the band at the end and has stayed there for the whole
    judging window: ``max_i max |e1_i(t)| <= band`` for every logged sample ``t`` in
    ``[T - hold, T]``, where ``T`` is the last sample time. The window is the same with or
    without a fault: a run with no fault is judged on its final steady-state window, a run
    with a fault on the error it is left with ``hold`` seconds before the end and after.
    A fault whose onset falls inside the window is judged all the same (the window then
    starts before the fault): campaigns should end at least ``hold`` after the last onset.
``degraded``
    The run completed with finite errors, but left the band inside the window.
``not_converged``
    As degraded, but the error was already outside the band when the first fault struck
    (at the last logged sample before the first onset, which must lie after the start):
    the controller had not converged, so the failure is not the fault's.
``diverged``
    The state left its bounds: ``Scenario.velocity_bound`` or a non-finite value (the
    simulator stopped the run early), or a joint speed ``|q̇_i|`` above
    ``Criteria.velocity_factor`` times the model's velocity limit of that joint (joints
    whose URDF/MJCF states a finite limit > 0; judged from the logged speeds).
``error``
    The run raised an exception (its message is kept); only campaigns produce it.

Besides the outcome, :class:`Outcome` reports ``t_recover``: the earliest logged time, not
before the first fault onset (the start of the run if there is none), from which the error
stays inside the band until the end (NaN if it is outside the band at the end).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from pinftc._validation import is_real
from pinftc.errors import ParameterError

__all__ = ["DEFAULT_VELOCITY_FACTOR", "OUTCOMES", "Criteria", "Outcome", "judge"]

OUTCOMES: tuple[str, ...] = ("recovered", "degraded", "not_converged", "diverged", "error")
"""Every outcome, best first."""

Array = np.ndarray

DEFAULT_VELOCITY_FACTOR = 10.0
"""Default ``Criteria.velocity_factor``: 10 times the arm's own speed limit is no motion
the arm can make (the default references stay within half of it, pinftc.defaults)."""


@dataclass(frozen=True)
class Criteria:
    """What counts as recovered (see the module docstring for the exact rule).

    Attributes:
        band: Largest position error ``max_i |e1_i|`` still counted as tracking [rad].
        hold: Length of the final window in which the error must stay inside the band [s].
        velocity_factor: A joint speed above this multiple of the model's velocity limit
            (URDF/MJCF; joints with a finite limit > 0) counts as diverged (S28) [-].
    """

    band: float = 0.01
    hold: float = 1.0
    velocity_factor: float = DEFAULT_VELOCITY_FACTOR

    def __post_init__(self) -> None:
        for name, unit in (("band", "rad"), ("hold", "s"), ("velocity_factor", "-")):
            value = getattr(self, name)
            if not (is_real(value) and math.isfinite(value) and value > 0):
                raise ParameterError(f"criteria.{name}", value, f"a finite number > 0 [{unit}]")

    def to_dict(self) -> dict[str, float]:
        """JSON-serialisable form; ``velocity_factor`` only when not the default.

        Left out at its default, a scenario's dict (and so a campaign run's key) is the one
        written before the factor existed.
        """
        out = {k: float(v) for k, v in asdict(self).items()}
        if self.velocity_factor == DEFAULT_VELOCITY_FACTOR:
            del out["velocity_factor"]
        return out


@dataclass(frozen=True)
class Outcome:
    """How one run ended.

    Attributes:
        kind: One of :data:`OUTCOMES`.
        final_error: ``max_i max |e1_i|`` over the judging window [rad] (NaN if none).
        t_recover: Earliest time from which the error stays in the band to the end [s]
            (NaN when it does not end inside the band).
        criteria: The criteria applied.
        message: Why a run diverged or failed (empty otherwise).
    """

    kind: str
    final_error: float = math.nan
    t_recover: float = math.nan
    criteria: Criteria = Criteria()
    message: str = ""

    def __post_init__(self) -> None:
        if self.kind not in OUTCOMES:
            raise ParameterError("outcome", self.kind, f"one of {', '.join(OUTCOMES)}")

    def __str__(self) -> str:
        return self.kind

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (NaN becomes None)."""
        return {
            "outcome": self.kind,
            "final_error": None if math.isnan(self.final_error) else self.final_error,
            "t_recover": None if math.isnan(self.t_recover) else self.t_recover,
            "criteria": self.criteria.to_dict(),
            "message": self.message,
        }


def judge(
    t: Array,
    e1: Array,
    *,
    fault_onset: float = math.inf,
    status: str = "completed",
    message: str = "",
    criteria: Criteria | None = None,
    v: Array | None = None,
    velocity_limit: Array | None = None,
    joint_names: tuple[str, ...] = (),
) -> Outcome:
    """The outcome of a run from its logged errors and speeds, by rule (S28).

    Args:
        t: Sample times [s], shape (N,).
        e1: Position errors [rad], shape (N, n).
        fault_onset: First fault onset [s] (inf without a fault).
        status: The simulator's status (``"completed"`` or ``"diverged"``).
        message: The simulator's message for a diverged run.
        criteria: Band, window and speed factor; default :class:`Criteria`.
        v: Joint speeds q̇ [rad/s], shape (N, n); None skips the speed bound.
        velocity_limit: The model's velocity limits [rad/s], shape (n,); entries that are
            not finite and > 0 mean "no limit". None skips the speed bound.
        joint_names: Names for the message (indices when empty).
    """
    criteria = criteria or Criteria()
    if status != "completed" or t.size == 0:
        return Outcome("diverged", criteria=criteria, message=message or status)
    err = np.max(np.abs(e1), axis=1) if e1.ndim == 2 else np.abs(e1)
    if not np.all(np.isfinite(err)):
        return Outcome("diverged", criteria=criteria, message="non-finite position error")
    t_final = float(t[-1])
    window = t >= t_final - criteria.hold
    final_error = float(np.max(err[window]))
    start = float(fault_onset) if math.isfinite(fault_onset) else float(t[0])
    after = t >= start
    outside = np.flatnonzero(after & (err > criteria.band))
    if err[-1] > criteria.band:
        t_recover = math.nan
    elif outside.size == 0:
        t_recover = float(t[np.flatnonzero(after)[0]]) if np.any(after) else math.nan
    else:
        t_recover = float(t[int(outside[-1]) + 1])
    too_fast = _over_speed(t, v, velocity_limit, criteria.velocity_factor, joint_names)
    if too_fast:
        return Outcome(
            "diverged",
            final_error=final_error,
            t_recover=t_recover,
            criteria=criteria,
            message=too_fast,
        )
    if final_error <= criteria.band:
        kind = "recovered"
    else:
        # the error when the first fault struck: the last sample before the onset
        struck = fault_onset <= t_final
        before = np.flatnonzero(t < fault_onset) if struck else np.empty(0, dtype=int)
        unsettled = before.size > 0 and err[before[-1]] > criteria.band
        kind = "not_converged" if unsettled else "degraded"
    return Outcome(kind, final_error=final_error, t_recover=t_recover, criteria=criteria)


def _over_speed(
    t: Array,
    v: Array | None,
    limit: Array | None,
    factor: float,
    names: tuple[str, ...],
) -> str:
    """Why a joint's speed broke ``factor`` × its velocity limit (S28); "" if none did."""
    if v is None or limit is None or v.size == 0:
        return ""
    lim = np.asarray(limit, dtype=float).reshape(-1)
    speeds = np.abs(v.reshape(v.shape[0], -1))
    if speeds.shape[1] != lim.size:
        return ""
    bounded = np.isfinite(lim) & (lim > 0)
    if not np.any(bounded):
        return ""
    bound = np.where(bounded, factor * np.where(bounded, lim, 1.0), np.inf)
    over = speeds > bound
    if not np.any(over):
        return ""
    k, j = (int(x[0]) for x in np.nonzero(over))  # the first sample, then the first joint
    name = names[j] if j < len(names) else f"joint {j}"
    return (
        f"|q̇| of {name!r} reached {speeds[k, j]:.4g} rad/s at t = {float(t[k]):.6g} s, over "
        f"{factor:g} × its velocity limit {lim[j]:.4g} rad/s"
    )
