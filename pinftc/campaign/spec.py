"""Campaign files: a base scenario plus axes, in TOML, validated all at once.

A minimal file (the format is documented in ``docs/campaign-format.md``)::

    name = "two-link-joint-sweep"
    base = "paper-two-link"        # shipped scenario name or path; or [base] robot = "panda"
    duration = 6.0                 # overrides of the base
    controllers = ["aftsmc", "ctc"]
    [axes]                         # full product unless [sampling] says otherwise
    "fault.joints" = [["joint1"], ["joint2"], "all"]
    "fault.kappa"  = [0.1, 0.3, 0.5, 0.7, 0.9]
    "fault.onset"  = [2.0, 4.0]
    [criteria]
    band = 0.01

An axis names a scenario-file field by its path (``nominal.scale``, ``faults[1].onset``,
``disturbance.amplitude``, ``mode.position_noise``...) or one of the shorthands of
:data:`AXIS_SHORTHANDS`. Each level is applied to the base *document* and the result goes
through the scenario-file validator (:func:`pinftc.scenario_file.parse_scenario`), so an axis
level is checked exactly like the same value written in a scenario file.

Trust: a campaign file can name URDFs and scenario files (read) but never Python: a base
using ``kind = "python"`` is refused, as campaign runs are rebuilt from data in the workers.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import json
import math
import os
import re
import sys
import warnings
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from pinftc._validation import MAX_NESTING, nesting_problem
from pinftc.campaign.caches import HeuristicCache, RobotCache
from pinftc.controllers.registry import controller_names, is_controller_name
from pinftc.errors import PinftcError, ScenarioError
from pinftc.robot import RobotModel, robot_names
from pinftc.scenario_file import TOP_LEVEL_KEYS, parse_scenario, shipped_scenarios

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "AXIS_SHORTHANDS",
    "MAX_RUNS",
    "SAMPLING_METHODS",
    "Axis",
    "CampaignSpec",
    "apply_level",
    "apply_point",
    "describe_level",
    "level_problem",
    "level_problems",
    "load_campaign_spec",
    "offset_q0",
    "parse_campaign",
    "resolve_campaign_path",
    "scenario_parser",
    "shipped_campaign_dir",
    "shipped_campaigns",
]

CAMPAIGN_KEYS = (
    "name",
    "description",
    "base",
    "controllers",
    "axes",
    "sampling",
    "criteria",
    "execution",
)
"""Campaign keys besides the base overrides."""

OVERRIDE_KEYS = tuple(
    k for k in TOP_LEVEL_KEYS if k not in ("name", "description", "controllers", "criteria")
)
"""Scenario-file keys a campaign may set at its top level to override the base."""

AXIS_SHORTHANDS: dict[str, str] = {
    "robot": "robot name or URDF path (replaces the base's [robot])",
    "controller": "controller name (instead of the controllers list)",
    "fault.<field>": "a field of the base's first fault (faults[0]; made if there is none)",
    "q0_offset": "added to the base's initial angles q0 [rad] (one number or one per joint)",
    "seed": "mode.seed, the sensor-noise seed (sampled mode)",
    "plant": "plant.kind: the plant's name (pinocchio, mujoco); pinocchio runs drop plant.<option>",
    "plant.<option>": "a MuJoCo plant option (damping, ...); implies kind = mujoco",
}
"""Axis names that are not plain scenario-file paths."""

MAX_RUNS = 100_000
"""Most runs a campaign may have (points × controllers, counted before any is built).

The project targets campaigns of about 10,000 runs; a file asking for more than this is
refused up front (a 10⁹-point grid would not fit in memory, a 10⁶-point one takes most of
an hour just to resolve): split it into several campaigns.
"""

SAMPLING_METHODS = ("grid", "random", "sobol")
"""``[sampling] method``: full product, seeded uniform draws, or a scrambled Sobol sequence."""

_TOO_DEEP = (
    f"not readable: tables/lists nest more than Python can parse (the limit is {MAX_NESTING})"
)

_PATH_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:\[(\d+)\])?$")


def shipped_campaign_dir() -> Path:
    """The folder of shipped campaign files: package data, or the repository's ``campaigns/``."""
    packaged = Path(str(resources.files("pinftc"))) / "_campaigns"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parent.parent.parent / "campaigns"


