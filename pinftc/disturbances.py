"""External joint torques τ_d (S1) and joint friction: the public namespace."""

from pinftc.disturbance import (
    CallableDisturbance,
    Disturbance,
    Friction,
    NoDisturbance,
    SinusoidalDisturbance,
)

__all__ = [
    "CallableDisturbance",
    "Disturbance",
    "Friction",
    "NoDisturbance",
    "SinusoidalDisturbance",
]
