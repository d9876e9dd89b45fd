"""Reference trajectories q_d(t), q̇_d(t), q̈_d(t) (S4): the public namespace."""

from pinftc.reference import (
    CallableReference,
    HoldReference,
    MinimumJerkReference,
    Reference,
    SinusoidalReference,
    TableReference,
)

__all__ = [
    "CallableReference",
    "HoldReference",
    "MinimumJerkReference",
    "Reference",
    "SinusoidalReference",
    "TableReference",
]
