"""The coordinator: spec → resolved runs → executor → store → table.

:class:`Campaign` resolves a campaign file into run specs, sends the missing ones to an
executor and commits each record as it arrives; :class:`CampaignResult` is the table plus a
way back to any run (``scenario(key)`` rebuilds it exactly).
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Generator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

from pinftc.campaign.executors import Executor, ProcessExecutor, TaskFailure
from pinftc.campaign.runs import RobotCache, RunRecord, RunSpec, execute, resolve_runs
from pinftc.campaign.spec import CampaignSpec, load_campaign_spec, parse_campaign
from pinftc.campaign.store import Store
from pinftc.campaign.table import build_table, export_table
from pinftc.errors import OutputError, ParameterError, PinftcWarning

__all__ = ["DEFAULT_GROUP_SIZE", "Campaign", "CampaignResult", "Progress", "group_tasks"]

DEFAULT_GROUP_SIZE = 16
"""Runs of one arm per task by default. A group's Results all exist until it ends (~16 MB
per 10 s panda run at h = 5e-4 s, :mod:`pinftc.batch`): 16 keeps that near 256 MB per
worker (one task at a time each), while tasks stay small enough to balance the workers and
to lose little to an interruption; ``simulate_batch``'s own 64 is for one process alone."""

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
        group_size: int | None = None,
        progress: Progress | None = None,
    ) -> CampaignResult:
        """Run what ``directory``'s store does not have yet; export the table.

        Args:
            directory: The campaign folder (made if missing; reused to resume).
            executor: Where to run (default: local worker processes, one per core).
            max_in_flight: Tasks submitted and not yet recorded (default 2 × workers).
            group_size: Most runs per task: runs that :func:`pinftc.batch.batch_groups` puts in
                one group (one arm, law, integrator and step) go in tasks of up to this
                many, run by :func:`pinftc.simulate_batch`; the others are one task each.
                1 runs every run alone. Default: the file's ``[execution] group_size``,
                else :data:`DEFAULT_GROUP_SIZE`. Every stored row is the same either way
                (wall time aside).
            progress: Called after each committed run.

        Returns:
            The result over every run of this campaign that is in the store.

        Raises:
            OutputError: the folder cannot be written or another campaign is writing it.
            ClusterLostError: the executor's cluster is gone (a Dask one with no worker for
                its ``worker_timeout``, or no scheduler); every run finished so far is
                committed.
            KeyboardInterrupt: interrupted; every run finished so far is committed.
        """
        if group_size is None:
            group_size = self.spec.group_size or DEFAULT_GROUP_SIZE
        if isinstance(group_size, bool) or not isinstance(group_size, int) or group_size < 1:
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
            tasks = group_tasks(todo, group_size)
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
            # the specs are self.runs already: rows keep outcome, metrics and checks only
            rows = {r["key"]: _without_spec(r) for r in store.rows(r.key for r in runs)}
        table = build_table(runs, rows, self.spec.axis_names())
        export_table(table, folder)
        return CampaignResult(folder, runs, table, rows, self.spec)


def group_tasks(
    runs: Sequence[RunSpec], group_size: int, *, load: RobotCache | None = None
) -> list[list[RunSpec]]:
    """The tasks of these runs: lockstep groups of up to ``group_size``, the rest alone.

    The grouping is :func:`pinftc.batch.batch_groups`' (the rule ``simulate_batch`` applies), so
    each grouped task advances as one batch in its worker. Tasks come in the order of their
    first run; a run that cannot be built here is a task alone (its error is recorded
    there).

    Args:
        runs: Resolved runs.
        group_size: Most runs per task (1: every run alone, nothing is built here).
        load: Robot loader for building the runs (default: a fresh cache).
    """
    if group_size <= 1 or len(runs) <= 1:
        return [[r] for r in runs]
    from pinftc.batch import batch_groups

    cache = load if load is not None else RobotCache()

    def built() -> Generator[Any, None, None]:
        for run in runs:
            if "plant" in run.scenario:  # another plant than pinftc's: never a batch
                yield None
                continue
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", PinftcWarning)
                    pair = run.build(cache)
            except Exception:  # it fails again in its worker, which records why
                pair = None
            yield pair

    groups, alone = batch_groups(built())
    chunks = [g[i : i + group_size] for g in groups for i in range(0, len(g), group_size)]
    chunks += [[i] for i in alone]
    chunks.sort(key=lambda c: c[0])
    return [[runs[i] for i in chunk] for chunk in chunks]


def _without_spec(row: dict[str, Any]) -> dict[str, Any]:
    """A stored row without its decoded run spec (the result's ``runs`` hold them)."""
    return {k: v for k, v in row.items() if k != "spec"}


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
        rows: Stored rows by key (outcome, message, metrics, wall time, feasibility; the
            run specs are in ``runs``, not repeated here).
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
            axes = meta.get("axes", [])
            for name, names in (("keys", keys), ("axes", axes)):
                if not isinstance(names, list) or not all(isinstance(k, str) for k in names):
                    raise OutputError(
                        f"{store.folder / 'campaign.sqlite'}: meta value {name!r} must be a "
                        f"list of names, got {str(names)[:80]!r}"
                    )
            specs: dict[str, RunSpec] = {}
            rows = {}
            for row in store.rows(keys):  # streamed: each spec decoded once, kept once
                specs[row["key"]] = RunSpec.from_dict(row["spec"])
                rows[row["key"]] = _without_spec(row)
        for key, run in specs.items():
            if run.key != key:  # a row holding another run's spec
                raise OutputError(
                    f"{folder / 'campaign.sqlite'}: run {key!r} holds the spec of run {run.key!r}"
                )
        runs = [specs[k] for k in keys if k in specs]
        table = build_table(runs, rows, axes)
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

    def scenario(self, key: str, *, package_dirs: Sequence[str | os.PathLike[str]] = ()) -> Any:
        """The run's :class:`~pinftc.scenario.Scenario`, rebuilt exactly (``from_dict``).

        Its stored package dirs serve meshes only inside ``directory`` or one of
        ``package_dirs`` (your grants; docs/campaign-format.md, "Trust").
        """
        from pinftc.scenario_dict import scenario_from_dict

        spec = self.run_spec(key).scenario
        return scenario_from_dict(spec, package_dirs=package_dirs, result_dir=self.directory)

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
