"""PD plus gravity compensation, a pinftc controller shipped by another package.

τ = Ĝ(q) − K_p e1 − K_d e2, with Ĝ the gravity torque of the controller's own model and
e1, e2 the position and velocity errors (S4). The package declares it in its
``pyproject.toml``::

    [project.entry-points."pinftc.controllers"]
    my_pd = "my_pd:PDGravity"

and once installed (``pip install .``) pinftc uses it by name: ``pinftc run paper-two-link
--controller my_pd``, ``[controllers.my_pd]`` in a scenario file, ``controllers =
["my_pd"]`` in a campaign file, ``pinftc tune ... --controller my_pd`` and
``pinftc.make_controller("my_pd", arm)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import pinocchio as pin

from pinftc import Controller
from pinftc.controllers import Gains, SearchRange

__all__ = ["PDGravity", "PDGravityGains"]


@dataclass(frozen=True)
class PDGravityGains(Gains):
    """The PD gains; a scalar applies to every joint.

    Attributes:
        kp: K_p > 0 [N m/rad].
        kd: K_d > 0 [N m s/rad].
    """

    kp: float | tuple[float, ...] = 400.0
    kd: float | tuple[float, ...] = 40.0

    # What ``pinftc tune --controller my_pd`` searches (log-uniformly).
    search_space: ClassVar[dict[str, SearchRange]] = {
        "kp": SearchRange(1.0, 1e4),
        "kd": SearchRange(0.1, 1e3),
    }

    def __post_init__(self) -> None:
        # Checked when built, so a bad value in a scenario file is reported by name.
        self._check_interval("kp", "kd", low=0.0)


class PDGravity(Controller):
    """τ = Ĝ(q) − K_p e1 − K_d e2: no internal state, no model of the inertia."""

    name: ClassVar[str] = "my_pd"  # must be the entry point's name
    label: ClassVar[str] = "PD plus gravity (plugin example)"
    gains_type: ClassVar[type[Gains]] = PDGravityGains

    def __init__(self, nominal: Any, gains: PDGravityGains | None = None) -> None:
        super().__init__(nominal, gains if gains is not None else PDGravityGains())
        self._kp = self._gain_vector("kp")
        self._kd = self._gain_vector("kd")

    def torque(
        self,
        t: float,
        q: np.ndarray,
        v: np.ndarray,
        e1: np.ndarray,
        e2: np.ndarray,
        a_d: np.ndarray,
        z: np.ndarray,
    ) -> tuple[np.ndarray, Any]:
        """τ [N m] for the measured q and the errors e1 [rad], e2 [rad/s]."""
        gravity = pin.computeGeneralizedGravity(self.nominal.model, self._data, q)
        return gravity - self._kp * e1 - self._kd * e2, None
