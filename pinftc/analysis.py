"""What a run is judged by: metrics (section 8), outcomes and feasibility (S26)."""

from pinftc.feasibility import Feasibility, feasibility
from pinftc.metrics import METRIC_DEFINITIONS, Metrics, MetricsConfig, compute_metrics
from pinftc.outcome import OUTCOMES, Criteria, Outcome, judge

__all__ = [
    "METRIC_DEFINITIONS",
    "OUTCOMES",
    "Criteria",
    "Feasibility",
    "Metrics",
    "MetricsConfig",
    "Outcome",
    "compute_metrics",
    "feasibility",
    "judge",
]