def shipped_campaigns() -> dict[str, Path]:
    """Shipped campaign files by name (file stem), sorted."""
    folder = shipped_campaign_dir()
    if not folder.is_dir():
        return {}
    return {p.stem: p for p in sorted(folder.glob("*.toml"))}


def resolve_campaign_path(name_or_path: str | os.PathLike[str]) -> Path:
    """A shipped campaign's file by name, else the given path.

    A shipped name always means the shipped file: a file of that name in the current
    folder never shadows it (write ``./paper-faults`` for that).

    Raises:
        ScenarioError: neither a shipped name nor an existing file.
    """
    text = os.fspath(name_or_path)
    shipped = shipped_campaigns()
    if text in shipped:
        return shipped[text]
    path = Path(text).expanduser()
    if path.is_file():
        return path
    names = ", ".join(shipped) or "(none)"
    what = "is a folder, not a campaign file" if path.is_dir() else "does not exist"
    raise ScenarioError(
        [f"campaign file {text!r} {what} (shipped campaigns: {names})"], source=text
    )


def _resolve_base_path(text: str, base_dir: Path) -> Path | None:
    """A shipped scenario by name (never shadowed), else a path relative to the campaign."""
    shipped = shipped_scenarios()
    if text in shipped:
        return shipped[text]
    path = Path(text).expanduser()
    path = path if path.is_absolute() else base_dir / path
    return path if path.is_file() else None


