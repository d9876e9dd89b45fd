"""Output folders written all-or-nothing: stage in a temporary sibling, rename at the end.

``pinftc reproduce`` and ``pinftc run`` both write through :func:`staged_output`, so a
failure or an interrupt leaves no half-written folder behind.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import importlib.metadata
import os
import platform
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from pinftc.errors import OutputError

__all__ = ["default_output_dir", "package_versions", "staged_output"]


def default_output_dir(prefix: str) -> Path:
    """A new folder name under the current directory, ``<prefix>-YYYYmmdd-HHMMSS[-N]``."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path.cwd() / f"{prefix}-{stamp}"
    candidate, i = base, 1
    while candidate.exists():
        i += 1
        candidate = base.with_name(f"{base.name}-{i}")
    return candidate


def _check_target(target: Path, force: bool) -> None:
    if target.exists():
        if not target.is_dir():
            raise OutputError(f"output path {target} exists and is not a folder")
        if any(target.iterdir()) and not force:
            raise OutputError(
                f"output folder {target} exists and is not empty; "
                "choose another --out or pass --force"
            )
    parent = target.parent
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise OutputError(f"output folder {target} cannot be created: {probe} is a file")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"output folder {target} cannot be created: {probe} is not writable")


@contextlib.contextmanager
def staged_output(target: str | os.PathLike[str], *, force: bool = False) -> Iterator[Path]:
    """Yield a temporary folder; on success it replaces ``target`` atomically.

    Args:
        target: The final folder. Must not exist, or be empty, or ``force`` must be set.
        force: Replace an existing non-empty folder.

    Raises:
        OutputError: ``target`` exists and is not empty (without ``force``), or its parent
            is not writable. On any exception inside the block nothing is left behind.
    """
    target = Path(target).resolve()
    _check_target(target, force)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.partial-", dir=target.parent))
        staging.chmod(0o777 & ~_umask())  # mkdtemp makes it private; give it a normal folder's mode
    except OSError as exc:
        raise OutputError(f"cannot create output folder {target}: {exc.strerror or exc}") from None
    try:
        yield staging
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    try:
        if target.exists():
            trash = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
            os.replace(target, trash / "old")
            os.replace(staging, target)
            shutil.rmtree(trash, ignore_errors=True)
        else:
            os.replace(staging, target)
    except OSError as exc:
        shutil.rmtree(staging, ignore_errors=True)
        raise OutputError(f"cannot move results into {target}: {exc.strerror or exc}") from None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def package_versions() -> dict[str, str]:
    """Versions of pinftc, Python and the libraries behind a run (written beside results)."""
    out = {"python": platform.python_version()}
    for dist in ("pinftc", "pin", "numpy", "numba", "example-robot-data", "meshcat", "matplotlib"):
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out
