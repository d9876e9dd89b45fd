"""A controller chosen for a scenario, with its validated gains.

What a scenario file's ``[[controllers]]`` entry resolves to, and what a controller named
nowhere in the file gets (:func:`default_controller_choice`). Importable from
:mod:`pinftc.scenario_file` too.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pinftc.controllers import Controller, Gains, make_controller
from pinftc.defaults import controller_defaults
from pinftc.robot import RobotModel
from pinftc.scenario import Scenario

__all__ = ["HEURISTIC_PRESET", "ControllerChoice", "default_controller_choice"]

HEURISTIC_PRESET = "heuristic"
"""Gain preset computed from the arm by :func:`pinftc.defaults.heuristic_gains` (AFTSMC)."""


@dataclass(frozen=True)
class ControllerChoice:
    """A controller named in a scenario file, with its validated gains.

    Attributes:
        name: Registry name (``"aftsmc"``, ``"ctc"``...).
        gains: The gains (preset plus overrides).
        preset: Where the gains came from (``"paper"``, ``"heuristic"``, ``"default"``...).
    """

    name: str
    gains: Gains
    preset: str = "default"

    def build(self, nominal: RobotModel) -> Controller:
        """The controller on ``nominal``."""
        return make_controller(self.name, nominal, self.gains)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serialisable description."""
        return {"name": self.name, "preset": self.preset, "gains": self.gains.to_dict()}


def default_controller_choice(
    name: str, scenario: Scenario, heuristic: Callable[..., Gains] | None = None
) -> ControllerChoice:
    """A controller with no settings in the file: :func:`pinftc.defaults.controller_defaults`.

    AFTSMC gets the paper's gains on the paper's arm and heuristic gains on any other,
    every other controller its default gains: exactly what :func:`pinftc.simulate` gives a
    controller passed by name.

    ``heuristic`` replaces :func:`~pinftc.defaults.heuristic_gains` (campaigns cache it).

    Raises:
        UnknownControllerError: ``name`` is not registered (lists the names).
    """
    gains, preset = controller_defaults(
        name, scenario.nominal, scenario.reference, heuristic=heuristic
    )
    return ControllerChoice(name, gains, preset)
