"""Decode the parts of a ``Scenario.to_dict()`` dict: robot, reference, faults, mode...

The machinery behind :meth:`pinftc.scenario.Scenario.from_dict` and
:func:`pinftc.scenario_dict.scenario_from_dict` (whose docstring states the trust rules):
every part is checked and rebuilt here, below :mod:`pinftc.scenario`, which passes its
class to :func:`build_scenario` for the final construction.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TypeVar, cast

import numpy as np

from pinftc._validation import nesting_problem
from pinftc.disturbance import Disturbance, Friction, NoDisturbance, SinusoidalDisturbance
from pinftc.errors import PinftcError, ScenarioError
from pinftc.faults import FAULT_KINDS, Fault, fault_from_dict
from pinftc.fdi import MomentumObserver
from pinftc.grants import apply_stored_grants, stored_grants
from pinftc.metrics import MetricsConfig
from pinftc.outcome import Criteria
from pinftc.reference import (
    HoldReference,
    MinimumJerkReference,
    Reference,
    SinusoidalReference,
    TableReference,
)
from pinftc.robot import EXAMPLE_ROBOTS, SHIPPED_ROBOTS, RobotModel, load_robot
from pinftc.sampled_mode import SampledMode

__all__ = ["build_scenario", "robot_from_dict"]

_Loader = Callable[..., RobotModel]  # pinftc.scenario_dict.RobotLoader
_Built = TypeVar("_Built")

REFERENCE_KINDS: dict[str, type[Reference]] = {
    "sinusoid": SinusoidalReference,
    "min_jerk": MinimumJerkReference,
    "hold": HoldReference,
    "table": TableReference,  # the samples themselves: no file is read
}
DISTURBANCE_KINDS: dict[str, type[Disturbance]] = {
    "none": NoDisturbance,
    "sinusoid": SinusoidalDisturbance,
}
_CALLABLE_KINDS = ("callable", "custom", "python")

_SCENARIO_KEYS = (
    "name",
    "robot",
    "nominal",
    "reference",
    "q0",
    "v0",
    "duration",
    "step",
    "integrator",
    "faults",
    "disturbance",
    "friction",
    "mode",
    "saturation",
    "velocity_bound",
    "metrics",
    "criteria",
    "detector",
    "plant",  # simulate(plant=...) records its plant beside the scenario: not part of it
)


class _Problems(list[str]):
    """Problems found while rebuilding, each ``path: message``."""

    def add(self, path: str, message: str) -> None:
        self.append(f"{path}: {message}")


def _named_source(entry: Mapping[str, Any]) -> str | None:
    """The robot's registry name if it names a shipped/example arm at the same URDF."""
    name = entry.get("name")
    if not isinstance(name, str) or name not in {*SHIPPED_ROBOTS, *EXAMPLE_ROBOTS}:
        return None
    from pinftc.robot import _resolve_source  # the name -> file rule of load_robot

    try:
        path = _resolve_source(name)[0]
    except PinftcError:
        return None
    return name if str(path.resolve()) == str(entry.get("urdf")) else None


def robot_from_dict(
    entry: Any,
    *,
    load: _Loader = load_robot,
    package_dirs: Sequence[str | os.PathLike[str]] = (),
    result_dir: str | os.PathLike[str] | None = None,
) -> RobotModel:
    """The plant described by a ``Scenario.to_dict()["robot"]`` entry.

    Loaded by registry name when the entry names a shipped or example-robot-data arm whose
    file is the one recorded, else from the recorded URDF path; then checked against the
    recorded joints. The recorded package dirs and the URDF's folder serve meshes only as
    :func:`pinftc.grants.stored_grants` allows.

    Args:
        entry: The ``robot`` entry.
        load: Robot loader (campaign workers pass a caching one).
        package_dirs: Your package dirs (any folder: a grant), searched first.
        result_dir: The folder the dict was loaded from (a result or campaign folder):
            recorded folders inside it serve ``package://`` lookup; None when unknown.

    Raises:
        ScenarioError: malformed entry, unloadable URDF, or a model whose joints changed.
    """
    problems = _Problems()
    robot = _robot(entry, problems, load, package_dirs, result_dir)
    if problems or robot is None:
        raise ScenarioError(problems or ["robot: could not be rebuilt"])
    return robot


