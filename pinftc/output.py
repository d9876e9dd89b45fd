"""Output folders written all-or-nothing: stage in a temporary sibling, rename at the end.

``pinftc reproduce`` and ``pinftc run`` both write through :func:`staged_output`, so a
failure or an interrupt leaves no half-written folder behind.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import errno
import importlib.metadata
import os
import platform
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from pinftc.errors import OutputError

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: the final rename still decides
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "MARKER",
    "Terminated",
    "default_output_dir",
    "package_versions",
    "request_termination",
    "staged_output",
]


class Terminated(BaseException):
    """Raised when SIGTERM asked the command to stop (a BaseException, like KeyboardInterrupt)."""


_termination = {"requested": False}


def request_termination() -> None:
    """Note a SIGTERM, so no staged output is installed afterwards.

    The CLI's handler also raises :class:`Terminated`, but a signal that lands while numba
    compiles a kernel is swallowed there and the run goes on; the note makes
    :func:`staged_output` discard the results instead of installing them.
    """
    _termination["requested"] = True


def default_output_dir(prefix: str) -> Path:
    """A new folder name under the current directory, ``<prefix>-YYYYmmdd-HHMMSS[-N]``."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path.cwd() / f"{prefix}-{stamp}"
    candidate, i = base, 1
    while candidate.exists():
        i += 1
        candidate = base.with_name(f"{base.name}-{i}")
    return candidate


MARKER = ".pinftc-output"
"""The file every output folder pinftc writes holds; ``force`` replaces only such folders."""


def _not_ours(target: Path) -> OutputError:
    return OutputError(
        f"output folder {target} exists, is not empty and was not written by pinftc (it has "
        f"no {MARKER} file), so --force will not replace it: choose another --out, or move "
        "or delete that folder yourself"
    )


def _check_target(target: Path, force: bool) -> None:
    if target.parent == target:
        raise OutputError(f"output folder {target} is the file system root; give a new folder")
    try:
        cwd: Path | None = Path.cwd().resolve()
    except OSError:  # the current folder was deleted: nothing to protect
        cwd = None
    if cwd is not None and (cwd == target or cwd.is_relative_to(target)):
        raise OutputError(
            f"output folder {target} is the current folder or contains it; writing the "
            "results there would replace the folder you are working in: give a new folder "
            "(e.g. --out results)"
        )
    if target.exists():
        if not target.is_dir():
            raise OutputError(f"output path {target} exists and is not a folder")
        if any(target.iterdir()):
            if not force:
                raise OutputError(
                    f"output folder {target} exists and is not empty; "
                    "choose another --out or pass --force"
                )
            if not (target / MARKER).is_file():
                raise _not_ours(target)
    parent = target.parent
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError(f"output folder {target} cannot be created: {probe} is a file")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"output folder {target} cannot be created: {probe} is not writable")


@contextlib.contextmanager
def _claim(target: Path) -> Iterator[None]:
    """Hold ``.<name>.lock`` beside ``target`` so a second writer fails at once.

    An advisory ``flock``, released by the kernel if the process dies (no stale locks). The
    final rename in :func:`staged_output` is what guarantees first-wins; the lock only makes
    the second writer fail before it computes anything.
    """
    lock = target.parent / f".{target.name}.lock"
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise OutputError(f"cannot create output folder {target}: {exc.strerror or exc}") from None
    try:
        if fcntl is not None:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                raise OutputError(
                    f"output folder {target} is being written by another pinftc process; "
                    "wait for it or choose another --out"
                ) from None
        try:
            yield
        finally:
            with contextlib.suppress(OSError):
                os.unlink(lock)
    finally:
        os.close(fd)


