"""The campaign table: one row per finished run, exported as ``runs.parquet`` and ``runs.csv``.

Columns, in order: ``key``, ``controller``, one column per axis named exactly as the axis
(a ``controller`` axis is the ``controller`` column; numbers stay numbers, a list-valued
level such as a joint list is JSON text like ``["joint1"]``, names such as ``all`` stay
plain text), every metric named exactly as the keys of ``Result.metrics().values`` (NaN
where undefined, or for an ``error`` run; arms with fewer joints have no ``peak_u7``),
``outcome``, ``wall_s``, then the scenario's torque-feasibility check ((S26),
:mod:`pinftc.feasibility`): ``feasible`` (True, False, or empty/None = not checked),
``feasibility_joint`` (the joint with the smallest margin), ``feasibility_margin`` (its worst
margin [N m], NaN if unbounded) and ``feasibility_margin_pct`` (that margin in % of its limit).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from pinftc.campaign.runs import RunSpec
from pinftc.campaign.spec import describe_level
from pinftc.errors import OutputError, PinftcError

__all__ = ["FEASIBILITY_COLUMNS", "TABLE_FILES", "build_table", "export_table", "require_pandas"]

FEASIBILITY_COLUMNS = (
    "feasible",
    "feasibility_joint",
    "feasibility_margin",
    "feasibility_margin_pct",
)
"""The table's feasibility columns ((S26), :mod:`pinftc.feasibility`), last, in this order."""

TABLE_FILES = ("runs.parquet", "runs.csv")
"""What :func:`export_table` writes."""

_HINT = "pip install 'pinftc[campaign]' (or: pip install pandas pyarrow)"


def require_pandas() -> Any:
    """The pandas module, or a PinftcError with the install command."""
    try:
        import pandas
    except ImportError:
        raise PinftcError(f"campaign tables need pandas, which is not installed: {_HINT}") from None
    return pandas


def build_table(
    runs: Sequence[RunSpec], rows: Mapping[str, Mapping[str, Any]], axes: Sequence[str]
) -> Any:
    """The table of the finished runs among ``runs``, in run order.

    Args:
        runs: The campaign's resolved runs.
        rows: Stored rows by key (:meth:`pinftc.campaign.store.Store.rows`).
        axes: Axis names, in file order.
    """
    pd = require_pandas()
    axis_columns = [a for a in axes if a != "controller"]
    metric_names: list[str] = []
    for run in runs:
        row = rows.get(run.key)
        if row is not None:
            metric_names += [m for m in row["metrics"] if m not in metric_names]
    records = []
    for run in runs:
        row = rows.get(run.key)
        if row is None:
            continue
        record: dict[str, Any] = {"key": run.key, "controller": run.controller}
        for axis in axis_columns:
            record[axis] = describe_level(run.levels.get(axis))
        for m in metric_names:
            record[m] = float(row["metrics"].get(m, math.nan))
        record["outcome"] = row["outcome"]
        record["wall_s"] = float(row["wall_s"])
        record["feasible"] = row["feasible"]
        record["feasibility_joint"] = row["feasibility_joint"]
        record["feasibility_margin"] = float(row["feasibility_margin"])
        record["feasibility_margin_pct"] = float(row["feasibility_margin_pct"])
        records.append(record)
    for axis in axis_columns:  # one type per column: mixed numbers and names become text
        values = [r[axis] for r in records]
        if any(isinstance(v, str) for v in values):
            for r in records:
                r[axis] = r[axis] if isinstance(r[axis], str) else json.dumps(r[axis])
    columns = ["key", "controller", *axis_columns, *metric_names, "outcome", "wall_s"]
    columns += list(FEASIBILITY_COLUMNS)
    table = pd.DataFrame.from_records(records, columns=columns)
    table["feasible"] = table["feasible"].astype("boolean")  # nullable: None = not checked
    return table


def export_table(table: Any, folder: str | os.PathLike[str]) -> list[Path]:
    """Write ``runs.parquet`` and ``runs.csv`` atomically (temp file + rename).

    Raises:
        OutputError: the folder cannot be written.
        PinftcError: pyarrow is missing (with the install command).
    """
    try:
        import pyarrow  # noqa: F401  (pandas' parquet engine)
    except ImportError:
        raise PinftcError(f"runs.parquet needs pyarrow, which is not installed: {_HINT}") from None
    folder = Path(folder)
    out = []
    for name in TABLE_FILES:
        path = folder / name
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.", dir=folder)
        os.close(fd)
        try:
            if name.endswith(".parquet"):
                table.to_parquet(tmp, index=False)
            else:
                table.to_csv(tmp, index=False)
            os.chmod(tmp, 0o644)
            os.replace(tmp, path)
        except OSError as exc:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
        out.append(path)
    return out
