"""Run outcomes: did the controller ride through the fault? Judged from stated criteria.

A run ends in one of four outcomes (:data:`OUTCOMES`, best first):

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
``diverged``
    The state left its bounds (``Scenario.velocity_bound``, or a non-finite value): the
    simulator stopped the run early.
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

__all__ = ["OUTCOMES", "Criteria", "Outcome", "judge"]

OUTCOMES: tuple[str, ...] = ("recovered", "degraded", "diverged", "error")
"""Every outcome, best first."""

Array = np.ndarray


@dataclass(frozen=True)
class Criteria:
    """What counts as recovered (see the module docstring for the exact rule).

    Attributes:
        band: Largest position error ``max_i |e1_i|`` still counted as tracking [rad].
        hold: Length of the final window in which the error must stay inside the band [s].
    """

    band: float = 0.01
    hold: float = 1.0

    def __post_init__(self) -> None:
        for name, unit in (("band", "rad"), ("hold", "s")):
            value = getattr(self, name)
            if not (is_real(value) and math.isfinite(value) and value > 0):
                raise ParameterError(f"criteria.{name}", value, f"a finite number > 0 [{unit}]")

    def to_dict(self) -> dict[str, float]:
        """JSON-serialisable form."""
        return {k: float(v) for k, v in asdict(self).items()}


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
) -> Outcome:
    """The outcome of a run from its logged position errors.

    Args:
        t: Sample times [s], shape (N,).
        e1: Position errors [rad], shape (N, n).
        fault_onset: First fault onset [s] (inf without a fault).
        status: The simulator's status (``"completed"`` or ``"diverged"``).
        message: The simulator's message for a diverged run.
        criteria: Band and window; default :class:`Criteria`.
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
    kind = "recovered" if final_error <= criteria.band else "degraded"
    return Outcome(kind, final_error=final_error, t_recover=t_recover, criteria=criteria)
