"""The pinftc exception tree.

Every error pinftc raises on bad input derives from :class:`PinftcError`. Subclasses carry
the offending value and, where there is a finite set of valid choices, list them, so a
message alone tells a user what to change.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

__all__ = [
    "ClusterLostError",
    "DivergenceError",
    "GainError",
    "InvalidInertiaError",
    "MeshNotFoundError",
    "ModelError",
    "ModelStructureError",
    "OutputError",
    "ParameterError",
    "PinftcError",
    "PinftcWarning",
    "PluginError",
    "ResultFileError",
    "ScenarioError",
    "URDFParseError",
    "UnknownControllerError",
    "UnknownJointError",
    "UnknownNameError",
    "UnknownRobotError",
    "UserFunctionError",
]


class PinftcError(Exception):
    """Root of every error pinftc raises on purpose."""


class ModelError(PinftcError):
    """A robot model could not be loaded or is physically invalid."""


class URDFParseError(ModelError):
    """A robot model file (URDF, or MJCF: ``.xml``, ``.mjcf``) could not be parsed.

    Attributes:
        path: The model file.
        reason: The parser's own message (captured from Pinocchio's C-level stderr).
    """

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = reason.strip() or "the parser gave no reason"
        # The suffixes of pinftc.mjcf.MJCF_SUFFIXES: name the format the file is read as.
        kind = "MJCF" if str(path).lower().endswith((".xml", ".mjcf")) else "URDF"
        super().__init__(f"cannot parse {kind} {path!r}: {self.reason}")


class InvalidInertiaError(ModelError):
    """A link has a non-positive mass or a rotational inertia that is not PSD.

    Attributes:
        link: Name of the offending link (body).
        reason: What is wrong with it.
    """

    def __init__(self, link: str, reason: str) -> None:
        self.link = link
        self.reason = reason
        super().__init__(f"link {link!r}: {reason}")


class MeshNotFoundError(ModelError):
    """A mesh a URDF link refers to cannot be found through the package dirs.

    Attributes:
        link: The link whose geometry names the mesh.
        uri: The mesh filename as written in the URDF (``package://...``).
        searched: The package dirs that were searched.
    """

    def __init__(self, link: str, uri: str, searched: Sequence[str]) -> None:
        self.link = link
        self.uri = uri
        self.searched = list(searched)
        dirs = ", ".join(self.searched) or "(none)"
        super().__init__(
            f"link {link!r}: mesh {uri!r} not found; searched package dirs: {dirs}. "
            "Pass package_dirs=[...] (CLI: --package-dir) or set ROS_PACKAGE_PATH"
        )


class ModelStructureError(ModelError):
    """The model's kinematic structure is unsupported (floating base, branches...)."""


class UnknownNameError(PinftcError, KeyError):
    """A name (robot, joint, controller, experiment...) is not one of the valid choices.

    Attributes:
        kind: What was looked up ("robot", "joint", ...).
        name: The unknown name.
        choices: The valid names, sorted.
    """

    def __init__(self, kind: str, name: object, choices: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.choices = sorted(choices)
        super().__init__(kind, name)

    def __str__(self) -> str:
        valid = ", ".join(self.choices) if self.choices else "(none)"
        return f"unknown {self.kind} {self.name!r}; valid choices: {valid}"


class UnknownRobotError(UnknownNameError):
    """A robot name is neither a shipped URDF nor an example-robot-data arm."""

    def __init__(self, name: object, choices: Iterable[str]) -> None:
        super().__init__("robot", name, choices)


class UnknownJointError(UnknownNameError):
    """A joint name is not in the model."""

    def __init__(self, name: object, choices: Iterable[str]) -> None:
        super().__init__("joint", name, choices)


class UnknownControllerError(UnknownNameError):
    """A controller name is not registered."""

    def __init__(self, name: object, choices: Iterable[str]) -> None:
        super().__init__("controller", name, choices)


class PluginError(PinftcError):
    """A controller plugin (entry-point group ``pinftc.controllers``) cannot be used.

    Attributes:
        name: The entry point's name (the controller name asked for).
        value: What it points to (``"module:Class"``).
        package: The distribution declaring it (``"name version"``).
        reason: Why: the import's exception (class and message), or what the object is.
    """

    def __init__(self, name: str, value: str, package: str, reason: str) -> None:
        self.name = name
        self.value = value
        self.package = package
        self.reason = reason
        super().__init__(
            f"controller plugin {name!r} ({value}, from {package}) cannot be used: {reason}"
        )


class ParameterError(PinftcError, ValueError):
    """A parameter (gain, step, duration...) is out of its allowed range or badly shaped.

    Attributes:
        name: Parameter name.
        value: The rejected value.
        expected: Human-readable description of what is allowed.
    """

    def __init__(self, name: str, value: Any, expected: str) -> None:
        self.name = name
        self.value = value
        self.expected = expected
        super().__init__(f"{name} must be {expected}, got {_short(value)}")


class ResultFileError(ParameterError):
    """A saved result (``.npz`` + ``.json``) is missing, empty, corrupt or malformed.

    Attributes:
        path: The offending file.
        reason: What is wrong with it.
    """

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__("result file", path, "a result written by Result.save")
        self.args = (f"{path!r} is not a result written by Result.save: {reason}",)

    def __str__(self) -> str:
        return str(self.args[0])


class GainError(ParameterError):
    """A controller gain is out of range or has the wrong length."""


class ScenarioError(PinftcError, ValueError):
    """A scenario (object or file) is invalid; lists every problem found.

    Attributes:
        problems: One message per bad field, each prefixed with the field's path.
        source: The scenario file, if any.
    """

    def __init__(self, problems: Sequence[str], source: str | None = None) -> None:
        self.problems = list(problems)
        self.source = source
        where = f" in {source}" if source else ""
        lines = "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(f"{len(self.problems)} problem(s){where}:\n{lines}")


class DivergenceError(PinftcError):
    """The simulation diverged (non-finite state or a user bound exceeded).

    Attributes:
        time: Simulation time of the first bad sample [s].
        joint: Name of the first offending joint.
        reason: What was exceeded.
        result: The :class:`pinftc.Result` simulated up to (and excluding) the bad sample.
    """

    def __init__(self, time: float, joint: str, reason: str, result: Any) -> None:
        self.time = time
        self.joint = joint
        self.reason = reason
        self.result = result
        super().__init__(f"simulation diverged at t = {time:.6g} s on joint {joint!r}: {reason}")


class UserFunctionError(PinftcError):
    """A user function (a scenario file's ``python`` entry point) failed while called.

    Attributes:
        role: What the function is for ("reference", "disturbance", "fault").
        label: The entry point (``"file.py:function"``).
        time: Simulation time of the failing call [s].
        reason: What went wrong (the exception, or the non-finite output).
    """

    def __init__(self, role: str, label: str, time: float, reason: str) -> None:
        self.role = role
        self.label = label
        self.time = time
        self.reason = reason
        super().__init__(f"{role} function {label!r} at t = {time:.6g} s: {reason}")


class OutputError(PinftcError, OSError):
    """An output folder exists and is not empty, or cannot be written."""


class ClusterLostError(PinftcError):
    """The cluster running the tasks is gone: no worker left for too long, or no scheduler.

    Not a task's fault: what finished is kept, and rerunning (with workers back) resumes.
    """


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class PinftcWarning(UserWarning):
    """A value is accepted but outside the range the theory covers, or may surprise."""