def _robot(
    entry: Any,
    problems: _Problems,
    load: _Loader,
    package_dirs: Sequence[str | os.PathLike[str]] = (),
    result_dir: str | os.PathLike[str] | None = None,
) -> RobotModel | None:
    if not isinstance(entry, Mapping) or not isinstance(entry.get("urdf"), str):
        problems.add("robot", f"must be a table with a 'urdf' path, got {entry!r}")
        return None
    locked = entry.get("locked_joints", [])
    dirs = entry.get("package_dirs", [])
    gravity: Any = entry.get("gravity")
    if not (isinstance(locked, list) and all(isinstance(j, str) for j in locked)):
        problems.add("robot.locked_joints", f"must be a list of joint names, got {locked!r}")
        return None
    if not (isinstance(dirs, list) and all(isinstance(d, str) for d in dirs)):
        problems.add("robot.package_dirs", f"must be a list of folders, got {dirs!r}")
        return None
    if not _is_number(gravity):
        problems.add("robot.gravity", f"must be a number [m/s²], got {gravity!r}")
        return None
    source = _named_source(entry) or Path(entry["urdf"])
    grants = stored_grants(dirs, package_dirs, result_dir)
    try:
        loaded = load(
            source, package_dirs=grants.search, locked_joints=tuple(locked), gravity=float(gravity)
        )
    except PinftcError as exc:
        problems.add("robot", str(exc))
        return None
    robot = apply_stored_grants(loaded, grants)
    for key, have in (
        ("joints", list(robot.joint_names)),
        ("nq", robot.nq),
        ("nv", robot.nv),
    ):
        if key in entry and entry[key] != have:
            problems.add(
                f"robot.{key}",
                f"the URDF {entry['urdf']!r} now gives {have!r}, the dict records "
                f"{entry[key]!r} (the file changed)",
            )
            return None
    scale = entry.get("inertia_scale", 1.0)
    if not _is_number(scale):
        problems.add("robot.inertia_scale", f"must be a number, got {scale!r}")
        return None
    return robot if scale == 1.0 else robot.scaled(float(scale))


def _nominal(
    entry: Any, robot: RobotModel, problems: _Problems, load: _Loader
) -> RobotModel | None:
    if not isinstance(entry, Mapping):
        problems.add("nominal", f"must be a table, got {entry!r}")
        return None
    scale = entry.get("inertia_scale", 1.0)
    if not _is_number(scale):
        problems.add("nominal.inertia_scale", f"must be a number, got {scale!r}")
        return None
    urdf = entry.get("urdf", str(robot.urdf_path))
    try:
        if urdf == str(robot.urdf_path):
            # The plant with its inertias scaled (to_dict records the total factor).
            relative = float(scale) / robot.inertia_scale
            return robot.scaled(relative) if relative != 1.0 else robot
        other = load(
            Path(urdf), package_dirs=(), locked_joints=robot.locked_joints, gravity=robot.gravity
        )
        nominal = robot.with_inertias_from(other)
        return nominal.scaled(float(scale)) if scale != 1.0 else nominal
    except PinftcError as exc:
        problems.add("nominal", str(exc))
        return None


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _kind_table(
    path: str, entry: Any, kinds: Mapping[str, type[Any]], problems: _Problems
) -> Any | None:
    """Build the class ``kinds[entry["kind"]]`` from the entry's other keys (its fields)."""
    if not isinstance(entry, Mapping) or not isinstance(entry.get("kind"), str):
        problems.add(path, f"must be a table with a 'kind', got {entry!r}")
        return None
    kind = entry["kind"]
    if kind in _CALLABLE_KINDS:
        label = entry.get("function", "?")
        problems.add(
            path,
            f"is a user function ({label!r}); a dict records only its name, so this "
            "scenario cannot be rebuilt from it (build the Scenario in Python instead)",
        )
        return None
    cls = kinds.get(kind)
    if cls is None:
        problems.add(f"{path}.kind", f"must be one of {', '.join(sorted(kinds))}, got {kind!r}")
        return None
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs = {k: v for k, v in entry.items() if k != "kind"}
    unknown = sorted(set(kwargs) - names)
    if unknown:
        problems.add(path, f"has keys {unknown} that {cls.__name__} does not take")
        return None
    for key, value in kwargs.items():
        if isinstance(value, str) and key not in ("rate", "label"):
            problems.add(
                f"{path}.{key}",
                f"is a user function ({value!r}); a dict records only its name, so this "
                "scenario cannot be rebuilt from it (build the Scenario in Python instead)",
            )
            return None
    if kwargs.get("rate") == "inf":  # JSON has no infinity (Fault.to_dict writes "inf")
        kwargs["rate"] = math.inf
    try:
        return cls(**kwargs)
    except (PinftcError, TypeError, ValueError) as exc:
        problems.add(path, str(exc))
        return None


