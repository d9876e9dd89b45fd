"""The validating parser behind :mod:`pinftc.scenario_file` (private).

:class:`_Parser` walks a parsed TOML document, collects every problem with its path in the
file, and builds the scenario and its controllers; :mod:`pinftc.scenario_file` is the
public API on top (reading, shipped names, :class:`~pinftc.scenario_file.ScenarioFile`).
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from pinftc.controller_choice import HEURISTIC_PRESET, ControllerChoice, default_controller_choice
from pinftc.controllers import AFTSMCGains, Controller, Gains, make_controller
from pinftc.controllers.aftsmc import ANTI_WINDUP
from pinftc.controllers.registry import controller_class, controller_names, is_controller_name
from pinftc.defaults import (
    PAPER_ARM,
    GainHeuristic,
    default_reference,
    heuristic_gains,
    home_posture,
)
from pinftc.disturbance import (
    CallableDisturbance,
    Disturbance,
    Friction,
    NoDisturbance,
    SinusoidalDisturbance,
)
from pinftc.errors import (
    PinftcError,
    PinftcWarning,
    PluginError,
    ScenarioError,
    UnknownJointError,
    UserFunctionError,
)
from pinftc.faults import FAULT_KINDS, Bias, CustomFault, Fault, LossOfEffectiveness
from pinftc.fdi import MomentumObserver
from pinftc.integrators import INTEGRATORS
from pinftc.limits import angle_limits
from pinftc.metrics import MetricsConfig
from pinftc.outcome import Criteria
from pinftc.plants import PLANT_NAMES, PLANT_OPTIONS, PlantChoice
from pinftc.reference import (
    CallableReference,
    MinimumJerkReference,
    Reference,
    SinusoidalReference,
    TableReference,
)
from pinftc.robot import RobotModel, _urdf_folder_is_granted, load_robot
from pinftc.scenario import SampledMode, Scenario

__all__: list[str] = []

Array = np.ndarray

TOP_LEVEL_KEYS = (
    "name",
    "description",
    "duration",
    "step",
    "integrator",
    "velocity_bound",
    "saturation",
    "robot",
    "nominal",
    "reference",
    "initial",
    "disturbance",
    "friction",
    "faults",
    "mode",
    "controllers",
    "metrics",
    "detector",
    "criteria",
    "plant",
)
"""Keys allowed at the top of a scenario file."""


def _replace_gains(base: Gains, overrides: dict[str, Any]) -> Gains:
    """``base`` with some gains replaced; a preset's own λ does not warn again."""
    with warnings.catch_warnings():
        if "lam" not in overrides:
            warnings.simplefilter("ignore", PinftcWarning)
        return dataclasses.replace(base, **overrides)


# --------------------------------------------------------------------------- user functions
@dataclass(frozen=True)
class UserFunction:
    """A user entry point that names itself when it fails.

    Wraps the ``python`` functions of a scenario file (reference, disturbance, fault
    signature): an exception it raises, or a NaN/inf it returns, becomes a
    :class:`~pinftc.errors.UserFunctionError` naming the entry point and the time, instead
    of a traceback from deep in the simulator or a "non-finite velocity" divergence.

    Attributes:
        function: The user function; its first argument is the time t [s].
        label: The entry point (``"file.py:function"``).
        role: What it computes (``"reference"``, ``"disturbance"``, ``"fault"``).
        outputs: Names of the returned values, for messages (``("q_d", "q̇_d", "q̈_d")``).
    """

    function: Callable[..., Any]
    label: str
    role: str
    outputs: tuple[str, ...] = ()

    def __call__(self, t: float, *args: Any) -> Any:
        """Call the function; check every returned array is finite."""
        try:
            out = self.function(t, *args)
        except PinftcError:
            raise
        except (Exception, SystemExit) as exc:  # the user's code: say whose and when
            # sys.exit() in a user function must not end the caller's program with the
            # user's code (KeyboardInterrupt still propagates: the user asked to stop).
            what = (
                f"called sys.exit({exc.code!r})"
                if isinstance(exc, SystemExit)
                else (f"raised {type(exc).__name__}: {exc}")
            )
            raise UserFunctionError(self.role, self.label, float(t), what) from exc
        parts = out if isinstance(out, tuple) else (out,)
        for i, part in enumerate(parts):
            try:
                finite = bool(np.all(np.isfinite(np.asarray(part, dtype=float))))
            except (TypeError, ValueError):
                raise UserFunctionError(
                    self.role, self.label, float(t), f"returned a non-numeric value {_fmt(part)}"
                ) from None
            if not finite:
                which = f"output {i} " if len(parts) > 1 else ""
                if i < len(self.outputs):
                    which = f"{self.outputs[i]} = "
                raise UserFunctionError(
                    self.role,
                    self.label,
                    float(t),
                    f"returned a non-finite value: {which}{_fmt(np.asarray(part).tolist())}",
                )
        return out


_OTHER_FAULT_KEYS: dict[str, tuple[str, ...]] = {
    "drift": ("slope", "cap"),
    "lock_in_place": (),
    "float": (),
    "hard_over": ("sign",),
    "intermittent": ("fault", "windows", "period", "duty"),
    "sensor_bias": ("bias", "velocity_bias"),
    "frozen": (),
    "sensor_noise": ("std", "velocity_std", "seed"),
}
"""Scenario-file keys of the fault kinds of (S23), (S24) besides kind/joints/onset."""


