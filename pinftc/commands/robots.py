"""``pinftc robots``: the arms that load by name (or any model file): dof, format, limits."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pinftc.commands._robot_options import add_lock_arguments, locked_joints
from pinftc.robots_catalog import format_catalog, robot_catalog

HELP = "list the arms that load by name (shipped and example-robot-data), or check a file"
DESCRIPTION = (
    "Load every registered robot (pinftc's shipped URDFs and the fixed-base arms of "
    "example-robot-data, gripper joints locked) and list its dof, nq/nv (they differ for "
    "continuous joints), model file format (urdf or mjcf) and effort limits. Robots that "
    "fail to load from the installed data are listed with the reason. A NAME that is a "
    "URDF/MJCF path is loaded and listed the same way (its errors are bad input)."
)
EPILOG = """examples:
  pinftc robots                    # the table
  pinftc robots --joints           # ... with joint names
  pinftc robots panda kinova       # only these
  pinftc robots examples/my_arm_description/urdf/my_arm.urdf   # your own file
  pinftc robots examples/gripper_arm.xml --lock-branches --joints   # its fingers locked
  pinftc robots --json > robots.json
  pinftc run --robot panda         # run the default scenario on one of them

exit codes: 0 every requested robot loads, 1 a requested robot is registered but does not
load from the installed data, 2 a requested name is not registered (and not a file), or a
file given by path does not load (bad input)
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``pinftc robots``."""
    parser.add_argument(
        "names",
        nargs="*",
        metavar="NAME|PATH",
        help="robots to check, by name or URDF/MJCF path (default: every listed arm)",
    )
    parser.add_argument("--joints", action="store_true", help="also list joint names")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    add_lock_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """Print the catalog; 1 if any requested robot failed to load."""
    from pinftc.errors import ParameterError, UnknownRobotError
    from pinftc.mjcf import MJCF_SUFFIXES
    from pinftc.robot import robot_names
    from pinftc.robots_catalog import file_entry

    valid = robot_names()
    files = []
    for name in args.names:
        path = Path(name).expanduser()
        if name not in valid:
            looks_like_path = "/" in name or path.suffix.lower() in (".urdf", *MJCF_SUFFIXES)
            if not (path.is_file() or looks_like_path):
                raise UnknownRobotError(name, valid)
            files.append(name)
    if (args.lock or args.lock_branches) and not args.names:
        raise ParameterError(
            "--lock/--lock-branches",
            " ".join(args.lock) or "--lock-branches",
            "given with a NAME or PATH (the arms to lock joints on)",
        )
    entries = []
    for name in args.names or [None]:
        if name in files:
            entries.append(
                file_entry(
                    name, locked_joints=locked_joints(name, args), lock_branches=args.lock_branches
                )
            )
        else:
            picked = None if name is None else [name]
            lock = None if name is None else locked_joints(name, args)
            entries += robot_catalog(picked, locked_joints=lock, lock_branches=args.lock_branches)
    if args.json:
        print(json.dumps([e.to_dict() for e in entries], indent=2))
    else:
        print(format_catalog(entries, joints=args.joints))
    if args.names and not all(e.ok for e in entries):
        print("pinftc robots: some robots do not load (see above)", file=sys.stderr)
        return 1
    return 0
