"""Robot options shared by the commands that take a robot: ``--lock``, ``--lock-branches``."""

from __future__ import annotations

import argparse

__all__ = ["add_lock_arguments", "locked_joints"]


def add_lock_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--lock JOINT ...`` and ``--lock-branches``."""
    parser.add_argument(
        "--lock",
        action="extend",
        nargs="+",
        default=[],
        metavar="JOINT",
        help="lock these joints at their neutral position, on top of the joints a listed arm "
        "locks already (its gripper); repeatable",
    )
    parser.add_argument(
        "--lock-branches",
        action="store_true",
        help="also lock every joint off the arm's main chain (a gripper's fingers, where "
        "the joint tree forks into branches of equal length)",
    )


def locked_joints(robot: str, args: argparse.Namespace) -> list[str] | None:
    """The joints ``--lock`` asks to lock on ``robot``, with its catalog defaults; None: none.

    None means "the robot's defaults" (what :func:`pinftc.load_robot` does without
    ``locked_joints``); ``--lock-branches`` is passed separately (``lock_branches=``).
    """
    from pinftc.robot import EXAMPLE_ROBOTS, SHIPPED_ROBOTS

    lock = list(getattr(args, "lock", []) or [])
    if not lock:
        return None
    spec = SHIPPED_ROBOTS.get(robot) or EXAMPLE_ROBOTS.get(robot)
    defaults = list(spec.locked_joints) if spec is not None else []
    return list(dict.fromkeys([*defaults, *lock]))
