"""Joint-limit checks of a reference and an initial posture.

Shared by :class:`pinftc.Scenario` (which warns when a scenario leaves its arm's limits)
and :mod:`pinftc.defaults` (which keeps its default reference inside them); the names stay
importable from :mod:`pinftc.defaults`.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from pinftc.errors import PinftcWarning
from pinftc.reference import Reference
from pinftc.robot import RobotModel

__all__ = [
    "angle_limits",
    "reference_limit_violations",
    "warn_initial_limits",
    "warn_reference_limits",
]

Array = np.ndarray


def angle_limits(robot: RobotModel) -> tuple[Array, Array]:
    """Lower and upper joint-angle limits (length nv) [rad or m].

    Continuous joints (nq = 2) and joints whose URDF limits are absent (both 0) or not
    finite get ±inf.
    """
    model = robot.model
    lower = np.full(robot.nv, -np.inf)
    upper = np.full(robot.nv, np.inf)
    lo_q, hi_q = robot.lower_position_limit, robot.upper_position_limit
    for j in range(1, model.njoints):
        if model.nqs[j] != 1:
            continue
        iq, iv = model.idx_qs[j], model.idx_vs[j]
        lo, hi = float(lo_q[iq]), float(hi_q[iq])
        if math.isfinite(lo) and math.isfinite(hi) and hi > lo:
            lower[iv], upper[iv] = lo, hi
    return lower, upper


def reference_limit_violations(
    robot: RobotModel, reference: Reference, duration: float, step: float = 0.01
) -> list[tuple[str, float, float, float, float]]:
    """Joints whose reference leaves the joint limits, with the first time it does.

    Args:
        robot: The arm.
        reference: The desired trajectory (joint angles).
        duration: Checked horizon [s].
        step: Sampling step of the check [s].

    Returns:
        One ``(joint, time [s], value, lower, upper)`` per offending joint.
    """
    lower, upper = angle_limits(robot)
    if not (np.any(np.isfinite(lower)) or np.any(np.isfinite(upper))):
        return []
    times = np.linspace(0.0, duration, max(2, int(math.ceil(duration / step)) + 1))
    qd = np.array([reference(float(t))[0] for t in times])
    out = []
    for i, name in enumerate(robot.joint_names):
        bad = np.flatnonzero((qd[:, i] < lower[i]) | (qd[:, i] > upper[i]))
        if bad.size:
            k = int(bad[0])
            out.append((name, float(times[k]), float(qd[k, i]), float(lower[i]), float(upper[i])))
    return out


def warn_initial_limits(robot: RobotModel, q0: Array) -> None:
    """Emit a :class:`PinftcWarning` per joint whose initial angle is outside its limits.

    A warning, not a refusal: the simulator does not model joint stops, so such a run is
    well defined, but it is probably not what was meant (a posture of another arm, degrees
    for radians).
    """
    lower, upper = angle_limits(robot)
    q = np.asarray(q0, dtype=float)
    for i in np.flatnonzero((q < lower) | (q > upper)):
        warnings.warn(
            f"q0 of joint {robot.joint_names[i]!r} = {q[i]:.4g} is outside its limits "
            f"[{lower[i]:.4g}, {upper[i]:.4g}]",
            PinftcWarning,
            stacklevel=3,
        )


def warn_reference_limits(robot: RobotModel, reference: Reference, duration: float) -> None:
    """Emit a :class:`PinftcWarning` per joint whose reference leaves its limits (says when)."""
    for joint, t, value, lo, hi in reference_limit_violations(robot, reference, duration):
        warnings.warn(
            f"reference leaves the limits of joint {joint!r} at t = {t:.3g} s "
            f"(q_d = {value:.4g}, limits [{lo:.4g}, {hi:.4g}])",
            PinftcWarning,
            stacklevel=2,
        )
