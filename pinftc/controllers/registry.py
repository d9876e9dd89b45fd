"""The registered controllers by name, for :func:`pinftc.make_controller` and the defaults.

Its own module, below :mod:`pinftc.defaults` (which looks a name up here to pick its
gains) and the :mod:`pinftc.controllers` package (whose ``make_controller`` asks those
defaults).

Besides the built-in :data:`CONTROLLERS`, an installed package may declare
:class:`~pinftc.controllers.base.Controller` subclasses in the entry-point group
:data:`ENTRY_POINT_GROUP`. Entry points run code when loaded, so a plugin is imported only
when its name is asked for (:func:`controller_class`): listing the names
(:func:`controller_names`, :func:`is_controller_name`) reads the packages' metadata only.
"""

from __future__ import annotations

import functools
import inspect
import sys
import warnings
from importlib import metadata

from pinftc.controllers.aftsmc import AFTSMC
from pinftc.controllers.base import Controller, Gains
from pinftc.controllers.ctc import ComputedTorque
from pinftc.controllers.ref25 import NFTSMFixedTime
from pinftc.controllers.ref27 import FixedTimeSuperTwisting
from pinftc.controllers.smc import BoundaryLayerSMC
from pinftc.errors import PinftcWarning, PluginError, UnknownControllerError

__all__ = [
    "CONTROLLERS",
    "ENTRY_POINT_GROUP",
    "controller_class",
    "controller_names",
    "is_controller_name",
    "plugin_names",
]

CONTROLLERS: dict[str, type[Controller]] = {
    AFTSMC.name: AFTSMC,
    ComputedTorque.name: ComputedTorque,
    NFTSMFixedTime.name: NFTSMFixedTime,
    FixedTimeSuperTwisting.name: FixedTimeSuperTwisting,
    BoundaryLayerSMC.name: BoundaryLayerSMC,
}
"""Controller classes by registry name: the built-in ones (plugins:
:func:`pinftc.controllers.registry.controller_class`)."""

ENTRY_POINT_GROUP = "pinftc.controllers"
"""The entry-point group of controller plugins: ``name = "module:ControllerSubclass"``."""

_loaded: dict[tuple[str, str, str], type[Controller]] = {}
"""Plugin classes already imported, by (name, entry point, package): a campaign asks for one
name per run."""


def _entry_points() -> dict[str, metadata.EntryPoint]:
    """The group's entry points by name, read from the installed packages' metadata.

    Read once per process for each ``sys.path``: scanning every installed distribution costs
    milliseconds, and a campaign looks a name up for each run. The first of two same-named
    ones wins, as on ``sys.path``.
    """
    return _scan(tuple(sys.path))


@functools.lru_cache(maxsize=8)
def _scan(path: tuple[str, ...]) -> dict[str, metadata.EntryPoint]:
    """:func:`_entry_points` for the folders ``path`` (the cache key: ``sys.path``)."""
    found: dict[str, metadata.EntryPoint] = {}
    for point in metadata.entry_points(group=ENTRY_POINT_GROUP):
        found.setdefault(point.name, point)
    return found


def _package(point: metadata.EntryPoint) -> str:
    """The distribution declaring ``point``, as ``name version`` (or a placeholder)."""
    dist = getattr(point, "dist", None)
    if dist is None:
        return "an unknown package"
    return f"{dist.metadata['Name']} {dist.version}"


def plugin_names() -> list[str]:
    """Names declared in :data:`ENTRY_POINT_GROUP` by installed packages, sorted; none imported.

    A name that is also built in is listed too (the built-in wins, see
    :func:`controller_class`).
    """
    return sorted(_entry_points())


def controller_names() -> list[str]:
    """Every controller name, built in or an installed plugin's, sorted; none imported."""
    return sorted(set(CONTROLLERS) | set(_entry_points()))


def is_controller_name(name: object) -> bool:
    """Whether ``name`` is a built-in or an installed plugin's name (imports nothing)."""
    return isinstance(name, str) and (name in CONTROLLERS or name in _entry_points())


def controller_class(name: object) -> type[Controller]:
    """The controller class registered as ``name``: built in, else an installed plugin.

    A plugin is imported here, the first time its name is asked for, and checked: it must
    be a concrete :class:`~pinftc.controllers.base.Controller` subclass whose ``name`` is
    the entry point's, with a ``label`` string and a
    :class:`~pinftc.controllers.base.Gains` subclass as ``gains_type``.

    Raises:
        UnknownControllerError: ``name`` is neither (lists the built-in and plugin names).
        PluginError: the plugin failed to import or is not such a class (one line naming
            the entry point, its package and the reason).

    Warns:
        PinftcWarning: an installed package declares a built-in name; the built-in is used.
    """
    if not isinstance(name, str):
        raise UnknownControllerError(name, controller_names())
    points = _entry_points()
    if name in CONTROLLERS:
        if name in points:
            warnings.warn(
                f"controller {name!r} is built in; the plugin of the same name from "
                f"{_package(points[name])} ({points[name].value}) is not used",
                PinftcWarning,
                stacklevel=2,
            )
        return CONTROLLERS[name]
    if name not in points:
        raise UnknownControllerError(name, controller_names())
    point = points[name]
    key = (name, point.value, _package(point))
    if key in _loaded:
        return _loaded[key]
    try:
        cls = point.load()
    except (Exception, SystemExit) as exc:  # the plugin's own code: anything can go wrong
        raise PluginError(name, point.value, _package(point), _reason(exc)) from None
    problem = _class_problem(name, cls)
    if problem is not None:
        raise PluginError(name, point.value, _package(point), problem)
    _loaded[key] = cls
    return cls


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0]}" if text else type(exc).__name__


def _class_problem(name: str, cls: object) -> str | None:
    """Why ``cls`` cannot serve as controller ``name``, else None."""
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        return f"it is {cls!r}, not a subclass of pinftc.Controller"
    if inspect.isabstract(cls):
        missing = ", ".join(sorted(getattr(cls, "__abstractmethods__", ())))
        return f"{cls.__name__} is abstract (does not implement {missing})"
    if getattr(cls, "name", None) != name:
        own = getattr(cls, "name", None)
        return f"{cls.__name__}.name is {own!r}, not the entry point's name {name!r}"
    if not isinstance(getattr(cls, "label", None), str):
        return f"{cls.__name__}.label is not a string"
    gains_type = cls.gains_type
    if not (isinstance(gains_type, type) and issubclass(gains_type, Gains)):
        return f"{cls.__name__}.gains_type is {gains_type!r}, not a pinftc Gains subclass"
    return None
