"""The ``pinftc`` command line: one module per subcommand under :mod:`pinftc.commands`.

Each command module defines ``HELP`` (one line), ``add_arguments(parser)`` and
``main(args) -> int``; modules are imported lazily so ``pinftc --help`` stays fast.
Errors from the :class:`~pinftc.errors.PinftcError` tree print as one line and exit 2;
never a raw traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import warnings
from collections.abc import Callable, Sequence
from types import FrameType
from typing import Any, TextIO

from pinftc.errors import PinftcError, PinftcWarning
from pinftc.output import Terminated, request_termination

__all__ = ["COMMANDS", "build_parser", "main"]

COMMANDS: dict[str, str] = {
    "campaign": "pinftc.commands.campaign",
    "reproduce": "pinftc.commands.reproduce",
    "robots": "pinftc.commands.robots",
    "run": "pinftc.commands.run",
    "tune": "pinftc.commands.tune",
    "view": "pinftc.commands.view",
}
"""Subcommand name -> module implementing it."""

EPILOG = """examples:
  pinftc reproduce                       # the paper's experiment, report in ./pinftc-reproduce-*/
  pinftc reproduce --out paper --gains tuned
  pinftc robots                          # arms from example-robot-data that load cleanly
  pinftc run paper-two-link --controller aftsmc --controller ref25   # a shipped scenario
  pinftc run my-scenario.toml --plot     # your own scenario file (docs/scenario-format.md)
  pinftc run --robot panda               # the default scenario for any listed arm
  pinftc tune paper-two-link --controller ref25 --out tune-ref25   # gains under a budget
  pinftc view RUN_DIR                    # replay a run in meshcat (loopback only)
  pinftc campaign paper-faults --out faults   # every fault x joint set x kappa x controller
"""


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="pinftc",
        description="Adaptive fault-tolerant sliding-mode control of robot arms (Pinocchio).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    from pinftc import __version__

    parser.add_argument("--version", action="version", version=f"pinftc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module_name in COMMANDS.items():
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name != module_name:
                raise
            continue  # not built yet
        cmd = sub.add_parser(
            name,
            help=module.HELP,
            description=getattr(module, "DESCRIPTION", module.HELP),
            epilog=getattr(module, "EPILOG", None),
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        module.add_arguments(cmd)
        cmd.set_defaults(_main=module.main)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``pinftc`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "_main", None):
        parser.print_help()
        return 2
    # SIGTERM unwinds like Ctrl-C, so staged output folders are cleaned up.
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _warning_printer(args.command, warnings.showwarning)
            return int(args._main(args) or 0)
    except PinftcError as exc:
        print(f"pinftc {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"pinftc {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader went away (`pinftc robots | head`): stop quietly, as Unix tools do.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except Terminated:
        print(f"pinftc {args.command}: terminated", file=sys.stderr)
        return 143
    finally:
        _disarm_retry()
        signal.signal(signal.SIGTERM, previous)


def _warning_printer(command: str, fallback: Callable[..., None]) -> Callable[..., None]:
    """Show pinftc's warnings as ``pinftc COMMAND: warning: ...`` lines; others as usual."""

    def show(
        message: Warning | str,
        category: type[Warning],
        filename: str,
        lineno: int,
        file: TextIO | None = None,
        line: str | None = None,
    ) -> None:
        if issubclass(category, PinftcWarning):
            sys.stderr.write(f"pinftc {command}: warning: {message}\n")
        else:
            fallback(message, category, filename, lineno, file, line)

    return show


_retry: dict[str, Any] = {"armed": False, "handler": None}
"""The SIGALRM retry of :func:`_terminate`: whether armed, and the handler it replaced."""


def _terminate(signum: int, frame: FrameType | None) -> None:
    request_termination()  # staged output is discarded whatever happens next
    if _inside_compiler(frame):
        # An exception raised inside numba/llvmlite (e.g. in a ctypes callback while a kernel
        # compiles) is swallowed and printed as a traceback: retry shortly, outside it.
        if not _retry["armed"]:
            _retry["handler"] = signal.getsignal(signal.SIGALRM)
            _retry["armed"] = True
            signal.signal(signal.SIGALRM, _terminate)
        signal.setitimer(signal.ITIMER_REAL, 0.05)
        return
    _disarm_retry()
    raise Terminated


def _disarm_retry() -> None:
    """Stop a pending retry and give SIGALRM back (a caller's own timer is never touched)."""
    if not _retry["armed"]:
        return
    signal.setitimer(signal.ITIMER_REAL, 0)
    handler = _retry["handler"]
    signal.signal(signal.SIGALRM, handler if handler is not None else signal.SIG_DFL)
    _retry["armed"] = False


def _compiler_dirs() -> tuple[str, ...]:
    """The package folders of numba and llvmlite (those imported), each ending in a separator."""
    dirs = []
    for name in ("numba", "llvmlite"):
        module = sys.modules.get(name)
        location = getattr(module, "__file__", None)
        if location:
            dirs.append(os.path.join(os.path.dirname(os.path.realpath(location)), ""))
    return tuple(dirs)


def _inside_compiler(frame: FrameType | None) -> bool:
    """Whether ``frame`` or a caller runs numba's or llvmlite's own Python code."""
    dirs = _compiler_dirs()
    while frame is not None and dirs:
        if os.path.realpath(frame.f_code.co_filename).startswith(dirs):
            return True
        frame = frame.f_back
    return False


if __name__ == "__main__":
    sys.exit(main())
