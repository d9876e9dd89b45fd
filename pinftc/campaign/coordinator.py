"""The coordinator: spec → resolved runs → executor → store → table.

:class:`Campaign` resolves a campaign file into run specs, sends the missing ones to an
executor and commits each record as it arrives; :class:`CampaignResult` is the table plus a
way back to any run (``scenario(key)`` rebuilds it exactly).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Generator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

from pinftc.campaign.executors import Executor, ProcessExecutor, TaskFailure
from pinftc.campaign.runs import RobotCache, RunRecord, RunSpec, execute, resolve_runs
from pinftc.campaign.spec import CampaignSpec, load_campaign_spec, parse_campaign
from pinftc.campaign.store import Store
from pinftc.campaign.table import build_table, export_table
from pinftc.errors import OutputError, ParameterError

__all__ = ["Campaign", "CampaignResult", "Progress"]

Progress = Callable[[int, int, RunSpec, RunRecord], None]
"""Called after each committed run with (done, total, spec, record); done counts this run."""


@dataclass(frozen=True, eq=False)
class Campaign:
    """A campaign: a validated spec and its resolved runs.

    Attributes:
        spec: The validated campaign file.
    """

    spec: CampaignSpec
    _runs: list[RunSpec] = field(default_factory=list, repr=False)

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> Campaign:
        """Load, validate and resolve a campaign file (or a shipped campaign's name).

        Raises:
            ScenarioError: every problem of the file and of every axis level, at once.
        """
        return cls._resolved(load_campaign_spec(path))

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], *, source: str | os.PathLike[str] | None = None
    ) -> Campaign:
        """As :meth:`from_file` for an already parsed document."""
        return cls._resolved(parse_campaign(data, source=source))

    @classmethod
    def _resolved(cls, spec: CampaignSpec) -> Campaign:
        return cls(spec, resolve_runs(spec, load=RobotCache()))

    @property
    def name(self) -> str:
        """The campaign's name."""
        return self.spec.name

    def runs(self) -> list[RunSpec]:
        """Every resolved run, in order, each with its key."""
        return list(self._runs)

    def run(
        self,
        directory: str | os.PathLike[str],
        *,
        executor: Executor | None = None,
        max_in_flight: int | None = None,
        group_size: int = 1,
        progress: Progress | None = None,
    ) -> CampaignResult:
        """Run what ``directory``'s store does not have yet; export the table.

        Args:
            directory: The campaign folder (made if missing; reused to resume).
            executor: Where to run (default: local worker processes, one per core).
            max_in_flight: Tasks submitted and not yet recorded (default 2 × workers).
            group_size: Runs per task (a task carries a list of runs).
            progress: Called after each committed run.

        Returns:
            The result over every run of this campaign that is in the store.

        Raises:
            OutputError: the folder cannot be written or another campaign is writing it.
            KeyboardInterrupt: interrupted; every run finished so far is committed.
        """
        if not (isinstance(group_size, int) and group_size >= 1):
            raise ParameterError("group_size", group_size, "an integer >= 1")
        from pinftc.output import package_versions

        folder = Path(directory)
        runs = self.runs()
        with Store(folder) as store:
            store.set_meta(
                {
                    "name": self.spec.name,
                    "campaign": self.spec.text,
                    "source": None if self.spec.source is None else str(self.spec.source),
                    "axes": self.spec.axis_names(),
                    "keys": [r.key for r in runs],
                    "versions": package_versions(),
                }
            )
            present = store.keys()
            todo = [r for r in runs if r.key not in present]
            done = len(runs) - len(todo)
            own = executor is None
            executor = executor or ProcessExecutor()
            tasks: list[list[RunSpec]] = [
                todo[i : i + group_size] for i in range(0, len(todo), group_size)
            ]
            stream = cast(
                Generator[tuple[list[RunSpec], Any], None, None],
                executor.map_unordered(execute, tasks, max_in_flight=max_in_flight),
            )
            try:
                for task, value in stream:
                    for spec, record in zip(task, _records(task, value), strict=True):
                        store.add(spec, record)
                        done += 1
                        if progress is not None:
                            progress(done, len(runs), spec, record)
            except BaseException:
                # Interrupted (Ctrl-C, SIGTERM) or failed: what finished is committed; stop
                # the workers now rather than after their current runs.
                stream.close()
                executor.abort()
                raise
            stream.close()
            if own:
                executor.close()
            rows = {r["key"]: r for r in store.rows(r.key for r in runs)}
        table = build_table(runs, rows, self.spec.axis_names())
        export_table(table, folder)
        return CampaignResult(folder, runs, table, rows, self.spec)


def _records(task: Sequence[RunSpec], value: Any) -> list[RunRecord]:
    """The records of a task: its own, or ``error`` for each run when the task failed."""
    if isinstance(value, TaskFailure):
        return [RunRecord(s.key, "error", message=str(value)) for s in task]
    if not (isinstance(value, list) and len(value) == len(task)):
        return [RunRecord(s.key, "error", message=f"bad task result {value!r}") for s in task]
    return value


@dataclass(frozen=True, eq=False)
class CampaignResult:
    """The finished runs of a campaign.

    Attributes:
        directory: The campaign folder.
        runs: Every run of the campaign (finished or not).
        table: One row per finished run (:mod:`pinftc.campaign.table`), a pandas DataFrame.
        rows: Stored rows by key (outcome, message, metrics, wall time).
        spec: The campaign spec when it ran here (None when loaded from a folder).
    """

    directory: Path
    runs: list[RunSpec]
    table: Any = field(repr=False)
    rows: dict[str, dict[str, Any]] = field(repr=False)
    spec: CampaignSpec | None = None

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> CampaignResult:
        """The last campaign run in ``directory``, from its store alone.

        Raises:
            OutputError: not a campaign folder.
        """
        folder = Path(directory)
        with Store(folder, lock=False) as store:
            meta = store.meta()
            keys = meta.get("keys")
            if not isinstance(keys, list):
                raise OutputError(f"{folder} has no finished campaign")
            rows = {r["key"]: r for r in store.rows(keys)}
        runs = [RunSpec.from_dict(rows[k]["spec"]) for k in keys if k in rows]
        table = build_table(runs, rows, meta.get("axes", []))
        return cls(folder, runs, table, rows)

    @property
    def meta(self) -> dict[str, Any]:
        """The store's campaign-level facts (campaign text, axes, versions)."""
        with Store(self.directory, lock=False) as store:
            return store.meta()

    def run_spec(self, key: str) -> RunSpec:
        """The run spec of ``key`` (a unique prefix is enough).

        Raises:
            OutputError: no run, or several, match.
        """
        found = [r for r in self.runs if r.key.startswith(key)] if key else []
        if len(found) != 1:
            what = "no run" if not found else "several runs"
            raise OutputError(f"{what} in {self.directory} with key {key!r}")
        return found[0]

    def scenario(self, key: str) -> Any:
        """The run's :class:`~pinftc.scenario.Scenario`, rebuilt exactly (``from_dict``)."""
        from pinftc.scenario_dict import scenario_from_dict

        return scenario_from_dict(self.run_spec(key).scenario)

    def simulate(self, key: str) -> Any:
        """Simulate the run again (same scenario, controller and gains)."""
        return self.run_spec(key).simulate()

    def counts(self) -> dict[str, int]:
        """Finished runs per outcome."""
        out: dict[str, int] = {}
        for row in self.rows.values():
            out[row["outcome"]] = out.get(row["outcome"], 0) + 1
        return out

    @property
    def complete(self) -> bool:
        """True when every run is in the store."""
        return all(r.key in self.rows for r in self.runs)
