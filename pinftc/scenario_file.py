"""Scenario files: a whole run described in TOML, validated all at once.

The format is documented in ``docs/scenario-format.md``; a minimal file is::

    name = "panda-fault"
    duration = 6.0
    [robot]
    name = "panda"
    [[faults]]
    kind = "loss_of_effectiveness"
    joints = ["panda_joint4"]
    onset = 3.0
    kappa = 0.3

Everything omitted takes a default that works on any listed arm (:mod:`pinftc.defaults`):
the reference is sinusoids about the home posture, the arm starts on it, the nominal model
is the plant with inertias × 0.95, the controller is the AFTSMC with heuristic gains.

Validation reports every bad field with its path in the file, all at once
(``faults[1].onset must be >= 0, got -2``); unknown keys are errors (typos), and so is NaN
anywhere. :func:`load_scenario_file` raises :class:`~pinftc.errors.ScenarioError`.
"""

from __future__ import annotations

import os
import sys
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

# Re-exported: this module is where users and other modules find them.
from pinftc._scenario_parser import _OTHER_FAULT_KEYS as _OTHER_FAULT_KEYS
from pinftc._scenario_parser import TOP_LEVEL_KEYS as TOP_LEVEL_KEYS
from pinftc._scenario_parser import UserFunction as UserFunction
from pinftc._scenario_parser import _Parser
from pinftc._validation import MAX_NESTING, nesting_problem
from pinftc.controller_choice import HEURISTIC_PRESET as HEURISTIC_PRESET
from pinftc.controller_choice import ControllerChoice
from pinftc.controller_choice import default_controller_choice as default_controller_choice
from pinftc.controllers import Gains
from pinftc.defaults import heuristic_gains
from pinftc.errors import ScenarioError
from pinftc.mjcf import MJCF_SUFFIXES
from pinftc.plants import PlantChoice
from pinftc.robot import RobotModel, load_robot
from pinftc.scenario import Scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "ControllerChoice",
    "ScenarioFile",
    "load_scenario_file",
    "parse_scenario",
    "resolve_scenario_path",
    "shipped_scenario_dir",
    "shipped_scenarios",
]

Array = np.ndarray


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class ScenarioFile:
    """A loaded scenario file.

    Attributes:
        scenario: The validated scenario.
        controllers: The controllers to run, in file order (the first is the default).
        source: The file, or None for a scenario built from a dict.
        description: Free text from the file.
        plant: The file's ``[plant]``: which plant simulates the arm (default pinftc's own).
    """

    scenario: Scenario
    controllers: tuple[ControllerChoice, ...]
    source: Path | None = None
    description: str = ""
    plant: PlantChoice = field(default_factory=PlantChoice)

    def __repr__(self) -> str:
        # The dataclass repr would nest the scenario's full repr (models, arrays).
        sc = self.scenario
        return (
            f"ScenarioFile(name={sc.name!r}, robot={sc.robot.name!r}, nv={sc.robot.nv}, "
            f"duration={sc.duration:g}, step={sc.step:g}, faults={len(sc.faults)}, "
            f"controllers={[c.name for c in self.controllers]}, "
            f"source={None if self.source is None else str(self.source)!r})"
        )

    def controller(self, name: str) -> ControllerChoice:
        """The named controller: the file's settings, else the default gains for the arm."""
        for choice in self.controllers:
            if choice.name == name:
                return choice
        return default_controller_choice(name, self.scenario)

    def to_dict(self) -> dict[str, Any]:
        """The resolved scenario plus controllers, JSON-serialisable."""
        return {
            **self.scenario.to_dict(),
            "description": self.description,
            "source": None if self.source is None else str(self.source),
            "controllers": [c.to_dict() for c in self.controllers],
            **({} if self.plant.is_default else {"plant": self.plant.to_dict()}),
        }


# --------------------------------------------------------------------------- locations
def shipped_scenario_dir() -> Path:
    """The folder of shipped scenario files: package data, or the repository's ``scenarios/``."""
    packaged = Path(str(resources.files("pinftc"))) / "_scenarios"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parent.parent / "scenarios"


def shipped_scenarios() -> dict[str, Path]:
    """Shipped scenario files by name (file stem), sorted."""
    folder = shipped_scenario_dir()
    if not folder.is_dir():
        return {}
    return {p.stem: p for p in sorted(folder.glob("*.toml"))}


def resolve_scenario_path(name_or_path: str | os.PathLike[str]) -> Path:
    """The shipped scenario of that name (``"paper-two-link"``), else the file at that path.

    A shipped name always means the shipped file, never a file of that name in the current
    folder (a planted ``paper-two-link`` there is ignored; write ``./paper-two-link`` to
    read it). Anything else is a path, relative to the current folder.

    Raises:
        ScenarioError: not a shipped name, and no file at that path (the message says it was
            taken as a path and lists the shipped names).
    """
    text = os.fspath(name_or_path)
    shipped = shipped_scenarios()
    if isinstance(name_or_path, str) and text in shipped:
        return shipped[text]
    path = Path(text).expanduser()
    if path.is_file():
        return path
    names = ", ".join(shipped) or "(none)"
    what = "is a folder, not a file" if path.is_dir() else "does not exist"
    raise ScenarioError(
        [
            f"{text!r} is not a shipped scenario name ({names}), so it was taken as a path, "
            f"and {str(path.resolve())!r} {what}"
        ],
        source=text,
    )