def _placeholder_gains(gains_type: type[Gains]) -> Gains:
    """Default-constructed gains, only to validate overrides when the arm is unknown."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", PinftcWarning)
        return gains_type()


_MISSING = object()


def _fmt(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _not_a_file(path: Path) -> str:
    """Why ``path`` is not a readable file: a folder given for a file is not "missing"."""
    return "is a folder, not a file" if path.is_dir() else "does not exist"


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


@dataclass
class _Parser:
    """Collects problems while building; every check returns None on failure."""

    base_dir: Path
    replaced_robot: str | None = None
    allow_python: bool = False
    validate: bool | None = None
    load: Callable[..., RobotModel] = load_robot
    heuristic: Callable[..., Gains] = heuristic_gains
    granted_package_dirs: tuple[str, ...] = ()
    problems: list[str] = field(default_factory=list)
    plant_choice: PlantChoice = field(default_factory=PlantChoice)  # the [plant] table

    # -- primitive checks ---------------------------------------------------------
    def error(self, path: str, message: str) -> None:
        self.problems.append(f"{path} {message}")

    def find_nan(self, value: Any, path: str) -> None:
        if isinstance(value, float) and math.isnan(value):
            self.error(path, "is NaN; give a number")
        elif isinstance(value, Mapping):
            for key, item in value.items():
                self.find_nan(item, f"{path}.{key}" if path else str(key))
        elif isinstance(value, list):
            for i, item in enumerate(value):
                self.find_nan(item, f"{path}[{i}]")

    def table(
        self, path: str, value: Any, allowed: Sequence[str], required: Sequence[str] = ()
    ) -> dict[str, Any] | None:
        if not isinstance(value, Mapping):
            self.error(path, f"must be a table, got {_fmt(value)}")
            return None
        for key in value:
            if key not in allowed:
                self.error(
                    f"{path}.{key}" if path else str(key),
                    f"is not a known key (allowed here: {', '.join(allowed)})",
                )
        for key in required:
            if key not in value:
                self.error(f"{path}.{key}" if path else str(key), "is required")
        return dict(value)

    def number(
        self,
        path: str,
        value: Any,
        *,
        low: float | None = None,
        high: float | None = None,
        low_open: bool = False,
        allow_inf: bool = False,
        unit: str = "",
    ) -> float | None:
        if isinstance(value, str) and allow_inf and value.lower() in ("inf", "infinity"):
            return math.inf
        if not _is_number(value):
            self.error(path, f"must be a number{unit}, got {_fmt(value)}")
            return None
        x = float(value)
        if math.isnan(x):
            return None  # already reported by find_nan
        if math.isinf(x) and not (allow_inf and x > 0):
            self.error(path, f"must be finite{unit}, got {x}")
            return None
        if low is not None and (x <= low if low_open else x < low):
            self.error(path, f"must be {'>' if low_open else '>='} {low:g}{unit}, got {value!r}")
            return None
        if high is not None and x > high:
            self.error(path, f"must be <= {high:g}{unit}, got {value!r}")
            return None
        return x

    def string(self, path: str, value: Any, choices: Sequence[str] | None = None) -> str | None:
        if not isinstance(value, str):
            self.error(path, f"must be a string, got {_fmt(value)}")
            return None
        if choices is not None and value not in choices:
            self.error(path, f"must be one of {', '.join(choices)}, got {value!r}")
            return None
        return value

    def vector(
        self,
        path: str,
        value: Any,
        n: int | None,
        *,
        low: float | None = None,
        low_open: bool = False,
        scalar: bool = True,
        unit: str = "",
    ) -> Array | None:
        """A per-joint vector: a list of n numbers, or (``scalar``) one number broadcast."""
        if _is_number(value):
            if not scalar:
                self.error(path, f"must be a list of {n or 'per-joint'} numbers, got {value!r}")
                return None
            x = self.number(path, value, low=low, low_open=low_open, unit=unit)
            if x is None:
                return None
            return np.full(n, x) if n is not None else np.array([x])
        if not isinstance(value, list) or not all(_is_number(v) for v in value):
            self.error(path, f"must be a list of numbers{unit}, got {_fmt(value)}")
            return None
        arr = np.asarray(value, dtype=float)
        if np.any(np.isnan(arr)):
            return None
        ok = True
        if n is not None and arr.size != n:
            self.error(path, f"must have {n} entries (one per joint), got {arr.size}")
            ok = False
        if not np.all(np.isfinite(arr)):
            self.error(path, f"must be finite{unit}, got {value!r}")
            ok = False
        elif low is not None:
            bad = arr <= low if low_open else arr < low
            if np.any(bad):
                i = int(np.flatnonzero(bad)[0])
                op = ">" if low_open else ">="
                self.error(f"{path}[{i}]", f"must be {op} {low:g}{unit}, got {arr[i]:g}")
                ok = False
        return arr if ok else None

    def path_value(self, path: str, value: Any) -> Path | None:
        if not isinstance(value, str) or not value:
            self.error(path, f"must be a file path (string), got {_fmt(value)}")
            return None
        p = Path(value).expanduser()
        return p if p.is_absolute() else self.base_dir / p

    def entry_point(self, path: str, value: Any) -> tuple[Callable[..., Any], str] | None:
        """``"package.module:function"`` or ``"file.py:function"`` (relative to the file)."""
        if not isinstance(value, str) or value.count(":") != 1:
            self.error(path, f"must be 'module:function' or 'file.py:function', got {_fmt(value)}")
            return None
        if not self.allow_python:
            # Refused before anything is imported: importing a module runs its code.
            self.error(
                path,
                f"= {value!r} runs Python code, and scenario files do not run code unless "
                "you opt in (a file someone sent you could do anything); if you trust this "
                "file, pass --allow-python to the command, or allow_python=True to "
                "load_scenario_file/parse_scenario",
            )
            return None
        module_name, func_name = value.split(":")
        try:
            if module_name.endswith(".py"):
                file = Path(module_name).expanduser()
                file = file if file.is_absolute() else self.base_dir / file
                if not file.is_file():
                    self.error(path, f"file {str(file)!r} {_not_a_file(file)}")
                    return None
                spec = importlib.util.spec_from_file_location(f"_pinftc_user_{file.stem}", file)
                if spec is None or spec.loader is None:
                    self.error(path, f"file {str(file)!r} is not an importable Python module")
                    return None
                module = importlib.util.module_from_spec(spec)
                spec.loader.exec_module(module)
            else:
                module = importlib.import_module(module_name)
        except Exception as exc:  # the user's module failed to import: report, don't crash
            self.error(path, f"cannot import {module_name!r}: {type(exc).__name__}: {exc}")
            return None
        func = getattr(module, func_name, None)
        if not callable(func):
            self.error(path, f"{module_name!r} has no callable {func_name!r}")
            return None
        return func, value

    def build(self, path: str, factory: Callable[[], Any]) -> Any:
        """Call a constructor, turning its PinftcError into a problem at ``path``."""
        try:
            return factory()
        except PinftcError as exc:
            self.problems.append(f"{path}: {exc}")
            return None

    # -- sections -----------------------------------------------------------------
    def parse(
        self, data: Mapping[str, Any]
    ) -> tuple[Scenario, tuple[ControllerChoice, ...], str] | None:
        self.find_nan(data, "")
        top = self.table("", data, TOP_LEVEL_KEYS)
        if top is None:
            return None
        name = top.get("name", "custom")
        if not isinstance(name, str):
            self.error("name", f"must be a string, got {_fmt(name)}")
            name = "custom"
        description = top.get("description", "")
        if not isinstance(description, str):
            self.error("description", f"must be a string, got {_fmt(description)}")
            description = ""
        duration = self.number(
            "duration", top.get("duration", 10.0), low=0, low_open=True, unit=" [s]"
        )
        step = self.number("step", top.get("step", 1e-3), low=0, low_open=True, unit=" [s]")
        if duration is not None and step is not None and step > duration:
            self.error("step", f"must be <= duration ({duration:g} s), got {step:g}")
        integrator = self.string("integrator", top.get("integrator", "bs3"), sorted(INTEGRATORS))
        velocity_bound = self.number(
            "velocity_bound", top.get("velocity_bound", 1e4), low=0, low_open=True, unit=" [rad/s]"
        )

        robot = self.robot(top.get("robot", _MISSING))
        n = robot.nv if robot is not None else None
        nominal = self.nominal(top.get("nominal", {}), robot)
        reference = self.reference(top.get("reference", {"kind": "default"}), robot, n)
        q0, v0 = self.initial(top.get("initial", {}), robot, reference, n)
        disturbance = self.disturbance(top.get("disturbance", {"kind": "none"}), n)
        friction = self.friction(top.get("friction", _MISSING), robot, n)
        faults = self.faults(top.get("faults", []), robot, n)
        mode = self.mode(top.get("mode", "continuous"), step)
        saturation = self.saturation(top.get("saturation", "none"), n)
        metrics = self.metrics(top.get("metrics", {}))
        detector = self.detector(top.get("detector", _MISSING))
        criteria = self.criteria(top.get("criteria", {}))
        self.plant_choice = self.plant(top.get("plant", _MISSING), mode, integrator, n)
        if self.problems:
            # No scenario to run, but the controllers can still be checked (against the
            # nominal arm if it loaded), so that every problem is reported in one go.
            self.controllers(top.get("controllers", _MISSING), None, nominal, reference)
            return None
        # No problems recorded means every part was built (narrowing for the type checker).
        robot, nominal = cast(RobotModel, robot), cast(RobotModel, nominal)
        reference = cast(Reference, reference)
        duration, step = cast(float, duration), cast(float, step)
        integrator = cast(str, integrator)
        try:
            scenario = Scenario(
                robot=robot,
                nominal=nominal,
                reference=reference,
                q0=q0,
                v0=v0,
                duration=duration,
                step=step,
                integrator=integrator,
                faults=tuple(faults),
                disturbance=disturbance,
                friction=friction,
                mode=mode,
                saturation=saturation,
                velocity_bound=velocity_bound if velocity_bound is not None else 1e4,
                metrics=metrics,
                name=name,
                detector=detector,
                criteria=criteria,
            )
        except ScenarioError as exc:
            self.problems.extend(exc.problems)
            scenario = None
        except PinftcError as exc:
            self.problems.append(str(exc))
            scenario = None
        if scenario is None:
            self.controllers(top.get("controllers", _MISSING), None, nominal, reference)
            return None
        # Scenario() itself warns when the reference leaves the joint limits.
        controllers = self.controllers(
            top.get("controllers", _MISSING), scenario, scenario.nominal, scenario.reference
        )
        if self.problems:
            return None
        return scenario, controllers, description

    def robot(self, value: Any) -> RobotModel | None:
        if value is _MISSING:
            self.error("robot", "is required (a table with name = 'panda' or urdf = 'arm.urdf')")
            return None
        if isinstance(value, str):
            value = {"name": value}
        t = self.table(
            "robot", value, ("name", "urdf", "package_dirs", "locked_joints", "gravity", "validate")
        )
        if t is None:
            return None
        validate = t.get("validate", True)
        if not isinstance(validate, bool):
            self.error("robot.validate", f"must be true or false, got {_fmt(validate)}")
            return None
        if self.validate is not None:  # load_scenario_file(validate=...), --no-validate
            validate = self.validate
        if ("name" in t) == ("urdf" in t):
            self.error("robot", "needs exactly one of 'name' (a robot name) or 'urdf' (a path)")
            return None
        source: str | Path | None
        if "name" in t:
            source = self.string("robot.name", t["name"])
        else:
            source = self.path_value("robot.urdf", t["urdf"])
            if source is not None and not source.is_file():
                self.error("robot.urdf", f"file {str(source)!r} {_not_a_file(source)}")
                source = None
        package_dirs = self.path_list("robot.package_dirs", t.get("package_dirs", []))
        locked = t.get("locked_joints")
        if locked is not None and not (
            isinstance(locked, list) and all(isinstance(j, str) for j in locked)
        ):
            self.error("robot.locked_joints", f"must be a list of joint names, got {_fmt(locked)}")
            return None
        gravity = None
        if "gravity" in t:
            # A bad gravity is reported; the arm still loads (default gravity) so that the
            # per-joint checks below know nv. Nothing runs while a problem is recorded.
            gravity = self.number("robot.gravity", t["gravity"], low=0, unit=" [m/s²]")
        if source is None or package_dirs is None:
            return None
        key = "robot.name" if "name" in t else "robot.urdf"
        try:
            arm = self.load(
                source,
                package_dirs=[*self.granted_package_dirs, *package_dirs],
                locked_joints=locked,
                gravity=gravity,
                validate=validate,
            )
            if "urdf" in t and self.replaced_robot is None:
                # A URDF the file names is the sender's choice: its folder supplies meshes
                # only inside the file's tree or a folder you granted.
                grants = [self.base_dir, *map(Path, self.granted_package_dirs)]
                granted = _urdf_folder_is_granted(arm.urdf_path, grants)
                arm = dataclasses.replace(
                    arm, urdf_dir_granted=granted, package_xml_within=tuple(grants)
                )
            return arm
        except UnknownJointError as exc:  # only locked joints are looked up while loading
            self.problems.append(f"robot.locked_joints: {exc}")
        except PinftcError as exc:
            self.problems.append(f"{key}: {exc}")
        return None

    def path_list(self, path: str, value: Any) -> list[Path] | None:
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list):
            self.error(path, f"must be a list of folders, got {_fmt(value)}")
            return None
        out = []
        for i, item in enumerate(value):
            p = self.path_value(f"{path}[{i}]", item)
            if p is None:
                return None
            if not p.is_dir():
                what = "is a file, not a folder" if p.exists() else "does not exist"
                self.error(f"{path}[{i}]", f"folder {str(p)!r} {what}")
                return None
            # A folder named by the file is the sender's choice, not a grant to read yours.
            inside = p.resolve().is_relative_to(self.base_dir.resolve())
            if not inside:
                self.error(
                    f"{path}[{i}]",
                    f"= {str(item)!r} resolves to {str(p.resolve())!r}, outside the scenario "
                    f"file's folder {str(self.base_dir.resolve())!r}; package dirs written in "
                    "a scenario file must lie inside its folder tree (a file someone sent "
                    "you must not read your files); to grant access to that folder, pass "
                    "it yourself: --package-dir DIR on the command line, or "
                    "load_scenario_file(..., package_dirs=[DIR]) in code",
                )
                return None
            out.append(p)
        return out

    def nominal(self, value: Any, robot: RobotModel | None) -> RobotModel | None:
        t = self.table("nominal", value, ("scale", "urdf", "package_dirs"))
        if t is None:
            return None
        if "scale" in t and "urdf" in t:
            self.error("nominal", "takes either 'scale' or 'urdf', not both")
            return None
        if "urdf" in t:
            path = self.path_value("nominal.urdf", t["urdf"])
            dirs = self.path_list("nominal.package_dirs", t.get("package_dirs", []))
            if path is None or dirs is None or robot is None:
                return None
            if not path.is_file():
                self.error("nominal.urdf", f"file {str(path)!r} {_not_a_file(path)}")
                return None
            other = self.build(
                "nominal.urdf",
                lambda: self.load(
                    path,
                    package_dirs=dirs,
                    locked_joints=robot.locked_joints,
                    gravity=robot.gravity,
                    validate=robot.validated,
                ),
            )
            if other is None:
                return None
            return self.build("nominal.urdf", lambda: robot.with_inertias_from(other))
        if "package_dirs" in t:
            self.error("nominal.package_dirs", "is only used with nominal.urdf")
        scale = self.number("nominal.scale", t.get("scale", 0.95), low=0, low_open=True)
        if scale is None or robot is None:
            return None
        arm = robot
        return self.build("nominal.scale", lambda: arm.scaled(scale))

    def home(self, path: str, value: Any, robot: RobotModel | None, n: int | None) -> Array | None:
        if value == "home":
            return home_posture(robot) if robot is not None else None
        if isinstance(value, str):
            self.error(path, f"must be 'home' or a list of angles [rad], got {value!r}")
            return None
        return self.vector(path, value, n, unit=" [rad]")

    def reference(self, value: Any, robot: RobotModel | None, n: int | None) -> Reference | None:
        if not isinstance(value, Mapping):
            self.error("reference", f"must be a table, got {_fmt(value)}")
            return None
        kind = value.get("kind", "default")
        kinds = ("default", "sinusoid", "min_jerk", "table", "python")
        if self.string("reference.kind", kind, kinds) is None:
            return None
        if kind == "table":
            return self.table_reference(value, robot, n)
        if kind == "default":
            t = self.table("reference", value, ("kind", "amplitude", "base_frequency", "home"))
            if t is None:
                return None
            amp = self.vector(  # one number for every joint, or one per joint
                "reference.amplitude",
                t.get("amplitude", 0.15),
                n,
                low=0,
                low_open=True,
                unit=" [rad]",
            )
            freq = self.number(
                "reference.base_frequency",
                t.get("base_frequency", 1.0),
                low=0,
                low_open=True,
                unit=" [rad/s]",
            )
            home = self.home("reference.home", t.get("home", "home"), robot, n)
            if robot is None or amp is None or freq is None or home is None:
                return None
            return self.build(
                "reference",
                lambda: default_reference(robot, home=home, amplitude=amp, base_frequency=freq),
            )
        if kind == "sinusoid":
            t = self.table(
                "reference",
                value,
                ("kind", "amplitude", "frequency", "phase", "offset"),
                ("amplitude", "frequency"),
            )
            if t is None or "amplitude" not in t or "frequency" not in t:
                return None
            amps = self.vector("reference.amplitude", t["amplitude"], n, unit=" [rad]")
            freqs = self.vector("reference.frequency", t["frequency"], n, unit=" [rad/s]")
            phase = self.vector("reference.phase", t.get("phase", 0.0), n, unit=" [rad]")
            offset = self.home("reference.offset", t.get("offset", "home"), robot, n)
            if amps is None or freqs is None or phase is None or offset is None:
                return None
            return self.build(
                "reference",
                lambda: SinusoidalReference(
                    amplitude=amps, frequency=freqs, phase=phase, offset=offset
                ),
            )
        if kind == "min_jerk":
            t = self.table(
                "reference",
                value,
                ("kind", "start", "goal", "duration", "t_start"),
                ("goal", "duration"),
            )
            if t is None or "goal" not in t or "duration" not in t:
                return None
            start = self.home("reference.start", t.get("start", "home"), robot, n)
            goal = self.home("reference.goal", t["goal"], robot, n)
            move = self.number(
                "reference.duration", t["duration"], low=0, low_open=True, unit=" [s]"
            )
            t0 = self.number("reference.t_start", t.get("t_start", 0.0), low=0, unit=" [s]")
            if start is None or goal is None or move is None or t0 is None:
                return None
            return self.build(
                "reference",
                lambda: MinimumJerkReference(start=start, goal=goal, duration=move, t_start=t0),
            )
        t = self.table("reference", value, ("kind", "function"), ("function",))
        if t is None or "function" not in t:
            return None
        entry = self.entry_point("reference.function", t["function"])
        if entry is None or n is None:
            return None
        func, label = entry
        checked = UserFunction(func, label, "reference", ("q_d", "q̇_d", "q̈_d"))
        reference = CallableReference(function=checked, n=n, label=label)
        try:
            triple = reference(0.0)
        except PinftcError as exc:  # the user's function failed (UserFunction says how)
            self.problems.append(f"reference.function: {exc}")
            return None
        except Exception as exc:  # e.g. returned something that is not three arrays
            self.error("reference.function", f"failed at t = 0: {type(exc).__name__}: {exc}")
            return None
        for what, arr in zip(("q_d", "q̇_d", "q̈_d"), triple, strict=True):
            if arr.shape != (n,) or not np.all(np.isfinite(arr)):
                self.error(
                    "reference.function",
                    f"must return (q_d, q̇_d, q̈_d), each {n} finite numbers; {what}(0) is "
                    f"{_fmt(arr.tolist())}",
                )
                return None
        return reference

    def table_reference(
        self, value: Mapping[str, Any], robot: RobotModel | None, n: int | None
    ) -> Reference | None:
        """``kind = "table"``: a spline through a CSV/NPZ file's samples (S4), limits checked."""
        keys = ("kind", "file", "boundary", "start_velocity", "end_velocity")
        t = self.table("reference", value, keys, ("file",))
        if t is None or "file" not in t or any(k not in keys for k in t):
            return None
        boundary = self.string(
            "reference.boundary", t.get("boundary", "clamped"), ("clamped", "natural")
        )
        if boundary is None:
            return None
        ends: list[Any] = []
        for key in ("start_velocity", "end_velocity"):
            if boundary == "natural":
                if key in t:
                    self.error(f"reference.{key}", "is only used with boundary = 'clamped'")
                    return None
                ends.append(None)
                continue
            arr = self.vector(f"reference.{key}", t.get(key, 0.0), n, unit=" [rad/s]")
            if arr is None:
                return None
            ends.append(arr)
        file = self.granted_file("reference.file", t["file"])
        if file is None or robot is None:
            return None
        reference = self.build(
            "reference.file",
            lambda: TableReference.from_file(
                file, joint_names=robot.joint_names, start_velocity=ends[0], end_velocity=ends[1]
            ),
        )
        if reference is None:
            return None
        lower, upper = angle_limits(robot)
        problems = reference.limit_problems(
            robot.joint_names, lower, upper, np.asarray(robot.velocity_limit, dtype=float)
        )
        for problem in problems:
            self.error("reference.file", f"{str(t['file'])!r}: {problem}")
        return None if problems else cast(Reference, reference)

    def granted_file(self, path: str, value: Any) -> Path | None:
        """A data file the scenario file names: inside its folder tree or a folder you granted."""
        file = self.path_value(path, value)
        if file is None:
            return None
        if not file.is_file():
            self.error(path, f"file {str(file)!r} does not exist")
            return None
        grants = [self.base_dir, *map(Path, self.granted_package_dirs)]
        if not any(file.resolve().is_relative_to(g.resolve()) for g in grants):
            self.error(
                path,
                f"= {str(value)!r} resolves to {str(file.resolve())!r}, outside the scenario "
                f"file's folder {str(self.base_dir.resolve())!r}; files named in a scenario "
                "file must lie inside its folder tree (a file someone sent you must not read "
                "your files); to grant access to that folder, pass it yourself: "
                "--package-dir DIR on the command line, or "
                "load_scenario_file(..., package_dirs=[DIR]) in code",
            )
            return None
        return file

    def initial(
        self, value: Any, robot: RobotModel | None, reference: Reference | None, n: int | None
    ) -> tuple[Array, Array]:
        t = self.table("initial", value, ("q", "v"))
        empty = np.zeros(0)
        if t is None:
            return empty, empty
        out = []
        for key, index in (("q", 0), ("v", 1)):
            item = t.get(key, "reference")
            if item == "reference":
                out.append(reference(0.0)[index] if reference is not None else empty)
            elif item == "home" and key == "q":
                out.append(home_posture(robot) if robot is not None else empty)
            elif isinstance(item, str):
                words = "'reference', 'home'" if key == "q" else "'reference'"
                what = "a list of angles [rad]" if key == "q" else "a number or a list [rad/s]"
                self.error(f"initial.{key}", f"must be {words} or {what}, got {item!r}")
                out.append(empty)
            else:
                arr = self.vector(f"initial.{key}", item, n)
                out.append(arr if arr is not None else empty)
        return out[0], out[1]

    def disturbance(self, value: Any, n: int | None) -> Disturbance:
        if not isinstance(value, Mapping):
            self.error("disturbance", f"must be a table, got {_fmt(value)}")
            return NoDisturbance()
        kind = value.get("kind", "sinusoid")
        if self.string("disturbance.kind", kind, ("none", "sinusoid", "python")) is None:
            return NoDisturbance()
        if kind == "none":
            self.table("disturbance", value, ("kind",))
            return NoDisturbance()
        if kind == "sinusoid":
            t = self.table(
                "disturbance", value, ("kind", "amplitude", "frequency", "phase"), ("amplitude",)
            )
            if t is None or "amplitude" not in t:
                return NoDisturbance()
            amp = self.vector("disturbance.amplitude", t["amplitude"], n, unit=" [N m]")
            freq = self.vector("disturbance.frequency", t.get("frequency", math.pi), n)
            phase = self.vector("disturbance.phase", t.get("phase", 0.0), n)
            if amp is None or freq is None or phase is None:
                return NoDisturbance()
            out = self.build(
                "disturbance",
                lambda: SinusoidalDisturbance(amplitude=amp, frequency=freq, phase=phase),
            )
            return out if out is not None else NoDisturbance()
        t = self.table("disturbance", value, ("kind", "function"), ("function",))
        if t is None or "function" not in t:
            return NoDisturbance()
        entry = self.entry_point("disturbance.function", t["function"])
        if entry is None:
            return NoDisturbance()
        return CallableDisturbance(
            function=UserFunction(entry[0], entry[1], "disturbance", ("τ_d",)), label=entry[1]
        )

    def friction(self, value: Any, robot: RobotModel | None, n: int | None) -> Friction | None:
        if value is _MISSING:
            return None
        t = self.table("friction", value, ("urdf", "viscous", "coulomb", "smoothing_velocity"))
        if t is None:
            return None
        vs = self.number(
            "friction.smoothing_velocity", t.get("smoothing_velocity", 0.01), low=0, low_open=True
        )
        if t.get("urdf", False) is True:
            if "viscous" in t or "coulomb" in t:
                self.error("friction", "takes either urdf = true or viscous/coulomb, not both")
                return None
            if robot is None or vs is None:
                return None
            return Friction.from_urdf(robot, vs)
        if "urdf" in t and t["urdf"] is not False:
            self.error("friction.urdf", f"must be true or false, got {_fmt(t['urdf'])}")
        viscous = self.vector("friction.viscous", t.get("viscous", 0.0), n, low=0)
        coulomb = self.vector("friction.coulomb", t.get("coulomb", 0.0), n, low=0)
        if viscous is None or coulomb is None or vs is None:
            return None
        return self.build("friction", lambda: Friction(viscous, coulomb, vs))

    def faults(self, value: Any, robot: RobotModel | None, n: int | None) -> list[Fault]:
        if not isinstance(value, list):
            self.error("faults", f"must be an array of tables ([[faults]]), got {_fmt(value)}")
            return []
        out: list[Fault] = []
        for i, item in enumerate(value):
            fault = self.fault(f"faults[{i}]", item, robot, n)
            if fault is not None:
                out.append(fault)
        return out

    def fault(
        self,
        path: str,
        item: Any,
        robot: RobotModel | None,
        n: int | None,
        *,
        nested: bool = False,
    ) -> Fault | None:
        kinds = ("loss_of_effectiveness", "bias", "python", *_OTHER_FAULT_KEYS)
        if nested:  # inside an intermittent fault
            kinds = tuple(k for k in kinds if k != "intermittent")
        if not isinstance(item, Mapping):
            self.error(path, f"must be a table, got {_fmt(item)}")
            return None
        kind = item.get("kind", _MISSING)
        if kind is _MISSING:
            self.error(f"{path}.kind", f"is required (one of {', '.join(kinds)})")
            return None
        if self.string(f"{path}.kind", kind, kinds) is None:
            return None
        if kind in _OTHER_FAULT_KEYS:
            return self.other_fault(path, kind, item, robot, n)
        extra = {"loss_of_effectiveness": "kappa", "bias": "bias", "python": "function"}[kind]
        t = self.table(path, item, ("kind", "joints", "onset", "rate", extra))
        if t is None:
            return None
        # Check every field before giving up, so all problems are reported together.
        joints = self.joints(f"{path}.joints", t.get("joints", "all"), robot)
        onset = self.number(f"{path}.onset", t.get("onset", 0.0), low=0, unit=" [s]")
        rate = self.number(
            f"{path}.rate", t.get("rate", 1.0), low=0, low_open=True, allow_inf=True, unit=" [1/s]"
        )
        payload: Any = None
        if kind == "loss_of_effectiveness":
            kappa = t.get("kappa", 0.3)
            if _is_number(kappa):
                payload = self.number(f"{path}.kappa", kappa, low=0, high=1)
            else:
                arr = self.vector(f"{path}.kappa", kappa, n, low=0)
                if arr is not None and np.any(arr > 1):
                    j = int(np.flatnonzero(arr > 1)[0])
                    self.error(f"{path}.kappa[{j}]", f"must be <= 1, got {arr[j]:g}")
                    arr = None
                payload = None if arr is None else arr.tolist()
        elif kind == "bias":
            if "bias" not in t:
                self.error(f"{path}.bias", "is required [N m]")
            else:
                arr = self.vector(f"{path}.bias", t["bias"], n, unit=" [N m]")
                payload = None if arr is None else arr.tolist()
        elif "function" not in t:
            self.error(f"{path}.function", "is required ('module:function')")
        else:
            payload = self.entry_point(f"{path}.function", t["function"])
        if onset is None or rate is None or joints is False or payload is None:
            return None
        selection = None if joints is True else joints
        if kind == "loss_of_effectiveness":
            return self.build(
                path,
                lambda: LossOfEffectiveness(
                    joints=selection, onset=onset, rate=rate, kappa=payload
                ),
            )
        if kind == "bias":
            return self.build(
                path, lambda: Bias(joints=selection, onset=onset, rate=rate, bias=payload)
            )
        return self.build(
            path,
            lambda: CustomFault(
                joints=selection,
                onset=onset,
                rate=rate,
                function=UserFunction(payload[0], payload[1], "fault", ("ψ",)),
                label=payload[1],
            ),
        )

    def other_fault(
        self, path: str, kind: str, item: Mapping[str, Any], robot: RobotModel | None, n: int | None
    ) -> Fault | None:
        """The kinds of (S23), (S24) beyond loss of effectiveness and bias (docs/method.md)."""
        keys = _OTHER_FAULT_KEYS[kind]
        common = ("kind",) if kind == "intermittent" else ("kind", "joints", "onset")
        t = self.table(path, item, (*common, *keys))
        if t is None:
            return None
        kwargs: dict[str, Any] = {}
        ok = True
        if kind == "intermittent":
            if "fault" not in t:
                self.error(f"{path}.fault", "is required (a table: the fault that comes and goes)")
                return None
            inner = self.fault(f"{path}.fault", t["fault"], robot, n, nested=True)
            ok = inner is not None
            kwargs["fault"] = inner
            if "windows" in t:
                wins = t["windows"]
                good = isinstance(wins, list) and all(
                    isinstance(w, list) and len(w) == 2 and all(_is_number(x) for x in w)
                    for w in wins
                )
                if not good:
                    self.error(
                        f"{path}.windows",
                        f"must be a list of [t_a, t_b] pairs [s], got {_fmt(wins)}",
                    )
                    ok = False
                kwargs["windows"] = wins
            for key in ("period", "duty"):
                if key in t:
                    kwargs[key] = self.number(f"{path}.{key}", t[key], low=0, low_open=True)
                    ok = ok and kwargs[key] is not None
        else:
            joints = self.joints(f"{path}.joints", t.get("joints", "all"), robot)
            onset = self.number(f"{path}.onset", t.get("onset", 0.0), low=0, unit=" [s]")
            ok = joints is not False and onset is not None
            kwargs["joints"] = None if joints is True else joints
            kwargs["onset"] = onset
            units = {"slope": " [N m/s]", "cap": " [N m]", "bias": " [rad]",
                     "velocity_bias": " [rad/s]"}  # fmt: skip
            for key in keys:
                if key not in t:
                    continue
                value = t[key]
                if key == "sign":
                    if value not in (-1, 1) or isinstance(value, bool):
                        self.error(f"{path}.sign", f"must be 1 or -1, got {_fmt(value)}")
                        ok = False
                    kwargs[key] = value
                elif key == "seed":
                    if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                        self.error(f"{path}.seed", f"must be an integer >= 0, got {_fmt(value)}")
                        ok = False
                    kwargs[key] = value
                elif key in ("std", "velocity_std"):
                    kwargs[key] = self.number(f"{path}.{key}", value, low=0)
                    ok = ok and kwargs[key] is not None
                elif key == "cap" and isinstance(value, str):
                    kwargs[key] = self.number(f"{path}.cap", value, allow_inf=True, unit=" [N m]")
                    ok = ok and kwargs[key] is not None
                else:
                    low = 0.0 if key == "cap" else None
                    arr = self.vector(f"{path}.{key}", value, n, low=low, unit=units.get(key, ""))
                    ok = ok and arr is not None
                    kwargs[key] = None if arr is None else arr.tolist()
        if not ok:
            return None
        cls = FAULT_KINDS[kind]
        return cast(Fault | None, self.build(path, lambda: cls(**kwargs)))

    def detector(self, value: Any) -> MomentumObserver | None:
        """The ``[detector]`` table (S25): kind = "momentum_observer" and its settings."""
        if value is _MISSING:
            return None
        keys = (
            "kind",
            "gain",
            "threshold",
            "multiple",
            "calibration_start",
            "dwell",
            "torque_floor",
        )
        t = self.table("detector", value, keys)
        if t is None or any(k not in keys for k in t):  # unknown keys already reported
            return None
        kind = t.pop("kind", MomentumObserver.kind)
        if self.string("detector.kind", kind, (MomentumObserver.kind,)) is None:
            return None
        for key in ("gain", "threshold"):
            item = t.get(key)
            if isinstance(item, list) and not all(_is_number(x) for x in item):
                self.error(f"detector.{key}", f"must be a number or a list of numbers, got {item}")
                return None
        return cast(MomentumObserver | None, self.build("detector", lambda: MomentumObserver(**t)))

    def plant(self, value: Any, mode: Any, integrator: str | None, n: int | None) -> PlantChoice:
        """The ``[plant]`` table: ``kind`` (pinocchio, mujoco) and MuJoCo's options."""
        if value is _MISSING:
            return PlantChoice()
        t = self.table("plant", value, ("kind", *PLANT_OPTIONS))
        if t is None:
            return PlantChoice()
        kind = self.string("plant.kind", t.pop("kind", "pinocchio"), PLANT_NAMES)
        options = {k: v for k, v in t.items() if k in PLANT_OPTIONS}
        if kind is None or len(options) != len(t):  # unknown keys already reported
            return PlantChoice()
        if kind != "mujoco":
            for key in options:
                self.error(f"plant.{key}", 'is a MuJoCo option: it needs kind = "mujoco"')
            return PlantChoice()
        ok = True
        for key in ("damping", "armature", "frictionloss"):
            if key in options and not self._joint_option(f"plant.{key}", options[key], n):
                ok = False
        for key in ("joint_limits", "keep_mujoco_physics"):
            if key in options and not isinstance(options[key], bool):
                self.error(f"plant.{key}", f"must be true or false, got {_fmt(options[key])}")
                ok = False
        if not isinstance(mode, SampledMode):
            self.error(
                "plant.kind",
                '= "mujoco" runs sampled mode only (the controller every period T_c): add '
                '[mode] kind = "sampled"',
            )
            ok = False
        if integrator is not None and integrator not in ("euler", "rk4"):
            self.error(
                "integrator",
                f'must be "euler" or "rk4" for the MuJoCo plant (MuJoCo has no '
                f"{integrator}), got {integrator!r}",
            )
            ok = False
        if importlib.util.find_spec("mujoco") is None:
            self.error(
                "plant.kind", "= \"mujoco\" needs the mujoco package: pip install 'pinftc[mujoco]'"
            )
            ok = False
        if not ok:
            return PlantChoice()
        return cast(PlantChoice, self.build("plant", lambda: PlantChoice("mujoco", options)))

    def _joint_option(self, path: str, value: Any, n: int | None) -> bool:
        """``"model"``, a number >= 0, or one per joint (a MuJoCo per-joint option)."""
        if isinstance(value, str) and value == "model":
            return True
        items = value if isinstance(value, list) else [value]
        if not items or not all(_is_number(x) and math.isfinite(x) and x >= 0 for x in items):
            self.error(path, f'must be "model", a number >= 0 or a list of them, got {_fmt(value)}')
            return False
        if isinstance(value, list) and n is not None and len(value) not in (1, n):
            self.error(path, f"must have 1 or {n} values (one per joint), got {len(value)}")
            return False
        return True

    def joints(self, path: str, value: Any, robot: RobotModel | None) -> list[Any] | bool:
        """True for all joints, a list of names/indices, or False on error."""
        if value == "all":
            return True
        if not isinstance(value, list) or not value:
            self.error(path, f"must be 'all' or a non-empty list of joint names, got {_fmt(value)}")
            return False
        ok = True
        for j, item in enumerate(value):
            if isinstance(item, bool) or not isinstance(item, (str, int)):
                self.error(f"{path}[{j}]", f"must be a joint name or index, got {_fmt(item)}")
                ok = False
            elif robot is not None:
                try:
                    robot.joint_index(item)
                except PinftcError as exc:
                    hint = ""
                    if self.replaced_robot is not None and isinstance(item, str):
                        # The file names joints of its own arm; --robot swapped the arm.
                        hint = (
                            f" (the file's [robot] was replaced by {self.replaced_robot!r}: "
                            "name joints of that arm, or give 0-based indices)"
                        )
                    self.problems.append(f"{path}[{j}]: {exc}{hint}")
                    ok = False
        return list(value) if ok else False

    def mode(self, value: Any, step: float | None) -> Any:
        if value == "continuous":
            return "continuous"
        if isinstance(value, str):
            self.error("mode", f"must be 'continuous' or a [mode] table, got {value!r}")
            return "continuous"
        if not isinstance(value, Mapping):
            self.error("mode", f"must be 'continuous' or a table, got {_fmt(value)}")
            return "continuous"
        kind = value.get("kind", "sampled")
        if self.string("mode.kind", kind, ("continuous", "sampled")) is None:
            return "continuous"
        if kind == "continuous":
            self.table("mode", value, ("kind",))
            return "continuous"
        keys = ("kind", "period", "acceleration_filter", "position_noise", "velocity_noise", "seed")
        t = self.table("mode", value, keys)
        if t is None:
            return "continuous"
        period = self.number(
            "mode.period", t.get("period", 1e-3), low=0, low_open=True, unit=" [s]"
        )
        filt = self.number("mode.acceleration_filter", t.get("acceleration_filter", 0.0), low=0)
        pn = self.number("mode.position_noise", t.get("position_noise", 0.0), low=0, unit=" [rad]")
        vn = self.number(
            "mode.velocity_noise", t.get("velocity_noise", 0.0), low=0, unit=" [rad/s]"
        )
        seed = t.get("seed", 0)
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            self.error("mode.seed", f"must be an integer >= 0, got {_fmt(seed)}")
            seed = None
        if period is None or filt is None or pn is None or vn is None or seed is None:
            return "continuous"
        mode = SampledMode(
            period=period, acceleration_filter=filt, position_noise=pn, velocity_noise=vn, seed=seed
        )
        for problem in mode.problems(step or 0.0):
            self.problems.append(problem)
        return mode

    def saturation(self, value: Any, n: int | None) -> Any:
        # Compare by identity for booleans: 0 == False and 1 == True in Python, and
        # saturation = 0 is a (refused) limit of 0 N m, not "no saturation".
        if value is False or (isinstance(value, str) and value == "none"):
            return None
        if value is True or (isinstance(value, str) and value == "urdf"):
            return "urdf"
        if isinstance(value, str):
            self.error("saturation", f"must be 'urdf', 'none' or per-joint limits, got {value!r}")
            return None
        arr = self.vector("saturation", value, n, low=0, low_open=True, unit=" [N m]")
        return None if arr is None else arr

    def metrics(self, value: Any) -> MetricsConfig:
        t = self.table("metrics", value, ("band_e1", "band_e2", "window"))
        if t is None:
            return MetricsConfig()
        base = MetricsConfig()
        kwargs = {}
        for key in ("band_e1", "band_e2", "window"):
            if key in t:
                x = self.number(f"metrics.{key}", t[key], low=0, low_open=True)
                if x is not None:
                    kwargs[key] = x
        return dataclasses.replace(base, **kwargs)

    def criteria(self, value: Any) -> Criteria:
        t = self.table("criteria", value, ("band", "hold", "velocity_factor"))
        if t is None:
            return Criteria()
        kwargs = {}
        for key, unit in (("band", " [rad]"), ("hold", " [s]"), ("velocity_factor", "")):
            if key in t:
                x = self.number(f"criteria.{key}", t[key], low=0, low_open=True, unit=unit)
                if x is not None:
                    kwargs[key] = x
        return Criteria(**kwargs)

    def controllers(
        self,
        value: Any,
        scenario: Scenario | None,
        nominal: RobotModel | None,
        reference: Reference | None,
    ) -> tuple[ControllerChoice, ...]:
        """The [controllers] tables.

        With no scenario (it failed) they are still checked as far as possible: gain types
        and ranges always, gain lengths against ``nominal`` when the arm loaded.
        """
        if value is _MISSING:
            if scenario is None:
                return ()
            choice = self.build(
                "controllers",
                lambda: default_controller_choice("aftsmc", scenario, self.heuristic),
            )
            return () if choice is None else (choice,)
        if not isinstance(value, Mapping) or not value:
            self.error(
                "controllers", f"must be a table of [controllers.<name>] tables, got {_fmt(value)}"
            )
            return ()
        out = []
        for name, spec in value.items():
            path = f"controllers.{name}"
            if not is_controller_name(name):
                self.error(
                    path, f"is not a known controller (valid: {', '.join(controller_names())})"
                )
                continue
            try:  # an installed plugin's package is imported here: the file names it
                cls = controller_class(name)
            except PluginError as exc:
                self.error(
                    path,
                    f"is the controller plugin {exc.value} (from {exc.package}), which "
                    f"cannot be used: {exc.reason}",
                )
                continue
            t = self.table(path, spec, ("preset", "gains", "heuristic"))
            if t is None:
                continue
            choice = self.controller(path, cls, t, scenario, nominal, reference)
            if choice is not None:
                out.append(choice)
        return tuple(out)

    def controller(
        self,
        path: str,
        cls: type[Controller],
        t: dict[str, Any],
        scenario: Scenario | None,
        nominal: RobotModel | None,
        reference: Reference | None,
    ) -> ControllerChoice | None:
        name = cls.name
        gains_type = cls.gains_type
        is_aftsmc = gains_type is AFTSMCGains
        presets = [
            p
            for p in ("default", "paper", "tuned", "fair")
            if p == "default" or callable(getattr(gains_type, p, None))
        ]
        if is_aftsmc:
            presets.append(HEURISTIC_PRESET)
        # The default preset is what a controller given by name gets on this arm
        # (defaults.controller_defaults): the paper's gains on the paper's arm.
        on_paper_arm = nominal is not None and nominal.catalog_name == PAPER_ARM
        default_preset = ("paper" if on_paper_arm else HEURISTIC_PRESET) if is_aftsmc else "default"
        preset = t.get("preset", default_preset)
        if self.string(f"{path}.preset", preset, presets) is None:
            return None
        if "heuristic" in t and preset != HEURISTIC_PRESET:
            self.error(f"{path}.heuristic", f"is only used with preset = {HEURISTIC_PRESET!r}")
            return None
        heuristic = None
        if preset == HEURISTIC_PRESET:
            allowed = [f.name for f in dataclasses.fields(GainHeuristic)]
            params = self.table(f"{path}.heuristic", t.get("heuristic", {}), allowed)
            if params is None or any(k not in allowed for k in params):
                return None  # unknown keys already reported
            for key, item in params.items():
                if self.number(f"{path}.heuristic.{key}", item) is None:
                    return None
            heuristic = self.build(f"{path}.heuristic", lambda: GainHeuristic(**params))
            if heuristic is None:
                return None
        overrides = t.get("gains", {})
        names = gains_type.field_names()
        o = self.table(f"{path}.gains", overrides, names)
        if o is None or any(k not in names for k in o):
            return None
        for key, item in o.items():
            if key == "anti_windup" and is_aftsmc:  # a mode name, not a number (S27)
                if self.string(f"{path}.gains.{key}", item, ANTI_WINDUP) is None:
                    return None
                continue
            ok = _is_number(item) or (isinstance(item, list) and all(_is_number(x) for x in item))
            if not ok:
                self.error(
                    f"{path}.gains.{key}",
                    f"must be a number or a list of numbers, got {_fmt(item)}",
                )
                return None
            if np.any(np.isnan(np.asarray(item, dtype=float))):
                return None  # already reported by find_nan
        if preset == HEURISTIC_PRESET:
            if nominal is None:
                # The heuristic needs the arm: check the overrides' ranges on placeholders.
                base = _placeholder_gains(gains_type)
            else:
                arm = nominal
                base = self.build(path, lambda: self.heuristic(arm, reference, heuristic))
        elif preset == "default":
            factory = getattr(gains_type, "default", None)
            base = self.build(path, factory if callable(factory) else gains_type)
        else:
            base = self.build(path, getattr(gains_type, preset))
        if base is None:
            return None
        gains = base if not o else self.build(f"{path}.gains", lambda: _replace_gains(base, o))
        if gains is None or nominal is None:
            return None
        # Lengths are only known against the arm: build the controller once to check them.
        arm = nominal
        built = self.build(f"{path}.gains", lambda: make_controller(name, arm, gains))
        if built is None or scenario is None:
            return None
        return ControllerChoice(name, gains, preset if not o else f"{preset}+overrides")
