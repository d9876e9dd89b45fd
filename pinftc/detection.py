"""Fault detection: the momentum observer (S25) and its metrics: the public namespace."""

from pinftc.fdi import (
    DETECTION_METRICS,
    Detection,
    MomentumObserver,
    ResidualObserver,
    detection_metrics,
)

__all__ = [
    "DETECTION_METRICS",
    "Detection",
    "MomentumObserver",
    "ResidualObserver",
    "detection_metrics",
]
