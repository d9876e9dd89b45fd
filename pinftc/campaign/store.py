"""The campaign store: one SQLite file per campaign folder, one row per finished run.

``DIR/campaign.sqlite`` in WAL mode, written only by the coordinator (one writer), each
finished run committed in its own transaction with the key as PRIMARY KEY: a ``kill -9`` at
any moment loses at most the runs in flight, never leaves a half-written or duplicated row,
and a rerun skips every key already present. Rows of runs that a changed campaign file no
longer has are kept (they are simply not in its table); rows still valid are reused.

A second coordinator on the same folder is refused while the first holds its lock
(``DIR/.campaign.lock``, an advisory ``flock`` released when the process dies).

Trust: a campaign folder may come from someone else. Reading it decodes only JSON text and
numbers (never pickle); a store with the wrong schema, a non-JSON or non-text cell, or a
cell over :data:`MAX_CELL_CHARS` raises :class:`~pinftc.errors.OutputError` naming the row.
pinftc writes only into a store it made: a new store is created whole, marked with
:data:`APPLICATION_ID` (:mod:`pinftc._owned_db`); any other file named ``campaign.sqlite``
(empty, not SQLite, another program's database) is refused before anything is written,
checked without opening it for writing. A write that fails (a full disk) is an
``OutputError`` saying the runs recorded so far are kept.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sqlite3
import time
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from typing import Any

from pinftc import _owned_db
from pinftc.campaign.runs import RunRecord, RunSpec
from pinftc.errors import OutputError
from pinftc.outcome import OUTCOMES

__all__ = ["APPLICATION_ID", "MAX_CELL_CHARS", "STORE_NAME", "Store"]

APPLICATION_ID = 0x50494E43
"""``PRAGMA application_id`` of every campaign store pinftc makes (ASCII ``PINC``)."""

MAX_CELL_CHARS = 16 * 1024 * 1024
"""Largest JSON cell read from a store [characters]; a run's spec is a few kB."""

STORE_NAME = "campaign.sqlite"
"""The store's file name inside a campaign folder."""

_FEASIBILITY_COLUMNS = (
    "feasible",
    "feasibility_joint",
    "feasibility_margin",
    "feasibility_margin_pct",
)

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    key TEXT PRIMARY KEY,
    controller TEXT NOT NULL,
    spec TEXT NOT NULL,
    outcome TEXT NOT NULL,
    message TEXT NOT NULL,
    metrics TEXT NOT NULL,
    final_error REAL,
    t_recover REAL,
    wall_s REAL,
    finished_at REAL NOT NULL,
    feasible INTEGER,
    feasibility_joint TEXT NOT NULL,
    feasibility_margin REAL,
    feasibility_margin_pct REAL
);
CREATE TABLE IF NOT EXISTS meta (name TEXT PRIMARY KEY, value TEXT NOT NULL);
"""

_COLUMNS = {
    "runs": [
        "key", "controller", "spec", "outcome", "message", "metrics", "final_error",
        "t_recover", "wall_s", "finished_at", *_FEASIBILITY_COLUMNS,
    ],
    "meta": ["name", "value"],
}  # fmt: skip
"""The tables of a store, by column: a store an earlier pinftc made before marking them."""


def _num(x: float) -> float | None:
    return None if x is None or not math.isfinite(x) else float(x)


def _stored_number(value: Any, what: str, folder: Path) -> float:
    """A REAL cell: a number, or None for NaN/inf (see :func:`_num`)."""
    if value is None:
        return math.nan
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise OutputError(f"{folder / STORE_NAME}: {what} must be a number, got {value!r:.80}")
    return float(value)


def _existing_ancestor(folder: Path) -> Path:
    """``folder`` if it exists, else its nearest existing parent."""
    path = folder.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path if path != folder.absolute() else folder


def _writable(folder: Path) -> bool:
    """Whether files can be made in ``folder`` (write and search permission)."""
    return os.access(folder, os.W_OK | os.X_OK)


def _streamed(cursor: sqlite3.Cursor, reading: Any) -> Iterator[Any]:
    """The cursor's rows one at a time, SQLite errors while fetching as ``reading`` makes them."""
    while True:
        with reading():
            row = cursor.fetchone()
        if row is None:
            return
        yield row


