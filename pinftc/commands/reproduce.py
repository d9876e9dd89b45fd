"""``pinftc reproduce``: run the paper's experiments and write the reproduction folder."""

from __future__ import annotations

import argparse
import sys
import time
from typing import TextIO

HELP = "run the paper's experiments (AFTSMC vs Refs. [25], [27]) and write a report"
DESCRIPTION = """\
Run the paper's simulation study (Wang & Wang, Symmetry 2025): the two-link arm with
model uncertainty, disturbance and a loss-of-effectiveness fault at t = 5 s, under the
proposed AFTSMC and the comparison controllers Ref. [25] and Ref. [27] (reconstructions),
for the experiments 'paper' (fault rate 1/s) and 'fault-rate-x10' (10/s). Writes
report.md (Table 2 side by side), metrics.json, runs/, figures/, viewer/, scenario.json
and versions.json into one new folder, all-or-nothing."""
EPILOG = """\
examples:
  pinftc reproduce                                  # everything, into ./pinftc-reproduce-*/
  pinftc reproduce --out paper --gains tuned        # also AFTSMC with tuned gains
  pinftc reproduce --gains tuned --controller ref25 # aftsmc, aftsmc-tuned, ref25
  pinftc reproduce --gains fair --out fair          # + all five controllers, fair gains
  pinftc reproduce --gains fair --retune --workers 2  # search the fair gains again
  pinftc reproduce --experiment paper --controller aftsmc --controller ref27
  pinftc reproduce --out quick --duration 2 --fault-onset 1 --no-html --force
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``pinftc reproduce``."""
    from pinftc.reproduce import COMPARED_CONTROLLERS, EXPERIMENTS, GAIN_SETS

    parser.add_argument(
        "--out", metavar="DIR", help="output folder (default: ./pinftc-reproduce-<timestamp>)"
    )
    parser.add_argument(
        "--force", action="store_true", help="replace DIR if it exists and is not empty"
    )
    parser.add_argument(
        "--gains",
        default="paper",
        metavar="SET",
        help=f"gain sets: {', '.join(GAIN_SETS)} (tuned runs AFTSMC with the tuned "
        "gains and, side by side, with the paper's gains, even if --controller leaves "
        "aftsmc out; fair adds every controller with gains tuned by the same search under "
        "one budget, and a fair-comparison table; default: paper)",
    )
    parser.add_argument(
        "--retune",
        action="store_true",
        help="with --gains fair: rerun the searches (DIR/tune/) instead of the shipped presets",
    )
    parser.add_argument(
        "--trials", type=int, metavar="N", help="with --retune: trials per controller (default 100)"
    )
    parser.add_argument(
        "--workers", type=int, default=1, metavar="N", help="with --retune: processes per search"
    )
    parser.add_argument(
        "--duration", type=float, metavar="S", help="run length [s] (default: the paper's 10)"
    )
    parser.add_argument(
        "--fault-onset",
        type=float,
        metavar="S",
        help="fault onset [s] (default: the paper's 5; for quick checks on short runs)",
    )
    parser.add_argument(
        "--experiment",
        action="append",
        metavar="NAME",
        help=f"experiment to run, repeatable ({', '.join(EXPERIMENTS)}; default: all)",
    )
    parser.add_argument(
        "--controller",
        action="append",
        metavar="NAME",
        help=f"controller to run, repeatable (default: {', '.join(COMPARED_CONTROLLERS)})",
    )
    parser.add_argument(
        "--no-html", action="store_true", help="do not record the 3-D playback pages"
    )


class _Progress:
    """One status line on stderr: redrawn in place on a terminal, sparse lines otherwise."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.tty = stream.isatty()
        self.start = time.monotonic()
        self.last_message = ""
        self.last_draw = 0.0

    def __call__(self, message: str, fraction: float) -> None:
        now = time.monotonic()
        if self.tty:
            if now - self.last_draw < 0.1 and fraction < 1.0:
                return
            self.last_draw = now
            bar = "#" * int(20 * fraction)
            line = f"\r[{bar:<20}] {100 * fraction:3.0f}%  {message:<44.44}"
            self.stream.write(line)
        elif message != self.last_message:
            self.stream.write(f"[{100 * fraction:3.0f}%] {message}\n")
        self.last_message = message
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def main(args: argparse.Namespace) -> int:
    """Run the reproduction; print where it went. Errors propagate as PinftcError."""
    from pinftc.reproduce import reproduce

    progress = _Progress(sys.stderr)
    started = time.monotonic()
    try:
        summary = reproduce(
            args.out,
            force=args.force,
            gains=args.gains,
            duration=args.duration,
            fault_onset=args.fault_onset,
            experiments=args.experiment,
            controllers=args.controller,
            html=not args.no_html,
            progress=progress,
            retune=args.retune,
            trials=args.trials,
            workers=args.workers,
        )
    finally:
        progress.close()
    elapsed = time.monotonic() - started
    print(f"wrote {summary.out} ({len(summary.files)} files) in {elapsed:.1f} s")
    print(f"report: {summary.out / 'report.md'}")
    if summary.viewer_note:
        print(f"3-D playback {summary.viewer_note}", file=sys.stderr)
    return 0
