"""Controllers behind one small interface, and a registry by name."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from pinftc.controllers.aftsmc import AFTSMC, AFTSMCGains
from pinftc.controllers.base import Controller, Gains, SearchRange
from pinftc.controllers.ctc import ComputedTorque, ComputedTorqueGains
from pinftc.controllers.open_loop import OpenLoop, ZeroTorque
from pinftc.controllers.ref25 import NFTSMFixedTime, NFTSMFixedTimeGains
from pinftc.controllers.ref27 import FixedTimeSuperTwisting, FixedTimeSuperTwistingGains
from pinftc.controllers.registry import CONTROLLERS, controller_class
from pinftc.controllers.smc import BoundaryLayerSMC, BoundaryLayerSMCGains
from pinftc.defaults import controller_defaults
from pinftc.errors import GainError, ParameterError
from pinftc.robot import RobotModel

if TYPE_CHECKING:
    from pinftc.reference import Reference

__all__ = [
    "AFTSMC",
    "CONTROLLERS",
    "AFTSMCGains",
    "BoundaryLayerSMC",
    "BoundaryLayerSMCGains",
    "ComputedTorque",
    "ComputedTorqueGains",
    "Controller",
    "FixedTimeSuperTwisting",
    "FixedTimeSuperTwistingGains",
    "Gains",
    "NFTSMFixedTime",
    "NFTSMFixedTimeGains",
    "OpenLoop",
    "SearchRange",
    "ZeroTorque",
    "make_controller",
]


def make_controller(
    name: str,
    nominal: RobotModel,
    gains: Gains | dict[str, Any] | None = None,
    *,
    reference: Reference | None = None,
) -> Controller:
    """Build a registered controller by name.

    Args:
        name: A key of :data:`CONTROLLERS`, or the name of an installed plugin (entry-point
            group ``pinftc.controllers``, see :mod:`pinftc.controllers.registry`).
        nominal: The controller's model.
        gains: A gains object, a dict of gain values, or None for the per-arm defaults of
            :func:`pinftc.defaults.controller_defaults` (AFTSMC: the paper's gains on the
            paper's arm, heuristic gains for ``reference`` on any other) -- the same
            defaults ``pinftc run`` and scenario files use.
        reference: The trajectory the controller will track (sizes the heuristic gains);
            default :func:`pinftc.defaults.default_reference`.

    Raises:
        UnknownControllerError: ``name`` is not registered (lists the names, plugins' too).
        PluginError: the plugin named failed to import or is not a Controller subclass.
        GainError: a gain is unknown or out of range.
    """
    cls = controller_class(name)  # a plugin's package is imported here, once named
    _check_nominal(nominal)
    if gains is None:
        gains = controller_defaults(name, nominal, reference)[0]
    elif isinstance(gains, dict):
        gains_cls = cls.gains_type
        unknown = sorted(set(gains) - set(gains_cls.field_names()))
        if unknown:
            raise GainError(
                f"{name} gains", unknown, f"names among {', '.join(gains_cls.field_names())}"
            )
        gains = gains_cls(**gains)
    return cls(nominal, gains)


def _check_nominal(nominal: Any) -> None:
    if not isinstance(nominal, RobotModel):
        raise ParameterError("nominal", nominal, "a RobotModel (pinftc.load_robot(...))")
