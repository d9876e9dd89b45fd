"""``pinftc robots``: the arms that load by name: dof, nq/nv, file format, effort limits."""

from __future__ import annotations

import argparse
import json
import sys

from pinftc.robots_catalog import format_catalog, robot_catalog

HELP = "list the arms that load by name (shipped and example-robot-data)"
DESCRIPTION = (
    "Load every registered robot (pinftc's shipped URDFs and the fixed-base arms of "
    "example-robot-data, gripper joints locked) and list its dof, nq/nv (they differ for "
    "continuous joints), model file format (urdf or mjcf) and effort limits. Robots that "
    "fail to load from the installed data are listed with the reason."
)
EPILOG = """examples:
  pinftc robots                    # the table
  pinftc robots --joints           # ... with joint names
  pinftc robots panda kinova       # only these
  pinftc robots --json > robots.json
  pinftc run --robot panda         # run the default scenario on one of them

exit codes: 0 every requested robot loads, 1 a requested robot is registered but does not
load from the installed data, 2 a requested name is not registered (bad input)
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``pinftc robots``."""
    parser.add_argument("names", nargs="*", metavar="NAME", help="robots to check (default: all)")
    parser.add_argument("--joints", action="store_true", help="also list joint names")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")


def main(args: argparse.Namespace) -> int:
    """Print the catalog; 1 if any requested robot failed to load."""
    from pinftc.errors import UnknownRobotError
    from pinftc.robot import robot_names

    valid = robot_names()
    for name in args.names:
        if name not in valid:
            raise UnknownRobotError(name, valid)
    entries = robot_catalog(list(args.names) or None)
    if args.json:
        print(json.dumps([e.to_dict() for e in entries], indent=2))
    else:
        print(format_catalog(entries, joints=args.joints))
    if args.names and not all(e.ok for e in entries):
        print("pinftc robots: some robots do not load (see above)", file=sys.stderr)
        return 1
    return 0