def _fault(path: str, entry: Any, problems: _Problems) -> Fault | None:
    """One fault through :func:`pinftc.faults.fault_from_dict`, user functions refused."""
    if not isinstance(entry, Mapping) or not isinstance(entry.get("kind"), str):
        problems.add(path, f"must be a table with a 'kind', got {entry!r}")
        return None
    nested = entry.get("fault")
    inner: Mapping[str, Any] = nested if isinstance(nested, Mapping) else entry
    where = path if inner is entry else f"{path}.fault"
    if inner.get("kind") in _CALLABLE_KINDS or isinstance(inner.get("bias"), str):
        part = f"{where}.bias" if inner.get("kind") == "bias" else where
        label = inner.get("function", inner.get("bias", "?"))
        problems.add(
            part,
            f"is a user function ({label!r}); a dict records only its name, so this "
            "scenario cannot be rebuilt from it (build the Scenario in Python instead)",
        )
        return None
    kinds = sorted(k for k in FAULT_KINDS if k not in _CALLABLE_KINDS)
    if entry["kind"] not in FAULT_KINDS:
        problems.add(f"{path}.kind", f"must be one of {', '.join(kinds)}, got {entry['kind']!r}")
        return None
    try:
        return fault_from_dict(entry)
    except (PinftcError, TypeError, ValueError) as exc:
        problems.add(path, str(exc))
        return None


def _vector(path: str, value: Any, problems: _Problems) -> np.ndarray | None:
    if not (isinstance(value, list) and all(_is_number(x) for x in value)):
        problems.add(path, f"must be a list of numbers, got {value!r}")
        return None
    return np.asarray(value, dtype=float)


