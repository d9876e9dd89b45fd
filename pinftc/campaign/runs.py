"""Resolved runs: every point of a campaign as a frozen, JSON-serialisable run spec with a key.

A :class:`RunSpec` holds everything a worker needs and nothing it must not trust: the
resolved scenario as ``Scenario.to_dict()``, the controller's registry name and its gains
as plain numbers. Its key is a hash of exactly those three (canonical JSON: sorted keys,
no whitespace, floats by ``repr``), so the same run always has the same key and any change
to it (a gain, the band, the URDF path) makes a new run.

:func:`execute` is the task function the executors run in the workers: module level,
taking one run spec or a list of them (a group, e.g. for a batch engine), returning one
:class:`RunRecord` per run. A run that raises is recorded as ``error`` with its message; it
never raises itself.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pinftc._validation import nesting_problem
from pinftc.campaign.caches import HeuristicCache, RobotCache, canonical_json
from pinftc.campaign.spec import apply_point, level_problems, offset_q0, scenario_parser
from pinftc.errors import PinftcError, PinftcWarning, ScenarioError
from pinftc.robot import RobotModel, load_robot

__all__ = [
    "KEY_LENGTH",
    "HeuristicCache",
    "RobotCache",
    "RunRecord",
    "RunSpec",
    "canonical_json",
    "execute",
    "resolve_runs",
    "run_key",
]

KEY_LENGTH = 16
"""Hex digits of a run key (64 bits of SHA-256)."""


def run_key(scenario: Mapping[str, Any], controller: str, gains: Mapping[str, Any]) -> str:
    """The stable key of a run: SHA-256 of its canonical scenario, controller and gains."""
    text = canonical_json({"scenario": scenario, "controller": controller, "gains": gains})
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:KEY_LENGTH]


@dataclass(frozen=True)
class RunSpec:
    """One resolved run.

    Attributes:
        key: :func:`run_key` of the three fields below.
        scenario: ``Scenario.to_dict()`` of the resolved scenario, plus ``plant`` (a
            :class:`~pinftc.plants.PlantChoice` as a dict) for a run on another plant.
        controller: Controller registry name.
        gains: ``Gains.to_dict()``.
        levels: Axis name -> level of this run (JSON values; not part of the key).
        preset: Where the gains came from (``"heuristic"``, ``"paper"``...).
    """

    key: str
    scenario: Mapping[str, Any] = field(repr=False)
    controller: str
    gains: Mapping[str, Any] = field(repr=False)
    levels: Mapping[str, Any] = field(default_factory=dict)
    preset: str = "default"

    @classmethod
    def make(
        cls,
        scenario: Mapping[str, Any],
        controller: str,
        gains: Mapping[str, Any],
        levels: Mapping[str, Any] | None = None,
        preset: str = "default",
    ) -> RunSpec:
        """A run spec with its key computed."""
        return cls(
            run_key(scenario, controller, gains),
            scenario,
            controller,
            gains,
            dict(levels or {}),
            preset,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable form (what the store keeps)."""
        return {
            "key": self.key,
            "scenario": self.scenario,
            "controller": self.controller,
            "gains": self.gains,
            "levels": self.levels,
            "preset": self.preset,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> RunSpec:
        """Inverse of :meth:`to_dict`; the key is recomputed and must match.

        Raises:
            ScenarioError: malformed (a field of the wrong type, faults that are not
                tables with a kind...; each named with the run's key; also: nested over
                ``MAX_NESTING`` deep), or the key does not match the contents.
        """
        too_deep = nesting_problem(data)  # iteratively, before json.dumps recurses into it
        if too_deep is not None:
            key = data.get("key") if isinstance(data, Mapping) else None
            raise ScenarioError([f"run spec {str(key)[:40]!r}: {too_deep}"])
        problems = _shape_problems(data)
        if problems:
            key = data.get("key") if isinstance(data, Mapping) else None
            raise ScenarioError([f"run spec {key!r}: {p}" for p in problems])
        try:
            spec = cls.make(
                data["scenario"],
                data["controller"],
                data["gains"],
                data.get("levels", {}),
                data.get("preset", "default"),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ScenarioError([f"run spec: malformed ({exc})"]) from None
        if spec.key != data.get("key"):
            raise ScenarioError([f"run spec {data.get('key')!r}: key does not match its contents"])
        return spec

    @property
    def plant(self) -> Any:
        """The run's :class:`~pinftc.plants.PlantChoice`: the scenario's ``plant`` entry.

        Only a run on another plant than pinftc's own has one (so the keys of every other
        run are what they were before plants were an axis).
        """
        from pinftc.plants import PlantChoice

        return PlantChoice.from_dict(self.scenario.get("plant"))

    def build(self, load: Callable[..., RobotModel] | None = None) -> tuple[Any, Any]:
        """The scenario and controller (robots loaded through ``load``)."""
        from pinftc.controllers import make_controller
        from pinftc.scenario_dict import scenario_from_dict

        scenario = scenario_from_dict(self.scenario, load=load or load_robot)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PinftcWarning)  # a preset's own range notes
            controller = make_controller(self.controller, scenario.nominal, dict(self.gains))
        return scenario, controller

    def simulate(self, load: Callable[..., RobotModel] | None = None) -> Any:
        """Rebuild and simulate this run on its plant (``raise_on_divergence=False``)."""
        from pinftc.simulator import simulate

        scenario, controller = self.build(load)
        return simulate(scenario, controller, raise_on_divergence=False, plant=self.plant)


def _shape_problems(data: Any) -> list[str]:
    """What is malformed in a stored run spec, before anything reads its fields.

    A run spec from a store may be crafted: the fields the table and report read directly
    (controller, gains, levels, the faults' kinds, the criteria) must have their types,
    so a bad one is a typed error here rather than a ``KeyError`` or ``TypeError`` there.
    """
    if not isinstance(data, Mapping):
        return [f"must be a table, got {type(data).__name__}"]
    problems = []
    for name, kind in (("scenario", Mapping), ("controller", str), ("gains", Mapping)):
        if not isinstance(data.get(name), kind):
            problems.append(f"{name} must be a {'name' if kind is str else 'table'}, "
                            f"got {str(data.get(name))[:80]!r}")  # fmt: skip
    for name, kind in (("key", str), ("preset", str), ("levels", Mapping)):
        if name in data and not isinstance(data[name], kind):
            problems.append(f"{name} must be a {'text' if kind is str else 'table'}")
    if isinstance(data.get("gains"), Mapping) and not all(
        isinstance(k, str) for k in data["gains"]
    ):
        problems.append("gains must be named by text")
    scenario = data.get("scenario")
    if isinstance(scenario, Mapping):
        faults = scenario.get("faults", [])
        if not isinstance(faults, list) or not all(
            isinstance(f, Mapping) and isinstance(f.get("kind"), str) for f in faults
        ):
            problems.append(
                f"scenario.faults must be tables with a kind name, got {str(faults)[:80]!r}"
            )
        criteria = scenario.get("criteria") or {}
        if not isinstance(criteria, Mapping) or not all(
            isinstance(criteria.get(n, 1.0), (int, float))
            and not isinstance(criteria.get(n), bool)
            and math.isfinite(criteria.get(n, 1.0))
            for n in ("band", "hold")
        ):
            problems.append(f"scenario.criteria must hold numbers, got {str(criteria)[:80]!r}")
    return problems


@dataclass(frozen=True)
class RunRecord:
    """What a finished run left.

    Attributes:
        key: The run's key.
        outcome: One of :data:`pinftc.outcome.OUTCOMES`.
        metrics: ``Result.metrics().values`` (empty for an error).
        wall_s: Wall time of rebuild + simulation in the worker [s] (a group's, shared
            equally among its runs).
        final_error: Max position error over the judging window [rad] (NaN if none).
        t_recover: See :class:`pinftc.outcome.Outcome` [s].
        message: The exception (error) or divergence message.
        feasible: The torque-feasibility verdict of the scenario ((S26),
            :mod:`pinftc.feasibility`): True, False, or None (not checked, or an error run).
        feasibility_joint: The joint with the smallest margin ("" if none).
        feasibility_margin: Its worst margin [N m] (NaN if unbounded or not computed).
        feasibility_margin_pct: That margin as a percentage of its limit (NaN likewise).
    """

    key: str
    outcome: str
    metrics: Mapping[str, float] = field(default_factory=dict)
    wall_s: float = math.nan
    final_error: float = math.nan
    t_recover: float = math.nan
    message: str = ""
    feasible: bool | None = None
    feasibility_joint: str = ""
    feasibility_margin: float = math.nan
    feasibility_margin_pct: float = math.nan


_WORKER_ROBOTS = RobotCache()
"""The robot cache of this process (each worker process has its own)."""


def _one(spec: RunSpec) -> RunRecord:
    start = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PinftcWarning)
            result = spec.simulate(_WORKER_ROBOTS)
    except Exception as exc:  # any failure of one run is data, not a crash
        return _error(spec, exc, time.perf_counter() - start)
    return _record(spec, result, start, 1)


