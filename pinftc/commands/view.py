"""``pinftc view RUN_DIR``: replay saved runs in a live meshcat viewer (loopback only)."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from types import FrameType

HELP = "replay saved runs in a live meshcat viewer (listens on 127.0.0.1 only)"
DESCRIPTION = (
    "Start meshcat's server bound to the loopback interface (127.0.0.1; a free port from "
    "--port on), print its URL and replay the runs saved under RUN_DIR at real time: the "
    "arm, a translucent green ghost of the reference posture and the fault onset (the "
    "faulty joint's link turns red, an orange ring marks the joint). RUN_DIR is a folder "
    "written by `pinftc run` (runs/<controller>.npz) or `pinftc reproduce` "
    "(runs/<experiment>/<controller>.npz), or a single .npz. The server process is stopped "
    "when the replay ends or on Ctrl-C. For an offline file, see the viewer/*.html "
    "recordings written beside each run."
)
EPILOG = """examples:
  pinftc view pinftc-run-20250101-120000          # wait for a browser, play every run once
  pinftc view out/runs/aftsmc.npz --loop          # one run, repeated until Ctrl-C
  pinftc view out --run fault-rate-x10 --geometry collision --port 7100
  pinftc view out --no-wait                       # start playing at once

exit codes: 0 done (or stopped with Ctrl-C), 1 no browser connected within --wait-timeout
(nothing replayed), 2 bad input (no readable result under RUN_DIR, bad options)
"""


GEOMETRY_CHOICES = ("auto", "collision", "visual")
"""``--geometry`` values (pinftc.viewer.scene.GEOMETRY_CHOICES, not imported: meshcat is heavy
and every subcommand's options are built for ``pinftc --help``)."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``pinftc view``."""
    parser.add_argument("run_dir", metavar="RUN_DIR", help="run folder or one .npz result")
    parser.add_argument("--loop", action="store_true", help="repeat until interrupted")
    parser.add_argument(
        "--package-dir",
        action="append",
        default=[],
        metavar="DIR",
        help=(
            "folder you grant for the runs' meshes, searched first; folders stored with a run "
            "are searched only inside RUN_DIR or a granted folder (repeatable)"
        ),
    )
    parser.add_argument(
        "--port", type=int, default=7000, help="first HTTP port to try (default 7000)"
    )
    parser.add_argument(
        "--geometry",
        choices=GEOMETRY_CHOICES,
        default="auto",
        help="meshes to show; auto = visual unless they are large (default auto)",
    )
    parser.add_argument(
        "--fps", type=float, default=30.0, help="display rate [frames/s] (default 30)"
    )
    parser.add_argument(
        "--run",
        action="append",
        default=[],
        metavar="NAME",
        help="only runs whose name or path contains NAME (repeatable)",
    )
    parser.add_argument(
        "--no-wait",
        dest="wait",
        action="store_false",
        help="start playing without waiting for a browser tab",
    )
    parser.add_argument(
        "--wait-timeout",
        type=float,
        default=None,
        metavar="S",
        help="give up if no browser connects within S seconds",
    )


def main(args: argparse.Namespace) -> int:
    """Serve and replay; SIGTERM/SIGINT stop the replay and the server cleanly."""
    from pathlib import Path

    from pinftc.errors import ParameterError
    from pinftc.viewer.live import serve

    for folder in args.package_dir:
        if not Path(folder).expanduser().is_dir():
            raise ParameterError("--package-dir", folder, "an existing folder")
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    try:
        played = serve(
            args.run_dir,
            loop=args.loop,
            port=args.port,
            geometry=args.geometry,
            fps=args.fps,
            wait=args.wait,
            wait_timeout=args.wait_timeout,
            select=args.run,
            stop=stop,
            out=lambda line: print(line, flush=True),
            package_dirs=args.package_dir,
        )
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if played is None:
        print(
            f"pinftc view: no browser connected within {args.wait_timeout:g} s; nothing replayed",
            file=sys.stderr,
        )
        return 1
    print(f"replayed {played} run(s); viewer stopped", file=sys.stderr)
    return 0
