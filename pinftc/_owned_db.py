"""SQLite files pinftc owns: made whole under a mark, recognised before any write.

pinftc writes into a database (a campaign store, a tuning study) only when it made it: each
is created in a temporary sibling with ``PRAGMA application_id`` set to pinftc's mark and
linked into place (never over an existing file), so the file is marked from its first
visible byte. :func:`application_id` reads the mark from the 100-byte SQLite header with a
plain file read, and :func:`tables` inspects a file that is not marked read-only and
``immutable`` (no lock, no ``-wal``/``-shm`` beside it): checking a stranger's file writes
nothing.
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
import tempfile
import urllib.parse
from pathlib import Path

__all__ = ["application_id", "create", "tables"]

_MAGIC = b"SQLite format 3\x00"
_APPLICATION_ID_OFFSET = 68  # big-endian 32-bit signed integer in the database header


def application_id(path: Path) -> int | None:
    """The file's ``application_id``, or None when it is not an SQLite database (or empty).

    Raises:
        OSError: the file cannot be read.
    """
    with open(path, "rb") as fh:
        head = fh.read(100)
    if len(head) < 100 or not head.startswith(_MAGIC):
        return None
    offset = _APPLICATION_ID_OFFSET
    return int.from_bytes(head[offset : offset + 4], "big", signed=True)


def tables(path: Path) -> dict[str, list[str]]:
    """Column names of every table of the database at ``path``, read without writing.

    Raises:
        sqlite3.Error: not a readable database.
    """
    uri = f"file:{urllib.parse.quote(str(Path(path).resolve()))}?mode=ro&immutable=1"
    db = sqlite3.connect(uri, uri=True)
    try:
        names = [
            str(row[0])
            for row in db.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%'"
            )
        ]
        return {
            n: [str(c[1]) for c in db.execute("SELECT * FROM pragma_table_info(?)", (n,))]
            for n in names
        }
    finally:
        db.close()


def create(path: Path, mark: int, script: str = "") -> bool:
    """Make a new database at ``path`` marked ``mark``, after running ``script`` on it.

    Returns:
        False (and nothing changed) if ``path`` already exists.

    Raises:
        OSError, sqlite3.Error: the folder cannot be written.
    """
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.new-", dir=path.parent)
    os.close(fd)
    try:
        db = sqlite3.connect(tmp, isolation_level=None)
        try:
            db.execute(f"PRAGMA application_id = {int(mark)}")
            db.executescript(script)
        finally:
            db.close()
        os.chmod(tmp, 0o644)  # mkstemp's file is private: a normal mode
        try:
            os.link(tmp, path)  # never replaces a file that appeared meanwhile
        except FileExistsError:
            return False
        return True
    finally:
        for leftover in (tmp, f"{tmp}-wal", f"{tmp}-shm", f"{tmp}-journal"):
            with contextlib.suppress(OSError):
                os.unlink(leftover)