def _error(spec: RunSpec, exc: Exception, wall_s: float) -> RunRecord:
    return RunRecord(spec.key, "error", wall_s=wall_s, message=f"{type(exc).__name__}: {exc}")


def _record(spec: RunSpec, result: Any, start: float, share: int) -> RunRecord:
    """The record of a finished run; ``share`` runs split the wall time since ``start``."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PinftcWarning)
            values = dict(result.metrics().values)
            outcome = result.outcome()
    except Exception as exc:  # as in a run alone: this run's error, not the group's
        return _error(spec, exc, (time.perf_counter() - start) / share)
    feas = dict(getattr(result, "feasibility", None) or {})
    verdict = feas.get("feasible")

    def num(x: Any) -> float:
        return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) else math.nan

    return RunRecord(
        spec.key,
        outcome.kind,
        metrics={k: float(v) for k, v in values.items()},
        wall_s=(time.perf_counter() - start) / share,
        final_error=outcome.final_error,
        t_recover=outcome.t_recover,
        message=outcome.message,
        feasible=verdict if isinstance(verdict, bool) else None,
        feasibility_joint=str(feas.get("worst_joint") or ""),
        feasibility_margin=num(feas.get("worst_margin")),
        feasibility_margin_pct=num(feas.get("worst_margin_percent")),
    )


def _group(specs: Sequence[RunSpec]) -> list[RunRecord]:
    """Several runs through :func:`pinftc.simulate_batch`, each recorded as if run alone.

    A run that cannot be built is recorded as ``error`` on its own; if the batch itself
    raises, every run is rerun alone, so a failing run never takes its group mates down.
    """
    from pinftc.batch import simulate_batch

    start = time.perf_counter()
    records: list[RunRecord | None] = [None] * len(specs)
    built: list[tuple[int, Any, Any]] = []
    for i, spec in enumerate(specs):
        t0 = time.perf_counter()
        try:
            scenario, controller = spec.build(_WORKER_ROBOTS)
        except Exception as exc:  # as spec.simulate would raise alone
            records[i] = _error(spec, exc, time.perf_counter() - t0)
        else:
            built.append((i, scenario, controller))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", PinftcWarning)
            results = simulate_batch(
                [s for _, s, _ in built], [c for *_, c in built], group_size=max(1, len(built))
            )
    except Exception:  # one member's failure: find it by running each alone
        for i, *_ in built:
            records[i] = _one(specs[i])
    else:
        for (i, *_), result in zip(built, results, strict=True):
            records[i] = _record(specs[i], result, start, len(built))
    return [r for r in records if r is not None]


def execute(task: RunSpec | Sequence[RunSpec]) -> list[RunRecord]:
    """Run one spec or a group of specs in this process; one record per spec, in order.

    This is the task function handed to :meth:`Executor.map_unordered
    <pinftc.campaign.executors.Executor.map_unordered>`. A group goes through
    :func:`pinftc.simulate_batch` (runs of one arm in lockstep, the others alone), each
    record the one the run alone gives (wall time: the group's, shared equally). It
    never raises for a run's own failure (the record says ``error``); robots are loaded
    once per process. Thread limits are the executor's business (worker initializers),
    not this function's: run in the caller's process it changes nothing there.
    """
    specs = [task] if isinstance(task, RunSpec) else list(task)
    if len(specs) == 1:
        return [_one(specs[0])]
    if any("plant" in s.scenario for s in specs):  # another plant: no compiled engine
        return [_one(s) for s in specs]
    return _group(specs)


# --------------------------------------------------------------------------- resolution
def resolve_runs(spec: Any, *, load: Callable[..., RobotModel] | None = None) -> list[RunSpec]:
    """Every run of a campaign, in order, duplicates (same key) dropped.

    Each axis level is first checked alone against the base, so that every bad level is
    reported at once with its axis; then every point is resolved (file's
    ``[controllers]`` gains for each controller, else that controller's defaults for the
    arm, as ``pinftc run`` gives them).

    Args:
        spec: A :class:`~pinftc.campaign.spec.CampaignSpec`.
        load: Robot loader (default: a fresh :class:`RobotCache`).

    Raises:
        ScenarioError: every problem, each with the axis and level (or ``base``) it is in;
            more than :data:`~pinftc.campaign.spec.MAX_RUNS` runs (before any is checked).
    """
    from pinftc.scenario import warn_never_active
    from pinftc.scenario_file import default_controller_choice

    load = load if load is not None else RobotCache()
    heuristic = HeuristicCache()
    base_dir = spec.base_source.parent if spec.base_source is not None else Path.cwd()
    notes: dict[str, warnings.WarningMessage] = {}
    parse = scenario_parser(spec, load, heuristic, notes)
    points = spec.points()  # refuses more than MAX_RUNS before any level is checked
    problems = level_problems(spec, load=load, parse=parse)
    if problems:
        raise ScenarioError(problems, source=None if spec.source is None else str(spec.source))

    runs: dict[str, RunSpec] = {}
    for point in points:
        controllers = (point["controller"],) if "controller" in point else spec.controllers
        try:
            doc, offset = apply_point(spec.base, point, base_dir)
            sf = parse(doc)
            scenario = sf.scenario if offset is None else offset_q0(sf.scenario, offset)
            with warnings.catch_warnings(record=True) as caught:  # a level past the end
                warnings.simplefilter("always")
                warn_never_active(scenario.faults, scenario.detector, float(scenario.duration))
            for w in caught:
                notes.setdefault(str(w.message), w)
            scenario_dict = scenario.to_dict()
            if not sf.plant.is_default:  # the plant is part of the run (and its key)
                scenario_dict["plant"] = sf.plant.to_dict()
            # MuJoCo options at a pinocchio level were not applied (apply_point): no column
            levels = {
                k: v
                for k, v in point.items()
                if not (k.startswith("plant.") and point.get("plant") == "pinocchio")
            }
            for controller in controllers:
                own = [c for c in sf.controllers if c.name == controller]
                choice = (
                    own[0] if own else default_controller_choice(controller, scenario, heuristic)
                )
                run = RunSpec.make(
                    scenario_dict, controller, choice.gains.to_dict(), levels, choice.preset
                )
                runs.setdefault(run.key, run)
        except (PinftcError, KeyError, IndexError) as exc:
            where = ", ".join(f"{k} = {json.dumps(v)}" for k, v in point.items())
            text = exc.problems if isinstance(exc, ScenarioError) else [str(exc)]
            problems += [f"point ({where}): {p}" for p in text]
    if problems:
        raise ScenarioError(problems, source=None if spec.source is None else str(spec.source))
    for w in notes.values():  # once each, not once per run
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return list(runs.values())
