"""The registered controllers by name, for :func:`pinftc.make_controller` and the defaults.

Its own module, below :mod:`pinftc.defaults` (which looks a name up here to pick its
gains) and the :mod:`pinftc.controllers` package (whose ``make_controller`` asks those
defaults).
"""

from __future__ import annotations

from pinftc.controllers.aftsmc import AFTSMC
from pinftc.controllers.base import Controller
from pinftc.controllers.ctc import ComputedTorque
from pinftc.controllers.ref25 import NFTSMFixedTime
from pinftc.controllers.ref27 import FixedTimeSuperTwisting
from pinftc.controllers.smc import BoundaryLayerSMC

__all__ = ["CONTROLLERS"]

CONTROLLERS: dict[str, type[Controller]] = {
    AFTSMC.name: AFTSMC,
    ComputedTorque.name: ComputedTorque,
    NFTSMFixedTime.name: NFTSMFixedTime,
    FixedTimeSuperTwisting.name: FixedTimeSuperTwisting,
    BoundaryLayerSMC.name: BoundaryLayerSMC,
}
"""Controller classes by registry name."""