# --------------------------------------------------------------------------- loading
def load_scenario_file(
    path: str | os.PathLike[str],
    *,
    robot: str | None = None,
    package_dirs: Sequence[str | os.PathLike[str]] | None = None,
    duration: float | None = None,
    allow_python: bool = False,
    validate: bool | None = None,
    locked_joints: Sequence[str] | None = None,
) -> ScenarioFile:
    """Read, validate and build a scenario file.

    Args:
        path: The name of a shipped scenario (``"paper-two-link"``; always the shipped
            file), else a path to a ``.toml`` file.
        robot: Replace the file's ``[robot]`` table by this robot name or URDF or MJCF path
            (relative to the current folder).
        package_dirs: Package dirs for the robot (``robot``'s or the file's), searched
            before the file's own ``robot.package_dirs``. Yours may be any folder (a grant);
            the file's must lie inside its folder tree (docs/scenario-format.md, "Trust
            model").
        duration: Replace the file's duration [s].
        allow_python: Let the file's ``kind = "python"`` entry points import and run code.
            Off by default: a scenario file someone sent you must not run code (see "Trust
            model" in docs/scenario-format.md). Only set it for files you trust.
        validate: Override the file's ``robot.validate`` (the physical checks of
            :func:`pinftc.load_robot`); None keeps the file's (default true).
        locked_joints: With ``robot``: the joints to lock on it (``pinftc run --lock``);
            None locks the robot's defaults (a catalog arm's gripper).

    Raises:
        ScenarioError: every problem found, each with its path in the file (an entry point
            without ``allow_python`` is one, reported before anything is imported).
    """
    file = resolve_scenario_path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError([f"cannot read the file: {exc}"], source=str(file)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([f"not valid TOML: {exc}"], source=str(file)) from None
    except RecursionError:  # tomllib recurses per nested array/table
        raise ScenarioError(
            [f"not readable: tables/lists nest more than Python can parse (limit {MAX_NESTING})"],
            source=str(file),
        ) from None
    if robot is not None:
        # Paths given on the command line are relative to the current folder.
        suffixes = (".urdf", *MJCF_SUFFIXES)
        is_path = robot.lower().endswith(suffixes) or "/" in robot or os.sep in robot
        data["robot"] = (
            {"urdf": str(Path(robot).expanduser().resolve())} if is_path else {"name": robot}
        )
        if locked_joints is not None:
            data["robot"]["locked_joints"] = list(locked_joints)
    # The caller's folders are a grant (any folder); the file's own must stay in its tree.
    granted = tuple(str(Path(d).expanduser().resolve()) for d in package_dirs or ())
    if duration is not None:
        data["duration"] = duration
    if validate is not None and not isinstance(validate, bool):
        raise ScenarioError([f"validate must be True, False or None, got {validate!r}"])
    if robot is not None:
        # The file's name and description are about its own arm: say which arm runs now.
        arm = Path(robot).stem if robot.lower().endswith(suffixes) else robot
        name = data.get("name", file.stem)
        if isinstance(name, str):
            data["name"] = f"{name}-{arm}"
        data["description"] = f"{file.name} with its [robot] replaced by {robot}"
    return _parse(
        data,
        source=file,
        replaced_robot=robot,
        allow_python=allow_python,
        validate=validate,
        granted_package_dirs=granted,
    )


def parse_scenario(
    data: Mapping[str, Any],
    *,
    source: str | os.PathLike[str] | None = None,
    allow_python: bool = False,
    load: Callable[..., RobotModel] | None = None,
    heuristic: Callable[..., Gains] | None = None,
) -> ScenarioFile:
    """Validate and build a scenario from a parsed TOML document (a dict).

    Relative paths (URDFs, package dirs, ``file.py:function`` entry points) are resolved
    against the folder of ``source`` (the current folder when None).

    Args:
        data: The document.
        source: The file it came from, for relative paths and messages.
        allow_python: Let ``kind = "python"`` entry points import and run code (see
            :func:`load_scenario_file`).
        load: A :func:`~pinftc.robot.load_robot` replacement (campaigns pass a caching one).
        heuristic: A :func:`~pinftc.defaults.heuristic_gains` replacement (likewise).

    Raises:
        ScenarioError: every problem found, each with its path.
    """
    return _parse(data, source=source, allow_python=allow_python, load=load, heuristic=heuristic)


def _parse(
    data: Mapping[str, Any],
    *,
    source: str | os.PathLike[str] | None = None,
    replaced_robot: str | None = None,
    allow_python: bool = False,
    validate: bool | None = None,
    load: Callable[..., RobotModel] | None = None,
    heuristic: Callable[..., Gains] | None = None,
    granted_package_dirs: tuple[str, ...] = (),
) -> ScenarioFile:
    src = None if source is None else Path(source)
    too_deep = nesting_problem(data)  # iteratively, before anything recurses into it
    if too_deep is not None:
        raise ScenarioError([f"the scenario {too_deep}"], source=None if src is None else str(src))
    parser = _Parser(
        base_dir=src.parent if src is not None else Path.cwd(),
        replaced_robot=replaced_robot,
        allow_python=allow_python,
        validate=validate,
        load=load if load is not None else load_robot,
        heuristic=heuristic if heuristic is not None else heuristic_gains,
        granted_package_dirs=granted_package_dirs,
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = parser.parse(data)
    for w in caught:  # re-emit (reference-limit and gain-range warnings) from here
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if parser.problems or result is None:
        raise ScenarioError(parser.problems, source=None if src is None else str(src))
    scenario, controllers, description = result
    return ScenarioFile(scenario, controllers, src, description, parser.plant_choice)