def build_scenario(
    build: Callable[..., _Built],
    data: Any,
    *,
    load: _Loader = load_robot,
    package_dirs: Sequence[str | os.PathLike[str]] = (),
    result_dir: str | os.PathLike[str] | None = None,
) -> _Built:
    """``build(**fields)`` with the scenario's fields rebuilt from ``data``.

    Args:
        build: The scenario class (:class:`pinftc.scenario.Scenario`).
        data: A ``Scenario.to_dict()`` dict.
        load: Robot loader (campaign workers pass a caching one).
        package_dirs: Your package dirs (grants) for the robot's meshes, searched first.
        result_dir: The folder the dict was loaded from; recorded package dirs inside it
            serve ``package://`` lookup (see :func:`robot_from_dict`). None: none serve.

    Raises:
        ScenarioError: every problem found, each with its path.
    """
    if not isinstance(data, Mapping):
        raise ScenarioError([f"a scenario dict must be a mapping, got {type(data).__name__}"])
    too_deep = nesting_problem(data)  # iteratively, before anything recurses into it
    if too_deep is not None:
        raise ScenarioError([f"the scenario dict {too_deep}"])
    problems = _Problems()
    unknown = sorted(set(data) - set(_SCENARIO_KEYS))
    if unknown:
        problems.add("scenario", f"has unknown keys {unknown}")
    missing = [k for k in ("robot", "reference", "q0", "v0", "duration", "step") if k not in data]
    if missing:
        problems.add("scenario", f"is missing {missing}")
        raise ScenarioError(problems)
    robot = _robot(data["robot"], problems, load, package_dirs, result_dir)
    nominal = _nominal(data.get("nominal", {}), robot, problems, load) if robot else None
    reference = _kind_table("reference", data["reference"], REFERENCE_KINDS, problems)
    q0 = _vector("q0", data["q0"], problems)
    v0 = _vector("v0", data["v0"], problems)
    faults: list[Fault] = []
    raw_faults = data.get("faults", [])
    if not isinstance(raw_faults, list):
        problems.add("faults", f"must be a list, got {raw_faults!r}")
    else:
        for i, entry in enumerate(raw_faults):
            fault = _fault(f"faults[{i}]", entry, problems)
            if fault is not None:
                faults.append(fault)
    detector = None
    if data.get("detector") is not None:
        try:
            detector = MomentumObserver.from_dict(data["detector"])
        except (PinftcError, TypeError, ValueError, AttributeError) as exc:
            problems.add("detector", str(exc))
    disturbance = _kind_table(
        "disturbance", data.get("disturbance", {"kind": "none"}), DISTURBANCE_KINDS, problems
    )
    friction = _friction(data.get("friction"), problems)
    mode = _mode(data.get("mode", {"kind": "continuous"}), data["step"], problems)
    saturation = _saturation(data.get("saturation"), problems)
    metrics = _simple("metrics", data.get("metrics", {}), MetricsConfig, problems)
    criteria = _simple("criteria", data.get("criteria", {}), Criteria, problems)
    if problems or robot is None or nominal is None or reference is None:
        raise ScenarioError(problems or ["robot: could not be rebuilt"])
    q0, v0 = cast(np.ndarray, q0), cast(np.ndarray, v0)  # no problem: both were built
    try:
        return build(
            robot=robot,
            nominal=nominal,
            reference=reference,
            q0=q0,
            v0=v0,
            duration=data["duration"],
            step=data["step"],
            integrator=data.get("integrator", "bs3"),
            faults=tuple(faults),
            disturbance=disturbance,
            friction=friction,
            mode=mode,
            saturation=saturation,
            velocity_bound=data.get("velocity_bound", 1e4),
            metrics=metrics,
            name=data.get("name", "custom"),
            criteria=criteria,
            detector=detector,
        )
    except ScenarioError:
        raise
    except (PinftcError, TypeError, ValueError) as exc:
        raise ScenarioError([str(exc)]) from None


def _friction(entry: Any, problems: _Problems) -> Friction | None:
    if entry is None:
        return None
    if not isinstance(entry, Mapping) or set(entry) - {
        "viscous",
        "coulomb",
        "smoothing_velocity",
    }:
        problems.add("friction", f"must have viscous, coulomb, smoothing_velocity: {entry!r}")
        return None
    viscous = _vector("friction.viscous", entry.get("viscous"), problems)
    coulomb = _vector("friction.coulomb", entry.get("coulomb"), problems)
    if viscous is None or coulomb is None:
        return None
    try:
        return Friction(viscous, coulomb, entry.get("smoothing_velocity", 0.01))
    except PinftcError as exc:
        problems.add("friction", str(exc))
        return None


def _mode(entry: Any, step: Any, problems: _Problems) -> Any:
    if not isinstance(entry, Mapping) or entry.get("kind") not in ("continuous", "sampled"):
        problems.add("mode", f"must be a table with kind 'continuous' or 'sampled', got {entry!r}")
        return "continuous"
    if entry["kind"] == "continuous":
        return "continuous"
    mode = _simple("mode", {k: v for k, v in entry.items() if k != "kind"}, SampledMode, problems)
    if mode is None:
        return "continuous"
    for problem in mode.problems(step if _is_number(step) else 0.0):
        problems.append(problem)
    return mode


def _saturation(entry: Any, problems: _Problems) -> np.ndarray | None:
    if entry is None:
        return None
    if not (isinstance(entry, list) and all(x is None or _is_number(x) for x in entry)):
        problems.add("saturation", f"must be None or per-joint limits, got {entry!r}")
        return None
    # to_dict writes "no limit" (inf) as None, JSON having no infinity
    return np.array([math.inf if x is None else float(x) for x in entry])


def _simple(path: str, entry: Any, cls: type[Any], problems: _Problems) -> Any:
    if not isinstance(entry, Mapping):
        problems.add(path, f"must be a table, got {entry!r}")
        return None
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(entry) - names)
    if unknown:
        problems.add(path, f"has unknown keys {unknown} (known: {sorted(names)})")
        return None
    try:
        return cls(**entry)
    except (PinftcError, TypeError, ValueError) as exc:
        problems.add(path, str(exc))
        return None
