"""The arms pinftc can load by name (or any model file), each checked by actually loading it.

:func:`robot_catalog` loads every registered robot (shipped URDFs and the fixed-base arms
of example-robot-data, :data:`pinftc.robot.EXAMPLE_ROBOTS`) and reports its joints,
dimensions (nq, nv: they differ for continuous joints) and effort limits. A robot whose
files are missing or broken in the installed data package is reported with the reason,
never raised. :func:`file_entry` reports a URDF/MJCF file given by path the same way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pinftc.errors import PinftcError
from pinftc.robot import EXAMPLE_ROBOTS, SHIPPED_ROBOTS, RobotModel, load_robot, robot_names

__all__ = ["RobotEntry", "file_entry", "format_catalog", "robot_catalog"]


@dataclass(frozen=True)
class RobotEntry:
    """One registered robot, as it loaded (or failed to).

    Attributes:
        name: Registry name.
        source: ``"pinftc"`` (shipped URDF), ``"example-robot-data"`` or ``"file"`` (a path).
        ok: True when the robot loaded and passed validation.
        nq: Configuration dimension (0 if broken).
        nv: Number of actuated joints, the dof (0 if broken).
        joint_names: Actuated joints, in velocity order.
        effort_limit: URDF effort limits [N m] (inf where the URDF gives none).
        locked_joints: Joints locked at load (grippers).
        error: Why it failed to load (empty when ``ok``).
        format: The model file's format, ``"urdf"`` or ``"mjcf"``.
    """

    name: str
    source: str
    ok: bool
    nq: int = 0
    nv: int = 0
    joint_names: tuple[str, ...] = ()
    effort_limit: tuple[float, ...] = ()
    locked_joints: tuple[str, ...] = ()
    error: str = ""
    urdf: str = field(default="", repr=False)
    format: str = "urdf"

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (inf limits become None)."""
        return {
            "name": self.name,
            "source": self.source,
            "ok": self.ok,
            "dof": self.nv,
            "nq": self.nq,
            "nv": self.nv,
            "joint_names": list(self.joint_names),
            "effort_limit": [None if math.isinf(x) else x for x in self.effort_limit],
            "locked_joints": list(self.locked_joints),
            "urdf": self.urdf,
            "format": self.format,
            "error": self.error,
        }


def _entry(name: str, **load: Any) -> RobotEntry:
    source = "pinftc" if name in SHIPPED_ROBOTS else "example-robot-data"
    try:
        robot = load_robot(name, **load)
    except PinftcError as exc:
        return RobotEntry(name, source, ok=False, error=str(exc))
    except Exception as exc:  # a broken data package must not crash the listing
        return RobotEntry(name, source, ok=False, error=f"{type(exc).__name__}: {exc}")
    return _loaded_entry(name, source, robot)


def file_entry(
    path: str,
    *,
    locked_joints: Sequence[str] | None = None,
    lock_branches: bool = False,
    validate: bool = True,
) -> RobotEntry:
    """Load a URDF/MJCF file given by path and report it (``pinftc robots PATH``).

    Unlike a catalog arm, a file that does not load is the caller's input: its error is
    raised, not listed.

    Raises:
        PinftcError: whatever :func:`pinftc.load_robot` raises for it.
    """
    robot = load_robot(
        path, locked_joints=locked_joints, lock_branches=lock_branches, validate=validate
    )
    return _loaded_entry(path, "file", robot)


def _loaded_entry(name: str, source: str, robot: RobotModel) -> RobotEntry:
    limits = robot.effort_limit
    limits = np.where(np.isfinite(limits) & (limits > 0), limits, np.inf)
    return RobotEntry(
        name=name,
        source=source,
        ok=True,
        nq=robot.nq,
        nv=robot.nv,
        joint_names=robot.joint_names,
        effort_limit=tuple(float(x) for x in limits),
        locked_joints=robot.locked_joints,
        urdf=str(robot.urdf_path),
        format=robot.source_format,
    )


def robot_catalog(
    names: list[str] | None = None,
    *,
    locked_joints: Sequence[str] | None = None,
    lock_branches: bool = False,
) -> list[RobotEntry]:
    """Load each robot and report it.

    Args:
        names: Robots to check; default every registered name (:func:`robot_names`),
            shipped ones first, then example-robot-data's.
        locked_joints: Joints to lock instead of each arm's defaults (None: its defaults).
        lock_branches: Also lock every joint off each arm's main chain.
    """
    if names is None:
        names = [n for n in robot_names() if n in SHIPPED_ROBOTS]
        names += [n for n in robot_names() if n in EXAMPLE_ROBOTS and n not in SHIPPED_ROBOTS]
    load: dict[str, Any] = {"lock_branches": lock_branches}
    if locked_joints is not None:
        load["locked_joints"] = locked_joints
    return [_entry(n, **load) for n in names]


def _limits_text(limits: tuple[float, ...]) -> str:
    if not limits or all(math.isinf(x) for x in limits):
        return "none in the model file"
    return " ".join("-" if math.isinf(x) else f"{x:g}" for x in limits)


def format_catalog(entries: list[RobotEntry], *, joints: bool = False) -> str:
    """A plain-text table of the catalog (broken robots listed after, with reasons)."""
    good = [e for e in entries if e.ok]
    bad = [e for e in entries if not e.ok]
    rows = [("name", "dof", "nq", "nv", "source", "format", "effort limits [N m]")]
    rows += [
        (
            e.name,
            str(e.nv),
            str(e.nq),
            str(e.nv),
            e.source,
            e.format,
            _limits_text(e.effort_limit),
        )
        for e in good
    ]
    last = len(rows[0]) - 1
    widths = [max(len(r[i]) for r in rows) for i in range(last)]
    lines = []
    for k, r in enumerate(rows):
        lines.append("  ".join(r[i].ljust(widths[i]) for i in range(last)) + "  " + r[last])
        if k == 0:
            lines.append("  ".join("-" * w for w in widths) + "  " + "-" * len(r[last]))
        elif joints:
            e = good[k - 1]
            lines.append("    joints: " + ", ".join(e.joint_names))
            if e.locked_joints:
                lines.append("    locked: " + ", ".join(e.locked_joints))
    if bad:
        lines.append("")
        lines.append("not loadable from the installed data:")
        for e in bad:
            lines.append(f"  {e.name}: {e.error}")
    return "\n".join(lines)