@dataclass(frozen=True)
class Axis:
    """One campaign axis.

    Attributes:
        name: As written in the file (``"fault.kappa"``); also its table column.
        levels: The values (grid/discrete), or empty for a range.
        low: Lower end of a continuous range (random/sobol only), else None.
        high: Upper end of a continuous range, else None.
    """

    name: str
    levels: tuple[Any, ...] = ()
    low: float | None = None
    high: float | None = None

    @property
    def is_range(self) -> bool:
        """True for a ``{low, high}`` range."""
        return self.low is not None

    def value(self, u: float) -> Any:
        """The level at ``u`` in [0, 1): a range maps linearly, levels by equal bins."""
        if self.low is not None and self.high is not None:
            return float(self.low + u * (self.high - self.low))
        return self.levels[min(int(u * len(self.levels)), len(self.levels) - 1)]


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign file.

    Attributes:
        name: Campaign name.
        description: Free text.
        base: The base scenario document (a scenario file's TOML as a dict), overrides applied.
        base_source: The base scenario file (relative paths in ``base`` are relative to its
            folder), or the campaign file itself for an inline ``[base]`` table.
        controllers: Controller names (when no ``controller`` axis).
        axes: The axes, in file order.
        method: ``grid``, ``random`` or ``sobol``.
        n: Number of points for random/sobol (None for grid).
        seed: Seed of random/sobol.
        criteria: The ``[criteria]`` table (applied over the base's).
        group_size: ``[execution] group_size``: most runs of one arm per task, advanced
            together by :func:`pinftc.simulate_batch` (None: the runner's default).
        source: The campaign file, if any.
        text: The file's text (kept in the store and the report).
    """

    name: str
    base: dict[str, Any]
    base_source: Path | None
    controllers: tuple[str, ...]
    axes: tuple[Axis, ...] = ()
    method: str = "grid"
    n: int | None = None
    seed: int = 0
    criteria: dict[str, float] = field(default_factory=dict)
    group_size: int | None = None
    description: str = ""
    source: Path | None = None
    text: str = ""

    def run_count(self) -> int:
        """Runs before duplicates are dropped: points × controllers, computed, not listed."""
        if self.method == "grid":
            points = math.prod(len(a.levels) for a in self.axes)
        else:
            points = int(self.n or 0) if self.axes else 1
        has_axis = any(a.name == "controller" for a in self.axes)
        return points * (1 if has_axis else max(1, len(self.controllers)))

    def points(self) -> list[dict[str, Any]]:
        """Every point: axis name -> level, in a reproducible order.

        Raises:
            ScenarioError: more than :data:`MAX_RUNS` runs (checked before listing any).
        """
        problem = _count_problem(self.run_count())
        if problem is not None:
            where = None if self.source is None else str(self.source)
            raise ScenarioError([f"the campaign {problem}"], source=where)
        if not self.axes:
            return [{}]
        if self.method == "grid":
            return [
                dict(zip((a.name for a in self.axes), combo, strict=True))
                for combo in itertools.product(*(a.levels for a in self.axes))
            ]
        d = len(self.axes)
        n = int(self.n or 0)
        if self.method == "random":
            u = np.random.default_rng(self.seed).random((n, d))
        else:
            from scipy.stats import qmc  # lazy: scipy is only needed for sobol

            with warnings.catch_warnings():  # n need not be a power of 2 here
                warnings.simplefilter("ignore", UserWarning)
                u = qmc.Sobol(d, scramble=True, seed=self.seed).random(n)
        return [
            {a.name: a.value(float(x)) for a, x in zip(self.axes, row, strict=True)} for row in u
        ]

    def axis_names(self) -> list[str]:
        """Axis names in file order."""
        return [a.name for a in self.axes]


# --------------------------------------------------------------------------- documents
def _set_path(doc: dict[str, Any], path: str, value: Any) -> None:
    """Set ``doc[path]`` for a dotted path with optional list indices (``faults[0].kappa``).

    Missing tables are made; a string where a table is needed (``mode = "continuous"``) is
    replaced by a table. Raises KeyError/IndexError with a message on a bad path.
    """
    parts = path.split(".")
    node: Any = doc
    for i, part in enumerate(parts):
        m = _PATH_PART.match(part)
        if m is None:
            raise KeyError(f"{part!r} is not a field name")
        key, index = m.group(1), m.group(2)
        last = i == len(parts) - 1
        if index is None:
            if last:
                node[key] = copy.deepcopy(value)
                return
            if not isinstance(node.get(key), dict):
                node[key] = {}
            node = node[key]
            continue
        items = node.get(key)
        if not isinstance(items, list) or int(index) >= len(items):
            have = len(items) if isinstance(items, list) else 0
            raise IndexError(f"{key}[{index}] does not exist (the base has {have})")
        if last:
            items[int(index)] = copy.deepcopy(value)
            return
        node = items[int(index)]


def apply_level(
    doc: dict[str, Any], axis: str, value: Any, base_dir: Path
) -> tuple[dict[str, Any], Any]:
    """A copy of ``doc`` with one axis level applied; also returns a q0 offset (or None).

    Raises:
        KeyError, IndexError: the axis does not name a field of this document.
    """
    out = copy.deepcopy(doc)
    if axis == "robot":
        if isinstance(value, str) and value not in robot_names():
            path = Path(value).expanduser()
            out["robot"] = {"urdf": str(path if path.is_absolute() else base_dir / path)}
        else:
            out["robot"] = {"name": value}
        return out, None
    if axis == "q0_offset":
        return out, value
    if axis == "seed":
        axis = "mode.seed"
    if axis == "plant" or axis.startswith("plant."):
        current = out.get("plant")
        table = dict(current) if isinstance(current, dict) else {}
        if axis == "plant":
            # pinftc's own plant takes no MuJoCo option: a level drops the base's
            table = {"kind": value} if value == "pinocchio" else {**table, "kind": value}
        else:
            table = {**table, "kind": "mujoco", axis[len("plant.") :]: copy.deepcopy(value)}
        out["plant"] = table
        return out, None
    if axis.startswith("fault."):
        faults = out.get("faults")
        if not isinstance(faults, list) or not faults:
            out["faults"] = faults = [{"kind": "loss_of_effectiveness"}]
        field_name = axis[len("fault.") :]
        if field_name == "kind" and faults[0].get("kind") != value:
            # another kind takes other fields: keep only the common ones
            faults[0] = {k: v for k, v in faults[0].items() if k in ("joints", "onset", "rate")}
        axis = f"faults[0].{field_name}"
    if axis.startswith("mode.") and not isinstance(out.get("mode"), dict):
        out["mode"] = {"kind": "sampled"}
    if axis.startswith("disturbance."):
        current = out.get("disturbance")
        if not isinstance(current, dict) or current.get("kind") == "none":
            out["disturbance"] = {"kind": "sinusoid"}
    if axis.startswith("nominal.") and isinstance(out.get("nominal"), dict):
        # scale and urdf exclude each other: the axis decides (its other fields stay)
        drop = ("urdf", "package_dirs") if axis == "nominal.scale" else ("scale",)
        out["nominal"] = {k: v for k, v in out["nominal"].items() if k not in drop}
    head = _PATH_PART.match(axis.split(".")[0])
    if head is None or head.group(1) not in TOP_LEVEL_KEYS or head.group(1) == "controllers":
        raise KeyError(
            f"is not a scenario field (a path such as nominal.scale or faults[0].onset under "
            f"one of {', '.join(k for k in TOP_LEVEL_KEYS if k != 'controllers')}, or one of "
            f"{', '.join(AXIS_SHORTHANDS)})"
        )
    _set_path(out, axis, value)
    return out, None


def apply_point(
    doc: dict[str, Any], point: Mapping[str, Any], base_dir: Path
) -> tuple[dict[str, Any], Any]:
    """``doc`` with every level of ``point`` applied (``controller`` skipped); q0 offset.

    ``robot``, ``fault.kind`` and ``plant`` go first: they replace whole parts that other
    axes then fill in (a new fault kind keeps only joints/onset/rate of the base's fault);
    ``plant.<option>`` levels are skipped at a ``plant = "pinocchio"`` level.
    """
    first = ("robot", "fault.kind", "plant")
    order = sorted(point, key=lambda a: first.index(a) if a in first else len(first))
    offset = None
    for name in order:
        if name == "controller":
            continue
        if name.startswith("plant.") and point.get("plant") == "pinocchio":
            continue  # MuJoCo options do not apply to pinftc's own plant (one run, not many)
        doc, off = apply_level(doc, name, point[name], base_dir)
        offset = off if off is not None else offset
    return doc, offset


def _python_parts(doc: Mapping[str, Any]) -> Iterator[str]:
    """Paths of every ``kind = "python"`` part of a scenario document."""
    for key in ("reference", "disturbance"):
        part = doc.get(key)
        if isinstance(part, Mapping) and part.get("kind") == "python":
            yield key
    faults = doc.get("faults")
    if isinstance(faults, list):
        for i, f in enumerate(faults):
            if isinstance(f, Mapping) and f.get("kind") == "python":
                yield f"faults[{i}]"


# --------------------------------------------------------------------------- parsing
def load_campaign_spec(path: str | os.PathLike[str]) -> CampaignSpec:
    """Read and validate a campaign file (a path, or a shipped campaign's name).

    Raises:
        ScenarioError: every problem found, each with its path in the file.
    """
    file = resolve_campaign_path(path)
    try:
        text = file.read_text(encoding="utf-8")
        data = tomllib.loads(text)
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError([f"cannot read the file: {exc}"], source=str(file)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"not valid TOML: {exc}"], source=str(file)) from None
    except RecursionError:  # tomllib recurses per nested array/table
        raise ScenarioError([_TOO_DEEP], source=str(file)) from None
    return parse_campaign(data, source=file, text=text)


def parse_campaign(
    data: Mapping[str, Any], *, source: str | os.PathLike[str] | None = None, text: str = ""
) -> CampaignSpec:
    """Validate a parsed campaign document (see :func:`load_campaign_spec`).

    Only the file's structure is checked here; every axis level is checked against the
    base when the runs are resolved (:func:`pinftc.campaign.runs.resolve_runs`).

    Raises:
        ScenarioError: every problem found, each with its path.
    """
    src = None if source is None else Path(source)
    base_dir = src.parent if src is not None else Path.cwd()
    problems: list[str] = []

    def error(path: str, message: str) -> None:
        problems.append(f"{path} {message}")

    if not isinstance(data, Mapping):
        raise ScenarioError(["a campaign must be a TOML table"], source=str(src))
    too_deep = nesting_problem(data)  # iteratively, before anything recurses into it
    if too_deep is not None:
        raise ScenarioError([f"the campaign {too_deep}"], source=None if src is None else str(src))
    for key in data:
        if key not in CAMPAIGN_KEYS and key not in OVERRIDE_KEYS:
            error(key, f"is not a known key (campaign keys: {', '.join(CAMPAIGN_KEYS)}; "
                  f"base overrides: {', '.join(OVERRIDE_KEYS)})")  # fmt: skip
    name = data.get("name")
    if not isinstance(name, str) or not name:
        error("name", f"is required (a non-empty string), got {name!r}")
        name = "campaign"
    description = data.get("description", "")
    if not isinstance(description, str):
        error("description", f"must be a string, got {description!r}")
        description = ""

    base, base_source = _base(data.get("base"), base_dir, src, error)
    for key in OVERRIDE_KEYS:
        if key in data and base is not None:
            base[key] = copy.deepcopy(data[key])
    if base is not None:
        for part in _python_parts(base):
            error(
                f"base {part}",
                "uses Python (kind = 'python'); campaign runs are rebuilt from data in the "
                "workers, so they cannot carry user functions",
            )

    controllers = _controllers(data.get("controllers"), base, error)
    axes = _axes(data.get("axes", {}), error)
    _aliased_axes(axes, error)
    if any(a.name == "controller" for a in axes) and "controllers" in data:
        error("controllers", "and the 'controller' axis exclude each other: give one")
    method, n, seed = _sampling(data.get("sampling", {}), error)
    if method == "grid":
        for a in axes:
            if a.is_range:
                error(f"axes.{a.name}", "is a range; ranges need [sampling] random or sobol")
    counted = CampaignSpec(name, {}, None, controllers, axes, method=method, n=n)
    too_many = _count_problem(counted.run_count())
    if too_many is not None:
        error("sampling.n" if method != "grid" else "axes", too_many)
    criteria = _criteria(data.get("criteria", {}), error)
    group_size = _execution(data.get("execution", {}), error)
    if base is not None and criteria:
        merged = dict(base.get("criteria") or {})
        merged.update(criteria)
        base["criteria"] = merged
    if (
        problems
        and base is not None
        and too_many is None  # refused up front, without checking a level
        and not any(p.startswith("base ") for p in problems)
    ):
        # Report bad axis levels together with the file's other problems.
        partial = CampaignSpec(name, base, base_source, controllers, axes, source=src)
        problems += level_problems(partial)
    if problems or base is None:
        raise ScenarioError(problems, source=None if src is None else str(src))
    return CampaignSpec(
        name=name,
        description=description,
        base=base,
        base_source=base_source,
        controllers=controllers,
        axes=axes,
        method=method,
        n=n,
        seed=seed,
        criteria=criteria,
        group_size=group_size,
        source=src,
        text=text or json.dumps(data, default=str),
    )


def _base(
    value: Any, base_dir: Path, src: Path | None, error: Any
) -> tuple[dict[str, Any] | None, Path | None]:
    if value is None:
        error("base", "is required: a shipped scenario name, a scenario file path, or a table")
        return None, None
    if isinstance(value, Mapping):
        return copy.deepcopy(dict(value)), src
    if not isinstance(value, str):
        error("base", f"must be a scenario name, a path or a table, got {value!r}")
        return None, None
    path = _resolve_base_path(value, base_dir)
    if path is None:
        names = ", ".join(shipped_scenarios()) or "(none)"
        given = Path(value).expanduser()
        if (given if given.is_absolute() else base_dir / given).is_dir():
            error("base", f"{value!r} is a folder, not a scenario file (shipped: {names})")
            return None, None
        error("base", f"{value!r} is neither a shipped scenario ({names}) nor an existing file")
        return None, None
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        error("base", f"cannot read {str(path)!r}: {exc}")
        return None, None
    except RecursionError:  # tomllib recurses per nested array/table
        error("base", f"cannot read {str(path)!r}: {_TOO_DEEP}")
        return None, None
    too_deep = nesting_problem(doc)
    if too_deep is not None:
        error("base", f"{str(path)!r} {too_deep}")
        return None, None
    return doc, path


def _execution(value: Any, error: Any) -> int | None:
    """``[execution]``: how the runs are executed (never what they compute)."""
    if not isinstance(value, Mapping):
        error("execution", f"must be a table, got {value!r}")
        return None
    for key in value:
        if key != "group_size":
            error(f"execution.{key}", "is not a known key (execution keys: group_size)")
    size = value.get("group_size")
    if size is None:
        return None
    if isinstance(size, bool) or not isinstance(size, int) or size < 1:
        error("execution.group_size", f"must be an integer >= 1, got {size!r}")
        return None
    return int(size)


def _controllers(value: Any, base: Mapping[str, Any] | None, error: Any) -> tuple[str, ...]:
    if value is None:
        table = (base or {}).get("controllers")
        names = list(table) if isinstance(table, Mapping) and table else ["aftsmc"]
        return tuple(n for n in names if isinstance(n, str))
    if not (isinstance(value, list) and value and all(isinstance(c, str) for c in value)):
        error("controllers", f"must be a non-empty list of controller names, got {value!r}")
        return ()
    for i, c in enumerate(value):
        if not is_controller_name(c):  # metadata only: a plugin is imported when a run needs it
            known = ", ".join(controller_names())
            error(f"controllers[{i}]", f"{c!r} is not a controller ({known})")
    if len(set(value)) != len(value):
        error("controllers", f"lists a controller twice: {value!r}")
    return tuple(value)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _axes(value: Any, error: Any) -> tuple[Axis, ...]:
    if not isinstance(value, Mapping):
        error("axes", f"must be a table of axis = [levels], got {value!r}")
        return ()
    out = []
    for name, levels in value.items():
        path = f"axes.{name}"
        if isinstance(levels, Mapping):
            if set(levels) != {"low", "high"} or not all(_is_number(levels[k]) for k in levels):
                error(path, f"must be a list of levels or a range {{low, high}}, got {levels!r}")
                continue
            low, high = float(levels["low"]), float(levels["high"])
            if not (math.isfinite(low) and math.isfinite(high) and low < high):
                error(path, f"range needs finite low < high, got {levels!r}")
                continue
            out.append(Axis(str(name), (), low, high))
            continue
        if not isinstance(levels, list) or not levels:
            error(path, f"must be a non-empty list of levels, got {levels!r}")
            continue
        bad = [lv for lv in levels if not _level_ok(lv)]
        if bad:
            error(path, f"levels must be numbers, names or lists of them, got {bad[0]!r}")
            continue
        texts = [json.dumps(lv, sort_keys=True) for lv in levels]
        if len(set(texts)) != len(texts):
            error(path, f"repeats a level: {levels!r}")
            continue
        if name == "controller":
            for lv in levels:
                if not is_controller_name(lv):
                    error(path, f"{lv!r} is not a controller ({', '.join(controller_names())})")
        out.append(Axis(str(name), tuple(levels)))
    return tuple(out)


def _level_ok(level: Any) -> bool:
    if isinstance(level, float) and math.isnan(level):
        return False
    if _is_number(level) or isinstance(level, str):
        return True
    if isinstance(level, list) and level:
        return all(_is_number(x) or isinstance(x, str) for x in level)
    return False


def _sampling(value: Any, error: Any) -> tuple[str, int | None, int]:
    if not isinstance(value, Mapping):
        error("sampling", f"must be a table, got {value!r}")
        return "grid", None, 0
    for key in value:
        if key not in ("method", "n", "seed"):
            error(f"sampling.{key}", "is not a known key (allowed here: method, n, seed)")
    method = value.get("method", "grid")
    if method not in SAMPLING_METHODS:
        error("sampling.method", f"must be one of {', '.join(SAMPLING_METHODS)}, got {method!r}")
        method = "grid"
    n = value.get("n")
    if method == "grid":
        if n is not None:
            error("sampling.n", "is only used with method random or sobol")
        n = None
    elif not (isinstance(n, int) and not isinstance(n, bool) and n > 0):
        error("sampling.n", f"must be an integer > 0 (the number of runs), got {n!r}")
        n = None
    seed = value.get("seed", 0)
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        error("sampling.seed", f"must be an integer >= 0, got {seed!r}")
        seed = 0
    return method, n, seed


def _count_problem(count: int) -> str | None:
    """None for at most :data:`MAX_RUNS` runs, else what is wrong ("gives ... runs")."""
    if count <= MAX_RUNS:
        return None
    return (
        f"gives {count:,} runs (points × controllers), over the limit of {MAX_RUNS:,}: "
        "split it into several campaigns"
    )


def _axis_fields(name: str) -> list[tuple[Any, ...]] | None:
    """The scenario fields an axis writes, as path tuples (``("faults", 0, "kappa")``).

    Every spelling of one field gives one tuple: ``fault.kappa``, ``faults[0].kappa`` and
    ``faults[00].kappa``; ``seed`` and ``mode.seed``; ``robot`` and ``robot.name`` /
    ``robot.urdf``. An axis also "writes" a field it drops (``nominal.scale`` drops
    ``nominal.urdf``). None for a name that is no field (reported with its levels).
    """
    if name in ("controller", "q0_offset"):
        return [(name,)]
    if name == "robot":  # replaces [robot] first: fields it does not write may follow
        return [("robot", "name"), ("robot", "urdf")]
    if name == "plant":  # the plant's name; its options are axes of their own (plant.damping)
        return [("plant", "kind")]
    if name == "nominal.scale":  # drops the base's nominal.urdf (they exclude each other)
        return [("nominal", "scale"), ("nominal", "urdf"), ("nominal", "package_dirs")]
    if name in ("nominal.urdf", "nominal.package_dirs"):  # drops nominal.scale
        return [("nominal", name.split(".")[1]), ("nominal", "scale")]
    if name == "seed":
        name = "mode.seed"
    if name.startswith("fault."):
        name = "faults[0]." + name[len("fault.") :]
    out: list[Any] = []
    for part in name.split("."):
        m = _PATH_PART.match(part)
        if m is None:
            return None
        out.append(m.group(1))
        if m.group(2) is not None:
            out.append(int(m.group(2)))
    return [tuple(out)]


def _aliased_axes(axes: tuple[Axis, ...], error: Any) -> None:
    """Refuse two axes writing one field, or one writing a part of the other's field."""
    seen: list[tuple[str, tuple[Any, ...]]] = []
    for axis in axes:
        clash = None
        for written in _axis_fields(axis.name) or []:
            for other, earlier in seen:
                short = min(len(written), len(earlier))
                if clash is None and written[:short] == earlier[:short]:
                    clash = other, written[:short]
            seen.append((axis.name, written))
        if clash is not None:
            error(
                f"axes.{axis.name}",
                f"and axes.{clash[0]} both set {_path_text(clash[1])}: one would silently "
                "override the other while the table records both levels; keep one",
            )


def _path_text(path: tuple[Any, ...]) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path).lstrip(".")


def _criteria(value: Any, error: Any) -> dict[str, float]:
    if not isinstance(value, Mapping):
        error("criteria", f"must be a table, got {value!r}")
        return {}
    out = {}
    for key, item in value.items():
        if key not in ("band", "hold", "velocity_factor"):
            error(
                f"criteria.{key}",
                "is not a known key (allowed here: band, hold, velocity_factor)",
            )
        elif not (_is_number(item) and math.isfinite(item) and item > 0):
            error(f"criteria.{key}", f"must be a finite number > 0, got {item!r}")
        else:
            out[key] = float(item)
    return out


def describe_level(value: Any) -> Any:
    """A level as a table cell: numbers and names as they are, lists as JSON text."""
    if isinstance(value, list):
        return json.dumps(value)
    return value


def level_problem(axis: str, value: Any, exc: PinftcError | KeyError | IndexError) -> list[str]:
    """Problems of one axis level, prefixed with the axis and the level."""
    head = f"axes.{axis} = {json.dumps(value)}"
    if isinstance(exc, ScenarioError):
        return [f"{head}: {p}" for p in exc.problems]
    text = exc.args[0] if isinstance(exc, (KeyError, IndexError)) and exc.args else str(exc)
    return [f"{head}: {text}"]


def scenario_parser(
    spec: Any, load: Any, heuristic: Any, notes: dict[str, warnings.WarningMessage]
) -> Callable[[dict[str, Any]], Any]:
    """:func:`~pinftc.scenario_file.parse_scenario` against the spec's base folder.

    Args:
        spec: A campaign spec (its ``base_source`` is used).
        load: Robot loader.
        heuristic: Replaces :func:`pinftc.defaults.heuristic_gains` (a cached one).
        notes: Collects the parser's warnings, once each (by message).

    Returns:
        ``parse(doc)``: the :class:`~pinftc.scenario_file.ScenarioFile` of a document.
    """

    def parse(doc: dict[str, Any]) -> Any:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            sf = parse_scenario(doc, source=spec.base_source, load=load, heuristic=heuristic)
        for w in caught:
            notes.setdefault(str(w.message), w)
        return sf

    return parse


def level_problems(
    spec: Any,
    *,
    load: Callable[..., RobotModel] | None = None,
    parse: Callable[[dict[str, Any]], Any] | None = None,
) -> list[str]:
    """Problems of the base and of each axis level, all of them.

    Each level is applied together with the first level of every other axis (so that axes
    that go together, such as ``fault.kind`` and ``fault.bias``, are checked together), or
    alone on the base when that reference point itself has problems.

    Args:
        spec: A campaign spec (its base and axes are used).
        load: Robot loader.
        parse: Document parser (default: the scenario-file parser, warnings dropped).
    """
    if parse is None:
        loader = load if load is not None else RobotCache()
        parse = scenario_parser(spec, loader, HeuristicCache(), {})
    base_dir = spec.base_source.parent if spec.base_source is not None else Path.cwd()
    problems: list[str] = []
    try:
        parse(spec.base)
    except ScenarioError as exc:
        return [f"base: {p}" for p in exc.problems]  # every level would repeat them
    discrete = [a for a in spec.axes if a.name != "controller" and not a.is_range]
    reference = {a.name: a.levels[0] for a in discrete}
    try:
        doc, offset = apply_point(spec.base, reference, base_dir)
        sf = parse(doc)
        if offset is not None:
            offset_q0(sf.scenario, offset)
    except (PinftcError, KeyError, IndexError):
        reference = {}
    for axis in discrete:
        for level in axis.levels:
            try:
                doc, offset = apply_point(spec.base, {**reference, axis.name: level}, base_dir)
                sf = parse(doc)
                if offset is not None:
                    offset_q0(sf.scenario, offset)
            except (PinftcError, KeyError, IndexError) as exc:
                problems += [p for p in level_problem(axis.name, level, exc) if p not in problems]
    return problems


def offset_q0(scenario: Any, offset: Any) -> Any:
    """The scenario with ``offset`` added to q0 (the ``q0_offset`` axis).

    Raises:
        ScenarioError: ``offset`` is neither one number nor one per joint (the constructor
            validates the new q0).
    """
    q0 = np.asarray(scenario.q0, dtype=float)
    try:
        delta = np.broadcast_to(np.asarray(offset, dtype=float), q0.shape)
    except ValueError:
        raise ScenarioError(
            [f"q0_offset must be one number or {q0.size} (one per joint), got {offset!r}"]
        ) from None
    return dataclasses.replace(scenario, q0=q0 + delta)