@contextlib.contextmanager
def staged_output(target: str | os.PathLike[str], *, force: bool = False) -> Iterator[Path]:
    """Yield a temporary folder; on success it replaces ``target`` atomically.

    Guarantees: nothing is visible in ``target`` until the block succeeds; a second writer
    of the same ``target`` fails (at once if the first holds the lock, else when it
    finishes: a non-empty ``target`` is only ever replaced with ``force``); a failed
    ``force`` swap puts the old folder back; the root, the current folder and its
    ancestors are refused up front.

    Args:
        target: The final folder. Must not exist, or be empty, or ``force`` must be set.
        force: Replace an existing non-empty folder.

    Raises:
        OutputError: ``target`` exists and is not empty (without ``force``), is being
            written by another process, is ``/`` or contains the current folder, its parent
            is not writable, or a file cannot be written inside the block (an ``OSError``
            such as a full disk becomes an ``OutputError``). On any exception inside the
            block nothing is left behind.
    """
    target = Path(target).resolve()
    _check_target(target, force)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create output folder {target}: {exc.strerror or exc}") from None
    marker = f"written by pinftc {_version('pinftc')}\n"
    with _claim(target):
        staging: Path | None = None
        try:  # from the first byte on disk, so an interruption anywhere leaves nothing
            try:
                staging = Path(
                    tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=target.parent)
                )
                staging.chmod(0o777 & ~_umask())  # mkdtemp makes it private: a normal mode
                (staging / MARKER).write_text(marker, encoding="utf-8")
            except OSError as exc:
                raise OutputError(
                    f"cannot create output folder {target}: {exc.strerror or exc}"
                ) from None
            yield staging
        except BaseException as exc:
            if staging is not None:
                shutil.rmtree(staging, ignore_errors=True)
            if isinstance(exc, OSError) and not isinstance(exc, (OutputError, BrokenPipeError)):
                what = f" {exc.filename}" if exc.filename else ""
                raise OutputError(
                    f"cannot write the results{what}: {exc.strerror or exc}; nothing was "
                    f"written to {target}"
                ) from exc
            raise
        if _termination["requested"]:
            shutil.rmtree(staging, ignore_errors=True)
            raise Terminated
        try:
            _install(staging, target, force)
        finally:
            shutil.rmtree(staging, ignore_errors=True)  # gone already unless it failed


def _install(staging: Path, target: Path, force: bool) -> None:
    """Rename ``staging`` to ``target``; with ``force`` swap out a non-empty ``target``."""
    if not (force and target.is_dir() and any(target.iterdir())):
        try:
            # rename(2) replaces an empty folder and fails on a non-empty one (atomically).
            os.rename(staging, target)
            return
        except OSError as exc:
            if not (force and exc.errno in (errno.ENOTEMPTY, errno.EEXIST)):
                raise _install_error(exc, target) from None
    _swap(staging, target)


def _install_error(exc: OSError, target: Path) -> OutputError:
    if exc.errno in (errno.ENOTEMPTY, errno.EEXIST):
        return OutputError(
            f"output folder {target} was filled by another writer while this run was "
            "working; it was left as it is and these results were discarded (choose another "
            "--out, or pass --force to replace it)"
        )
    return OutputError(f"cannot move results into {target}: {exc.strerror or exc}")


def _swap(staging: Path, target: Path) -> None:
    """Move the old folder aside, the new one in, and the old one back on failure."""
    if not (target / MARKER).is_file():  # filled by someone else while this run worked
        raise _not_ours(target)
    aside = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent)) / "old"
    try:
        os.rename(target, aside)
    except OSError as exc:
        shutil.rmtree(aside.parent, ignore_errors=True)
        raise OutputError(f"cannot replace {target}: {exc.strerror or exc}") from None
    try:
        os.rename(staging, target)
    except OSError as exc:
        try:
            os.rename(aside, target)
        except OSError:
            raise OutputError(
                f"cannot move results into {target} ({exc.strerror or exc}), nor put its "
                f"previous contents back: they are in {aside}"
            ) from None
        shutil.rmtree(aside.parent, ignore_errors=True)
        raise OutputError(
            f"cannot move results into {target}: {exc.strerror or exc}; its previous "
            "contents are unchanged"
        ) from None
    shutil.rmtree(aside.parent, ignore_errors=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def package_versions() -> dict[str, str]:
    """Versions of pinftc, Python and the libraries behind a run (written beside results)."""
    out = {"python": platform.python_version()}
    for dist in ("pinftc", "pin", "numpy", "numba", "example-robot-data", "meshcat", "matplotlib"):
        out[dist] = _version(dist)
    return out


def _version(dist: str) -> str:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"
