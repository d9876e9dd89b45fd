"""Preloaded by the forkserver of :class:`~pinftc.campaign.executors.ProcessExecutor`.

``multiprocessing``'s forkserver outlives a coordinator killed with ``kill -9`` (reparented
to PID 1, with every worker it forked). Imported by the forkserver itself (its preload
list, :func:`multiprocessing.set_forkserver_preload`), this module starts a daemon thread
there that waits for the forkserver's parent, the coordinator, to end and then ends the
forkserver; its workers follow by their parent-death signal
(:func:`~pinftc.campaign.executors.die_with`). A thread, not ``prctl(PR_SET_PDEATHSIG)``:
that signal fires when the *thread* that started the forkserver ends, which need not be
the coordinator's main thread. The forkserver is idle between forks, so the thread always
runs. Imported anywhere else it does nothing.
"""

from __future__ import annotations

import os
import sys
import threading

from pinftc.campaign.executors import wait_for_exit

__all__: list[str] = []


def _in_forkserver() -> bool:
    """Whether this import runs inside ``multiprocessing.forkserver.main`` (its preload)."""
    frame = sys._getframe()
    while frame is not None:
        if (
            frame.f_code.co_name == "main"
            and frame.f_globals.get("__name__") == "multiprocessing.forkserver"
        ):
            return True
        frame = frame.f_back  # type: ignore[assignment]
    return False


def _exit_with(pid: int) -> None:
    wait_for_exit(pid)
    os._exit(0)  # no cleanup to run: the forkserver holds nothing of its own


if _in_forkserver():
    threading.Thread(
        target=_exit_with, args=(os.getppid(),), name="pinftc-forkserver-watch", daemon=True
    ).start()