class Store:
    """An open campaign store.

    Args:
        folder: The campaign folder (made if missing).
        lock: Take the folder's writer lock (the coordinator); readers pass False.

    Raises:
        OutputError: the folder cannot be written, or another campaign is writing it.
    """

    def __init__(self, folder: str | os.PathLike[str], *, lock: bool = True) -> None:
        self.folder = Path(folder)
        self._lock_fd: int | None = None
        try:
            path = self.folder / STORE_NAME
            if lock and self.folder.is_dir() and not path.is_file() and any(self.folder.iterdir()):
                raise OutputError(
                    f"{self.folder} is not empty and holds no campaign ({STORE_NAME}); "
                    "choose another --out"
                )
            if not lock and not path.is_file():
                raise OutputError(f"{self.folder} is not a campaign folder (no {STORE_NAME})")
            # checked before any write, the lock file's included: a stranger's file stays as is
            marked = self._check_ours(path) if path.exists() else None
            if lock:
                self._check_writable()
                self.folder.mkdir(parents=True, exist_ok=True)
                self._take_lock()
                if marked is None:
                    script = "PRAGMA journal_mode=WAL;" + _SCHEMA
                    made = _owned_db.create(path, APPLICATION_ID, script)
                    marked = made or self._check_ours(path)  # made meanwhile by another
            self.db = sqlite3.connect(path, isolation_level=None)
            self.db.execute("PRAGMA busy_timeout=10000")
            if lock:  # the writer: a store checked above to be pinftc's
                self.db.execute("PRAGMA journal_mode=WAL")
                self.db.execute("PRAGMA synchronous=FULL")
                if not marked:  # made by an earlier pinftc, before stores were marked
                    self.db.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            self._check_columns()
        except OutputError:
            self.close()
            raise
        except sqlite3.Error as exc:
            self.close()
            if self.folder.is_dir() and not _writable(self.folder):
                # SQLite says "unable to open database file" (even to read: WAL's -shm file)
                raise self._not_writable(self.folder) from None
            raise OutputError(f"cannot open the campaign store in {self.folder}: {exc}") from None
        except PermissionError:
            self.close()
            raise self._not_writable(_existing_ancestor(self.folder)) from None
        except OSError as exc:
            self.close()
            raise OutputError(
                f"cannot write the campaign folder {self.folder}: {exc.strerror or exc}"
            ) from None

    def _check_ours(self, path: Path) -> bool:
        """Whether ``path`` is marked as pinftc's; False: an unmarked store of an earlier pinftc.

        Raises:
            OutputError: any other file (empty, not SQLite, another program's database, a
                store too old to resume), found without writing to it.
        """
        foreign = (
            f"{path} is not a campaign store pinftc wrote ({{}}); pinftc does not write into "
            "it or read it as one: choose another folder, or move that file away"
        )
        try:
            mark = _owned_db.application_id(path)
        except OSError as exc:
            raise OutputError(f"cannot read {path}: {exc.strerror or exc}") from None
        if mark == APPLICATION_ID:
            return True
        if mark is None:
            empty = path.stat().st_size == 0
            raise OutputError(foreign.format("an empty file" if empty else "not SQLite"))
        if mark != 0:
            raise OutputError(foreign.format(f"another application's database, id {mark}"))
        try:
            found = _owned_db.tables(path)
        except sqlite3.Error as exc:
            raise OutputError(foreign.format(f"unreadable: {exc}")) from None
        if found == _COLUMNS:
            return False
        runs = found.get("runs", [])
        missing = [c for c in _FEASIBILITY_COLUMNS if c not in runs]
        if runs[:10] == _COLUMNS["runs"][:10] and missing and set(found) <= set(_COLUMNS):
            raise OutputError(
                f"{path} was written by an older pinftc (its runs table has no column "
                f"{', '.join(missing)}); rerun the campaign into a new folder"
            )
        raise OutputError(foreign.format(f"tables {', '.join(sorted(found)) or '(none)'}"))

    def _check_writable(self) -> None:
        """OutputError naming the folder when it (or the folder it would be made in) is read-only.

        SQLite's own message for that is "unable to open database file" or "attempt to write a
        readonly database", which names neither the folder nor the cause.
        """
        ancestor = _existing_ancestor(self.folder)
        if ancestor.is_dir() and not _writable(ancestor):
            raise self._not_writable(ancestor)

    def _not_writable(self, where: Path) -> OutputError:
        inside = "" if where == self.folder else f" (it would be made in {where}, which is not)"
        return OutputError(
            f"the campaign folder {self.folder} is not writable{inside}: choose another --out "
            "or give yourself write permission on it"
        )

    def _check_columns(self) -> None:
        """A store from before the feasibility columns: OutputError, not a SQLite error later."""
        have = {str(row[1]) for row in self.db.execute("PRAGMA table_info(runs)")}
        missing = [c for c in _FEASIBILITY_COLUMNS if c not in have]
        if missing:
            raise OutputError(
                f"{self.folder / STORE_NAME} was written by an older pinftc (its runs table "
                f"has no column {', '.join(missing)}); rerun the campaign into a new folder"
            )

    def _take_lock(self) -> None:
        import fcntl

        fd = os.open(self.folder / ".campaign.lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise OutputError(
                f"another campaign is writing {self.folder} (lock held); wait for it to finish"
            ) from None
        self._lock_fd = fd

    def close(self) -> None:
        """Close the database and release the lock."""
        db = getattr(self, "db", None)
        if db is not None:
            db.close()
            self.db = None  # type: ignore[assignment]
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ writing
    @contextlib.contextmanager
    def _writing(self, what: str) -> Iterator[None]:
        """A failed write (disk full, read-only folder) as one OutputError; nothing is lost."""
        try:
            yield
        except sqlite3.Error as exc:
            raise OutputError(
                f"cannot record {what} in {self.folder / STORE_NAME} ({exc}); the runs "
                "recorded so far are kept: free space or fix the folder, then rerun the same "
                "command to resume"
            ) from None

    def add(self, spec: RunSpec, record: RunRecord) -> bool:
        """Commit one finished run in its own transaction; False if its key was present.

        Raises:
            OutputError: the write failed (e.g. the disk is full); earlier runs are kept.
        """
        metrics = {k: _num(v) for k, v in record.metrics.items()}
        with self._writing(f"run {spec.key}"), self._transaction():
            cursor = self.db.execute(
                "INSERT OR IGNORE INTO runs VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    spec.key,
                    spec.controller,
                    json.dumps(spec.to_dict(), allow_nan=False),
                    record.outcome,
                    record.message,
                    json.dumps(metrics, allow_nan=False),
                    _num(record.final_error),
                    _num(record.t_recover),
                    _num(record.wall_s),
                    time.time(),
                    None if record.feasible is None else int(record.feasible),
                    record.feasibility_joint,
                    _num(record.feasibility_margin),
                    _num(record.feasibility_margin_pct),
                ),
            )
        return cursor.rowcount == 1

    def set_meta(self, values: Mapping[str, Any]) -> None:
        """Store campaign-level facts (spec text, versions...) as JSON, in one transaction.

        Raises:
            OutputError: the write failed (e.g. the disk is full).
        """
        with self._writing("the campaign's facts"), self._transaction():
            for name, value in values.items():
                self.db.execute(
                    "INSERT OR REPLACE INTO meta VALUES (?, ?)", (name, json.dumps(value))
                )

    class _Tx:
        def __init__(self, db: sqlite3.Connection) -> None:
            self.db = db

        def __enter__(self) -> None:
            self.db.execute("BEGIN IMMEDIATE")

        def __exit__(self, kind: object, *rest: object) -> None:
            if kind is None:
                self.db.execute("COMMIT")
                return
            if self.db.in_transaction:  # SQLite may have rolled back already (disk full)
                with contextlib.suppress(sqlite3.Error):  # the original error is the one to see
                    self.db.execute("ROLLBACK")

    def _transaction(self) -> Store._Tx:
        return Store._Tx(self.db)

    # ------------------------------------------------------------------ reading
    @contextlib.contextmanager
    def _reading(self) -> Iterator[None]:
        """SQLite errors while reading (a store of the wrong schema) as OutputError."""
        try:
            yield
        except sqlite3.Error as exc:
            raise OutputError(
                f"{self.folder / STORE_NAME} is not a readable campaign store "
                f"(wrong schema or corrupt: {exc})"
            ) from None

    def _json(self, cell: Any, size: Any, what: str) -> Any:
        """Decode one JSON cell: text only, at most MAX_CELL_CHARS, valid JSON."""
        if not isinstance(size, int) or size > MAX_CELL_CHARS:
            raise OutputError(
                f"{self.folder / STORE_NAME}: {what} is {size} characters, over the "
                f"{MAX_CELL_CHARS} a campaign store holds (not a store pinftc wrote)"
            )
        if not isinstance(cell, str):
            raise OutputError(
                f"{self.folder / STORE_NAME}: {what} must be JSON text, got "
                f"{type(cell).__name__} (not a store pinftc wrote)"
            )
        try:
            return json.loads(cell)
        except (ValueError, RecursionError) as exc:
            raise OutputError(
                f"{self.folder / STORE_NAME}: {what} is not valid JSON ({exc})"
            ) from None

    def keys(self) -> set[str]:
        """Keys of every stored run."""
        with self._reading():
            return {str(row[0]) for row in self.db.execute("SELECT key FROM runs")}

    def outcomes(self) -> dict[str, str]:
        """Every stored run's outcome, by key (cheap: no JSON decoded)."""
        with self._reading():
            found = self.db.execute("SELECT key, outcome FROM runs").fetchall()
        return {str(k): str(o) for k, o in found}

    def meta(self) -> dict[str, Any]:
        """Every meta value."""
        query = "SELECT name, CASE WHEN length(value) <= ? THEN value END, length(value) FROM meta"
        with self._reading():
            cells = self.db.execute(query, (MAX_CELL_CHARS,)).fetchall()
        return {str(n): self._json(v, size, f"meta value {n!r}") for n, v, size in cells}

    def __len__(self) -> int:
        with self._reading():
            return int(self.db.execute("SELECT COUNT(*) FROM runs").fetchone()[0])

    def rows(self, keys: Iterable[str] | None = None) -> Iterator[dict[str, Any]]:
        """Stored runs as dicts (spec and metrics decoded; None metrics back to NaN).

        Raises:
            OutputError: the store is not one pinftc wrote (schema, cell type or size).
        """
        cap = MAX_CELL_CHARS
        query = (
            "SELECT key, controller, CASE WHEN length(spec) <= ? THEN spec END, outcome, "
            "message, CASE WHEN length(metrics) <= ? THEN metrics END, final_error, "
            "t_recover, wall_s, length(spec), length(metrics), feasible, feasibility_joint, "
            "feasibility_margin, feasibility_margin_pct FROM runs ORDER BY finished_at"
        )
        wanted = None if keys is None else set(keys)
        with self._reading():
            # streamed, one row decoded at a time: a large store is never all in memory
            found = self.db.execute(query, (cap, cap))
        for row in _streamed(found, self._reading):
            if wanted is not None and row[0] not in wanted:
                continue
            if row[3] not in OUTCOMES or not isinstance(row[1], str):
                raise OutputError(
                    f"{self.folder / STORE_NAME}: run {row[0]!r} must have a controller name "
                    f"and an outcome in {', '.join(OUTCOMES)}, got {row[1]!r:.80} and "
                    f"{row[3]!r:.80}"
                )
            raw = self._json(row[5], row[10], f"run {row[0]!r} metrics")
            if not isinstance(raw, dict) or not all(
                v is None or (isinstance(v, (int, float)) and not isinstance(v, bool))
                for v in raw.values()
            ):
                raise OutputError(
                    f"{self.folder / STORE_NAME}: run {row[0]!r} metrics must be a table of "
                    f"numbers, got {str(raw)[:80]!r}"
                )
            columns = (
                (6, "final_error"),
                (7, "t_recover"),
                (8, "wall_s"),
                (13, "feasibility_margin"),
                (14, "feasibility_margin_pct"),
            )
            numbers = [
                _stored_number(row[i], f"run {row[0]!r} {n}", self.folder) for i, n in columns
            ]
            yield {
                "key": row[0],
                "controller": row[1],
                "spec": self._json(row[2], row[9], f"run {row[0]!r} spec"),
                "outcome": self._outcome(row[3], row[0]),
                "message": row[4],
                "metrics": {k: math.nan if v is None else v for k, v in raw.items()},
                "final_error": numbers[0],
                "t_recover": numbers[1],
                "wall_s": numbers[2],
                "feasible": self._verdict(row[11], row[0]),
                "feasibility_joint": self._text(row[12], f"run {row[0]!r} feasibility_joint"),
                "feasibility_margin": numbers[3],
                "feasibility_margin_pct": numbers[4],
            }

    def _verdict(self, cell: Any, key: str) -> bool | None:
        """The ``feasible`` cell: 1, 0 or NULL (not checked)."""
        if cell is None:
            return None
        if cell not in (0, 1) or isinstance(cell, (float, bool)):
            raise OutputError(
                f"{self.folder / STORE_NAME}: run {key!r} feasible must be 0, 1 or NULL, "
                f"got {cell!r:.80}"
            )
        return bool(cell)

    def _outcome(self, cell: Any, key: str) -> str:
        """The ``outcome`` cell: one of OUTCOMES (older stores' rows, all valid, too)."""
        if cell not in OUTCOMES or not isinstance(cell, str):
            raise OutputError(
                f"{self.folder / STORE_NAME}: run {key!r} outcome must be one of "
                f"{', '.join(OUTCOMES)}, got {cell!r:.80}"
            )
        return cell

    def _text(self, cell: Any, what: str) -> str:
        if not isinstance(cell, str) or len(cell) > 1000:
            raise OutputError(
                f"{self.folder / STORE_NAME}: {what} must be a short text, got {cell!r:.80}"
            )
        return cell

    def spec(self, key: str) -> RunSpec:
        """The run spec stored under ``key`` (a unique prefix is enough).

        Raises:
            OutputError: no run, or several, match.
        """
        with self._reading():
            rows = self.db.execute(
                "SELECT key, CASE WHEN length(spec) <= ? THEN spec END, length(spec) FROM runs "
                "WHERE key LIKE ? ORDER BY key LIMIT 2",
                (MAX_CELL_CHARS, key.replace("%", "").replace("_", "") + "%"),
            ).fetchall()
        if len(rows) != 1 or not key:
            what = "no run" if not rows else "several runs"
            raise OutputError(f"{what} in {self.folder} with key {key!r}")
        data = self._json(rows[0][1], rows[0][2], f"run {rows[0][0]!r} spec")
        if not isinstance(data, dict):
            raise OutputError(
                f"{self.folder / STORE_NAME}: run {rows[0][0]!r} spec must be a JSON table, "
                f"got {type(data).__name__}"
            )
        return RunSpec.from_dict(data)
